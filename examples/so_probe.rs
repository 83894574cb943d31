use gaitlab::muscle::{self, MuscleTables};
use gaitlab::optim::static_opt::{self, Cost, SoSettings};
use gaitlab::pipeline::{self, Settings};
use gaitlab::trial::{TrialSource, load_trial};
use std::sync::atomic::AtomicBool;

fn main() {
    let arg = std::env::args().nth(1).unwrap_or("demo".into());
    let src = if arg == "demo" { TrialSource::resolve(&gaitlab::data::demo_dir().unwrap()).unwrap() } else { TrialSource::resolve(std::path::Path::new(&arg)).unwrap() };
    let trial = load_trial(&src, &Default::default()).unwrap();
    let mut s = Settings::default();
    if let Some(c) = trial.settings.marker_cutoff_hz { s.signal.marker_cutoff_hz = c; }
    if let Some(c) = trial.settings.force_cutoff_hz { s.signal.force_cutoff_hz = c; }
    let r = pipeline::run(&trial, &s, None, &AtomicBool::new(false)).unwrap();
    let motion = r.motion.as_ref().unwrap();
    let dynm = r.dynamics.as_ref().unwrap();
    let mt = MuscleTables::load(&motion.calibrated.model.tables).unwrap();
    let set = muscle::scaling::scale(&mt, &motion.calibrated.model, (0.7, std::env::var("HI").map(|v| v.parse().unwrap()).unwrap_or(1.3))).unwrap();
    for w in &set.warnings { println!("warn: {w}"); }
    println!("scales {:?}", set.body_scale);
    for m in &set.muscles { print!("{} {:.2} ", m.key, m.standing_fibre_ratio.unwrap_or(f64::NAN)); }
    println!();
    let geo = muscle::geometry::analyse(motion, set, &mut |_, _| true).unwrap();
 println!("{:?}", geo.dofs.iter().map(|d| d.name.clone()).collect::<Vec<_>>());
    strong(&geo, motion, dynm); if std::env::var("S").is_ok() { return; }
    for (cost, reserves, f0) in [(Cost::Sinmf, false, 1.0), (Cost::Sinmf, true, 1.0), (Cost::Ciams, true, 1.0), (Cost::Sinmf, false, 2.0)] {
        let mut so = SoSettings::default();
        so.reserves = reserves;
        let mut ms = muscle::MuscleSettings::default();
        ms.f0_scale = f0;
        let t = std::time::Instant::now();
        let res = static_opt::solve(&geo, motion, dynm, cost, &so, &ms, &mut |_, _| true).unwrap();
        let el = t.elapsed().as_secs_f64() * 1e3;
        let mut st = std::collections::BTreeMap::new();
        for f in &res.frames { *st.entry(f.status.key()).or_insert(0) += 1; }
        let maxres = res.frames.iter().map(|f| f.equation_residual_rel).filter(|x| x.is_finite()).fold(0.0, f64::max);
        println!("{cost:?} reserves={reserves} f0x{f0}: {st:?} max rel residual {maxres:.2e} {el:.0} ms");
        for (n, f) in res.frames.iter().enumerate() {
            if std::env::var("V").is_ok() && (!f.unmet.is_empty() || f.status.key() == "solved_with_reserves" || f.status.key()=="solver_failure") {
                println!("  {:.0}% {} {} res {:?} unmet {:?}", motion.cycle_pct[n], f.status.key(), f.solver_status, f.reserve_nm.iter().map(|x| (x*10.0).round()/10.0).collect::<Vec<_>>(), f.unmet);
            }
        }
        if reserves && cost == Cost::Sinmf { for n in [0usize, 12, 25, 45, 80] { breakdown(&geo, motion, dynm, &res, n, &ms); } }
        let keys = ["soleus", "med_gas", "vas_lat", "semimem", "bifem_lh", "glut_med_mid", "tib_ant", "rect_fem", "iliacus"];
        for k in keys {
            let m = geo.set.muscles.iter().position(|x| x.key == k).unwrap();
            let v: Vec<String> = (0..10).map(|i| { let n = i * res.frames.len() / 10; format!("{:.2}", res.frames[n].activations[m]) }).collect();
            println!("  {k:12} {}", v.join(" "));
        }
    }
}

#[allow(dead_code)]
pub fn dump(geo: &gaitlab::muscle::MuscleGeometry, n: usize) {
    let g = &geo.frames[n];
    let h = static_opt::hill_frame(geo, g, &Default::default());
    for (m, mu) in geo.set.muscles.iter().enumerate() {
        let arms: Vec<String> = (0..geo.dofs.len()).map(|k| format!("{:+.3}", g.moment_arms_m[(k, m)])).collect();
        println!("{:14} lmt {:.3} l0 {:.3} lt {:.3} ln {:.2} flv {:.2} Fpe {:7.1} c {:7.1} arms {}", mu.key, g.lmt_m[m], mu.l0_m, mu.lt_m, h.fibre_length_norm[m], h.flv[m], h.passive_n[m], h.row_scale_n[m], arms.join(" "));
    }
}

#[allow(dead_code)]
pub fn breakdown(geo: &gaitlab::muscle::MuscleGeometry, motion: &gaitlab::kinematics::Motion, dynm: &gaitlab::dynamics::inverse::Dynamics, res: &static_opt::SoResult, n: usize, ms: &muscle::MuscleSettings) {
    let g = &geo.frames[n];
    let h = static_opt::hill_frame(geo, g, ms);
    let f = &res.frames[n];
    println!("frame {n} {:.0}% driver torques {:?}", motion.cycle_pct[n], f.driver_torque_nm.iter().map(|x| x.round()).collect::<Vec<_>>());
    println!("  reserves {:?}", f.reserve_nm.iter().map(|x| (x*10.).round()/10.).collect::<Vec<_>>());
    for k in 0..geo.dofs.len() {
        let mut parts: Vec<(f64, String)> = vec![];
        let mut passive = 0.0;
        for m in 0..geo.set.muscles.len() {
            let arm = g.moment_arms_m[(k, m)];
            let act = f.activations[m] * h.row_scale_n[m] * arm;
            passive += h.passive_path_n[m] * arm;
            if act.abs() > 1.0 { parts.push((act, format!("{}:{:.0}(a{:.2})", geo.set.muscles[m].key, act, f.activations[m]))); }
        }
        parts.sort_by(|a, b| b.0.abs().partial_cmp(&a.0.abs()).unwrap());
        println!("  {} passive {:.0} active: {}", geo.dofs[k].name, passive, parts.iter().take(6).map(|p| p.1.clone()).collect::<Vec<_>>().join(" "));
    }
    let _ = dynm;
}

#[allow(dead_code)]
pub fn strong(geo: &gaitlab::muscle::MuscleGeometry, motion: &gaitlab::kinematics::Motion, dynm: &gaitlab::dynamics::inverse::Dynamics) {
    let ms = muscle::MuscleSettings { f0_scale: 100.0, passive: false, ..Default::default() };
    let res = static_opt::solve(geo, motion, dynm, Cost::Sinmf, &SoSettings::default(), &ms, &mut |_, _| true).unwrap();
    for (n, f) in res.frames.iter().enumerate() {
        if f.status.key() != "solved" { println!("strong {n} {} {} {:?} sat {:?}", f.status.key(), f.solver_status, f.reserve_nm, f.saturated); }
    }
    for cone in [gaitlab::optim::CubicCone::Power, gaitlab::optim::CubicCone::Soc] {
        let so = SoSettings { cubic_cone: cone, ..Default::default() };
        let res = static_opt::solve(geo, motion, dynm, Cost::Ciams, &so, &Default::default(), &mut |_, _| true).unwrap();
        for n in [68usize, 91] { let f = &res.frames[n];
        println!("{cone:?} {n}: {} {} it {} obj {} res {:?} sol {:.3} tibant {:.3}", f.status.key(), f.solver_status, f.iterations, f.objective, f.reserve_nm, f.fibre_force_n[33], f.fibre_force_n[35]); }
    }
}

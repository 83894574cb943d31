//! EMG (issue 14): import (ANC, C3D, CSV), the envelope against scipy, mapping, agreement
//! with the activations, outputs and display.

mod common;
#[allow(unused_imports)]
use common::ZipEq;

use common::shared_trials;

/// The envelope pipeline equals scipy's (band-pass `butter(2, [20, 450])` + `filtfilt`,
/// rectification, low-pass `butter(2, 6)` + `filtfilt`) to 1e-9 of the signal's peak on the
/// fixture tools/emg_scipy_fixture.py wrote with scipy 1.17.
#[test]
fn the_envelope_equals_scipy() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/emg/scipy_envelope.csv"
    ))
    .unwrap();
    let rows: Vec<[f64; 3]> = text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("raw"))
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect();
    assert_eq!(rows.len(), 3000);
    let raw: Vec<f64> = rows.iter().map(|r| r[0]).collect();
    let (band, env) = gaitlab::emg::envelope(&raw, 2000.0, &gaitlab::emg::EmgSettings::default()).unwrap();
    for (k, (ours, col)) in [(&band, 1), (&env, 2)].into_iter().enumerate() {
        let peak = rows.iter().map(|r| r[col].abs()).fold(0.0, f64::max);
        let err = ours
            .iter()
            .zip_eq(&rows)
            .map(|(a, r)| (a - r[col]).abs())
            .fold(0.0, f64::max);
        assert!(
            err <= 1e-9 * peak,
            "{}: max error {err:e} of peak {peak:e}",
            ["band", "envelope"][k]
        );
    }
}

#[test]
fn the_rajagopal_anc_reads_with_its_ten_emg_channels_in_volts() {
    let Some(shared) = shared_trials() else { return };
    let d = gaitlab::trial::anc::read(&shared.join("opensim-rajagopal-walk/emg_walk_raw.anc")).unwrap();
    assert_eq!((d.bit_depth, d.bipolar, d.channels.len()), (16, true, 28));
    let names: Vec<&str> = d.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(
        &names[18..],
        ["SOL", "GAS", "TA", "MH", "BF", "VL", "VM", "RF", "GMAX", "GMED"]
    );
    let sol = &d.channels[18];
    assert_eq!(
        (sol.rate_hz, sol.values_v.len()),
        (2000.0, 4780),
        "README: 4780 samples at 2 kHz"
    );
    // The first SOL sample is −197 counts at ±2500 mV, 16 bits.
    assert!((sol.values_v[0] - (-197.0 * 2.5 / 32768.0)).abs() < 1e-15);
    // MH's range is 1000 mV: its first sample, 463 counts.
    assert!((d.channels[21].values_v[0] - 463.0 * 1.0 / 32768.0).abs() < 1e-15);
}

/// Every EMG channel of the Rajagopal trial maps to model muscles by its name, the force
/// channels do not, and each envelope is finite, non-negative where it matters and peaks
/// inside the record.
#[test]
fn the_rajagopal_channels_map_and_their_envelopes_are_sound() {
    let Some(shared) = shared_trials() else { return };
    let d = gaitlab::trial::anc::read(&shared.join("opensim-rajagopal-walk/emg_walk_raw.anc")).unwrap();
    let s = gaitlab::emg::EmgSettings::default();
    let mut mapped = 0;
    for c in &d.channels {
        let m = gaitlab::emg::default_muscles(&gaitlab::data::Files::embedded(), &c.name).unwrap();
        if c.name.starts_with('F') || c.name.starts_with('M') && c.name.len() == 3 && c.name != "MH" {
            assert!(m.is_none(), "{} is a plate channel", c.name);
            continue;
        }
        let (muscles, _) = m.unwrap_or_else(|| panic!("{} maps", c.name));
        assert!(!muscles.is_empty());
        mapped += 1;
        let (band, env) = gaitlab::emg::envelope(&c.values_v, c.rate_hz, &s).unwrap();
        assert!(band.iter().chain(&env).all(|v| v.is_finite()), "{}", c.name);
        let peak = env.iter().copied().fold(f64::MIN, f64::max);
        assert!(
            peak > 0.0 && env.iter().all(|v| *v > -0.05 * peak),
            "{}: the envelope of a rectified signal",
            c.name
        );
    }
    assert_eq!(mapped, 10);
}

fn rajagopal() -> Option<gaitlab::trial::Trial> {
    shared_trials()?;
    let m = common::fixture("opensim-rajagopal-walk.toml");
    Some(gaitlab::trial::load_trial(&gaitlab::trial::TrialSource::resolve(&m).unwrap(), &Default::default()).unwrap())
}

/// The manifest's `[emg]` through a run: every channel maps by its name, both costs get
/// the agreement of all ten, and the envelope and agreement tables are written.
#[test]
fn a_run_with_emg_reports_the_agreement_for_both_costs() {
    let Some(t) = rajagopal() else { return };
    let mut s = gaitlab::pipeline::Settings::for_trial(&t).unwrap();
    s.optimization.cost = gaitlab::optim::CostChoice::Both;
    let r = gaitlab::pipeline::run_in(&gaitlab::context::Context::silent(), &t, &s).unwrap();
    let e = r.emg.as_ref().expect("EMG analysed");
    assert_eq!(e.channels.len(), 10);
    assert!(e.channels.iter().all(|c| c.mapped_by == "name"));
    assert_eq!(e.agreement.len(), 2);
    for a in &e.agreement {
        assert_eq!(a.agreement.len(), 10, "{}", a.cost);
        assert!(
            a.agreement
                .iter()
                .all(|g| (0.0..=1.0).contains(&g.on_off) && g.r.abs() <= 1.0)
        );
        assert!(a.mean_on_off.is_finite());
    }
    let out = std::env::temp_dir().join(format!("gaitlab-emg-{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    gaitlab::export::tables::write_dynamics(&out, &r).unwrap();
    gaitlab::export::tables::write_report(&out, &t, &r, &gaitlab::settings::Effective::defaults()).unwrap();
    for f in [
        "emg_envelopes.csv",
        "emg_agreement_sinmf.csv",
        "emg_agreement_ciams.csv",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    for cost in ["sinmf", "ciams"] {
        let a = &report["emg"][cost];
        assert!(
            a["mean_on_off"].is_number() && a["agreement"][0]["onset_lag_s"].is_number(),
            "{a}"
        );
        // The literature's min–max score beside ours, and the mean r of the channels.
        let rows = a["agreement"].as_array().unwrap();
        let r: Vec<f64> = rows.iter().filter_map(|g| g["r"].as_f64()).collect();
        let mean_r = r.iter().sum::<f64>() / r.len() as f64;
        assert!((a["mean_r"].as_f64().unwrap() - mean_r).abs() < 1e-12, "{a}");
        let mm: Vec<f64> = rows.iter().filter_map(|g| g["on_off_min_max"].as_f64()).collect();
        assert_eq!(mm.len(), rows.len());
        assert!(mm.iter().all(|x| (0.0..=1.0).contains(x)));
        let mean_mm = mm.iter().sum::<f64>() / mm.len() as f64;
        assert!((a["mean_on_off_min_max"].as_f64().unwrap() - mean_mm).abs() < 1e-12);
        eprintln!(
            "{cost}: on/off {:.3} (peak-normalised), {:.3} (min–max), mean r {:.3}",
            a["mean_on_off"].as_f64().unwrap(),
            mean_mm,
            mean_r
        );
    }
    assert!(
        report["emg"]["channels"].as_array().unwrap().len() == 10 && report["emg"]["settings"]["threshold"] == 0.25
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// Bad EMG input is refused with what is wrong: a mapping to an unknown muscle names it; a
/// recording shorter than the cycle gives both time ranges; the run goes on without EMG.
#[test]
fn bad_emg_input_is_named() {
    let Some(t) = rajagopal() else { return };
    let s = gaitlab::pipeline::Settings::for_trial(&t).unwrap();
    let run =
        |t: &gaitlab::trial::Trial| gaitlab::pipeline::run_in(&gaitlab::context::Context::silent(), t, &s).unwrap();
    let mut bad = t.clone();
    bad.emg
        .as_mut()
        .unwrap()
        .mapping
        .insert("SOL".into(), vec!["soleus_typo".into()]);
    let r = run(&bad);
    let w = r.warning_messages().join("\n");
    assert!(
        r.emg.is_none() && w.contains("'soleus_typo', which is not a model muscle"),
        "{w}"
    );
    let mut short = t.clone();
    for c in short.emg.as_mut().unwrap().channels.iter_mut() {
        c.values_v.truncate(1000); // 0.5 s of EMG
    }
    let r = run(&short);
    let w = r.warning_messages().join("\n");
    assert!(
        w.contains("covers 0.000–0.499 s, the analysed cycle 0.260–1.420 s"),
        "{w}"
    );
    assert!(r.dynamics.is_some(), "the run went on");
}

/// The Vicon full-body capture's EMG is read from the C3D's analog channels (the manifest's
/// `[emg]` without a file): the right-leg channels map by name and are compared, the left
/// ones are set aside, the footswitch-like "Pin" channels stay unmapped.
#[test]
fn the_vicon_emg_comes_from_the_c3d_analog_channels() {
    if shared_trials().is_none() {
        return;
    }
    let m = common::fixture("c3d-vicon-pig-fullbody-lower.toml");
    let t =
        gaitlab::trial::load_trial(&gaitlab::trial::TrialSource::resolve(&m).unwrap(), &Default::default()).unwrap();
    let rec = t.emg.as_ref().expect("EMG read");
    assert!(rec.channels.iter().any(|c| c.name == "R_TA") && rec.channels.iter().all(|c| !c.name.starts_with('F')));
    let r = gaitlab::pipeline::run_in(
        &gaitlab::context::Context::silent(),
        &t,
        &gaitlab::pipeline::Settings::for_trial(&t).unwrap(),
    )
    .unwrap();
    let e = r.emg.as_ref().expect("EMG analysed");
    let names: Vec<&str> = e.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["R_RF", "R_ST", "R_TA", "R_GL", "R_PE"]);
    assert_eq!(e.other_side, ["L_RF", "L_ST", "L_TA", "L_GL", "L_PE"]);
    assert!(e.unmapped.iter().any(|n| n == "Pin 1"));
    assert_eq!(e.agreement[0].agreement.len(), 5);
    // Shown: both sides' channels in the EMG view.
    assert_eq!(e.traces.len(), 10);
    let fig = gaitlab::plot::emg(&r, 5);
    assert!(
        fig.panels[0].title.starts_with("L_RF") && fig.panels[0].title.contains("(left)"),
        "{}",
        fig.panels[0].title
    );
}

/// The activations figure (TUI and SVG alike) overlays the EMG envelope of a mapped muscle.
#[test]
fn the_activation_figure_overlays_the_emg_envelope() {
    let Some(t) = rajagopal() else { return };
    let r = gaitlab::pipeline::run_in(
        &gaitlab::context::Context::silent(),
        &t,
        &gaitlab::pipeline::Settings::for_trial(&t).unwrap(),
    )
    .unwrap();
    let keys = gaitlab::plot::muscle_keys(&r);
    let soleus = keys.iter().position(|k| k == "soleus").unwrap();
    let fig = gaitlab::plot::activations(&r, &[soleus]);
    let labels: Vec<&str> = fig.panels[0].series.iter().map(|s| s.label.as_str()).collect();
    assert!(labels.contains(&"EMG SOL (÷ peak, t−50 ms)"), "{labels:?}");
    // The overlay is the EMG as scored: 50 ms (5 frames at 100 Hz) ahead of the frames'.
    let overlay = fig.panels[0]
        .series
        .iter()
        .find(|s| s.label.starts_with("EMG SOL ("))
        .unwrap();
    let sol = r
        .emg
        .as_ref()
        .unwrap()
        .channels
        .iter()
        .find(|c| c.name == "SOL")
        .unwrap();
    let m = r.motion.as_ref().unwrap();
    assert!(
        (m.times[1] - m.times[0] - 0.01).abs() < 1e-9,
        "the trial's markers are at 100 Hz"
    );
    let peak = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    let earlier = &sol.envelope[..sol.envelope.len() - 5];
    let shown: Vec<f64> = overlay.points[5..].iter().map(|p| p.1).collect();
    let (pe, ps) = (peak(earlier), peak(&shown));
    let worst = earlier
        .iter()
        .zip(&shown)
        .map(|(e, o)| (e / pe - o / ps).abs())
        .fold(0.0, f64::max);
    assert!(
        worst < 2e-3,
        "the envelope 5 frames earlier, normalised alike: off by {worst}"
    );
    let svg = gaitlab::export::svg::render(&fig).unwrap();
    assert!(
        svg.contains("EMG SOL") && svg.contains("SINMF on"),
        "the SVG legend names the EMG and the bars"
    );
    // The EMG figures are in the export set: one per channel, raw / band-passed / envelope.
    let all = gaitlab::plot::all_figures(&r);
    let emg: Vec<_> = all.iter().filter(|f| f.key.starts_with("emg_")).collect();
    assert_eq!(emg.len(), 10);
    assert_eq!(emg[0].panels.len(), 3);
    assert!(gaitlab::export::svg::render(emg[0]).unwrap().contains("band-passed"));
}

/// The older Vicon capture's EMG1–EMG16 carry no muscle in their labels: they map by the
/// C3D's ANALOG:DESCRIPTIONS ("Gastrocnemius", "Lateral Hamstrings" …) and take their side
/// from Motion Lab Systems' EMG:SIDE (L R L R …), read from a bare C3D without a manifest.
#[test]
fn the_older_vicon_emg_maps_by_description_and_declared_side() {
    let Some(shared) = shared_trials() else { return };
    let src = gaitlab::trial::TrialSource::resolve(&shared.join("c3d-vicon-pig-3fp/Vicon_analysis.c3d")).unwrap();
    let t = gaitlab::trial::load_trial(&src, &Default::default()).unwrap();
    let rec = t.emg.as_ref().expect("the C3D's voltage channels");
    assert!(!rec.declared);
    assert_eq!(rec.channels.len(), 16, "EMG1–EMG16; plate channels are not volts");
    assert_eq!(rec.channels[0].description, "Gastrocnemius");
    let keys: Vec<String> = [
        "med_gas", "lat_gas", "bifem_lh", "vas_lat", "vas_int", "iliacus", "psoas",
    ]
    .map(String::from)
    .to_vec();
    let times: Vec<f64> = (0..120).map(|k| 0.5 + k as f64 / 120.0).collect();
    let e = gaitlab::emg::envelopes(
        &gaitlab::data::Files::embedded(),
        rec,
        &times,
        &keys,
        &Default::default(),
    )
    .unwrap();
    let names: Vec<&str> = e.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["EMG2", "EMG4", "EMG6", "EMG8", "EMG10", "EMG12"]);
    assert!(e.channels.iter().all(|c| c.mapped_by == "description"));
    assert_eq!(e.channels[5].muscles, ["iliacus", "psoas"]);
    assert_eq!(e.other_side, ["EMG1", "EMG3", "EMG5", "EMG7", "EMG9", "EMG11"]);
    assert_eq!(e.unmapped, ["EMG13", "EMG14", "EMG15", "EMG16"]);
}

/// Deterministic noise in [−1, 1].
fn noise(k: usize) -> f64 {
    let x = (k as u64)
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((x >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

/// A CSV recording (mV), an MVC trial twice as strong (so the envelope is ≈ 0.5 MVC at its
/// peak), and the Hodges–Bui onset on a noisy burst: found within 40 ms of the true onset,
/// where the 0.25-of-peak threshold on a burst with a slow ramp is late.
#[test]
fn csv_emg_mvc_normalisation_and_hodges_bui_onsets() {
    let dir = std::env::temp_dir().join(format!("gaitlab-emg-csv-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rate = 1000.0;
    // Quiet 0–0.6 s, a burst that ramps from 0.6 s to full at 0.9 s, off at 1.4 s.
    let amp = |t: f64| {
        if (0.6..1.4).contains(&t) {
            0.05 + ((t - 0.6) / 0.3).min(1.0)
        } else {
            0.05
        }
    };
    let write = |name: &str, gain: f64| {
        let mut s = String::from("# synthetic EMG\ntime_s,SOL [mV]\n");
        for k in 0..2000 {
            let t = k as f64 / rate;
            s += &format!("{t:.4},{}\n", gain * amp(t) * noise(k));
        }
        let p = dir.join(name);
        std::fs::write(&p, s).unwrap();
        p
    };
    let (trial_csv, mvc_csv) = (write("walk.csv", 1.0), write("mvc.csv", 2.0));
    let (t0, channels) = gaitlab::trial::emg_csv::read(&trial_csv).unwrap();
    assert!((channels[0].rate_hz - 1000.0).abs() < 1e-6 && channels[0].values_v.iter().all(|v| v.abs() <= 1.06e-3));
    let (_, mvc) = gaitlab::trial::emg_csv::read(&mvc_csv).unwrap();
    let rec = gaitlab::trial::EmgRecording {
        path: trial_csv.clone(),
        start_time_s: t0,
        channels,
        mapping: Default::default(),
        mvc: vec![(mvc_csv, mvc)],
        declared: true,
    };
    let times: Vec<f64> = (0..160).map(|k| 0.2 + k as f64 / 100.0).collect();
    let keys = vec!["soleus".to_string()];
    let mut s = gaitlab::emg::EmgSettings::default();
    let e = gaitlab::emg::envelopes(&gaitlab::data::Files::embedded(), &rec, &times, &keys, &s).unwrap();
    let c = &e.channels[0];
    assert_eq!(c.normalised_to, "mvc");
    let peak = c.envelope.iter().copied().fold(0.0, f64::max);
    assert!((peak - 0.5).abs() < 0.05, "peak {peak} of MVC");
    let onset = |on: &[bool]| times[on.iter().position(|v| *v).unwrap()];
    let by_threshold = onset(&c.on);
    s.onset = gaitlab::emg::OnsetMethod::HodgesBui;
    let e = gaitlab::emg::envelopes(&gaitlab::data::Files::embedded(), &rec, &times, &keys, &s).unwrap();
    let by_hb = onset(&e.channels[0].on);
    assert!((by_hb - 0.6).abs() < 0.04, "Hodges–Bui onset {by_hb} s (true 0.6)");
    assert!(
        by_threshold > by_hb + 0.03,
        "threshold {by_threshold} s, Hodges–Bui {by_hb} s"
    );
    let off = times[e.channels[0].on.iter().rposition(|v| *v).unwrap()];
    assert!((off - 1.4).abs() < 0.04, "offset {off}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The manifest's `[emg]` processing keys and MVC file reach the settings; an unknown key is
/// named with its line.
#[test]
fn the_manifest_sets_emg_processing_and_mvc() {
    let Some(shared) = shared_trials() else { return };
    let dir = std::env::temp_dir().join(format!("gaitlab-emg-manifest-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let w = shared.join("opensim-rajagopal-walk");
    let body = |extra: &str| {
        format!(
            "name = \"w\"\n[subject]\nmass_kg = 85.0\n[markers]\nfile = \"{}\"\n[forces]\nfile = \"{}\"\n[emg]\nfile = \"{}\"\nmvc = [\"{}\"]\n{extra}",
            w.join("motion_capture_walk.trc").display(),
            w.join("grf_walk.mot").display(),
            w.join("emg_walk_raw.anc").display(),
            w.join("emg_walk_raw.anc").display(),
        )
    };
    let m = dir.join("w.toml");
    std::fs::write(&m, body("onset = \"hodges_bui\"\nthreshold = 0.3\n")).unwrap();
    let t =
        gaitlab::trial::load_trial(&gaitlab::trial::TrialSource::resolve(&m).unwrap(), &Default::default()).unwrap();
    let rec = t.emg.as_ref().unwrap();
    assert_eq!((rec.mvc.len(), rec.mvc[0].1.len()), (1, 28));
    let s = gaitlab::pipeline::Settings::for_trial(&t).unwrap();
    assert_eq!(
        (s.emg.threshold, s.emg.onset),
        (0.3, gaitlab::emg::OnsetMethod::HodgesBui)
    );
    std::fs::write(&m, body("onsett = \"x\"\n")).unwrap();
    let e = gaitlab::trial::load_trial(&gaitlab::trial::TrialSource::resolve(&m).unwrap(), &Default::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 11") && e.contains("onsett"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

//! The generated demo trial: the 16-segment model driven by a smooth normative walking
//! pattern (1.81 m, 75 kg, 100 Hz, a bit more than one stride), the 44 LBL markers placed
//! on its segments, and ground reactions for both feet computed from the whole-body
//! dynamics (single support: the whole-body wrench; double support: a smooth split), so
//! that the base residuals of the analysis are near zero. Deterministic for a given seed.

// The demo is generated from the embedded reference model: its joint names are those of
// data/model/joints.csv (checked when the tables load) and the gait phases it looks up are
// defined for every time, so these look-ups cannot fail.
#![allow(clippy::expect_used)]

use crate::error::{Error, Result};
use crate::kinematics::{REFERENCE_HEIGHT_M, clinical_coordinates};
use crate::math::{Mat3, Vec3};
use crate::model::{DriverTargets, ModelTables, ScaledModel};
use crate::multibody::drivers::rotation_zxy;
use crate::multibody::solve::{SolveSettings, solve_frame};
use crate::multibody::{Config, Constant, Fourier, TimeFunction};
use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::path::Path;
use std::sync::Arc;

/// Subject height (m).
pub(crate) const HEIGHT_M: f64 = 1.81;
/// Subject mass (kg).
pub(crate) const MASS_KG: f64 = 75.0;
/// Stride time (s), as in the thesis.
pub(crate) const STRIDE_S: f64 = 1.11;
/// Marker rate (Hz).
pub(crate) const MARKER_RATE_HZ: f64 = 100.0;
/// Ground-reaction rate (Hz).
pub(crate) const FORCE_RATE_HZ: f64 = 1000.0;
/// Time of the first right heel strike (s).
pub(crate) const FIRST_HEEL_STRIKE_S: f64 = 0.10;
/// Trial duration (s).
pub(crate) const DURATION_S: f64 = 1.35;
/// Event phases of the right foot (fraction of the stride from right heel strike).
pub(crate) const LEFT_TOE_OFF: f64 = 0.10;
pub(crate) const LEFT_HEEL_STRIKE: f64 = 0.50;
pub(crate) const RIGHT_TOE_OFF: f64 = 0.60;
/// Share of the total vertical load a foot takes at the instant of its heel strike (and
/// keeps until toe off): a small step, like the heel-strike transient, so that the load
/// never crosses the 20 N contact threshold gradually.
const MIN_SHARE: f64 = 0.04;

/// Options of `gaitlab demo`.
#[derive(Debug, Clone, Copy)]
pub struct DemoOptions {
    /// Gaussian marker noise (mm, per coordinate).
    pub noise_mm: f64,
    pub seed: u64,
    /// Recording length (s); `None` is the standard demo's [`DURATION_S`] (one stride and a
    /// bit). Longer recordings repeat the same periodic gait, walking on: a long-recording
    /// test and benchmark input (e.g. 600 s = 60 000 frames, ~540 strides).
    pub duration_s: Option<f64>,
}

/// Longest recording `gaitlab demo --duration` makes (s): one hour.
pub const MAX_DURATION_S: f64 = 3600.0;

impl Default for DemoOptions {
    fn default() -> Self {
        DemoOptions {
            noise_mm: 0.0,
            seed: 1,
            duration_s: None,
        }
    }
}

/// The files of a generated demo trial.
#[derive(Debug, Clone)]
pub struct DemoFiles {
    pub files: Vec<(String, String)>,
}

fn quintic(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
}

/// Fit a periodic series (N uniform samples over one period) with K harmonics.
fn fourier_fit(samples: &[f64], period: f64, k: usize, t0: f64, slope: f64) -> Fourier {
    let n = samples.len() as f64;
    let a0 = samples.iter().sum::<f64>() / n;
    let (mut cos, mut sin) = (Vec::new(), Vec::new());
    for h in 1..=k {
        let (mut a, mut b) = (0.0, 0.0);
        for (i, y) in samples.iter().enumerate() {
            let ang = 2.0 * PI * h as f64 * i as f64 / n;
            a += y * ang.cos();
            b += y * ang.sin();
        }
        cos.push(2.0 * a / n);
        sin.push(2.0 * b / n);
    }
    Fourier {
        period_s: period,
        a0,
        slope,
        cos,
        sin,
        t0,
    }
}

fn load_pattern() -> Result<BTreeMap<String, Vec<f64>>> {
    let (path, text) = crate::data::Data::process().files.read("demo/pattern.csv")?;
    let mut out = BTreeMap::new();
    for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.starts_with('#')).skip(1) {
        let mut f = line.split(',');
        let name = f.next().unwrap_or_default().to_string();
        let v: std::result::Result<Vec<f64>, _> = f.map(str::parse::<f64>).collect();
        let v = v.map_err(|_| Error::format(&path, format!("line {}", i + 1), "expected numbers"))?;
        if v.len() != 21 {
            return Err(Error::format(
                &path,
                format!("line {}", i + 1),
                format!("{} values, expected 21 (0..100 %)", v.len()),
            ));
        }
        out.insert(name, v);
    }
    Ok(out)
}

/// The demo model and its driver histories (angles and pelvis pose as functions of time).
pub struct DemoMotion {
    pub model: ScaledModel,
    pub targets: DriverTargets,
}

fn angle_target(pattern: &BTreeMap<String, Vec<f64>>, key: &str, shift: f64, sign: f64) -> Arc<dyn TimeFunction> {
    match pattern.get(key) {
        Some(v) => {
            let deg: Vec<f64> = v[..20].iter().map(|d| d * sign * PI / 180.0).collect();
            Arc::new(fourier_fit(&deg, STRIDE_S, 6, FIRST_HEEL_STRIKE_S + shift, 0.0))
        }
        None => Arc::new(Constant(0.0)),
    }
}

fn eval_vec(f: &[Arc<dyn TimeFunction>; 3], t: f64) -> Vec3 {
    Vec3::new(f[0].eval3(t).0, f[1].eval3(t).0, f[2].eval3(t).0)
}

/// Sole points (heel, metatarsal heads) of a foot, body frame.
fn sole_points(model: &ScaledModel, foot: usize) -> (Vec3, Vec3) {
    let t = &model.tables;
    let s = &t.segments[foot];
    let k = model.bodies[foot].length_factor;
    let heel = (Vec3::new(-0.06, 0.0, s.com_standing.z) - s.com_standing) * k;
    let toe = (Vec3::new(0.14, 0.0, s.com_standing.z) - s.com_standing) * k;
    (heel, toe)
}

/// Where on the stance foot the floor contact is (heel → metatarsal heads), 0..1.
fn anchor_share(stance_phase: f64) -> f64 {
    quintic((stance_phase - 0.15) / (0.70 - 0.15))
}

/// Right foot's share of the total ground reaction at stride phase φ (0 = right HS).
pub(crate) fn right_share(phi: f64) -> f64 {
    let p = phi.rem_euclid(1.0);
    if p < LEFT_TOE_OFF {
        MIN_SHARE + (1.0 - 2.0 * MIN_SHARE) * quintic(p / LEFT_TOE_OFF)
    } else if p < LEFT_HEEL_STRIKE {
        1.0
    } else if p < RIGHT_TOE_OFF {
        1.0 - MIN_SHARE - (1.0 - 2.0 * MIN_SHARE) * quintic((p - LEFT_HEEL_STRIKE) / (RIGHT_TOE_OFF - LEFT_HEEL_STRIKE))
    } else {
        0.0
    }
}

/// Stance phase of a foot (0..1 over its stance) at stride phase φ, or None in swing.
fn stance_phase(phi: f64, right: bool) -> Option<f64> {
    let p = if right {
        phi.rem_euclid(1.0)
    } else {
        (phi - LEFT_HEEL_STRIKE).rem_euclid(1.0)
    };
    (p < RIGHT_TOE_OFF).then_some(p / RIGHT_TOE_OFF)
}

fn horizontal(v: Vec3) -> Vec3 {
    Vec3::new(v.x, 0.0, v.z)
}

/// Build the demo model and motion.
pub fn motion() -> Result<DemoMotion> {
    let tables = ModelTables::process()?;
    let factor = HEIGHT_M / REFERENCE_HEIGHT_M;
    let model = ScaledModel::scaled(tables.clone(), &vec![factor; tables.segments.len()], MASS_KG);
    let pattern = load_pattern()?;
    let base_rotation: [Arc<dyn TimeFunction>; 3] = [
        angle_target(&pattern, "pelvis_tilt", 0.0, 1.0),
        angle_target(&pattern, "pelvis_list", 0.0, 1.0),
        angle_target(&pattern, "pelvis_rotation", 0.0, 1.0),
    ];
    let joints: Vec<Vec<Arc<dyn TimeFunction>>> = tables
        .joints
        .iter()
        .map(|j| {
            j.driven_axes
                .iter()
                .enumerate()
                .map(|(a, _)| {
                    let name = &j.dof_names[a];
                    let (key, shift) = match j.key.strip_prefix("l_") {
                        Some(rest) => (format!("r_{rest}_{name}"), 0.5 * STRIDE_S),
                        None => (format!("{}_{name}", j.key), 0.0),
                    };
                    angle_target(&pattern, &key, shift, j.dof_signs[a])
                })
                .collect()
        })
        .collect();
    let zero: Arc<dyn TimeFunction> = Arc::new(Constant(0.0));
    let mut targets = DriverTargets {
        base_position: [zero.clone(), zero.clone(), zero],
        base_rotation,
        joints,
    };
    let anchored = pelvis_trajectory(&model, &targets)?;
    design_gait(&model, &mut targets, &anchored)?;
    Ok(DemoMotion { model, targets })
}

/// Pelvis CoM trajectory that keeps the stance foot planted on the floor (rolling from
/// heel to metatarsal heads), blended between the feet in double support, then fitted by
/// a periodic series plus the walking progression.
fn pelvis_trajectory(model: &ScaledModel, targets: &DriverTargets) -> Result<Anchored> {
    let t = &model.tables;
    let (rf, lf) = (t.named.r_foot, t.named.l_foot);
    let per = 1110usize;
    let dt = STRIDE_S / per as f64;
    let cycles = 4;
    // Foot anchor point relative to the pelvis CoM, and the flat-foot heel→toe step on the floor.
    let foot_geom = |time: f64, foot: usize, share: f64| -> (Vec3, Vec3) {
        let a = rotation_zxy(&eval_vec(&targets.base_rotation, time));
        let q = model.forward_kinematics(&Vec3::zeros(), &a, &targets.joint_angles(t, time));
        let (heel, toe) = sole_points(model, foot);
        let pose = &q.poses[foot];
        let anchor = pose.point(&(heel + (toe - heel) * share));
        let fwd = horizontal(pose.a * (toe - heel));
        (anchor, fwd)
    };
    let mut p_hist = Vec::with_capacity(cycles * per + 1);
    // Start in left stance (from the previous stride) with the left anchor on the floor.
    let t_start = FIRST_HEEL_STRIKE_S;
    let mut x0: [Option<Vec3>; 2] = [None, None];
    {
        let sl = stance_phase(0.0, false).expect("left stance at right HS");
        let (fl, fwd) = foot_geom(t_start, lf, anchor_share(sl));
        let p0 = Vec3::new(0.0, -fl.y, 0.0);
        x0[1] = Some(horizontal(p0 + fl) - fwd * anchor_share(sl));
    }
    let mut prev_phase = [-1.0f64; 2];
    for i in 0..=cycles * per {
        let time = t_start + i as f64 * dt;
        let phi = i as f64 / per as f64;
        let w_r = right_share(phi);
        let mut pred = [None, None];
        for (s, foot, right) in [(0usize, rf, true), (1usize, lf, false)] {
            let Some(sp) = stance_phase(phi, right) else {
                x0[s] = None;
                prev_phase[s] = -1.0;
                continue;
            };
            let share = anchor_share(sp);
            let (anchor, fwd) = foot_geom(time, foot, share);
            if x0[s].is_none() || sp < prev_phase[s] {
                // Heel strike: the heel lands where it is, on the floor.
                let p_now = p_hist.last().copied().unwrap_or(Vec3::zeros());
                x0[s] = Some(horizontal(p_now + anchor) - fwd * share);
            }
            prev_phase[s] = sp;
            let target = x0[s].expect("set") + fwd * share;
            pred[s] = Some(target - anchor);
        }
        let p = match (pred[0], pred[1]) {
            (Some(r), Some(l)) => r * w_r + l * (1.0 - w_r),
            (Some(r), None) => r,
            (None, Some(l)) => l,
            (None, None) => return Err(Error::Numerical("demo: no foot on the ground".into())),
        };
        p_hist.push(p);
    }
    let a = (cycles - 1) * per;
    Ok(Anchored {
        dt,
        samples: p_hist[a..=a + per].to_vec(),
    })
}

/// The planted-feet pelvis path of the normative angles over one stride (from right HS).
struct Anchored {
    dt: f64,
    samples: Vec<Vec3>,
}

/// Leg DOF indices (joint, axis) corrected by the stance inverse kinematics.
fn leg_dofs(tables: &ModelTables, side: &str) -> Vec<(usize, usize)> {
    let mut v = Vec::new();
    for j in ["hip", "knee", "ankle"] {
        let ji = tables.joint(&format!("{side}_{j}")).expect("model joint");
        for a in 0..tables.joints[ji].driven_axes.len() {
            v.push((ji, a));
        }
    }
    v
}

/// Global pitch (rotation about Z) and yaw (about Y) of a foot frame.
fn pitch_yaw(a: &Mat3) -> (f64, f64) {
    let xi = a.column(0);
    (xi.y.atan2((xi.x * xi.x + xi.z * xi.z).sqrt()), (-xi.z).atan2(xi.x))
}

fn rot_y(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    Mat3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// Make the normative gait dynamically consistent: the whole-body CoM follows a linear
/// inverted pendulum over the centre of pressure under the planted feet, and the stance
/// legs' angles are corrected (least change from the normative ones) so that each stance
/// foot stays planted, rolling heel → forefoot; swing legs blend the corrections in and out.
fn design_gait(model: &ScaledModel, targets: &mut DriverTargets, anchored: &Anchored) -> Result<()> {
    let g = Gait::new(model, anchored);
    let normative = targets.joints.clone();
    // The normative leg angles as series, to add corrections to.
    let normative_series: Vec<Vec<Fourier>> = g
        .dofs
        .iter()
        .map(|d| {
            d.iter()
                .map(|&(ji, a)| {
                    let y: Vec<f64> = (0..g.per).map(|i| normative[ji][a].eval3(g.time_of(i)).0).collect();
                    fourier_fit(&y, STRIDE_S, 6, FIRST_HEEL_STRIKE_S, 0.0)
                })
                .collect()
        })
        .collect();
    // Nominal pelvis: the planted-feet path, smoothed (a start for the iteration).
    let mut current: Vec<Fourier> = (0..3)
        .map(|d| {
            let y: Vec<f64> = (0..g.per)
                .map(|i| anchored.samples[i][d] - g.speed[d] * i as f64 * g.dt)
                .collect();
            fourier_fit(&y, STRIDE_S, 4, FIRST_HEEL_STRIKE_S, g.speed[d])
        })
        .collect();
    let mut pelvis: Vec<Vec3> = g.sample(&current);
    let g = g.with_prints(targets, &pelvis);
    let rounds = 8;
    for round in 0..rounds {
        // 1. Stance inverse kinematics against the current pelvis path.
        let delta = [
            g.leg_correction(targets, &pelvis, 0),
            g.leg_correction(targets, &pelvis, 1),
        ];
        // 2. New leg targets: normative + correction, as periodic series.
        for s in 0..2 {
            for (k, &(ji, a)) in g.dofs[s].iter().enumerate() {
                let y: Vec<f64> = (0..g.per).map(|i| delta[s][i][k]).collect();
                targets.joints[ji][a] =
                    Arc::new(blend(&normative_series[s][k], &smooth_correction(&y), 0.5).scaled(2.0));
            }
        }
        // 3. Pelvis from the inverted pendulum over the planted-feet centre of pressure,
        //    half-way each round (the loop with the inverse kinematics converges); the last
        //    round ends with the inverse kinematics, so the feet stay planted.
        if round + 1 == rounds {
            break;
        }
        let series = g.pendulum_pelvis(targets, &pelvis);
        for (c, n) in current.iter_mut().zip(&series) {
            *c = blend(c, n, 0.5);
        }
        pelvis = g.sample(&current);
    }
    targets.base_position = [
        Arc::new(current[0].clone()),
        Arc::new(current[1].clone()),
        Arc::new(current[2].clone()),
    ];
    Ok(())
}

/// A leg correction's periodic series: it has kinks at heel strike and toe off, so a short
/// series with Lanczos σ-factors keeps the accelerations free of truncation ripple.
fn smooth_correction(y: &[f64]) -> Fourier {
    let mut corr = fourier_fit(y, STRIDE_S, 5, FIRST_HEEL_STRIKE_S, 0.0);
    let kmax = corr.cos.len() as f64 + 1.0;
    for (h, (c, sn)) in corr.cos.iter_mut().zip(corr.sin.iter_mut()).enumerate() {
        let x = PI * (h + 1) as f64 / kmax;
        let sigma = x.sin() / x;
        *c *= sigma;
        *sn *= sigma;
    }
    corr
}

/// What every step of [`design_gait`] shares: the model, the stride, the corrected leg
/// DOFs and the footprints.
struct Gait<'a> {
    model: &'a ScaledModel,
    per: usize,
    dt: f64,
    stride: Vec3,
    speed: Vec3,
    feet: [usize; 2],
    dofs: [Vec<(usize, usize)>; 2],
    anchored: &'a Anchored,
    hs_index: [usize; 2],
    /// Heel (x, 0, z) and heading of each foot's print.
    prints: [(Vec3, f64); 2],
}

impl<'a> Gait<'a> {
    fn new(model: &'a ScaledModel, anchored: &'a Anchored) -> Gait<'a> {
        let t = &model.tables;
        let per = anchored.samples.len() - 1;
        let stride = anchored.samples[per] - anchored.samples[0];
        Gait {
            model,
            per,
            dt: anchored.dt,
            stride,
            speed: stride / STRIDE_S,
            feet: [t.named.r_foot, t.named.l_foot],
            dofs: [leg_dofs(t, "r"), leg_dofs(t, "l")],
            anchored,
            hs_index: [0usize, (LEFT_HEEL_STRIKE * per as f64).round() as usize],
            prints: [(Vec3::zeros(), 0.0); 2],
        }
    }
    fn time_of(&self, i: usize) -> f64 {
        FIRST_HEEL_STRIKE_S + i as f64 * self.dt
    }
    fn sample(&self, c: &[Fourier]) -> Vec<Vec3> {
        (0..=self.per)
            .map(|i| {
                let t = self.time_of(i);
                Vec3::new(c[0].eval3(t).0, c[1].eval3(t).0, c[2].eval3(t).0)
            })
            .collect()
    }
    fn fk(&self, targets: &DriverTargets, p: &Vec3, time: f64) -> crate::multibody::Config {
        self.model.forward_kinematics(
            p,
            &rotation_zxy(&eval_vec(&targets.base_rotation, time)),
            &targets.joint_angles(&self.model.tables, time),
        )
    }
    /// Nominal footprints from the normative motion at each heel strike, made symmetric:
    /// the left print half a stride after the right one.
    fn with_prints(mut self, targets: &DriverTargets, pelvis: &[Vec3]) -> Gait<'a> {
        let mut prints = [(Vec3::zeros(), 0.0f64); 2];
        for s in 0..2 {
            let time = self.time_of(self.hs_index[s]);
            let q = self.fk(targets, &pelvis[self.hs_index[s]], time);
            let (heel, _) = sole_points(self.model, self.feet[s]);
            let hp = q.poses[self.feet[s]].point(&heel);
            let mid = self.fk(targets, &pelvis[self.hs_index[s]], time + 0.3 * STRIDE_S);
            let (_, yaw) = pitch_yaw(&mid.poses[self.feet[s]].a);
            prints[s] = (Vec3::new(hp.x, 0.0, hp.z), yaw);
        }
        let width = prints[0].0.z - prints[1].0.z;
        let mid_z = 0.5 * (prints[0].0.z + prints[1].0.z);
        prints[0].0.z = mid_z + 0.5 * width;
        prints[1].0 = Vec3::new(prints[0].0.x + 0.5 * self.stride.x, 0.0, mid_z - 0.5 * width);
        let yaw_mean = 0.5 * (prints[0].1 - prints[1].1);
        prints[0].1 = yaw_mean;
        prints[1].1 = -yaw_mean;
        self.prints = prints;
        self
    }
    /// Footprint of side s active at sample i (left stance at the start belongs to the
    /// previous stride).
    fn footprint(&self, s: usize, i: usize) -> Vec3 {
        let phi = i as f64 / self.per as f64;
        if s == 1 && phi < LEFT_HEEL_STRIKE {
            self.prints[1].0 - Vec3::new(self.stride.x, 0.0, 0.0)
        } else if s == 0 && phi >= 1.0 {
            self.prints[0].0 + Vec3::new(self.stride.x, 0.0, 0.0)
        } else {
            self.prints[s].0
        }
    }
    /// The point of contact under foot `s` at sample `i`, `share` of the way heel → toe.
    fn contact(&self, s: usize, i: usize, share: f64) -> Vec3 {
        let (_, yaw) = self.prints[s];
        self.footprint(s, i)
            + rot_y(yaw) * Vec3::new(0.20 * self.model.bodies[self.feet[s]].length_factor * share, 0.0, 0.0)
    }
    /// Leg `s`'s angle corrections per sample: the stance ones that plant the foot, the
    /// swing ones blended from toe off to the next heel strike.
    fn leg_correction(&self, targets: &DriverTargets, pelvis: &[Vec3], s: usize) -> Vec<Vec<f64>> {
        let per = self.per;
        let mut delta = vec![vec![0.0; self.dofs[s].len()]; per + 1];
        // Walk the stance from its heel strike.
        let start = self.hs_index[s];
        let n_stance = (RIGHT_TOE_OFF * per as f64).round() as usize;
        let mut stance_samples = Vec::new();
        for m in 0..=n_stance {
            let i = (start + m) % per;
            stance_samples.push((i, self.planted(targets, pelvis, s, start + m)));
        }
        let d_hs = stance_samples[0].1.clone();
        let d_to = stance_samples[stance_samples.len() - 1].1.clone();
        for (i, d) in &stance_samples {
            delta[*i] = d.clone();
        }
        let n_swing = per - n_stance;
        for m in 1..n_swing {
            let i = (start + n_stance + m) % per;
            let u = quintic(m as f64 / n_swing as f64);
            delta[i] = d_to.iter().zip(&d_hs).map(|(a, b)| a * (1.0 - u) + b * u).collect();
        }
        delta[per] = delta[0].clone();
        delta
    }
    /// The correction of leg `s`'s angles at stance sample `j` (from the stride's start)
    /// that puts its contact point on the print with the print's heading.
    fn planted(&self, targets: &DriverTargets, pelvis: &[Vec3], s: usize, j: usize) -> Vec<f64> {
        let (model, t, per) = (self.model, &self.model.tables, self.per);
        let i = j % per;
        let time = self.time_of(j);
        let phi = j as f64 / per as f64;
        let share = anchor_share(stance_phase(phi, s == 0).unwrap_or(1.0));
        // Samples past the end of the stride belong to the next one: one stride further.
        let p_here = pelvis[i] + Vec3::new(self.stride.x, 0.0, self.stride.z) * (j / per) as f64;
        let qn = self.fk(targets, &p_here, time);
        // Target orientation: the normative one, with the footprint's heading.
        let an = qn.poses[self.feet[s]].a;
        let (_, yaw_n) = pitch_yaw(&an);
        let r_target = rot_y(self.prints[s].1 - yaw_n) * an;
        let (heel, toe) = sole_points(model, self.feet[s]);
        let anchor_local = heel + (toe - heel) * share;
        let a_target = self.contact(s, j, share);
        let dofs = &self.dofs[s];
        let residual = |d: &[f64]| -> nalgebra::SVector<f64, 6> {
            let mut angles = targets.joint_angles(t, time);
            for (k, &(ji, a)) in dofs.iter().enumerate() {
                angles[ji][t.joints[ji].driven_axes[a]] += d[k];
            }
            let q = model.forward_kinematics(&p_here, &rotation_zxy(&eval_vec(&targets.base_rotation, time)), &angles);
            let pose = &q.poses[self.feet[s]];
            let pe = pose.point(&anchor_local) - a_target;
            let re =
                crate::multibody::euler::EulerParams::from_matrix(&(r_target.transpose() * pose.a)).rotation_vector();
            nalgebra::SVector::<f64, 6>::new(pe.x, pe.y, pe.z, re.x, re.y, re.z)
        };
        // Damped, weighted minimum-norm steps (Levenberg–Marquardt; the knee is the dearest
        // DOF to change, axial rotations the cheapest), ≤ 0.05 rad per DOF.
        let w: Vec<f64> = dofs
            .iter()
            .map(|&(ji, a)| {
                if t.joints[ji].key.ends_with("knee") {
                    0.3
                } else if t.joints[ji].dof_names[a].contains("rotation") {
                    2.0
                } else {
                    1.0
                }
            })
            .collect();
        // Start from the normative angles (on the flexed-knee branch), not from the previous
        // sample: near full extension the other branch is close.
        let mut d = vec![0.0; dofs.len()];
        for _ in 0..60 {
            let r0 = residual(&d);
            if r0.amax() < 1e-10 {
                break;
            }
            let n = d.len();
            let mut jac = nalgebra::DMatrix::zeros(6, n);
            for k in 0..n {
                let mut dp = d.clone();
                dp[k] += 1e-7;
                jac.set_column(k, &((residual(&dp) - r0) / 1e-7));
            }
            let mut jw = jac.clone();
            for k in 0..n {
                jw.column_mut(k).scale_mut(w[k].sqrt());
            }
            let jjt = &jw * jw.transpose() + nalgebra::DMatrix::identity(6, 6) * 1e-6;
            let Some(inv) = jjt.try_inverse() else { break };
            let mut step = -(jw.transpose() * inv * nalgebra::DVector::from_column_slice(r0.as_slice()));
            for k in 0..n {
                step[k] *= w[k].sqrt();
            }
            let scale = (0.05 / step.amax().max(1e-300)).min(1.0);
            for k in 0..n {
                d[k] += step[k] * scale;
            }
        }
        d
    }
    /// The pelvis path whose CoM follows a linear inverted pendulum over the planted feet's
    /// centre of pressure (the vertical: the planted-feet height, a little lower).
    fn pendulum_pelvis(&self, targets: &DriverTargets, pelvis: &[Vec3]) -> Vec<Fourier> {
        let (model, per) = (self.model, self.per);
        let mut cop = Vec::with_capacity(per);
        let mut off = Vec::with_capacity(per);
        let mut com_y = 0.0;
        for i in 0..per {
            let phi = i as f64 / per as f64;
            let q = self.fk(targets, &pelvis[i], self.time_of(i));
            let com = (0..model.bodies.len())
                .map(|b| q.poses[b].r * model.bodies[b].mass_kg)
                .sum::<Vec3>()
                / model.mass();
            off.push(com - pelvis[i]);
            com_y += com.y / per as f64;
            let w = right_share(phi);
            let mut c = Vec3::zeros();
            for (s, share_w) in [(0usize, w), (1usize, 1.0 - w)] {
                if share_w > 0.0 {
                    let sp = stance_phase(phi, s == 0).unwrap_or(1.0);
                    c += self.contact(s, i, anchor_share(sp)) * share_w;
                }
            }
            cop.push(c);
        }
        let w0sq = 9.81 / com_y;
        (0..3)
            .map(|d| {
                if d == 1 {
                    // The planted-feet height, a little lower so that the stance knee stays flexed.
                    let drop = 0.015;
                    let y: Vec<f64> = (0..per).map(|i| self.anchored.samples[i].y - drop).collect();
                    return fourier_fit(&y, STRIDE_S, 4, FIRST_HEEL_STRIKE_S, 0.0);
                }
                let y: Vec<f64> = (0..per)
                    .map(|i| cop[i][d] - self.speed[d] * i as f64 * self.dt)
                    .collect();
                let mut f = fourier_fit(&y, STRIDE_S, 20, FIRST_HEEL_STRIKE_S, self.speed[d]);
                for (n, (c, sn)) in f.cos.iter_mut().zip(f.sin.iter_mut()).enumerate() {
                    let wn = 2.0 * PI * (n + 1) as f64 / STRIDE_S;
                    let gain = w0sq / (w0sq + wn * wn);
                    *c *= gain;
                    *sn *= gain;
                }
                let o: Vec<f64> = off.iter().map(|v| v[d]).collect();
                let fo = fourier_fit(&o, STRIDE_S, 20, FIRST_HEEL_STRIKE_S, 0.0);
                f.a0 -= fo.a0;
                for n in 0..fo.cos.len() {
                    f.cos[n] -= fo.cos[n];
                    f.sin[n] -= fo.sin[n];
                }
                f
            })
            .collect()
    }
}

impl Fourier {
    /// Every coefficient times `k`.
    fn scaled(&self, k: f64) -> Fourier {
        Fourier {
            period_s: self.period_s,
            a0: self.a0 * k,
            slope: self.slope * k,
            cos: self.cos.iter().map(|c| c * k).collect(),
            sin: self.sin.iter().map(|c| c * k).collect(),
            t0: self.t0,
        }
    }
}

/// (1 − α) a + α b, coefficient by coefficient (series of equal period and phase).
fn blend(a: &Fourier, b: &Fourier, alpha: f64) -> Fourier {
    let n = a.cos.len().max(b.cos.len());
    let at = |v: &Vec<f64>, k: usize| v.get(k).copied().unwrap_or(0.0);
    Fourier {
        period_s: a.period_s,
        a0: (1.0 - alpha) * a.a0 + alpha * b.a0,
        slope: (1.0 - alpha) * a.slope + alpha * b.slope,
        cos: (0..n)
            .map(|k| (1.0 - alpha) * at(&a.cos, k) + alpha * at(&b.cos, k))
            .collect(),
        sin: (0..n)
            .map(|k| (1.0 - alpha) * at(&a.sin, k) + alpha * at(&b.sin, k))
            .collect(),
        t0: a.t0,
    }
}

/// Marker positions in body frames: the reference placement scaled, with the pelvis,
/// acromioclavicular and occipital markers placed so that the protocol's predictive
/// landmarks (Harrington HJC, GH offset, occipital offset) land on the model's joint centres.
pub(crate) fn marker_locals(model: &ScaledModel) -> Vec<(String, usize, Vec3)> {
    let t = &model.tables;
    let jc = |key: &str, distal: bool| {
        let j = t.joint(key).expect("model joint");
        if distal {
            model.joint_centres[j].1
        } else {
            model.joint_centres[j].0
        }
    };
    let k = model.bodies[t.base].length_factor;
    let mut out: Vec<(String, usize, Vec3)> = t
        .markers
        .iter()
        .map(|m| {
            let s = &t.segments[m.body];
            (
                m.name.clone(),
                m.body,
                (m.standing - s.com_standing) * model.bodies[m.body].length_factor,
            )
        })
        .collect();
    let mut set = |name: &str, v: Vec3| {
        if let Some(e) = out.iter_mut().find(|e| e.0 == name) {
            e.2 = v;
        }
    };
    // Harrington (2007) inverted for the model's hip centres (pelvis frame, mm).
    let h = jc("r_hip", false) * 1e3;
    let pw = (h.z - 7.3) / 0.33;
    let pd = 150.0 * k;
    let mid = Vec3::new(h.x + 0.24 * pd + 9.9, h.y + 0.30 * pw + 10.9, 0.0) * 1e-3;
    set("LT_RASIS", mid + Vec3::new(0.0, 0.0, pw / 2e3));
    set("LT_LASIS", mid - Vec3::new(0.0, 0.0, pw / 2e3));
    set("LT_RPSIS", mid + Vec3::new(-pd * 1e-3, 0.0, 0.045 * k));
    set("LT_LPSIS", mid + Vec3::new(-pd * 1e-3, 0.0, -0.045 * k));
    // Acromioclavicular markers 0.17·|RAC − LAC| above the glenohumeral centres.
    for (side, name) in [("r_shoulder", "RUA_AC"), ("l_shoulder", "LUA_AC")] {
        let gh = jc(side, false);
        set(name, gh + Vec3::new(0.0, 0.17 * 2.0 * gh.z.abs(), 0.0));
    }
    // Occipital markers 6 cm posterior and 7 cm above the occipital condyles.
    let nh = jc("neck_head", true);
    let occ = nh - Vec3::new(0.06, -0.07, 0.0);
    set("Head_ROccipital", occ + Vec3::new(0.0, 0.0, 0.055 * k));
    set("Head_LOccipital", occ - Vec3::new(0.0, 0.0, 0.055 * k));
    set("Head_Front", occ + Vec3::new(0.160 * k, 0.0, 0.0));
    out
}

struct Rng(u64);
impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545F4914F6CDD1D) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (2.0 * PI * v).cos()
    }
}

/// Consistent configuration, velocities and accelerations of the demo motion at time t.
pub(crate) fn state_at(
    dm: &DemoMotion,
    sys: &crate::multibody::system::System,
    time: f64,
) -> Result<(Config, nalgebra::DVector<f64>, nalgebra::DVector<f64>)> {
    let t = &dm.model.tables;
    let a = rotation_zxy(&eval_vec(&dm.targets.base_rotation, time));
    let q0 = dm.model.forward_kinematics(
        &eval_vec(&dm.targets.base_position, time),
        &a,
        &dm.targets.joint_angles(t, time),
    );
    let s = solve_frame(
        sys,
        &q0,
        time,
        &SolveSettings {
            analyze: false,
            ..Default::default()
        },
    )?;
    Ok((s.q, s.v, s.vdot))
}

/// Generate the demo trial files.
pub fn generate(opts: &DemoOptions) -> Result<DemoFiles> {
    let dm = motion()?;
    let model = &dm.model;
    let t = &model.tables;
    let sys = model.system(&dm.targets);
    let locals = marker_locals(model);
    let duration_s = opts.duration_s.unwrap_or(DURATION_S);
    if !(DURATION_S..=MAX_DURATION_S).contains(&duration_s) {
        return Err(Error::setting(
            "duration",
            format!("{duration_s} s: expected {DURATION_S}–{MAX_DURATION_S} s"),
        ));
    }
    let frames = (duration_s * MARKER_RATE_HZ).round() as usize + 1;
    let mut rng = Rng(opts.seed.wrapping_mul(0x9E3779B97F4A7C15) | 1);
    let mut marker_data: Vec<Vec<Vec3>> = vec![Vec::with_capacity(frames); locals.len()];
    let mut truth = String::new();
    truth.push_str(&format!(
        "# gaitlab demo truth: consistent coordinates of the generator (pelvis m, angles deg). Right heel strikes at {:.3} and {:.3} s, right toe off at {:.3} s\n",
        FIRST_HEEL_STRIKE_S,
        FIRST_HEEL_STRIKE_S + STRIDE_S,
        FIRST_HEEL_STRIKE_S + RIGHT_TOE_OFF * STRIDE_S
    ));
    let names = t.dof_names();
    truth.push_str(&format!("time_s,{}\n", names.join(",")));
    for k in 0..frames {
        let time = k as f64 / MARKER_RATE_HZ;
        let (q, _, _) = state_at(&dm, &sys, time)?;
        for (i, (_, body, local)) in locals.iter().enumerate() {
            let mut p = q.poses[*body].point(local);
            if opts.noise_mm > 0.0 {
                p += Vec3::new(rng.normal(), rng.normal(), rng.normal()) * (opts.noise_mm * 1e-3);
            }
            marker_data[i].push(p);
        }
        let c = clinical_coordinates(model, &q);
        truth.push_str(&format!(
            "{time:.3},{}\n",
            c.iter().map(|v| format!("{v:.12}")).collect::<Vec<_>>().join(",")
        ));
    }
    let labels: Vec<String> = locals.iter().map(|(n, _, _)| n.clone()).collect();
    let mut trc = Vec::new();
    crate::trial::trc::write(&mut trc, "demo.trc", MARKER_RATE_HZ, &labels, &marker_data)
        .map_err(|e| Error::io(Path::new("demo.trc"), e))?;
    // Ground reactions at 1 kHz.
    let samples = (duration_s * FORCE_RATE_HZ).round() as usize + 1;
    let (rf, lf) = (t.named.r_foot, t.named.l_foot);
    let mut cols = vec!["time".to_string()];
    for s in ["r", "l"] {
        for q in ["vx", "vy", "vz", "px", "py", "pz"] {
            cols.push(format!("ground_force_{s}_{q}"));
        }
        for q in ["x", "y", "z"] {
            cols.push(format!("ground_torque_{s}_{q}"));
        }
    }
    let mut rows: Vec<Vec<f64>> = Vec::with_capacity(samples);
    // The gait is periodic walking on: a stride later the reactions are the same, their
    // points moved by the stride's displacement. Long recordings reuse the first strides'
    // rows (a 10-minute demo in seconds, not minutes); `periodic_rows_match_direct` checks it.
    let period = (STRIDE_S * FORCE_RATE_HZ).round() as usize;
    let stride_shift = stride_displacement(&dm, &sys)?;
    for k in 0..samples {
        let time = k as f64 / FORCE_RATE_HZ;
        if k >= 2 * period {
            let mut row = rows[k - period].clone();
            row[0] = time;
            for s in 0..2 {
                if row[1 + 9 * s + 1] != 0.0 {
                    row[1 + 9 * s + 3] += stride_shift.x;
                    row[1 + 9 * s + 5] += stride_shift.z;
                }
            }
            rows.push(row);
            continue;
        }
        let phi = (time - FIRST_HEEL_STRIKE_S) / STRIDE_S;
        let (q, v, vd) = state_at(&dm, &sys, time)?;
        let (f, m) = crate::dynamics::whole_body_wrench(model, &q, &v, &vd, &Vec3::zeros());
        // Net COP on the floor (y = 0) and free moment.
        let c_net = Vec3::new(m.z / f.y, 0.0, -m.x / f.y);
        let tz = m.y - (c_net.z * f.x - c_net.x * f.z);
        let w = [right_share(phi), 1.0 - right_share(phi)];
        // Prescribed points under each foot (its rolling contact point), shifted together so
        // that the weighted COP is the net COP.
        let mut pres = [Vec3::zeros(); 2];
        for (s, foot, right) in [(0usize, rf, true), (1usize, lf, false)] {
            if let Some(sp) = stance_phase(phi, right) {
                let (heel, toe) = sole_points(model, foot);
                pres[s] = horizontal(q.poses[foot].point(&(heel + (toe - heel) * anchor_share(sp))));
            }
        }
        let e = c_net - (pres[0] * w[0] + pres[1] * w[1]);
        let mut row = vec![time];
        for s in 0..2 {
            if w[s] > 0.0 {
                let c = pres[s] + e;
                let fs = f * w[s];
                row.extend([fs.x, fs.y, fs.z, c.x, 0.0, c.z, 0.0, tz * w[s], 0.0]);
            } else {
                row.extend([0.0; 9]);
            }
        }
        rows.push(row);
    }
    let mut mot = Vec::new();
    crate::trial::mot::write_table(&mut mot, "demo_grf.mot", false, &cols, &rows)
        .map_err(|e| Error::io(Path::new("demo_grf.mot"), e))?;
    let cutoff = if opts.noise_mm > 0.0 {
        "6.0".to_string()
    } else {
        "\"none\"".to_string()
    };
    let manifest = format!(
        "# gaitlab demo trial, generated by `gaitlab demo` (noise {} mm, seed {}); do not edit by hand.\n\
         name = \"demo\"\n\n[subject]\nmass_kg = {MASS_KG:.1}\nheight_m = {HEIGHT_M}\n\n[markers]\nfile = \"demo.trc\"\nprotocol = \"lbl44\"\n\n\
         [forces]\nfile = \"demo_grf.mot\"\n\n\
         # Noise-free synthetic markers and exact ground reactions need no filtering;\n\
         # `--marker-cutoff` / `--force-cutoff` (or the TUI settings) override this.\n\
         [settings]\nmarker_cutoff_hz = {cutoff}\nforce_cutoff_hz = \"none\"\n\
         # The markers were made with the thesis' model, whose knees are hinges.\n\
         knee = \"hinge\"\n",
        opts.noise_mm, opts.seed
    );
    Ok(DemoFiles {
        files: vec![
            ("trial.toml".into(), manifest),
            ("demo.trc".into(), String::from_utf8_lossy(&trc).into_owned()),
            ("demo_grf.mot".into(), String::from_utf8_lossy(&mot).into_owned()),
            ("truth.csv".into(), truth),
        ],
    })
}

/// How far the body travels in one stride (m, lab axes).
fn stride_displacement(dm: &DemoMotion, sys: &crate::multibody::system::System) -> Result<Vec3> {
    let (q0, _, _) = state_at(dm, sys, FIRST_HEEL_STRIKE_S)?;
    let (q1, _, _) = state_at(dm, sys, FIRST_HEEL_STRIKE_S + STRIDE_S)?;
    // Any body travels the same: the first (the pelvis).
    Ok(q1.poses[0].r - q0.poses[0].r)
}

/// Write the demo trial into `dir` (each file atomically).
pub fn write(dir: &Path, opts: &DemoOptions) -> Result<Vec<std::path::PathBuf>> {
    let files = generate(opts)?;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut out = Vec::new();
    for (name, text) in files.files {
        let p = dir.join(name);
        crate::io::atomic_write(&p, text.as_bytes())?;
        out.push(p);
    }
    Ok(out)
}

//! Kinematic consistency (thesis §4.3): scale the model from the measured segments, place
//! joint centres and markers in the body frames, build driver histories (base pose and
//! relative Cardan angles), spline them, and solve positions, velocities and accelerations
//! frame by frame so that every constraint holds.

use crate::context::{Context, Stage};
use crate::error::{Error, Result};
use crate::math::{Mat3, Vec3, is_finite3};
use crate::model::{DriverTargets, ModelTables, ScaledModel, Workspace};
use crate::multibody::drivers::cardan_zxy;
use crate::multibody::solve::{Analyzer, FrameSolution, SolveSettings, solve_frame_with};
use crate::multibody::{Constant, TimeFunction};
use crate::protocol::measurement::MeasureOutput;
use crate::protocol::{Measured, Protocol};
use crate::signal::spline::CubicSpline;
use crate::warning::{Code, Warning};
use serde::Serialize;
use std::sync::Arc;

pub use crate::settings::{KinematicsSettings, KneeModel};

/// Scaled length of one segment.
#[derive(Debug, Clone, Serialize)]
pub struct SegmentScale {
    pub segment: String,
    pub length_m: f64,
    pub reference_m: f64,
    pub factor: f64,
    pub source: String,
}

/// Reference stature of the 50th-percentile model (m), used when nothing else scales a segment.
pub(crate) const REFERENCE_HEIGHT_M: f64 = 1.75;

/// A marker placed on a body of the model.
#[derive(Debug, Clone)]
pub struct ModelMarker {
    pub name: String,
    pub body: usize,
    /// Body-frame coordinates (m).
    pub local: Vec3,
}

/// The model calibrated to a subject and a protocol.
#[derive(Debug, Clone)]
pub struct Calibrated {
    pub model: ScaledModel,
    pub scales: Vec<SegmentScale>,
    /// Per segment: orientation per frame (locked segments follow their parent).
    pub frames: Vec<Vec<Mat3>>,
    /// Per segment: CoM per frame when measurable.
    pub com: Vec<Option<Vec<Vec3>>>,
    pub markers: Vec<ModelMarker>,
    pub locked: Vec<bool>,
    /// Rotation of each thigh frame about its long axis chosen by the knee-axis correction (deg).
    pub knee_axis_rotation_deg: Vec<(String, f64)>,
}

/// The rotation ψ of the thigh about its η axis that minimises Σ θ2² (knee ab/adduction)
/// over the frames (golden-section search in ±45°).
pub(crate) fn knee_axis_offset(thigh: &[Mat3], shank: &[Mat3]) -> f64 {
    let cost = |psi: f64| -> f64 {
        let r = crate::multibody::drivers::rotation_zxy(&Vec3::new(0.0, 0.0, psi));
        thigh
            .iter()
            .zip(shank)
            .filter(|(a, b)| a[(0, 0)].is_finite() && b[(0, 0)].is_finite())
            .map(|(a, b)| cardan_zxy(&((a * r).transpose() * b)).y.powi(2))
            .sum()
    };
    let (mut lo, mut hi) = (-std::f64::consts::FRAC_PI_4, std::f64::consts::FRAC_PI_4);
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut x1, mut x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
    let (mut f1, mut f2) = (cost(x1), cost(x2));
    for _ in 0..80 {
        if f1 < f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - g * (hi - lo);
            f1 = cost(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + g * (hi - lo);
            f2 = cost(x2);
        }
    }
    0.5 * (lo + hi)
}

fn nan_mat() -> Mat3 {
    Mat3::from_element(f64::NAN)
}

fn mean_finite(v: impl Iterator<Item = Vec3>) -> Option<Vec3> {
    let (s, n) = v
        .filter(is_finite3)
        .fold((Vec3::zeros(), 0usize), |(s, n), p| (s + p, n + 1));
    (n > 0).then(|| s / n as f64)
}

/// What scales and aligns the model besides the dynamic measurement.
#[derive(Debug, Clone, Copy)]
pub(crate) struct CalibrateOptions<'a> {
    /// Static trial measurement whose pose is the neutral posture (knees, ankles).
    pub neutral: Option<&'a Measured>,
    /// Correct the knee flexion axes for varus–valgus cross-talk.
    pub knee_axis_correction: bool,
    /// Per segment: (measured mean length, reference length), from the static trial when
    /// there is one, else from the dynamic trial.
    pub lengths: &'a [Option<(f64, f64)>],
    /// Where the lengths come from (for the report).
    pub length_source: &'a str,
    pub mass_kg: f64,
    pub height_m: Option<f64>,
    /// Give the knees gait2392's sliding centre.
    pub sliding_knees: bool,
}

/// Scale the model and place joint centres and markers from the measurement.
pub(crate) fn calibrate(
    tables: Arc<ModelTables>,
    m: &Measured,
    protocol: &crate::protocol::Protocol,
    o: &CalibrateOptions,
) -> Result<Calibrated> {
    let n = tables.segments.len();
    let frames = m.frames;
    let (factors, scales) = segment_factors(&tables, o.lengths, o.length_source, o.height_m);
    let mut model = ScaledModel::scaled(tables.clone(), &factors, o.mass_kg);
    model.height_m = o.height_m;
    // Effective frames: locked segments follow their parent.
    let mut eff: Vec<Vec<Mat3>> = vec![vec![nan_mat(); frames]; n];
    let mut locked = vec![false; n];
    let base = tables.base;
    eff[base] = m.segment_frames[base].clone().ok_or_else(|| {
        Error::Trial("the pelvis frame cannot be built from the markers (protocol segment 'pelvis')".into())
    })?;
    // Neutral alignment on the static trial: each distal frame is re-referenced so that the
    // standing pose has zero relative rotation (e.g. tibial torsion between the epicondyle
    // and malleolus axes, which a revolute knee cannot follow).
    let offsets = o
        .neutral
        .map(|st| neutral_offsets(&tables, st))
        .unwrap_or_else(|| vec![Mat3::identity(); n]);
    for &ji in &tables.tree_order {
        let j = &tables.joints[ji];
        match &m.segment_frames[j.distal] {
            Some(f) => eff[j.distal] = f.iter().map(|a| a * offsets[j.distal].transpose()).collect(),
            None => {
                locked[j.distal] = true;
                eff[j.distal] = eff[j.proximal].clone();
            }
        }
    }
    // Knee flexion axis: rotate each thigh frame about its long axis so that the knee's
    // ab/adduction varies least over the trial (Baker et al. 1999, "DynaKAD"): a misplaced
    // epicondyle axis turns knee flexion into apparent varus–valgus.
    let mut knee_axis_rotation_deg = Vec::new();
    if o.knee_axis_correction {
        for ji in [tables.named.r_knee, tables.named.l_knee] {
            let j = &tables.joints[ji];
            let key = &j.key;
            if locked[j.proximal] || locked[j.distal] {
                continue;
            }
            let psi = knee_axis_offset(&eff[j.proximal], &eff[j.distal]);
            let r = crate::multibody::drivers::rotation_zxy(&Vec3::new(0.0, 0.0, psi));
            for a in eff[j.proximal].iter_mut() {
                *a *= r;
            }
            knee_axis_rotation_deg.push((key.to_string(), psi.to_degrees()));
        }
    }
    let com = com_tracks(&tables, m, &eff, &locked, &factors);
    if com[base].is_none() {
        return Err(Error::Trial(
            "the pelvis CoM cannot be located: both hip joint centres are needed".into(),
        ));
    }
    place_joint_centres(&mut model, m, &eff, &com, o.sliding_knees)?;
    let markers = place_markers(&tables, m, protocol, &eff, &com, &locked)?;
    Ok(Calibrated {
        model,
        scales,
        frames: eff,
        com,
        markers,
        locked,
        knee_axis_rotation_deg,
    })
}

/// Each segment's scale factor (its measured length over the reference; the measured
/// segments' mean factor, else the height's, for the others) and how it was obtained.
fn segment_factors(
    tables: &ModelTables,
    lengths: &[Option<(f64, f64)>],
    length_source: &str,
    height_m: Option<f64>,
) -> (Vec<f64>, Vec<SegmentScale>) {
    let n = tables.segments.len();
    let measured_factors: Vec<f64> = lengths.iter().flatten().map(|(l, r)| l / r).collect();
    let fallback = if !measured_factors.is_empty() {
        measured_factors.iter().sum::<f64>() / measured_factors.len() as f64
    } else {
        height_m.map_or(1.0, |h| h / REFERENCE_HEIGHT_M)
    };
    let mut factors = vec![fallback; n];
    let mut scales = Vec::new();
    for (k, s) in tables.segments.iter().enumerate() {
        match lengths[k] {
            Some((l, r)) => {
                factors[k] = l / r;
                scales.push(SegmentScale {
                    segment: s.key.clone(),
                    length_m: l,
                    reference_m: r,
                    factor: l / r,
                    source: length_source.to_string(),
                });
            }
            None => scales.push(SegmentScale {
                segment: s.key.clone(),
                length_m: s.length_m * fallback,
                reference_m: s.length_m,
                factor: fallback,
                source: "mean factor of the measured segments".into(),
            }),
        }
    }
    (factors, scales)
}

/// Each unlocked segment's CoM track from its CoM-origin joint centres.
fn com_tracks(
    tables: &ModelTables,
    m: &Measured,
    eff: &[Vec<Mat3>],
    locked: &[bool],
    factors: &[f64],
) -> Vec<Option<Vec<Vec3>>> {
    let (n, frames) = (tables.segments.len(), m.frames);
    // CoM tracks from the CoM-origin joint centres.
    let mut com: Vec<Option<Vec<Vec3>>> = vec![None; n];
    for (k, s) in tables.segments.iter().enumerate() {
        if locked[k] {
            continue;
        }
        let origins: Option<Vec<&Vec<Vec3>>> = s.com_origin.iter().map(|&j| m.joint_centres[j].as_ref()).collect();
        let Some(origins) = origins else { continue };
        let offset = (s.com_standing - tables.com_origin_standing(k)) * factors[k];
        com[k] = Some(
            (0..frames)
                .map(|t| {
                    let o = origins.iter().map(|v| v[t]).sum::<Vec3>() / origins.len() as f64;
                    o + eff[k][t] * offset
                })
                .collect(),
        );
    }
    com
}

/// Joint centres in body frames: measured means where possible; sliding knees' centre in
/// the shank where the thigh point lies at each frame's flexion.
fn place_joint_centres(
    model: &mut ScaledModel,
    m: &Measured,
    eff: &[Vec<Mat3>],
    com: &[Option<Vec<Vec3>>],
    sliding_knees: bool,
) -> Result<()> {
    let tables = model.tables.clone();
    let frames = m.frames;
    // Joint centres in body frames: measured means where possible.
    for (ji, j) in tables.joints.iter().enumerate() {
        let Some(p) = &m.joint_centres[ji] else {
            continue;
        };
        for (side, body) in [(0, j.proximal), (1, j.distal)] {
            let Some(r) = &com[body] else { continue };
            if let Some(local) = mean_finite((0..frames).map(|t| eff[body][t].transpose() * (p[t] - r[t]))) {
                if side == 0 {
                    model.joint_centres[ji].0 = local;
                } else {
                    model.joint_centres[ji].1 = local;
                }
            }
        }
    }
    // Sliding knees: the measured knee centre is fixed in the thigh, so in the shank it is
    // where the thigh point s'_i + d(θ) lies at each frame's flexion θ.
    if sliding_knees {
        model.set_sliding_knees()?;
        let n = tables.named;
        for ji in [n.r_knee, n.l_knee] {
            let j = &tables.joints[ji];
            let (Some(slide), Some(p), Some(r)) = (model.slide_of(ji), &m.joint_centres[ji], &com[j.distal]) else {
                continue;
            };
            let local = mean_finite((0..frames).map(|t| {
                let (ai, aj) = (eff[j.proximal][t], eff[j.distal][t]);
                let th = crate::multibody::drivers::cardan_zxy(&(ai.transpose() * aj)).x;
                aj.transpose() * (p[t] + ai * slide.at(th).0 - r[t])
            }));
            if let Some(local) = local {
                model.joint_centres[ji].1 = local;
            }
        }
    }
    Ok(())
}

/// The protocol's markers in their segments' frames (mean over the frames).
fn place_markers(
    tables: &ModelTables,
    m: &Measured,
    protocol: &crate::protocol::Protocol,
    eff: &[Vec<Mat3>],
    com: &[Option<Vec<Vec3>>],
    locked: &[bool],
) -> Result<Vec<ModelMarker>> {
    let frames = m.frames;
    // Markers in body frames.
    let mut markers = Vec::new();
    for (name, body) in &protocol.file.markers {
        let b = tables
            .segment(body)
            .ok_or_else(|| Error::Trial(format!("protocol marker {name}: no model segment '{body}'")))?;
        let (Some(track), Some(r)) = (m.point(name), &com[b]) else {
            continue;
        };
        if locked[b] {
            continue;
        }
        if let Some(local) = mean_finite((0..frames).map(|t| eff[b][t].transpose() * (track[t] - r[t]))) {
            markers.push(ModelMarker {
                name: name.clone(),
                body: b,
                local,
            });
        }
    }
    Ok(markers)
}

/// Constant rotations R0_j (per segment) with Â_j = A_j R0_jᵀ giving Â_iᵀ Â_j = I in the
/// static pose (mean over its frames), computed down the tree.
pub(crate) fn neutral_offsets(tables: &ModelTables, st: &Measured) -> Vec<Mat3> {
    let n = tables.segments.len();
    let mut offsets = vec![Mat3::identity(); n];
    let mean_frame = |f: &Vec<Mat3>| -> Option<Mat3> {
        let v: Vec<&Mat3> = f.iter().filter(|a| a[(0, 0)].is_finite()).collect();
        (!v.is_empty())
            .then(|| crate::multibody::euler::orthonormalize(&(v.iter().copied().sum::<Mat3>() / v.len() as f64)))
    };
    let mut corrected: Vec<Option<Mat3>> = vec![None; n];
    corrected[tables.base] = st.segment_frames[tables.base].as_ref().and_then(mean_frame);
    for &ji in &tables.tree_order {
        let j = &tables.joints[ji];
        let raw = st.segment_frames[j.distal].as_ref().and_then(mean_frame);
        // Knees and ankles only: the universal elbow and wrist keep their anatomical axes
        // (their static pose is pronated), and hip and trunk angles stay anatomical.
        let aligned = j.key.ends_with("knee") || j.key.ends_with("ankle");
        match (corrected[j.proximal], raw) {
            (Some(ai), Some(aj)) if !aligned => corrected[j.distal] = Some(ai * (ai.transpose() * aj)),
            (Some(ai), Some(aj)) => {
                let r0 = ai.transpose() * aj;
                offsets[j.distal] = r0;
                corrected[j.distal] = Some(aj * r0.transpose());
            }
            (Some(ai), None) => corrected[j.distal] = Some(ai),
            _ => {}
        }
    }
    offsets
}

/// Driver histories sampled at the trial's frames (NaN where not measurable).
#[derive(Debug, Clone)]
pub struct Histories {
    pub rate_hz: f64,
    pub base_position: [Vec<f64>; 3],
    pub base_rotation: [Vec<f64>; 3],
    /// Per joint, per driven axis.
    pub joints: Vec<Vec<Vec<f64>>>,
}

fn unwrap(v: &mut [f64]) {
    let mut prev: Option<f64> = None;
    for x in v.iter_mut() {
        if !x.is_finite() {
            continue;
        }
        if let Some(p) = prev {
            while *x - p > std::f64::consts::PI {
                *x -= 2.0 * std::f64::consts::PI;
            }
            while *x - p < -std::f64::consts::PI {
                *x += 2.0 * std::f64::consts::PI;
            }
        }
        prev = Some(*x);
    }
}

/// Base pose and relative Cardan angles from the calibrated frames.
pub fn histories(c: &Calibrated, rate_hz: f64) -> Histories {
    let t = &c.model.tables;
    let frames = c.frames[0].len();
    let base = t.base;
    // `calibrate` refuses a model whose pelvis CoM cannot be located, so this is set.
    #[allow(clippy::expect_used)]
    let r = c.com[base].as_ref().expect("checked in calibrate");
    let mut bp = [vec![0.0; frames], vec![0.0; frames], vec![0.0; frames]];
    let mut br = [vec![0.0; frames], vec![0.0; frames], vec![0.0; frames]];
    for k in 0..frames {
        let a = cardan_zxy(&c.frames[base][k]);
        for d in 0..3 {
            bp[d][k] = r[k][d];
            br[d][k] = a[d];
        }
    }
    br.iter_mut().for_each(|v| unwrap(v));
    let joints = t
        .joints
        .iter()
        .map(|j| {
            let mut per_axis: Vec<Vec<f64>> = j
                .driven_axes
                .iter()
                .map(|&ax| {
                    (0..frames)
                        .map(|k| cardan_zxy(&(c.frames[j.proximal][k].transpose() * c.frames[j.distal][k]))[ax])
                        .collect()
                })
                .collect();
            per_axis.iter_mut().for_each(|v| unwrap(v));
            per_axis
        })
        .collect();
    Histories {
        rate_hz,
        base_position: bp,
        base_rotation: br,
        joints,
    }
}

fn spline_of(v: &[f64], rate: f64, what: &str) -> Result<Arc<dyn TimeFunction>> {
    let (x, y): (Vec<f64>, Vec<f64>) = v
        .iter()
        .enumerate()
        .filter(|(_, y)| y.is_finite())
        .map(|(k, y)| (k as f64 / rate, *y))
        .unzip();
    if x.is_empty() {
        return Err(Error::Trial(format!("{what}: no frame with data")));
    }
    if y.iter().all(|&a| a == y[0]) {
        return Ok(Arc::new(Constant(y[0])));
    }
    Ok(Arc::new(
        CubicSpline::new(&x, &y).map_err(|e| Error::Trial(format!("{what}: {e}")))?,
    ))
}

/// Splines of the histories (through the frames that have data).
pub fn targets(h: &Histories, tables: &ModelTables) -> Result<DriverTargets> {
    let r = h.rate_hz;
    let bp = [
        spline_of(&h.base_position[0], r, "pelvis x")?,
        spline_of(&h.base_position[1], r, "pelvis y")?,
        spline_of(&h.base_position[2], r, "pelvis z")?,
    ];
    let br = [
        spline_of(&h.base_rotation[0], r, "pelvis tilt")?,
        spline_of(&h.base_rotation[1], r, "pelvis list")?,
        spline_of(&h.base_rotation[2], r, "pelvis rotation")?,
    ];
    let joints = tables
        .joints
        .iter()
        .zip(&h.joints)
        .map(|(j, axes)| {
            axes.iter()
                .enumerate()
                .map(|(a, v)| spline_of(v, r, &format!("{} {}", j.key, j.dof_names[a])))
                .collect::<Result<Vec<_>>>()
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(DriverTargets {
        base_position: bp,
        base_rotation: br,
        joints,
    })
}

/// Per-frame quality of the consistent kinematics.
#[derive(Debug, Clone, Serialize)]
pub struct FrameQuality {
    pub frame: usize,
    pub time_s: f64,
    pub iterations: usize,
    pub phi_max: f64,
    pub velocity_residual: f64,
    pub acceleration_residual: f64,
    pub rank: Option<usize>,
    pub condition: Option<f64>,
    /// RMS distance between measured and model markers (m).
    pub marker_rms_m: Option<f64>,
}

/// The consistent motion over the analysed frames.
#[derive(Debug, Clone)]
pub struct Motion {
    /// The trial's calibration (shared by every cycle of the trial: one model per subject).
    pub calibrated: Arc<Calibrated>,
    /// The driver histories the frames were solved for.
    pub targets: DriverTargets,
    /// The constraint system of these targets, its layout and tree pattern (built once).
    pub workspace: Arc<Workspace>,
    /// Trial frame indices analysed.
    pub frames: Vec<usize>,
    pub times: Vec<f64>,
    pub cycle_pct: Vec<f64>,
    pub solutions: Vec<FrameSolution>,
    pub quality: Vec<FrameQuality>,
    /// Names of the 41 driven coordinates.
    pub dof_names: Vec<String>,
    /// Clinical coordinates per frame: base translations (m), angles (deg).
    pub coordinates: Vec<Vec<f64>>,
    /// Frames whose solve failed first (report.json `frames_excluded`).
    pub excluded: Vec<ExcludedFrame>,
}

impl Motion {
    /// Largest constraint violation over the analysed frames.
    pub fn max_constraint_violation(&self) -> f64 {
        self.quality.iter().map(|q| q.phi_max).fold(0.0, f64::max)
    }
    /// RMS error of each model marker over the analysed frames (m).
    pub fn marker_errors_m(&self, measured_markers: &dyn Fn(&str, usize) -> Option<Vec3>) -> Vec<(String, f64)> {
        self.calibrated
            .markers
            .iter()
            .filter_map(|mk| {
                let (mut sq, mut n) = (0.0, 0usize);
                for (i, &k) in self.frames.iter().enumerate() {
                    if let Some(m) = measured_markers(&mk.name, k) {
                        sq += (self.solutions[i].q.poses[mk.body].point(&mk.local) - m).norm_squared();
                        n += 1;
                    }
                }
                (n > 0).then(|| (mk.name.clone(), (sq / n as f64).sqrt()))
            })
            .collect()
    }

    /// RMS marker error over all analysed frames (m).
    pub fn rms_marker_error_m(&self) -> Option<f64> {
        let v: Vec<f64> = self.quality.iter().filter_map(|q| q.marker_rms_m).collect();
        (!v.is_empty()).then(|| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt())
    }
}

/// Clinical coordinates of a consistent configuration: pelvis CoM (m), pelvis angles and
/// joint angles (deg) with the signs of data/model/joints.csv.
pub(crate) fn clinical_coordinates(model: &ScaledModel, q: &crate::multibody::Config) -> Vec<f64> {
    let t = &model.tables;
    let mut out = Vec::with_capacity(41);
    let pb = &q.poses[t.base];
    out.extend(pb.r.iter().copied());
    let a = cardan_zxy(&pb.a);
    out.extend(a.iter().map(|x| x.to_degrees()));
    for j in &t.joints {
        let th = cardan_zxy(&(q.poses[j.proximal].a.transpose() * q.poses[j.distal].a));
        for (ax, sign) in j.driven_axes.iter().zip(&j.dof_signs) {
            out.push(sign * th[*ax].to_degrees());
        }
    }
    out
}

/// The frames to solve and their time base.
#[derive(Debug, Clone)]
pub struct Window {
    /// Trial frame indices (ascending).
    pub frames: Vec<usize>,
    pub rate_hz: f64,
    /// Analysed cycle (start, end) in s, for % of cycle.
    pub cycle: (f64, f64),
}

/// Solve the consistent kinematics at the frames of `window`.
pub fn consistent(
    c: Calibrated,
    targets: &DriverTargets,
    window: &Window,
    measured_markers: &dyn Fn(&str, usize) -> Option<Vec3>,
    settings: &SolveSettings,
    threads: usize,
    progress: &mut dyn FnMut(usize, usize) -> bool,
) -> Result<Motion> {
    let workspace = Arc::new(c.model.workspace(targets));
    let shared = Shared {
        calibrated: Arc::new(c),
        targets: targets.clone(),
        workspace,
    };
    solve_window(&shared, window, measured_markers, settings, threads, progress)
}

/// What every window of a trial shares: the calibrated model, its driver histories over
/// the whole trial, the constraint system. Built once per trial, so that analysing every
/// cycle costs what its own frames cost (not a calibration of the whole recording each).
#[derive(Clone)]
pub struct Shared {
    pub calibrated: Arc<Calibrated>,
    pub targets: DriverTargets,
    pub workspace: Arc<Workspace>,
}

impl Shared {
    /// A motion's shared part.
    pub fn of(m: &Motion) -> Shared {
        Shared {
            calibrated: m.calibrated.clone(),
            targets: m.targets.clone(),
            workspace: m.workspace.clone(),
        }
    }
}

/// Solve the consistent motion over `window` with a trial's shared calibration.
pub fn solve_window(
    shared: &Shared,
    window: &Window,
    measured_markers: &dyn Fn(&str, usize) -> Option<Vec3>,
    settings: &SolveSettings,
    threads: usize,
    progress: &mut dyn FnMut(usize, usize) -> bool,
) -> Result<Motion> {
    let (frames, rate_hz, cycle) = (window.frames.as_slice(), window.rate_hz, window.cycle);
    let (c, targets, workspace) = (shared.calibrated.clone(), &shared.targets, shared.workspace.clone());
    let model = &c.model;
    let (sys, pattern) = (&workspace.system, workspace.pattern.as_ref());
    let t = &model.tables;
    // Rank and condition are independent per frame: worker threads take them while this
    // thread solves the next frames.
    let newton = SolveSettings {
        analyze: false,
        ..*settings
    };
    let mut solutions: Vec<FrameSolution> = Vec::with_capacity(frames.len());
    let mut quality = Vec::with_capacity(frames.len());
    let mut excluded: Vec<ExcludedFrame> = Vec::new();
    std::thread::scope(|scope| -> Result<()> {
        let analyzer = settings.analyze.then(|| Analyzer::start(scope, threads));
        for (n, &k) in frames.iter().enumerate() {
            if !progress(n, frames.len()) {
                return Err(Error::Cancelled);
            }
            let time = k as f64 / rate_hz;
            // The drivers' own pose at this time (forward kinematics of the targets).
            let drivers_pose = || {
                let r = Vec3::new(
                    targets.base_position[0].eval3(time).0,
                    targets.base_position[1].eval3(time).0,
                    targets.base_position[2].eval3(time).0,
                );
                let a = crate::multibody::drivers::rotation_zxy(&Vec3::new(
                    targets.base_rotation[0].eval3(time).0,
                    targets.base_rotation[1].eval3(time).0,
                    targets.base_rotation[2].eval3(time).0,
                ));
                model.forward_kinematics(&r, &a, &targets.joint_angles(t, time))
            };
            let q0 = match solutions.last() {
                Some(prev) => prev.q.clone(),
                None => drivers_pose(),
            };
            // A frame that does not converge from the previous one is solved again from the
            // drivers' pose with more iterations; failing that it is excluded (the previous
            // frame's solution stands in, so the run goes on) and reported.
            let sol = match solve_frame_with(sys, pattern, &q0, time, &newton) {
                Ok(sol) => sol,
                Err(first) => {
                    let retry = SolveSettings {
                        max_iterations: newton.max_iterations * 4,
                        ..newton
                    };
                    match solve_frame_with(sys, pattern, &drivers_pose(), time, &retry) {
                        Ok(sol) => {
                            excluded.push(ExcludedFrame {
                                frame: k,
                                time_s: time,
                                reason: format!("{first}; solved again from the drivers' pose"),
                                excluded: false,
                            });
                            sol
                        }
                        Err(second) => match solutions.last() {
                            Some(prev) => {
                                excluded.push(ExcludedFrame {
                                    frame: k,
                                    time_s: time,
                                    reason: format!("{first}; again from the drivers' pose: {second}"),
                                    excluded: true,
                                });
                                prev.clone()
                            }
                            None => {
                                return Err(Error::Numerical(format!("frame {} ({time:.3} s): {second}", k + 1)));
                            }
                        },
                    }
                }
            };
            let mut sq = 0.0;
            let mut cnt = 0usize;
            for mk in &c.markers {
                if let Some(meas) = measured_markers(&mk.name, k) {
                    sq += (sol.q.poses[mk.body].point(&mk.local) - meas).norm_squared();
                    cnt += 1;
                }
            }
            quality.push(FrameQuality {
                frame: k,
                time_s: time,
                iterations: sol.iterations,
                phi_max: sol.phi_max,
                velocity_residual: sol.velocity_residual,
                acceleration_residual: sol.acceleration_residual,
                rank: None,
                condition: None,
                marker_rms_m: (cnt > 0).then(|| (sq / cnt as f64).sqrt()),
            });
            if let Some(a) = &analyzer {
                a.push(n, &sol.jacobian);
            }
            solutions.push(sol);
        }
        if let Some(a) = analyzer {
            let analysed = a.finish(frames.len());
            for ((q, s), r) in quality.iter_mut().zip(solutions.iter_mut()).zip(analysed) {
                (q.rank, q.condition) = (r.map(|r| r.0), r.map(|r| r.1));
                (s.rank, s.condition) = (q.rank, q.condition);
            }
        }
        Ok(())
    })?;
    let times: Vec<f64> = frames.iter().map(|&k| k as f64 / rate_hz).collect();
    let cycle_pct = times
        .iter()
        .map(|&x| 100.0 * (x - cycle.0) / (cycle.1 - cycle.0))
        .collect();
    let coordinates = solutions.iter().map(|s| clinical_coordinates(model, &s.q)).collect();
    Ok(Motion {
        dof_names: t.dof_names(),
        targets: targets.clone(),
        workspace,
        calibrated: c,
        frames: frames.to_vec(),
        times,
        cycle_pct,
        solutions,
        quality,
        coordinates,
        excluded,
    })
}

/// A frame whose constraint solve failed: solved again (`excluded` false) or left out, the
/// previous frame's solution standing in (`excluded` true).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ExcludedFrame {
    /// Trial frame index.
    pub frame: usize,
    pub time_s: f64,
    pub reason: String,
    pub excluded: bool,
}

/// The kinematics stage: calibrate the model on the protocol's measurement, build the
/// driver histories and solve the consistent motion over the analysed window.
pub fn stage(
    ctx: &Context,
    tables: Arc<ModelTables>,
    protocol: &Protocol,
    measure: &MeasureOutput,
    body: &crate::trial::Subject,
    window: &Window,
    s: &KinematicsSettings,
) -> Result<Motion> {
    let mut warnings = Vec::new();
    // Kinematics do not depend on the mass: without one the reference model's stands in, and
    // the pipeline runs no kinetics on it.
    let mass_kg = body.mass_kg.unwrap_or_else(|| tables.total_mass());
    let allowed = protocol.file.kinematics;
    let opts = CalibrateOptions {
        neutral: if s.static_alignment && allowed.static_alignment {
            measure.static_measured.as_ref()
        } else {
            None
        },
        knee_axis_correction: s.knee_axis_correction && allowed.knee_axis_correction,
        lengths: &measure.lengths,
        length_source: &measure.length_source,
        mass_kg,
        height_m: body.height_m,
        sliding_knees: s.knee == KneeModel::Sliding,
    };
    let calibrated = calibrate(tables.clone(), &measure.measured, protocol, &opts)?;
    for (knee, deg) in &calibrated.knee_axis_rotation_deg {
        if deg.abs() > 15.0 {
            warnings.push(Warning::new(
                Stage::Kinematics,
                Code::KneeAxisRotation,
                format!(
                    "{knee}: the thigh frame had to turn {deg:.0}° about its long axis to remove varus–valgus cross-talk; the knee markers or the thigh cluster are probably misplaced"
                ),
            ));
        }
    }
    let hist = histories(&calibrated, window.rate_hz);
    let targets = targets(&hist, &tables)?;
    let solve = SolveSettings {
        tol: s.tolerance,
        max_iterations: s.max_iterations,
        analyze: s.analyze,
    };
    let measured = &measure.measured;
    let measured_point =
        |name: &str, k: usize| -> Option<Vec3> { measured.point(name).map(|v| v[k]).filter(is_finite3) };
    let mut prog = |done: usize, total: usize| {
        ctx.tick(
            Stage::Kinematics,
            done,
            total,
            10,
            "solving positions, velocities, accelerations",
        )
    };
    let motion = consistent(
        calibrated,
        &targets,
        window,
        &measured_point,
        &solve,
        ctx.threads,
        &mut prog,
    )?;
    ctx.report(
        Stage::Kinematics,
        window.frames.len(),
        window.frames.len(),
        "kinematics consistent",
    );
    warnings.extend(plausibility(&motion, &measured_point)?);
    if !motion.excluded.is_empty() {
        let left_out = motion.excluded.iter().filter(|e| e.excluded).count();
        let times: Vec<String> = motion
            .excluded
            .iter()
            .take(8)
            .map(|e| format!("{:.3} s", e.time_s))
            .collect();
        warnings.push(Warning::new(
            Stage::Kinematics,
            Code::FramesExcluded,
            format!(
                "{} frame(s) did not solve from the previous one ({}{}): {} solved again from the drivers' pose, {left_out} left out (the previous frame stands in); report.json frames_excluded says why",
                motion.excluded.len(),
                times.join(", "),
                if motion.excluded.len() > 8 { ", …" } else { "" },
                motion.excluded.len() - left_out
            ),
        ));
    }
    ctx.warn_all(warnings);
    Ok(motion)
}

/// One row of data/qa/angle_ranges.csv.
#[derive(Debug, serde::Deserialize)]
struct AngleRange {
    coordinate: String,
    min_deg: f64,
    max_deg: f64,
    why: String,
}

/// A marker this far from its fitted segment (RMS over the cycle) is reported (m). Not 5 cm:
/// the hinge knee leaves Plug-in Gait heel markers 4–5 cm off on sound captures.
pub(crate) const MARKER_OFF_MODEL_M: f64 = 0.06;

/// Quick QA of a fitted motion: joint angles whose median over the cycle lies outside what
/// gait allows, and markers far from the fitted model — the signs of a misplaced or
/// mislabelled marker or a wrong subject measurement, which a result would otherwise hide.
pub(crate) fn plausibility(motion: &Motion, measured: &dyn Fn(&str, usize) -> Option<Vec3>) -> Result<Vec<Warning>> {
    let mut out = Vec::new();
    let ranges: Vec<AngleRange> = crate::model::read_csv(&motion.calibrated.model.tables.files, "qa/angle_ranges.csv")?;
    for r in &ranges {
        let Some(col) = motion.dof_names.iter().position(|d| *d == r.coordinate) else {
            continue;
        };
        let mut v: Vec<f64> = motion
            .coordinates
            .iter()
            .map(|c| c[col])
            .filter(|x| x.is_finite())
            .collect();
        if v.is_empty() {
            continue;
        }
        v.sort_by(f64::total_cmp);
        let median = v[v.len() / 2];
        if median < r.min_deg || median > r.max_deg {
            out.push(Warning::new(
                Stage::Kinematics,
                Code::ImplausibleAngle,
                format!(
                    "{} is {median:.0}° (median over the cycle; gait stays within {}…{}°): {}",
                    r.coordinate, r.min_deg, r.max_deg, r.why
                ),
            ));
        }
    }
    let mut far: Vec<(String, f64)> = motion
        .marker_errors_m(measured)
        .into_iter()
        .filter(|(_, e)| *e > MARKER_OFF_MODEL_M)
        .collect();
    if !far.is_empty() {
        far.sort_by(|a, b| b.1.total_cmp(&a.1));
        let list: Vec<String> = far.iter().map(|(n, e)| format!("{n} {:.0} mm", e * 1e3)).collect();
        out.push(Warning::new(
            Stage::Kinematics,
            Code::MarkerOffModel,
            format!(
                "{} marker(s) lie more than {:.0} mm (RMS) from the fitted model: {} — misplaced or mislabelled markers, a wrong subject measurement, or a joint the model cannot follow (its knee is a hinge)",
                far.len(),
                MARKER_OFF_MODEL_M * 1e3,
                list.join(", ")
            ),
        ));
    }
    Ok(out)
}

//! The vendor's own results as a check: a C3D written by Vicon Nexus (Plug-in Gait, CGM2)
//! carries the joint angles, moments and powers its model computed. They are mapped onto
//! gaitlab's conventions by data/vendor/plug-in-gait.csv (output, component, sign, scale to
//! degrees, N·m/kg, W/kg) and compared over the analysed cycle: angles over every frame,
//! moments and powers only while that side's foot is on a plate (outside the contacts the
//! vendor kinetics are often meaningless).

use crate::dynamics::inverse::Dynamics;
use crate::error::{Error, Result};
use crate::kinematics::Motion;
use crate::signal::Prepared;
use crate::trial::{ModelOutput, Side, Trial};
use serde::{Deserialize, Serialize};

/// A quantity compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Quantity {
    Angle,
    Moment,
    Power,
}

impl Quantity {
    /// Unit of the compared values.
    pub fn unit(self) -> &'static str {
        match self {
            Quantity::Angle => "deg",
            Quantity::Moment => "N·m/kg",
            Quantity::Power => "W/kg",
        }
    }
}

/// Clinical planes, in the order of gaitlab's components.
pub const PLANES: [&str; 3] = ["sagittal", "frontal", "transverse"];

/// One row of data/vendor/plug-in-gait.csv.
#[derive(Debug, Clone, Deserialize)]
pub struct MapRow {
    pub kind: Quantity,
    pub joint: String,
    pub plane: usize,
    pub output: String,
    pub component: String,
    pub sign: f64,
    pub scale: f64,
    pub frame: Axes,
}

impl MapRow {
    /// The output's component written: x 0, y 1, z (and a summed power, written in z) 2.
    pub fn component_index(&self) -> usize {
        match self.component.as_str() {
            "x" => 0,
            "y" => 1,
            _ => 2,
        }
    }
}

/// The vendor mapping (data/vendor/plug-in-gait.csv).
pub fn mapping(tables: &crate::model::ModelTables) -> Result<Vec<MapRow>> {
    crate::model::read_csv(&tables.files, "vendor/plug-in-gait.csv")
}

/// The axes gaitlab resolves its moment on for a comparison.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Axes {
    /// gaitlab's joint coordinate system (its own outputs).
    Jcs,
    /// The distal segment's frame: ζ (flexion), ξ, η (as Plug-in Gait outputs moments).
    Distal,
}

/// One vendor series mapped to gaitlab's conventions, at the analysed frames.
#[derive(Debug, Clone)]
pub struct VendorSeries {
    pub quantity: Quantity,
    /// Model joint index.
    pub joint: usize,
    /// 0 sagittal, 1 frontal, 2 transverse (0 for powers).
    pub plane: usize,
    /// The vendor output it comes from, e.g. "RKneeAngles.x".
    pub source: String,
    /// Axes of the vendor's moments.
    pub axes: Axes,
    /// Per analysed frame (NaN where the vendor has no value).
    pub values: Vec<f64>,
    /// The Plug-in Gait output (without a suffix) and component index it maps from, and
    /// the factor into gaitlab's convention (gaitlab = factor × vendor).
    pub output: String,
    pub component: usize,
    pub factor: f64,
}

/// The agreement of one series.
#[derive(Debug, Clone, Serialize)]
pub struct Agreement {
    pub quantity: Quantity,
    pub joint: String,
    pub side: String,
    pub plane: String,
    pub source: String,
    pub unit: String,
    /// Pearson correlation over the frames compared.
    pub r: f64,
    /// RMS difference (gaitlab − vendor).
    pub rms: f64,
    pub frames: usize,
    /// "cycle" for angles, "stance on a plate" for kinetics.
    pub window: String,
    /// The model compared: "multibody" (the thesis') or "segments" (Plug-in Gait's).
    pub model: String,
}

/// Vendor series of a trial's model outputs over the analysed frames (empty when the file
/// has none or the mapping does not apply).
/// `suffixes`: output-name suffixes preferred, in order, to the plain name (the protocol's
/// `vendor_output_suffixes`).
pub fn series(
    trial: &Trial,
    t: &crate::model::ModelTables,
    frames: &[usize],
    suffixes: &[String],
) -> Result<Vec<VendorSeries>> {
    let outputs = &trial.markers.outputs;
    if outputs.is_empty() {
        return Ok(Vec::new());
    }
    let rows = mapping(t)?;
    let mut out = Vec::new();
    for (i, row) in rows.iter().enumerate() {
        let at = || format!("data/vendor/plug-in-gait.csv line {}", i + 2);
        let joint = t
            .joint(&row.joint)
            .ok_or_else(|| Error::Trial(format!("{}: no model joint '{}'", at(), row.joint)))?;
        // "sum": x + y + z — Plug-in Gait writes the total power in z (Nexus), older
        // versions its three components.
        let c = match row.component.as_str() {
            "x" => Some(0),
            "y" => Some(1),
            "z" => Some(2),
            "sum" => None,
            o => {
                return Err(Error::Trial(format!(
                    "{}: component '{o}' (expected x, y, z or sum)",
                    at()
                )));
            }
        };
        let usable = |name: &str| {
            outputs
                .iter()
                .find(|o| o.name == name && o.values.iter().any(|v| v.iter().all(|x| x.is_finite())))
        };
        let Some(o): Option<&ModelOutput> = suffixes
            .iter()
            .find_map(|sfx| usable(&format!("{}{sfx}", row.output)))
            .or_else(|| usable(&row.output))
        else {
            continue;
        };
        let values = frames
            .iter()
            .map(|&k| {
                o.values
                    .get(k)
                    .map_or(f64::NAN, |v| row.sign * row.scale * c.map_or(v.x + v.y + v.z, |c| v[c]))
            })
            .collect();
        out.push(VendorSeries {
            quantity: row.kind,
            joint,
            plane: row.plane.min(2),
            source: format!("{}.{}", o.name, row.component),
            axes: row.frame,
            values,
            output: row.output.clone(),
            component: row.component_index(),
            factor: row.sign * row.scale,
        });
    }
    Ok(out)
}

/// gaitlab's value of a vendor series' quantity at every analysed frame.
pub fn ours(s: &VendorSeries, motion: &Motion, dynamics: Option<&Dynamics>) -> Option<Vec<f64>> {
    let t = &motion.calibrated.model.tables;
    let j = &t.joints[s.joint];
    match s.quantity {
        Quantity::Angle => {
            // The driven axis of this plane (a revolute knee has only flexion).
            let a = j.dof_names.get(s.plane)?;
            let col = motion.dof_names.iter().position(|d| *d == format!("{}_{a}", j.key))?;
            (s.plane < j.driven_axes.len()).then(|| motion.coordinates.iter().map(|c| c[col]).collect())
        }
        Quantity::Moment => {
            let d = dynamics?;
            Some(
                d.frames
                    .iter()
                    .zip(&motion.solutions)
                    .map(|(f, sol)| {
                        let l = &f.joints[s.joint];
                        let clinical = match s.axes {
                            Axes::Jcs => l.clinical,
                            Axes::Distal => {
                                // ζ, ξ, η of the distal frame in the places of the JCS axes.
                                let a = &sol.q.poses[j.distal].a;
                                let proj = crate::math::Vec3::new(
                                    a.column(2).dot(&l.moment),
                                    a.column(0).dot(&l.moment),
                                    a.column(1).dot(&l.moment),
                                );
                                crate::dynamics::inverse::clinical_moment(j, &proj)
                            }
                        };
                        clinical[s.plane] / d.body_mass_kg
                    })
                    .collect(),
            )
        }
        Quantity::Power => {
            let d = dynamics?;
            Some(
                d.frames
                    .iter()
                    .map(|f| f.joints[s.joint].power_w / d.body_mass_kg)
                    .collect(),
            )
        }
    }
}

/// One Plug-in Gait output computed by gaitlab.
#[derive(Debug, Clone)]
pub(crate) struct PigOutput {
    /// `RHipAngles`, `LKneeMoment`, …
    pub name: String,
    pub quantity: Quantity,
    /// [x, y, z] per analysed frame, in the vendor's units.
    pub values: Vec<[f64; 3]>,
}

/// gaitlab's angles, moments and powers as Plug-in Gait outputs: per output name
/// (`RHipAngles`, `LKneeMoment`, `RAnklePower`, …) its [x, y, z] per analysed frame in the
/// vendor's units (deg, N·mm/kg, W/kg) and signs — the inverse of the mapping
/// data/vendor/plug-in-gait.csv applies to read them. A component the mapping does not give
/// (the knee's ab/adduction and rotation: gaitlab's knee flexes only) is 0; a summed
/// power is written in z, as Nexus does.
pub(crate) fn as_plug_in_gait(motion: &Motion, dynamics: Option<&Dynamics>) -> Result<Vec<PigOutput>> {
    let t = &motion.calibrated.model.tables;
    let rows = mapping(t)?;
    let n = motion.frames.len();
    let mut out: Vec<PigOutput> = Vec::new();
    for (i, row) in rows.iter().enumerate() {
        let joint = t.joint(&row.joint).ok_or_else(|| {
            Error::Trial(format!(
                "data/vendor/plug-in-gait.csv line {}: no model joint '{}'",
                i + 2,
                row.joint
            ))
        })?;
        let s = VendorSeries {
            quantity: row.kind,
            joint,
            plane: row.plane.min(2),
            source: row.output.clone(),
            axes: row.frame,
            values: Vec::new(),
            output: row.output.clone(),
            component: row.component_index(),
            factor: row.sign * row.scale,
        };
        let Some(values) = ours(&s, motion, dynamics) else {
            continue;
        };
        let c = match row.component.as_str() {
            "x" => 0,
            "y" => 1,
            _ => 2,
        };
        let k = match out.iter().position(|o| o.name == row.output) {
            Some(k) => k,
            None => {
                out.push(PigOutput {
                    name: row.output.clone(),
                    quantity: row.kind,
                    values: vec![[0.0; 3]; n],
                });
                out.len() - 1
            }
        };
        for (f, v) in values.iter().enumerate() {
            out[k].values[f][c] = v / (row.sign * row.scale);
        }
    }
    Ok(out)
}

fn pearson_rms(a: &[f64], b: &[f64]) -> (f64, f64) {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb, mut sq) = (0.0, 0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma).powi(2);
        sbb += (y - mb).powi(2);
        sq += (x - y).powi(2);
    }
    (sab / (saa * sbb).sqrt(), (sq / n).sqrt())
}

/// Frames either side of a gap in a vendor kinetic output left out of the comparison.
pub(crate) const GAP_MARGIN_FRAMES: usize = 2;

/// Agreement of every vendor series with the multibody model's values.
pub fn compare(
    vendor: &[VendorSeries],
    motion: &Motion,
    dynamics: Option<&Dynamics>,
    prepared: &Prepared,
) -> Vec<Agreement> {
    let t = &motion.calibrated.model.tables;
    vendor
        .iter()
        .filter_map(|s| {
            let mine = ours(s, motion, dynamics)?;
            agreement(s, &mine, &motion.frames, t, prepared, "multibody")
        })
        .collect()
}

/// One series against a model's values over the analysed `frames`: angles over every
/// frame, kinetics while that side's foot is on a plate and away from the vendor's gaps.
pub(crate) fn agreement(
    s: &VendorSeries,
    mine: &[f64],
    frames: &[usize],
    t: &crate::model::ModelTables,
    prepared: &Prepared,
    model: &str,
) -> Option<Agreement> {
    let j = &t.joints[s.joint];
    let side = if j.key.starts_with("l_") {
        Side::Left
    } else {
        Side::Right
    };
    let kinetic = s.quantity != Quantity::Angle;
    let loaded = prepared.foot(side);
    // The vendor's kinetics beside a gap in its own output are differentiated across
    // it (spikes of 1 N·m/kg in Plug-in Gait's): those frames are not compared.
    let near_gap = |i: usize| {
        kinetic
            && (i.saturating_sub(GAP_MARGIN_FRAMES)..=(i + GAP_MARGIN_FRAMES).min(s.values.len() - 1))
                .any(|j| !s.values[j].is_finite())
    };
    let (a, b): (Vec<f64>, Vec<f64>) = mine
        .iter()
        .zip(&s.values)
        .zip(frames)
        .enumerate()
        .filter(|(i, ((x, y), k))| x.is_finite() && y.is_finite() && (!kinetic || loaded.loaded[**k]) && !near_gap(*i))
        .map(|(_, ((x, y), _))| (*x, *y))
        .unzip();
    if a.len() < 3 {
        return None;
    }
    let (r, rms) = pearson_rms(&a, &b);
    Some(Agreement {
        quantity: s.quantity,
        joint: j.key.trim_start_matches("r_").trim_start_matches("l_").to_string(),
        side: side.name().to_string(),
        plane: if s.quantity == Quantity::Power {
            "total".into()
        } else {
            PLANES[s.plane].into()
        },
        source: s.source.clone(),
        unit: s.quantity.unit().into(),
        r,
        rms,
        frames: a.len(),
        window: if kinetic { "stance on a plate" } else { "cycle" }.into(),
        model: model.into(),
    })
}

/// gaitlab's joint centre against the one the capture software stored (a C3D's derived
/// points: Vicon/pyCGM2 `RHJC`, `RKJC_CGM_2.4`, …; Motion Analysis Cortex `VRHI`, `VRKN`,
/// `VRAN`), over the analysed frames where both exist.
#[derive(Debug, Clone, Serialize)]
pub struct JointCentreAgreement {
    /// Model joint key (`r_knee`).
    pub joint: String,
    /// The vendor's point label.
    pub vendor_point: String,
    pub frames: usize,
    pub mean_mm: f64,
    pub max_mm: f64,
}

/// Every hip, knee and ankle centre the capture software stored, against gaitlab's.
pub(crate) fn joint_centres(trial: &Trial, motion: &Motion) -> Vec<JointCentreAgreement> {
    let model = &motion.calibrated.model;
    let mut out = Vec::new();
    for (ji, j) in model.tables.joints.iter().enumerate() {
        let Some((prefix, joint)) = j.key.split_once('_') else {
            continue;
        };
        let side = match prefix {
            "r" => 'R',
            "l" => 'L',
            _ => continue,
        };
        let Some(track) = crate::trial::points::vendor_centre(trial, side, joint) else {
            continue;
        };
        let sj = model.joint_centres[ji].1;
        let distances: Vec<f64> = motion
            .frames
            .iter()
            .zip(&motion.solutions)
            .filter_map(|(&f, sol)| {
                let v = track.positions.get(f)?;
                let pose = &sol.q.poses[j.distal];
                let ours = pose.r + pose.a * sj;
                let d = (ours - v).norm();
                d.is_finite().then_some(d * 1e3)
            })
            .collect();
        if distances.is_empty() {
            continue;
        }
        out.push(JointCentreAgreement {
            joint: j.key.clone(),
            vendor_point: track.name.clone(),
            frames: distances.len(),
            mean_mm: distances.iter().sum::<f64>() / distances.len() as f64,
            max_mm: distances.iter().cloned().fold(0.0, f64::max),
        });
    }
    out
}

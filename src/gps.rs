//! The Gait Profile Score and the Movement Analysis Profile (Baker et al. 2009, Gait Posture
//! 30:265–269): per kinematic variable, the Gait Variable Score is the RMS difference from the
//! normative mean over 51 points of the cycle (0, 2, … 100 %); a side's GPS is the RMS of its
//! nine GVS (data/session/gps_variables.csv). The overall GPS is the RMS of fifteen GVS: the
//! pelvis once (the left side's, as Baker et al. do: the pelvis is one segment) and the six
//! hip, knee, ankle and foot variables of each side.
//!
//! Computed per cycle (each on its own side's cycle, in the clinical convention of the
//! panel), for the mean curve of the cycles, and as the mean over cycles (the MAP's bars).

use crate::cycles::{SideCurves, TableKind};
use crate::error::{Error, Result};
use crate::normative::{Normative, PanelVariable};
use crate::trial::Side;
use serde::Serialize;
use std::collections::BTreeMap;

/// The 51 points of the definition: every other of the 101 normalised points.
pub const GPS_POINTS: usize = 51;

/// One of the nine variables.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GpsVariable {
    /// The clinical panel's variable (`pelvis_tilt`).
    pub variable: String,
    /// Its MAP label ("Pelvic Tilt").
    pub label: String,
    /// The pelvis: counted once in the overall GPS.
    pub pelvis: bool,
}

/// The nine variables (data/session/gps_variables.csv).
pub fn variables() -> Result<Vec<GpsVariable>> {
    let (path, text) = crate::data::Data::process().files.read("session/gps_variables.csv")?;
    let mut r = csv::Reader::from_reader(text.as_bytes());
    let mut out = Vec::new();
    for rec in r.records() {
        let rec = rec.map_err(|e| Error::Trial(format!("{}: {e}", path.display())))?;
        out.push(GpsVariable {
            variable: rec.get(0).unwrap_or("").to_string(),
            label: rec.get(1).unwrap_or("").to_string(),
            pelvis: rec.get(0).unwrap_or("").starts_with("pelvis"),
        });
    }
    Ok(out)
}

/// The scores of one cycle, of a mean curve, or the mean over cycles.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scores {
    /// Per variable of [`variables`], the GVS (deg); None when the curve or band is missing.
    pub gvs_deg: Vec<Option<f64>>,
    /// RMS of the GVS present (deg).
    pub gps_deg: Option<f64>,
}

impl Scores {
    fn of(gvs_deg: Vec<Option<f64>>) -> Scores {
        let present: Vec<f64> = gvs_deg.iter().flatten().copied().collect();
        let gps_deg = (!present.is_empty()).then(|| rms(&present));
        Scores { gvs_deg, gps_deg }
    }
    /// The variables present.
    pub fn count(&self) -> usize {
        self.gvs_deg.iter().flatten().count()
    }
}

/// One cycle's scores.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CycleScores {
    pub trial: String,
    pub cycle: String,
    pub scores: Scores,
}

/// The scores of one side.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SideScores {
    pub side: Side,
    pub cycles: Vec<CycleScores>,
    /// The GVS of the mean curve over the cycles.
    pub mean_curve: Scores,
    /// The mean over cycles of each GVS and of the GPS (the MAP's bars).
    pub cycles_mean: Scores,
    /// The SD over cycles of each GVS and of the GPS.
    pub cycles_sd: Scores,
}

/// The GPS of a set of cycles against a normative set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Gps {
    pub variables: Vec<GpsVariable>,
    /// Right, left (a side without cycles is absent).
    pub sides: Vec<SideScores>,
    /// Baker's overall GPS from the mean-over-cycles GVS (left pelvis, both legs).
    pub overall_deg: Option<f64>,
    /// Variables the normative set or the curves lack.
    pub missing: Vec<String>,
}

impl Gps {
    pub fn side(&self, side: Side) -> Option<&SideScores> {
        self.sides.iter().find(|s| s.side == side)
    }
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// The normative mean at the 51 points (linear between its own points).
fn normative_mean_51(n: &Normative, variable: &str) -> Option<Vec<f64>> {
    let b = n.band(TableKind::JointAngles, variable)?;
    if b.pct.len() < 2 {
        return None;
    }
    Some(
        (0..GPS_POINTS)
            .map(|k| {
                let x = 2.0 * k as f64;
                let i = b.pct.partition_point(|&p| p < x).clamp(1, b.pct.len() - 1);
                let (x0, x1) = (b.pct[i - 1], b.pct[i]);
                let w = if x1 > x0 {
                    ((x - x0) / (x1 - x0)).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                b.mean[i - 1] * (1.0 - w) + b.mean[i] * w
            })
            .collect(),
    )
}

/// The GVS of one 101-point curve (clinical convention) against a 51-point normative mean;
/// None when fewer than 46 of the 51 points (90 %) are finite.
pub fn gvs(curve: &[f64], norm: &[f64]) -> Option<f64> {
    let d: Vec<f64> = (0..GPS_POINTS)
        .filter_map(|k| {
            let x = *curve.get(2 * k)?;
            x.is_finite().then(|| x - norm[k])
        })
        .collect();
    (d.len() * 10 >= GPS_POINTS * 9).then(|| rms(&d))
}

/// The GPS of the joint-angle cycles of `curves` against `normative`.
pub fn compute(curves: &BTreeMap<(TableKind, Side), SideCurves>, normative: &Normative) -> Result<Gps> {
    let vars = variables()?;
    let panel = crate::normative::panel_variables()?;
    let norms: Vec<Option<Vec<f64>>> = vars.iter().map(|v| normative_mean_51(normative, &v.variable)).collect();
    let mut missing: Vec<String> = vars
        .iter()
        .zip(&norms)
        .filter(|(_, n)| n.is_none())
        .map(|(v, _)| format!("{}: not in the normative set", v.variable))
        .collect();
    let mut sides = Vec::new();
    for side in [Side::Right, Side::Left] {
        let Some(sc) = curves
            .get(&(TableKind::JointAngles, side))
            .filter(|s| !s.cycles.is_empty())
        else {
            continue;
        };
        let columns: Vec<Option<(usize, f64)>> = vars
            .iter()
            .map(|v| {
                let c = sc
                    .columns
                    .iter()
                    .position(|n| crate::cycles::column_variable(n) == v.variable)?;
                let sign = sign_of(&panel, &v.variable, side);
                Some((c, sign))
            })
            .collect();
        for (v, c) in vars.iter().zip(&columns) {
            if c.is_none() {
                missing.push(format!("{}: no {} curve", v.variable, side.name()));
            }
        }
        let curve = |vals: &[Vec<f64>], i: usize| -> Option<Vec<f64>> {
            let (c, sign) = columns[i]?;
            Some(vals[c].iter().map(|x| sign * x).collect())
        };
        let score = |vals: &[Vec<f64>]| {
            Scores::of(
                (0..vars.len())
                    .map(|i| gvs(&curve(vals, i)?, norms[i].as_ref()?))
                    .collect(),
            )
        };
        let cycles: Vec<CycleScores> = sc
            .cycles
            .iter()
            .map(|(trial, label, vals)| CycleScores {
                trial: trial.clone(),
                cycle: label.clone(),
                scores: score(vals),
            })
            .collect();
        let mean_curve = score(&sc.mean_sd().into_iter().map(|(m, _, _)| m).collect::<Vec<_>>());
        let (cycles_mean, cycles_sd) = over_cycles(&cycles, vars.len());
        sides.push(SideScores {
            side,
            cycles,
            mean_curve,
            cycles_mean,
            cycles_sd,
        });
    }
    let overall_deg = overall(&vars, &sides);
    Ok(Gps {
        variables: vars,
        sides,
        overall_deg,
        missing,
    })
}

fn sign_of(panel: &[PanelVariable], variable: &str, side: Side) -> f64 {
    panel
        .iter()
        .find(|p| p.table == TableKind::JointAngles && p.variable == variable)
        .map_or(1.0, |p| p.sign[side.index()])
}

/// Mean and SD over cycles of each GVS and of the GPS.
fn over_cycles(cycles: &[CycleScores], n: usize) -> (Scores, Scores) {
    let stats = |get: &dyn Fn(&Scores) -> Option<f64>| -> (Option<f64>, Option<f64>) {
        let v: Vec<f64> = cycles.iter().filter_map(|c| get(&c.scores)).collect();
        if v.is_empty() {
            return (None, None);
        }
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let sd = if v.len() > 1 {
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
        } else {
            0.0
        };
        (Some(m), Some(sd))
    };
    let per: Vec<(Option<f64>, Option<f64>)> = (0..n).map(|i| stats(&|s: &Scores| s.gvs_deg[i])).collect();
    let gps = stats(&|s: &Scores| s.gps_deg);
    (
        Scores {
            gvs_deg: per.iter().map(|p| p.0).collect(),
            gps_deg: gps.0,
        },
        Scores {
            gvs_deg: per.iter().map(|p| p.1).collect(),
            gps_deg: gps.1,
        },
    )
}

/// Baker's overall GPS: the pelvis of the left side (the right's when there is no left), the
/// other variables of both sides, from the mean-over-cycles GVS.
fn overall(vars: &[GpsVariable], sides: &[SideScores]) -> Option<f64> {
    let pelvis_side = sides.iter().find(|s| s.side == Side::Left).or_else(|| sides.first())?;
    let mut v = Vec::new();
    for (i, var) in vars.iter().enumerate() {
        if var.pelvis {
            v.extend(pelvis_side.cycles_mean.gvs_deg[i]);
        } else {
            v.extend(sides.iter().filter_map(|s| s.cycles_mean.gvs_deg[i]));
        }
    }
    (!v.is_empty()).then(|| rms(&v))
}

/// gps.csv: one row per cycle, then per side the mean curve's and the mean over cycles'
/// scores, then the overall GPS; `model` says whose curves (segments, multibody).
pub fn write_csv(path: &std::path::Path, g: &Gps, model: &str) -> Result<()> {
    let mut header = vec!["trial".to_string(), "side".into(), "cycle".into()];
    header.extend(g.variables.iter().map(|v| format!("{}_gvs_deg", v.variable)));
    header.extend(["gps_deg".to_string(), "variables".into(), "model".into()]);
    let f = |x: Option<f64>| x.map_or(String::new(), |x| format!("{x:.4}"));
    let row = |trial: &str, side: &str, cycle: &str, s: &Scores| {
        let mut r = vec![trial.to_string(), side.to_string(), cycle.to_string()];
        r.extend(s.gvs_deg.iter().map(|x| f(*x)));
        r.extend([f(s.gps_deg), s.count().to_string(), model.to_string()]);
        r
    };
    let mut rows = Vec::new();
    for s in &g.sides {
        for c in &s.cycles {
            rows.push(row(&c.trial, s.side.name(), &c.cycle, &c.scores));
        }
        rows.push(row("all", s.side.name(), "mean_curve", &s.mean_curve));
        rows.push(row("all", s.side.name(), "mean_of_cycles", &s.cycles_mean));
        rows.push(row("all", s.side.name(), "sd_of_cycles", &s.cycles_sd));
    }
    let mut last = vec!["all".to_string(), "overall".into(), "mean_of_cycles".into()];
    last.extend(g.variables.iter().map(|_| String::new()));
    last.extend([f(g.overall_deg), String::new(), model.to_string()]);
    rows.push(last);
    let h: Vec<&str> = header.iter().map(String::as_str).collect();
    crate::export::cycles::write_string_csv(path, &h, rows.into_iter())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gvs_is_the_rms_over_51_points_and_a_constant_offset_is_its_own_score() {
        let norm: Vec<f64> = (0..GPS_POINTS).map(|k| (k as f64 * 0.2).sin() * 10.0).collect();
        // A curve 3° above the norm at every even point, wild at the odd ones (not sampled).
        let curve: Vec<f64> = (0..101)
            .map(|i| if i % 2 == 0 { norm[i / 2] + 3.0 } else { 1e3 })
            .collect();
        assert!((gvs(&curve, &norm).unwrap() - 3.0).abs() < 1e-12);
        let mut gappy = curve.clone();
        for x in gappy.iter_mut().take(12) {
            *x = f64::NAN;
        }
        assert_eq!(gvs(&gappy, &norm), None, "6 of 51 points missing");
        let s = Scores::of(vec![Some(3.0), Some(4.0), None]);
        assert!((s.gps_deg.unwrap() - 12.5f64.sqrt()).abs() < 1e-12);
        assert_eq!(s.count(), 2);
    }
}

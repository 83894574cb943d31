//! Signal processing: gap filling, zero-lag Butterworth filtering, splines, force
//! resampling, contacts, events and the analysed cycle. [`prepare`] is the pipeline stage.

pub mod butterworth;
pub mod cycles;
pub mod events;
pub mod gaps;
pub mod iir;
pub mod qa;
pub mod resample;
pub mod spatiotemporal;
pub mod spline;

use crate::context::Context;
use crate::context::Stage;
use crate::error::{Error, Result};
use crate::math::{Vec3, is_finite3, nan3};
use crate::trial::{CycleRequest, Event, MarkerData, MarkerTrack, Side, Trial};
use crate::warning::{Code, Warning};
use butterworth::LowPass;
use events::{Contact, Cycle};
use gaps::GapReport;

pub use crate::settings::SignalSettings;

/// A marker after gap filling and filtering.
#[derive(Debug, Clone)]
pub struct PreparedMarker {
    pub name: String,
    /// As read (m, ISB lab frame, NaN gaps).
    pub raw: Vec<Vec3>,
    /// Gap-filled and low-pass filtered; NaN where the gap was too long to fill.
    pub filtered: Vec<Vec3>,
    pub gaps: GapReport,
}

/// The ground reaction on one foot, at the marker rate.
#[derive(Debug, Clone)]
pub struct FootLoad {
    /// Force on the foot (N, global).
    pub force: Vec<Vec3>,
    /// Centre of pressure (m, global); NaN while unloaded.
    pub cop: Vec<Vec3>,
    /// Free moment about the vertical at the COP (N·m).
    pub free_moment: Vec<f64>,
    /// Above the contact threshold.
    pub loaded: Vec<bool>,
}

impl FootLoad {
    fn zeros(n: usize) -> FootLoad {
        FootLoad {
            force: vec![Vec3::zeros(); n],
            cop: vec![nan3(); n],
            free_moment: vec![0.0; n],
            loaded: vec![false; n],
        }
    }
}

/// A plate's filtered wrench at its own rate.
#[derive(Debug, Clone)]
pub struct PreparedPlate {
    pub name: String,
    pub rate_hz: f64,
    pub start_time_s: f64,
    pub force: Vec<Vec3>,
    pub moment: Vec<Vec3>,
    pub origin: Vec3,
}

/// The output of the signal stage.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub settings: SignalSettings,
    pub rate_hz: f64,
    pub frames: usize,
    pub markers: Vec<PreparedMarker>,
    pub plates: Vec<PreparedPlate>,
    pub contacts: Vec<Contact>,
    /// Force-plate and file events, merged, and the markers' where those leave a foot
    /// without (see [`cycles::with_kinematic`]).
    pub events: Vec<Event>,
    /// Every complete cycle of each foot.
    pub cycles: Vec<cycles::GaitCycle>,
    /// Their spatiotemporal parameters, in the same order.
    pub spatiotemporal: Vec<spatiotemporal::Spatiotemporal>,
    /// Over ground or on a treadmill, and the direction of progression.
    pub walk: spatiotemporal::Walk,
    /// Ground reaction per foot at the marker rate: [right, left].
    pub feet: [FootLoad; 2],
    pub cycle: Option<Cycle>,
    /// Capture QA findings (marker spikes, swaps, rigidity, gaps filled; force NaN,
    /// offsets, clipping, contacts), with what was done about each.
    pub qa: Vec<qa::Finding>,
}

impl Prepared {
    /// Filtered marker by name.
    pub fn marker(&self, name: &str) -> Option<&PreparedMarker> {
        self.markers.iter().find(|m| m.name == name)
    }
    /// Foot load of one side.
    pub fn foot(&self, side: Side) -> &FootLoad {
        &self.feet[if side == Side::Right { 0 } else { 1 }]
    }
    /// Frames of the analysed cycle and its (start, end) in s.
    pub fn cycle_frames(&self) -> Result<(Vec<usize>, (f64, f64))> {
        let c = self
            .cycle
            .as_ref()
            .ok_or_else(|| Error::Trial("no cycle to analyse (see `gaitlab check`)".into()))?;
        // The frames bracketing the events, as every cycle's own window (so the analysed
        // cycle's per-frame results are also its normalised curves).
        Ok((self.frames_bracketing(c.start_s, c.end_s), (c.start_s, c.end_s)))
    }
    /// The frames from the last at or before `start_s` to the first at or after `end_s`
    /// (within the recording), so 0 and 100 % of a cycle lie between samples.
    pub fn frames_bracketing(&self, start_s: f64, end_s: f64) -> Vec<usize> {
        let last = self.frames.saturating_sub(1);
        let a = ((start_s * self.rate_hz + 1e-6).floor().max(0.0) as usize).min(last);
        let b = ((end_s * self.rate_hz - 1e-6).ceil().max(0.0) as usize).min(last);
        (a..=b).collect()
    }
    /// Frame index nearest to time `t`.
    pub fn frame_at(&self, t: f64) -> usize {
        ((t * self.rate_hz).round().max(0.0) as usize).min(self.frames.saturating_sub(1))
    }
}

/// The ground reaction on each foot at `times` (s from the first marker frame): every
/// plate's load inside a contact assigned to that foot (50 ms either side: the filtered load
/// spreads a little beyond the raw contact), summed about the floor (the plates' mean
/// height), with the COP on the floor and the free moment about the vertical; zero (COP
/// NaN) at or below `threshold_n` vertical.
pub(crate) fn foot_loads(
    plates: &[PreparedPlate],
    contacts: &[Contact],
    times: &[f64],
    threshold_n: f64,
) -> [FootLoad; 2] {
    let n = times.len();
    let mut feet = [FootLoad::zeros(n), FootLoad::zeros(n)];
    let floor = if plates.is_empty() {
        0.0
    } else {
        plates.iter().map(|p| p.origin.y).sum::<f64>() / plates.len() as f64
    };
    let o = Vec3::new(0.0, floor, 0.0);
    for (k, &t) in times.iter().enumerate() {
        let mut sum = [(Vec3::zeros(), Vec3::zeros()); 2];
        for (pi, p) in plates.iter().enumerate() {
            let Some(c) = contacts
                .iter()
                .find(|c| c.plate == pi && c.foot.is_some() && t >= c.start_s - 0.05 && t <= c.end_s + 0.05)
            else {
                continue;
            };
            let side = if c.foot == Some(Side::Right) { 0 } else { 1 };
            let f = resample::linear_vec3(p.start_time_s, p.rate_hz, &p.force, t);
            let m = resample::linear_vec3(p.start_time_s, p.rate_hz, &p.moment, t);
            if !is_finite3(&f) {
                continue;
            }
            sum[side].0 += f;
            sum[side].1 += m + (p.origin - o).cross(&f);
        }
        for side in 0..2 {
            let (f, m) = sum[side];
            if f.y > threshold_n {
                feet[side].force[k] = f;
                feet[side].cop[k] = events::cop(&o, &f, &m);
                feet[side].free_moment[k] = events::free_moment(&f, &m);
                feet[side].loaded[k] = true;
            }
        }
    }
    feet
}

/// The feet's loads at the marker rate from the plates as recorded (QA-repaired, not
/// low-pass filtered), on the contacts the signal stage found: what a vendor's kinetics
/// read (the independent segments compare with them so).
pub fn unfiltered_foot_loads(trial: &Trial, prepared: &Prepared) -> [FootLoad; 2] {
    let (repaired, _) = qa::repair_plates(&trial.plates, &prepared.settings.qa);
    let plates: Vec<PreparedPlate> = repaired
        .iter()
        .map(|p| PreparedPlate {
            name: p.name.clone(),
            rate_hz: p.rate_hz,
            start_time_s: p.start_time_s,
            force: p.force.clone(),
            moment: p.moment.clone(),
            origin: p.origin,
        })
        .collect();
    let times: Vec<f64> = (0..prepared.frames).map(|k| k as f64 / prepared.rate_hz).collect();
    foot_loads(
        &plates,
        &prepared.contacts,
        &times,
        prepared.settings.contact_threshold_n,
    )
}

/// Fill gaps and filter every marker of a recording.
pub(crate) fn prepare_markers(
    data: &MarkerData,
    s: &SignalSettings,
    warnings: &mut Vec<Warning>,
) -> Result<Vec<PreparedMarker>> {
    prepare_markers_split(data, s, &[], warnings)
}

/// [`prepare_markers`] with frames the filter must not run across, per marker (a jump the
/// QA found: the filter would smear it over the cut-off's time scale).
pub(crate) fn prepare_markers_split(
    data: &MarkerData,
    s: &SignalSettings,
    breaks: &[Vec<usize>],
    warnings: &mut Vec<Warning>,
) -> Result<Vec<PreparedMarker>> {
    let lp = match s.marker_cutoff_hz {
        // No markers, nothing to filter (an EMG-only recording at a low frame rate).
        Some(_) if data.markers.is_empty() => None,
        Some(cutoff_hz) => {
            // Nyquist check up front, with the file named.
            butterworth::design(cutoff_hz, data.rate_hz, s.cutoff_convention)
                .map_err(|e| Error::setting("marker_cutoff_hz", format!("{e} ({})", data.path.display())))?;
            Some(LowPass {
                cutoff_hz,
                convention: s.cutoff_convention,
                pad_s: s.pad_s,
            })
        }
        None => None,
    };
    let max_gap = (s.max_gap_s * data.rate_hz).round() as usize;
    let mut out = Vec::with_capacity(data.markers.len());
    for (i, m) in data.markers.iter().enumerate() {
        let b = breaks.get(i).map_or(&[][..], |v| v.as_slice());
        out.push(prepare_track(m, &lp, data.rate_hz, max_gap, b, warnings)?);
    }
    Ok(out)
}

fn prepare_track(
    m: &MarkerTrack,
    lp: &Option<LowPass>,
    rate: f64,
    max_gap: usize,
    breaks: &[usize],
    warnings: &mut Vec<Warning>,
) -> Result<PreparedMarker> {
    let mut filled = m.positions.clone();
    let gaps = gaps::fill_short_gaps(&mut filled, max_gap, rate);
    let n = filled.len();
    let mut filtered = vec![nan3(); n];
    let mut k = 0;
    while k < n {
        if !is_finite3(&filled[k]) {
            k += 1;
            continue;
        }
        let a = k;
        while k < n && is_finite3(&filled[k]) && !(k > a && breaks.contains(&k)) {
            k += 1;
        }
        let Some(lp) = lp else {
            filtered[a..k].copy_from_slice(&filled[a..k]);
            continue;
        };
        if k - a < butterworth::MIN_SAMPLES {
            warnings.push(Warning::new(
                Stage::Signal,
                Code::MarkerRunTooShort,
                format!(
                    "{}: {} frames from frame {} are too few to filter; left out",
                    m.name,
                    k - a,
                    a + 1
                ),
            ));
            continue;
        }
        for c in 0..3 {
            let x: Vec<f64> = filled[a..k].iter().map(|p| p[c]).collect();
            let y = lp.apply(&x, rate)?;
            for (j, v) in y.into_iter().enumerate() {
                filtered[a + j][c] = v;
            }
        }
    }
    Ok(PreparedMarker {
        name: m.name.clone(),
        raw: m.positions.clone(),
        filtered,
        gaps,
    })
}

/// The signal stage: markers, forces, contacts, events, and the cycle `cycle` asks for
/// (or the best one found).
pub fn stage(
    ctx: &Context,
    trial: &Trial,
    s: &SignalSettings,
    cycle: &CycleRequest,
    foot_markers: Option<[Vec<usize>; 2]>,
) -> Result<Prepared> {
    stage_with_groups(ctx, trial, s, cycle, foot_markers, &[])
}

/// [`stage`] with the protocol's marker groups (markers per segment), which the QA uses to
/// find label swaps and segments that stop being rigid and to refill long gaps rigidly.
pub(crate) fn stage_with_groups(
    ctx: &Context,
    trial: &Trial,
    s: &SignalSettings,
    cycle: &CycleRequest,
    foot_markers: Option<[Vec<usize>; 2]>,
    groups: &[qa::Group],
) -> Result<Prepared> {
    ctx.report(Stage::Signal, 0, 1, "filtering markers and forces");
    let (p, warnings) = prepare_with_cycle(trial, s, cycle, foot_markers, groups)?;
    ctx.warn_all(warnings);
    ctx.report(Stage::Signal, 1, 1, "filtered");
    Ok(p)
}

/// The signal stage with the best stride as the analysed cycle, its warnings dropped (see
/// [`stage`], which reports them through its context).
pub fn prepare(trial: &Trial, s: &SignalSettings, foot_markers: Option<[Vec<usize>; 2]>) -> Result<Prepared> {
    stage(&Context::silent(), trial, s, &CycleRequest::default(), foot_markers)
}

fn prepare_with_cycle(
    trial: &Trial,
    s: &SignalSettings,
    cycle_request: &CycleRequest,
    foot_markers: Option<[Vec<usize>; 2]>,
    groups: &[qa::Group],
) -> Result<(Prepared, Vec<Warning>)> {
    s.validate()?;
    let mut warnings = Vec::new();
    let rate = trial.markers.rate_hz;
    let frames = trial.markers.frames;
    let max_gap = (s.max_gap_s * rate).round() as usize;
    let (repaired, mut findings, breaks) = qa::repair_markers(&trial.markers, groups, max_gap, &s.qa);
    let mut markers = prepare_markers_split(&repaired, s, &breaks, &mut warnings)?;
    // `raw` stays as recorded (the QA view shows what was repaired against it).
    for (m, orig) in markers.iter_mut().zip(&trial.markers.markers) {
        m.raw = orig.positions.clone();
    }
    let (trial_plates, plate_findings) = qa::repair_plates(&trial.plates, &s.qa);
    findings.extend(plate_findings);
    let trial_plates = &trial_plates;
    // Forces: filter F and M (about the surface point) at the plate rate.
    let lpf = s.force_cutoff_hz.map(|cutoff_hz| LowPass {
        cutoff_hz,
        convention: s.cutoff_convention,
        pad_s: s.pad_s,
    });
    let mut plates = Vec::new();
    let mut filtered = Vec::new();
    for p in trial_plates {
        let Some(lpf) = &lpf else {
            filtered.push((p.force.clone(), p.moment.clone()));
            plates.push(PreparedPlate {
                name: p.name.clone(),
                rate_hz: p.rate_hz,
                start_time_s: p.start_time_s,
                force: p.force.clone(),
                moment: p.moment.clone(),
                origin: p.origin,
            });
            continue;
        };
        butterworth::design(lpf.cutoff_hz, p.rate_hz, s.cutoff_convention)
            .map_err(|e| Error::setting("force_cutoff_hz", format!("{e} (plate {})", p.name)))?;
        let mut fv = vec![Vec3::zeros(); p.samples()];
        let mut mv = vec![Vec3::zeros(); p.samples()];
        for c in 0..3 {
            let fx: Vec<f64> = p.force.iter().map(|v| v[c]).collect();
            let mx: Vec<f64> = p.moment.iter().map(|v| v[c]).collect();
            let fy = lpf
                .apply(&fx, p.rate_hz)
                .map_err(|e| Error::Signal(format!("plate {}: {e}", p.name)))?;
            let my = lpf
                .apply(&mx, p.rate_hz)
                .map_err(|e| Error::Signal(format!("plate {}: {e}", p.name)))?;
            for k in 0..p.samples() {
                fv[k][c] = fy[k];
                mv[k][c] = my[k];
            }
        }
        filtered.push((fv.clone(), mv.clone()));
        plates.push(PreparedPlate {
            name: p.name.clone(),
            rate_hz: p.rate_hz,
            start_time_s: p.start_time_s,
            force: fv,
            moment: mv,
            origin: p.origin,
        });
    }
    // Contacts on filtered markers (foot markers by protocol, else by name).
    let tracks: Vec<MarkerTrack> = markers
        .iter()
        .map(|m| MarkerTrack {
            name: m.name.clone(),
            positions: m.filtered.clone(),
        })
        .collect();
    let feet_idx = foot_markers.unwrap_or_else(|| events::foot_markers_by_name(&tracks));
    if trial_plates.is_empty() {
        warnings.push(Warning::new(
            Stage::Signal,
            Code::NoForceData,
            "no force data: kinetics cannot be computed",
        ));
    } else if feet_idx[0].is_empty() && feet_idx[1].is_empty() {
        warnings.push(Warning::new(
            Stage::Signal,
            Code::NoFootMarkers,
            "no foot markers recognised: plates cannot be assigned to feet by COP",
        ));
    }
    let contacts = events::detect_contacts(trial_plates, &filtered, &tracks, rate, &feet_idx, s.contact_threshold_n);
    for c in &contacts {
        let p = &trial_plates[c.plate].name;
        if c.foot.is_none() {
            warnings.push(Warning::new(
                Stage::Signal,
                Code::ContactUnassigned,
                format!("{p}: contact {:.3}–{:.3} s not assigned to a foot", c.start_s, c.end_s),
            ));
        }
        for f in &c.flags {
            warnings.push(Warning::new(
                Stage::Signal,
                Code::ContactFlagged,
                format!("{p}: contact {:.3}–{:.3} s: {}", c.start_s, c.end_s, f.text()),
            ));
            findings.push(qa::Finding {
                kind: match f {
                    events::ContactFlag::FootPartlyOffPlate => qa::FindingKind::FootOffPlate,
                    events::ContactFlag::BothFeetOnPlate => qa::FindingKind::DoubleContact,
                    events::ContactFlag::FileAssignmentDisagrees => qa::FindingKind::AssignmentDisagrees,
                    events::ContactFlag::NoFootOver => qa::FindingKind::PlateUnassigned,
                },
                channel: p.clone(),
                start_s: c.start_s,
                end_s: c.end_s,
                severity: qa::Severity::Warn,
                action: if *f == events::ContactFlag::NoFootOver {
                    "its load is given to no foot".into()
                } else {
                    "kinetics of this contact are unreliable; the stance is used as recorded".into()
                },
                detail: match (f, c.cop_to_foot_m) {
                    (events::ContactFlag::NoFootOver, Some(d)) => format!(
                        "loaded with no foot over it: its centre of pressure lies {:.0} mm from the nearest foot marker (another person, an object, or the plate's position wrong?)",
                        d * 1e3
                    ),
                    _ => f.text().to_string(),
                },
            });
        }
        if c.starts_loaded || c.ends_loaded {
            findings.push(qa::Finding {
                kind: qa::FindingKind::LoadedAtEdge,
                channel: p.clone(),
                start_s: c.start_s,
                end_s: c.end_s,
                severity: qa::Severity::Info,
                action: "no heel strike or toe off taken from this contact".into(),
                detail: format!("the contact {} loaded", if c.starts_loaded { "starts" } else { "ends" }),
            });
        }
    }
    // COP outside the plate: a foot partly off it, or a plate's geometry wrong.
    for c in &contacts {
        let p = &trial_plates[c.plate];
        let Some(corners) = &p.corners else { continue };
        let (f, m) = &filtered[c.plate];
        let (a, b) = (
            ((c.start_s - p.start_time_s) * p.rate_hz).max(0.0) as usize,
            (((c.end_s - p.start_time_s) * p.rate_hz) as usize).min(f.len()),
        );
        // Where the load is large enough for the COP to mean something.
        let at: Vec<usize> = (a..b).filter(|&k| f[k].y > 100.0).collect();
        let outside: Vec<usize> = at
            .iter()
            .copied()
            .filter(|&k| !events::inside_outline(corners, &events::cop(&p.origin, &f[k], &m[k]), 0.01))
            .collect();
        if !at.is_empty() && outside.len() * 10 > at.len() {
            let t = |k: usize| p.start_time_s + k as f64 / p.rate_hz;
            findings.push(qa::Finding {
                kind: qa::FindingKind::CopOutside,
                channel: p.name.clone(),
                start_s: t(outside[0]),
                end_s: t(outside[outside.len() - 1]),
                severity: qa::Severity::Warn,
                action: "none: the moments of this contact are wrong where it is outside".into(),
                detail: format!(
                    "the centre of pressure lies outside the plate for {:.0} % of the loaded contact",
                    100.0 * outside.len() as f64 / at.len() as f64
                ),
            });
        }
    }
    // Plate strikes against the markers' (Zeni): on the seven shared captures the median
    // lag is −0.012…+0.058 s; a shared lag beyond 0.1 s is a synchronisation fault.
    let lags = qa::event_lags(&tracks, &feet_idx, &contacts, rate);
    if lags.len() >= 2 {
        let mut l: Vec<f64> = lags.iter().map(|(_, x)| *x).collect();
        l.sort_by(f64::total_cmp);
        let median = l[l.len() / 2];
        if median.abs() > s.qa.event_lag_s && l.iter().all(|x| x.signum() == median.signum()) {
            findings.push(qa::Finding {
                kind: qa::FindingKind::EventLag,
                channel: "plates/markers".into(),
                start_s: 0.0,
                end_s: frames as f64 / rate,
                severity: qa::Severity::Warn,
                action: "none: check the synchronisation of the force plates with the cameras".into(),
                detail: format!(
                    "plate heel strikes {} the markers' by {:.0} ms (median of {}; {:.0}…{:.0} ms)",
                    if median > 0.0 { "lag" } else { "lead" },
                    median.abs() * 1e3,
                    l.len(),
                    l[0] * 1e3,
                    l[l.len() - 1] * 1e3
                ),
            });
        }
    }
    let force_events = events::contact_events(&contacts);
    let plate_and_file = events::merge_events(&force_events, &trial.file_events, 0.06);
    let events = cycles::with_kinematic(&plate_and_file, &cycles::kinematic_events(&tracks, &feet_idx, rate));
    // Foot loads at the marker rate.
    let times: Vec<f64> = (0..frames).map(|k| k as f64 / rate).collect();
    let feet = foot_loads(&plates, &contacts, &times, s.contact_threshold_n);
    let coverage = |a: f64, b: f64| -> f64 {
        let (ka, kb) = (
            (a * rate).round() as usize,
            ((b * rate).round() as usize).min(frames.saturating_sub(1)),
        );
        if markers.is_empty() || kb <= ka {
            return 0.0;
        }
        let mut present = 0usize;
        for m in &markers {
            present += m.filtered[ka..=kb].iter().filter(|p| is_finite3(p)).count();
        }
        present as f64 / (markers.len() * (kb - ka + 1)) as f64
    };
    let all_cycles = cycles::all_cycles(&events, &contacts, &coverage);
    let mut cycle = cycles::choose_cycle(
        &events,
        &contacts,
        cycle_request,
        &all_cycles,
        trial.markers.duration_s(),
        &coverage,
        &mut warnings,
    );
    // The analysed stride is the one the per-frame kinetics and the muscles use: when the
    // stride chosen has its stance on no plate at all and another has its own on one (the
    // right first), that one is analysed. (A stance on a plate but flagged — the foot partly
    // off it — stays: its kinetics are still worth reading against the QA finding.)
    // (Not when a stride or a side was asked for.)
    let chosen_freely = cycle_request.label.is_none() && cycle_request.side.is_none();
    if let Some(c) = &cycle
        && chosen_freely
        && c.kind == events::CycleKind::Stride
        && !contacts
            .iter()
            .any(|k| k.foot == Some(c.foot) && (k.start_s - c.start_s).abs() < 0.06)
        && let Some(g) = [Side::Right, Side::Left]
            .iter()
            .find_map(|&f| all_cycles.iter().find(|g| g.foot == f && g.kinetics))
    {
        warnings.push(Warning::new(
            Stage::Signal,
            Code::CycleSubstituted,
            format!(
                "the {} stride {:.3}–{:.3} s has its stance off the plates: {} {:.3}–{:.3} s, whose stance is on one, is analysed (every cycle is in cycles.csv)",
                c.foot.name(),
                c.start_s,
                c.end_s,
                g.label(),
                g.start_s,
                g.end_s
            ),
        ));
        cycle = Some(Cycle {
            start_s: g.start_s,
            end_s: g.end_s,
            foot: g.foot,
            kind: events::CycleKind::Stride,
            toe_off_s: g.toe_off_s,
            toe_off_pct: g.toe_off_pct(),
            source: g.source_text(),
        });
    }
    let heel_markers = cycles::heel_and_toe(&tracks, &feet_idx);
    let heels = [0, 1].map(|i| heel_markers[i].map(|(h, _)| &tracks[h]));
    let body = cycles::body_x(&tracks);
    let travel = {
        let f: Vec<f64> = body.iter().copied().filter(|x| x.is_finite()).collect();
        f.last().zip(f.first()).map_or(0.0, |(b, a)| (b - a).abs())
    };
    let walk = spatiotemporal::Walk {
        treadmill: travel < 1.0,
        direction: cycles::progression_sign(&tracks, &feet_idx, &body),
    };
    let spatiotemporal = spatiotemporal::compute(&all_cycles, &events, heels, rate, walk);
    if cycle.is_none() {
        warnings.push(Warning::new(
            Stage::Signal,
            Code::NoCycle,
            "no cycle found: no two heel strikes of one foot and no complete stance on a plate; give [cycle] start_s/end_s in the manifest",
        ));
    }
    Ok((
        Prepared {
            settings: *s,
            rate_hz: rate,
            frames,
            markers,
            plates,
            contacts,
            events,
            cycles: all_cycles,
            spatiotemporal,
            walk,
            feet,
            cycle,
            qa: findings,
        },
        warnings,
    ))
}

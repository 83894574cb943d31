//! Surface EMG: channel names mapped to the model's muscles, the linear envelope (offset
//! removed, zero-lag band-pass, full-wave rectification, zero-lag low-pass) resampled at the
//! marker frames, normalised, and on/off timing by a threshold with a minimum duration.
//! C3D channels map by label or description (side from EMG:SIDE); MVC or peak normalisation;
//! on/off by threshold or Hodges–Bui; the agreement with the activations.

use crate::error::{Error, Result};
use crate::settings::MAX_ELECTROMECHANICAL_DELAY_S;
use crate::signal::butterworth::{self, CutoffConvention};
use crate::signal::iir::{self, Iir};
pub use crate::trial::OnsetMethod;
use crate::trial::Side;
use serde::{Deserialize, Serialize};

pub use crate::settings::EmgSettings;

/// Hodges & Bui (1996) on/off at the EMG rate: the band-passed signal rectified and
/// low-passed (default 50 Hz), its moving mean over a window (default 25 ms) against the
/// mean + h·SD (default 3) of the quietest 100 ms of the record.
pub fn hodges_bui(band: &[f64], rate_hz: f64, s: &EmgSettings) -> Result<Vec<bool>> {
    let lp: Iir = butterworth::design(s.hodges_bui_lowpass_hz, rate_hz, CutoffConvention::Matlab)
        .map_err(|e| Error::setting("emg hodges_bui_lowpass_hz", format!("{e} (EMG at {rate_hz} Hz)")))?
        .into();
    let rect: Vec<f64> = band.iter().map(|v| v.abs()).collect();
    let x = lp.filtfilt(&rect, lp.default_padlen())?;
    let n = x.len();
    let mut prefix = vec![0.0; n + 1];
    let mut prefix2 = vec![0.0; n + 1];
    for k in 0..n {
        prefix[k + 1] = prefix[k] + x[k];
        prefix2[k + 1] = prefix2[k] + x[k] * x[k];
    }
    let mean = |a: usize, b: usize| (prefix[b] - prefix[a]) / (b - a) as f64;
    let base = ((0.1 * rate_hz).round() as usize).clamp(2, n);
    let (mut mu, mut sd) = (f64::INFINITY, 0.0);
    for a in 0..=n - base {
        let m = mean(a, a + base);
        if m < mu {
            mu = m;
            let var = (prefix2[a + base] - prefix2[a]) / base as f64 - m * m;
            sd = var.max(0.0).sqrt();
        }
    }
    let level = mu + s.hodges_bui_sd * sd;
    let half = ((s.hodges_bui_window_s * rate_hz / 2.0).round() as usize).max(1);
    Ok((0..n)
        .map(|k| {
            let (a, b) = (k.saturating_sub(half), (k + half + 1).min(n));
            mean(a, b) > level
        })
        .collect())
}

/// Band-passed signal and linear envelope of one raw EMG channel (V) sampled at `rate_hz`:
/// the mean removed, scipy's `butter(2, [hp, lp], 'bandpass')` (a 4th-order transfer
/// function) and `butter(2, env)` low-pass, each run by `filtfilt` with scipy's default
/// padding, so that the result equals scipy's sample by sample (tests/emg.rs).
pub fn envelope(raw_v: &[f64], rate_hz: f64, s: &EmgSettings) -> Result<(Vec<f64>, Vec<f64>)> {
    let named = |what: &str, e: Error| Error::setting(what, format!("{e} (EMG at {rate_hz} Hz)"));
    if s.highpass_hz >= s.lowpass_hz {
        return Err(Error::setting(
            "emg highpass_hz",
            format!("{} Hz must be below emg lowpass_hz {} Hz", s.highpass_hz, s.lowpass_hz),
        ));
    }
    let band_pass = iir::butter_bandpass(2, s.highpass_hz, s.lowpass_hz, rate_hz).map_err(|e| {
        let which = if s.lowpass_hz >= rate_hz / 2.0 {
            "emg lowpass_hz"
        } else {
            "emg highpass_hz"
        };
        named(which, e)
    })?;
    let env: Iir = butterworth::design(s.envelope_hz, rate_hz, CutoffConvention::Matlab)
        .map_err(|e| named("emg envelope_hz", e))?
        .into();
    let mean = raw_v.iter().sum::<f64>() / raw_v.len().max(1) as f64;
    let centred: Vec<f64> = raw_v.iter().map(|v| v - mean).collect();
    let band = band_pass.filtfilt(&centred, band_pass.default_padlen())?;
    let rectified: Vec<f64> = band.iter().map(|v| v.abs()).collect();
    let envelope = env.filtfilt(&rectified, env.default_padlen())?;
    Ok((band, envelope))
}

/// Linear interpolation of a signal sampled from `t0` at `rate_hz` at the times `at` (NaN
/// outside the record).
pub(crate) fn resample(x: &[f64], t0: f64, rate_hz: f64, at: &[f64]) -> Vec<f64> {
    at.iter()
        .map(|&t| {
            let u = (t - t0) * rate_hz;
            if !(u >= 0.0) || u > (x.len() - 1) as f64 {
                return f64::NAN;
            }
            let i = (u.floor() as usize).min(x.len().saturating_sub(2));
            let w = u - i as f64;
            x[i] * (1.0 - w) + x.get(i + 1).copied().unwrap_or(x[i]) * w
        })
        .collect()
}

/// A signal divided by its peak (NaN ignored); all NaN when there is no positive peak.
pub fn normalise(x: &[f64]) -> Vec<f64> {
    let peak = x.iter().copied().filter(|v| v.is_finite()).fold(0.0, f64::max);
    x.iter().map(|v| if peak > 0.0 { v / peak } else { f64::NAN }).collect()
}

/// Scaled to 0 at its minimum and 1 at its maximum (NaN kept): the literature's min–max
/// normalisation, which lets an envelope that never falls to rest (a noisy or cross-talking
/// channel) turn off at the same threshold.
pub fn normalise_min_max(x: &[f64]) -> Vec<f64> {
    let finite = x.iter().copied().filter(|v| v.is_finite());
    let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    x.iter()
        .map(|v| if hi > lo { (v - lo) / (hi - lo) } else { f64::NAN })
        .collect()
}

/// On where the normalised signal is at or above `threshold` for at least `min_on` samples.
pub fn on_off(normalised: &[f64], threshold: f64, min_on: usize) -> Vec<bool> {
    let mut on: Vec<bool> = normalised.iter().map(|v| *v >= threshold).collect();
    for (a, b) in crate::signal::qa::runs(&on.clone()) {
        if b + 1 - a < min_on {
            on[a..=b].fill(false);
        }
    }
    on
}

#[derive(Debug, Deserialize)]
struct NameRow {
    name: String,
    muscles: String,
}

/// The model muscles and the side a channel name stands for: "SOL", "RTA", "L_GAS",
/// "Right Vastus Lateralis", "LGASTROCNEMIUS" … (data/emg/channel_names.csv); None when the
/// name is not known.
pub fn default_muscles(files: &crate::data::Files, channel: &str) -> Result<Option<(Vec<String>, Option<Side>)>> {
    let rows: Vec<NameRow> = crate::model::read_csv(files, "emg/channel_names.csv")?;
    Ok(muscles_of_name(&rows, channel))
}

/// [`default_muscles`] over the rows of channel_names.csv.
fn muscles_of_name(rows: &[NameRow], channel: &str) -> Option<(Vec<String>, Option<Side>)> {
    let squash = |s: &str| -> String {
        s.chars()
            .filter(|c| c.is_ascii_alphanumeric())
            .collect::<String>()
            .to_ascii_uppercase()
    };
    let name = squash(channel);
    let lookup = |n: &str| {
        rows.iter()
            .find(|r| r.name == n)
            .map(|r| r.muscles.split_whitespace().map(str::to_string).collect())
    };
    if let Some(m) = lookup(&name) {
        return Some((m, None));
    }
    // The side before the name ("RTA", "Right…") or after it ("TA_R").
    let sides = [
        ("RIGHT", Side::Right),
        ("LEFT", Side::Left),
        ("R", Side::Right),
        ("L", Side::Left),
    ];
    for before in [true, false] {
        for (tag, side) in sides {
            let rest = if before {
                name.strip_prefix(tag)
            } else {
                name.strip_suffix(tag)
            };
            if let Some(m) = rest.and_then(lookup) {
                return Some((m, Some(side)));
            }
        }
    }
    None
}

/// One EMG channel at the analysed frames.
#[derive(Debug, Clone, Serialize)]
pub struct ChannelEnvelope {
    pub name: String,
    /// Model muscles it stands for.
    pub muscles: Vec<String>,
    pub side: Option<Side>,
    /// "manifest", "name" (mapped by its name) or "description" (by the file's description
    /// of the channel, e.g. a C3D's "Gastrocnemius" for EMG1).
    pub mapped_by: String,
    /// What the envelope is divided by: "peak" (its peak over the analysed frames) or "mvc"
    /// (its peak in the MVC trial, `mvc_peak_v`).
    pub normalised_to: String,
    pub mvc_peak_v: Option<f64>,
    /// Linear envelope at the analysed frames, normalised as `normalised_to` says.
    #[serde(skip)]
    pub envelope: Vec<f64>,
    /// EMG on at the analysed frames (the settings' onset method).
    #[serde(skip)]
    pub on: Vec<bool>,
    /// The envelope from [`MAX_ELECTROMECHANICAL_DELAY_S`] before the first analysed frame
    /// to the last: what [`ChannelEnvelope::led_by`] samples.
    #[serde(skip)]
    pub window: EnvelopeWindow,
}

/// A stretch of a channel's envelope (V; the EMG's samples, every `step`-th), with its
/// Hodges–Bui on/off (1/0) when that is the onset method, and the MVC peak it is divided by.
#[derive(Debug, Clone, Default)]
pub struct EnvelopeWindow {
    pub start_s: f64,
    pub rate_hz: f64,
    pub envelope_v: Vec<f64>,
    pub on: Option<Vec<f64>>,
    pub mvc_peak_v: Option<f64>,
}

impl EnvelopeWindow {
    /// The stretch of `envelope` (and Hodges–Bui `on`) sampled from `start_s` at `rate_hz`
    /// that a delayed comparison of the analysed `frames` (first and last time) samples: from
    /// the longest delay before the first frame (or the record's start) to past the last.
    fn of(
        envelope: &[f64],
        on: Option<&[f64]>,
        (start_s, rate_hz): (f64, f64),
        (t_first, t_last): (f64, f64),
        envelope_hz: f64,
    ) -> EnvelopeWindow {
        let first = (((t_first - MAX_ELECTROMECHANICAL_DELAY_S - start_s) * rate_hz)
            .floor()
            .max(0.0) as usize)
            .min(envelope.len());
        let last = ((((t_last - start_s) * rate_hz).ceil() as usize) + 2).clamp(first, envelope.len());
        // Kept at about 20 samples per cycle of the envelope's cut-off, not at the EMG's
        // rate: a long recording's window would double the memory its raw signal takes.
        let step = ((rate_hz / (20.0 * envelope_hz)).floor() as usize).max(1);
        let take = |x: &[f64]| {
            x[first.min(x.len())..last.min(x.len())]
                .iter()
                .step_by(step)
                .copied()
                .collect()
        };
        EnvelopeWindow {
            start_s: start_s + first as f64 / rate_hz,
            rate_hz: rate_hz / step as f64,
            envelope_v: take(envelope),
            on: on.map(take),
            mvc_peak_v: None,
        }
    }
}

impl ChannelEnvelope {
    /// The normalised envelope and its on/off at the times `times` less `delay_s`: the EMG
    /// that leads a model signal by the electromechanical delay. Before the window the first
    /// sample holds; without a window (or delay) the envelope at the frames.
    pub fn led_by(&self, times: &[f64], delay_s: f64, s: &EmgSettings) -> (Vec<f64>, Vec<bool>) {
        let w = &self.window;
        if delay_s <= 0.0 || w.envelope_v.len() < 2 || times.len() < 2 {
            return (self.envelope.clone(), self.on.clone());
        }
        let at: Vec<f64> = times.iter().map(|t| (t - delay_s).max(w.start_s)).collect();
        let raw = resample(&w.envelope_v, w.start_s, w.rate_hz, &at);
        let by_peak = normalise(&raw);
        let rate = (times.len() - 1) as f64 / (times[times.len() - 1] - times[0]);
        let min_on = (s.min_on_s * rate).round().max(1.0) as usize;
        let on = match &w.on {
            Some(on) => on_off(&resample(on, w.start_s, w.rate_hz, &at), 0.5, min_on),
            None => on_off(&by_peak, s.threshold, min_on),
        };
        let envelope = match w.mvc_peak_v.filter(|p| *p > 0.0) {
            Some(p) => raw.iter().map(|v| v / p).collect(),
            None => by_peak,
        };
        (envelope, on)
    }
}

/// A channel's raw, band-passed and envelope signals over the whole record, decimated for
/// display: per bin the minimum and maximum of the raw and band-passed signals (so spikes and
/// bursts stay visible), the envelope at the same two instants. Volts, seconds from the first
/// marker frame.
#[derive(Debug, Clone)]
pub struct EmgTrace {
    pub name: String,
    /// What it stands for: its muscles, or the file's description.
    pub label: String,
    pub side: Option<Side>,
    pub time_s: Vec<f64>,
    pub raw_v: Vec<f64>,
    pub band_v: Vec<f64>,
    pub envelope_v: Vec<f64>,
}

/// Bins of a display trace: at most this many (two points each).
const TRACE_BINS: usize = 1500;

fn trace(
    c: &crate::trial::anc::AnalogChannel,
    label: String,
    side: Option<Side>,
    t0: f64,
    band: &[f64],
    env: &[f64],
) -> EmgTrace {
    let (name, rate, raw) = (&c.name, c.rate_hz, &c.values_v);
    let n = raw.len();
    let per = n.div_ceil(TRACE_BINS).max(1);
    let mut t = EmgTrace {
        name: name.clone(),
        label,
        side,
        time_s: Vec::new(),
        raw_v: Vec::new(),
        band_v: Vec::new(),
        envelope_v: Vec::new(),
    };
    for a in (0..n).step_by(per) {
        let b = (a + per).min(n);
        let (lo, hi) = raw[a..b]
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| (l.min(*v), h.max(*v)));
        let (blo, bhi) = band[a..b]
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| (l.min(*v), h.max(*v)));
        let mid = (a + b - 1) / 2;
        for (k, (r, bv)) in [(a, (lo, blo)), (mid.max(a), (hi, bhi))] {
            t.time_s.push(t0 + k as f64 / rate);
            t.raw_v.push(r);
            t.band_v.push(bv);
            t.envelope_v.push(env[k]);
        }
    }
    t
}

/// Agreement of one channel with the activations of its muscles.
#[derive(Debug, Clone, Serialize)]
pub struct MuscleAgreement {
    pub channel: String,
    pub muscles: Vec<String>,
    /// Fraction of the analysed frames where EMG and activation are both on or both off.
    pub on_off: f64,
    /// Pearson r of the normalised envelope and the normalised activation.
    pub r: f64,
    /// The on/off agreement with both signals min–max normalised (0 at their minimum, 1 at
    /// their peak) and the same threshold and minimum duration: the literature's score.
    pub on_off_min_max: f64,
    /// First activation onset minus first EMG onset (s); None when either never turns on.
    pub onset_lag_s: Option<f64>,
    /// End of the first activation burst minus end of the first EMG burst (s).
    pub offset_lag_s: Option<f64>,
    pub frames: usize,
    /// The model signal went through `emg.model_filter`'s low-pass.
    pub filtered: bool,
}

/// All channels' agreement for one cost.
#[derive(Debug, Clone, Serialize)]
pub struct CostAgreement {
    pub cost: String,
    pub agreement: Vec<MuscleAgreement>,
    pub mean_on_off: f64,
    /// Channels with on/off agreement ≥ 0.8.
    pub count_at_least_0_8: usize,
    /// The same with both signals min–max normalised.
    pub mean_on_off_min_max: f64,
    pub count_min_max_at_least_0_8: usize,
    /// Mean Pearson r over the channels.
    pub mean_r: f64,
    /// What was compared with the EMG: "activation" (frame by frame) or "excitation"
    /// (whole-cycle solve).
    pub signal: &'static str,
    /// The low-pass the signal went through before the comparison (`emg.model_filter`):
    /// the envelope's cut-off (Hz), or None (compared as solved).
    pub signal_lowpass_hz: Option<f64>,
    /// The scores of the signal as solved, when it was filtered.
    pub unfiltered: Option<AgreementSummary>,
    /// How much earlier the EMG was taken than the model signal it is compared with (s; the
    /// electromechanical delay, less the activation dynamics' part for an excitation).
    pub delay_s: f64,
    /// The scores against the EMG at the same instant, when `delay_s` is above 0.
    pub without_delay: Option<AgreementSummary>,
    /// Channels the solution tracked (EMG-informed mode): their scores above are not
    /// independent of their EMG; `holdout` has the ones that are.
    pub tracked: Vec<String>,
    /// Leave-one-channel-out scores (`emg_holdout`).
    pub holdout: Option<HoldoutAgreement>,
}

/// Each held-out channel scored from the EMG-informed run that did not track it.
#[derive(Debug, Clone, Serialize)]
pub struct HoldoutAgreement {
    pub agreement: Vec<MuscleAgreement>,
    pub mean_on_off: f64,
    pub count_at_least_0_8: usize,
    pub mean_on_off_min_max: f64,
    pub mean_r: f64,
}

impl HoldoutAgreement {
    /// Summary of held-out channels' rows.
    pub fn of(agreement: Vec<MuscleAgreement>) -> HoldoutAgreement {
        let mean = |get: fn(&MuscleAgreement) -> f64| {
            let v: Vec<f64> = agreement.iter().map(get).filter(|v| v.is_finite()).collect();
            if v.is_empty() {
                f64::NAN
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            }
        };
        HoldoutAgreement {
            mean_on_off: mean(|a| a.on_off),
            count_at_least_0_8: agreement.iter().filter(|a| a.on_off >= 0.8).count(),
            mean_on_off_min_max: mean(|a| a.on_off_min_max),
            mean_r: mean(|a| a.r),
            agreement,
        }
    }
}

/// EMG of a run: envelopes at the analysed frames and, per cost, the agreement.
#[derive(Debug, Clone, Serialize)]
pub struct EmgResults {
    pub source: String,
    pub settings: EmgSettings,
    pub channels: Vec<ChannelEnvelope>,
    /// Channels that map to no model muscle (force channels, unnamed ones).
    pub unmapped: Vec<String>,
    /// Mapped channels of the left leg: the model's muscles are the right leg's.
    pub other_side: Vec<String>,
    /// Channels that have no same-named channel in the MVC trial(s): normalised to peak.
    pub no_mvc: Vec<String>,
    /// Display traces of every mapped channel, this side's and the other's (EMG view).
    #[serde(skip)]
    pub traces: Vec<EmgTrace>,
    pub agreement: Vec<CostAgreement>,
}

/// The manifest's `[emg.channels]` must name channels of the file and model muscles.
fn check_mapping(rec: &crate::trial::EmgRecording, muscle_keys: &[String]) -> Result<()> {
    for (name, m) in &rec.mapping {
        if !rec.channels.iter().any(|c| c.name == *name) {
            return Err(Error::Trial(format!(
                "EMG {}: [emg.channels] names '{name}', which is not a channel of the file",
                rec.path.display()
            )));
        }
        for muscle in m {
            if !muscle_keys.contains(muscle) {
                return Err(Error::Trial(format!(
                    "EMG {}: channel '{name}' is mapped to '{muscle}', which is not a model muscle (data/model/muscles.csv keys, e.g. soleus, med_gas, tib_ant)",
                    rec.path.display()
                )));
            }
        }
    }
    Ok(())
}

/// Largest envelope of a channel over the MVC trial(s) that hold a same-named channel.
fn mvc_peak_of(rec: &crate::trial::EmgRecording, channel: &str, s: &EmgSettings) -> Result<Option<f64>> {
    let mut mvc_peak: Option<f64> = None;
    for (path, chans) in &rec.mvc {
        if let Some(m) = chans.iter().find(|m| m.name == channel) {
            let (_, e) = envelope(&m.values_v, m.rate_hz, s)
                .map_err(|e| Error::Trial(format!("EMG MVC {} channel {}: {e}", path.display(), m.name)))?;
            let p = e.iter().copied().fold(0.0, f64::max);
            mvc_peak = Some(mvc_peak.map_or(p, |q| q.max(p)));
        }
    }
    Ok(mvc_peak)
}

/// Envelopes of a recording's mapped channels at the analysed times (s from the first marker
/// frame), `muscle_keys` being the model's muscles (a manifest mapping to another name is an
/// error naming it). Refused when the recording does not cover the analysed frames.
pub fn envelopes(
    files: &crate::data::Files,
    rec: &crate::trial::EmgRecording,
    times: &[f64],
    muscle_keys: &[String],
    s: &EmgSettings,
) -> Result<EmgResults> {
    let (Some(&t_first), Some(&t_last)) = (times.first(), times.last()) else {
        return Err(Error::Trial("EMG: no analysed frames".into()));
    };
    let mut channels = Vec::new();
    let mut unmapped = Vec::new();
    let mut other_side = Vec::new();
    check_mapping(rec, muscle_keys)?;
    let rate_hz = if times.len() > 1 {
        (times.len() - 1) as f64 / (t_last - t_first)
    } else {
        1.0
    };
    let min_on = (s.min_on_s * rate_hz).round().max(1.0) as usize;
    let mut no_mvc = Vec::new();
    let mut traces = Vec::new();
    let names: Vec<NameRow> = crate::model::read_csv(files, "emg/channel_names.csv")?;
    for c in &rec.channels {
        let by_name = muscles_of_name(&names, &c.name);
        let by_description = if c.description.is_empty() {
            None
        } else {
            muscles_of_name(&names, &c.description)
        };
        let (muscles, side, by) = match (rec.mapping.get(&c.name), by_name, by_description) {
            (Some(m), _, _) => (m.clone(), c.side, "manifest"),
            (None, Some((m, side)), _) => (m, side.or(c.side), "name"),
            (None, None, Some((m, side))) => (m, side.or(c.side), "description"),
            (None, None, None) => {
                unmapped.push(c.name.clone());
                continue;
            }
        };
        let label = if muscles.is_empty() {
            c.description.clone()
        } else {
            muscles.join(" ")
        };
        // With both legs modelled a left channel stands for the `_l` muscles.
        let left_modelled = side == Some(Side::Left) && muscles.iter().all(|m| muscle_keys.contains(&format!("{m}_l")));
        let muscles: Vec<String> = if left_modelled {
            muscles.iter().map(|m| format!("{m}_l")).collect()
        } else {
            muscles
        };
        // A channel of a leg without muscles in this run (the left one by default, the right
        // one with `muscles = left`) is shown but not compared.
        let modelled = match side {
            Some(Side::Left) => left_modelled,
            _ => muscles.iter().all(|m| muscle_keys.contains(m)),
        };
        if side.is_some() && !modelled {
            other_side.push(c.name.clone());
            if let Ok((band, env)) = envelope(&c.values_v, c.rate_hz, s) {
                traces.push(trace(c, label, side, rec.start_time_s, &band, &env));
            }
            continue;
        }
        let end = rec.start_time_s + (c.values_v.len().saturating_sub(1)) as f64 / c.rate_hz;
        if rec.start_time_s > t_first + 1e-9 || end < t_last - 1e-9 {
            return Err(Error::Trial(format!(
                "EMG {} channel {}: it covers {:.3}–{:.3} s, the analysed cycle {t_first:.3}–{t_last:.3} s",
                rec.path.display(),
                c.name,
                rec.start_time_s,
                end
            )));
        }
        let (band, env) = envelope(&c.values_v, c.rate_hz, s)?;
        traces.push(trace(c, label, side, rec.start_time_s, &band, &env));
        let at = resample(&env, rec.start_time_s, c.rate_hz, times);
        let by_peak = normalise(&at);
        let hodges_bui_on = match s.onset {
            OnsetMethod::Threshold => None,
            OnsetMethod::HodgesBui => Some(
                hodges_bui(&band, c.rate_hz, s)?
                    .iter()
                    .map(|&b| if b { 1.0 } else { 0.0 })
                    .collect::<Vec<f64>>(),
            ),
        };
        let on = match &hodges_bui_on {
            None => on_off(&by_peak, s.threshold, min_on),
            Some(on_emg) => on_off(&resample(on_emg, rec.start_time_s, c.rate_hz, times), 0.5, min_on),
        };
        let mut window = EnvelopeWindow::of(
            &env,
            hodges_bui_on.as_deref(),
            (rec.start_time_s, c.rate_hz),
            (t_first, t_last),
            s.envelope_hz,
        );
        let mvc_peak = mvc_peak_of(rec, &c.name, s)?;
        if !rec.mvc.is_empty() && mvc_peak.is_none() {
            no_mvc.push(c.name.clone());
        }
        window.mvc_peak_v = mvc_peak;
        let (envelope, normalised_to) = match mvc_peak.filter(|p| *p > 0.0) {
            Some(p) => (at.iter().map(|v| v / p).collect(), "mvc"),
            None => (by_peak, "peak"),
        };
        channels.push(ChannelEnvelope {
            name: c.name.clone(),
            muscles,
            side,
            mapped_by: by.into(),
            normalised_to: normalised_to.into(),
            mvc_peak_v: mvc_peak,
            envelope,
            on,
            window,
        });
    }
    Ok(EmgResults {
        source: rec.path.display().to_string(),
        settings: *s,
        channels,
        unmapped,
        other_side,
        no_mvc,
        traces,
        agreement: Vec::new(),
    })
}

fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let pairs: Vec<(f64, f64)> = a
        .iter()
        .zip(b)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .map(|(x, y)| (*x, *y))
        .collect();
    let n = pairs.len() as f64;
    if n < 3.0 {
        return f64::NAN;
    }
    let (ma, mb) = pairs.iter().fold((0.0, 0.0), |(p, q), (x, y)| (p + x / n, q + y / n));
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in &pairs {
        sab += (x - ma) * (y - mb);
        saa += (x - ma).powi(2);
        sbb += (y - mb).powi(2);
    }
    sab / (saa * sbb).sqrt()
}

/// Agreement of a cost's model signal (`activations`: per frame and muscle — activations, or
/// a whole-cycle solve's excitations) with the EMG taken `delay_s` earlier (the
/// electromechanical delay, [`EmgSettings::signal_delay_s`]): per channel the on/off
/// agreement, r and the lags, and their means. A channel of several muscles compares with
/// their mean; both signals are normalised to their own peak (and min–max for the second
/// score) and on/off by the same threshold and minimum duration. The signal first goes
/// through `emg.model_filter` (the envelope's low-pass by default); `unfiltered` keeps the
/// scores of the signal as solved, `without_delay` those against the EMG at the same instant.
pub fn agree(
    emg: &EmgResults,
    cost: &str,
    muscle_keys: &[String],
    activations: &[Vec<f64>],
    times: &[f64],
    rate_hz: f64,
    delay_s: f64,
) -> CostAgreement {
    let s = &emg.settings;
    let led: Vec<ChannelEnvelope> = emg
        .channels
        .iter()
        .map(|c| {
            let (envelope, on) = c.led_by(times, delay_s, s);
            ChannelEnvelope {
                envelope,
                on,
                ..c.clone()
            }
        })
        .collect();
    let lowpass = match s.model_filter {
        crate::settings::ModelFilter::None => None,
        crate::settings::ModelFilter::Envelope => butterworth::design(s.envelope_hz, rate_hz, CutoffConvention::Matlab)
            .ok()
            .map(Iir::from),
    };
    // Every channel filtered, or none: a signal with unsolved (NaN) frames stays as solved.
    let lowpass = lowpass.filter(|lp| {
        score(&led, s, muscle_keys, activations, times, rate_hz, Some(lp))
            .0
            .iter()
            .all(|r| r.filtered)
    });
    let (rows, main) = score(&led, s, muscle_keys, activations, times, rate_hz, lowpass.as_ref());
    let unfiltered = lowpass
        .is_some()
        .then(|| score(&led, s, muscle_keys, activations, times, rate_hz, None).1);
    let without_delay = (delay_s > 0.0).then(|| {
        score(
            &emg.channels,
            s,
            muscle_keys,
            activations,
            times,
            rate_hz,
            lowpass.as_ref(),
        )
        .1
    });
    CostAgreement {
        cost: cost.into(),
        mean_on_off: main.mean_on_off,
        count_at_least_0_8: main.count_at_least_0_8,
        mean_on_off_min_max: main.mean_on_off_min_max,
        count_min_max_at_least_0_8: main.count_min_max_at_least_0_8,
        mean_r: main.mean_r,
        agreement: rows,
        signal: "activation",
        signal_lowpass_hz: lowpass.is_some().then_some(s.envelope_hz),
        unfiltered,
        delay_s,
        without_delay,
        tracked: Vec::new(),
        holdout: None,
    }
}

/// Means of a cost's per-channel agreement.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct AgreementSummary {
    pub mean_on_off: f64,
    pub count_at_least_0_8: usize,
    pub mean_on_off_min_max: f64,
    pub count_min_max_at_least_0_8: usize,
    pub mean_r: f64,
}

/// Per-channel agreement of the model signal, through `lowpass` when given (forward and back;
/// a channel whose signal has a non-finite frame is left unfiltered).
fn score(
    channels: &[ChannelEnvelope],
    s: &EmgSettings,
    muscle_keys: &[String],
    activations: &[Vec<f64>],
    times: &[f64],
    rate_hz: f64,
    lowpass: Option<&Iir>,
) -> (Vec<MuscleAgreement>, AgreementSummary) {
    let min_on = (s.min_on_s * rate_hz).round().max(1.0) as usize;
    let mut rows = Vec::new();
    for c in channels {
        let idx: Vec<usize> = c
            .muscles
            .iter()
            .filter_map(|m| muscle_keys.iter().position(|k| k == m))
            .collect();
        if idx.is_empty() {
            continue;
        }
        let act: Vec<f64> = activations
            .iter()
            .map(|a| idx.iter().map(|&i| a.get(i).copied().unwrap_or(f64::NAN)).sum::<f64>() / idx.len() as f64)
            .collect();
        let smoothed = lowpass
            .filter(|_| act.iter().all(|v| v.is_finite()))
            .and_then(|lp| lp.filtfilt(&act, lp.default_padlen()).ok());
        let filtered = smoothed.is_some();
        let act = normalise(&smoothed.unwrap_or(act));
        let (on_e, on_a) = (&c.on, on_off(&act, s.threshold, min_on));
        let valid: Vec<usize> = (0..act.len())
            .filter(|&k| act[k].is_finite() && c.envelope[k].is_finite())
            .collect();
        let agree = valid.iter().filter(|&&k| on_e[k] == on_a[k]).count();
        let (mm_e, mm_a) = (
            on_off(&normalise_min_max(&c.envelope), s.threshold, min_on),
            on_off(&normalise_min_max(&act), s.threshold, min_on),
        );
        let agree_min_max = valid.iter().filter(|&&k| mm_e[k] == mm_a[k]).count();
        let onset = |on: &[bool]| {
            (0..on.len())
                .find(|&k| on[k] && (k == 0 || !on[k - 1]))
                .map(|k| times[k])
        };
        let offset = |on: &[bool]| {
            let start = (0..on.len()).find(|&k| on[k])?;
            (start..on.len())
                .find(|&k| k + 1 == on.len() || !on[k + 1])
                .map(|k| times[k])
        };
        rows.push(MuscleAgreement {
            channel: c.name.clone(),
            muscles: c.muscles.clone(),
            on_off: if valid.is_empty() {
                f64::NAN
            } else {
                agree as f64 / valid.len() as f64
            },
            r: pearson(&c.envelope, &act),
            on_off_min_max: if valid.is_empty() {
                f64::NAN
            } else {
                agree_min_max as f64 / valid.len() as f64
            },
            onset_lag_s: onset(&on_a).zip(onset(on_e)).map(|(a, e)| a - e),
            offset_lag_s: offset(&on_a).zip(offset(on_e)).map(|(a, e)| a - e),
            frames: valid.len(),
            filtered,
        });
    }
    let finite =
        |get: fn(&MuscleAgreement) -> f64| -> Vec<f64> { rows.iter().map(get).filter(|v| v.is_finite()).collect() };
    let mean = |v: &[f64]| {
        if v.is_empty() {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    let (plain, min_max, r) = (finite(|a| a.on_off), finite(|a| a.on_off_min_max), finite(|a| a.r));
    let summary = AgreementSummary {
        mean_on_off: mean(&plain),
        count_at_least_0_8: plain.iter().filter(|v| **v >= 0.8).count(),
        mean_on_off_min_max: mean(&min_max),
        count_min_max_at_least_0_8: min_max.iter().filter(|v| **v >= 0.8).count(),
        mean_r: mean(&r),
    };
    (rows, summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A soleus channel mapped by name, normalised to its peak.
    fn soleus(envelope: Vec<f64>, on: Vec<bool>, window: EnvelopeWindow) -> ChannelEnvelope {
        ChannelEnvelope {
            name: "SOL".into(),
            muscles: vec!["soleus".into()],
            side: None,
            mapped_by: "name".into(),
            normalised_to: "peak".into(),
            mvc_peak_v: None,
            on,
            envelope,
            window,
        }
    }

    /// A recording's results holding one channel.
    fn one_channel(channel: ChannelEnvelope, settings: EmgSettings) -> EmgResults {
        EmgResults {
            source: "test".into(),
            settings,
            channels: vec![channel],
            unmapped: vec![],
            other_side: vec![],
            no_mvc: vec![],
            traces: vec![],
            agreement: vec![],
        }
    }

    /// A model signal that follows the envelope but zig-zags frame to frame (as an excitation
    /// over intervals does): through the envelope's own low-pass it scores as the envelope
    /// itself nearly, as solved it scores lower; `model_filter = none` keeps it as solved.
    #[test]
    fn the_model_signal_goes_through_the_envelopes_low_pass_before_it_is_compared() {
        let (n, rate) = (120, 100.0);
        let times: Vec<f64> = (0..n).map(|k| k as f64 / rate).collect();
        let env: Vec<f64> = times
            .iter()
            .map(|t| 0.1 + (-(t - 0.4f64).powi(2) / 0.005).exp())
            .collect();
        let mut s = EmgSettings::default();
        let min_on = (s.min_on_s * rate).round() as usize;
        let channel = soleus(
            env.clone(),
            on_off(&normalise(&env), s.threshold, min_on),
            EnvelopeWindow::default(),
        );
        let mut emg = one_channel(channel, s);
        let keys = vec!["soleus".to_string()];
        let zigzag: Vec<Vec<f64>> = env
            .iter()
            .enumerate()
            .map(|(k, e)| vec![(e + if k % 2 == 0 { 0.6 } else { -0.6 } * e).max(0.0)])
            .collect();
        let a = agree(&emg, "sinmf", &keys, &zigzag, &times, rate, 0.0);
        assert_eq!(a.signal_lowpass_hz, Some(6.0));
        assert!(a.agreement[0].filtered);
        let raw = a.unfiltered.expect("the scores as solved are kept");
        assert!(a.mean_r > 0.98, "filtered r {}", a.mean_r);
        assert!(
            raw.mean_r < a.mean_r - 0.1,
            "raw r {} filtered {}",
            raw.mean_r,
            a.mean_r
        );
        assert!(
            a.mean_on_off > raw.mean_on_off,
            "{} vs {}",
            a.mean_on_off,
            raw.mean_on_off
        );
        s.model_filter = crate::settings::ModelFilter::None;
        emg.settings = s;
        let b = agree(&emg, "sinmf", &keys, &zigzag, &times, rate, 0.0);
        assert!(b.signal_lowpass_hz.is_none() && b.unfiltered.is_none() && !b.agreement[0].filtered);
        assert_eq!(b.mean_r, raw.mean_r);
        // An unsolved frame (NaN): compared as solved, not smeared by the filter.
        emg.settings.model_filter = crate::settings::ModelFilter::Envelope;
        let mut gap = zigzag.clone();
        gap[50][0] = f64::NAN;
        let c = agree(&emg, "sinmf", &keys, &gap, &times, rate, 0.0);
        assert!(c.signal_lowpass_hz.is_none() && c.agreement[0].frames == n - 1);
    }

    /// An EMG burst 50 ms ahead of the model's activation (a force that follows its EMG by the
    /// electromechanical delay): taken 50 ms earlier it matches the activation; at the same
    /// instant it scores lower, and `without_delay` keeps those scores. The window starts
    /// before the first frame, so the earliest frames sample real EMG; a delay outside
    /// 0–0.2 s is refused by name, and an excitation's delay is less the dynamics' share.
    #[test]
    fn the_emg_is_compared_with_the_model_signal_it_leads_by_the_electromechanical_delay() {
        let (n, rate, emg_rate) = (120, 100.0, 1000.0);
        let times: Vec<f64> = (0..n).map(|k| 0.1 + k as f64 / rate).collect();
        let burst = |t: f64, at: f64| 0.05 + (-(t - at).powi(2) / 0.004).exp();
        let start = 0.1 - MAX_ELECTROMECHANICAL_DELAY_S;
        let window: Vec<f64> = (0..1500).map(|k| burst(start + k as f64 / emg_rate, 0.5)).collect();
        assert_eq!(EmgSettings::default().electromechanical_delay_s, 0.05);
        // The delay alone: the model signal compared as solved.
        let s = EmgSettings {
            model_filter: crate::settings::ModelFilter::None,
            ..Default::default()
        };
        let min_on = (s.min_on_s * rate).round() as usize;
        let env: Vec<f64> = times.iter().map(|&t| burst(t, 0.5)).collect();
        let channel = soleus(
            normalise(&env),
            on_off(&normalise(&env), s.threshold, min_on),
            EnvelopeWindow {
                start_s: start,
                rate_hz: emg_rate,
                envelope_v: window,
                on: None,
                mvc_peak_v: None,
            },
        );
        // Each frame takes the EMG 50 ms before it (normalised to the peak, 1.05).
        let (led, _) = channel.led_by(&times, 0.05, &s);
        assert!((led[35] * 1.05 - burst(0.40, 0.5)).abs() < 1e-6, "{}", led[35]);
        assert!((led[0] * 1.05 - burst(0.05, 0.5)).abs() < 1e-6, "{}", led[0]);
        let emg = one_channel(channel, s);
        let keys = vec!["soleus".to_string()];
        let force_timed: Vec<Vec<f64>> = times.iter().map(|&t| vec![burst(t, 0.55)]).collect();
        let led = agree(&emg, "sinmf", &keys, &force_timed, &times, rate, 0.05);
        let same = agree(&emg, "sinmf", &keys, &force_timed, &times, rate, 0.0);
        assert_eq!(led.delay_s, 0.05);
        assert!(
            led.mean_r > 0.999 && led.mean_on_off == 1.0,
            "{} {}",
            led.mean_r,
            led.mean_on_off
        );
        assert!(
            same.mean_r < 0.9 && same.mean_on_off < 0.95,
            "{} {}",
            same.mean_r,
            same.mean_on_off
        );
        let without = led.without_delay.expect("scores at the same instant kept");
        assert_eq!((without.mean_r, without.mean_on_off), (same.mean_r, same.mean_on_off));
        assert!(same.without_delay.is_none() && same.delay_s == 0.0);
        let bad = EmgSettings {
            electromechanical_delay_s: 0.3,
            ..s
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("emg.electromechanical_delay_s")
        );
        assert_eq!(s.signal_delay_s(false, 0.015, 0.06), 0.05);
        assert!((s.signal_delay_s(true, 0.015, 0.06) - 0.0125).abs() < 1e-12);
        assert_eq!(s.signal_delay_s(true, 0.05, 0.2), 0.0);
    }

    #[test]
    fn min_max_normalisation_lets_a_channel_that_never_rests_turn_off() {
        // An envelope whose floor is 50 % of its peak, with one burst: by its peak it is on
        // throughout at a 0.25 threshold; min–max normalised it is on in the burst only.
        let env: Vec<f64> = (0..100)
            .map(|k| if (40..60).contains(&k) { 1.0 } else { 0.5 })
            .collect();
        let by_peak = on_off(&normalise(&env), 0.25, 3);
        assert!(by_peak.iter().all(|b| *b));
        let mm = on_off(&normalise_min_max(&env), 0.25, 3);
        assert_eq!(mm.iter().filter(|b| **b).count(), 20);
        assert!(mm[50] && !mm[10]);
        assert!(
            normalise_min_max(&[2.0, 2.0]).iter().all(|v| v.is_nan()),
            "a flat signal has no scale"
        );
    }

    #[test]
    fn channel_names_map_to_muscles_with_their_side() {
        let m = |n: &str| default_muscles(&crate::data::Files::embedded(), n).unwrap();
        assert_eq!(m("SOL"), Some((vec!["soleus".to_string()], None)));
        assert_eq!(m("GAS").unwrap().0, ["med_gas", "lat_gas"]);
        assert_eq!(m("RTA"), Some((vec!["tib_ant".to_string()], Some(Side::Right))));
        assert_eq!(m("L_GAS").unwrap().1, Some(Side::Left));
        assert_eq!(
            m("Right Vastus Lateralis"),
            Some((vec!["vas_lat".to_string()], Some(Side::Right)))
        );
        assert_eq!(m("Gastrocnemius").unwrap().0, ["med_gas", "lat_gas"]);
        assert_eq!(m("EMG Channel #13"), None);
    }

    /// A burst of 100 Hz noise-free sine in silence: the envelope rises where it is, its
    /// normalised on/off matches the burst to within the envelope's smoothing, short blips
    /// are not "on", and a band edge above Nyquist is refused by name.
    #[test]
    fn the_envelope_follows_a_burst_and_on_off_needs_a_minimum_duration() {
        let rate = 2000.0;
        let x: Vec<f64> = (0..4000)
            .map(|k| {
                let t = k as f64 / rate;
                if (0.8..1.2).contains(&t) {
                    (2.0 * std::f64::consts::PI * 100.0 * t).sin()
                } else {
                    0.0
                }
            })
            .collect();
        let (_, env) = envelope(&x, rate, &EmgSettings::default()).unwrap();
        let n = normalise(&env);
        let on = on_off(&n, 0.25, 60);
        let first = on.iter().position(|v| *v).unwrap() as f64 / rate;
        let last = on.iter().rposition(|v| *v).unwrap() as f64 / rate;
        assert!(
            (first - 0.8).abs() < 0.06 && (last - 1.2).abs() < 0.06,
            "{first} {last}"
        );
        assert!(
            on_off(&[0.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0], 0.5, 3)
                == [false, false, false, false, true, true, true, true]
        );
        let s = EmgSettings {
            lowpass_hz: 1200.0,
            ..Default::default()
        };
        let e = envelope(&x, rate, &s).unwrap_err().to_string();
        assert!(e.contains("lowpass_hz") && e.contains("Nyquist"), "{e}");
        // Resampling at marker times, NaN outside.
        let r = resample(&[0.0, 1.0, 2.0], 0.0, 10.0, &[0.05, 0.2, 0.3]);
        assert!((r[0] - 0.5).abs() < 1e-12 && (r[1] - 2.0).abs() < 1e-12 && r[2].is_nan());
    }
}

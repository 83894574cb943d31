//! Surface EMG: channel names mapped to the model's muscles, the linear envelope (offset
//! removed, zero-lag band-pass, full-wave rectification, zero-lag low-pass) resampled at the
//! marker frames, normalised, and on/off timing by a threshold with a minimum duration.
//! (Issue 14, in progress: the reader and this processing are in; the manifest's `[emg]`, the
//! agreement with the activations, the outputs and the views are to come.)

use crate::error::{Error, Result};
use crate::signal::butterworth::{self, Biquad, CutoffConvention};
use crate::trial::Side;
use serde::{Deserialize, Serialize};

/// EMG processing settings (defaults as the issue asks; the band-pass is a 2nd-order
/// high-pass and a 2nd-order low-pass, each run forward and back).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EmgSettings {
    /// Band-pass low edge (Hz). Default 20.
    pub highpass_hz: f64,
    /// Band-pass high edge (Hz), refused at or above Nyquist. Default 450.
    pub lowpass_hz: f64,
    /// Envelope low-pass (Hz). Default 6.
    pub envelope_hz: f64,
    /// On/off threshold on the envelope normalised to its peak. Default 0.25.
    pub threshold: f64,
    /// Shortest burst that counts as "on" (s). Default 0.03.
    pub min_on_s: f64,
}

impl Default for EmgSettings {
    fn default() -> Self {
        EmgSettings {
            highpass_hz: 20.0,
            lowpass_hz: 450.0,
            envelope_hz: 6.0,
            threshold: 0.25,
            min_on_s: 0.03,
        }
    }
}

/// scipy `filtfilt`'s default padding for a biquad: 3 · max(len(a), len(b)).
const PADLEN: usize = 9;

fn zero_lag(f: &Biquad, x: &[f64]) -> Result<Vec<f64>> {
    butterworth::filtfilt(f, x, PADLEN)
}

/// Band-passed signal and linear envelope of one raw EMG channel (V) sampled at `rate_hz`.
pub fn envelope(raw_v: &[f64], rate_hz: f64, s: &EmgSettings) -> Result<(Vec<f64>, Vec<f64>)> {
    let named = |what: &str, e: Error| Error::setting(what, format!("{e} (EMG at {rate_hz} Hz)"));
    let hp = butterworth::design_highpass(s.highpass_hz, rate_hz).map_err(|e| named("emg highpass_hz", e))?;
    let lp =
        butterworth::design(s.lowpass_hz, rate_hz, CutoffConvention::Matlab).map_err(|e| named("emg lowpass_hz", e))?;
    let env = butterworth::design(s.envelope_hz, rate_hz, CutoffConvention::Matlab)
        .map_err(|e| named("emg envelope_hz", e))?;
    let mean = raw_v.iter().sum::<f64>() / raw_v.len().max(1) as f64;
    let centred: Vec<f64> = raw_v.iter().map(|v| v - mean).collect();
    let band = zero_lag(&lp, &zero_lag(&hp, &centred)?)?;
    let rectified: Vec<f64> = band.iter().map(|v| v.abs()).collect();
    let envelope = zero_lag(&env, &rectified)?;
    Ok((band, envelope))
}

/// Linear interpolation of a signal sampled from `t0` at `rate_hz` at the times `at` (NaN
/// outside the record).
pub fn resample(x: &[f64], t0: f64, rate_hz: f64, at: &[f64]) -> Vec<f64> {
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

/// On where the normalised signal is at or above `threshold` for at least `min_on` samples.
pub fn on_off(normalised: &[f64], threshold: f64, min_on: usize) -> Vec<bool> {
    let mut on: Vec<bool> = normalised.iter().map(|v| *v >= threshold).collect();
    let mut k = 0;
    while k < on.len() {
        if on[k] {
            let a = k;
            while k < on.len() && on[k] {
                k += 1;
            }
            if k - a < min_on {
                on[a..k].fill(false);
            }
        } else {
            k += 1;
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
pub fn default_muscles(channel: &str) -> Result<Option<(Vec<String>, Option<Side>)>> {
    let rows: Vec<NameRow> = crate::model::read_csv("emg/channel_names.csv")?;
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
        return Ok(Some((m, None)));
    }
    for (prefix, side) in [
        ("RIGHT", Side::Right),
        ("LEFT", Side::Left),
        ("R", Side::Right),
        ("L", Side::Left),
    ] {
        if let Some(rest) = name.strip_prefix(prefix)
            && let Some(m) = lookup(rest)
        {
            return Ok(Some((m, Some(side))));
        }
    }
    for (suffix, side) in [
        ("RIGHT", Side::Right),
        ("LEFT", Side::Left),
        ("R", Side::Right),
        ("L", Side::Left),
    ] {
        if let Some(rest) = name.strip_suffix(suffix)
            && let Some(m) = lookup(rest)
        {
            return Ok(Some((m, Some(side))));
        }
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channel_names_map_to_muscles_with_their_side() {
        let m = |n: &str| default_muscles(n).unwrap();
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

//! `[emg]`: EMG band-pass, envelope and on/off detection.

use super::check;
use crate::error::Result;
use serde::{Deserialize, Serialize};

/// EMG processing settings (defaults as the issue asks; the band-pass is scipy's order-2
/// Butterworth band-pass, run forward and back).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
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
    /// On/off method: `threshold` (default) or `hodges_bui`.
    pub onset: OnsetMethod,
    /// Hodges–Bui: SDs above the quietest window's mean. Default 3.
    pub hodges_bui_sd: f64,
    /// Hodges–Bui: moving-mean window (s). Default 0.025.
    pub hodges_bui_window_s: f64,
    /// Hodges–Bui: low-pass of the rectified signal (Hz). Default 50.
    pub hodges_bui_lowpass_hz: f64,
    /// What the model's signal (activation, or a whole-cycle solve's excitation) goes through
    /// before it is compared with the envelopes (see [`ModelFilter`]). Default `envelope`.
    pub model_filter: ModelFilter,
    /// Electromechanical delay (s): how long a muscle's EMG leads the force it makes (≈ 50 ms
    /// from EMG onset to force onset; Cavanagh & Komi 1979, Corcos et al. 1992: 30–100 ms).
    /// A frame-by-frame activation, from a model without activation dynamics, stands for the
    /// force: it is compared with the EMG this much earlier. A whole-cycle excitation leads its
    /// activation by the activation dynamics, which hold about (τ_act + τ_deact)/2 of the
    /// delay: it is compared with the EMG the rest earlier (none when that is negative), and
    /// the EMG-informed mode tracks the same. At most [`MAX_ELECTROMECHANICAL_DELAY_S`].
    /// report.json `emg.<cost>.delay_s` says what was used, `emg.<cost>.without_delay` the
    /// scores at 0. Default 0.05.
    pub electromechanical_delay_s: f64,
}

/// The longest electromechanical delay accepted (s): the literature's range ends at 100 ms.
pub const MAX_ELECTROMECHANICAL_DELAY_S: f64 = 0.2;

impl Default for EmgSettings {
    fn default() -> Self {
        EmgSettings {
            highpass_hz: 20.0,
            lowpass_hz: 450.0,
            envelope_hz: 6.0,
            threshold: 0.25,
            min_on_s: 0.03,
            onset: OnsetMethod::Threshold,
            hodges_bui_sd: 3.0,
            hodges_bui_window_s: 0.025,
            hodges_bui_lowpass_hz: 50.0,
            model_filter: ModelFilter::Envelope,
            electromechanical_delay_s: 0.05,
        }
    }
}

impl EmgSettings {
    /// Check ranges (the band's upper edge against a recording's Nyquist frequency when it is
    /// processed).
    pub fn validate(&self) -> Result<()> {
        check(
            "emg.highpass_hz",
            self.highpass_hz > 0.0 && self.highpass_hz < self.lowpass_hz,
            &format!(
                "expected a band edge above 0 and below emg.lowpass_hz ({} Hz)",
                self.lowpass_hz
            ),
        )?;
        check(
            "emg.lowpass_hz",
            self.lowpass_hz.is_finite(),
            "expected a frequency in Hz",
        )?;
        check(
            "emg.envelope_hz",
            self.envelope_hz > 0.0 && self.envelope_hz <= 100.0,
            "expected an envelope cut-off in (0, 100] Hz",
        )?;
        check(
            "emg.threshold",
            self.threshold > 0.0 && self.threshold < 1.0,
            "expected a fraction of the peak, between 0 and 1",
        )?;
        check(
            "emg.min_on_s",
            self.min_on_s >= 0.0 && self.min_on_s <= 10.0,
            "expected 0–10 s",
        )?;
        check(
            "emg.hodges_bui_sd",
            self.hodges_bui_sd > 0.0 && self.hodges_bui_sd <= 100.0,
            "expected 0–100 SD, above 0",
        )?;
        check(
            "emg.hodges_bui_window_s",
            self.hodges_bui_window_s > 0.0 && self.hodges_bui_window_s <= 1.0,
            "expected 0–1 s, above 0",
        )?;
        check(
            "emg.hodges_bui_lowpass_hz",
            self.hodges_bui_lowpass_hz > 0.0 && self.hodges_bui_lowpass_hz <= 1000.0,
            "expected 0–1000 Hz, above 0",
        )?;
        check(
            "emg.electromechanical_delay_s",
            (0.0..=MAX_ELECTROMECHANICAL_DELAY_S).contains(&self.electromechanical_delay_s),
            "expected 0–0.2 s (EMG leads force by 30–100 ms)",
        )
    }

    /// How much earlier than the model signal the EMG is taken: the whole delay for an
    /// activation solved frame by frame, less the activation dynamics' mean time constant for
    /// a whole-cycle excitation (see `electromechanical_delay_s`).
    pub fn signal_delay_s(&self, excitation: bool, activation_tau_s: f64, deactivation_tau_s: f64) -> f64 {
        if excitation {
            (self.electromechanical_delay_s - 0.5 * (activation_tau_s + deactivation_tau_s)).max(0.0)
        } else {
            self.electromechanical_delay_s
        }
    }
}

/// How EMG on/off is detected.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OnsetMethod {
    /// The normalised envelope at or above the threshold for at least the minimum duration.
    #[default]
    Threshold,
    /// Hodges & Bui (1996): the mean of a 25 ms window of the 50 Hz low-passed rectified
    /// signal above the quietest 100 ms' mean + 3 SD, for at least the minimum duration.
    HodgesBui,
}

/// The filter the model's signal goes through before it is compared with the EMG.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelFilter {
    /// The envelope's own low-pass (`envelope_hz`, the same Butterworth, forward and back)
    /// at the frame rate: an envelope is the neural drive seen through that filter, while a
    /// solution's excitation or frame-by-frame activation has content up to the frame rate
    /// (a whole-cycle excitation changes interval by interval). Like is compared with like;
    /// report.json `emg.<cost>.unfiltered` keeps the scores of the signal as solved. Default.
    #[default]
    Envelope,
    /// The signal as solved.
    None,
}

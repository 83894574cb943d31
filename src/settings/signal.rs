//! `[signal]`: gap filling, filtering, contacts and capture QA.

use super::{check, check_cutoff};
use crate::error::Result;
use serde::{Deserialize, Serialize};

/// Signal-processing settings (defaults: the thesis' values except the marker cut-off).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SignalSettings {
    /// Marker low-pass cut-off (Hz); "none" = no filtering. Default 6 (Winter's for walking).
    /// The thesis' 4 Hz flattens the push-off: on the CGM2.4 walk the left ankle's peak
    /// plantarflexion is −16.6° at 4 Hz, −22° in the vendor's Plug-in Gait, and the sagittal
    /// ankle angle's r against it rises from 0.967 to 0.988.
    #[serde(with = "crate::cutoff")]
    pub marker_cutoff_hz: Option<f64>,
    /// Force low-pass cut-off (Hz); "none" = no filtering. Default 10 (the thesis').
    #[serde(with = "crate::cutoff")]
    pub force_cutoff_hz: Option<f64>,
    /// Cut-off convention of the two-pass filter. Default `matlab` (as the thesis).
    pub cutoff_convention: CutoffConvention,
    /// Odd-reflection padding at each end (s). Default 1.
    pub pad_s: f64,
    /// Longest marker gap filled by spline (s). Default 0.1.
    pub max_gap_s: f64,
    /// Vertical force below which a foot is unloaded (N). Default 20.
    pub contact_threshold_n: f64,
    /// Capture QA thresholds (spikes, swaps, rigidity, force offsets, mass).
    pub qa: QaSettings,
}

impl Default for SignalSettings {
    fn default() -> Self {
        SignalSettings {
            marker_cutoff_hz: Some(6.0),
            force_cutoff_hz: Some(10.0),
            cutoff_convention: CutoffConvention::Matlab,
            pad_s: 1.0,
            max_gap_s: 0.1,
            contact_threshold_n: 20.0,
            qa: QaSettings::default(),
        }
    }
}

impl SignalSettings {
    /// Check ranges (the Nyquist limit against a trial's rates: [`Self::validate_rates`]).
    pub fn validate(&self) -> Result<()> {
        check_cutoff("signal.marker_cutoff_hz", self.marker_cutoff_hz, None)?;
        check_cutoff("signal.force_cutoff_hz", self.force_cutoff_hz, None)?;
        check(
            "signal.pad_s",
            self.pad_s >= 0.0 && self.pad_s <= 60.0,
            "expected 0–60 s",
        )?;
        check(
            "signal.max_gap_s",
            self.max_gap_s >= 0.0 && self.max_gap_s <= 10.0,
            "expected 0–10 s",
        )?;
        check(
            "signal.contact_threshold_n",
            self.contact_threshold_n > 0.0 && self.contact_threshold_n < 1e4,
            "expected 0–10000 N, above 0",
        )?;
        self.qa.validate()
    }
    /// The cut-offs against the Nyquist frequencies of a trial's markers and plates (Hz).
    pub fn validate_rates(&self, marker_rate_hz: Option<f64>, force_rate_hz: Option<f64>) -> Result<()> {
        check_cutoff("signal.marker_cutoff_hz", self.marker_cutoff_hz, marker_rate_hz)?;
        check_cutoff("signal.force_cutoff_hz", self.force_cutoff_hz, force_rate_hz)
    }
}

/// How the cut-off of the two-pass filter is defined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum CutoffConvention {
    /// MATLAB/scipy `butter` + `filtfilt` (the thesis): each pass is designed at f_c, so the
    /// double pass is −6 dB at f_c (−3 dB at 0.802 f_c).
    #[default]
    Matlab,
    /// Winter's correction: each pass is designed so that the double pass is −3 dB at f_c.
    Winter,
}

/// QA thresholds (`[signal.qa]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QaSettings {
    /// Acceleration a marker does not reach in gait (m/s²): a frame-to-frame change of
    /// velocity above it (scaled by the rate, and never below 10 × the trial's robust noise
    /// level) starts or ends a spike. Default 80.
    pub spike_acceleration_m_s2: f64,
    /// Longest excursion treated as a spike (s): reconstruction ghosts last a few frames;
    /// longer departures are swaps or rigidity breaks (found by segment). Default 0.05.
    pub max_spike_s: f64,
    /// Smallest departure from the straight path between the frames either side that is a
    /// spike (m). Default 0.01.
    pub spike_min_m: f64,
    /// Change of an inter-marker distance within a segment beyond which the markers are not
    /// moving together (m). Default 0.025.
    pub rigidity_tolerance_m: f64,
    /// Unloaded plate baseline beyond which an offset is reported and removed (N). Default 10.
    pub force_offset_n: f64,
    /// Body-mass disagreement with the plates' weight that is reported (fraction). Default 0.05.
    pub mass_tolerance: f64,
    /// Median lag of the plates' heel strikes behind the markers' (Zeni) that is reported
    /// (s). Default 0.1.
    pub event_lag_s: f64,
}

impl Default for QaSettings {
    fn default() -> Self {
        QaSettings {
            spike_acceleration_m_s2: 80.0,
            max_spike_s: 0.05,
            spike_min_m: 0.01,
            rigidity_tolerance_m: 0.025,
            force_offset_n: 10.0,
            mass_tolerance: 0.05,
            event_lag_s: 0.1,
        }
    }
}

impl QaSettings {
    /// Check ranges.
    pub fn validate(&self) -> Result<()> {
        // Thresholds "beyond which" something is reported: above 0, infinite = never.
        let pos = |name: &str, v: f64, unit: &str| {
            check(
                name,
                v > 0.0,
                &format!("expected a threshold above 0 {unit} (inf: never)"),
            )
        };
        pos(
            "signal.qa.spike_acceleration_m_s2",
            self.spike_acceleration_m_s2,
            "m/s²",
        )?;
        pos("signal.qa.max_spike_s", self.max_spike_s, "s")?;
        pos("signal.qa.spike_min_m", self.spike_min_m, "m")?;
        pos("signal.qa.rigidity_tolerance_m", self.rigidity_tolerance_m, "m")?;
        pos("signal.qa.force_offset_n", self.force_offset_n, "N")?;
        pos("signal.qa.mass_tolerance", self.mass_tolerance, "(fraction)")?;
        pos("signal.qa.event_lag_s", self.event_lag_s, "s")
    }
}

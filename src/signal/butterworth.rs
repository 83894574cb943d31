//! Second-order Butterworth low-pass, applied forward and backward (zero lag), with the
//! same odd-reflection padding and steady-state initial conditions as scipy's `filtfilt`.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

pub use crate::settings::CutoffConvention;

/// A digital biquad (a0 = 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Biquad {
    pub b: [f64; 3],
    pub a: [f64; 3],
}

/// Winter's two-pass correction factor C = (√2 − 1)^(1/4) ≈ 0.80224.
pub(crate) fn winter_c() -> f64 {
    (std::f64::consts::SQRT_2 - 1.0).powf(0.25)
}

/// Design a 2nd-order Butterworth low-pass (bilinear transform, pre-warped).
pub fn design(cutoff_hz: f64, rate_hz: f64, convention: CutoffConvention) -> Result<Biquad> {
    if !(rate_hz > 0.0 && rate_hz.is_finite()) {
        return Err(Error::Signal(format!("sampling rate {rate_hz} Hz must be > 0")));
    }
    if !(cutoff_hz > 0.0) || !cutoff_hz.is_finite() {
        return Err(Error::Signal(format!("cut-off {cutoff_hz} Hz must be > 0")));
    }
    let nyquist = rate_hz / 2.0;
    if cutoff_hz >= nyquist {
        return Err(Error::Signal(format!(
            "cut-off {cutoff_hz} Hz must be below the Nyquist frequency {nyquist} Hz (rate {rate_hz} Hz)"
        )));
    }
    let mut k = (std::f64::consts::PI * cutoff_hz / rate_hz).tan();
    if convention == CutoffConvention::Winter {
        k /= winter_c();
    }
    let s2 = std::f64::consts::SQRT_2;
    let d = 1.0 + s2 * k + k * k;
    Ok(Biquad {
        b: [k * k / d, 2.0 * k * k / d, k * k / d],
        a: [1.0, 2.0 * (k * k - 1.0) / d, (1.0 - s2 * k + k * k) / d],
    })
}

impl From<Biquad> for super::iir::Iir {
    fn from(q: Biquad) -> Self {
        super::iir::Iir {
            b: q.b.to_vec(),
            a: q.a.to_vec(),
        }
    }
}

impl Biquad {
    /// Steady-state initial conditions for a unit step (scipy `lfilter_zi`).
    pub fn zi(&self) -> [f64; 2] {
        let [b0, b1, b2] = self.b;
        let [_, a1, a2] = self.a;
        // (I − Aᵀ) zi = B with A the companion matrix of a.
        let (m00, m01, m10, m11) = (1.0 + a1, -1.0, a2, 1.0);
        let (r0, r1) = (b1 - a1 * b0, b2 - a2 * b0);
        let det = m00 * m11 - m01 * m10;
        [(r0 * m11 - m01 * r1) / det, (m00 * r1 - m10 * r0) / det]
    }

    /// One pass (transposed direct form II) from state `z`.
    pub fn lfilter(&self, x: &[f64], mut z: [f64; 2]) -> Vec<f64> {
        let [b0, b1, b2] = self.b;
        let [_, a1, a2] = self.a;
        x.iter()
            .map(|&xn| {
                let y = b0 * xn + z[0];
                z[0] = b1 * xn - a1 * y + z[1];
                z[1] = b2 * xn - a2 * y;
                y
            })
            .collect()
    }
}

/// Minimum number of samples `filtfilt` accepts.
pub(crate) const MIN_SAMPLES: usize = 10;

/// Zero-lag filtering with odd-reflection padding of `padlen` samples at each end
/// (clamped to n − 1), as scipy `filtfilt(b, a, x, padtype='odd', padlen=padlen)`.
pub fn filtfilt(f: &Biquad, x: &[f64], padlen: usize) -> Result<Vec<f64>> {
    let n = x.len();
    if n < MIN_SAMPLES {
        return Err(Error::Signal(format!(
            "a signal of {n} samples is too short to filter (needs at least {MIN_SAMPLES})"
        )));
    }
    if x.iter().any(|v| !v.is_finite()) {
        return Err(Error::Signal("signal holds NaN or infinite values".into()));
    }
    // The general transfer-function filter does the passes (scipy's algorithm).
    super::iir::Iir::from(*f).filtfilt(x, padlen.min(n - 1))
}

/// Filter settings for one kind of signal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub(crate) struct LowPass {
    pub cutoff_hz: f64,
    pub convention: CutoffConvention,
    /// Padding at each end, in seconds of signal (odd reflection).
    pub pad_s: f64,
}

impl LowPass {
    /// Filter a uniformly sampled signal at `rate_hz`.
    pub fn apply(&self, x: &[f64], rate_hz: f64) -> Result<Vec<f64>> {
        let f = design(self.cutoff_hz, rate_hz, self.convention)?;
        let pad = ((self.pad_s * rate_hz).round() as usize).max(9);
        filtfilt(&f, x, pad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coefficients_match_method_md() {
        let f = design(4.0, 100.0, CutoffConvention::Matlab).unwrap();
        assert!((f.b[0] - 1.33592e-2).abs() < 1e-6);
        assert!((f.a[1] + 1.6474600).abs() < 1e-6);
        assert!((f.a[2] - 0.7008968).abs() < 1e-6);
    }

    #[test]
    fn bad_cutoffs_are_refused() {
        assert!(design(0.0, 100.0, CutoffConvention::Matlab).is_err());
        assert!(design(-1.0, 100.0, CutoffConvention::Matlab).is_err());
        assert!(design(50.0, 100.0, CutoffConvention::Matlab).is_err());
        let e = design(60.0, 100.0, CutoffConvention::Matlab).unwrap_err().to_string();
        assert!(e.contains("Nyquist"), "{e}");
        let f = design(4.0, 100.0, CutoffConvention::Matlab).unwrap();
        assert!(
            filtfilt(&f, &[1.0; 5], 9)
                .unwrap_err()
                .to_string()
                .contains("too short")
        );
    }

    fn gain_at(freq: f64, conv: CutoffConvention) -> f64 {
        // Amplitude of a long filtered sinusoid at the centre of the record.
        let rate = 1000.0;
        let x: Vec<f64> = (0..20000)
            .map(|k| (2.0 * std::f64::consts::PI * freq * k as f64 / rate).sin())
            .collect();
        let y = LowPass {
            cutoff_hz: 10.0,
            convention: conv,
            pad_s: 1.0,
        }
        .apply(&x, rate)
        .unwrap();
        let mid = &y[8000..12000];
        mid.iter().fold(0.0f64, |m, v| m.max(v.abs()))
    }

    #[test]
    fn double_pass_gain_follows_the_convention() {
        // MATLAB convention: −6 dB (0.5) at f_c; Winter: −3 dB (1/√2) at f_c.
        assert!((gain_at(10.0, CutoffConvention::Matlab) - 0.5).abs() < 2e-3);
        assert!((gain_at(10.0, CutoffConvention::Winter) - std::f64::consts::FRAC_1_SQRT_2).abs() < 2e-3);
    }

    #[test]
    fn zero_lag_on_a_slow_sinusoid() {
        let rate = 100.0;
        let x: Vec<f64> = (0..500)
            .map(|k| (2.0 * std::f64::consts::PI * 0.5 * k as f64 / rate).sin())
            .collect();
        let y = LowPass {
            cutoff_hz: 6.0,
            convention: CutoffConvention::Matlab,
            pad_s: 1.0,
        }
        .apply(&x, rate)
        .unwrap();
        let err = x[100..400]
            .iter()
            .zip(&y[100..400])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-4, "{err}");
    }

    /// A biquad through the general filter equals the closed-form biquad code: steady state
    /// and one pass.
    #[test]
    fn the_general_filter_equals_the_biquad() {
        let q = design(6.0, 100.0, CutoffConvention::Matlab).unwrap();
        let x: Vec<f64> = (0..300).map(|k| (k as f64 * 0.37).sin() + 0.01 * k as f64).collect();
        let g = super::super::iir::Iir::from(q);
        let (zq, zg) = (q.zi(), g.zi());
        assert!((zq[0] - zg[0]).abs() < 1e-14 && (zq[1] - zg[1]).abs() < 1e-14);
        let y1 = q.lfilter(&x, [0.3, -0.1]);
        let y2 = g.lfilter(&x, vec![0.3, -0.1]);
        let err = y1.iter().zip(&y2).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(err < 1e-12, "{err}");
    }
}

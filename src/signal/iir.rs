//! Digital IIR filters of any order as transfer functions (b, a), designed and run exactly
//! as scipy.signal does it: `butter` (analog prototype → band transform → bilinear with
//! pre-warped edges), `lfilter` (transposed direct form II), `lfilter_zi` and `filtfilt`
//! with odd padding. The EMG band-pass uses it so that its output can be checked against
//! scipy sample by sample (tests/emg.rs, fixture made by tools/emg_scipy_fixture.py).

use crate::error::{Error, Result};
use nalgebra::{Complex, DMatrix, DVector};

/// A transfer function b(z⁻¹)/a(z⁻¹), a[0] = 1.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Iir {
    pub b: Vec<f64>,
    pub a: Vec<f64>,
}

fn check_edge(what: &str, hz: f64, rate_hz: f64) -> Result<()> {
    if !(rate_hz > 0.0 && rate_hz.is_finite()) {
        return Err(Error::Signal(format!("sampling rate {rate_hz} Hz must be > 0")));
    }
    if !(hz > 0.0 && hz.is_finite()) {
        return Err(Error::Signal(format!("{what} {hz} Hz must be > 0")));
    }
    if hz >= rate_hz / 2.0 {
        return Err(Error::Signal(format!(
            "{what} {hz} Hz must be below the Nyquist frequency {} Hz (rate {rate_hz} Hz)",
            rate_hz / 2.0
        )));
    }
    Ok(())
}

/// Coefficients of Π (x − r) for roots r (numpy `poly`), real parts.
fn poly(roots: &[Complex<f64>]) -> Vec<f64> {
    let mut c = vec![Complex::new(1.0, 0.0)];
    for r in roots {
        let mut next = vec![Complex::new(0.0, 0.0); c.len() + 1];
        for (i, ci) in c.iter().enumerate() {
            next[i] += ci;
            next[i + 1] -= ci * r;
        }
        c = next;
    }
    c.iter().map(|v| v.re).collect()
}

/// Butterworth band-pass of prototype order `order` (a transfer function of order
/// 2·order), pass band `low_hz`–`high_hz`: scipy `butter(order, [low, high], 'bandpass', fs=rate)`.
pub(crate) fn butter_bandpass(order: usize, low_hz: f64, high_hz: f64, rate_hz: f64) -> Result<Iir> {
    check_edge("band-pass low edge", low_hz, rate_hz)?;
    check_edge("band-pass high edge", high_hz, rate_hz)?;
    if low_hz >= high_hz {
        return Err(Error::Signal(format!(
            "band-pass low edge {low_hz} Hz must be below its high edge {high_hz} Hz"
        )));
    }
    if order == 0 {
        return Err(Error::Signal("filter order must be ≥ 1".into()));
    }
    // scipy normalises to Nyquist and designs with fs = 2: warped = 4 tan(π Wn / 2).
    let fs = 2.0;
    let warp = |hz: f64| 2.0 * fs * (std::f64::consts::PI * (hz / (rate_hz / 2.0)) / fs).tan();
    let (w1, w2) = (warp(low_hz), warp(high_hz));
    let (bw, wo) = (w2 - w1, (w1 * w2).sqrt());
    let n = order as f64;
    // Analog prototype poles (buttap), unit gain, no zeros.
    let proto: Vec<Complex<f64>> = (0..order)
        .map(|k| {
            let m = -n + 1.0 + 2.0 * k as f64;
            -Complex::new(0.0, std::f64::consts::PI * m / (2.0 * n)).exp()
        })
        .collect();
    // Low-pass → band-pass (lp2bp_zpk): each pole splits in two, `order` zeros at 0.
    let mut poles = Vec::with_capacity(2 * order);
    let mut plus = Vec::new();
    let mut minus = Vec::new();
    for p in &proto {
        let p_lp = p * (bw / 2.0);
        let root = (p_lp * p_lp - Complex::new(wo * wo, 0.0)).sqrt();
        plus.push(p_lp + root);
        minus.push(p_lp - root);
    }
    poles.extend(plus);
    poles.extend(minus);
    let zeros = vec![Complex::new(0.0, 0.0); order];
    let k_analog = bw.powi(order as i32);
    // Bilinear transform (bilinear_zpk) with fs2 = 2 fs.
    let fs2 = Complex::new(2.0 * fs, 0.0);
    let mut zeros_z: Vec<Complex<f64>> = zeros.iter().map(|z| (fs2 + z) / (fs2 - z)).collect();
    let poles_z: Vec<Complex<f64>> = poles.iter().map(|p| (fs2 + p) / (fs2 - p)).collect();
    zeros_z.extend(std::iter::repeat_n(Complex::new(-1.0, 0.0), poles.len() - zeros.len()));
    let num: Complex<f64> = zeros.iter().map(|z| fs2 - z).product();
    let den: Complex<f64> = poles.iter().map(|p| fs2 - p).product();
    let k = k_analog * (num / den).re;
    let b = poly(&zeros_z).into_iter().map(|c| c * k).collect();
    Ok(Iir { b, a: poly(&poles_z) })
}

impl Iir {
    fn order(&self) -> usize {
        self.a.len().max(self.b.len())
    }

    fn padded(&self) -> (Vec<f64>, Vec<f64>) {
        let n = self.order();
        let mut b = self.b.clone();
        let mut a = self.a.clone();
        b.resize(n, 0.0);
        a.resize(n, 0.0);
        let a0 = a[0];
        (b.iter().map(|v| v / a0).collect(), a.iter().map(|v| v / a0).collect())
    }

    /// Steady-state state for a unit step (scipy `lfilter_zi`).
    pub fn zi(&self) -> Vec<f64> {
        let (b, a) = self.padded();
        let n = b.len();
        if n < 2 {
            return Vec::new();
        }
        // (I − Cᵀ) zi = b[1:] − a[1:] b[0], C the companion matrix of a.
        let m = n - 1;
        let mut i_minus_ct = DMatrix::<f64>::identity(m, m);
        for j in 0..m {
            // companion(a): first row −a[1:], ones on the sub-diagonal; transposed.
            i_minus_ct[(j, 0)] += a[j + 1];
            if j + 1 < m {
                i_minus_ct[(j, j + 1)] -= 1.0;
            }
        }
        let rhs = DVector::from_iterator(m, (0..m).map(|j| b[j + 1] - a[j + 1] * b[0]));
        i_minus_ct
            .lu()
            .solve(&rhs)
            .map(|v| v.iter().copied().collect())
            .unwrap_or_else(|| vec![0.0; m])
    }

    /// One pass from state `z` (transposed direct form II, scipy `lfilter`).
    pub fn lfilter(&self, x: &[f64], mut z: Vec<f64>) -> Vec<f64> {
        let (b, a) = self.padded();
        let m = b.len() - 1;
        z.resize(m, 0.0);
        x.iter()
            .map(|&xn| {
                let y = b[0] * xn + z.first().copied().unwrap_or(0.0);
                for i in 0..m {
                    let next = if i + 1 < m { z[i + 1] } else { 0.0 };
                    z[i] = b[i + 1] * xn - a[i + 1] * y + next;
                }
                y
            })
            .collect()
    }

    /// scipy's default `filtfilt` padding: 3 · max(len(a), len(b)).
    pub fn default_padlen(&self) -> usize {
        3 * self.order()
    }

    /// Zero-lag filtering, scipy `filtfilt(b, a, x, padtype='odd', padlen=padlen)`;
    /// refused (not clamped, as scipy) when the signal is not longer than the padding.
    pub fn filtfilt(&self, x: &[f64], padlen: usize) -> Result<Vec<f64>> {
        let n = x.len();
        if n <= padlen {
            return Err(Error::Signal(format!(
                "a signal of {n} samples is too short for this filter (needs more than {padlen})"
            )));
        }
        if x.iter().any(|v| !v.is_finite()) {
            return Err(Error::Signal("signal holds NaN or infinite values".into()));
        }
        let p = padlen;
        let mut ext = Vec::with_capacity(n + 2 * p);
        for i in (1..=p).rev() {
            ext.push(2.0 * x[0] - x[i]);
        }
        ext.extend_from_slice(x);
        for i in 1..=p {
            ext.push(2.0 * x[n - 1] - x[n - 1 - i]);
        }
        let zi = self.zi();
        let x0 = ext[0];
        let mut y = self.lfilter(&ext, zi.iter().map(|z| z * x0).collect());
        y.reverse();
        let y0 = y[0];
        let mut y = self.lfilter(&y, zi.iter().map(|z| z * y0).collect());
        y.reverse();
        Ok(y[p..p + n].to_vec())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The order-2 band-pass from scipy 1.17 `butter(2, [20, 450], 'bandpass', fs=2000)`,
    /// printed with repr(): an independent check of the design.
    #[test]
    fn band_pass_coefficients_equal_scipy() {
        let f = butter_bandpass(2, 20.0, 450.0, 2000.0).unwrap();
        let b = [0.23130797944426512, 0.0, -0.46261595888853024, 0.0, 0.23130797944426512];
        let a = [
            1.0,
            -2.14009459826319,
            1.552889335821075,
            -0.5922328575740206,
            0.1833777832012321,
        ];
        for (x, y) in f.b.iter().zip(b).chain(f.a.iter().zip(a)) {
            assert!((x - y).abs() < 1e-13, "{:?} {:?}", f.b, f.a);
        }
        assert!(
            butter_bandpass(2, 20.0, 1000.0, 2000.0)
                .unwrap_err()
                .to_string()
                .contains("Nyquist")
        );
    }
}

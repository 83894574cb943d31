//! Resampling uniformly sampled signals at other times (linear interpolation; used on
//! force data already low-pass filtered well below both rates).

/// Value of a uniformly sampled signal (first sample at `t0`, rate `rate_hz`) at time `t`;
/// NaN outside the record.
pub fn linear(t0: f64, rate_hz: f64, y: &[f64], t: f64) -> f64 {
    if y.is_empty() {
        return f64::NAN;
    }
    let s = (t - t0) * rate_hz;
    let n = y.len();
    if s < -1e-9 || s > (n - 1) as f64 + 1e-9 {
        return f64::NAN;
    }
    let s = s.clamp(0.0, (n - 1) as f64);
    let i = (s.floor() as usize).min(n.saturating_sub(2));
    if n == 1 {
        return y[0];
    }
    let w = s - i as f64;
    y[i] * (1.0 - w) + y[i + 1] * w
}

/// Vector version of [`linear`].
pub fn linear_vec3(t0: f64, rate_hz: f64, y: &[crate::math::Vec3], t: f64) -> crate::math::Vec3 {
    let n = y.len();
    let s = (t - t0) * rate_hz;
    if n == 0 || s < -1e-9 || s > (n - 1) as f64 + 1e-9 {
        return crate::math::nan3();
    }
    if n == 1 {
        return y[0];
    }
    let s = s.clamp(0.0, (n - 1) as f64);
    let i = (s.floor() as usize).min(n - 2);
    let w = s - i as f64;
    y[i] * (1.0 - w) + y[i + 1] * w
}

#[cfg(test)]
mod tests {
    #[test]
    fn interpolates_and_refuses_outside() {
        let y = [0.0, 10.0, 20.0];
        assert!((super::linear(1.0, 10.0, &y, 1.05) - 5.0).abs() < 1e-12);
        assert!((super::linear(1.0, 10.0, &y, 1.2) - 20.0).abs() < 1e-12);
        assert!(super::linear(1.0, 10.0, &y, 1.3).is_nan());
        assert!(super::linear(1.0, 10.0, &y, 0.9).is_nan());
    }
}

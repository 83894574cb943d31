//! Resampling uniformly sampled signals at other times (linear interpolation; used on
//! force data already low-pass filtered well below both rates).

/// Value of a uniformly sampled signal of vectors (first sample at `t0`, rate `rate_hz`) at
/// time `t`, linearly interpolated; NaN outside the record.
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
        let v = |x: f64| crate::math::Vec3::new(x, -x, 2.0 * x);
        let y = [v(0.0), v(10.0), v(20.0)];
        assert!((super::linear_vec3(1.0, 10.0, &y, 1.05) - v(5.0)).norm() < 1e-12);
        assert!((super::linear_vec3(1.0, 10.0, &y, 1.2) - v(20.0)).norm() < 1e-12);
        assert!(super::linear_vec3(1.0, 10.0, &y, 1.3).x.is_nan());
        assert!(super::linear_vec3(1.0, 10.0, &y, 0.9).x.is_nan());
    }
}

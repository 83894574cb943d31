//! Cubic interpolating splines with not-a-knot end conditions (MATLAB `spline`), with
//! first and second derivatives from the piecewise polynomials.

use crate::error::{Error, Result};

/// A cubic spline through (x_i, y_i).
#[derive(Debug, Clone)]
pub(crate) struct CubicSpline {
    x: Vec<f64>,
    y: Vec<f64>,
    /// Second derivatives at the knots.
    m: Vec<f64>,
}

impl CubicSpline {
    /// Build a not-a-knot spline; `x` strictly increasing, at least 2 points.
    pub fn new(x: &[f64], y: &[f64]) -> Result<CubicSpline> {
        let n = x.len();
        if n != y.len() {
            return Err(Error::Signal(format!("spline: {n} abscissae for {} values", y.len())));
        }
        if n < 2 {
            return Err(Error::Signal(format!("spline needs at least 2 points, got {n}")));
        }
        if x.windows(2).any(|w| !(w[1] > w[0])) {
            return Err(Error::Signal("spline abscissae must increase strictly".into()));
        }
        if y.iter().any(|v| !v.is_finite()) {
            return Err(Error::Signal("spline values must be finite".into()));
        }
        let m = match n {
            2 => vec![0.0, 0.0],
            3 => {
                // Not-a-knot with 3 points: the single parabola through them.
                let d0 = (y[1] - y[0]) / (x[1] - x[0]);
                let d1 = (y[2] - y[1]) / (x[2] - x[1]);
                let c = 2.0 * (d1 - d0) / (x[2] - x[0]);
                vec![c, c, c]
            }
            _ => second_derivatives(x, y),
        };
        Ok(CubicSpline {
            x: x.to_vec(),
            y: y.to_vec(),
            m,
        })
    }

    fn segment(&self, t: f64) -> usize {
        let n = self.x.len();
        match self.x.partition_point(|&xi| xi <= t) {
            0 => 0,
            i if i >= n => n - 2,
            i => i - 1,
        }
    }

    /// Value, first and second derivative at `t` (end polynomials extrapolate).
    pub fn eval3(&self, t: f64) -> (f64, f64, f64) {
        let i = self.segment(t);
        let h = self.x[i + 1] - self.x[i];
        let (m0, m1) = (self.m[i], self.m[i + 1]);
        let dt = t - self.x[i];
        let b = (self.y[i + 1] - self.y[i]) / h - h * (2.0 * m0 + m1) / 6.0;
        let c3 = (m1 - m0) / (6.0 * h);
        let v = self.y[i] + dt * (b + dt * (0.5 * m0 + dt * c3));
        let d1 = b + dt * (m0 + 3.0 * c3 * dt);
        let d2 = m0 + 6.0 * c3 * dt;
        (v, d1, d2)
    }

    /// Value at `t`.
    pub fn eval(&self, t: f64) -> f64 {
        self.eval3(t).0
    }
}

fn second_derivatives(x: &[f64], y: &[f64]) -> Vec<f64> {
    let n = x.len();
    let h: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
    let d: Vec<f64> = (0..n - 1).map(|i| (y[i + 1] - y[i]) / h[i]).collect();
    // Unknowns M_1..M_{n-2}; rows i = 1..n-2.
    let k = n - 2;
    let mut lo = vec![0.0; k];
    let mut di = vec![0.0; k];
    let mut up = vec![0.0; k];
    let mut rhs = vec![0.0; k];
    for r in 0..k {
        let i = r + 1;
        lo[r] = h[i - 1];
        di[r] = 2.0 * (h[i - 1] + h[i]);
        up[r] = h[i];
        rhs[r] = 6.0 * (d[i] - d[i - 1]);
    }
    // Not-a-knot: M_0 = ((h0+h1) M_1 − h0 M_2)/h1 folded into row 1.
    let (h0, h1) = (h[0], h[1]);
    di[0] += lo[0] * (h0 + h1) / h1;
    up[0] -= lo[0] * h0 / h1;
    lo[0] = 0.0;
    let (ha, hb) = (h[n - 3], h[n - 2]);
    // M_{n-1} = ((ha+hb) M_{n-2} − hb M_{n-3})/ha folded into the last row.
    let last = k - 1;
    di[last] += up[last] * (ha + hb) / ha;
    lo[last] -= up[last] * hb / ha;
    up[last] = 0.0;
    let inner = if k == 1 {
        vec![rhs[0] / di[0]]
    } else {
        thomas(&lo, &di, &up, &rhs)
    };
    let mut m = vec![0.0; n];
    m[1..n - 1].copy_from_slice(&inner);
    m[0] = ((h0 + h1) * m[1] - h0 * m[2]) / h1;
    m[n - 1] = ((ha + hb) * m[n - 2] - hb * m[n - 3]) / ha;
    m
}

/// Tridiagonal solve (lo[0] and up[k-1] unused).
fn thomas(lo: &[f64], di: &[f64], up: &[f64], rhs: &[f64]) -> Vec<f64> {
    let k = di.len();
    let mut c = vec![0.0; k];
    let mut d = vec![0.0; k];
    c[0] = up[0] / di[0];
    d[0] = rhs[0] / di[0];
    for i in 1..k {
        let den = di[i] - lo[i] * c[i - 1];
        c[i] = if i + 1 < k { up[i] / den } else { 0.0 };
        d[i] = (rhs[i] - lo[i] * d[i - 1]) / den;
    }
    let mut out = vec![0.0; k];
    out[k - 1] = d[k - 1];
    for i in (0..k - 1).rev() {
        out[i] = d[i] - c[i] * out[i + 1];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reproduces_cubics_exactly_with_derivatives() {
        let f = |t: f64| 0.3 * t * t * t - 2.0 * t * t + t - 4.0;
        let x: Vec<f64> = [0.0, 0.4, 1.1, 1.5, 2.7, 3.0, 4.2].to_vec();
        let y: Vec<f64> = x.iter().map(|&t| f(t)).collect();
        let s = CubicSpline::new(&x, &y).unwrap();
        for t in [0.1, 0.9, 2.0, 3.3, 4.0, -0.5, 4.5] {
            let (v, d1, d2) = s.eval3(t);
            assert!((v - f(t)).abs() < 1e-10, "{t}");
            assert!((d1 - (0.9 * t * t - 4.0 * t + 1.0)).abs() < 1e-9);
            assert!((d2 - (1.8 * t - 4.0)).abs() < 1e-9);
        }
        // Four points: still exact for a cubic.
        let s4 = CubicSpline::new(&x[..4], &y[..4]).unwrap();
        assert!((s4.eval(0.7) - f(0.7)).abs() < 1e-10);
        let s3 = CubicSpline::new(&x[..3], &[1.0, 2.0, 5.0]).unwrap();
        assert!((s3.eval(0.4) - 2.0).abs() < 1e-12);
    }

    #[test]
    fn interpolates_a_sine_to_high_order() {
        let x: Vec<f64> = (0..50).map(|k| k as f64 * 0.1).collect();
        let y: Vec<f64> = x.iter().map(|t| t.sin()).collect();
        let s = CubicSpline::new(&x, &y).unwrap();
        let (v, d1, d2) = s.eval3(2.55);
        assert!((v - 2.55f64.sin()).abs() < 1e-5);
        assert!((d1 - 2.55f64.cos()).abs() < 1e-4);
        assert!((d2 + 2.55f64.sin()).abs() < 5e-3);
    }

    #[test]
    fn bad_input_is_an_error() {
        assert!(CubicSpline::new(&[0.0], &[1.0]).is_err());
        assert!(CubicSpline::new(&[0.0, 0.0, 1.0], &[1.0, 2.0, 3.0]).is_err());
        assert!(CubicSpline::new(&[0.0, 1.0], &[1.0, f64::NAN]).is_err());
    }
}

//! OpenSim's SimmSpline: the cubic spline of Forsythe, Malcolm & Moler (1977) — end
//! conditions matching the third derivative of the cubic through the first (last) four
//! knots — with linear extrapolation beyond the knots. gait2392's moving path points are
//! SimmSplines of the knee angle.

/// A SimmSpline y(x) with its coefficients: y = y_i + b_i dx + c_i dx² + d_i dx³.
#[derive(Debug, Clone, PartialEq)]
pub struct SimmSpline {
    x: Vec<f64>,
    y: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    d: Vec<f64>,
}

impl SimmSpline {
    /// Build from knots (x strictly increasing, at least 2). None otherwise.
    pub fn new(x: &[f64], y: &[f64]) -> Option<SimmSpline> {
        let n = x.len();
        if n < 2 || y.len() != n || x.windows(2).any(|w| !(w[1] > w[0])) {
            return None;
        }
        let (mut b, mut c, mut d) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        if n == 2 {
            b[0] = (y[1] - y[0]) / (x[1] - x[0]);
            b[1] = b[0];
            return Some(SimmSpline {
                x: x.to_vec(),
                y: y.to_vec(),
                b,
                c,
                d,
            });
        }
        // Tridiagonal system: b diagonal, d off-diagonal, c right-hand side (FMM `spline`).
        let nm1 = n - 1;
        d[0] = x[1] - x[0];
        c[1] = (y[1] - y[0]) / d[0];
        for i in 1..nm1 {
            d[i] = x[i + 1] - x[i];
            b[i] = 2.0 * (d[i - 1] + d[i]);
            c[i + 1] = (y[i + 1] - y[i]) / d[i];
            c[i] = c[i + 1] - c[i];
        }
        b[0] = -d[0];
        b[nm1] = -d[n - 2];
        c[0] = 0.0;
        c[nm1] = 0.0;
        if n > 3 {
            c[0] = c[2] / (x[3] - x[1]) - c[1] / (x[2] - x[0]);
            c[nm1] = c[n - 2] / (x[nm1] - x[n - 3]) - c[n - 3] / (x[n - 2] - x[n - 4]);
            c[0] = c[0] * d[0] * d[0] / (x[3] - x[0]);
            c[nm1] = -c[nm1] * d[n - 2] * d[n - 2] / (x[nm1] - x[n - 4]);
        }
        for i in 1..n {
            let t = d[i - 1] / b[i - 1];
            b[i] -= t * d[i - 1];
            c[i] -= t * c[i - 1];
        }
        c[nm1] /= b[nm1];
        for i in (0..nm1).rev() {
            c[i] = (c[i] - d[i] * c[i + 1]) / b[i];
        }
        b[nm1] = (y[nm1] - y[n - 2]) / d[n - 2] + d[n - 2] * (c[n - 2] + 2.0 * c[nm1]);
        for i in 0..nm1 {
            b[i] = (y[i + 1] - y[i]) / d[i] - d[i] * (c[i + 1] + 2.0 * c[i]);
            d[i] = (c[i + 1] - c[i]) / d[i];
            c[i] *= 3.0;
        }
        c[nm1] *= 3.0;
        d[nm1] = d[n - 2];
        Some(SimmSpline {
            x: x.to_vec(),
            y: y.to_vec(),
            b,
            c,
            d,
        })
    }

    /// The same spline with every value mapped by y ↦ a·y + k (exact: a spline is linear in
    /// its values and reproduces constants).
    pub fn affine(&self, a: f64, k: f64) -> SimmSpline {
        SimmSpline {
            x: self.x.clone(),
            y: self.y.iter().map(|v| a * v + k).collect(),
            b: self.b.iter().map(|v| a * v).collect(),
            c: self.c.iter().map(|v| a * v).collect(),
            d: self.d.iter().map(|v| a * v).collect(),
        }
    }

    /// Value, first and second derivative at `u`.
    pub fn eval2(&self, u: f64) -> (f64, f64, f64) {
        let n = self.x.len();
        if u < self.x[0] || u > self.x[n - 1] {
            let (v, d) = self.eval(u);
            return (v, d, 0.0);
        }
        let i = self.x.partition_point(|&k| k <= u).saturating_sub(1).min(n - 2);
        let dx = u - self.x[i];
        let (v, d) = self.eval(u);
        (v, d, 2.0 * self.c[i] + 6.0 * dx * self.d[i])
    }

    /// Value and first derivative at `u`.
    pub fn eval(&self, u: f64) -> (f64, f64) {
        let n = self.x.len();
        if u < self.x[0] {
            return (self.y[0] + (u - self.x[0]) * self.b[0], self.b[0]);
        }
        if u > self.x[n - 1] {
            return (self.y[n - 1] + (u - self.x[n - 1]) * self.b[n - 1], self.b[n - 1]);
        }
        let i = self.x.partition_point(|&k| k <= u).saturating_sub(1).min(n - 2);
        let dx = u - self.x[i];
        (
            self.y[i] + dx * (self.b[i] + dx * (self.c[i] + dx * self.d[i])),
            self.b[i] + dx * (2.0 * self.c[i] + 3.0 * dx * self.d[i]),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cubic is reproduced exactly (the end conditions are the cubic's own third
    /// derivative), the knots are interpolated, the derivative matches finite differences,
    /// and the affine map equals mapping the knots.
    #[test]
    fn reproduces_cubics_and_interpolates() {
        let f = |x: f64| 0.3 - 0.2 * x + 0.7 * x * x - 0.15 * x * x * x;
        let x = [-2.0944, -1.7, -1.2, -0.9, -0.5, -0.1, 0.0, 0.17];
        let y: Vec<f64> = x.iter().map(|v| f(*v)).collect();
        let s = SimmSpline::new(&x, &y).unwrap();
        for k in 0..50 {
            let u = -2.0 + k as f64 * 0.04;
            assert!((s.eval(u).0 - f(u)).abs() < 1e-12, "{u}");
            let fd = (s.eval(u + 1e-6).0 - s.eval(u - 1e-6).0) / 2e-6;
            assert!((fd - s.eval(u).1).abs() < 1e-7);
        }
        let y2: Vec<f64> = y.iter().map(|v| 1.03 * v + 0.15).collect();
        let (a, b) = (SimmSpline::new(&x, &y2).unwrap(), s.affine(1.03, 0.15));
        for u in [-2.5, -1.0, 0.05, 0.3] {
            assert!((a.eval(u).0 - b.eval(u).0).abs() < 1e-12 && (a.eval(u).1 - b.eval(u).1).abs() < 1e-12);
        }
        assert!(SimmSpline::new(&[0.0, 0.0], &[1.0, 2.0]).is_none());
        for u in [-1.9, -0.7, 0.1] {
            let fd = (s.eval(u + 1e-5).1 - s.eval(u - 1e-5).1) / 2e-5;
            assert!((fd - s.eval2(u).2).abs() < 1e-6, "{u}");
        }
    }
}

//! Small linear-algebra vocabulary shared by every stage (nalgebra underneath).

pub use nalgebra::{DMatrix, DVector, Matrix3, Matrix4, Vector3, Vector4};

/// A 3-vector in metres, newtons, ... (SI everywhere inside gaitlab).
pub type Vec3 = Vector3<f64>;
/// A 3×3 matrix (rotations, inertia tensors).
pub type Mat3 = Matrix3<f64>;

/// A vector whose components are all NaN: the marker "gap" value.
pub fn nan3() -> Vec3 {
    Vec3::new(f64::NAN, f64::NAN, f64::NAN)
}

/// True when every component is finite.
pub(crate) fn is_finite3(v: &Vec3) -> bool {
    v.x.is_finite() && v.y.is_finite() && v.z.is_finite()
}

/// Skew-symmetric matrix ã with ã b = a × b.
pub(crate) fn skew(a: &Vec3) -> Mat3 {
    Mat3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Midpoint of two points.
pub fn mid(a: &Vec3, b: &Vec3) -> Vec3 {
    (a + b) * 0.5
}

/// Unit vector along `v`, or None when `v` is (nearly) zero or not finite.
pub fn unit(v: &Vec3) -> Option<Vec3> {
    let n = v.norm();
    if n > 1e-12 && n.is_finite() { Some(v / n) } else { None }
}

/// Median of finite values (None when there are none).
pub fn median(values: impl IntoIterator<Item = f64>) -> Option<f64> {
    let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

/// Least-squares rigid transform (R, t) with R a_i + t ≈ b_i (Kabsch; proper rotation).
pub fn kabsch(a: &[Vec3], b: &[Vec3]) -> Option<(Mat3, Vec3)> {
    let n = a.len();
    if n < 3 || b.len() != n {
        return None;
    }
    let ca = a.iter().sum::<Vec3>() / n as f64;
    let cb = b.iter().sum::<Vec3>() / n as f64;
    let mut h = Mat3::zeros();
    for (p, q) in a.iter().zip(b) {
        h += (p - ca) * (q - cb).transpose();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    // Degenerate (collinear) clusters have a tiny second singular value.
    let s = svd.singular_values;
    if s[1] < 1e-12 * s[0].max(1e-300) {
        return None;
    }
    let v = vt.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let r = v * Mat3::from_diagonal(&Vec3::new(1.0, 1.0, d)) * u.transpose();
    Some((r, cb - r * ca))
}

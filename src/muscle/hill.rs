//! Hill-type muscle with a rigid tendon (thesis §5.2, Kaplan 2000 curves; method.md §10)
//! and constant-thickness pennation (Eqs. 5.13–5.17). Curves are normalised by F0.

use std::f64::consts::PI;

pub use crate::settings::{Calibration, Curves, Legs, MuscleSettings, PathModel, Strength, Tendon};

impl Legs {
    /// `Auto` made concrete for a stride of `foot` (the right leg without one).
    pub fn resolve(self, foot: Option<crate::trial::Side>) -> Legs {
        match (self, foot) {
            (Legs::Auto, Some(crate::trial::Side::Left)) => Legs::Left,
            (Legs::Auto, _) => Legs::Right,
            (other, _) => other,
        }
    }
}

/// Thelen (2003)'s tendon force–strain curve at a strain ε0 at F0: an exponential toe (shape
/// 3) to 0.33 F0 at 0.609 ε0, then linear with slope 1.712/ε0 (F0 reached at ε0).
struct ThelenTendon {
    f_toe: f64,
    k_toe: f64,
    e_toe: f64,
    k_lin: f64,
}

impl ThelenTendon {
    fn at(strain_at_f0: f64) -> ThelenTendon {
        ThelenTendon {
            f_toe: 0.33,
            k_toe: 3.0,
            e_toe: 0.609 * strain_at_f0,
            k_lin: 1.712 / strain_at_f0,
        }
    }
}

/// Tendon strain ε at a tendon force F_T/F0 (Thelen 2003), the inverse of the force–strain
/// curve.
pub(crate) fn tendon_strain(force_norm: f64, strain_at_f0: f64) -> f64 {
    let t = ThelenTendon::at(strain_at_f0);
    let f = force_norm.max(0.0);
    if f <= t.f_toe {
        t.e_toe / t.k_toe * (1.0 + f * (t.k_toe.exp() - 1.0) / t.f_toe).ln()
    } else {
        t.e_toe + (f - t.f_toe) / t.k_lin
    }
}

/// Tendon force F_T/F0 at a strain ε (Thelen 2003), the inverse of [`tendon_strain`]; 0 for a
/// slack tendon (ε ≤ 0).
pub(crate) fn tendon_force_norm(strain: f64, strain_at_f0: f64) -> f64 {
    let t = ThelenTendon::at(strain_at_f0);
    let e = strain.max(0.0);
    if e <= t.e_toe {
        t.f_toe / (t.k_toe.exp() - 1.0) * ((t.k_toe * e / t.e_toe).exp() - 1.0)
    } else {
        t.f_toe + t.k_lin * (e - t.e_toe)
    }
}

impl Curves {
    /// Active force–length f_L(L_m/L0).
    pub fn force_length(self, l: f64) -> f64 {
        match self {
            Curves::Kaplan => force_length(l),
            Curves::Thelen2003 => (-(l - 1.0).powi(2) / 0.5).exp(),
            Curves::Degroote2016 => {
                const B: [[f64; 4]; 3] = [
                    [0.815, 1.055, 0.162, 0.063],
                    [0.433, 0.717, -0.030, 0.200],
                    [0.100, 1.000, 0.354, 0.000],
                ];
                B.iter()
                    .map(|b| b[0] * (-0.5 * (l - b[1]).powi(2) / (b[2] + b[3] * l).powi(2)).exp())
                    .sum()
            }
        }
    }

    /// f_L with its width scaled by `width` about L0 (1: the curve itself).
    pub fn force_length_scaled(self, l: f64, width: f64) -> f64 {
        self.force_length(1.0 + (l - 1.0) / width)
    }

    /// Force–velocity f_V at the fibre velocity `v_l0_per_s` (L0/s, lengthening positive),
    /// `kaplan_max` being the Kaplan curves' maximum velocity.
    pub fn force_velocity(self, v_l0_per_s: f64, kaplan_max: f64) -> f64 {
        match self {
            Curves::Kaplan => force_velocity(v_l0_per_s / kaplan_max),
            Curves::Thelen2003 => {
                let (af, flen) = (0.3, 1.8);
                let v = v_l0_per_s / 10.0;
                if v <= -1.0 {
                    0.0
                } else if v <= 0.0 {
                    (1.0 + v) / (1.0 - v / af)
                } else {
                    let k = (flen - 1.0) / (2.0 + 2.0 / af);
                    (v * flen + k) / (v + k)
                }
            }
            Curves::Degroote2016 => {
                // De Groote et al. 2016's fitted constants (d1 = −0.318 is not 1/π).
                #[allow(clippy::approx_constant)]
                let (d1, d2, d3, d4) = (-0.318, -8.149, -0.374, 0.886);
                let v = v_l0_per_s / 10.0;
                (d1 * (d2 * v + d3).asinh() + d4).max(0.0)
            }
        }
    }

    /// Passive force F_PE/F0 at L_m/L0.
    pub fn passive(self, l: f64) -> f64 {
        match self {
            Curves::Kaplan => passive(l),
            Curves::Thelen2003 | Curves::Degroote2016 => {
                if l <= 1.0 {
                    0.0
                } else {
                    ((4.0 * (l - 1.0) / 0.6).exp() - 1.0) / (4f64.exp() - 1.0)
                }
            }
        }
    }
}

/// Active force–length f_L = F_L/F0 at normalised fibre length L_m/L0 (Eq. 5.9): peak 1 at
/// 0.95, symmetric, never exactly zero.
pub(crate) fn force_length(l_norm: f64) -> f64 {
    let x = l_norm - 0.95;
    (-(2.25 * x).powi(4) - (0.25 * x).powi(2)).exp()
}

/// Force–velocity f_V = F_V/F0 at normalised fibre velocity L̇_m/L̇0, lengthening positive
/// (Eq. 5.10): 0 below −1, arctan law up to 0.2, plateau 1 + (π/4)/atan 5 above.
pub(crate) fn force_velocity(v_norm: f64) -> f64 {
    let a5 = 5f64.atan();
    if v_norm < -1.0 {
        0.0
    } else if v_norm <= 0.2 {
        1.0 + (5.0 * v_norm).atan() / a5
    } else {
        1.0 + PI / 4.0 / a5
    }
}

/// Passive force F_PE/F0 at normalised fibre length (Eq. 5.11): cubic above L0, 2 above 1.63 L0.
pub fn passive(l_norm: f64) -> f64 {
    if l_norm <= 1.0 {
        0.0
    } else if l_norm <= 1.63 {
        8.0 * (l_norm - 1.0).powi(3)
    } else {
        2.0
    }
}

/// Fibre state from the musculotendon length and velocity (rigid tendon, constant thickness).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fibre {
    /// Fibre length L_m (m).
    pub length_m: f64,
    /// Fibre velocity L̇_m (m/s, lengthening positive).
    pub velocity_m_per_s: f64,
    /// Pennation angle α (rad).
    pub pennation_rad: f64,
}

/// Eqs. 5.14, 5.15, 5.17; None when the musculotendon is not longer than its tendon
/// (the fibre would have to be perpendicular: the muscle is slack).
pub fn fibre(lmt_m: f64, lmt_dot: f64, l0_m: f64, lt_m: f64, alpha0_rad: f64) -> Option<Fibre> {
    let along = lmt_m - lt_m;
    if !(along > 0.0) {
        return None;
    }
    let thickness = l0_m * alpha0_rad.sin();
    let length_m = along.hypot(thickness);
    let cos = along / length_m;
    Some(Fibre {
        length_m,
        velocity_m_per_s: lmt_dot * cos,
        pennation_rad: thickness.atan2(along),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `auto` takes the analysed stride's leg (the right without one); a leg asked for stays.
    #[test]
    fn auto_legs_follow_the_analysed_stride() {
        use crate::trial::Side;
        assert_eq!(Legs::Auto.resolve(Some(Side::Left)), Legs::Left);
        assert_eq!(Legs::Auto.resolve(Some(Side::Right)), Legs::Right);
        assert_eq!(Legs::Auto.resolve(None), Legs::Right);
        assert_eq!(Legs::Right.resolve(Some(Side::Left)), Legs::Right);
        assert_eq!(Legs::Both.resolve(Some(Side::Left)), Legs::Both);
    }

    #[test]
    fn curves_match_the_listed_values_and_are_continuous() {
        assert!((force_length(0.95) - 1.0).abs() < 1e-15);
        assert!((force_length(1.0) - 0.9997).abs() < 1e-4);
        assert!((force_length(0.5) - force_length(1.4)).abs() < 1e-12);
        assert!((force_length(0.5) - 0.345).abs() < 2e-3, "{}", force_length(0.5));
        assert!((force_length(1.5) - 0.094).abs() < 2e-3, "{}", force_length(1.5));
        // Continuity points.
        assert!(force_velocity(-1.0).abs() < 1e-15);
        assert!((force_velocity(0.2) - force_velocity(0.2 + 1e-12)).abs() < 1e-9);
        assert!((force_velocity(0.0) - 1.0).abs() < 1e-15);
        assert!((force_velocity(1.0) - 1.5719).abs() < 1e-4);
        assert!((passive(1.63) - 2.0).abs() < 4.1e-4);
        assert_eq!(passive(0.99), 0.0);
    }

    /// The published shapes: Thelen's and De Groote's force–length peak at L0, their
    /// passive curves give F0 at 1.6 L0 (0.6 strain), the force–velocity curves are 0 at
    /// −Vmax, 1 isometric and reach their eccentric plateau (Thelen: Flen 1.8).
    /// Thelen 2003's tendon force–strain, written here from the paper, and its inverse.
    #[test]
    fn tendon_strain_inverts_thelens_tendon_curve() {
        let e0 = 0.033;
        let force = |e: f64| {
            let e_toe = 0.609 * e0;
            if e <= e_toe {
                0.33 / (3f64.exp() - 1.0) * ((3.0 * e / e_toe).exp() - 1.0)
            } else {
                1.712 / e0 * (e - e_toe) + 0.33
            }
        };
        // 1.712 and 0.609 are rounded in the paper: F0 is reached at ε0 to 4e-4.
        assert!(
            (tendon_strain(1.0, e0) - e0).abs() < 1e-3 * e0,
            "{}",
            tendon_strain(1.0, e0)
        );
        assert!((tendon_strain(0.33, e0) - 0.609 * e0).abs() < 1e-12);
        assert_eq!(tendon_strain(0.0, e0), 0.0);
        for i in 0..=40 {
            let e = 1.5 * e0 * i as f64 / 40.0;
            assert!((tendon_strain(force(e), e0) - e).abs() < 1e-12, "at strain {e}");
            assert!((tendon_force_norm(e, e0) - force(e)).abs() < 1e-12, "at strain {e}");
        }
    }

    #[test]
    fn thelen_and_de_groote_curves_have_their_published_values() {
        for c in [Curves::Thelen2003, Curves::Degroote2016] {
            assert!((c.force_length(1.0) - 1.0).abs() < 0.01, "{c:?}");
            assert!(c.force_length(0.5) < 0.65 && c.force_length(1.5) < 0.65, "{c:?}");
            assert!((c.passive(1.6) - 1.0).abs() < 1e-12 && c.passive(0.9) == 0.0);
            assert!(c.force_velocity(-10.0, 15.0) < 0.02);
            assert!((c.force_velocity(0.0, 15.0) - 1.0).abs() < 0.01);
            assert!(c.force_velocity(10.0, 15.0) > 1.4);
        }
        assert!((Curves::Thelen2003.force_length(1.5) - (-0.5f64).exp()).abs() < 1e-12);
        assert!((Curves::Thelen2003.force_velocity(1e6, 15.0) - 1.8).abs() < 1e-3);
        assert!((Curves::Thelen2003.force_velocity(-5.0, 15.0) - 0.5 / (1.0 + 0.5 / 0.3)).abs() < 1e-12);
        assert_eq!(Curves::Kaplan.force_velocity(-7.5, 15.0), force_velocity(-0.5));
    }

    #[test]
    fn a_wider_force_length_curve_keeps_its_peak_and_stretches_about_l0() {
        for c in [Curves::Thelen2003, Curves::Degroote2016, Curves::Kaplan] {
            assert_eq!(c.force_length_scaled(0.8, 1.0), c.force_length(0.8));
            assert_eq!(c.force_length_scaled(1.0, 1.5), c.force_length(1.0));
            for x in [-0.4, -0.2, 0.1, 0.3] {
                let wide = c.force_length_scaled(1.0 + 1.5 * x, 1.5);
                assert!((wide - c.force_length(1.0 + x)).abs() < 1e-12, "{c:?} at {x}");
            }
            // Away from L0 a wider curve gives more force.
            assert!(c.force_length_scaled(0.6, 1.5) > c.force_length(0.6) + 0.05, "{c:?}");
        }
        // Thelen's Gaussian: exp(−x²/(0.5 w²)).
        let w: f64 = 1.5;
        assert!((Curves::Thelen2003.force_length_scaled(1.5, w) - (-0.25 / (0.5 * w * w)).exp()).abs() < 1e-12);
    }

    #[test]
    fn fibre_velocity_is_the_derivative_of_fibre_length() {
        let (l0, lt, a0) = (0.09, 0.25, 0.3);
        let f = |lmt: f64| fibre(lmt, 0.0, l0, lt, a0).unwrap().length_m;
        for lmt in [0.3, 0.33, 0.36] {
            let h = 1e-6;
            let fd = (f(lmt + h) - f(lmt - h)) / (2.0 * h);
            let st = fibre(lmt, 1.0, l0, lt, a0).unwrap();
            assert!((st.velocity_m_per_s - fd).abs() < 1e-8);
            // Eq. 5.13: L_mt = L_m cos α + L_T, and constant thickness.
            assert!((st.length_m * st.pennation_rad.cos() + lt - lmt).abs() < 1e-14);
            assert!((st.length_m * st.pennation_rad.sin() - l0 * a0.sin()).abs() < 1e-14);
        }
        assert!(fibre(0.2, 0.0, l0, lt, a0).is_none());
    }
}

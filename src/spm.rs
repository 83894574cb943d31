//! Statistical parametric mapping over the gait cycle (Pataky 2012; the `spm1d` package's
//! two-sample t test): the t statistic at every point of the cycle, its smoothness from the
//! residuals, the random-field-theory critical threshold of the field's maximum, and the
//! clusters where |t| crosses it with their random-field p values. Two-tailed, equal
//! variances, as `spm1d.stats.ttest2(A, B).inference(alpha, two_tailed=True)` with its
//! defaults (interpolated cluster extents, the Bonferroni threshold where it is less severe).

use serde::Serialize;

/// One suprathreshold cluster.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cluster {
    /// +1 where A > B, −1 where A < B.
    pub sign: i8,
    /// Where it starts and ends (node index, interpolated to the threshold).
    pub start: f64,
    pub end: f64,
    /// Extent in nodes and in resels.
    pub extent: f64,
    pub extent_resels: f64,
    /// Its height (the smallest |t| in it).
    pub height: f64,
    /// Random-field p value (two-tailed).
    pub p: f64,
}

/// The test over the cycle.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TTest2 {
    pub t: Vec<f64>,
    pub df: f64,
    /// Smoothness (nodes).
    pub fwhm: f64,
    /// Resel counts [0D, 1D].
    pub resels: [f64; 2],
    pub alpha: f64,
    /// Critical |t|.
    pub threshold: f64,
    pub clusters: Vec<Cluster>,
    pub n: [usize; 2],
}

/// The two-sample t test of curves `a` against `b` (each a list of equally long curves).
/// None when a group has fewer than two curves, the curves differ in length or are shorter
/// than three points, or the residuals vanish.
pub fn ttest2(a: &[Vec<f64>], b: &[Vec<f64>], alpha: f64) -> Option<TTest2> {
    let q = a.first()?.len();
    if a.len() < 2 || b.len() < 2 || q < 3 || a.iter().chain(b).any(|c| c.len() != q) {
        return None;
    }
    let mean = |g: &[Vec<f64>]| {
        (0..q)
            .map(|k| g.iter().map(|c| c[k]).sum::<f64>() / g.len() as f64)
            .collect::<Vec<_>>()
    };
    let (ma, mb) = (mean(a), mean(b));
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let df = na + nb - 2.0;
    let residuals: Vec<Vec<f64>> = a
        .iter()
        .map(|c| (0..q).map(|k| c[k] - ma[k]).collect())
        .chain(b.iter().map(|c| (0..q).map(|k| c[k] - mb[k]).collect()))
        .collect();
    let t: Vec<f64> = (0..q)
        .map(|k| {
            let ss: f64 = residuals.iter().map(|r| r[k] * r[k]).sum();
            let s = (ss / df).sqrt();
            (ma[k] - mb[k]) / (s * (1.0 / na + 1.0 / nb).sqrt())
        })
        .collect();
    let fwhm = estimate_fwhm(&residuals)?;
    let resels = [1.0, (q as f64 - 1.0) / fwhm];
    let threshold = critical_threshold(alpha / 2.0, df, resels, q);
    let mut clusters = Vec::new();
    for sign in [1i8, -1] {
        let z: Vec<f64> = t.iter().map(|x| f64::from(sign) * x).collect();
        clusters.extend(clusters_of(&z, threshold, sign));
    }
    clusters.sort_by(|x, y| x.start.total_cmp(&y.start));
    for c in &mut clusters {
        c.extent_resels = c.extent / fwhm;
        c.p = (2.0 * p_cluster(c.extent_resels, c.height, df, resels)).min(1.0);
    }
    Some(TTest2 {
        t,
        df,
        fwhm,
        resels,
        alpha,
        threshold,
        clusters,
        n: [a.len(), b.len()],
    })
}

/// spm1d's smoothness estimate: per node the gradient's variance over the residuals'.
fn estimate_fwhm(r: &[Vec<f64>]) -> Option<f64> {
    let q = r.first()?.len();
    let grad = |row: &[f64], k: usize| {
        if k == 0 {
            row[1] - row[0]
        } else if k == q - 1 {
            row[q - 1] - row[q - 2]
        } else {
            (row[k + 1] - row[k - 1]) / 2.0
        }
    };
    let per_node: Vec<f64> = (0..q)
        .filter_map(|k| {
            let ssq: f64 = r.iter().map(|row| row[k] * row[k]).sum();
            let v: f64 = r.iter().map(|row| grad(row, k).powi(2)).sum::<f64>() / (ssq + f64::EPSILON);
            v.is_finite().then(|| (v / (4.0 * std::f64::consts::LN_2)).sqrt())
        })
        .collect();
    let m = per_node.iter().sum::<f64>() / per_node.len() as f64;
    (m > 0.0).then(|| 1.0 / m)
}

/// The Euler characteristic densities of a t field of `df` degrees of freedom at `u`.
fn ec_density(u: f64, df: f64) -> [f64; 2] {
    let ec0 = t_sf(u, df);
    let ec1 = (4.0 * std::f64::consts::LN_2).sqrt() / (2.0 * std::f64::consts::PI)
        * (1.0 + u * u / df).powf((1.0 - df) / 2.0);
    [ec0.max(f64::EPSILON), ec1.max(f64::EPSILON)]
}

/// P(max t > u) over the field: random-field theory, or Bonferroni over `nodes` where that is
/// less severe, and never below the point-wise probability.
fn p_max(u: f64, df: f64, resels: [f64; 2], nodes: usize) -> f64 {
    let ec = ec_density(u, df);
    let expected = resels[0] * ec[0] + resels[1] * ec[1];
    let rft = 1.0 - (-expected).exp();
    let point = t_sf(u, df);
    rft.min((nodes as f64 * point).min(1.0)).max(point)
}

/// The u at which [`p_max`] is `a` (bisection: p_max falls with u).
fn critical_threshold(a: f64, df: f64, resels: [f64; 2], nodes: usize) -> f64 {
    let (mut lo, mut hi) = (0.0, 100.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if p_max(mid, df, resels, nodes) > a {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The one-tailed random-field p of a cluster of `k` resels at height `u`.
fn p_cluster(k: f64, u: f64, df: f64, resels: [f64; 2]) -> f64 {
    let ec = ec_density(u, df);
    let expected = resels[0] * ec[0] + resels[1] * ec[1];
    let per_cluster = ec[0] / ec[1];
    let beta = (gamma_1_5() / per_cluster).powi(2);
    let p = (-beta * k * k).exp();
    1.0 - (-(expected + f64::EPSILON) * p).exp()
}

fn gamma_1_5() -> f64 {
    std::f64::consts::PI.sqrt() / 2.0
}

/// The runs of `z >= u`, their ends interpolated to u where they do not touch the field's.
fn clusters_of(z: &[f64], u: f64, sign: i8) -> Vec<Cluster> {
    let q = z.len();
    let mut out = Vec::new();
    let mut k = 0;
    while k < q {
        if z[k] < u {
            k += 1;
            continue;
        }
        let first = k;
        while k < q && z[k] >= u {
            k += 1;
        }
        let last = k - 1;
        let mut heights: Vec<f64> = z[first..=last].to_vec();
        let start = if first > 0 {
            heights.push(u);
            first as f64 - (z[first] - u) / (z[first] - z[first - 1])
        } else {
            first as f64
        };
        let end = if last < q - 1 {
            heights.push(u);
            last as f64 + (z[last] - u) / (z[last] - z[last + 1])
        } else {
            last as f64
        };
        let extent = if end > start { end - start } else { 1.0 };
        out.push(Cluster {
            sign,
            start,
            end,
            extent,
            extent_resels: 0.0,
            height: heights.iter().cloned().fold(f64::INFINITY, f64::min),
            p: 1.0,
        });
    }
    out
}

/// Student's t upper tail, P(T > t), for `df` degrees of freedom.
pub fn t_sf(t: f64, df: f64) -> f64 {
    let x = df / (df + t * t);
    let tail = 0.5 * incomplete_beta(x, df / 2.0, 0.5);
    if t >= 0.0 { tail } else { 1.0 - tail }
}

fn ln_gamma(x: f64) -> f64 {
    // Lanczos (g = 7, n = 9): about 15 digits for x > 0.
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        return (std::f64::consts::PI / (std::f64::consts::PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + 7.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// The regularised incomplete beta function I_x(a, b) (continued fraction, Lentz).
fn incomplete_beta(x: f64, a: f64, b: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let front = (ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln()).exp();
    if x > (a + 1.0) / (a + b + 2.0) {
        return 1.0 - incomplete_beta(1.0 - x, b, a);
    }
    let tiny = 1e-300;
    let (mut c, mut d) = (1.0, 1.0 - (a + b) * x / (a + 1.0));
    if d.abs() < tiny {
        d = tiny;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..500 {
        let m = m as f64;
        for num in [
            m * (b - m) * x / ((a + 2.0 * m - 1.0) * (a + 2.0 * m)),
            -(a + m) * (a + b + m) * x / ((a + 2.0 * m) * (a + 2.0 * m + 1.0)),
        ] {
            d = 1.0 + num * d;
            if d.abs() < tiny {
                d = tiny;
            }
            c = 1.0 + num / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            h *= d * c;
        }
        if (d * c - 1.0).abs() < 1e-16 {
            break;
        }
    }
    front * h / a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_t_tail_matches_known_values() {
        // scipy.stats.t.sf(2.0, 10) = 0.036694017385370196; t.sf(1.0, 3) = 0.19550110947788535.
        assert!((t_sf(2.0, 10.0) - 0.036694017385370196).abs() < 1e-12);
        assert!((t_sf(1.0, 3.0) - 0.19550110947788535).abs() < 1e-12);
        assert!((t_sf(-1.0, 3.0) - (1.0 - 0.19550110947788535)).abs() < 1e-12);
        assert!((t_sf(0.0, 7.0) - 0.5).abs() < 1e-14);
    }

    #[test]
    fn a_shifted_group_gives_a_cluster_where_the_shift_is() {
        let curve = |j: usize, shift: f64| -> Vec<f64> {
            (0..101)
                .map(|k| {
                    let x = k as f64 / 100.0;
                    (x * 6.0 + j as f64).sin() * 0.3
                        + (x * 3.0 + 0.7 * j as f64).cos() * 0.3
                        + shift * (-(x - 0.5).powi(2) / 0.01).exp()
                })
                .collect()
        };
        let a: Vec<Vec<f64>> = (0..8).map(|j| curve(j, 3.0)).collect();
        let b: Vec<Vec<f64>> = (8..16).map(|j| curve(j, 0.0)).collect();
        let r = ttest2(&a, &b, 0.05).unwrap();
        assert_eq!(r.df, 14.0);
        assert!(r.threshold > 2.1 && r.threshold < 6.0, "{}", r.threshold);
        assert_eq!(r.clusters.len(), 1, "{:?}", r.clusters);
        let c = &r.clusters[0];
        assert!(c.sign == 1 && c.start < 50.0 && c.end > 50.0 && c.p < 0.05, "{c:?}");
        assert!(ttest2(&a[..1], &b, 0.05).is_none());
    }
}

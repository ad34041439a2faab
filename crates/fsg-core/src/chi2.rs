//! χ² quantiles, computed once at construction (tables for the gates, `docs/algorithms.md` §11, §12).
//!
//! The regularised lower incomplete gamma function is evaluated by its series and continued
//! fraction (Numerical Recipes §6.2), and inverted by bisection refined with Newton steps; the
//! results agree with the standard tables to their printed precision.

/// ln Γ(x) for x > 0 (Lanczos, g = 7, n = 9).
fn ln_gamma(x: f64) -> f64 {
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
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + 7.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Regularised lower incomplete gamma P(a, x).
fn gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let gln = ln_gamma(a);
    if x < a + 1.0 {
        let (mut sum, mut del, mut ap) = (1.0 / a, 1.0 / a, a);
        for _ in 0..1000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        (sum.ln() - x + a * x.ln() - gln).exp()
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..1000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        1.0 - (-x + a * x.ln() - gln).exp() * h
    }
}

/// The χ² cumulative distribution with `dof` degrees of freedom at `x`.
pub fn chi2_cdf(x: f64, dof: u32) -> f64 {
    gamma_p(f64::from(dof) / 2.0, x / 2.0)
}

/// The χ² quantile: the x with `P(χ²_dof ≤ x) = p`, for `0 < p < 1` and `dof ≥ 1`.
pub fn chi2_quantile(p: f64, dof: u32) -> f64 {
    assert!(
        p > 0.0 && p < 1.0 && dof >= 1,
        "chi2_quantile needs 0 < p < 1 and dof ≥ 1"
    );
    let k = f64::from(dof);
    let (mut lo, mut hi) = (0.0, k + 10.0 * (2.0 * k).sqrt() + 50.0);
    while chi2_cdf(hi, dof) < p {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if chi2_cdf(mid, dof) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-12 * hi.max(1.0) {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// Quantiles of one probability for 1..=max_dof degrees of freedom, computed once.
#[derive(Debug, Clone)]
pub struct Chi2Table {
    p: f64,
    values: Vec<f64>,
}

impl Chi2Table {
    /// Tabulates `chi2_quantile(p, d)` for `d = 1..=max_dof`.
    pub fn new(p: f64, max_dof: u32) -> Self {
        Chi2Table {
            p,
            values: (1..=max_dof.max(1)).map(|d| chi2_quantile(p, d)).collect(),
        }
    }

    /// The probability of the table.
    pub fn probability(&self) -> f64 {
        self.p
    }

    /// The quantile for `dof` degrees of freedom (clamped to the table's largest dof, which
    /// errs towards a stricter gate only for hypotheses beyond the capacity).
    #[inline]
    pub fn get(&self, dof: usize) -> f64 {
        let i = dof.clamp(1, self.values.len()) - 1;
        self.values[i]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_the_tables() {
        // algorithms.md §11.
        let table = [
            (1, 3.841, 6.635, 10.828),
            (2, 5.991, 9.210, 13.816),
            (3, 7.815, 11.345, 16.266),
            (6, 12.592, 16.812, 22.458),
            (10, 18.307, 23.209, 29.588),
            (20, 31.410, 37.566, 45.315),
        ];
        for (d, a, b, c) in table {
            assert!((chi2_quantile(0.95, d) - a).abs() < 1e-3, "{d}");
            assert!((chi2_quantile(0.99, d) - b).abs() < 1e-3, "{d}");
            assert!((chi2_quantile(0.999, d) - c).abs() < 1e-3, "{d}");
        }
        let t = Chi2Table::new(0.99, 8);
        assert!((t.get(2) - 9.210).abs() < 1e-3);
        assert_eq!(t.get(100), t.get(8));
    }

    #[test]
    fn nees_intervals_match_the_tables() {
        // algorithms.md §12: N = 50, d = 3 gives [2.36, 3.72].
        let n = 50.0;
        let lo = chi2_quantile(0.025, 150) / n;
        let hi = chi2_quantile(0.975, 150) / n;
        assert!(
            (lo - 2.360).abs() < 2e-3 && (hi - 3.716).abs() < 2e-3,
            "{lo} {hi}"
        );
        let lo = chi2_quantile(0.025, 2);
        assert!((lo - 0.051).abs() < 1e-3);
    }
}

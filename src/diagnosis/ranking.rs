//! Ranking candidate effect sets by an information criterion, the no-effect test, and the
//! hold-out check that guards the winner against overfitting.

/// Information criterion of a fit with `n` residuals, chi-square `chi2` (residuals divided by
/// their stated noise) and `k` parameters: n ln(max(chi2, n)/n) + k ln n. The floor at chi2 = n
/// (the noise level) means no parameter is rewarded for fitting below the noise, so one effect
/// that reaches the noise beats two; the ln form is conservative when model-form error keeps
/// chi2 far above n.
pub fn score(chi2: f64, n: usize, k: usize) -> f64 {
    let nf = n.max(1) as f64;
    nf * (chi2.max(nf) / nf).ln() + k as f64 * nf.ln()
}

/// Chi-square below which the gap is explained by noise and discretization: an approximate
/// 99 % quantile of the chi-square distribution with n degrees of freedom (n + 2.33 sqrt(2n)).
pub fn no_effect_threshold(n: usize) -> f64 {
    let nf = n as f64;
    nf + 2.33 * (2.0 * nf).sqrt()
}

/// Rows to hold out for the overfitting check: the highest mode and the one in the middle (by
/// frequency), never leaving fewer than `k + 2` rows fitted.
pub fn holdout_rows(freqs: &[f64], k: usize) -> Vec<usize> {
    let n = freqs.len();
    if n < k + 4 {
        return Vec::new();
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| freqs[a].total_cmp(&freqs[b]));
    let mut rows = vec![order[n - 1], order[n / 2]];
    rows.dedup();
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_effect_at_noise_beats_two() {
        let n = 10;
        // Both reach the noise: the pair pays one more ln n.
        assert!(score(9.0, n, 2) < score(8.0, n, 4));
        // A pair that explains clearly more wins.
        assert!(score(60.0, n, 4) < score(200.0, n, 2));
        assert!(no_effect_threshold(10) > 10.0 && no_effect_threshold(10) < 25.0);
        assert_eq!(holdout_rows(&[1.0, 3.0, 2.0, 5.0, 4.0, 6.0], 2), vec![5, 4]);
        assert!(holdout_rows(&[1.0, 2.0], 2).is_empty());
    }
}

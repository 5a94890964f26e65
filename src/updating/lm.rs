//! Bounded Levenberg-Marquardt on scaled parameters, and identifiability from the Jacobian.

use nalgebra::{DMatrix, DVector};

/// Stopping rules.
#[derive(Debug, Clone)]
pub struct LmOptions {
    /// Maximum iterations (Jacobian evaluations).
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub cost_tolerance: f64,
    /// Stop when the proposed step (after projection) is smaller than this in every component.
    pub step_tolerance: f64,
    /// Stop when the cost 0.5 |r|^2 is at most this (checked after the Jacobian at the
    /// current point is taken, so it is the final Jacobian); 0: only an exactly zero residual.
    pub residual_tolerance: f64,
    /// Between finite-difference Jacobians, update the Jacobian by Broyden's rank-one formula
    /// after each accepted step (one model evaluation per iteration instead of n + 1); a step
    /// that fails with an updated Jacobian retakes the finite-difference one, and the
    /// Jacobian reported at the end is always a finite-difference one.
    pub broyden: bool,
}

/// Result of [`minimize`].
#[derive(Debug, Clone)]
pub struct LmOutcome {
    /// Final scaled parameters.
    pub z: Vec<f64>,
    /// Final residuals.
    pub r: Vec<f64>,
    /// Iterations done.
    pub iterations: usize,
    /// Why it stopped.
    pub stop_reason: String,
    /// The Jacobian (rows = residuals) when the last one was taken at the final point.
    pub jacobian_at_final: Option<Vec<Vec<f64>>>,
}

fn cost(r: &[f64]) -> f64 {
    0.5 * r.iter().map(|x| x * x).sum::<f64>()
}

/// Forward-difference Jacobian (rows: residuals, columns: parameters) of `eval` at `z` with
/// residuals `r`, one column per parameter evaluated in parallel. The step `h` goes inward at
/// an upper bound; a step whose evaluation fails (e.g. two modes mix and one is no longer
/// paired) is retried on the other side before the error is returned. `names` name the
/// parameters in that error.
pub fn fd_jacobian<E>(z: &[f64], r: &[f64], zl: &[f64], zu: &[f64], h: f64, names: &[&str], eval: E) -> anyhow::Result<Vec<Vec<f64>>>
where
    E: Fn(&[f64]) -> anyhow::Result<Vec<f64>> + Sync,
{
    use rayon::prelude::*;
    let cols: Vec<anyhow::Result<Vec<f64>>> = (0..z.len())
        .into_par_iter()
        .map(|j| {
            let mut h = if z[j] + h > zu[j] { -h } else { h };
            let mut zp = z.to_vec();
            zp[j] += h;
            let rp = match eval(&zp) {
                Ok(rp) => rp,
                Err(first) => {
                    h = -h;
                    zp[j] = z[j] + h;
                    if zp[j] < zl[j] || zp[j] > zu[j] {
                        return Err(first);
                    }
                    eval(&zp).map_err(|e| first.context(format!("finite-difference step of parameter '{}' failed on both sides: {e:#}", names[j])))?
                }
            };
            anyhow::ensure!(rp.len() == r.len(), "residual count changed");
            Ok(rp.iter().zip(r).map(|(a, b)| (a - b) / h).collect())
        })
        .collect();
    let cols: Vec<Vec<f64>> = cols.into_iter().collect::<anyhow::Result<_>>()?;
    Ok((0..r.len()).map(|i| cols.iter().map(|c| c[i]).collect()).collect())
}

/// Minimize 0.5 |r(z)|^2 subject to zl <= z <= zu (steps projected onto the box).
/// `f` evaluates residuals (an error counts as a rejected step), `jac(z, r)` the Jacobian
/// rows, `record(iteration, z, cost, r, lambda)` is called at the start and per accepted step.
#[allow(clippy::too_many_arguments)]
pub fn minimize<F, J, R>(
    z0: &[f64],
    r0: &[f64],
    zl: &[f64],
    zu: &[f64],
    opts: &LmOptions,
    f: F,
    jac: J,
    mut record: R,
) -> anyhow::Result<LmOutcome>
where
    F: Fn(&[f64]) -> anyhow::Result<Vec<f64>>,
    J: Fn(&[f64], &[f64]) -> anyhow::Result<Vec<Vec<f64>>>,
    R: FnMut(usize, &[f64], f64, &[f64], f64),
{
    let n = z0.len();
    let mut z = z0.to_vec();
    let mut r = r0.to_vec();
    let mut c = cost(&r);
    let mut lambda = 1e-3;
    record(0, &z, c, &r, 0.0);
    let mut last_jac = None;
    let mut stop = format!("maximum of {} iterations reached", opts.max_iterations);
    let mut it = 0;
    // A Broyden-updated Jacobian at the current point, when there is one.
    let mut updated: Option<Vec<Vec<f64>>> = None;
    'outer: while it < opts.max_iterations {
        if c <= 1e-30 {
            stop = "residual is zero".into();
            break;
        }
        let (jr, fd) = match updated.take() {
            Some(j) => (j, false),
            None => (jac(&z, &r)?, true),
        };
        if c <= opts.residual_tolerance {
            stop = format!("cost {c:.2e} below the residual tolerance");
            last_jac = Some(if fd { jr } else { jac(&z, &r)? });
            break;
        }
        it += 1;
        let m = jr.len();
        let jm = DMatrix::from_fn(m, n, |i, j| jr[i][j]);
        let a = jm.transpose() * &jm;
        let g = jm.transpose() * DVector::from_column_slice(&r);
        let dmax = (0..n).map(|k| a[(k, k)]).fold(0.0, f64::max);
        last_jac = if fd { Some(jr.clone()) } else { None };
        loop {
            // Marquardt scaling by diag(J^T J), floored so an insensitive parameter stays put.
            let mut lhs = a.clone();
            for k in 0..n {
                lhs[(k, k)] += lambda * a[(k, k)].max(1e-12 * dmax).max(1e-300);
            }
            let step = match lhs.clone().cholesky() {
                Some(ch) => ch.solve(&(-&g)),
                None => match lhs.lu().solve(&(-&g)) {
                    Some(s) => s,
                    None => {
                        lambda *= 10.0;
                        continue;
                    }
                },
            };
            let zn: Vec<f64> = (0..n).map(|k| (z[k] + step[k]).clamp(zl[k], zu[k])).collect();
            let dz = (0..n).map(|k| (zn[k] - z[k]).abs()).fold(0.0, f64::max);
            if dz < opts.step_tolerance {
                stop = format!("step {dz:.2e} below tolerance");
                break 'outer;
            }
            let trial = f(&zn);
            match trial {
                Ok(rn) if cost(&rn) < c => {
                    let cn = cost(&rn);
                    let rel = (c - cn) / c;
                    if opts.broyden && rn.len() == m {
                        // J += (dr - J dz) dz^T / |dz|^2.
                        let dzv: Vec<f64> = (0..n).map(|k| zn[k] - z[k]).collect();
                        let dz2: f64 = dzv.iter().map(|x| x * x).sum();
                        if dz2 > 0.0 {
                            let mut jn = jr.clone();
                            for i in 0..m {
                                let jdz: f64 = (0..n).map(|k| jr[i][k] * dzv[k]).sum();
                                let u = (rn[i] - r[i] - jdz) / dz2;
                                for k in 0..n {
                                    jn[i][k] += u * dzv[k];
                                }
                            }
                            updated = Some(jn);
                        }
                    }
                    z = zn;
                    r = rn;
                    c = cn;
                    record(it, &z, c, &r, lambda);
                    lambda = (lambda / 3.0).max(1e-9);
                    last_jac = None;
                    if rel < opts.cost_tolerance {
                        stop = format!("cost decrease {rel:.2e} below tolerance");
                        break 'outer;
                    }
                    break;
                }
                other => {
                    if let Err(e) = other {
                        stop = format!("trial evaluation failed: {e:#}");
                    }
                    if !fd {
                        // The updated Jacobian misled the step: take a finite-difference one.
                        it -= 1;
                        continue 'outer;
                    }
                    lambda *= 4.0;
                    if lambda > 1e10 {
                        stop = format!("no decrease found (lambda {lambda:.1e}); last: {stop}");
                        break 'outer;
                    }
                }
            }
        }
    }
    Ok(LmOutcome { z, r, iterations: it, stop_reason: stop, jacobian_at_final: last_jac })
}

/// What the Jacobian says about the parameters.
#[derive(Debug, Clone)]
pub struct Identifiability {
    /// Singular values, descending.
    pub singular_values: Vec<f64>,
    /// s_max / s_min (infinite for a zero singular value).
    pub condition: f64,
    /// Correlation matrix from the (slightly regularized) inverse of J^T J.
    pub correlation: Vec<Vec<f64>>,
    /// (i, j, correlation) with |correlation| above the limit, i < j.
    pub correlated: Vec<(usize, usize, f64)>,
    /// Standard deviations in the scaled parameters: sigma^2 = |r|^2 / (m - n) times the
    /// diagonal of (J^T J)^-1; None without redundancy (m <= n) or for a parameter in a
    /// direction the data do not see (singular value below 1e-6 s_max).
    pub std_z: Vec<Option<f64>>,
}

/// Singular values, condition, correlations and standard deviations of the Jacobian `j`
/// (rows = residuals) at residuals `r`.
pub fn identifiability(j: &[Vec<f64>], r: &[f64], limit: f64) -> Identifiability {
    let m = j.len();
    let n = j.first().map_or(0, |row| row.len());
    if m == 0 || n == 0 {
        return Identifiability { singular_values: vec![], condition: f64::NAN, correlation: vec![], correlated: vec![], std_z: vec![None; n] };
    }
    let jm = DMatrix::from_fn(m, n, |i, k| j[i][k]);
    // J^T J = V S^2 V^T from the symmetric eigen decomposition (n is small).
    let a = jm.transpose() * &jm;
    let eig = a.symmetric_eigen();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&x, &y| eig.eigenvalues[y].total_cmp(&eig.eigenvalues[x]));
    // Singular values from the SVD of J itself (J^T J would square the condition number).
    let mut s: Vec<f64> = jm.clone().singular_values().iter().copied().collect();
    s.sort_by(|x, y| y.total_cmp(x));
    let smax = s.first().copied().unwrap_or(0.0);
    let smin = s.last().copied().unwrap_or(0.0);
    let condition = if smin > 0.0 { smax / smin } else { f64::INFINITY };
    let eps = (1e-8 * smax).powi(2).max(1e-300);
    let mut p = DMatrix::<f64>::zeros(n, n);
    for &k in &order {
        let v = eig.eigenvectors.column(k);
        let w = 1.0 / (eig.eigenvalues[k].max(0.0) + eps);
        p += w * (v * v.transpose());
    }
    let correlation: Vec<Vec<f64>> =
        (0..n).map(|a| (0..n).map(|b| p[(a, b)] / (p[(a, a)] * p[(b, b)]).sqrt()).collect()).collect();
    let mut correlated = Vec::new();
    for a in 0..n {
        for b in a + 1..n {
            if correlation[a][b].abs() > limit {
                correlated.push((a, b, correlation[a][b]));
            }
        }
    }
    let sigma2 = if m > n { Some(r.iter().map(|x| x * x).sum::<f64>() / (m - n) as f64) } else { None };
    let std_z = (0..n)
        .map(|q| {
            let blind = order.iter().any(|&k| {
                eig.eigenvalues[k].max(0.0).sqrt() < 1e-6 * smax && eig.eigenvectors[(q, k)].abs() > 0.1
            });
            match sigma2 {
                Some(s2) if !blind => Some((s2 * p[(q, q)]).sqrt()),
                _ => None,
            }
        })
        .collect();
    Identifiability { singular_values: s, condition, correlation, correlated, std_z }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exponential decay fit: the classic LM test with a known solution.
    #[test]
    fn fits_exponential_within_bounds() {
        let t: Vec<f64> = (0..20).map(|k| k as f64 * 0.2).collect();
        let y: Vec<f64> = t.iter().map(|&t| 3.0 * (-1.3 * t).exp()).collect();
        let f = |z: &[f64]| -> anyhow::Result<Vec<f64>> { Ok(t.iter().zip(&y).map(|(&t, &y)| z[0] * (-z[1] * t).exp() - y).collect()) };
        let jac = |z: &[f64], _r: &[f64]| -> anyhow::Result<Vec<Vec<f64>>> {
            Ok(t.iter().map(|&t| vec![(-z[1] * t).exp(), -z[0] * t * (-z[1] * t).exp()]).collect())
        };
        let z0 = [1.0, 0.5];
        let r0 = f(&z0).unwrap();
        let o = LmOptions { max_iterations: 100, cost_tolerance: 1e-15, step_tolerance: 1e-12, residual_tolerance: 0.0, broyden: false };
        let out = minimize(&z0, &r0, &[0.0, 0.0], &[10.0, 10.0], &o, f, jac, |_, _, _, _, _| {}).unwrap();
        assert!((out.z[0] - 3.0).abs() < 1e-6 && (out.z[1] - 1.3).abs() < 1e-6, "{:?} {}", out.z, out.stop_reason);
        // Broyden updates between finite-difference Jacobians reach the same solution, and
        // the Jacobian at the end is the exact one there.
        let ob = LmOptions { broyden: true, residual_tolerance: 1e-24, ..o.clone() };
        let out = minimize(&z0, &r0, &[0.0, 0.0], &[10.0, 10.0], &ob, f, jac, |_, _, _, _, _| {}).unwrap();
        assert!((out.z[0] - 3.0).abs() < 1e-6 && (out.z[1] - 1.3).abs() < 1e-6, "{:?} {}", out.z, out.stop_reason);
        if let Some(j) = &out.jacobian_at_final {
            let exact = jac(&out.z, &out.r).unwrap();
            assert!((j[5][1] - exact[5][1]).abs() < 1e-9, "{j:?}");
        }
        // With an upper bound below the solution the rate stays on the bound.
        let out = minimize(&z0, &r0, &[0.0, 0.0], &[10.0, 1.0], &o, f, jac, |_, _, _, _, _| {}).unwrap();
        assert!(out.z[1] <= 1.0 && out.z[1] > 0.999, "{:?}", out.z);
    }

    #[test]
    fn flags_dependent_columns() {
        // Columns 0 and 1 opposite (like ln E and ln rho for frequencies), column 2 independent.
        let j: Vec<Vec<f64>> = (0..6).map(|i| vec![0.5, -0.5, (i as f64).sin()]).collect();
        let id = identifiability(&j, &[1e-3; 6], 0.95);
        assert!(id.condition > 1e8, "{}", id.condition);
        assert_eq!(id.correlated.len(), 1);
        assert_eq!((id.correlated[0].0, id.correlated[0].1), (0, 1));
        assert!(id.std_z[0].is_none() && id.std_z[2].is_some());
        let j: Vec<Vec<f64>> = (0..6).map(|i| vec![1.0, (i as f64).cos(), (i as f64).sin()]).collect();
        let id = identifiability(&j, &[1e-3; 6], 0.95);
        assert!(id.condition < 10.0 && id.correlated.is_empty(), "{} {:?}", id.condition, id.correlated);
    }
}

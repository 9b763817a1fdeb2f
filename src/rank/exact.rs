//! Exact rank pooling: the RankSVM of the paper's eq. 1-2,
//!
//!   u* = argmin_u  lambda/2 |u|^2 + C sum_{q>p} max(0, 1 - u.(v_q - v_p)),  C = 2/(n(n-1)),
//!
//! a linear SVM without bias on the n(n-1)/2 pair differences. Solved by dual coordinate descent
//! (Hsieh et al. 2008), which converges linearly for this box-constrained concave quadratic dual:
//!
//!   max_a  sum_i a_i - 1/(2 lambda) a'Qa,  0 <= a_i <= C,  u = (1/lambda) sum_i a_i x_i,
//!
//! worked entirely through the slices' Gram matrix (n x n), so the cost does not grow with the
//! slice size beyond forming it. It stops when the duality gap P(u) - D(a) falls below the
//! relative tolerance, which bounds the primal error: P(u) - P(u*) <= gap.

use serde::Serialize;

use super::RankError;

/// Solver parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SolverSettings {
    pub lambda: f64,
    /// Stop when gap <= tolerance * max(|P|, |D|).
    pub tolerance: f64,
    /// Upper bound on sweeps over all pairs.
    pub max_sweeps: usize,
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            lambda: 1e-3,
            tolerance: 1e-10,
            max_sweeps: 200_000,
        }
    }
}

/// What the solver reached for one sub-volume.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SolverReport {
    pub primal: f64,
    pub dual: f64,
    pub duality_gap: f64,
    pub relative_gap: f64,
    pub sweeps: usize,
    pub converged: bool,
}

/// The pairs (p, q), p < q, in order.
fn pairs(n: usize) -> Vec<(usize, usize)> {
    (0..n).flat_map(|q| (0..q).map(move |p| (p, q))).collect()
}

/// Solves the RankSVM for slices in ranking order; returns the slice weights beta with
/// u = sum_t beta_t v_t, and the report.
pub fn solve_rank_svm(
    slices: &[&[f32]],
    s: &SolverSettings,
) -> Result<(Vec<f32>, SolverReport), RankError> {
    if !(s.lambda.is_finite() && s.lambda > 0.0) {
        return Err(RankError::Invalid(format!(
            "lambda {} must be positive and finite",
            s.lambda
        )));
    }
    if !(s.tolerance.is_finite() && s.tolerance > 0.0) {
        return Err(RankError::Invalid(format!(
            "tolerance {} must be positive",
            s.tolerance
        )));
    }
    let n = slices.len();
    let gram: Vec<Vec<f64>> = (0..n)
        .map(|a| {
            (0..n)
                .map(|b| {
                    slices[a]
                        .iter()
                        .zip(slices[b])
                        .map(|(&x, &y)| f64::from(x) * f64::from(y))
                        .sum()
                })
                .collect()
        })
        .collect();
    let (beta, report) = solve_gram(&gram, s);
    Ok((beta.iter().map(|&b| b as f32).collect(), report))
}

/// The solver on a Gram matrix of the (ordered) slices; beta in f64.
pub fn solve_gram(gram: &[Vec<f64>], s: &SolverSettings) -> (Vec<f64>, SolverReport) {
    let n = gram.len();
    let pr = pairs(n);
    let m = pr.len();
    if m == 0 {
        let report = SolverReport {
            primal: 0.0,
            dual: 0.0,
            duality_gap: 0.0,
            relative_gap: 0.0,
            sweeps: 0,
            converged: true,
        };
        return (vec![0.0; n], report);
    }
    let c = 2.0 / (n as f64 * (n as f64 - 1.0));
    let lambda = s.lambda;
    let q = |i: usize, j: usize| {
        let ((pi, qi), (pj, qj)) = (pr[i], pr[j]);
        gram[qi][qj] - gram[qi][pj] - gram[pi][qj] + gram[pi][pj]
    };
    let qm: Vec<Vec<f64>> = (0..m).map(|i| (0..m).map(|j| q(i, j)).collect()).collect();
    let mut alpha = vec![0.0f64; m];
    let mut qa = vec![0.0f64; m]; // Q alpha
    let objective = |alpha: &[f64], qa: &[f64]| {
        let aqa: f64 = alpha.iter().zip(qa).map(|(a, g)| a * g).sum();
        let hinge: f64 = qa.iter().map(|g| (1.0 - g / lambda).max(0.0)).sum();
        let primal = aqa / (2.0 * lambda) + c * hinge;
        let dual = alpha.iter().sum::<f64>() - aqa / (2.0 * lambda);
        (primal, dual)
    };
    let mut sweeps = 0;
    let mut converged = false;
    let (mut primal, mut dual) = objective(&alpha, &qa);
    while sweeps < s.max_sweeps {
        sweeps += 1;
        for i in 0..m {
            let qii = qm[i][i];
            let new = if qii > 0.0 {
                (alpha[i] + (lambda - qa[i]) / qii).clamp(0.0, c)
            } else {
                c
            };
            let delta = new - alpha[i];
            if delta != 0.0 {
                alpha[i] = new;
                for (g, qrow) in qa.iter_mut().zip(&qm[i]) {
                    *g += delta * qrow;
                }
            }
        }
        // Recompute Q alpha now and then against drift.
        if sweeps % 64 == 0 {
            for (i, g) in qa.iter_mut().enumerate() {
                *g = qm[i].iter().zip(&alpha).map(|(q, a)| q * a).sum();
            }
        }
        (primal, dual) = objective(&alpha, &qa);
        let gap = primal - dual;
        if gap <= s.tolerance * primal.abs().max(dual.abs()).max(f64::MIN_POSITIVE) {
            converged = true;
            break;
        }
    }
    let mut beta = vec![0.0f64; n];
    for (i, &(p, qv)) in pr.iter().enumerate() {
        beta[qv] += alpha[i] / lambda;
        beta[p] -= alpha[i] / lambda;
    }
    let gap = (primal - dual).max(0.0);
    let report = SolverReport {
        primal,
        dual,
        duality_gap: gap,
        relative_gap: gap / primal.abs().max(f64::MIN_POSITIVE),
        sweeps,
        converged,
    };
    (beta, report)
}

/// The primal objective of eq. 1-2 at u = sum_t beta_t v_t, from the Gram matrix.
pub fn primal_objective(gram: &[Vec<f64>], beta: &[f64], lambda: f64) -> f64 {
    let n = gram.len();
    let score = |t: usize| (0..n).map(|s| beta[s] * gram[s][t]).sum::<f64>();
    let scores: Vec<f64> = (0..n).map(score).collect();
    let norm2: f64 = (0..n).map(|t| beta[t] * scores[t]).sum();
    let c = if n > 1 {
        2.0 / (n as f64 * (n as f64 - 1.0))
    } else {
        0.0
    };
    let hinge: f64 = pairs(n)
        .iter()
        .map(|&(p, q)| (1.0 - scores[q] + scores[p]).max(0.0))
        .sum();
    lambda / 2.0 * norm2 + c * hinge
}

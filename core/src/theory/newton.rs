//! Newton's method with a backtracking line search on the residual 2-norm.

use serde::{Deserialize, Serialize};

use super::error::TheoryError;
use super::input::NewtonOptions;
use crate::linalg::Dense;

/// One Newton iteration, for the solve's history.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NewtonStep {
    /// Iteration number, 1-based.
    pub iteration: usize,
    /// Max-norm of the scaled residual after the step.
    pub residual: f64,
    /// Fraction of the Newton step taken (1 unless the line search shortened it).
    pub step_length: f64,
}

/// The converged unknowns and the history that led there.
#[derive(Debug, Clone)]
pub struct NewtonResult {
    /// Solution.
    pub x: Vec<f64>,
    /// Max-norm of the final scaled residual.
    pub residual: f64,
    /// Per-iteration history.
    pub history: Vec<NewtonStep>,
}

fn max_norm(r: &[f64]) -> f64 {
    if r.iter().any(|v| !v.is_finite()) {
        return f64::INFINITY;
    }
    r.iter().fold(0.0, |m, v| m.max(v.abs()))
}

fn two_norm(r: &[f64]) -> f64 {
    let s: f64 = r.iter().map(|v| v * v).sum();
    if s.is_finite() {
        s.sqrt()
    } else {
        f64::INFINITY
    }
}

/// Solves F(x) = 0 from `x0`. `system(x)` returns the residual and, when asked, its Jacobian.
///
/// Each iteration tries the Newton step with a backtracking line search on ‖F‖₂; where the Jacobian is
/// singular or the step gives no descent, it falls back to Levenberg–Marquardt steps
/// (J + μ diag|J|) δ = −F with μ raised tenfold until ‖F‖₂ falls, and lowered again after each
/// success, so that near the root the iteration is Newton's.
pub fn solve(
    x0: Vec<f64>,
    opts: &NewtonOptions,
    mut system: impl FnMut(&[f64], bool) -> (Vec<f64>, Option<Dense>),
) -> Result<NewtonResult, TheoryError> {
    let mut x = x0;
    let (mut r, _) = system(&x, false);
    let mut history = Vec::new();
    let mut mu = 0.0f64;
    for iteration in 1..=opts.max_iterations {
        let res = max_norm(&r);
        if res <= opts.tolerance {
            return Ok(NewtonResult {
                x,
                residual: res,
                history,
            });
        }
        if !res.is_finite() {
            return Err(TheoryError::Diverged {
                iteration,
                residual: res,
            });
        }
        let (_, jac) = system(&x, true);
        let jac = jac.expect("system must return a Jacobian when asked");
        let rhs: Vec<f64> = r.iter().map(|v| -v).collect();
        let merit = two_norm(&r);
        let n = x.len();
        let diag: Vec<f64> = (0..n).map(|k| jac[(k, k)].abs().max(1e-300)).collect();
        let mut accepted = None;
        loop {
            let mut a = jac.clone();
            if mu > 0.0 {
                for (k, d) in diag.iter().enumerate() {
                    a[(k, k)] += mu * d;
                }
            }
            if let Some(dx) = a.solve(&rhs) {
                // Plain Newton may backtrack far; a damped step only a little.
                let min_lambda = if mu == 0.0 { 1.0 / 1024.0 } else { 1.0 / 8.0 };
                let mut lambda = 1.0;
                while lambda >= min_lambda {
                    let trial: Vec<f64> = x.iter().zip(&dx).map(|(a, d)| a + lambda * d).collect();
                    let (rt, _) = system(&trial, false);
                    let mt = two_norm(&rt);
                    if mt <= (1.0 - 1e-4 * lambda) * merit || max_norm(&rt) <= opts.tolerance {
                        accepted = Some((trial, rt, lambda));
                        break;
                    }
                    lambda *= 0.5;
                }
            }
            if accepted.is_some() {
                break;
            }
            mu = if mu == 0.0 { 1e-6 } else { mu * 10.0 };
            if mu > 1e8 {
                return Err(TheoryError::Diverged {
                    iteration,
                    residual: res,
                });
            }
        }
        let (trial, rt, lambda) = accepted.expect("loop exits only with a step");
        x = trial;
        r = rt;
        mu = if mu < 1e-9 { 0.0 } else { mu * 0.1 };
        history.push(NewtonStep {
            iteration,
            residual: max_norm(&r),
            step_length: lambda,
        });
    }
    let res = max_norm(&r);
    if res <= opts.tolerance {
        return Ok(NewtonResult {
            x,
            residual: res,
            history,
        });
    }
    Err(TheoryError::Diverged {
        iteration: opts.max_iterations,
        residual: res,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn converges_quadratically_on_a_small_system() {
        // x² + y² = 4, x y = 1.
        let sys = |v: &[f64], want_jac: bool| {
            let (x, y) = (v[0], v[1]);
            let r = vec![x * x + y * y - 4.0, x * y - 1.0];
            let j = want_jac.then(|| {
                let mut j = Dense::zeros(2, 2);
                j[(0, 0)] = 2.0 * x;
                j[(0, 1)] = 2.0 * y;
                j[(1, 0)] = y;
                j[(1, 1)] = x;
                j
            });
            (r, j)
        };
        let out = solve(vec![2.0, 0.3], &NewtonOptions::default(), sys).unwrap();
        assert!(out.residual <= 1e-10);
        let (x, y) = (out.x[0], out.x[1]);
        assert!((x * y - 1.0).abs() < 1e-10 && (x * x + y * y - 4.0).abs() < 1e-10);
        // Quadratic convergence: the last residuals fall faster than geometrically.
        let h = &out.history;
        let n = h.len();
        assert!(
            n >= 3 && h[n - 1].residual < h[n - 2].residual.powf(1.5),
            "{h:?}"
        );
    }

    #[test]
    fn reports_divergence_with_the_iteration() {
        // x² + 1 = 0 has no real root.
        let sys = |v: &[f64], want_jac: bool| {
            let r = vec![v[0] * v[0] + 1.0];
            let j = want_jac.then(|| {
                let mut j = Dense::zeros(1, 1);
                j[(0, 0)] = 2.0 * v[0];
                j
            });
            (r, j)
        };
        let e = solve(vec![1.0], &NewtonOptions::default(), sys).unwrap_err();
        assert!(
            matches!(e, TheoryError::Diverged { residual, .. } if residual.is_finite() && residual >= 1.0)
        );
    }
}

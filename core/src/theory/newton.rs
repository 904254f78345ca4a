//! Newton's method with a backtracking line search, stopped by a residual relative to its own scale.
//!
//! **Stopping rule.** A system returns, with its residual r, the scale s of every row: the magnitude
//! of the terms that balance in it (for a flux row, the largest sum of the absolute values of its
//! lift, diffusion and collision terms over the rows of that block; for a constraint row, the size of
//! the constrained quantity). The solve has converged when max_i |r_i| / s_i ≤ `tolerance`. The rule
//! is independent of the scale of the input (ξ, the size of Δ, the hematocrit), which an absolute
//! tolerance is not.
//!
//! **Failures.** A solve that cannot lower the residual any further ends `Stalled` when it has reached
//! the round-off floor of its rows ([`ROUNDOFF_FLOOR`] relative: the tolerance asked is below what
//! double precision can show), and `Diverged` otherwise.

use serde::{Deserialize, Serialize};

use super::error::TheoryError;
use super::input::NewtonOptions;
use crate::linalg::Dense;

/// Relative residual below which a solve that makes no progress has reached round-off: the residual
/// of a row is a difference of terms of size s computed with relative error ≈ n ε.
pub const ROUNDOFF_FLOOR: f64 = 1e4 * f64::EPSILON;

/// One Newton iteration, for the solve's history.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NewtonStep {
    /// Iteration number, 1-based.
    pub iteration: usize,
    /// Relative residual max_i |r_i| / s_i after the step.
    pub residual: f64,
    /// Fraction of the Newton step taken (1 unless the line search shortened it).
    pub step_length: f64,
}

/// The converged unknowns and the history that led there.
#[derive(Debug, Clone)]
pub struct NewtonResult {
    /// Solution.
    pub x: Vec<f64>,
    /// Final relative residual.
    pub residual: f64,
    /// Per-iteration history.
    pub history: Vec<NewtonStep>,
}

/// One evaluation of a system: the residual, the scale of each row (module documentation) and, when
/// asked, the Jacobian.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// Residual r(x).
    pub residual: Vec<f64>,
    /// Scale s_i > 0 of each row.
    pub scale: Vec<f64>,
    /// ∂r/∂x, when asked for.
    pub jacobian: Option<Dense>,
}

/// max_i |r_i| / s_i; infinite if any entry is not finite.
fn relative(e: &Evaluation) -> f64 {
    let mut m = 0.0f64;
    for (r, s) in e.residual.iter().zip(&e.scale) {
        let v = r.abs() / s.max(f64::MIN_POSITIVE);
        if !v.is_finite() {
            return f64::INFINITY;
        }
        m = m.max(v);
    }
    m
}

/// ‖r / s0‖₂ with the scales `s0` fixed for the whole solve (the line search's merit).
fn merit(r: &[f64], s0: &[f64]) -> f64 {
    let s: f64 = r
        .iter()
        .zip(s0)
        .map(|(v, s)| (v / s.max(f64::MIN_POSITIVE)).powi(2))
        .sum();
    if s.is_finite() {
        s.sqrt()
    } else {
        f64::INFINITY
    }
}

/// Solves r(x) = 0 from `x0`. `system(x, want_jacobian)` evaluates the residual, its row scales and,
/// when asked, the Jacobian.
///
/// Each iteration tries the Newton step with a backtracking line search on ‖r/s₀‖₂ (s₀ the row
/// scales at the start); where the Jacobian is singular or the step gives no descent, it falls back to
/// Levenberg–Marquardt steps (J + μ diag|J|) δ = −r with μ raised tenfold until the merit falls, and
/// lowered again after each success, so that near the root the iteration is Newton's.
pub fn solve(
    x0: Vec<f64>,
    opts: &NewtonOptions,
    mut system: impl FnMut(&[f64], bool) -> Evaluation,
) -> Result<NewtonResult, TheoryError> {
    let mut x = x0;
    let mut eval = system(&x, false);
    let s0 = eval.scale.clone();
    let mut history = Vec::new();
    let mut mu = 0.0f64;
    let stuck = |iteration: usize, res: f64| {
        if res <= ROUNDOFF_FLOOR.max(opts.tolerance) {
            TheoryError::Stalled {
                iteration,
                residual: res,
                tolerance: opts.tolerance,
            }
        } else {
            TheoryError::Diverged {
                iteration,
                residual: res,
            }
        }
    };
    for iteration in 1..=opts.max_iterations {
        let res = relative(&eval);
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
        let jac = system(&x, true)
            .jacobian
            .expect("system must return a Jacobian when asked");
        let rhs: Vec<f64> = eval.residual.iter().map(|v| -v).collect();
        let m0 = merit(&eval.residual, &s0);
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
                    let et = system(&trial, false);
                    let mt = merit(&et.residual, &s0);
                    if mt <= (1.0 - 1e-4 * lambda) * m0 || relative(&et) <= opts.tolerance {
                        accepted = Some((trial, et, lambda));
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
                return Err(stuck(iteration, res));
            }
        }
        let (trial, et, lambda) = accepted.expect("loop exits only with a step");
        x = trial;
        eval = et;
        mu = if mu < 1e-9 { 0.0 } else { mu * 0.1 };
        history.push(NewtonStep {
            iteration,
            residual: relative(&eval),
            step_length: lambda,
        });
    }
    let res = relative(&eval);
    if res <= opts.tolerance {
        return Ok(NewtonResult {
            x,
            residual: res,
            history,
        });
    }
    Err(stuck(opts.max_iterations, res))
}
#[cfg(test)]
mod tests {
    use super::*;

    fn evaluation(r: Vec<f64>, scale: f64, j: Option<Dense>) -> Evaluation {
        Evaluation {
            scale: vec![scale; r.len()],
            residual: r,
            jacobian: j,
        }
    }

    /// x² + y² = 4, x y = 1, every row scaled by `scale`.
    fn circle(scale: f64) -> impl FnMut(&[f64], bool) -> Evaluation {
        move |v: &[f64], want_jac: bool| {
            let (x, y) = (v[0], v[1]);
            let r = vec![scale * (x * x + y * y - 4.0), scale * (x * y - 1.0)];
            let j = want_jac.then(|| {
                let mut j = Dense::zeros(2, 2);
                j[(0, 0)] = scale * 2.0 * x;
                j[(0, 1)] = scale * 2.0 * y;
                j[(1, 0)] = scale * y;
                j[(1, 1)] = scale * x;
                j
            });
            evaluation(r, scale * 4.0, j)
        }
    }

    #[test]
    fn converges_quadratically_on_a_small_system() {
        let out = solve(vec![2.0, 0.3], &NewtonOptions::default(), circle(1.0)).unwrap();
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

    /// The stopping rule is relative: the same system scaled by 1e-8 or 1e8 takes the same iterations
    /// to the same root.
    #[test]
    fn the_stopping_rule_is_independent_of_the_residual_scale() {
        let opts = NewtonOptions::default();
        let base = solve(vec![2.0, 0.3], &opts, circle(1.0)).unwrap();
        for scale in [1e-8, 1e8] {
            let out = solve(vec![2.0, 0.3], &opts, circle(scale)).unwrap();
            assert_eq!(out.history.len(), base.history.len(), "scale {scale}");
            assert!((out.x[0] - base.x[0]).abs() < 1e-9, "scale {scale}");
        }
    }

    /// A tolerance below round-off ends `Stalled` at the floor, not `Diverged`.
    #[test]
    fn a_tolerance_below_round_off_stalls() {
        let opts = NewtonOptions {
            tolerance: 1e-20,
            max_iterations: 30,
        };
        let e = solve(vec![2.0, 0.3], &opts, circle(1.0)).unwrap_err();
        assert!(
            matches!(e, TheoryError::Stalled { residual, tolerance, .. }
                if residual <= ROUNDOFF_FLOOR && tolerance == 1e-20),
            "{e:?}"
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
            evaluation(r, 1.0, j)
        };
        let e = solve(vec![1.0], &NewtonOptions::default(), sys).unwrap_err();
        assert!(
            matches!(e, TheoryError::Diverged { residual, .. } if residual.is_finite() && residual >= 1.0)
        );
    }
}

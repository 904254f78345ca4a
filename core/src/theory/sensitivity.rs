//! Which inputs the prediction hangs on: the derivative of the cell-free layer l and of the
//! centerline volume fraction with respect to every node of the cc table and to the lift law's ξ
//! and α, by the adjoint of the RBC system (docs/theory.md "Sensitivity").
//!
//! At the converged profile x (the unknown nodal values) the system G(x; p) = 0 holds for every
//! parameter p, so dx/dp = −J⁻¹ ∂G/∂p with J = ∂G/∂x, and a quantity Q(x) changes by
//! dQ/dp = −λ · ∂G/∂p with Jᵀ λ = ∂Q/∂x: one transposed solve per quantity, whatever the number
//! of parameters. ∂G/∂p is a difference quotient of the residual at the fixed x between two
//! theories that differ in p alone, each re-assembling only what p reaches
//! ([`PreparedTheory::with_cc_entry`], [`PreparedTheory::with_lift`]); ∂Q/∂x is exact for the
//! centerline value and a difference quotient of the peak's parabola for l.
//!
//! With the input's stated uncertainties (`uncertainty`, [`super::uncertainty`]), each parameter's
//! share of the linearized variance of Q is reported beside its derivative: (∂Q/∂p σ_p)² over
//! Σ_p (∂Q/∂p σ_p)² + gᵀ C g, g = (ξ ∂Q/∂ξ, ∂Q/∂α) and C the lift's (ln ξ, α) covariance.

use serde::Serialize;

use super::error::TheoryError;
use super::input::LiftLaw;
use super::summary::first_peak;
use super::table::Role;
use super::PreparedTheory;

/// The step of the difference quotient in a table entry, in a: central, or forward from an entry
/// closer to zero than this (|Δ| has no left neighbour at 0).
pub const ENTRY_STEP: f64 = 1e-5;

/// The relative step in ξ and in α.
pub const LIFT_STEP: f64 = 1e-6;

/// The two quantities differentiated.
pub const QUANTITIES: [&str; 2] = ["cfl_thickness_a", "centerline_phi"];

/// One parameter's derivatives.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParameterSensitivity {
    /// `lift.xi`, `lift.alpha` or `tables.cc.near_center[iz][iy][idz]` (and `near_wall`).
    pub parameter: String,
    /// Its value in the input.
    pub value: f64,
    /// ∂l/∂p and ∂φ_center/∂p.
    pub derivative: [f64; 2],
    /// The parameter's stated standard deviation, where the input states one (for ξ and α the
    /// marginal ones, ξ σ_ln ξ and σ_α).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sigma: Option<f64>,
    /// Its share of each quantity's linearized variance (tables' entries only; the lift law's
    /// share is [`HtSensitivity::lift_share`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub share: Option<[f64; 2]>,
}

/// The sensitivities at one hematocrit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HtSensitivity {
    /// Hematocrit.
    pub ht: f64,
    /// D̄.
    pub d_bar: f64,
    /// l and φ_center of the solved profile.
    pub quantities: [f64; 2],
    /// ξ and α first, then every cc entry in table order.
    pub parameters: Vec<ParameterSensitivity>,
    /// The lift law's share of each quantity's linearized variance (with a stated covariance).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lift_share: Option<[f64; 2]>,
    /// The linearized standard deviation of each quantity under the stated uncertainties.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub linear_sd: Option<[f64; 2]>,
}

/// A cc entry: which body, and its indices.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Entry {
    /// Near-center or near-wall body.
    pub role: Role,
    /// Index on z.
    pub iz: usize,
    /// Index on δy.
    pub iy: usize,
    /// Index on δz.
    pub idz: usize,
}

impl Entry {
    /// Its path in the input.
    pub fn field(&self) -> String {
        let body = match self.role {
            Role::NearCenter => "near_center",
            Role::NearWall => "near_wall",
        };
        format!("tables.cc.{body}[{}][{}][{}]", self.iz, self.iy, self.idz)
    }
}

/// Every entry of the theory's cc table, near-center body first.
pub fn entries(theory: &PreparedTheory) -> Vec<Entry> {
    let t = &theory.input().tables.cc;
    let mut out = Vec::new();
    for role in [Role::NearCenter, Role::NearWall] {
        for iz in 0..t.z.len() {
            for iy in 0..t.dy.len() {
                for idz in 0..t.dz.len() {
                    out.push(Entry { role, iz, iy, idz });
                }
            }
        }
    }
    out
}

fn entry_value(theory: &PreparedTheory, e: Entry) -> f64 {
    let t = &theory.input().tables.cc;
    match e.role {
        Role::NearCenter => t.near_center[e.iz][e.iy][e.idz],
        Role::NearWall => t.near_wall[e.iz][e.iy][e.idz],
    }
}

/// The solved state at one hematocrit: the unknowns, the base residual and the two adjoints.
struct Adjoint {
    ht: f64,
    k0: usize,
    x: Vec<f64>,
    base: Vec<f64>,
    quantities: [f64; 2],
    lambda: [Vec<f64>; 2],
}

/// l of a full nodal profile.
fn cfl(theory: &PreparedTheory, phi: &[f64]) -> f64 {
    first_peak(&theory.mesh().positions(), phi) - theory.input().cell_half_extent
}

fn adjoint(theory: &PreparedTheory, ht: f64, d_bar: f64) -> Result<Adjoint, TheoryError> {
    let solution = theory.solve_rbc(ht, d_bar)?;
    let (k0, system) = theory.rbc_system(ht, d_bar);
    let x = solution.phi[k0..].to_vec();
    let evaluation = system(&x, true);
    let jacobian = evaluation.jacobian.expect("the Jacobian was asked for");
    let n = x.len();
    let phi = &solution.phi;
    // ∂l/∂x by central differences on the peak's parabola; ∂φ_center/∂x exactly.
    let scale = phi
        .iter()
        .copied()
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    let h = 1e-7 * scale;
    let mut grad_l = vec![0.0; n];
    let mut work = phi.clone();
    for (i, g) in grad_l.iter_mut().enumerate() {
        let k = i + k0;
        work[k] = phi[k] + h;
        let up = cfl(theory, &work);
        work[k] = phi[k] - h;
        let down = cfl(theory, &work);
        work[k] = phi[k];
        *g = (up - down) / (2.0 * h);
    }
    let mut grad_c = vec![0.0; n];
    grad_c[n - 1] = 1.0;
    let mut transposed = crate::linalg::Dense::zeros(n, n);
    for r in 0..n {
        for c in 0..n {
            transposed[(c, r)] = jacobian[(r, c)];
        }
    }
    let lu = transposed.lu().ok_or(TheoryError::Diverged {
        iteration: solution.history.len(),
        residual: f64::INFINITY,
    })?;
    Ok(Adjoint {
        ht,
        k0,
        quantities: [cfl(theory, phi), *phi.last().unwrap_or(&0.0)],
        lambda: [lu.solve(&grad_l), lu.solve(&grad_c)],
        x,
        base: evaluation.residual,
    })
}

/// −λ · ∂G/∂p for both quantities from the residuals of the theories `plus` (at p + h₊) and `minus`
/// (at p − h₋, or the base theory when `minus` is `None`), the step between them `span`.
fn derivative(
    a: &Adjoint,
    d_bar: f64,
    plus: &PreparedTheory,
    minus: Option<&PreparedTheory>,
    span: f64,
) -> Result<[f64; 2], TheoryError> {
    let residual = |t: &PreparedTheory| -> Result<Vec<f64>, TheoryError> {
        let (k0, system) = t.rbc_system(a.ht, d_bar);
        if k0 != a.k0 {
            return Err(TheoryError::invalid(
                "lift.alpha",
                "the difference step crosses α = 1, where the wall element's lift stops being integrable",
            ));
        }
        Ok(system(&a.x, false).residual)
    };
    let up = residual(plus)?;
    let down = match minus {
        Some(m) => residual(m)?,
        None => a.base.clone(),
    };
    Ok([0, 1].map(|q| {
        -a.lambda[q]
            .iter()
            .zip(up.iter().zip(&down))
            .map(|(l, (u, d))| l * (u - d) / span)
            .sum::<f64>()
    }))
}

/// The derivatives of l and φ_center at each of `hts` with respect to ξ, α and every cc entry
/// (module documentation), the entries' difference quotients spread over the numerics' threads.
///
/// # Errors
/// A hematocrit that does not solve (its typed cause), or a lift law whose α is within a step of 1.
pub fn sensitivities(
    theory: &PreparedTheory,
    hts: &[f64],
    d_bar: f64,
) -> Result<Vec<HtSensitivity>, TheoryError> {
    let adjoints: Vec<Adjoint> = hts
        .iter()
        .map(|&ht| adjoint(theory, ht, d_bar))
        .collect::<Result<_, _>>()?;
    let mut per_ht: Vec<Vec<ParameterSensitivity>> = vec![Vec::new(); hts.len()];
    if let LiftLaw::PowerLaw { xi, alpha } = theory.input().lift {
        for (name, value) in [("lift.xi", xi), ("lift.alpha", alpha)] {
            let h = LIFT_STEP * value.abs().max(1e-3);
            let law = |v: f64| match name {
                "lift.xi" => LiftLaw::PowerLaw { xi: v, alpha },
                _ => LiftLaw::PowerLaw { xi, alpha: v },
            };
            let (plus, minus) = (
                theory.with_lift(law(value + h)),
                theory.with_lift(law(value - h)),
            );
            for (a, out) in adjoints.iter().zip(per_ht.iter_mut()) {
                out.push(ParameterSensitivity {
                    parameter: name.to_string(),
                    value,
                    derivative: derivative(a, d_bar, &plus, Some(&minus), 2.0 * h)?,
                    sigma: None,
                    share: None,
                });
            }
        }
    }
    let list = entries(theory);
    let table: Vec<Result<Vec<[f64; 2]>, TheoryError>> = crate::par::map(list.clone(), |_, e| {
        let v = entry_value(theory, e);
        let at = |x: f64| theory.with_cc_entry(e.role, e.iz, e.iy, e.idz, x);
        let (plus, minus, span) = if v >= ENTRY_STEP {
            (
                at(v + ENTRY_STEP),
                Some(at(v - ENTRY_STEP)),
                2.0 * ENTRY_STEP,
            )
        } else {
            (at(v + ENTRY_STEP), None, ENTRY_STEP)
        };
        adjoints
            .iter()
            .map(|a| derivative(a, d_bar, &plus, minus.as_ref(), span))
            .collect()
    });
    for (e, result) in list.iter().zip(table) {
        for (out, d) in per_ht.iter_mut().zip(result?) {
            out.push(ParameterSensitivity {
                parameter: e.field(),
                value: entry_value(theory, *e),
                derivative: d,
                sigma: None,
                share: None,
            });
        }
    }
    Ok(adjoints
        .iter()
        .zip(per_ht)
        .map(|(a, parameters)| with_shares(theory, a, d_bar, parameters, &list))
        .collect())
}

/// The parameters' shares of the linearized variance, where the input states uncertainties.
fn with_shares(
    theory: &PreparedTheory,
    a: &Adjoint,
    d_bar: f64,
    mut parameters: Vec<ParameterSensitivity>,
    list: &[Entry],
) -> HtSensitivity {
    let mut out = HtSensitivity {
        ht: a.ht,
        d_bar,
        quantities: a.quantities,
        parameters: Vec::new(),
        lift_share: None,
        linear_sd: None,
    };
    let Some(u) = &theory.input().uncertainty else {
        out.parameters = parameters;
        return out;
    };
    let lifts = parameters.len() - list.len();
    let mut lift_var = [0.0; 2];
    if let (Some(c), LiftLaw::PowerLaw { xi, .. }) = (u.lift_covariance, &theory.input().lift) {
        if lifts == 2 {
            lift_var = [0, 1].map(|q| {
                let g = [
                    xi * parameters[0].derivative[q],
                    parameters[1].derivative[q],
                ];
                g[0] * g[0] * c[0][0] + 2.0 * g[0] * g[1] * c[0][1] + g[1] * g[1] * c[1][1]
            });
            parameters[0].sigma = Some(xi * c[0][0].sqrt());
            parameters[1].sigma = Some(c[1][1].sqrt());
        }
    }
    if let Some(s) = &u.tables.cc {
        for (p, e) in parameters[lifts..].iter_mut().zip(list) {
            let values = match e.role {
                Role::NearCenter => &s.near_center,
                Role::NearWall => &s.near_wall,
            };
            p.sigma = Some(values[e.iz][e.iy][e.idz]);
        }
    }
    let contribution =
        |p: &ParameterSensitivity, q: usize| (p.derivative[q] * p.sigma.unwrap_or(0.0)).powi(2);
    let total: [f64; 2] = [0, 1].map(|q| {
        lift_var[q]
            + parameters[lifts..]
                .iter()
                .map(|p| contribution(p, q))
                .sum::<f64>()
    });
    for p in &mut parameters[lifts..] {
        let c = [contribution(p, 0), contribution(p, 1)];
        p.share = Some([0, 1].map(|q| if total[q] > 0.0 { c[q] / total[q] } else { 0.0 }));
    }
    out.lift_share = Some([0, 1].map(|q| {
        if total[q] > 0.0 {
            lift_var[q] / total[q]
        } else {
            0.0
        }
    }));
    out.linear_sd = Some(total.map(f64::sqrt));
    out.parameters = parameters;
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::theory::synthetic;
    use crate::theory::TheoryInput;

    fn input() -> TheoryInput {
        let mut input = synthetic::coarse();
        input.newton.tolerance = 1e-12;
        input
    }

    /// Changing one entry through [`PreparedTheory::with_cc_entry`] gives the residual that
    /// preparing the changed input afresh gives, to round-off, at the entries a pair across the
    /// centerline reads too (the last plane).
    #[test]
    fn a_changed_entry_reassembles_what_a_fresh_preparation_does() {
        let base = input();
        let theory = PreparedTheory::new(&base).unwrap();
        let phi = theory.solve_rbc(0.2, 0.0).unwrap().phi;
        let last = base.tables.cc.z.len() - 1;
        for (role, iz, iy, idz) in [
            (Role::NearCenter, 3, 2, 4),
            (Role::NearCenter, last, 0, 8),
            (Role::NearWall, 5, 1, 2),
        ] {
            let mut changed = base.clone();
            let values = match role {
                Role::NearCenter => &mut changed.tables.cc.near_center,
                Role::NearWall => &mut changed.tables.cc.near_wall,
            };
            values[iz][iy][idz] += 0.05;
            let v = values[iz][iy][idz];
            let fresh = PreparedTheory::new(&changed).unwrap();
            let partial = theory.with_cc_entry(role, iz, iy, idz, v);
            let (a, _) = fresh.rbc_flux_residual(&phi, 0.0, false);
            let (b, _) = partial.rbc_flux_residual(&phi, 0.0, false);
            let (c, _) = theory.rbc_flux_residual(&phi, 0.0, false);
            let scale = a.iter().map(|x| x.abs()).fold(0.0, f64::max);
            let diff = a
                .iter()
                .zip(&b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
            let moved = a
                .iter()
                .zip(&c)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
            assert!(
                diff <= 1e-13 * scale,
                "{role:?} {iz}: {diff:e} of {scale:e}"
            );
            assert!(
                moved > 1e-6 * scale,
                "{role:?} {iz}: the change moved nothing"
            );
        }
    }

    /// The adjoint's derivatives against central differences of full solves (each a fresh
    /// preparation and Newton solve at p ± h) for ξ, α and the five entries l depends on most:
    /// within 1e-3 relative.
    #[test]
    fn adjoint_derivatives_match_differences_of_full_solves() {
        let base = input();
        let theory = PreparedTheory::new(&base).unwrap();
        let s = &sensitivities(&theory, &[0.2], 0.0).unwrap()[0];
        let l_of = |changed: &TheoryInput| {
            let t = PreparedTheory::new(changed).unwrap();
            let phi = t.solve_rbc(0.2, 0.0).unwrap().phi;
            cfl(&t, &phi)
        };
        let mut order: Vec<usize> = (2..s.parameters.len()).collect();
        order.sort_by(|&a, &b| {
            s.parameters[b].derivative[0]
                .abs()
                .total_cmp(&s.parameters[a].derivative[0].abs())
        });
        let list = entries(&theory);
        let mut checked = 0;
        for &k in order.iter().take(5) {
            let e = list[k - 2];
            let p = &s.parameters[k];
            assert!(p.value >= ENTRY_STEP, "{}", p.parameter);
            let at = |x: f64| {
                let mut c = base.clone();
                let values = match e.role {
                    Role::NearCenter => &mut c.tables.cc.near_center,
                    Role::NearWall => &mut c.tables.cc.near_wall,
                };
                values[e.iz][e.iy][e.idz] = x;
                l_of(&c)
            };
            let fd = (at(p.value + ENTRY_STEP) - at(p.value - ENTRY_STEP)) / (2.0 * ENTRY_STEP);
            let rel = (p.derivative[0] / fd - 1.0).abs();
            eprintln!(
                "{}: adjoint {:.6e}, full solves {fd:.6e}, {rel:.1e}",
                p.parameter, p.derivative[0]
            );
            assert!(rel < 1e-3, "{}: {rel:e}", p.parameter);
            checked += 1;
        }
        let LiftLaw::PowerLaw { xi, alpha } = base.lift else {
            unreachable!()
        };
        for (k, h) in [(0, 1e-5 * xi), (1, 1e-5 * alpha)] {
            let at = |d: f64| {
                let mut c = base.clone();
                c.lift = if k == 0 {
                    LiftLaw::PowerLaw { xi: xi + d, alpha }
                } else {
                    LiftLaw::PowerLaw {
                        xi,
                        alpha: alpha + d,
                    }
                };
                l_of(&c)
            };
            let fd = (at(h) - at(-h)) / (2.0 * h);
            let p = &s.parameters[k];
            let rel = (p.derivative[0] / fd - 1.0).abs();
            eprintln!(
                "{}: adjoint {:.6e}, full solves {fd:.6e}, {rel:.1e}",
                p.parameter, p.derivative[0]
            );
            assert!(rel < 1e-3, "{}: {rel:e}", p.parameter);
        }
        assert_eq!(checked, 5);
    }
}

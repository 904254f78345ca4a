//! The steady flux balance, seed eqs. (1)–(7), discretized by P1 Galerkin and solved by Newton.
//!
//! **Discretization.** Profiles are center-of-mass volume fractions φ on a uniform mesh of the half
//! channel, symmetric about the centerline. At steady state the total flux
//! J = u_lift φ + F − D φ′ vanishes everywhere (seed eq. 4); it is tested against the hats ψ_i:
//! ⟨ψ_i, J⟩ = 0 (seed eqs. 6–7). J is antisymmetric about the centerline for a symmetric profile, so the
//! test with the centerline hat (symmetric on the full channel) holds identically and is replaced by the
//! volume-fraction constraint: the system is square, as in the seed ("N quadratic equations subject to
//! the total volume fraction constraint").
//!
//! - RBCs (eq. 1/6): the mesh starts at the wall, where the lift z^−α diverges, so φ(0) = 0 and the wall
//!   hat is not tested. Unknowns φ_1 … φ_N; equations ⟨ψ_i, J⟩ = 0 for 1 ≤ i < N and the hematocrit
//!   (1/L)∫₀^L φ dz = Ht.
//! - Trace species (eq. 2/7): the mesh starts at the body's closest center approach z0, where the flux
//!   vanishes naturally. Unknowns φ_0 … φ_N; equations for 0 ≤ i < N and the mean volume fraction.
//!
//! **Reuse.** [`PreparedTheory::new`] assembles the lift and diffusion matrices and the collision tensors
//! once; every hematocrit, D̄ and trace solve reuses them.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use super::channel::Channel;
use super::collision::{CollisionTensor, PairKernel, TestSpace};
use super::error::TheoryError;
use super::input::{defaults, validate_ht, TheoryInput, Trace};
use super::mesh::Mesh;
use super::newton::{self, NewtonStep};
use super::table::Interpolator;
use crate::linalg::Dense;

/// The trace mesh's first element is this many times smaller than the element size: a trace species
/// without lift collects in a thin layer at the wall (nothing below it can kick it back up), whose
/// thickness its diffusivity sets.
pub const TRACE_WALL_REFINEMENT: f64 = 32.0;
/// Growth ratio of successive trace elements away from the wall.
pub const TRACE_GRADING_RATIO: f64 = 1.2;

/// Volume of an RBC in units of a³ (a is the volume-equivalent radius).
pub const CELL_VOLUME: f64 = 4.0 * PI / 3.0;

/// A converged RBC profile.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RbcSolution {
    /// Hematocrit solved for.
    pub ht: f64,
    /// D̄ used.
    pub d_bar: f64,
    /// Node positions on the half channel, in a.
    pub z: Vec<f64>,
    /// Center-of-mass volume fraction at each node.
    pub phi: Vec<f64>,
    /// Max-norm of the final scaled residual.
    pub residual: f64,
    /// Newton history.
    pub history: Vec<NewtonStep>,
}

/// A converged trace profile on its own mesh.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TraceSolution {
    /// Node positions on [z0, L], in a.
    pub z: Vec<f64>,
    /// Volume fraction at each node.
    pub phi: Vec<f64>,
    /// Mean volume fraction over the half channel [0, L].
    pub mean: f64,
    /// Max-norm of the final scaled residual.
    pub residual: f64,
    /// Newton history.
    pub history: Vec<NewtonStep>,
}

impl TraceSolution {
    /// Concentration relative to the channel mean at `z` (zero closer to the wall than z0).
    pub fn relative_at(&self, z: f64) -> f64 {
        Mesh::from_nodes(self.z.clone()).eval(&self.phi, z) / self.mean
    }
}

#[derive(Debug, Clone)]
struct TraceSetup {
    trace: Trace,
    mesh: Mesh,
    /// Trace–cell tensor (crossing species: trace, partner: RBC).
    cross: CollisionTensor,
    /// Platelet–platelet tensor.
    own: Option<CollisionTensor>,
    /// ⟨ψ_i, ψ_j′⟩ on the trace mesh.
    gradient: Dense,
    /// Brownian diffusivity in a²γ̇c.
    d_brownian: f64,
    /// Mean volume fraction the profile is normalized to.
    mean_fraction: f64,
}

/// A theory input with every expensive piece assembled: solve it for any hematocrit and D̄.
#[derive(Debug, Clone)]
pub struct PreparedTheory {
    input: TheoryInput,
    channel: Channel,
    mesh: Mesh,
    /// U_ij = ⟨ψ_i, u_lift ψ_j⟩.
    lift: Dense,
    /// ⟨ψ_i, γ̇ ψ_j′⟩: D = D̄ γ̇, so the diffusion matrix is D̄ times this.
    diffusion: Dense,
    cc: CollisionTensor,
    trace: Option<TraceSetup>,
}

/// Volume of a trace body in a³.
pub fn trace_volume(trace: &Trace, a_um: f64) -> f64 {
    match trace {
        Trace::Platelet {
            diameter_um,
            thickness_um,
            ..
        } => {
            let r = 0.5 * diameter_um / a_um;
            CELL_VOLUME * r * r * (0.5 * thickness_um / a_um)
        }
        Trace::Sphere { diameter_um } => {
            let r = 0.5 * diameter_um / a_um;
            CELL_VOLUME * r * r * r
        }
    }
}

/// ⟨ψ_i, g ψ_j⟩ (or with ψ_j′ when `derivative`) on `mesh`, tested against `tests`.
fn weighted_matrix(
    mesh: &Mesh,
    g: impl Fn(f64) -> f64,
    derivative: bool,
    graded: bool,
    tests: TestSpace,
) -> Dense {
    let n = mesh.nodes();
    let rows = if tests == TestSpace::Hats { n } else { mesh.n };
    let mut m = Dense::zeros(rows, n);
    for e in 0..mesh.n {
        for (z, w) in mesh.element_rule(e, 4, graded) {
            let he = mesh.size(e);
            let t = (z - mesh.node(e)) / he;
            let test = if tests == TestSpace::Hats {
                [1.0 - t, t]
            } else {
                [1.0, 0.0]
            };
            let hat = [1.0 - t, t];
            let trial = if derivative {
                [-1.0 / he, 1.0 / he]
            } else {
                hat
            };
            let gz = g(z);
            for (li, ti) in test.iter().enumerate().filter(|(_, t)| **t != 0.0) {
                for (lj, tj) in trial.iter().enumerate() {
                    m[(e + li, e + lj)] += w * gz * ti * tj;
                }
            }
        }
    }
    m
}

impl PreparedTheory {
    /// Validates the input and assembles the lift and diffusion matrices and the collision tensors.
    /// Cost: dominated by the tensors, O(elements × (R/step)² × Δ/step) kernel samples each.
    pub fn new(input: &TheoryInput) -> Result<Self, TheoryError> {
        input.validate()?;
        let channel = Channel::new(input);
        let half = channel.half;
        let mesh = Mesh::new(0.0, half, input.element_size);
        let lift = weighted_matrix(&mesh, |z| channel.lift(z), false, true, TestSpace::Hats);
        let diffusion = weighted_matrix(&mesh, |z| channel.gamma(z), true, false, TestSpace::Hats);
        let cc_table = Interpolator::new(&input.tables.cc, input.cutoff);
        let kernel = PairKernel {
            channel: &channel,
            table: &cc_table,
            step: input.integration_step,
        };
        let cc = CollisionTensor::assemble(&kernel, &mesh, &mesh, CELL_VOLUME, TestSpace::Hats);

        let trace = match &input.trace {
            None => None,
            Some(t) => {
                let z0 = input.trace_min_center(t);
                let tmesh = Mesh::graded(
                    z0,
                    half,
                    input.element_size,
                    TRACE_WALL_REFINEMENT,
                    TRACE_GRADING_RATIO,
                );
                let cp = input.tables.cp.as_ref().ok_or_else(|| {
                    TheoryError::invalid("tables.cp", "required with a trace species")
                })?;
                let cp_table = Interpolator::new(cp, input.cutoff);
                let kernel = PairKernel {
                    channel: &channel,
                    table: &cp_table,
                    step: input.integration_step,
                };
                let cross = CollisionTensor::assemble(
                    &kernel,
                    &tmesh,
                    &mesh,
                    CELL_VOLUME,
                    TestSpace::Elements,
                );
                let volume = trace_volume(t, input.physics.a_um);
                let (own, d_brownian, mean_fraction) = match t {
                    Trace::Platelet {
                        volume_fraction,
                        brownian,
                        ..
                    } => {
                        let pp = input.tables.pp.as_ref().ok_or_else(|| {
                            TheoryError::invalid(
                                "tables.pp",
                                "required with a platelet trace species",
                            )
                        })?;
                        let pp_table = Interpolator::new(pp, input.cutoff);
                        let kernel = PairKernel {
                            channel: &channel,
                            table: &pp_table,
                            step: input.integration_step,
                        };
                        let d = if *brownian {
                            let d_eq = 2.0 * (volume / CELL_VOLUME).cbrt() * input.physics.a_um;
                            input.physics.brownian_diffusivity(d_eq)
                        } else {
                            0.0
                        };
                        (
                            Some(CollisionTensor::assemble(
                                &kernel,
                                &tmesh,
                                &tmesh,
                                volume,
                                TestSpace::Elements,
                            )),
                            d,
                            *volume_fraction,
                        )
                    }
                    Trace::Sphere { diameter_um } => (
                        None,
                        input.physics.brownian_diffusivity(*diameter_um),
                        defaults::SPHERE_VOLUME_FRACTION,
                    ),
                };
                let gradient = weighted_matrix(&tmesh, |_| 1.0, true, false, TestSpace::Elements);
                Some(TraceSetup {
                    trace: t.clone(),
                    mesh: tmesh,
                    cross,
                    own,
                    gradient,
                    d_brownian,
                    mean_fraction,
                })
            }
        };
        Ok(PreparedTheory {
            input: input.clone(),
            channel,
            mesh,
            lift,
            diffusion,
            cc,
            trace,
        })
    }

    /// The validated input.
    pub fn input(&self) -> &TheoryInput {
        &self.input
    }

    /// The channel fields.
    pub fn channel(&self) -> &Channel {
        &self.channel
    }

    /// The RBC mesh.
    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    /// The trace species' mesh, if there is one.
    pub fn trace_mesh(&self) -> Option<&Mesh> {
        self.trace.as_ref().map(|t| &t.mesh)
    }

    /// The trace species, if there is one.
    pub fn trace(&self) -> Option<&Trace> {
        self.trace.as_ref().map(|t| &t.trace)
    }

    /// The trace species' Brownian diffusivity in a²γ̇c (0 for platelets, or without a trace).
    pub fn trace_brownian_diffusivity(&self) -> f64 {
        self.trace.as_ref().map_or(0.0, |t| t.d_brownian)
    }

    /// The cell–cell collision tensor.
    pub fn cc_tensor(&self) -> &CollisionTensor {
        &self.cc
    }

    /// Full RBC Galerkin residual ⟨ψ_i, J⟩ for every node i, for nodal values `phi`, and optionally its
    /// Jacobian with respect to every nodal value.
    pub fn rbc_flux_residual(
        &self,
        phi: &[f64],
        d_bar: f64,
        want_jacobian: bool,
    ) -> (Vec<f64>, Option<Dense>) {
        let n = self.mesh.nodes();
        let mut r = vec![0.0; n];
        self.lift.mul_add(phi, &mut r);
        self.cc.apply(phi, phi, &mut r);
        if d_bar != 0.0 {
            let mut d = vec![0.0; n];
            self.diffusion.mul_add(phi, &mut d);
            r.iter_mut().zip(d).for_each(|(ri, di)| *ri -= d_bar * di);
        }
        let jac = want_jacobian.then(|| {
            let mut j = self.lift.clone();
            j.add_scaled(-d_bar, &self.diffusion);
            self.cc.add_self_jacobian(phi, &mut j);
            j
        });
        (r, jac)
    }

    /// Solves for the RBC profile at hematocrit `ht` with multibody diffusivity `d_bar`, from a uniform
    /// start.
    pub fn solve_rbc(&self, ht: f64, d_bar: f64) -> Result<RbcSolution, TheoryError> {
        validate_ht(ht)?;
        if !(d_bar.is_finite() && d_bar >= 0.0) {
            return Err(TheoryError::invalid(
                "d_bar",
                format!("must be ≥ 0, got {d_bar}"),
            ));
        }
        let nn = self.mesh.nodes();
        let n_unknown = nn - 1;
        let h = self.mesh.h;
        let half = self.mesh.center;
        let weights = self.mesh.hat_integrals();
        let full = |x: &[f64]| {
            let mut phi = Vec::with_capacity(nn);
            phi.push(0.0);
            phi.extend_from_slice(x);
            phi
        };
        let system = |x: &[f64], want_jac: bool| {
            let phi = full(x);
            let (r_full, j_full) = self.rbc_flux_residual(&phi, d_bar, want_jac);
            let mut r: Vec<f64> = r_full[1..nn - 1].iter().map(|v| v / h).collect();
            let mass: f64 = phi.iter().zip(&weights).map(|(p, w)| p * w).sum();
            r.push((mass - ht * half) / half);
            let jac = j_full.map(|jf| {
                let mut j = Dense::zeros(n_unknown, n_unknown);
                for row in 0..n_unknown - 1 {
                    for col in 0..n_unknown {
                        j[(row, col)] = jf[(row + 1, col + 1)] / h;
                    }
                }
                for col in 0..n_unknown {
                    j[(n_unknown - 1, col)] = weights[col + 1] / half;
                }
                j
            });
            (r, jac)
        };
        let x0 = vec![ht * half / (half - 0.5 * h); n_unknown];
        let out = newton::solve(x0, &self.input.newton, system)?;
        let phi = full(&out.x);
        check_packing(&self.mesh, &phi)?;
        check_positive(&self.mesh, &phi)?;
        Ok(RbcSolution {
            ht,
            d_bar,
            z: self.mesh.positions(),
            phi,
            residual: out.residual,
            history: out.history,
        })
    }

    /// Solves for the trace profile on a fixed RBC profile (seed eq. 2 at steady state).
    ///
    /// # Panics
    /// If the input has no trace species.
    #[track_caller]
    pub fn solve_trace(&self, rbc: &RbcSolution) -> Result<TraceSolution, TheoryError> {
        let t = self
            .trace
            .as_ref()
            .expect("solve_trace: the input has no trace species");
        let nn = t.mesh.nodes();
        let half = t.mesh.center;
        let weights = t.mesh.hat_integrals();
        let scale = t.mean_fraction;
        let sizes: Vec<f64> = (0..t.mesh.n).map(|e| t.mesh.size(e)).collect();
        let cross = t.cross.contract_partner(&rbc.phi, nn);
        // Collisional drift velocity of a trace body on each element: the flux for a unit profile.
        let ones = vec![1.0; nn];
        let mut drift = vec![0.0; nn - 1];
        cross.mul_add(&ones, &mut drift);
        for (e, v) in drift.iter_mut().enumerate() {
            *v /= t.mesh.size(e);
        }
        // Galerkin residual at cell-density scale s (the RBC profile times s): element integrals of the
        // flux, then the mean-fraction row; Newton runs in w = ln φ because the trace concentration
        // spans orders of magnitude between the cell-free layer and the cell-laden core and must stay
        // positive. The converged φ solves the same Galerkin system.
        let system_at = |diffusivity: f64| {
            let mut linear = cross.clone();
            linear.add_scaled(-diffusivity, &t.gradient);
            // Upwind stabilization: where the collisional drift v dominates diffusion over an element
            // (cell Péclet |v| h / 2D > 1) the centred scheme oscillates; the numerical diffusivity
            // |v| h / 2 keeps the cell Péclet number at most 1 and vanishes under refinement.
            for (e, &v) in drift.iter().enumerate() {
                let d_num = (0.5 * v.abs() * sizes[e] - diffusivity).max(0.0);
                if d_num > 0.0 {
                    for col in 0..nn {
                        linear[(e, col)] -= d_num * t.gradient[(e, col)];
                    }
                }
            }
            let weights = &weights;
            let sizes = &sizes;
            move |w: &[f64], want_jac: bool| {
                let x: Vec<f64> = w.to_vec();
                let mut r_full = vec![0.0; nn - 1];
                linear.mul_add(&x, &mut r_full);
                if let Some(own) = &t.own {
                    own.apply(&x, &x, &mut r_full);
                }
                let mut r: Vec<f64> = r_full
                    .iter()
                    .zip(sizes)
                    .map(|(v, he)| v / (he * scale))
                    .collect();
                let mass: f64 = x.iter().zip(weights).map(|(p, w)| p * w).sum();
                r.push((mass - scale * half) / (scale * half));
                let jac = want_jac.then(|| {
                    let mut jf = linear.clone();
                    if let Some(own) = &t.own {
                        own.add_self_jacobian(&x, &mut jf);
                    }
                    let mut j = Dense::zeros(nn, nn);
                    for row in 0..nn - 1 {
                        for col in 0..nn {
                            j[(row, col)] = jf[(row, col)] / (sizes[row] * scale);
                        }
                    }
                    for col in 0..nn {
                        j[(nn - 1, col)] = weights[col] / (scale * half);
                    }
                    j
                });
                (r, jac)
            }
        };
        // Continuation in the diffusivity, from a large one at which the uniform start is nearly the
        // solution down to the species' own (zero for platelets): each solution starts the next, and
        // the reduction factor is relaxed whenever Newton fails.
        let target = t.d_brownian;
        let mut w = vec![scale * half / (half - t.mesh.z0); nn];
        let mut history = Vec::new();
        let mut d_done = f64::INFINITY;
        let mut factor = 0.1f64;
        let out = loop {
            let d_try = if d_done.is_infinite() {
                1.0f64.max(10.0 * target)
            } else {
                d_done * factor
            };
            let d_try = if d_try < 1e-6 || d_try <= target {
                target
            } else {
                d_try
            };
            match newton::solve(w.clone(), &self.input.newton, system_at(d_try)) {
                Ok(out) => {
                    history.extend(out.history.iter().copied());
                    w.clone_from(&out.x);
                    d_done = d_try;
                    if d_done <= target {
                        break out;
                    }
                    factor = (factor * factor).max(0.01);
                }
                Err(e) => {
                    if d_done.is_infinite() {
                        return Err(e);
                    }
                    factor = factor.sqrt();
                    if factor > 0.98 {
                        return Err(e);
                    }
                }
            }
        };
        let phi: Vec<f64> = out.x.clone();
        check_positive(&t.mesh, &phi)?;
        for (k, step) in history.iter_mut().enumerate() {
            step.iteration = k + 1;
        }
        Ok(TraceSolution {
            z: t.mesh.positions(),
            phi,
            mean: scale,
            residual: out.residual,
            history,
        })
    }
}

/// The Galerkin solution undershoots slightly where a profile drops to zero (up to about 1 % of its
/// maximum at the unresolved kink of a D̄ = 0 front one element wide); an undershoot beyond 1 % means
/// the mesh does not resolve the profile.
fn check_positive(mesh: &Mesh, phi: &[f64]) -> Result<(), TheoryError> {
    let max = phi.iter().copied().fold(0.0, f64::max);
    let (k, &p) =
        phi.iter().enumerate().fold(
            (0, &f64::INFINITY),
            |best, c| if c.1 < best.1 { c } else { best },
        );
    if p < -1e-2 * max {
        return Err(TheoryError::NegativeConcentration {
            z: mesh.node(k),
            relative: p / max,
        });
    }
    Ok(())
}

fn check_packing(mesh: &Mesh, phi: &[f64]) -> Result<(), TheoryError> {
    let (k, &p) =
        phi.iter().enumerate().fold(
            (0, &f64::NEG_INFINITY),
            |best, c| if c.1 > best.1 { c } else { best },
        );
    if p > defaults::MAX_PACKING {
        return Err(TheoryError::ExceedsPacking {
            z: mesh.node(k),
            phi: p,
        });
    }
    Ok(())
}

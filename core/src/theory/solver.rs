//! The steady flux balance, seed eqs. (1)–(7), discretized on P1 elements and solved by Newton.
//!
//! **Discretization.** Profiles are center-of-mass volume fractions φ on a mesh of the half channel,
//! symmetric about the centerline. At steady state the total flux J = u_lift φ + F − D φ′ vanishes
//! everywhere (seed eq. 4: ∂_z J = 0 with no-flux walls). Both species are solved in the conservation
//! form ∫_e J dz = 0 on every element (the P1 Galerkin form ⟨ψ_i′, J⟩ = 0), with the mean volume
//! fraction as the last equation. Tested this way, J = 0 is a one-step relation between the two nodes of
//! an element, which has no odd–even mode; the seed's hat-tested form ⟨ψ_i, J⟩ = 0 (eqs. 6–7) is a
//! centred two-step relation whose spurious alternating solution the lift excites at the wall
//! (docs/theory.md "Why not the seed's hat test").
//!
//! - RBCs (eq. 1): the lift and multibody-diffusion part of J is exponentially fitted on each element
//!   (Scharfetter–Gummel): J_e = F̄_e + A_e φ_e − C_e φ_{e+1} with A_e = (D̄/g_e) B(−P_e),
//!   C_e = (D̄/g_e) B(P_e), B(x) = x/(eˣ − 1), P_e = ∫_e u_lift/(D̄γ̇) dz and g_e = ∫_e dz/γ̇. Without
//!   collisions this reproduces φ_{e+1}/φ_e = exp ∫_e u_lift/D exactly, for every D̄ > 0 and lift law;
//!   as D̄ → 0 it becomes the upwind flux u_e φ_e, and it stays positive for every cell Péclet number.
//!   F̄_e is the element mean of the collision flux. Where the lift is not integrable at the wall (a
//!   power law with α ≥ 1) P_0 is infinite, φ(0) = 0, and the wall element's equation is that one.
//! - Trace species (eq. 2): the mesh starts at the body's closest center approach z0, where the flux
//!   vanishes naturally; see [`PreparedTheory::solve_trace`].
//!
//! **Reuse.** [`PreparedTheory::new`] assembles the element integrals of the lift and the collision
//! tensors once; every hematocrit, D̄ and trace solve reuses them.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use super::channel::Channel;
use super::collision::{CollisionTensor, PairKernel, TestSpace};
use super::error::TheoryError;
use super::input::{defaults, validate_ht, LiftLaw, TheoryInput, Trace};
use super::mesh::{gauss4, gauss_unit, wall_graded_rule, Mesh};
use super::newton::{self, Evaluation, NewtonStep};
use super::symbol;
use super::table::{Interpolator, Role};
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
    /// Final relative residual (newton module documentation).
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
    /// ∫_e φ′ dz on the trace mesh, one row per element.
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
    /// The lift integrals of each element, for the exponentially fitted flux.
    lift: Vec<LiftElement>,
    /// ∫_e F dz of the cell–cell collision flux, per element.
    cc: CollisionTensor,
    /// The cc table's symbol planes (their moments give each element's `c`).
    cc_planes: Vec<symbol::Plane>,
    trace: Option<TraceSetup>,
    /// What the input's tables do that a user should know (the collision symbol check).
    warnings: Vec<String>,
}

/// The lift and multibody-diffusion flux of one RBC element (module documentation):
/// L_e = u_e [θ φ_e + (1 − θ) φ_{e+1}] − (D̄/g_e)(φ_{e+1} − φ_e), u_e = q_e/g_e, with the exponentially
/// fitted weight θ = θ(P_e), P_e = q_e/(D̄ + c_e φ̄_e).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiftElement {
    /// g_e = ∫_e dz / γ̇.
    pub g: f64,
    /// q_e = ∫_e u_lift / γ̇ dz; infinite where the lift is not integrable at the wall.
    pub q: f64,
    /// c_e: the collisions' own diffusivity per unit volume fraction at the element's middle, in units
    /// of D̄ ((2K1 + K2)/V_C of the local limit, [`symbol::Plane::moment`] interpolated in z).
    pub c: f64,
    /// The element's Gauss points as (weight / h, ∫ from the element's start to the point of
    /// u_lift/γ̇): the exponent of the fitted profile inside the element, for its mass.
    pub shape: [(f64, f64); 4],
}

/// One element's flux and its derivatives with respect to its two nodal values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ElementFlux {
    /// L_e.
    pub value: f64,
    /// ∂L_e/∂φ_e.
    pub d_left: f64,
    /// ∂L_e/∂φ_{e+1}.
    pub d_right: f64,
    /// Σ of the absolute values of its terms, for the residual's scale.
    pub magnitude: f64,
}

/// θ(P) = 1/(1 − e^{−P}) − 1/P: ½ for P → 0 (centred), 1 for P → ∞ (upwind), 0 for P → −∞.
fn theta(p: f64) -> f64 {
    if p.is_infinite() {
        return if p > 0.0 { 1.0 } else { 0.0 };
    }
    if p.abs() < 1e-3 {
        return 0.5 + p / 12.0 - p * p * p / 720.0;
    }
    -1.0 / (-p).exp_m1() - 1.0 / p
}

/// θ′(P) = 1/P² − 1/(4 sinh²(P/2)).
fn theta_slope(p: f64) -> f64 {
    if p.is_infinite() {
        return 0.0;
    }
    if p.abs() < 1e-2 {
        let p2 = p * p;
        return 1.0 / 12.0 - p2 / 240.0 + p2 * p2 / 6048.0;
    }
    let s = (0.5 * p).sinh();
    1.0 / (p * p) - 1.0 / (4.0 * s * s)
}

impl LiftElement {
    /// The integrals of element `e` of `mesh` in `channel`, with the collisions' moment `c`;
    /// `wall_singular` when the lift is not integrable at the wall (a power law with α ≥ 1).
    pub fn new(channel: &Channel, mesh: &Mesh, e: usize, wall_singular: bool, c: f64) -> Self {
        let rate = |z: f64| channel.lift(z) / channel.gamma(z);
        let rule = mesh.element_rule(e, 4, true);
        let g = rule.iter().map(|&(z, w)| w / channel.gamma(z)).sum();
        let q = if e == 0 && wall_singular {
            f64::INFINITY
        } else {
            rule.iter().map(|&(z, w)| w * rate(z)).sum()
        };
        let (lo, h) = (mesh.node(e), mesh.size(e));
        let mut shape = [(0.0, 0.0); 4];
        if q.is_finite() {
            for (slot, &(x, w)) in shape.iter_mut().zip(gauss_unit(4)) {
                let zp = lo + h * x;
                let inner = if e == 0 && mesh.z0 == 0.0 {
                    // The lift is singular at the wall: halving subintervals toward it.
                    wall_graded_rule(zp)
                        .iter()
                        .map(|&(z, wz)| wz * rate(z))
                        .sum()
                } else {
                    gauss4(rate, lo, zp)
                };
                *slot = (w, inner);
            }
        }
        LiftElement { g, q, c, shape }
    }

    /// The element's flux at multibody diffusivity `d_bar` for nodal values `left`, `right`. Without
    /// collisions (c = 0) it is the Scharfetter–Gummel flux, exact for lift against diffusion; at
    /// D̄ = 0 the collisions' diffusivity sets the weight, which is the upwind one where the element
    /// does not resolve the balance. Not defined for an element whose lift is not integrable.
    pub fn flux(&self, d_bar: f64, left: f64, right: f64) -> ElementFlux {
        let u = self.q / self.g;
        let (th, dth) = self.weight(d_bar, left, right);
        let k = d_bar / self.g;
        let through_theta = u * (left - right) * dth;
        ElementFlux {
            value: u * (th * left + (1.0 - th) * right) - k * (right - left),
            d_left: u * th + k + through_theta,
            d_right: u * (1.0 - th) - k + through_theta,
            magnitude: (u * th * left).abs()
                + (u * (1.0 - th) * right).abs()
                + (k * right).abs()
                + (k * left).abs(),
        }
    }

    /// The element's mass ∫_e φ dz of the fitted profile
    /// φ(z) = φ_e + (φ_{e+1} − φ_e)(e^{W(z)} − 1)/(e^{W_e} − 1), W(z) = ∫_{z_e}^z u_lift/(D γ̇) with
    /// D = D̄ + c φ̄ (the profile of lift against diffusion, exact without collisions; linear where the
    /// element resolves it, flat at the upwind value where it does not), and its derivatives with
    /// respect to the two nodal values.
    pub fn mass(&self, d_bar: f64, left: f64, right: f64, h: f64) -> (f64, f64, f64) {
        let (mean, diffusivity) = self.diffusivity(d_bar, left, right);
        let w = self.right_weight(diffusivity);
        // ∂ω/∂φ at either node through D: central difference in D (the mass row only).
        let dw = if mean > 0.0 && self.c > 0.0 && diffusivity > 0.0 {
            let dd = 1e-6 * diffusivity;
            0.5 * self.c
                * (self.right_weight(diffusivity + dd) - self.right_weight(diffusivity - dd))
                / (2.0 * dd)
        } else {
            0.0
        };
        let through = h * (right - left) * dw;
        (
            h * ((1.0 - w) * left + w * right),
            h * (1.0 - w) + through,
            h * w + through,
        )
    }

    /// ω(D) = (1/h) ∫_e (e^{W(z)} − 1)/(e^{W_e} − 1) dz, the weight of φ_{e+1} in the element's mass.
    fn right_weight(&self, diffusivity: f64) -> f64 {
        if self.q == 0.0 {
            // No lift: the linear profile.
            return 0.5;
        }
        if diffusivity <= 0.0 {
            return if self.q > 0.0 { 0.0 } else { 1.0 };
        }
        let b = self.q / diffusivity;
        self.shape
            .iter()
            .map(|&(w, qz)| {
                let a = qz / diffusivity;
                // For a large positive exponent e^{a−b} (1 − e^{−a})/(1 − e^{−b}) avoids overflow.
                let ratio = if b > 1.0 {
                    (a - b).exp() * (-a).exp_m1() / (-b).exp_m1()
                } else {
                    a.exp_m1() / b.exp_m1()
                };
                w * ratio
            })
            .sum()
    }

    /// The element's mean φ̄ (≥ 0) and D̄ + c φ̄, the diffusivity its weights are fitted to.
    fn diffusivity(&self, d_bar: f64, left: f64, right: f64) -> (f64, f64) {
        let mean = (0.5 * (left + right)).max(0.0);
        (mean, d_bar + self.c * mean)
    }

    /// θ(P_e) and ∂θ/∂φ at either node (through the mean φ̄ in P_e = q/(D̄ + c φ̄)).
    fn weight(&self, d_bar: f64, left: f64, right: f64) -> (f64, f64) {
        let (mean, diffusivity) = self.diffusivity(d_bar, left, right);
        let p = if diffusivity > 0.0 {
            self.q / diffusivity
        } else if self.q >= 0.0 {
            f64::INFINITY
        } else {
            f64::NEG_INFINITY
        };
        // ∂P/∂φ at either node, through the mean: −P c/(2(D̄ + c φ̄)).
        let dp = if mean > 0.0 && diffusivity > 0.0 {
            -p * 0.5 * self.c / diffusivity
        } else {
            0.0
        };
        (theta(p), theta_slope(p) * dp)
    }

    /// Whether the lift is not integrable over the element (φ = 0 at the wall).
    pub fn blocked(&self) -> bool {
        self.q.is_infinite()
    }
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

/// ∫_e φ′ dz = φ_{e+1} − φ_e for every element e of `mesh`: one row per element, one column per node.
fn element_gradient(mesh: &Mesh) -> Dense {
    let mut m = Dense::zeros(mesh.n, mesh.nodes());
    for e in 0..mesh.n {
        m[(e, e)] = -1.0;
        m[(e, e + 1)] = 1.0;
    }
    m
}

/// The trace species' mesh (graded toward its closest approach to the wall), its cross tensor with
/// the cells, its own tensor (platelets), Brownian diffusivity and mean volume fraction.
fn trace_setup(
    input: &TheoryInput,
    channel: &Channel,
    mesh: &Mesh,
    t: &Trace,
) -> Result<TraceSetup, TheoryError> {
    let half = channel.half;
    let z0 = input.trace_min_center(t);
    let tmesh = Mesh::graded(
        z0,
        half,
        input.element_size,
        TRACE_WALL_REFINEMENT,
        TRACE_GRADING_RATIO,
    );
    let cp = input
        .tables
        .cp
        .as_ref()
        .ok_or_else(|| TheoryError::invalid("tables.cp", "required with a trace species"))?;
    let cp_table = Interpolator::new(cp, input.cutoff);
    let kernel = PairKernel {
        channel,
        table: &cp_table,
        step: input.integration_step,
    };
    let cross = CollisionTensor::assemble(&kernel, &tmesh, mesh, CELL_VOLUME, TestSpace::Elements);
    let volume = trace_volume(t, input.physics.a_um);
    let (own, d_brownian, mean_fraction) = match t {
        Trace::Platelet {
            volume_fraction,
            brownian,
            ..
        } => {
            let pp = input.tables.pp.as_ref().ok_or_else(|| {
                TheoryError::invalid("tables.pp", "required with a platelet trace species")
            })?;
            let pp_table = Interpolator::new(pp, input.cutoff);
            let kernel = PairKernel {
                channel,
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
    let gradient = element_gradient(&tmesh);
    Ok(TraceSetup {
        trace: t.clone(),
        mesh: tmesh,
        cross,
        own,
        gradient,
        d_brownian,
        mean_fraction,
    })
}

/// What [`PreparedTheory::new`] warns of: an integration step coarser than the elements, and a table
/// whose collision operator is anti-diffusive at some wavelength (`cc_planes` are the cell table's).
fn preparation_warnings(input: &TheoryInput, cc_planes: &[symbol::Plane]) -> Vec<String> {
    let mut warnings = Vec::new();
    if input.integration_step > input.element_size {
        // Measured on the synthetic tables at a/64 with the default step 0.05 a: the element
        // means of the flux carry the quadrature's noise, and a spurious near-wall peak appears.
        warnings.push(format!(
            "integration_step {} a is coarser than element_size {} a: the collision flux's \
             quadrature is coarser than the mesh and its noise reaches the profile; set \
             integration_step ≤ element_size (docs/benchmarks.md)",
            input.integration_step, input.element_size
        ));
    }
    let mut check = |name: &str, planes: &[symbol::Plane]| {
        if let Some(m) = symbol::worst(planes) {
            if m.value < symbol::SYMBOL_WARNING {
                warnings.push(format!(
                    "tables.{name}: the collision operator is anti-diffusive at wavelength {:.2} a \
                     (its symbol D(k)/D(0) = {:.4} at z = {:.2} a): Δ does not decay smoothly to \
                     zero at the cutoff R = {}, and the profile may carry spikes spaced about that \
                     far apart",
                    2.0 * PI / m.k,
                    m.value,
                    m.z,
                    input.cutoff
                ));
            }
        }
    };
    check("cc", cc_planes);
    if input.trace.is_some() {
        for (name, table) in [("cp", &input.tables.cp), ("pp", &input.tables.pp)] {
            if let Some(t) = table {
                let interp = Interpolator::new(t, input.cutoff);
                check(
                    name,
                    &symbol::planes(&interp, interp.z_axis(), input.integration_step),
                );
            }
        }
    }
    warnings
}

impl PreparedTheory {
    /// Validates the input and assembles the elements' lift integrals, the collision tensors and the
    /// tables' symbol check.
    /// Cost: dominated by the tensors, O(elements × (R/step)² × Δ/step) kernel samples each.
    pub fn new(input: &TheoryInput) -> Result<Self, TheoryError> {
        input.validate()?;
        let channel = Channel::new(input);
        let half = channel.half;
        let mesh = Mesh::new(0.0, half, input.element_size);
        let cc_table = Interpolator::new(&input.tables.cc, input.cutoff);
        let cc_planes = symbol::planes(&cc_table, cc_table.z_axis(), input.integration_step);
        let wall_singular = matches!(input.lift, LiftLaw::PowerLaw { alpha, .. } if alpha >= 1.0);
        let lift = (0..mesh.n)
            .map(|e| {
                let z_mid = mesh.node(e) + 0.5 * mesh.size(e);
                let c = symbol::moment_at(&cc_planes, z_mid) / CELL_VOLUME;
                LiftElement::new(&channel, &mesh, e, wall_singular, c)
            })
            .collect();
        let kernel = PairKernel {
            channel: &channel,
            table: &cc_table,
            step: input.integration_step,
        };
        let cc = CollisionTensor::assemble(&kernel, &mesh, &mesh, CELL_VOLUME, TestSpace::Elements);

        let trace = match &input.trace {
            None => None,
            Some(t) => Some(trace_setup(input, &channel, &mesh, t)?),
        };
        let warnings = preparation_warnings(input, &cc_planes);
        Ok(PreparedTheory {
            warnings,
            input: input.clone(),
            channel,
            mesh,
            lift,
            cc,
            cc_planes,
            trace,
        })
    }

    /// This theory with the cc table's entry `[iz][iy][idz]` of `role` set to `value`, re-assembling
    /// only what that entry reaches: the collision rows of the elements that read the table within
    /// one z-spacing of the entry's plane (at z or, for a pair across the centerline, at L_z − z),
    /// that plane's symbol moment and every element's `c` from it. The same numbers as preparing
    /// the changed input afresh (tested), at a fraction of the cost; for sensitivities.
    pub fn with_cc_entry(&self, role: Role, iz: usize, iy: usize, idz: usize, value: f64) -> Self {
        let mut input = self.input.clone();
        let values = match role {
            Role::NearCenter => &mut input.tables.cc.near_center,
            Role::NearWall => &mut input.tables.cc.near_wall,
        };
        values[iz][iy][idz] = value;
        let table = Interpolator::new(&input.tables.cc, input.cutoff);
        let zs = &input.tables.cc.z;
        // The heights whose lookups read plane iz: between its neighbours (beyond the ends held).
        let lo = if iz == 0 {
            f64::NEG_INFINITY
        } else {
            zs[iz - 1]
        };
        let hi = zs.get(iz + 1).copied().unwrap_or(f64::INFINITY);
        let lz = self.channel.lz;
        let mesh = &self.mesh;
        let touched = |e: usize| {
            let (a, b) = (mesh.node(e), mesh.node(e + 1));
            (a < hi && b > lo) || (lz - b < hi && lz - a > lo)
        };
        let kernel = PairKernel {
            channel: &self.channel,
            table: &table,
            step: input.integration_step,
        };
        let rows = CollisionTensor::assemble_elements(
            &kernel,
            mesh,
            mesh,
            CELL_VOLUME,
            TestSpace::Elements,
            touched,
        );
        let cc = self.cc.with_rows(&rows, touched);
        let mut cc_planes = self.cc_planes.clone();
        cc_planes[iz] = symbol::planes(&table, &[zs[iz]], input.integration_step)[0];
        let lift = self
            .lift
            .iter()
            .enumerate()
            .map(|(e, cell)| LiftElement {
                c: symbol::moment_at(&cc_planes, mesh.node(e) + 0.5 * mesh.size(e)) / CELL_VOLUME,
                ..*cell
            })
            .collect();
        PreparedTheory {
            input,
            channel: self.channel.clone(),
            mesh: self.mesh.clone(),
            lift,
            cc,
            cc_planes,
            trace: self.trace.clone(),
            warnings: self.warnings.clone(),
        }
    }

    /// This theory with the lift law `lift`: the elements' lift integrals again, the tables' pieces
    /// kept. For sensitivities.
    pub fn with_lift(&self, lift: LiftLaw) -> Self {
        let mut input = self.input.clone();
        input.lift = lift;
        let channel = Channel::new(&input);
        let wall_singular = matches!(input.lift, LiftLaw::PowerLaw { alpha, .. } if alpha >= 1.0);
        let lift = self
            .lift
            .iter()
            .enumerate()
            .map(|(e, cell)| LiftElement::new(&channel, &self.mesh, e, wall_singular, cell.c))
            .collect();
        PreparedTheory {
            input,
            channel,
            mesh: self.mesh.clone(),
            lift,
            cc: self.cc.clone(),
            cc_planes: self.cc_planes.clone(),
            trace: self.trace.clone(),
            warnings: self.warnings.clone(),
        }
    }

    /// Warnings about the input found while preparing it: a table whose collision operator is not
    /// diffusive at some wavelength ([`symbol`]).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// The first table whose collision operator is not diffusive, for the cause of a negative profile.
    fn collision_symbol_warning(&self) -> Option<String> {
        self.warnings
            .iter()
            .find(|w| w.starts_with("tables."))
            .cloned()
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

    /// The lift integrals of each RBC element.
    pub fn lift_elements(&self) -> &[LiftElement] {
        &self.lift
    }

    /// The element-mean flux J_e of the RBC balance (module documentation) for nodal values `phi`,
    /// one row per element, and optionally its Jacobian with respect to every nodal value. On a wall
    /// element whose lift is not integrable φ_0 must be 0, and its row is the collision part alone.
    pub fn rbc_flux_residual(
        &self,
        phi: &[f64],
        d_bar: f64,
        want_jacobian: bool,
    ) -> (Vec<f64>, Option<Dense>) {
        let (r, _, jac) = self.rbc_flux(phi, d_bar, want_jacobian);
        (r, jac)
    }

    /// [`Self::rbc_flux_residual`] and the magnitude of each row's terms (Σ of their absolute values).
    fn rbc_flux(
        &self,
        phi: &[f64],
        d_bar: f64,
        want_jacobian: bool,
    ) -> (Vec<f64>, Vec<f64>, Option<Dense>) {
        let n = self.mesh.n;
        let mut r = vec![0.0; n];
        let mut mag = vec![0.0; n];
        self.cc.apply_with_magnitude(phi, phi, &mut r, &mut mag);
        let mut jac = want_jacobian.then(|| {
            let mut j = Dense::zeros(n, n + 1);
            self.cc.add_self_jacobian(phi, &mut j);
            j
        });
        for (e, cell) in self.lift.iter().enumerate() {
            let he = self.mesh.size(e);
            r[e] /= he;
            mag[e] /= he;
            if let Some(j) = jac.as_mut() {
                for col in 0..=n {
                    j[(e, col)] /= he;
                }
            }
            if cell.blocked() {
                continue;
            }
            let f = cell.flux(d_bar, phi[e], phi[e + 1]);
            r[e] += f.value;
            mag[e] += f.magnitude;
            if let Some(j) = jac.as_mut() {
                j[(e, e)] += f.d_left;
                j[(e, e + 1)] += f.d_right;
            }
        }
        (r, mag, jac)
    }

    /// The mean over the wall element [0, h] of exp(−∫_z^h u_lift/(D̄γ̇) ds): the shape of the profile
    /// there relative to φ_1 where lift balances multibody diffusion (0 at D̄ = 0). Graded rule in z,
    /// 4-point Gauss for each inner integral.
    fn wall_shape_mean(&self, d_bar: f64) -> f64 {
        if d_bar == 0.0 {
            return 0.0;
        }
        let h = self.mesh.size(0);
        let rate = |z: f64| self.channel.lift(z) / (d_bar * self.channel.gamma(z));
        // Subintervals [h 2^−(k+1), h 2^−k] from the top; `above` is the integral from the top of
        // subinterval k to h. Below where exp(−above) underflows nothing is left to add.
        let mut above = 0.0;
        let mut total = 0.0;
        for k in 0..40 {
            let b = h * 0.5f64.powi(k);
            let a = 0.5 * b;
            for &(x, w) in gauss_unit(4) {
                let z = a + (b - a) * x;
                total += (b - a) * w * (-(above + gauss4(rate, z, b))).exp();
            }
            above += gauss4(rate, a, b);
            if above > 745.0 {
                break;
            }
        }
        total / h
    }

    /// Solves for the RBC profile at hematocrit `ht` with multibody diffusivity `d_bar`, from a uniform
    /// start. Where Newton fails from there, the solve is continued in D̄ instead: from
    /// max(1, 10 D̄), where the uniform start is nearly the solution, down to `d_bar`, each profile
    /// starting the next and the reduction factor relaxed whenever Newton fails (as
    /// [`Self::solve_trace`] does for the trace's diffusivity).
    ///
    /// # Errors
    /// An invalid `ht` or `d_bar`; a profile over packing or negative; where neither the uniform start
    /// nor the continuation reaches `d_bar`, [`TheoryError::Unreached`] naming the smallest D̄ the
    /// continuation solved and why it stopped there.
    pub fn solve_rbc(&self, ht: f64, d_bar: f64) -> Result<RbcSolution, TheoryError> {
        validate_ht(ht)?;
        if !(d_bar.is_finite() && d_bar >= 0.0) {
            return Err(TheoryError::invalid(
                "d_bar",
                format!("must be ≥ 0, got {d_bar}"),
            ));
        }
        let direct = match self.rbc_from(ht, d_bar, None) {
            Err(e @ (TheoryError::Diverged { .. } | TheoryError::Stalled { .. })) => e,
            done => return done,
        };
        self.rbc_continued(ht, d_bar, direct)
    }

    /// [`Self::solve_rbc`]'s continuation in D̄ after the uniform start failed with `direct`.
    fn rbc_continued(
        &self,
        ht: f64,
        target: f64,
        direct: TheoryError,
    ) -> Result<RbcSolution, TheoryError> {
        let solved = continued(
            target,
            |d, last: Option<&RbcSolution>| self.rbc_from(ht, d, last.map(|s| s.phi.as_slice())),
            |s| &s.history,
        );
        match solved {
            Ok((solution, history)) => Ok(RbcSolution {
                history,
                ..solution
            }),
            Err(stop) => Err(TheoryError::Unreached {
                d_bar: target,
                start: next_diffusivity(f64::INFINITY, 0.1, target),
                reached: stop.reached,
                tried: stop.tried,
                direct: Box::new(direct),
                stop: Box::new(stop.error),
            }),
        }
    }

    /// The RBC system at `ht` and `d_bar` (module documentation): the first unknown node `k0` (1
    /// where the lift is not integrable at the wall and φ_0 = 0) and the evaluation of the element
    /// fluxes and the mean-fraction row at the unknowns x = φ[k0..], with its Jacobian on request.
    pub(crate) fn rbc_system(
        &self,
        ht: f64,
        d_bar: f64,
    ) -> (usize, impl Fn(&[f64], bool) -> Evaluation + '_) {
        let nn = self.mesh.nodes();
        // With a lift that is not integrable at the wall, φ_0 = 0 and the wall element has no equation.
        let k0 = usize::from(self.lift[0].blocked());
        let n_unknown = nn - k0;
        let half = self.mesh.center;
        // The wall element's mass where φ_0 = 0: φ_1 times the lift–diffusion shape there.
        let wall_mass = if k0 == 1 {
            self.mesh.size(0) * self.wall_shape_mean(d_bar)
        } else {
            0.0
        };
        // The mean of the profile, (1/L) Σ_e ∫_e φ, and its gradient over the nodes.
        let mean_of = move |phi: &[f64], grad: Option<&mut Vec<f64>>| -> f64 {
            let mut total = wall_mass * phi[1];
            let mut g = vec![0.0; nn];
            g[1] = wall_mass;
            for (e, cell) in self.lift.iter().enumerate().skip(k0) {
                let (m, dl, dr) = cell.mass(d_bar, phi[e], phi[e + 1], self.mesh.size(e));
                total += m;
                g[e] += dl;
                g[e + 1] += dr;
            }
            if let Some(out) = grad {
                *out = g.iter().map(|v| v / half).collect();
            }
            total / half
        };
        let full = move |x: &[f64]| {
            let mut phi = vec![0.0; k0];
            phi.extend_from_slice(x);
            phi
        };
        let system = move |x: &[f64], want_jac: bool| {
            let phi = full(x);
            let (r_full, mag, j_full) = self.rbc_flux(&phi, d_bar, want_jac);
            let flux_scale = mag
                .iter()
                .copied()
                .fold(0.0, f64::max)
                .max(f64::MIN_POSITIVE);
            let mut residual = r_full[k0..].to_vec();
            let mut scale = vec![flux_scale; residual.len()];
            let mut grad = Vec::new();
            residual.push(mean_of(&phi, want_jac.then_some(&mut grad)) - ht);
            scale.push(ht);
            let jacobian = j_full.map(|jf| {
                let mut j = Dense::zeros(n_unknown, n_unknown);
                for row in 0..n_unknown - 1 {
                    for col in 0..n_unknown {
                        j[(row, col)] = jf[(row + k0, col + k0)];
                    }
                }
                for col in 0..n_unknown {
                    j[(n_unknown - 1, col)] = grad[col + k0];
                }
                j
            });
            Evaluation {
                residual,
                scale,
                jacobian,
            }
        };
        (k0, system)
    }

    /// Newton for the RBC profile at `ht` and `d_bar` from `start` (the profile at every node; the
    /// uniform profile of mean `ht` where `None`), then the packing and sign checks.
    fn rbc_from(
        &self,
        ht: f64,
        d_bar: f64,
        start: Option<&[f64]>,
    ) -> Result<RbcSolution, TheoryError> {
        let (k0, system) = self.rbc_system(ht, d_bar);
        let nn = self.mesh.nodes();
        let n_unknown = nn - k0;
        let half = self.mesh.center;
        let x0 = match start {
            Some(phi) => phi[k0..].to_vec(),
            None => {
                let weights = self.mesh.hat_integrals();
                vec![ht * half / weights[k0..].iter().sum::<f64>(); n_unknown]
            }
        };
        let out = newton::solve(x0, &self.input.newton, system)?;
        let mut phi = vec![0.0; k0];
        phi.extend_from_slice(&out.x);
        check_packing(&self.mesh, &phi)?;
        check_positive(&self.mesh, &phi, self.collision_symbol_warning())?;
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
        let drift = collisional_drift(&cross, &sizes);
        // Galerkin residual at cell-density scale s (the RBC profile times s): element integrals of the
        // flux, then the mean-fraction row; Newton runs in w = ln φ because the trace concentration
        // spans orders of magnitude between the cell-free layer and the cell-laden core and must stay
        // positive. The converged φ solves the same Galerkin system.
        let system_at = |diffusivity: f64| {
            let linear = upwinded_operator(&cross, &t.gradient, &drift, &sizes, diffusivity);
            let weights = &weights;
            let sizes = &sizes;
            move |w: &[f64], want_jac: bool| {
                let x: Vec<f64> = w.to_vec();
                let mut r_full = vec![0.0; nn - 1];
                let mut mag = vec![0.0; nn - 1];
                linear.mul_add(&x, &mut r_full);
                for (row, m) in mag.iter_mut().enumerate() {
                    *m = (0..nn).map(|col| (linear[(row, col)] * x[col]).abs()).sum();
                }
                if let Some(own) = &t.own {
                    own.apply_with_magnitude(&x, &x, &mut r_full, &mut mag);
                }
                let mut residual: Vec<f64> = r_full
                    .iter()
                    .zip(sizes)
                    .map(|(v, he)| v / (he * scale))
                    .collect();
                let flux_scale = mag
                    .iter()
                    .zip(sizes)
                    .map(|(v, he)| v / (he * scale))
                    .fold(0.0, f64::max)
                    .max(f64::MIN_POSITIVE);
                let mut row_scale = vec![flux_scale; nn - 1];
                let mass: f64 = x.iter().zip(weights).map(|(p, w)| p * w).sum();
                residual.push((mass - scale * half) / (scale * half));
                row_scale.push(1.0);
                let jacobian = want_jac.then(|| {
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
                Evaluation {
                    residual,
                    scale: row_scale,
                    jacobian,
                }
            }
        };
        // Continuation in the diffusivity, from a large one at which the uniform start is nearly the
        // solution down to the species' own (zero for platelets): each solution starts the next, and
        // the reduction factor is relaxed whenever Newton fails.
        let start = vec![scale * half / (half - t.mesh.z0); nn];
        let (out, history) = continued(
            t.d_brownian,
            |d, last: Option<&newton::NewtonResult>| {
                let w = last.map_or_else(|| start.clone(), |l| l.x.clone());
                newton::solve(w, &self.input.newton, system_at(d))
            },
            |out| &out.history,
        )
        .map_err(|stop| stop.error)?;
        let phi: Vec<f64> = out.x.clone();
        check_positive(&t.mesh, &phi, self.collision_symbol_warning())?;
        Ok(TraceSolution {
            z: t.mesh.positions(),
            phi,
            mean: scale,
            residual: out.residual,
            history,
        })
    }
}

/// The collisional drift velocity of a trace body on each element (sizes `sizes`): the flux of the
/// `cross` operator for a unit profile, per element length.
fn collisional_drift(cross: &Dense, sizes: &[f64]) -> Vec<f64> {
    let ones = vec![1.0; cross.cols()];
    let mut drift = vec![0.0; sizes.len()];
    cross.mul_add(&ones, &mut drift);
    for (v, h) in drift.iter_mut().zip(sizes) {
        *v /= h;
    }
    drift
}

/// The trace flux's linear operator at `diffusivity`: collisions less diffusion, with upwind
/// stabilization. Where the collisional drift v dominates diffusion over an element (cell Péclet
/// |v| h / 2D > 1) the centred scheme oscillates; the numerical diffusivity |v| h / 2 keeps the cell
/// Péclet number at most 1 and vanishes under refinement.
fn upwinded_operator(
    cross: &Dense,
    gradient: &Dense,
    drift: &[f64],
    sizes: &[f64],
    diffusivity: f64,
) -> Dense {
    let mut linear = cross.clone();
    linear.add_scaled(-diffusivity, gradient);
    for (e, &v) in drift.iter().enumerate() {
        let d_num = (0.5 * v.abs() * sizes[e] - diffusivity).max(0.0);
        if d_num > 0.0 {
            for col in 0..linear.cols() {
                linear[(e, col)] -= d_num * gradient[(e, col)];
            }
        }
    }
    linear
}

/// Where a continuation in a diffusivity gave up: the smallest diffusivity it solved (infinite where
/// not even the first), the one that failed, and why.
struct ContinuationStop {
    reached: f64,
    tried: f64,
    error: TheoryError,
}

/// A continuation in a diffusivity, from max(1, 10 `target`) down to `target`: `solve(d, last)`
/// solves at d starting from the last solution (`None` at the first), `steps` gives a solution's
/// Newton steps. The reduction factor, 0.1 at first, is squared after each success (to at least
/// 0.01) and square-rooted after each failure; the continuation gives up when the first stage fails
/// or the factor exceeds 0.98. Returns the solution at `target` with the Newton steps of every stage,
/// numbered in order.
fn continued<S>(
    target: f64,
    mut solve: impl FnMut(f64, Option<&S>) -> Result<S, TheoryError>,
    steps: impl Fn(&S) -> &[NewtonStep],
) -> Result<(S, Vec<NewtonStep>), ContinuationStop> {
    let mut last: Option<S> = None;
    let mut d_done = f64::INFINITY;
    let mut history: Vec<NewtonStep> = Vec::new();
    let mut factor = 0.1f64;
    loop {
        let d_try = next_diffusivity(d_done, factor, target);
        match solve(d_try, last.as_ref()) {
            Ok(solution) => {
                history.extend(steps(&solution).iter().copied());
                d_done = d_try;
                if d_done <= target {
                    for (k, step) in history.iter_mut().enumerate() {
                        step.iteration = k + 1;
                    }
                    return Ok((solution, history));
                }
                last = Some(solution);
                factor = (factor * factor).max(0.01);
            }
            Err(error) => {
                factor = factor.sqrt();
                if last.is_none() || factor > 0.98 {
                    return Err(ContinuationStop {
                        reached: d_done,
                        tried: d_try,
                        error,
                    });
                }
            }
        }
    }
}

/// The next diffusivity of the continuation toward `target`: from max(1, 10 target) at the start
/// (`d_done` infinite), then `d_done` times `factor`, and `target` itself once that falls below it
/// or below 1e-6.
fn next_diffusivity(d_done: f64, factor: f64, target: f64) -> f64 {
    let d_try = if d_done.is_infinite() {
        1.0f64.max(10.0 * target)
    } else {
        d_done * factor
    };
    if d_try < 1e-6 || d_try <= target {
        target
    } else {
        d_try
    }
}

/// A profile may dip slightly below zero where it drops to zero within one element (the collision
/// flux is not monotone there); a dip beyond 1 % of its maximum is refused, naming the likely cause:
/// the table's collision operator where its symbol check warned, an unresolved layer otherwise.
fn check_positive(mesh: &Mesh, phi: &[f64], symbol: Option<String>) -> Result<(), TheoryError> {
    let max = phi.iter().copied().fold(0.0, f64::max);
    let (k, &p) =
        phi.iter().enumerate().fold(
            (0, &f64::INFINITY),
            |best, c| if c.1 < best.1 { c } else { best },
        );
    if p < -1e-2 * max {
        let cause = match symbol {
            Some(w) => format!("the collision operator is not diffusive ({w})"),
            None => format!(
                "a layer thinner than the mesh resolves near z = {:.3} a: refine element_size",
                mesh.node(k)
            ),
        };
        return Err(TheoryError::NegativeConcentration {
            z: mesh.node(k),
            relative: p / max,
            cause,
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The theory input of the default-grid study at L_z = 12, Ca = 1, draft, numerics revision 3
    /// (data/studies/lz12-ca1-draft-default): tables whose D̄ = 0 problem Newton cannot solve from the
    /// uniform start at some hematocrits.
    fn default_study() -> PreparedTheory {
        let text = include_str!("../../tests/data/lz12-ca1-draft-default-numerics3.json");
        PreparedTheory::new(&TheoryInput::from_json(text).unwrap()).unwrap()
    }

    /// At Ht 13 %, D̄ = 0 Newton fails from the uniform start; the continuation in D̄ reaches a root
    /// (Newton started on it stays on it) with the hematocrit asked for.
    #[test]
    fn continuation_in_d_bar_solves_where_the_uniform_start_fails() {
        let p = default_study();
        let direct = p.rbc_from(0.13, 0.0, None).unwrap_err();
        assert!(matches!(direct, TheoryError::Diverged { .. }), "{direct}");
        let s = p.solve_rbc(0.13, 0.0).unwrap();
        assert_eq!(s.d_bar, 0.0);
        assert!(s.residual <= p.input.newton.tolerance, "{}", s.residual);
        assert!(s
            .phi
            .iter()
            .all(|v| v.is_finite() && *v <= defaults::MAX_PACKING));
        let again = p.rbc_from(0.13, 0.0, Some(&s.phi)).unwrap();
        let moved = again
            .phi
            .iter()
            .zip(&s.phi)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(moved <= 1e-8, "{moved}");
        // The iterations of every stage are counted, in order.
        assert!(s.history.len() > 1);
        assert!(s
            .history
            .iter()
            .enumerate()
            .all(|(k, h)| h.iteration == k + 1));
    }

    /// At Ht 20 %, D̄ = 0 the branch of profiles leaves packing before D̄ reaches zero: the error names
    /// the smallest D̄ solved, which does solve within packing, and the first one that did not, next
    /// to it.
    #[test]
    fn a_branch_that_leaves_packing_is_reported_with_where_it_ends() {
        let p = default_study();
        let e = p.solve_rbc(0.2, 0.0).unwrap_err();
        let TheoryError::Unreached {
            d_bar,
            reached,
            tried,
            ref stop,
            ..
        } = e
        else {
            panic!("expected Unreached, got {e}");
        };
        assert_eq!(d_bar, 0.0);
        assert!(matches!(**stop, TheoryError::ExceedsPacking { .. }), "{e}");
        assert!(
            reached.is_finite() && tried < reached && tried > 0.95 * reached,
            "{e}"
        );
        let edge = p.solve_rbc(0.2, reached).unwrap();
        let top = edge.phi.iter().copied().fold(0.0, f64::max);
        assert!(top <= defaults::MAX_PACKING && top > 0.5, "{top}");
        assert!(e.to_string().contains("continued in D̄"), "{e}");
    }
}

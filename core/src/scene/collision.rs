//! Two bodies passing each other in pressure-driven flow (seed §II.D, §III.B; docs/design.md
//! "Scenes"): the source of the theory's displacement tables Δ(z, δy, δz).
//!
//! The near-center body starts at (L_x/2, L_y/2, z0), the near-wall body at
//! (L_x/2 + δx, L_y/2 + δy, z0 − δz), in the lift scene's channel and background
//! ([`super::lift`]). The near-center body moves faster and catches up. Their separation along the
//! flow, s = x_c − x_w (unwrapped), starts at −δx; the run stops when the bodies have passed and
//! separated to s = [`DEFAULT_DX_END`] (or `dx_end`). Each RBC is also lifted by the wall, so its own lift trajectory from the same
//! start over the same time ([`LiftCache`]) is subtracted (seed §II.D):
//!
//! Δ_c = z_c(T) − z_lift(z0; T),  Δ_w = z_lift(z0 − δz; T) − z_w(T),
//!
//! each positive for a body pushed away from the other (the seed's Δz₁ and Δz₂). The table's z is the
//! body's final height.
//!
//! Continuing a pass ([`CollisionRun::settle_time`], cell pairs only): past δx_end the two cells
//! are followed each alone in the channel (the box holds no farther separation before the other's
//! next image is nearer, and what is left of the interaction there is small), sampled every
//! [`SAMPLE_INTERVAL`] in step with each other, and Δ is the time mean of the equal-time Δ from
//! δx_end on: after a pass both cells and their lone references lift in bursts out of phase with
//! each other, so the equal-time Δ fluctuates about a mean instead of settling. The run stops once
//! the mean over at least [`CollisionRun::settle_window`] has moved by at most the settling
//! tolerance since the mean over the first half of that time, or at the budget (docs/collision.md
//! "Continuing a pass" has the measurements).
//!
//! Which pairs this module runs: [`Pair::Cc`], two red blood cells, both with the symmetry axis along
//! the vorticity at release as in the lift scene, no rigid-body unknowns; [`Pair::Pp`], two rigid
//! platelets released flat (axis along the gradient, so each tumbles in the flow–gradient plane on
//! Jeffery's orbit), no membrane mechanics, whose lone references are lone platelets from the same
//! start ([`LiftCache::rigid_height_at`]): a platelet has no lift, but near the wall its height
//! oscillates along its orbit; [`Pair::Cp`] and [`Pair::Pc`], a platelet and a red blood cell (the
//! platelet near the center or near the wall), the cell's membrane and the platelet's mobility
//! problem coupled at every evaluation (`rigid::CellAndBody`), each body's own lone reference
//! subtracted; [`Pair::Cs`] and [`Pair::Sc`], the same with a rigid sphere of
//! [`CollisionRun::sphere_radius`] for the platelet. A pair with δy or δz beyond the theory's cutoff R is not simulated: Δ = 0 by
//! definition.
//!
//! Checks on every accepted step, besides the cells' own ([`super::cells`]): no vertex of one body
//! inside the other (winding number, [`TriMesh::winding_number`]); the smallest vertex–vertex
//! distance between the bodies is reported.

use std::sync::Arc;
use std::time::Instant;

use crate::bim::cell::{rest_shape, CellError, Shape};
use crate::bim::periodic::RigidError;
use crate::bim::wall::{WallCache, WallError, WallOperator};
use crate::geometry::mesh::TriMesh;
use crate::geometry::shapes::{platelet, sphere};
use crate::geometry::vec3::{norm, Vec3};
use crate::stokes::{PeriodicBox, StokesError};

pub use super::cells::Repulsion;
use super::cells::{CellsInChannel, StepControl, StepFailure, AREA_CHANGE_LIMIT};
use super::lift::{LiftError, LiftRun, Orientation, DEFAULT_LATERAL, SAMPLE_INTERVAL};
use super::lift_cache::tilted;
pub use super::lift_cache::{LiftCache, ReferenceError, RigidBody};
use super::rigid::{CellAndBody, PairFailure, RigidFailure, RigidInChannel};
use super::{Fidelity, Tier};

/// The starting separation along the flow δx, in a, unless told otherwise: four cell diameters (the
/// start's interaction is measured and reported, [`CollisionReport::start_interaction`]).
pub const DEFAULT_DX: f64 = 8.0;

/// The separation after passing at which a run stops unless told otherwise, in a: L_x/2 − 2, the
/// farthest the bodies get before the other's next image is nearer. The displacement relaxes slowly
/// after the pass (at δz = 2, Δ_c falls from 0.125 at s = 7.5 to 0.089 at s = 13.2; docs/collision.md).
pub const DEFAULT_DX_END: f64 = 14.0;

/// A run that has not passed after this many times the undisturbed passing time (δx + δx_end)/δu₀ stops
/// with [`PassOutcome::NotPassed`] (unless [`CollisionRun::time_limit`] says otherwise).
pub const PASSING_TIME_FACTOR: f64 = 4.0;

/// The largest roughness height accepted, in a: below the platelet's half-thickness (0.124 a), so
/// that a held gap stays small beside the bodies it separates.
pub const MAX_ROUGHNESS: f64 = 0.1;

/// The contact repulsion's strength ε unless told otherwise, in µγ̇c ([`Repulsion`]).
pub const DEFAULT_REPULSION_STRENGTH: f64 = 10.0;

/// The contact repulsion's range unless told otherwise, in shortest rest edges.
pub const DEFAULT_REPULSION_RANGE: f64 = 2.0;

/// A run whose separation falls this far (in a) below its largest value before the bodies have
/// passed stops: the pair recedes ([`PassOutcome::Receding`]).
pub const RECEDE: f64 = 2.0;

/// A pass is settled when each body's Δ changed over the second half of the separation
/// (`delta_change_late`) by at most the larger of this, in a, …
pub const SETTLE_ABSOLUTE: f64 = 0.01;

/// … and this fraction of its |Δ| ([`PassOutcome::Unsettled`] otherwise).
pub const SETTLE_RELATIVE: f64 = 0.1;

/// The shortest time a continued pass averages its Δ over unless told otherwise, in 1/γ̇c: two
/// periods of the bursts of a lone cell's lift near the center (docs/collision.md, "Continuing a
/// pass"), so that the mean holds whole bursts.
pub const DEFAULT_SETTLE_WINDOW: f64 = 40.0;

/// The longest continuation a pass may be given, in 1/γ̇c.
pub const MAX_SETTLE_TIME: f64 = 1000.0;

/// The lowest centroid a platelet may start at, in a: its radius (0.50 a) and 0.1 a, so that it
/// clears the wall when it tumbles edge-on.
pub const PLATELET_MIN_Z: f64 = 0.6;

/// The radius of a pair's sphere unless told otherwise, in a: a 1 µm sphere.
pub const DEFAULT_SPHERE_RADIUS: f64 = 0.5 / crate::theory::input::defaults::A_UM;

/// The smallest and largest sphere radius a collision takes, in a (0.846 to 5.64 µm diameter): the
/// range this scene has been run for. A smaller sphere is under a third of the draft wall spacing
/// (0.5 a) across and its flow near the wall has not been checked; a larger one is no longer a
/// trace body beside the cell. The seed (§IV.C) gives smaller spheres the displacements of larger
/// ones.
pub const SPHERE_RADIUS_RANGE: (f64, f64) = (0.15, 1.0);

/// The most release phases one table entry may average over: phase indices run from 0 to
/// `MAX_PHASES − 1`.
pub const MAX_PHASES: u32 = 64;

/// How far beyond δx the start separations of a pair without a platelet reach, in a: its phases are
/// start offsets δx + [`PHASE_DX_WINDOW`] p, p in [0, 1), so that the bodies meet at different times
/// after release. With δx = 8 this is the room the 32 a box leaves ([`CollisionRun::validate`]).
pub const PHASE_DX_WINDOW: f64 = 6.0;

/// The radical inverse of `k` in base `base` (Halton 1960): `k`'s digits mirrored about the point,
/// the `k`-th point of van der Corput's sequence in that base. The first N points of any base's
/// sequence fill [0, 1) evenly, and those of 2N contain those of N, so a mean over more phases
/// reuses every pass of the mean over fewer.
pub fn radical_inverse(mut k: u32, base: u32) -> f64 {
    let (mut value, mut scale) = (0.0, 1.0 / f64::from(base));
    while k > 0 {
        value += f64::from(k % base) * scale;
        k /= base;
        scale /= f64::from(base);
    }
    value
}

/// The tilt about the vorticity (y) at which a platelet released flat (axis along the gradient)
/// arrives a fraction `p` of the way along its half orbit: Jeffery's orbit for an oblate spheroid of
/// aspect ratio r in simple shear, tan θ = r tan(π p) with π p = γ̇ t r/(1 + r²), followed through
/// its branches (θ = π p at p = 0, 1/2, 1). The angle is uniform in time along the orbit, not in
/// θ: equal phases are equal times spent, the weighting of a body whose release time is unknown.
/// A flat platelet turns about +y (the axis from z toward x) in the lower half of the channel.
pub fn jeffery_tilt(p: f64) -> f64 {
    let [r, _, c] = crate::geometry::shapes::platelet_semi_axes();
    let aspect = c / r;
    let phi = std::f64::consts::PI * p;
    let theta = (aspect * phi.sin()).atan2(phi.cos());
    // atan2 lies in (−π, π]; the orbit angle grows with p.
    if theta < 0.0 {
        theta + 2.0 * std::f64::consts::PI
    } else {
        theta
    }
}

/// How a pass of a given phase is released ([`CollisionRun::release`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Release {
    /// The phase index (0: the release without a phase, both platelets flat at δx).
    pub phase: u32,
    /// Each body's orbit phase p in [0, 1) (platelets only; `None` for a cell or a sphere, whose
    /// release has no orbit phase: a cell's shape about its rolling axis is symmetric).
    pub orbit_phase: [Option<f64>; 2],
    /// Each body's tilt about the vorticity from its flat release ([`jeffery_tilt`]), in radians.
    pub tilt: [f64; 2],
    /// The start separation along the flow, in a.
    pub dx: f64,
}

/// Which bodies collide.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Pair {
    /// Two red blood cells.
    Cc,
    /// Two platelets (rigid, no membrane mechanics).
    Pp,
    /// A platelet near the center, a red blood cell nearer the wall (the seed's Fig. 8).
    Cp,
    /// A red blood cell near the center, a platelet nearer the wall.
    Pc,
    /// A rigid sphere near the center, a red blood cell nearer the wall.
    Cs,
    /// A red blood cell near the center, a rigid sphere nearer the wall.
    Sc,
}

/// What a body of a pair is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A red blood cell (membrane, lifted by the wall).
    Rbc,
    /// A rigid platelet.
    Platelet,
    /// A rigid sphere ([`CollisionRun::sphere_radius`]).
    Sphere,
}

impl Pair {
    /// The pair by name.
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "cc" => Some(Pair::Cc),
            "pp" => Some(Pair::Pp),
            "cp" => Some(Pair::Cp),
            "pc" => Some(Pair::Pc),
            "cs" => Some(Pair::Cs),
            "sc" => Some(Pair::Sc),
            _ => None,
        }
    }

    /// The names [`Pair::parse`] accepts.
    pub const NAMES: &'static str = "cc, pp, cp, pc, cs, sc";

    /// Whether both bodies are rigid.
    pub fn rigid(self) -> bool {
        matches!(self, Pair::Pp)
    }

    /// The near-center body and the near-wall body.
    pub fn kinds(self) -> [Kind; 2] {
        match self {
            Pair::Cc => [Kind::Rbc, Kind::Rbc],
            Pair::Pp => [Kind::Platelet, Kind::Platelet],
            Pair::Cp => [Kind::Platelet, Kind::Rbc],
            Pair::Pc => [Kind::Rbc, Kind::Platelet],
            Pair::Cs => [Kind::Sphere, Kind::Rbc],
            Pair::Sc => [Kind::Rbc, Kind::Sphere],
        }
    }
}

/// One collision run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CollisionRun {
    /// The bodies.
    pub pair: Pair,
    /// Channel height L_z, in a.
    pub lz: f64,
    /// Capillary number µγ̇c a/Es.
    pub ca: f64,
    /// The near-center body's starting height, in a.
    pub z0: f64,
    /// Lateral (vorticity) offset of the near-wall body, in a.
    pub dy: f64,
    /// How much lower the near-wall body starts, in a.
    pub dz: f64,
    /// Starting separation along the flow, in a.
    pub dx: f64,
    /// The separation after passing at which the run stops (default [`DEFAULT_DX_END`]).
    pub dx_end: Option<f64>,
    /// The numerical tier's name.
    pub fidelity: Fidelity,
    /// Its parameters.
    pub tier: Tier,
    /// Pairs with δy or δz beyond this are not simulated (the theory's R).
    pub cutoff: f64,
    /// The contact repulsion's strength ε in µγ̇c ([`Repulsion`]; 0: none); its range is
    /// `repulsion_range` shortest rest edges.
    pub repulsion_strength: f64,
    /// The contact repulsion's range, in shortest rest edges of the tier's mesh.
    pub repulsion_range: f64,
    /// The sphere's radius in a (pairs cs and sc; default [`DEFAULT_SPHERE_RADIUS`]).
    pub sphere_radius: f64,
    /// How each red blood cell's symmetry axis points at release (default along the vorticity, as
    /// in the lift scene); the lone lifts subtracted are released the same way.
    pub orientation: Orientation,
    /// The release phase's index ([`CollisionRun::release`]; 0, the default, is the release without
    /// a phase).
    pub phase: u32,
    /// How long a pair of cells may be followed past δx_end, each cell alone in the channel, their
    /// Δ then being the time mean from δx_end on: the run stops once the mean over at least
    /// `settle_window` has moved by at most the settling tolerance since half that time, or when
    /// the budget is spent (0, the default: the run stops at δx_end and Δ is the value there;
    /// docs/collision.md "Continuing a pass").
    pub settle_time: f64,
    /// The shortest averaging time of a continued pass, in 1/γ̇c (default
    /// [`DEFAULT_SETTLE_WINDOW`]).
    pub settle_window: f64,
    /// The time by which the bodies must have separated to δx_end, in 1/γ̇c; `None` (the default):
    /// [`PASSING_TIME_FACTOR`] times the undisturbed passing time (δx + δx_end)/δu₀.
    pub time_limit: Option<f64>,
    /// Rough contact between two rigid bodies (pair `pp`): the roughness height ε_r, in a, at which
    /// their surfaces are held apart by a normal contact force instead of the repulsion
    /// ([`super::contact`], docs/collision.md "Rough contact"); `None` (the default): smooth bodies
    /// and the repulsion.
    pub roughness: Option<f64>,
}

/// The contact of a rough pair over its run.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ContactSummary {
    /// The roughness height, in a.
    pub roughness: f64,
    /// Time with the contact held, in 1/γ̇c.
    pub time: f64,
    /// The largest contact force, in µγ̇c a² units.
    pub max_force: f64,
}

impl CollisionRun {
    /// A run at the tier's parameters with δx = [`DEFAULT_DX`] and the theory's default cutoff.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        pair: Pair,
        lz: f64,
        ca: f64,
        z0: f64,
        dy: f64,
        dz: f64,
        fidelity: Fidelity,
    ) -> Self {
        CollisionRun {
            pair,
            lz,
            ca,
            z0,
            dy,
            dz,
            dx: DEFAULT_DX,
            dx_end: None,
            fidelity,
            tier: fidelity.tier(),
            cutoff: crate::theory::input::defaults::CUTOFF,
            repulsion_strength: DEFAULT_REPULSION_STRENGTH,
            repulsion_range: DEFAULT_REPULSION_RANGE,
            sphere_radius: DEFAULT_SPHERE_RADIUS,
            orientation: Orientation::Vorticity,
            phase: 0,
            settle_time: 0.0,
            settle_window: DEFAULT_SETTLE_WINDOW,
            time_limit: None,
            roughness: None,
        }
    }

    /// The release of this run's phase k: the k-th point of a nested low-discrepancy sequence over
    /// the pair's phases. Two platelets: their orbit phases (p_c, p_w) are the radical inverses of k
    /// in bases 2 and 3 (Halton's sequence on the torus of the two orbits), each body tilted to
    /// [`jeffery_tilt`] of its phase. One platelet: its orbit phase the radical inverse in base 2.
    /// No platelet (cells and spheres, whose release has no orbit): the start separation
    /// δx + [`PHASE_DX_WINDOW`] × the radical inverse in base 2, so that the bodies meet at another
    /// time after release. Phase 0 is the release without a phase.
    pub fn release(&self) -> Release {
        let kinds = self.pair.kinds();
        let platelets = kinds.iter().filter(|k| **k == Kind::Platelet).count();
        let mut orbit_phase = [None; 2];
        let mut bases = [2u32, 3].into_iter();
        for (k, kind) in kinds.iter().enumerate() {
            if *kind == Kind::Platelet {
                let base = bases.next().unwrap_or(2);
                orbit_phase[k] = Some(radical_inverse(self.phase, base));
            }
        }
        let dx = if platelets == 0 {
            self.dx + PHASE_DX_WINDOW * radical_inverse(self.phase, 2)
        } else {
            self.dx
        };
        Release {
            phase: self.phase,
            orbit_phase,
            tilt: orbit_phase.map(|p| p.map_or(0.0, jeffery_tilt)),
            dx,
        }
    }
}

/// Why a collision run did not start or did not finish.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CollisionError {
    /// An input is out of range; nothing was run.
    #[error("collision: {field}: {reason}")]
    Input {
        /// The offending input.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// The wall could not be built.
    #[error("collision: {0}")]
    Wall(#[from] WallError),
    /// The particle-mesh sums could not be set up.
    #[error("collision: setup: {0}")]
    Setup(#[from] StokesError),
    /// A cell failed at a step (membrane, stability, mesh or flow).
    #[error("collision: {0}")]
    Cell(#[from] CellError),
    /// The rigid bodies' mobility problem failed at a step.
    #[error("collision: step {step} (t {time:.4}): rigid bodies: {source}")]
    Rigid {
        /// The step.
        step: usize,
        /// Time at its start.
        time: f64,
        /// The cause.
        source: RigidError,
    },
    /// A vertex reached the wall.
    #[error("collision: step {step} (t {time:.4}): wall penetration: {body} body, vertex {vertex} at z = {z:.4e}")]
    WallPenetration {
        /// The step that ended in the wall.
        step: usize,
        /// Time at its end.
        time: f64,
        /// "near-center" or "near-wall".
        body: &'static str,
        /// The vertex.
        vertex: usize,
        /// Its height.
        z: f64,
    },
    /// A cell's area left ±[`AREA_CHANGE_LIMIT`] of its rest area.
    #[error("collision: step {step} (t {time:.4}): {body} cell: area change {change:+.3e} beyond ±{limit:.1e}: the membrane does not hold its area here")]
    AreaChange {
        /// The step after which it was outside.
        step: usize,
        /// Time at its end.
        time: f64,
        /// "near-center" or "near-wall".
        body: &'static str,
        /// A/A₀ − 1.
        change: f64,
        /// The bound, [`AREA_CHANGE_LIMIT`].
        limit: f64,
    },
    /// A vertex of one body entered the other.
    #[error("collision: step {step} (t {time:.4}): overlap: vertex {vertex} of the {body} body lies inside the other")]
    Overlap {
        /// The step that ended in overlap.
        step: usize,
        /// Time at its end.
        time: f64,
        /// The body whose vertex entered the other.
        body: &'static str,
        /// The vertex.
        vertex: usize,
    },
    /// A reference lift run failed.
    #[error("collision: reference lift from z0 = {z0}: {source}")]
    Lift {
        /// Its start.
        z0: f64,
        /// The cause.
        source: LiftError,
    },
    /// A lone rigid body's reference run failed.
    #[error("collision: lone rigid body from z0 = {z0}: {source}")]
    Reference {
        /// Its start.
        z0: f64,
        /// The cause.
        source: ReferenceError,
    },
}

/// How a pass ended. Every outcome is a result: the table takes its Δ (zero where this says so).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum PassOutcome {
    /// δy or δz beyond the cutoff: nothing was run, Δ = 0.
    BeyondCutoff,
    /// Passed, separated to δx_end, and each Δ changed over the second half of the separation by
    /// at most max([`SETTLE_ABSOLUTE`], [`SETTLE_RELATIVE`] |Δ|).
    Settled,
    /// Passed and separated to δx_end, but a Δ was still changing by more than that: the entry
    /// carries its `delta_change_late` as its uncertainty.
    Unsettled,
    /// The bodies never meet: the near-wall body, lifted faster, rises above the near-center one
    /// before they pass, then moves faster, and the separation falls [`RECEDE`] below its largest
    /// value. Δ = 0 by rule: the pair does not collide, and the encounter the two bodies do have is
    /// another table entry (the roles swapped, the separation smaller), so counting it here would
    /// count it twice (docs/collision.md "Outcomes of a pass").
    Receding {
        /// When it was seen.
        time: f64,
        /// s then.
        separation: f64,
        /// The largest s before.
        largest: f64,
    },
    /// The bodies had not separated to δx_end by the time limit ([`PASSING_TIME_FACTOR`]): beside
    /// the centerline the flow barely moves one past the other, and both lift toward where it is
    /// flattest. Δ by rule: where they had crossed (s ≥ 0), each body's Δ at the stop by the
    /// protocol's definition, with its change since the crossing as `delta_change_late`; where they
    /// had not (s < 0), 0, as for a receding pair: no encounter has happened that the table could
    /// count (docs/collision.md "Outcomes of a pass").
    NotPassed {
        /// The time limit, reached.
        time: f64,
        /// s = x_c − x_w then.
        separation: f64,
        /// The separation that ends a run, δx_end.
        target: f64,
    },
}

/// The pair at one time.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CollisionSample {
    /// Time, in 1/γ̇c.
    pub t: f64,
    /// s = x_c − x_w, unwrapped.
    pub separation: f64,
    /// Near-center body's centroid height.
    pub z_near_center: f64,
    /// Near-wall body's centroid height.
    pub z_near_wall: f64,
    /// y_w − y_c.
    pub dy: f64,
    /// Smallest vertex–vertex distance between the bodies.
    pub gap: f64,
    /// Each body's extent along y, near-center then near-wall (as in
    /// [`LiftSample::extent_y`](super::lift::LiftSample::extent_y)).
    pub extent_y: [f64; 2],
    /// Each body's extent along z.
    pub extent_z: [f64; 2],
    /// Δ_c so far (each body's lone lift at this time subtracted, module documentation): filled in
    /// when the run has finished, `None` in the samples passed to a progress callback.
    pub delta_near_center: Option<f64>,
    /// Δ_w so far, likewise.
    pub delta_near_wall: Option<f64>,
}

/// What a collision run produced.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CollisionReport {
    /// The bodies.
    pub pair: Pair,
    /// False when δy or δz is beyond the cutoff: nothing was run and Δ = 0.
    pub simulated: bool,
    /// How the pass ended, and what its Δ means.
    pub outcome: PassOutcome,
    /// Δ_c (module documentation), in a: its value at δx_end, or for a continued pass
    /// ([`CollisionRun::settle_time`]) its time mean from δx_end on.
    pub delta_near_center: f64,
    /// Δ_w, in a.
    pub delta_near_wall: f64,
    /// The near-center body's final height.
    pub z_final_near_center: f64,
    /// The near-wall body's final height.
    pub z_final_near_wall: f64,
    /// The near-center body's own lift trajectory at the final time.
    pub z_lift_near_center: f64,
    /// The near-wall body's.
    pub z_lift_near_wall: f64,
    /// How much Δ_c and Δ_w still changed over the last half of the separation after passing (from
    /// s = δx_end/2 to δx_end); for a continued pass, how far the time mean moved from the mean
    /// over the first half of the continuation to the mean over all of it.
    pub delta_change_late: [f64; 2],
    /// |ū_z(pair) − ū_z(alone)| at release, the larger of the two bodies' (area-weighted mean vertex
    /// velocity), in a γ̇c: the interaction at the start.
    pub start_interaction: f64,
    /// The same bodies' lift velocity alone at release, the larger of the two, for comparison.
    pub start_lift: f64,
    /// Final time.
    pub t_final: f64,
    /// How long the cells were followed alone past δx_end ([`CollisionRun::settle_time`]; 0 when
    /// the run stopped there).
    pub continued: f64,
    /// Steps taken.
    pub steps: usize,
    /// The largest step.
    pub dt: f64,
    /// The smallest step taken.
    pub min_dt: f64,
    /// Steps rejected and retried.
    pub rejected_steps: usize,
    /// Wall-clock seconds of the pair.
    pub seconds: f64,
    /// Wall-clock seconds of the reference lift runs (0 when both came from the cache).
    pub lift_seconds: f64,
    /// Largest |A/A₀ − 1| of either cell over the run.
    pub area_drift: f64,
    /// Largest |V/V₀ − 1|.
    pub volume_drift: f64,
    /// Smallest vertex–vertex distance between the bodies over the run.
    pub min_gap: f64,
    /// Smallest vertex height over the run.
    pub min_wall_gap: f64,
    /// Largest error estimate over the shortest rest edge.
    pub max_step_estimate: f64,
    /// The tier.
    pub tier: Tier,
    /// Vertices per body.
    pub vertices: usize,
    /// Wall nodes.
    pub wall_nodes: usize,
    /// How the pass was released (its phase).
    pub release: Release,
    /// Rough contact, when the run had it ([`CollisionRun::roughness`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub contact: Option<ContactSummary>,
    /// The sampled trajectory.
    pub trajectory: Vec<CollisionSample>,
}

/// The undisturbed Poiseuille velocity z(L_z − z)/L_z.
fn poiseuille(z: f64, lz: f64) -> f64 {
    z * (lz - z) / lz
}

impl CollisionRun {
    fn bad(field: &'static str, reason: impl Into<String>) -> CollisionError {
        CollisionError::Input {
            field,
            reason: reason.into(),
        }
    }

    /// The contact repulsion for the rest mesh `rest`, if any.
    fn repulsion(&self, rest: &TriMesh) -> Option<Repulsion> {
        (self.repulsion_strength > 0.0).then(|| Repulsion {
            strength: self.repulsion_strength,
            range: self.repulsion_range * rest.quality().min_edge,
        })
    }

    /// Whether the pair lies beyond the cutoff (not simulated).
    pub fn beyond_cutoff(&self) -> bool {
        self.dy > self.cutoff || self.dz > self.cutoff
    }

    /// The reference lift run of one body, used to check its inputs (with the scene's rules).
    fn lift_of(&self, z0: f64) -> LiftRun {
        LiftRun {
            tier: self.tier,
            z_stop: Some(0.5 * self.lz),
            orientation: self.orientation,
            ..LiftRun::new(self.lz, self.ca, z0, self.fidelity)
        }
    }

    /// The finite numbers and the ranges of the repulsion, cutoff, continuation and sphere size.
    fn check_numbers(&self) -> Result<(), CollisionError> {
        let end = self.end();
        for (field, v) in [
            ("dy", self.dy),
            ("dz", self.dz),
            ("dx", self.dx),
            ("dx_end", end),
        ] {
            if !v.is_finite() {
                return Err(Self::bad(field, "must be a finite number"));
            }
        }
        if !(self.repulsion_strength.is_finite() && self.repulsion_strength >= 0.0) {
            return Err(Self::bad("repulsion_strength", "must be zero or positive"));
        }
        if !(self.repulsion_range.is_finite()
            && self.repulsion_range > 0.0
            && self.repulsion_range <= 4.0)
        {
            return Err(Self::bad("repulsion_range", "must lie in (0, 4] edges"));
        }
        if !(self.cutoff.is_finite() && self.cutoff > 0.0) {
            return Err(Self::bad("cutoff", "must be a positive number"));
        }
        if !(self.settle_time.is_finite() && (0.0..=MAX_SETTLE_TIME).contains(&self.settle_time)) {
            return Err(Self::bad(
                "settle_time",
                format!(
                    "{} must lie in [0, {MAX_SETTLE_TIME}] (1/γ̇c)",
                    self.settle_time
                ),
            ));
        }
        if self.settle_time > 0.0 && self.pair != Pair::Cc {
            return Err(Self::bad(
                "settle_time",
                "only a pair of cells is continued past δx_end (rigid pairs settle by δx_end)",
            ));
        }
        if !(self.settle_window.is_finite() && self.settle_window >= 1.0) {
            return Err(Self::bad(
                "settle_window",
                format!(
                    "{} must be a number of at least 1 (1/γ̇c)",
                    self.settle_window
                ),
            ));
        }
        if let Some(eps) = self.roughness {
            if self.pair != Pair::Pp {
                return Err(Self::bad(
                    "roughness",
                    "rough contact is modelled between two rigid bodies (pair pp) only",
                ));
            }
            let thinnest = crate::geometry::platelet_semi_axes()
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min);
            if !(eps.is_finite() && eps > 0.0 && eps <= MAX_ROUGHNESS) {
                return Err(Self::bad(
                    "roughness",
                    format!(
                        "{eps} must lie in (0, {MAX_ROUGHNESS}] a (the platelet's half-thickness is {thinnest:.3} a)"
                    ),
                ));
            }
        }
        if self.time_limit.is_some_and(|t| !(t.is_finite() && t > 0.0)) {
            return Err(Self::bad("time_limit", "must be a positive number (1/γ̇c)"));
        }
        if self.settle_time > 0.0 && self.settle_time < self.settle_window {
            return Err(Self::bad(
                "settle_time",
                format!(
                    "{} is shorter than the window the settling is judged over ({})",
                    self.settle_time, self.settle_window
                ),
            ));
        }
        let (r_min, r_max) = SPHERE_RADIUS_RANGE;
        if self.pair.kinds().contains(&Kind::Sphere)
            && !(self.sphere_radius.is_finite() && (r_min..=r_max).contains(&self.sphere_radius))
        {
            return Err(Self::bad(
                "sphere_radius",
                format!(
                    "{} must lie in [{r_min}, {r_max}] a ({:.3} to {:.3} µm in diameter)",
                    self.sphere_radius,
                    2.0 * r_min * crate::theory::input::defaults::A_UM,
                    2.0 * r_max * crate::theory::input::defaults::A_UM
                ),
            ));
        }
        Ok(())
    }

    /// The start offsets δy, δz, δx and δx_end, and the phase's start offset; the release they
    /// give.
    fn check_offsets(&self) -> Result<Release, CollisionError> {
        let [lx, ly] = DEFAULT_LATERAL;
        let end = self.end();
        if !(0.0..=0.5 * ly).contains(&self.dy) {
            return Err(Self::bad(
                "dy",
                format!("{} must lie in [0, L_y/2 = {}]", self.dy, 0.5 * ly),
            ));
        }
        if self.dz <= 0.0 {
            return Err(Self::bad(
                "dz",
                format!(
                    "{} must be positive (the near-wall body starts lower)",
                    self.dz
                ),
            ));
        }
        for (field, v) in [("dx_end", end), ("dx", self.dx)] {
            if !(4.0..=0.5 * lx - 2.0).contains(&v) {
                return Err(Self::bad(
                    field,
                    format!("{v} must lie in [4, L_x/2 − 2 = {}]", 0.5 * lx - 2.0),
                ));
            }
        }
        if self.phase >= MAX_PHASES {
            return Err(Self::bad(
                "phase",
                format!("{} must lie in [0, {}]", self.phase, MAX_PHASES - 1),
            ));
        }
        let release = self.release();
        if release.dx > 0.5 * lx - 2.0 {
            return Err(Self::bad(
                "phase",
                format!(
                    "phase {} starts the bodies at δx = {:.3}, beyond L_x/2 − 2 = {}: a pair without \
                     a platelet takes its phases as start offsets up to δx + {PHASE_DX_WINDOW}, so with \
                     phases δx must be at most {}",
                    self.phase,
                    release.dx,
                    0.5 * lx - 2.0,
                    0.5 * lx - 2.0 - PHASE_DX_WINDOW
                ),
            ));
        }
        Ok(release)
    }

    /// L_z and both bodies' start heights, by the lift scene's rules for a cell.
    fn check_heights(&self) -> Result<(), CollisionError> {
        let kinds = self.pair.kinds();
        let lz_ok = self.lz.is_finite() && (4.0..=100.0).contains(&self.lz);
        // With a cell, the lift scene's rules check L_z (below).
        if !kinds.contains(&Kind::Rbc) && !lz_ok {
            return Err(Self::bad("lz", "must be between 4 and 100"));
        }
        let field_of = |e: LiftError, body: &'static str| match e {
            LiftError::Input { field, reason } => {
                let field = match field {
                    "z0" if body == "near-wall" => "dz",
                    "z_stop" | "z0" => "z0",
                    f => f,
                };
                CollisionError::Input {
                    field,
                    reason: format!("{body} body: {reason}"),
                }
            }
            other => CollisionError::Lift {
                z0: self.z0,
                source: other,
            },
        };
        match kinds[0] {
            // The near-center body may start on the centerline; the lift run's rule is z0 < z_stop.
            Kind::Rbc => self
                .lift_of(self.z0.min(0.5 * self.lz - 1e-6))
                .validate()
                .map_err(|e| field_of(e, "near-center"))?,
            rigid => {
                let (min, why) = self.rigid_min_z(rigid);
                if !(self.z0.is_finite() && self.z0 >= min) {
                    return Err(Self::bad(
                        "z0",
                        format!("{} must be at least {min} ({why})", self.z0),
                    ));
                }
            }
        }
        if self.z0 > 0.5 * self.lz {
            return Err(Self::bad(
                "z0",
                format!(
                    "{} must lie at or below the centerline L_z/2 = {} (the flow is symmetric)",
                    self.z0,
                    0.5 * self.lz
                ),
            ));
        }
        match kinds[1] {
            Kind::Rbc => self
                .lift_of(self.z0 - self.dz)
                .validate()
                .map_err(|e| field_of(e, "near-wall"))?,
            rigid => {
                let (min, why) = self.rigid_min_z(rigid);
                if self.z0 - self.dz < min {
                    return Err(Self::bad(
                        "dz",
                        format!(
                            "near-wall body: z0 − dz = {} is below {min} ({why})",
                            self.z0 - self.dz
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The two bodies' rest meshes (near-center, near-wall), after every input is checked.
    fn validated_rests(&self) -> Result<[TriMesh; 2], CollisionError> {
        self.check_numbers()?;
        let release = self.check_offsets()?;
        self.check_heights()?;
        self.check_passing()?;
        let kinds = self.pair.kinds();
        let shape = |k: Kind| match k {
            Kind::Rbc => rest_shape(Shape::Rbc, self.tier.level)
                .and_then(|shape| self.orientation.turned(shape)),
            Kind::Platelet => platelet(self.tier.level),
            Kind::Sphere => sphere(self.tier.level, self.sphere_radius),
        };
        let near_center = shape(kinds[0])
            .and_then(|m| tilted(m, release.tilt[0]))
            .map_err(|e| Self::bad("level", e.to_string()))?;
        let near_wall = shape(kinds[1])
            .and_then(|m| tilted(m, release.tilt[1]))
            .map_err(|e| Self::bad("level", e.to_string()))?;
        Ok([near_center, near_wall])
    }

    /// The rigid body a kind is, released at `tilt`, for its lone reference run (`None` for a
    /// cell).
    fn rigid_body(&self, kind: Kind, tilt: f64) -> Option<RigidBody> {
        match kind {
            Kind::Rbc => None,
            Kind::Platelet => Some(RigidBody::Platelet { tilt }),
            Kind::Sphere => Some(RigidBody::Sphere {
                radius: self.sphere_radius,
            }),
        }
    }

    /// The lowest centroid a rigid body may start at, and why.
    fn rigid_min_z(&self, kind: Kind) -> (f64, &'static str) {
        match kind {
            Kind::Sphere => (self.sphere_radius + 0.1, "the sphere's radius and 0.1 a"),
            _ => (PLATELET_MIN_Z, "a platelet's radius and 0.1 a"),
        }
    }

    /// The bodies must pass: their undisturbed relative velocity δu₀ at least 1e-3 a γ̇c.
    fn check_passing(&self) -> Result<(), CollisionError> {
        if self.passing_velocity() < 1e-3 {
            return Err(Self::bad(
                "dz",
                format!(
                    "the bodies barely pass: undisturbed relative velocity {:.2e} a γ̇c",
                    self.passing_velocity()
                ),
            ));
        }
        Ok(())
    }

    fn end(&self) -> f64 {
        self.dx_end.unwrap_or(DEFAULT_DX_END)
    }

    /// δu₀ = u∞(z0) − u∞(z0 − δz).
    fn passing_velocity(&self) -> f64 {
        poiseuille(self.z0, self.lz) - poiseuille(self.z0 - self.dz, self.lz)
    }

    /// Checks the inputs without running anything.
    ///
    /// # Errors
    /// [`CollisionError::Input`] naming the first bad field.
    pub fn validate(&self) -> Result<(), CollisionError> {
        self.validated_rests().map(|_| ())
    }

    /// Runs the pair, taking the wall from `walls` and the bodies' own lift trajectories from
    /// `lifts` (each computed on first use).
    ///
    /// # Errors
    /// Bad input before anything runs; during the run, the step and cause of a failure.
    pub fn run(
        &self,
        walls: &WallCache,
        lifts: &LiftCache,
    ) -> Result<CollisionReport, CollisionError> {
        self.run_with_progress(walls, lifts, &|_| {})
    }

    /// [`CollisionRun::run`], calling `progress` with every trajectory sample as it is taken.
    ///
    /// # Errors
    /// As [`CollisionRun::run`].
    pub fn run_with_progress(
        &self,
        walls: &WallCache,
        lifts: &LiftCache,
        progress: &dyn Fn(&CollisionSample),
    ) -> Result<CollisionReport, CollisionError> {
        let rests = self.validated_rests()?;
        let tier = self.tier;
        if self.beyond_cutoff() {
            return Ok(self.not_simulated(&rests[0]));
        }
        let release = self.release();
        let lone = LoneReferences {
            run: self,
            walls,
            lifts,
            tilt: release.tilt,
            seconds: std::cell::Cell::new(0.0),
        };
        let t0 = Instant::now();
        let [lx, ly] = DEFAULT_LATERAL;
        let bx = PeriodicBox::new([lx, ly, self.lz])?;
        let wall = walls.get(bx, tier.wall_spacing, tier.tolerance.min(1e-6))?;
        let meshes = vec![
            rests[0].translated([0.5 * lx, 0.5 * ly, self.z0]),
            rests[1].translated([0.5 * lx + release.dx, 0.5 * ly + self.dy, self.z0 - self.dz]),
        ];
        let mut pass = Pass::new(&rests, meshes, bx);
        let mut cells = self.dynamics(&wall, &rests, &pass.meshes)?;
        let (start_interaction, start_lift) = cells.start_interaction(&pass.meshes)?;
        let (half_way, stopped) = self.follow_pass(&mut pass, &mut cells, release.dx, progress)?;
        let mut control = *cells.control();
        let separated = control.t;
        let window_change = if stopped.is_none() && self.settle_time > 0.0 {
            self.continue_alone(&mut pass, &wall, &rests, &lone, &mut control, progress)?
        } else {
            None
        };
        let seconds = t0.elapsed().as_secs_f64();
        let Pass {
            mut trajectory,
            area_drift,
            volume_drift,
            min_gap,
            min_wall_gap,
            ..
        } = pass;
        let last = *trajectory.last().unwrap_or(&trajectory[0]);
        let t = control.t;
        let (zc, zw) = (lone.height(0, t)?, lone.height(1, t)?);
        // Δ along the way, for the settling to be seen (the lone lifts reach 1.25 T: no recomputing).
        for s in &mut trajectory {
            let d = deltas(s, lone.height(0, s.t)?, lone.height(1, s.t)?);
            s.delta_near_center = Some(d[0]);
            s.delta_near_wall = Some(d[1]);
        }
        let (delta, delta_change_late, outcome) = match stopped {
            Some(outcome @ PassOutcome::NotPassed { separation, .. }) if separation >= 0.0 => {
                // Crossed but not separated: Δ at the stop, its change since the crossing.
                let delta = deltas(&last, zc, zw);
                let crossing = trajectory
                    .iter()
                    .find(|s| s.separation >= 0.0)
                    .map_or(delta, |s| {
                        [s.delta_near_center, s.delta_near_wall].map(|d| d.unwrap_or(0.0))
                    });
                (
                    delta,
                    [delta[0] - crossing[0], delta[1] - crossing[1]],
                    outcome,
                )
            }
            Some(outcome) => ([0.0; 2], [0.0; 2], outcome),
            None => {
                let (delta, late) = match (window_change, half_way) {
                    (Some(mean_and_late), _) => mean_and_late,
                    (None, Some(h)) if h.t < t => {
                        let delta = deltas(&last, zc, zw);
                        let before = deltas(&h, lone.height(0, h.t)?, lone.height(1, h.t)?);
                        (delta, [delta[0] - before[0], delta[1] - before[1]])
                    }
                    _ => (deltas(&last, zc, zw), [0.0; 2]),
                };
                (delta, late, settled(delta, late))
            }
        };
        Ok(CollisionReport {
            pair: self.pair,
            simulated: true,
            outcome,
            delta_near_center: delta[0],
            delta_near_wall: delta[1],
            z_final_near_center: last.z_near_center,
            z_final_near_wall: last.z_near_wall,
            z_lift_near_center: zc,
            z_lift_near_wall: zw,
            delta_change_late,
            start_interaction,
            start_lift,
            t_final: t,
            continued: t - separated,
            steps: control.steps,
            dt: control.dt_max,
            min_dt: control.min_dt,
            rejected_steps: control.rejected,
            seconds,
            lift_seconds: lone.seconds.get(),
            area_drift,
            volume_drift,
            min_gap,
            min_wall_gap,
            max_step_estimate: control.max_estimate,
            tier,
            vertices: rests[0].n_vertices(),
            wall_nodes: wall.nodes().len(),
            release,
            contact: match (&cells, self.roughness) {
                (Dynamics::Rigid(r), Some(roughness)) => Some(ContactSummary {
                    roughness,
                    time: r.contact_time,
                    max_force: r.max_contact_force,
                }),
                _ => None,
            },
            trajectory,
        })
    }

    /// The pair's dynamics: two cells, two rigid bodies, or a cell beside a rigid body, with the
    /// repulsion's range in edges of the coarser mesh (the cell's, when there is one).
    fn dynamics(
        &self,
        wall: &Arc<WallOperator>,
        rests: &[TriMesh; 2],
        meshes: &[TriMesh],
    ) -> Result<Dynamics, CollisionError> {
        let kinds = self.pair.kinds();
        let tier = self.tier;
        let coarse = if kinds[1] == Kind::Rbc { 1 } else { 0 };
        let repulsion = self.repulsion(&rests[coarse]);
        Ok(match kinds {
            [Kind::Rbc, Kind::Rbc] => Dynamics::Cells(CellsInChannel::new(
                wall.clone(),
                &tier,
                self.ca,
                &rests[0],
                2,
                0,
                repulsion,
            )?),
            [a, b] if a != Kind::Rbc && b != Kind::Rbc => Dynamics::Rigid(match self.roughness {
                // Rough bodies are held apart by their contact, not pushed by the repulsion.
                Some(eps) => {
                    RigidInChannel::new(wall.clone(), &tier, meshes, None)?.with_roughness(eps)
                }
                None => RigidInChannel::new(wall.clone(), &tier, meshes, repulsion)?,
            }),
            [a, _] => {
                let (ci, bi) = if a == Kind::Rbc { (0, 1) } else { (1, 0) };
                let cells = CellsInChannel::new(
                    wall.clone(),
                    &tier,
                    self.ca,
                    &rests[ci],
                    1,
                    rests[bi].n_vertices(),
                    None,
                )?;
                let body = RigidInChannel::new(
                    wall.clone(),
                    &tier,
                    std::slice::from_ref(&meshes[bi]),
                    None,
                )?;
                Dynamics::Mixed(Box::new(CellAndBody::new(cells, body, repulsion)), ci)
            }
        })
    }

    /// Steps the pair until the bodies are δx_end apart, sampling as it goes; returns the first
    /// sample at half that separation, and the outcome if the bodies turned back instead of passing
    /// (they had started `dx` apart) or had not passed by the time limit.
    ///
    /// # Errors
    /// A failed step, or bodies that overlap.
    fn follow_pass(
        &self,
        pass: &mut Pass,
        cells: &mut Dynamics,
        dx: f64,
        progress: &dyn Fn(&CollisionSample),
    ) -> Result<(Option<CollisionSample>, Option<PassOutcome>), CollisionError> {
        let end = self.end();
        let t_limit = self
            .time_limit
            .unwrap_or(PASSING_TIME_FACTOR * (dx + end) / self.passing_velocity());
        let mut next_sample = 0.0;
        let mut half_way: Option<CollisionSample> = None;
        let mut largest = f64::NEG_INFINITY;
        loop {
            let mut now = pass.sample(cells.control().t);
            let passed = now.separation >= end;
            let due = now.t >= next_sample;
            if due || passed {
                now.gap = pass.gap();
                pass.min_gap = pass.min_gap.min(now.gap);
                if due {
                    next_sample += SAMPLE_INTERVAL;
                    if now.t > 0.0 {
                        progress(&now);
                    }
                }
                pass.trajectory.push(now);
            }
            if now.separation >= 0.5 * end && half_way.is_none() {
                half_way = Some(now);
            }
            if passed {
                return Ok((half_way, None));
            }
            largest = largest.max(now.separation);
            if largest < 0.0 && now.separation < largest - RECEDE {
                if pass.trajectory.last().is_none_or(|s| s.t < now.t) {
                    now.gap = pass.gap();
                    pass.trajectory.push(now);
                }
                let receding = PassOutcome::Receding {
                    time: now.t,
                    separation: now.separation,
                    largest,
                };
                return Ok((half_way, Some(receding)));
            }
            if cells.control().t >= t_limit {
                if pass.trajectory.last().is_none_or(|s| s.t < now.t) {
                    now.gap = pass.gap();
                    pass.trajectory.push(now);
                }
                let not_passed = PassOutcome::NotPassed {
                    time: now.t,
                    separation: now.separation,
                    target: end,
                };
                return Ok((half_way, Some(not_passed)));
            }
            cells.advance(&mut pass.meshes)?;
            let t = cells.control().t;
            for (k, (a, b)) in [(0, 1), (1, 0)].into_iter().enumerate() {
                if let Some(vertex) = vertex_inside(&pass.meshes[a], &pass.meshes[b], &pass.bx) {
                    return Err(CollisionError::Overlap {
                        step: cells.control().steps - 1,
                        time: t,
                        body: body(k),
                        vertex,
                    });
                }
            }
            pass.moved(0);
            pass.moved(1);
        }
    }

    /// Follows each cell alone past δx_end ([`CollisionRun::settle_time`]), each in a channel of
    /// its own and both to the same quarter-unit samples, until the time mean of Δ settles or the
    /// budget is spent; adds the steps to `control` and returns the mean and its late change
    /// (`None` only if the budget ended before one window).
    ///
    /// # Errors
    /// A failed step or lone reference.
    fn continue_alone(
        &self,
        pass: &mut Pass,
        wall: &Arc<WallOperator>,
        rests: &[TriMesh; 2],
        lone: &LoneReferences,
        control: &mut StepControl,
        progress: &dyn Fn(&CollisionSample),
    ) -> Result<Option<MeanAndLate>, CollisionError> {
        let separated = control.t;
        // The lone lifts to the end of the budget at once (one run each, cached).
        lone.height(0, separated + self.settle_time)?;
        lone.height(1, separated + self.settle_time)?;
        let mut alone = Vec::with_capacity(2);
        for rest in rests {
            let mut one = CellsInChannel::new(wall.clone(), &self.tier, self.ca, rest, 1, 0, None)?;
            one.control.t = separated;
            alone.push(one);
        }
        let mut history: Vec<(f64, [f64; 2])> = Vec::new();
        let mut window_change = None;
        let mut target = separated;
        loop {
            let now = pass.sample(target);
            let d = deltas(&now, lone.height(0, target)?, lone.height(1, target)?);
            history.push((target, d));
            if target > separated {
                let mut kept = now;
                kept.gap = pass.gap();
                progress(&kept);
                pass.trajectory.push(kept);
            }
            if target - separated >= self.settle_window - 1e-9 {
                let (mean, late) = running_mean(&history);
                window_change = Some((mean, late));
                if settled(mean, late) == PassOutcome::Settled {
                    break;
                }
            }
            if target >= separated + self.settle_time - 1e-9 {
                break;
            }
            target += SAMPLE_INTERVAL;
            for (k, one) in alone.iter_mut().enumerate() {
                let mesh = std::slice::from_mut(&mut pass.meshes[k]);
                while target - one.control.t > 1e-9 {
                    let limit = target - one.control.t;
                    one.advance(mesh, Some(limit))
                        .map_err(|e| step_failed(e, k))?;
                }
                pass.moved(k);
            }
        }
        for one in &alone {
            let c = &one.control;
            control.steps += c.steps;
            control.rejected += c.rejected;
            control.min_dt = control.min_dt.min(c.min_dt);
            control.max_estimate = control.max_estimate.max(c.max_estimate);
            control.t = control.t.max(c.t);
        }
        Ok(window_change)
    }

    /// The report of a pair beyond the cutoff: Δ = 0, the bodies where they started.
    fn not_simulated(&self, rest: &TriMesh) -> CollisionReport {
        CollisionReport {
            pair: self.pair,
            simulated: false,
            outcome: PassOutcome::BeyondCutoff,
            delta_near_center: 0.0,
            delta_near_wall: 0.0,
            z_final_near_center: self.z0,
            z_final_near_wall: self.z0 - self.dz,
            z_lift_near_center: self.z0,
            z_lift_near_wall: self.z0 - self.dz,
            delta_change_late: [0.0; 2],
            start_interaction: 0.0,
            start_lift: 0.0,
            t_final: 0.0,
            continued: 0.0,
            steps: 0,
            dt: 0.0,
            min_dt: 0.0,
            rejected_steps: 0,
            seconds: 0.0,
            lift_seconds: 0.0,
            area_drift: 0.0,
            volume_drift: 0.0,
            min_gap: f64::INFINITY,
            min_wall_gap: self.z0 - self.dz,
            max_step_estimate: 0.0,
            tier: self.tier,
            vertices: rest.n_vertices(),
            wall_nodes: 0,
            release: self.release(),
            contact: None,
            trajectory: Vec::new(),
        }
    }
}

/// Both bodies' time mean of Δ (near-center, near-wall) and its late change.
type MeanAndLate = ([f64; 2], [f64; 2]);

/// Each body's lone reference at time t, computed on first use (to 1.25 t) and cached in the
/// [`LiftCache`], with the seconds spent computing them summed.
struct LoneReferences<'a> {
    run: &'a CollisionRun,
    walls: &'a WallCache,
    lifts: &'a LiftCache,
    /// Each body's release tilt.
    tilt: [f64; 2],
    seconds: std::cell::Cell<f64>,
}

impl LoneReferences<'_> {
    /// Body `k`'s lone height at time `t`.
    fn height(&self, k: usize, t: f64) -> Result<f64, CollisionError> {
        let run = self.run;
        let kind = run.pair.kinds()[k];
        let z0 = if k == 0 { run.z0 } else { run.z0 - run.dz };
        let (z, seconds) = if let Some(body) = run.rigid_body(kind, self.tilt[k]) {
            self.lifts
                .rigid_height_at(self.walls, run.lz, z0, run.tier, t, body)
                .map_err(|source| CollisionError::Reference { z0, source })?
        } else {
            self.lifts
                .height_at(self.walls, &run.lift_of(z0), t)
                .map_err(|source| CollisionError::Lift { z0, source })?
        };
        self.seconds.set(self.seconds.get() + seconds);
        Ok(z)
    }
}

/// The two bodies of a pass in the box, and what is measured along it.
struct Pass {
    meshes: Vec<TriMesh>,
    /// What the recentering took off each body's x: its unwrapped x is its x plus this.
    shifts: [f64; 2],
    /// Each body's rest area and volume.
    rest: [(f64, f64); 2],
    bx: PeriodicBox,
    trajectory: Vec<CollisionSample>,
    area_drift: f64,
    volume_drift: f64,
    min_gap: f64,
    min_wall_gap: f64,
}

impl Pass {
    fn new(rests: &[TriMesh; 2], meshes: Vec<TriMesh>, bx: PeriodicBox) -> Self {
        Pass {
            meshes,
            shifts: [0.0; 2],
            rest: [0, 1].map(|k| (rests[k].area(), rests[k].volume())),
            bx,
            trajectory: Vec::new(),
            area_drift: 0.0,
            volume_drift: 0.0,
            min_gap: f64::INFINITY,
            min_wall_gap: f64::INFINITY,
        }
    }

    /// The state at time `t`, without the gap between the bodies (all vertex pairs: only for the
    /// samples kept, [`Pass::gap`]).
    fn sample(&self, t: f64) -> CollisionSample {
        let meshes = &self.meshes;
        let (c, w) = (meshes[0].centroid(), meshes[1].centroid());
        CollisionSample {
            t,
            separation: (c[0] + self.shifts[0]) - (w[0] + self.shifts[1]),
            z_near_center: c[2],
            z_near_wall: w[2],
            dy: w[1] - c[1],
            gap: f64::INFINITY,
            extent_y: [0, 1].map(|k| meshes[k].extent(1)),
            extent_z: [0, 1].map(|k| meshes[k].extent(2)),
            delta_near_center: None,
            delta_near_wall: None,
        }
    }

    /// The gap between the bodies.
    fn gap(&self) -> f64 {
        body_gap(&self.meshes[0], &self.meshes[1], &self.bx)
    }

    /// After body `k` moved: recentred along x, and its area and volume drift and wall gap counted.
    fn moved(&mut self, k: usize) {
        let [lx, _, lz] = self.bx.lengths();
        let (area, volume, wall) = after_step(
            &mut self.meshes[k],
            &mut self.shifts[k],
            self.rest[k],
            lx,
            lz,
        );
        self.area_drift = self.area_drift.max(area);
        self.volume_drift = self.volume_drift.max(volume);
        self.min_wall_gap = self.min_wall_gap.min(wall);
    }
}

/// Each body's Δ at a sample from the lone heights `zc` (near-center) and `zw` (near-wall): how far
/// the near-center body rose and the near-wall body sank beyond its lone reference.
fn deltas(s: &CollisionSample, zc: f64, zw: f64) -> [f64; 2] {
    [s.z_near_center - zc, zw - s.z_near_wall]
}

/// After a step: the body moved back into the box along x when it left it (what it moved added to
/// `shift`, its unwrapped offset), and its |A/A₀ − 1|, |V/V₀ − 1| against `rest` (area, volume)
/// and its lowest vertex's distance to either wall.
fn after_step(
    m: &mut TriMesh,
    shift: &mut f64,
    rest: (f64, f64),
    lx: f64,
    lz: f64,
) -> (f64, f64, f64) {
    let c = m.centroid();
    if c[0] >= lx {
        let d = lx * (c[0] / lx).floor();
        *m = m.translated([-d, 0.0, 0.0]);
        *shift += d;
    }
    let wall = m
        .vertices()
        .iter()
        .map(|x| x[2].min(lz - x[2]))
        .fold(f64::INFINITY, f64::min);
    (
        (m.area() / rest.0 - 1.0).abs(),
        (m.volume() / rest.1 - 1.0).abs(),
        wall,
    )
}

/// The mean of each body's Δ over equally spaced samples from δx_end on, and how much it moved
/// from the mean over the first half of that time to the mean over all of it (its late change).
fn running_mean(samples: &[(f64, [f64; 2])]) -> ([f64; 2], [f64; 2]) {
    let mean = |part: &[(f64, [f64; 2])]| {
        let n = part.len().max(1) as f64;
        [0, 1].map(|k| part.iter().map(|(_, d)| d[k]).sum::<f64>() / n)
    };
    let all = mean(samples);
    let first = mean(&samples[..samples.len().div_ceil(2)]);
    (all, [all[0] - first[0], all[1] - first[1]])
}

/// The outcome of a pass that separated: settled when each |late change| is within
/// max([`SETTLE_ABSOLUTE`], [`SETTLE_RELATIVE`] |Δ|).
fn settled(delta: [f64; 2], late: [f64; 2]) -> PassOutcome {
    let within = |d: f64, l: f64| l.abs() <= SETTLE_ABSOLUTE.max(SETTLE_RELATIVE * d.abs());
    if within(delta[0], late[0]) && within(delta[1], late[1]) {
        PassOutcome::Settled
    } else {
        PassOutcome::Unsettled
    }
}

/// A failed step of cells in the channel as the pair's error: the cell's index plus `first` names
/// the body (a pair's cells are stepped together from 0; a cell followed alone is its own 0).
fn step_failed(e: StepFailure, first: usize) -> CollisionError {
    match e {
        StepFailure::Cell(e) => CollisionError::Cell(e),
        StepFailure::WallPenetration {
            step,
            time,
            cell,
            vertex,
            z,
        } => CollisionError::WallPenetration {
            step,
            time,
            body: body(cell + first),
            vertex,
            z,
        },
        StepFailure::AreaChange {
            step,
            time,
            cell,
            change,
        } => CollisionError::AreaChange {
            step,
            time,
            body: body(cell + first),
            change,
            limit: AREA_CHANGE_LIMIT,
        },
    }
}

/// The bodies' numerics: membranes or rigid bodies.
#[allow(clippy::large_enum_variant)] // one per run
enum Dynamics {
    Cells(CellsInChannel),
    Rigid(RigidInChannel),
    /// A cell and a rigid body, the cell at this index of the pair.
    Mixed(Box<CellAndBody>, usize),
}

/// The body's name in errors.
fn body(k: usize) -> &'static str {
    if k == 0 {
        "near-center"
    } else {
        "near-wall"
    }
}

impl Dynamics {
    fn control(&self) -> &StepControl {
        match self {
            Dynamics::Cells(c) => &c.control,
            Dynamics::Rigid(r) => &r.control,
            Dynamics::Mixed(m, _) => &m.cells.control,
        }
    }

    /// One accepted step of both bodies.
    fn advance(&mut self, meshes: &mut [TriMesh]) -> Result<(), CollisionError> {
        match self {
            Dynamics::Cells(c) => c
                .advance(meshes, None)
                .map(|_| ())
                .map_err(|e| step_failed(e, 0)),
            Dynamics::Rigid(r) => r.advance(meshes, None).map(|_| ()).map_err(|e| match e {
                RigidFailure::Solve { step, time, source } => {
                    CollisionError::Rigid { step, time, source }
                }
                RigidFailure::WallPenetration {
                    step,
                    time,
                    body: b,
                    vertex,
                    z,
                } => CollisionError::WallPenetration {
                    step,
                    time,
                    body: body(b),
                    vertex,
                    z,
                },
            }),
            Dynamics::Mixed(m, ci) => {
                let ci = *ci;
                let (first, second) = meshes.split_at_mut(1);
                let (cell, other) = if ci == 0 {
                    (&mut first[0], &mut second[0])
                } else {
                    (&mut second[0], &mut first[0])
                };
                m.advance(cell, other, 1 - ci).map_err(|e| match e {
                    PairFailure::Cell(StepFailure::Cell(e)) => CollisionError::Cell(e),
                    PairFailure::Cell(StepFailure::WallPenetration {
                        step,
                        time,
                        vertex,
                        z,
                        ..
                    }) => CollisionError::WallPenetration {
                        step,
                        time,
                        body: body(ci),
                        vertex,
                        z,
                    },
                    PairFailure::Cell(StepFailure::AreaChange {
                        step, time, change, ..
                    }) => CollisionError::AreaChange {
                        step,
                        time,
                        body: body(ci),
                        change,
                        limit: AREA_CHANGE_LIMIT,
                    },
                    PairFailure::Body(RigidFailure::Solve { step, time, source }) => {
                        CollisionError::Rigid { step, time, source }
                    }
                    PairFailure::Body(RigidFailure::WallPenetration {
                        step,
                        time,
                        body: b,
                        vertex,
                        z,
                    }) => CollisionError::WallPenetration {
                        step,
                        time,
                        body: body(b),
                        vertex,
                        z,
                    },
                })
            }
        }
    }

    /// The bodies' mean normal velocities at release together against each alone: the largest
    /// difference, and the largest velocity alone (for cells the area-weighted mean vertex
    /// velocity, for rigid bodies the centroid's).
    fn start_interaction(&self, meshes: &[TriMesh]) -> Result<(f64, f64), CollisionError> {
        let rigid_failed = |source| CollisionError::Rigid {
            step: 0,
            time: 0.0,
            source,
        };
        let uz = |ms: &[TriMesh]| -> Result<Vec<f64>, CollisionError> {
            match self {
                Dynamics::Cells(cells) => {
                    let u = cells.velocities(ms, 0, 0.0)?;
                    Ok(ms
                        .iter()
                        .zip(&u)
                        .map(|(m, u)| {
                            let areas = m.vertex_areas();
                            let total: f64 = areas.iter().sum();
                            areas.iter().zip(u).map(|(a, v)| a * v[2]).sum::<f64>() / total
                        })
                        .collect())
                }
                Dynamics::Rigid(r) => Ok(r
                    .velocities(ms)
                    .map_err(rigid_failed)?
                    .iter()
                    .map(|(u, _)| u[2])
                    .collect()),
                // Handled below, body by body.
                Dynamics::Mixed(..) => Err(rigid_failed(RigidError::Unsupported(
                    "the mean velocity of a mixed pair's meshes without their kinds",
                ))),
            }
        };
        if let Dynamics::Mixed(pair, ci) = self {
            let ci = *ci;
            let (cell, other) = (&meshes[ci], &meshes[1 - ci]);
            let (uc, ub) = pair.normal_velocities(cell, other).map_err(|e| match e {
                PairFailure::Cell(StepFailure::Cell(e)) => CollisionError::Cell(e),
                PairFailure::Body(RigidFailure::Solve { source, .. }) => rigid_failed(source),
                _ => rigid_failed(RigidError::Unsupported("start interaction")),
            })?;
            let alone_cell = {
                let u = pair.cells.velocities(std::slice::from_ref(cell), 0, 0.0)?;
                let areas = cell.vertex_areas();
                let total: f64 = areas.iter().sum();
                areas.iter().zip(&u[0]).map(|(a, v)| a * v[2]).sum::<f64>() / total
            };
            let alone_body = pair
                .body
                .velocities(std::slice::from_ref(other))
                .map_err(rigid_failed)?[0]
                .0[2];
            return Ok((
                (uc - alone_cell).abs().max((ub - alone_body).abs()),
                alone_cell.abs().max(alone_body.abs()),
            ));
        }
        let together = uz(meshes)?;
        let (mut interaction, mut lift) = (0.0f64, 0.0f64);
        for (k, m) in meshes.iter().enumerate() {
            let alone = uz(std::slice::from_ref(m))?[0];
            interaction = interaction.max((together[k] - alone).abs());
            lift = lift.max(alone.abs());
        }
        Ok((interaction, lift))
    }
}

/// `d` with its x and y components wrapped to the nearest image (the channel is periodic in x and y
/// only).
fn lateral_image(bx: &PeriodicBox, d: Vec3) -> Vec3 {
    let l = bx.lengths();
    [
        d[0] - l[0] * (d[0] / l[0]).round(),
        d[1] - l[1] * (d[1] / l[1]).round(),
        d[2],
    ]
}

/// The largest distance of a vertex from the centroid.
fn radius(m: &TriMesh) -> f64 {
    let c = m.centroid();
    m.vertices()
        .iter()
        .map(|x| norm([x[0] - c[0], x[1] - c[1], x[2] - c[2]]))
        .fold(0.0, f64::max)
}

/// The smallest vertex–vertex distance between two bodies, at their nearest images.
fn body_gap(a: &TriMesh, b: &TriMesh, bx: &PeriodicBox) -> f64 {
    let mut gap = f64::INFINITY;
    for p in a.vertices() {
        for q in b.vertices() {
            let d = lateral_image(bx, [q[0] - p[0], q[1] - p[1], q[2] - p[2]]);
            gap = gap.min(norm(d));
        }
    }
    gap
}

/// A vertex of `a` inside `b` (its nearest image), if any.
fn vertex_inside(a: &TriMesh, b: &TriMesh, bx: &PeriodicBox) -> Option<usize> {
    let cb = b.centroid();
    let reach = radius(b);
    a.vertices().iter().position(|x| {
        let d = lateral_image(bx, [x[0] - cb[0], x[1] - cb[1], x[2] - cb[2]]);
        norm(d) < reach && b.winding_number([cb[0] + d[0], cb[1] + d[1], cb[2] + d[2]]) > 0.5
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Inputs are checked before anything runs, naming the field; a pair beyond the cutoff is not
    /// simulated.
    /// Settled: both late changes within max(0.01 a, 10 % of |Δ|).
    #[test]
    fn a_pass_is_settled_when_both_late_changes_are_small() {
        assert_eq!(settled([0.3, 0.1], [0.02, -0.009]), PassOutcome::Settled);
        assert_eq!(settled([0.3, 0.1], [0.031, 0.0]), PassOutcome::Unsettled);
        assert_eq!(settled([0.05, 0.02], [0.0, -0.011]), PassOutcome::Unsettled);
        assert_eq!(settled([-0.2, 0.0], [0.019, 0.0]), PassOutcome::Settled);
    }

    #[test]
    fn bad_input_names_the_field() {
        let walls = WallCache::new();
        let lifts = LiftCache::new();
        let run = |z0: f64, dy: f64, dz: f64| {
            CollisionRun::new(Pair::Cc, 12.0, 1.0, z0, dy, dz, Fidelity::Draft)
        };
        let cases = [
            (run(3.0, 0.0, 2.0), "dz"),
            (run(3.0, 0.0, -0.5), "dz"),
            (run(3.0, 5.0, 0.5), "dy"),
            (run(3.0, f64::NAN, 0.5), "dy"),
            (run(6.5, 0.0, 0.5), "z0"),
            (
                CollisionRun {
                    dx: 2.0,
                    ..run(3.0, 0.0, 0.5)
                },
                "dx",
            ),
            (
                CollisionRun {
                    ca: 0.0,
                    ..run(3.0, 0.0, 0.5)
                },
                "ca",
            ),
            (
                CollisionRun {
                    lz: 2.0,
                    ..run(3.0, 0.0, 0.5)
                },
                "lz",
            ),
            (
                CollisionRun {
                    settle_time: -1.0,
                    ..run(3.0, 0.0, 0.5)
                },
                "settle_time",
            ),
            (
                CollisionRun {
                    roughness: Some(0.02),
                    ..run(3.0, 0.0, 0.5)
                },
                "roughness",
            ),
            (
                CollisionRun {
                    roughness: Some(0.0),
                    ..CollisionRun::new(Pair::Pp, 12.0, 1.0, 3.0, 0.0, 0.5, Fidelity::Draft)
                },
                "roughness",
            ),
            (
                CollisionRun {
                    roughness: Some(0.2),
                    ..CollisionRun::new(Pair::Pp, 12.0, 1.0, 3.0, 0.0, 0.5, Fidelity::Draft)
                },
                "roughness",
            ),
            (
                CollisionRun {
                    settle_time: MAX_SETTLE_TIME + 1.0,
                    ..run(3.0, 0.0, 0.5)
                },
                "settle_time",
            ),
            (
                CollisionRun {
                    settle_time: 40.0,
                    pair: Pair::Pp,
                    ..run(3.0, 0.0, 0.5)
                },
                "settle_time",
            ),
            (
                CollisionRun {
                    settle_time: 10.0,
                    settle_window: 20.0,
                    ..run(3.0, 0.0, 0.5)
                },
                "settle_time",
            ),
            (
                CollisionRun {
                    settle_window: f64::NAN,
                    ..run(3.0, 0.0, 0.5)
                },
                "settle_window",
            ),
            (
                CollisionRun {
                    time_limit: Some(0.0),
                    ..run(3.0, 0.0, 0.5)
                },
                "time_limit",
            ),
            (
                CollisionRun {
                    time_limit: Some(f64::INFINITY),
                    ..run(3.0, 0.0, 0.5)
                },
                "time_limit",
            ),
        ];
        for (r, field) in cases {
            match r.run(&walls, &lifts) {
                Err(CollisionError::Input { field: f, .. }) => assert_eq!(f, field, "{r:?}"),
                other => panic!("{field}: {other:?}"),
            }
        }
        assert_eq!(walls.len(), 0, "no wall was built for bad input");
        let far = run(4.0, 0.0, 2.5);
        let far = CollisionRun { cutoff: 2.0, ..far };
        let report = far.run(&walls, &lifts).unwrap();
        assert!(!report.simulated && report.delta_near_center == 0.0 && report.steps == 0);
        assert_eq!(walls.len(), 0);
    }

    /// A continued pass's Δ is the mean of its samples and its late change the move from the
    /// mean over the first half of them: exact on a ramp (mean at the middle) and zero on a
    /// constant.
    #[test]
    fn a_continued_pass_averages_its_samples_and_compares_the_halves() {
        let ramp: Vec<(f64, [f64; 2])> = (0..5).map(|k| (k as f64, [k as f64, 0.25])).collect();
        assert_eq!(running_mean(&ramp), ([2.0, 0.25], [1.0, 0.0]));
        let even: Vec<(f64, [f64; 2])> = (0..4).map(|k| (k as f64, [k as f64, -1.0])).collect();
        assert_eq!(running_mean(&even), ([1.5, -1.0], [1.0, 0.0]));
    }

    /// The phases' sequence: radical inverses in bases 2 and 3 (Halton 1960), nested (the first N
    /// of 2N are the first N), filling [0, 1) evenly.
    #[test]
    fn the_phases_are_halton_points_and_the_first_n_of_2n_are_the_first_n() {
        let base2: Vec<f64> = (0..8).map(|k| radical_inverse(k, 2)).collect();
        assert_eq!(base2, [0.0, 0.5, 0.25, 0.75, 0.125, 0.625, 0.375, 0.875]);
        let base3: Vec<f64> = (0..5).map(|k| radical_inverse(k, 3)).collect();
        let want = [0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0 / 9.0, 4.0 / 9.0];
        assert!(base3.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-15));
        // Any N = 2^m points of base 2 are the N equally spaced points k/N.
        let mut sixteen: Vec<f64> = (0..16).map(|k| radical_inverse(k, 2) * 16.0).collect();
        sixteen.sort_by(f64::total_cmp);
        assert!(sixteen.iter().enumerate().all(|(k, v)| *v == k as f64));
    }

    /// The tilt of a phase is Jeffery's orbit with time as its parameter: θ(0) = 0, θ(1/2) = π/2,
    /// θ → π as p → 1, and dθ/dp = π (r² cos²θ + sin²θ)/r (Jeffery's equation
    /// θ̇ = γ̇ (r² cos²θ + sin²θ)/(1 + r²) with π p = γ̇ t r/(1 + r²)), by central differences.
    #[test]
    fn a_phases_tilt_follows_jeffery_orbit_in_time() {
        let r = 0.35 / 1.4;
        assert_eq!(jeffery_tilt(0.0), 0.0);
        assert!((jeffery_tilt(0.5) - 0.5 * std::f64::consts::PI).abs() < 1e-14);
        assert!((jeffery_tilt(1.0 - 1e-9) - std::f64::consts::PI).abs() < 1e-8);
        let h = 1e-6;
        for k in 1..40 {
            let p = f64::from(k) / 40.0;
            let theta = jeffery_tilt(p);
            let slope = (jeffery_tilt(p + h) - jeffery_tilt(p - h)) / (2.0 * h);
            let (s, c) = theta.sin_cos();
            let want = std::f64::consts::PI * (r * r * c * c + s * s) / r;
            assert!(
                (slope / want - 1.0).abs() < 1e-7,
                "p = {p}: {slope} against {want}"
            );
            assert!(jeffery_tilt(p) > jeffery_tilt(p - 1.0 / 40.0));
        }
    }

    /// A phase's release: two platelets tilted by their Halton orbit phases (bases 2 and 3) at the
    /// same δx; one platelet by base 2 with its cell unturned; a cell pair at δx + 6 p. Phase 0 is the
    /// release without one, bitwise. The platelet's top pole turns toward +x, the flow's way. Out of
    /// range, and a start offset beyond the box, are refused naming `phase`.
    #[test]
    fn each_phase_releases_its_own_orbit_phases_or_start_and_bad_phases_are_refused() {
        let pp = CollisionRun::new(Pair::Pp, 12.0, 1.0, 4.5, 0.0, 1.0, Fidelity::Draft);
        let at = |run: CollisionRun, phase| CollisionRun { phase, ..run };
        let flat = pp.validated_rests().unwrap();
        assert_eq!(at(pp, 0).validated_rests().unwrap(), flat);
        let r = at(pp, 5).release();
        assert_eq!(r.orbit_phase, [Some(0.625), Some(radical_inverse(5, 3))]);
        assert_eq!(r.tilt, [jeffery_tilt(0.625), jeffery_tilt(7.0 / 9.0)]);
        assert_eq!(r.dx, pp.dx);
        let turned = at(pp, 5).validated_rests().unwrap();
        for (k, theta) in r.tilt.into_iter().enumerate() {
            let top = (0..flat[k].n_vertices())
                .max_by(|&a, &b| flat[k].vertices()[a][2].total_cmp(&flat[k].vertices()[b][2]))
                .unwrap();
            let c = flat[k].vertices()[top][2];
            let moved = turned[k].vertices()[top];
            let want = [c * theta.sin(), flat[k].vertices()[top][1], c * theta.cos()];
            assert!(
                (0..3).all(|i| (moved[i] - want[i]).abs() < 1e-14),
                "{moved:?}"
            );
            assert!((turned[k].volume() / flat[k].volume() - 1.0).abs() < 1e-12);
        }
        let cp = CollisionRun::new(Pair::Cp, 12.0, 1.0, 4.5, 0.0, 2.0, Fidelity::Draft);
        let r = at(cp, 3).release();
        assert_eq!(r.orbit_phase, [Some(0.75), None]);
        assert_eq!(r.tilt, [jeffery_tilt(0.75), 0.0]);
        let cc = CollisionRun::new(Pair::Cc, 12.0, 1.0, 4.5, 0.0, 2.0, Fidelity::Draft);
        let r = at(cc, 3).release();
        assert_eq!(
            (r.orbit_phase, r.tilt, r.dx),
            ([None; 2], [0.0; 2], 8.0 + 6.0 * 0.75)
        );
        assert_eq!(at(cc, 0).release().dx, 8.0);
        for (run, field) in [
            (at(cc, MAX_PHASES), "phase"),
            (
                CollisionRun {
                    dx: 9.0,
                    ..at(cc, 7)
                },
                "phase",
            ),
        ] {
            match run.validate() {
                Err(CollisionError::Input { field: f, reason }) => {
                    assert_eq!(f, field, "{reason}")
                }
                other => panic!("{other:?}"),
            }
        }
        CollisionRun {
            dx: 9.0,
            ..at(cc, 3)
        }
        .validate()
        .unwrap();
        CollisionRun {
            dx: 14.0,
            ..at(pp, 7)
        }
        .validate()
        .unwrap();
    }

    /// Cells released flat reach 0.46 a below their centroids instead of 1.39 a, so the near-wall
    /// cell may start lower; both rest meshes are turned, their volumes unchanged.
    #[test]
    fn a_flat_release_turns_both_cells_and_lets_the_near_wall_one_start_lower() {
        let rolling = CollisionRun::new(Pair::Cc, 12.0, 1.0, 2.0, 0.0, 1.2, Fidelity::Draft);
        match rolling.validate() {
            Err(CollisionError::Input { field, .. }) => assert_eq!(field, "dz"),
            other => panic!("{other:?}"),
        }
        let flat = CollisionRun {
            orientation: Orientation::WallNormal,
            ..rolling
        };
        flat.validate().unwrap();
        let [c, w] = flat.validated_rests().unwrap();
        let [r, _] = CollisionRun { dz: 0.5, ..rolling }
            .validated_rests()
            .unwrap();
        for m in [&c, &w] {
            assert!((m.extent(2) - r.extent(1)).abs() < 1e-12, "thin in z");
            assert!((m.extent(1) - r.extent(2)).abs() < 1e-12, "wide in y");
            assert!((m.volume() / r.volume() - 1.0).abs() < 1e-12);
        }
    }
}

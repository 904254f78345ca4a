//! A plausible synthetic displacement model, for examples, tests and benchmarks of the theory solver
//! independently of the boundary-integral scenes. It is not a simulation result: it reproduces the
//! qualitative features the seed reports (§III.B) with magnitudes of the order of its Figs. 7–9:
//!
//! - Δ(z, δy, δz) = A · s(z) · exp(−(δz/1.2)²) · exp(−(δy/1.2)²), so Δ falls with δz and δy, is below
//!   0.01 beyond δz = 3 and still significant at δy = 2;
//! - s(z) = 0.9 + 0.1 / (1 + exp((z − 0.35 Lz)/(0.06 Lz))): large and flat near the wall, 10 % lower
//!   near the centerline where the cells' shear rate is low;
//! - the near-wall body moves less near the wall: its Δ is the near-center one times
//!   w(z) = 1 − exp(−max(z − z_c, 0)/0.8), zero at the body's closest approach z_c to the wall (0.4 for
//!   cells, the trace body's half-thickness or radius for cp and pp) and tending to 1 away from it,
//!   where the two bodies of a pair are alike;
//! - amplitudes A: cell–platelet 1.8 (the largest), cell–cell 1.5, platelet–platelet 1.3 (slightly
//!   below cell–cell).
//!
//! The lift law defaults to the seed's Table I fit at Ca = 1 for the given channel.

use super::input::{FlowKind, LiftLaw, NewtonOptions, Physics, Tables, TheoryInput, Trace};
use super::table::DeltaTable;

/// Closest approach of a cell's center to the wall in the synthetic cc table.
pub const CELL_CLOSEST: f64 = 0.4;
/// Amplitude of the synthetic cell–cell displacement.
pub const A_CC: f64 = 1.5;
/// Amplitude of the synthetic cell–platelet (trace) displacement.
pub const A_CP: f64 = 1.8;
/// Amplitude of the synthetic platelet–platelet displacement.
pub const A_PP: f64 = 1.3;

fn axis(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let n = ((hi - lo) / step).round() as usize;
    (0..=n)
        .map(|k| lo + (hi - lo) * k as f64 / n as f64)
        .collect()
}

/// The synthetic table of amplitude `amp` for channel height `lz`, on z ∈ [0, Lz/2 + 1] in steps
/// of 0.5 and δy, δz ∈ [0, 3] in steps of 0.25, for a displaced body whose center comes no closer to
/// the wall than `z_closest`.
pub fn table(amp: f64, lz: f64, z_closest: f64) -> DeltaTable {
    let s = |z: f64| 0.9 + 0.1 / (1.0 + ((z - 0.35 * lz) / (0.06 * lz)).exp());
    let w = |z: f64| 1.0 - (-(z - z_closest).max(0.0) / 0.8).exp();
    let round = |v: f64| (v * 1e6).round() / 1e6;
    DeltaTable::from_fn(
        axis(0.0, 0.5 * lz + 1.0, 0.5),
        axis(0.0, 3.0, 0.25),
        axis(0.0, 3.0, 0.25),
        |z, dy, dz| {
            let base = amp * s(z) * (-(dz / 1.2).powi(2)).exp() * (-(dy / 1.2).powi(2)).exp();
            (round(base), round(base * w(z)))
        },
    )
}

/// The seed's Table I lift fit at Ca = 1 for the nearer of its two channels.
pub fn seed_lift(lz: f64) -> LiftLaw {
    if (lz - 12.0).abs() <= (lz - 17.73).abs() {
        LiftLaw::PowerLaw {
            xi: 0.069,
            alpha: 1.3,
        }
    } else {
        LiftLaw::PowerLaw {
            xi: 0.039,
            alpha: 1.2,
        }
    }
}

/// A complete input with the synthetic tables, Ht = 0.2 and default numerics.
pub fn input(lz: f64, flow: FlowKind, trace: Option<Trace>) -> TheoryInput {
    let mut input = TheoryInput {
        lz,
        flow,
        lift: seed_lift(lz),
        tables: Tables {
            cc: table(A_CC, lz, CELL_CLOSEST),
            cp: None,
            pp: None,
        },
        velocity: None,
        kappa: None,
        d_bar: 0.0,
        ht: Some(0.2),
        element_size: super::input::defaults::ELEMENT_SIZE,
        integration_step: super::input::defaults::INTEGRATION_STEP,
        cutoff: super::input::defaults::CUTOFF,
        cell_half_extent: super::input::defaults::CELL_HALF_EXTENT,
        trace,
        physics: Physics::default(),
        newton: NewtonOptions::default(),
        uncertainty: None,
    };
    if let Some(t) = &input.trace {
        let zc = input.trace_min_center(t);
        input.tables.cp = Some(table(A_CP, lz, zc));
        if matches!(t, Trace::Platelet { .. }) {
            input.tables.pp = Some(table(A_PP, lz, zc));
        }
    }
    input
}

/// [`input`] at L_z = 12 in Poiseuille flow without a trace, on a coarse mesh (elements of a/8,
/// quadrature step 0.1 a): the fast input of tests that solve it many times.
pub fn coarse() -> TheoryInput {
    let mut input = input(12.0, FlowKind::Poiseuille, None);
    input.element_size = 0.125;
    input.integration_step = 0.1;
    input
}

/// The default platelet trace species.
pub fn platelet() -> Trace {
    Trace::Platelet {
        volume_fraction: super::input::defaults::PLATELET_VOLUME_FRACTION,
        diameter_um: super::input::defaults::PLATELET_DIAMETER_UM,
        thickness_um: super::input::defaults::PLATELET_THICKNESS_UM,
        brownian: true,
    }
}

/// The inputs shipped under `examples/`, by file name: both flow kinds and both trace kinds.
pub fn examples() -> Vec<(&'static str, TheoryInput)> {
    let mut platelets = input(17.73, FlowKind::Poiseuille, Some(platelet()));
    platelets.ht = Some(0.1);
    let mut spheres = input(
        17.73,
        FlowKind::Poiseuille,
        Some(Trace::Sphere { diameter_um: 1.0 }),
    );
    spheres.ht = Some(0.1);
    vec![
        (
            "theory-poiseuille.json",
            input(12.0, FlowKind::Poiseuille, None),
        ),
        ("theory-shear.json", input(12.0, FlowKind::Shear, None)),
        ("theory-platelets.json", platelets),
        ("theory-spheres.json", spheres),
    ]
}

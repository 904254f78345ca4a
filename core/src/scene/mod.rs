//! The simulations whose outputs are the theory's inputs (seed §II.D; docs/design.md "Scenes"): one
//! red blood cell lifting off the wall ([`lift`]), with the fidelity tiers that fix its numerical
//! parameters together ([`Fidelity`]).
//!
//! Each scene models only what it needs: the lift scene has one membrane, the wall and the
//! Poiseuille background, and no rigid-body unknowns; the cell–cell collision two membranes; the
//! platelet–platelet collision two rigid bodies and no membrane mechanics ([`collision`]).

mod cells;
pub mod collision;
pub mod contact;
pub mod lift;
pub mod lift_cache;
mod rigid;
pub mod sphere_pair;
pub mod table;

use crate::bim::cell::{BendingMethod, Integrator, DEFAULT_CFL, ROS2_MOBILITY};

/// A fidelity tier: mesh level, wall spacing, Ewald tolerance and time-step factor chosen together
/// (each tier's error against the next finer one is in docs/benchmarks.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Fidelity {
    /// Icosphere level 2 (162 vertices), wall spacing a/2, tolerance 1e-3, steps up to 0.1/γ̇c.
    Draft,
    /// Level 3 (642 vertices), wall spacing a/4, tolerance 1e-4, steps up to 0.05/γ̇c.
    Standard,
    /// Level 4 (2562 vertices), wall spacing a/8, tolerance 1e-5, steps up to 0.0125/γ̇c.
    Fine,
}

/// The numerical parameters of a tier.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Tier {
    /// Icosphere level of every membrane and rigid body.
    pub level: u32,
    /// Wall grid spacing, in a.
    pub wall_spacing: f64,
    /// Relative velocity tolerance of the particle-mesh Ewald sums.
    pub tolerance: f64,
    /// Factor on the membrane's bending stability estimate ([`crate::bim::cell::CellRun::dt`]).
    pub cfl: f64,
    /// The largest step of the ROS2 integrator ([`crate::bim::cell::ros2_step`]), in 1/γ̇c; the
    /// bending estimate may make it smaller.
    pub dt: f64,
    /// The bending force's discretization.
    pub bending: BendingMethod,
}

impl Tier {
    /// The integrator of the tier's membranes.
    pub fn integrator(&self) -> Integrator {
        Integrator::Ros2 {
            mobility: ROS2_MOBILITY,
            dt: self.dt,
        }
    }
}

impl Fidelity {
    /// The tier's parameters.
    pub fn tier(self) -> Tier {
        match self {
            Fidelity::Draft => Tier {
                level: 2,
                wall_spacing: 0.5,
                tolerance: 1e-3,
                cfl: DEFAULT_CFL,
                dt: 0.1,
                bending: BendingMethod::Cotangent,
            },
            Fidelity::Standard => Tier {
                level: 3,
                wall_spacing: 0.25,
                tolerance: 1e-4,
                cfl: DEFAULT_CFL,
                dt: 0.05,
                bending: BendingMethod::Cotangent,
            },
            Fidelity::Fine => Tier {
                level: 4,
                wall_spacing: 0.125,
                tolerance: 1e-5,
                cfl: DEFAULT_CFL,
                dt: 0.0125,
                bending: BendingMethod::Cotangent,
            },
        }
    }

    /// The tier by name.
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "draft" => Some(Fidelity::Draft),
            "standard" => Some(Fidelity::Standard),
            "fine" => Some(Fidelity::Fine),
            _ => None,
        }
    }
}

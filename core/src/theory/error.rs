//! The typed failures of the theory solver. No output of the solver is ever NaN: a run either returns a
//! finite profile or one of these.

use thiserror::Error;

/// Why a theory solve did not produce a profile.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TheoryError {
    /// An input field is missing, out of range or inconsistent. `field` is the dotted path of the field
    /// as it appears in the input file (`tables.cc.near_center[3][0][2]`, `ht`, `kappa`).
    #[error("{field}: {reason}")]
    InvalidInput {
        /// Dotted path of the offending field.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// Newton's method did not reach the tolerance: the last iteration and the residual it left.
    #[error("Newton iteration diverged at iteration {iteration} with residual {residual:.3e}")]
    Diverged {
        /// Newton iteration at which the solve was abandoned (1-based).
        iteration: usize,
        /// Max-norm of the residual at that iteration (may be infinite, never NaN).
        residual: f64,
    },
    /// The converged profile packs more than the maximum center-of-mass volume fraction (1) at `z`:
    /// the nonlocal shear correction is too weak to remove the centerline singularity (the seed's
    /// κ = ε² case, Fig. 11).
    #[error("volume fraction {phi:.3} at z = {z:.3} a exceeds the maximum packing of 1")]
    ExceedsPacking {
        /// Position in units of a.
        z: f64,
        /// Center-of-mass volume fraction there.
        phi: f64,
    },
    /// The converged profile dips below zero by more than 1 % of its maximum at `z`: the mesh does not
    /// resolve a thin layer of the profile (refine `element_size`).
    #[error("the profile is negative ({relative:.2e} of its maximum) at z = {z:.4} a: refine element_size")]
    NegativeConcentration {
        /// Position in units of a.
        z: f64,
        /// The value there relative to the profile's maximum.
        relative: f64,
    },
}

impl TheoryError {
    /// Shorthand for [`TheoryError::InvalidInput`].
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        TheoryError::InvalidInput {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

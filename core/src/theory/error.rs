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
    /// Newton's method did not reach the tolerance and could not lower the residual any further
    /// while it was still above round-off: the last iteration and the relative residual it left.
    #[error(
        "Newton iteration diverged at iteration {iteration} with relative residual {residual:.3e}"
    )]
    Diverged {
        /// Newton iteration at which the solve was abandoned (1-based).
        iteration: usize,
        /// Relative residual at that iteration (may be infinite, never NaN).
        residual: f64,
    },
    /// Newton's method reached the round-off floor of its residual, which is above the tolerance
    /// asked for: the tolerance is below what double precision resolves (raise `newton.tolerance`).
    #[error("Newton iteration stalled at round-off at iteration {iteration}: relative residual {residual:.3e} cannot reach the tolerance {tolerance:.1e} (raise newton.tolerance)")]
    Stalled {
        /// Newton iteration at which the solve stopped (1-based).
        iteration: usize,
        /// Relative residual it reached.
        residual: f64,
        /// The tolerance asked for.
        tolerance: f64,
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
    /// The converged profile dips below zero by more than 1 % of its maximum at `z`. `cause` names
    /// the likely reason: a Δ table whose collision operator is not diffusive at some wavelength (see
    /// [`crate::theory::symbol`]), or a layer thinner than the mesh resolves.
    #[error("the profile is negative ({relative:.2e} of its maximum) at z = {z:.4} a: {cause}")]
    NegativeConcentration {
        /// Position in units of a.
        z: f64,
        /// The value there relative to the profile's maximum.
        relative: f64,
        /// The likely cause and what to change.
        cause: String,
    },
    /// Newton found no profile at D̄ = `d_bar` from the uniform start (`direct`), and the
    /// continuation in D̄ from `start` down stopped before reaching it: it solved down to `reached`
    /// (infinite where not even `start` solved) and failed at `tried` with `stop` — a profile over
    /// packing there says that the branch of profiles leaves packing before D̄ falls to `d_bar`.
    #[error("no profile at D̄ = {d_bar}: from the uniform start, {direct}; continued in D̄ from {start}, the profiles solve down to D̄ = {reached:.4e} and not at D̄ = {tried:.4e}: {stop}")]
    Unreached {
        /// The D̄ asked for.
        d_bar: f64,
        /// Where the continuation started.
        start: f64,
        /// The smallest D̄ it solved (infinite where none).
        reached: f64,
        /// The D̄ at which it stopped.
        tried: f64,
        /// Why the uniform start failed.
        direct: Box<TheoryError>,
        /// Why the continuation stopped.
        stop: Box<TheoryError>,
    },
    /// `--fit-d-bar`: no multibody diffusivity in the searched range gives the target cell-free
    /// layer; `reason` says which end of the range misses it and by how much.
    #[error("fit_d_bar: no D̄ in [0, {d_max}] gives a cell-free layer of {target:.4} a: {reason}")]
    FitUnreachable {
        /// The target layer in a.
        target: f64,
        /// The largest D̄ searched.
        d_max: f64,
        /// What the range gives instead.
        reason: String,
    },
}

impl TheoryError {
    /// The failure's kind in a few words, for counting failures by cause.
    pub fn kind(&self) -> &'static str {
        match self {
            TheoryError::InvalidInput { .. } => "invalid input",
            TheoryError::Diverged { .. } => "Newton diverged",
            TheoryError::Stalled { .. } => "Newton stalled at round-off",
            TheoryError::ExceedsPacking { .. } => "exceeds packing",
            TheoryError::NegativeConcentration { .. } => "negative concentration",
            TheoryError::Unreached { .. } => "no profile at this D̄",
            TheoryError::FitUnreachable { .. } => "D̄ fit unreachable",
        }
    }

    /// Shorthand for [`TheoryError::InvalidInput`].
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        TheoryError::InvalidInput {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

//! The flux-balance ("Boltzmann") theory of Qi & Shaqfeh (2017), seed §II.B and §IV: from one RBC's lift
//! law and the pair-collision displacement tables Δ_CC, Δ_CP, Δ_PP it predicts the center-of-mass
//! concentration of RBCs across the channel, then of a dilute trace species (platelets or spheres) on
//! that fixed RBC profile.
//!
//! Owns: the input types and their validation ([`input`], [`table`]), the pointwise channel fields
//! ([`channel`]), the collisional flux and its Galerkin tensors ([`collision`]) and the check that a
//! table makes it diffusive ([`symbol`]), the P1 discretization and
//! Newton solve ([`mesh`], [`solver`], [`newton`]) and the summary quantities ([`summary`]) and their intervals under the inputs' stated
//! uncertainties ([`uncertainty`]) and derivatives with respect to every input ([`sensitivity`]),
//! and the hematocrit that gives a target quantity ([`design`]). It must not
//! touch the boundary-integral code: its inputs arrive as data.
//!
//! Where each equation lives: seed eq. (1)–(2) and (4)–(7) in [`solver`]; eq. (3a)–(3c) in
//! [`collision`]; eq. (12) in [`channel::Channel::lift`].

pub mod channel;
pub mod collision;
pub mod design;
pub mod error;
pub mod input;

pub mod mesh;
pub mod newton;
pub mod sensitivity;
pub mod solver;
pub mod stated;
pub mod summary;
pub mod symbol;
pub mod synthetic;
pub mod table;
pub mod uncertainty;

pub use error::TheoryError;
pub use input::{FlowKind, Kappa, LiftLaw, TheoryInput, Trace};
pub use solver::{PreparedTheory, RbcSolution, TraceSolution, CELL_VOLUME};
pub use summary::{Prediction, Summary};
pub use table::DeltaTable;

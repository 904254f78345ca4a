//! The typed failures of the periodic Stokes sums: a box, tolerance or point set from outside that the
//! sums cannot take.

use thiserror::Error;

/// Why a periodic sum could not be set up or evaluated.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum StokesError {
    /// A box side is not positive and finite.
    #[error("box side {axis} = {length}: must be positive and finite")]
    InvalidBox {
        /// 0, 1, 2 for x, y, z.
        axis: usize,
        /// The side length given.
        length: f64,
    },
    /// A requested tolerance is outside (0, 1).
    #[error("tolerance {tolerance:e} must lie in (1e-16, 1)")]
    InvalidTolerance {
        /// The tolerance given.
        tolerance: f64,
    },
    /// An Ewald parameter is not positive and finite.
    #[error("Ewald parameter {name} = {value}: must be positive and finite")]
    InvalidParameter {
        /// `xi`, `r_cut` or `k_max`.
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// A plane of points that does not tile the box's x-y period.
    #[error("plane grid: {0}")]
    Plane(String),
    /// A particle-mesh B-spline order outside the even orders 4..=16.
    #[error("B-spline order {order}: must be even and in 4..=16")]
    InvalidSplineOrder {
        /// The order given.
        order: usize,
    },
    /// A particle-mesh grid too coarse for its B-spline stencil (fewer than 2p points on an axis).
    #[error("grid axis {axis} has {size} points: at least {min} needed")]
    InvalidGrid {
        /// 0, 1, 2 for x, y, z.
        axis: usize,
        /// The points given.
        size: usize,
        /// The least accepted (twice the spline order).
        min: usize,
    },
    /// The parameters ask for more wave vectors or real-space images than the direct sum allows.
    #[error("{what}: {count} exceeds the direct-sum limit {limit}")]
    TooExpensive {
        /// `wave vectors`, `real-space images`, `grid points`, `cells` or `table intervals`.
        what: &'static str,
        /// How many the parameters need.
        count: usize,
        /// The limit.
        limit: usize,
    },
    /// A point has a NaN or infinite coordinate, or a force is not finite.
    #[error("{what} {index} is not finite")]
    NonFinite {
        /// `point`, `force` or `target`.
        what: &'static str,
        /// Its index.
        index: usize,
    },
    /// A target coincides with a source (or two sources coincide), modulo the box: the Stokeslet is
    /// singular there.
    #[error("target {target_index} coincides with source {source_index} (periodic image distance {distance:.3e})")]
    Coincident {
        /// Index of the target (for [`crate::stokes::DirectEwald::apply`], the second of the two points).
        target_index: usize,
        /// Index of the source.
        source_index: usize,
        /// Their distance (0 or rounding).
        distance: f64,
    },
}

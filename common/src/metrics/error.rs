//! What can go wrong when a metric is computed.

use crate::hand::HandError;

/// An error from a grasp metric: bad input, named by argument and entry, or a failure of the
/// numerical routine underneath.
#[derive(Debug, thiserror::Error)]
pub enum MetricError {
    /// A set that needs at least one sample has none.
    #[error("{what}: no samples")]
    Empty {
        /// Which argument.
        what: &'static str,
    },
    /// An input value is NaN or infinite, or a normal is zero.
    #[error("{what}: entry {index} is NaN, infinite or (a normal) zero")]
    Invalid {
        /// Which argument.
        what: &'static str,
        /// Index of the offending entry in it.
        index: usize,
    },
    /// Two arrays that go together disagree in length, or one sample of a set differs in
    /// size from the first.
    #[error("{what}: entry {index} has {got} values, expected {expected}")]
    Length {
        /// Which argument.
        what: &'static str,
        /// Index of the offending entry (0 for a whole array).
        index: usize,
        /// The length required (that of the first sample, or of the partner array).
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// The convex hull of a wrench set could not be built (a facet came out degenerate, which
    /// its tolerance rules out for finite input), or the SVD that tells a flat set did not
    /// converge. A flat set is simply Q1 = 0.
    #[error("convex hull of {points} wrenches: {message}")]
    Hull {
        /// How many wrenches were given.
        points: usize,
        /// What failed.
        message: String,
    },
    /// The SVD behind the chordal mean did not converge.
    #[error("chordal mean of {rotations} rotations: the SVD did not converge")]
    Svd {
        /// How many rotations were averaged.
        rotations: usize,
    },
    /// The hand refused the poses or points it was given.
    #[error(transparent)]
    Hand(#[from] HandError),
}

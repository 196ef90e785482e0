//! What can go wrong in an environment.

use unidex_common::sim::SimError;

/// An environment error. A world that goes non-finite mid-episode is not one of these: it is
/// rolled back, counted and ends the episode.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// The physics refused an object or a placement.
    #[error("object {object}: {source}")]
    Sim {
        /// The object's id.
        object: String,
        /// What the simulator said.
        source: SimError,
    },
    /// An object could not be prepared (mesh, decomposition, point cloud).
    #[error(transparent)]
    Object(#[from] unidex_common::objects::ObjectError),
    /// The hand model or its points.
    #[error(transparent)]
    Hand(#[from] unidex_common::hand::HandError),
    /// Nothing to put on the table.
    #[error("no objects: {0}")]
    NoObjects(String),
    /// The hand's points file names no fingertips, which the observation and reward need.
    #[error("the hand has no fingertips; give it a points file with `fingertips`")]
    NoFingertips,
    /// An action of the wrong length.
    #[error("action has {got} values; the hand has {expected} actuators")]
    ActionLength {
        /// Actuators.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// Environment parameters no episode can run with.
    #[error("environment parameters: {0}")]
    Params(String),
    /// `step` before the first `reset`.
    #[error("step called before reset")]
    NotReset,
}

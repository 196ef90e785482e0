//! What can go wrong when a hand is loaded or used.

use std::path::PathBuf;

/// An error from the hand model: loading a URDF or points file, or using the model.
///
/// Loading errors name the file, the URDF element and the problem, so a user can fix their
/// robot description without reading our code.
#[derive(Debug, thiserror::Error)]
pub enum HandError {
    /// The file could not be read or parsed as URDF XML.
    #[error("{path}: cannot read URDF: {reason}")]
    Unreadable {
        /// The URDF file (or `<embedded>`).
        path: PathBuf,
        /// What the reader said.
        reason: String,
    },
    /// A URDF element is inconsistent with the rest of the model.
    #[error("{path}: {element}: {problem}")]
    Invalid {
        /// The URDF file (or `<embedded>`).
        path: PathBuf,
        /// The element, e.g. `joint "FFJ3"` or `link "palm"`.
        element: String,
        /// What is wrong with it.
        problem: String,
    },
    /// The hand's points file is unreadable or refers to things the model lacks.
    #[error("{path}: hand points: {problem}")]
    Points {
        /// The points file (or `<embedded>`).
        path: PathBuf,
        /// What is wrong with it.
        problem: String,
    },
    /// A caller passed arrays whose sizes do not match the model.
    #[error("shape mismatch: {what}: expected {expected}, got {got}")]
    Shape {
        /// Which argument.
        what: &'static str,
        /// The size the model needs.
        expected: usize,
        /// The size given.
        got: usize,
    },
    /// A name that the model does not have.
    #[error("unknown {kind} {name:?}; the model has: {known}")]
    UnknownName {
        /// `joint`, `link`, `fingertip`, ...
        kind: &'static str,
        /// The name asked for.
        name: String,
        /// The names that exist, comma-separated.
        known: String,
    },
    /// The operation does not support a part of this model (e.g. a mesh link in the
    /// differentiable SDF).
    #[error("unsupported: {0}")]
    Unsupported(String),
    /// A tensor operation failed.
    #[error("tensor: {0}")]
    Tensor(#[from] candle_core::Error),
}

/// `Ok` when a caller's array has the length the model needs.
pub(crate) fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), HandError> {
    if expected == got { Ok(()) } else { Err(HandError::Shape { what, expected, got }) }
}

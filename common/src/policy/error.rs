//! What can go wrong with a policy: its inputs, its weights, its configuration.

/// An error from the policy networks or their configuration. Each variant names the thing that
/// was wrong, so a refused batch or weights message can be logged and counted without reading
/// our code.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// An argument or a stored tensor has the wrong size.
    #[error("shape mismatch: {what}: expected {expected}, got {got}")]
    Shape {
        /// Which argument or tensor.
        what: String,
        /// What the network needs.
        expected: String,
        /// What was given.
        got: String,
    },
    /// Safetensors bytes that do not decode or lack a tensor the network needs.
    #[error("safetensors {what}: {reason}")]
    Safetensors {
        /// Which file or tensor.
        what: String,
        /// What is wrong with it.
        reason: String,
    },
    /// Not a preset name.
    #[error("unknown preset {0:?} (expected paper, cpu or smoke)")]
    UnknownPreset(String),
    /// The math thread pool could not be built.
    #[error("cannot build the math thread pool: {0}")]
    ThreadPool(String),
}

impl PolicyError {
    /// A [`PolicyError::Shape`] from anything printable.
    pub fn shape(what: impl Into<String>, expected: impl ToString, got: impl ToString) -> Self {
        Self::Shape { what: what.into(), expected: expected.to_string(), got: got.to_string() }
    }
}

//! What can go wrong in the learner core.

/// An error from the learner core. Each variant names the thing that was wrong, so a refused
/// batch or checkpoint can be logged and counted without reading our code.
#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    /// A batch tensor holds NaN or ±Inf; the batch was refused before it reached the weights.
    #[error("batch tensor `{tensor}` has a non-finite value {value} at flat index {index}")]
    NonFinite {
        /// Which tensor, e.g. `advantages`.
        tensor: &'static str,
        /// The first offending element.
        index: usize,
        /// Its value.
        value: f32,
    },
    /// The gradient of a minibatch was not finite; the step was skipped, weights untouched.
    #[error("non-finite gradient (norm {norm}); the optimiser step was skipped")]
    NonFiniteGradient {
        /// The global gradient norm.
        norm: f32,
    },
    /// A wrong size, safetensors bytes that do not decode (the optimiser state's too), or a
    /// configuration the policy refuses.
    #[error(transparent)]
    Policy(#[from] unidex_common::policy::PolicyError),
}

impl LearnerError {
    /// A [`PolicyError::Shape`](unidex_common::policy::PolicyError::Shape), wrapped.
    pub(crate) fn shape(what: impl Into<String>, expected: impl ToString, got: impl ToString) -> Self {
        unidex_common::policy::PolicyError::shape(what, expected, got).into()
    }
}

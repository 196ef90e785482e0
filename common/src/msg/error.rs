//! [`MsgError`]: why a message was refused.

use thiserror::Error;

/// Why a message could not be read (or written). Each variant names what was wrong.
#[derive(Debug, Error)]
pub enum MsgError {
    /// The bytes do not decode: not a safetensors file (or its header is corrupt), or, for
    /// metrics, not JSON. The text says which and why.
    #[error("not a unidex message: {0}")]
    Undecodable(String),
    /// A well-formed message of another kind.
    #[error("expected a {expected} message, got schema {found:?}")]
    Foreign {
        /// The schema this reader wants.
        expected: &'static str,
        /// What the message says it is (empty if it says nothing).
        found: String,
    },
    /// The right kind of message, written by another schema version.
    #[error("{schema} message of schema version {found}, this build reads version {expected}")]
    Version {
        /// The message's schema.
        schema: &'static str,
        /// The version it was written with.
        found: String,
        /// The version this build reads.
        expected: u32,
    },
    /// A field or tensor the schema requires is absent or unreadable.
    #[error("{schema} message: field {field:?} is missing or malformed")]
    Field {
        /// The message's schema.
        schema: &'static str,
        /// The field.
        field: String,
    },
    /// A tensor has the wrong shape or element type.
    #[error("{schema} message: tensor {tensor:?} has {found}, expected {expected}")]
    Shape {
        /// The message's schema.
        schema: &'static str,
        /// The tensor.
        tensor: String,
        /// What it should be.
        expected: String,
        /// What it is.
        found: String,
    },
    /// A tensor holds NaN or infinity.
    #[error("{schema} message: tensor {tensor:?} holds a non-finite value at index {index}")]
    NonFinite {
        /// The message's schema.
        schema: &'static str,
        /// The tensor.
        tensor: String,
        /// The flat index of the first bad value.
        index: usize,
    },
    /// A run id that cannot be part of a key expression.
    #[error("run id {0:?} must be non-empty and use only letters, digits, '-', '_' and '.'")]
    RunId(String),
}

//! What can go wrong in grasp synthesis and in the proposal models.

use std::path::{Path, PathBuf};

use unidex_common::hand::HandError;
use unidex_common::metrics::MetricError;
use unidex_common::objects::ObjectError;
use unidex_common::policy::PolicyError;
use unidex_common::sim::SimError;

/// An error of grasp synthesis or of a proposal model, naming the hand, object, grasp, file or
/// parameter concerned.
#[derive(Debug, thiserror::Error)]
pub enum ProposerError {
    /// The hand model or its points refused an input.
    #[error("hand: {0}")]
    Hand(#[from] HandError),
    /// The object's mesh or point cloud cannot be used.
    #[error("object: {0}")]
    Object(#[from] ObjectError),
    /// The simulator refused the object or a grasp, or went non-finite.
    #[error("simulator: {0}")]
    Sim(#[from] SimError),
    /// A grasp metric (penetration, Q1) refused its inputs.
    #[error("metric: {0}")]
    Metric(#[from] MetricError),
    /// A tensor operation of a proposal model failed (a shape the model did not expect).
    #[error("tensor: {0}")]
    Tensor(#[from] candle_core::Error),
    /// A weights or optimiser file does not hold what the model needs.
    #[error("{0}")]
    Weights(#[from] PolicyError),
    /// A training step's gradient is NaN or infinite; the step was refused.
    #[error("the gradient is not finite (norm {norm}); the step was not taken")]
    NonFiniteGradient {
        /// Its norm.
        norm: f32,
    },
    /// A model's output is NaN or infinite.
    #[error("{what} are not finite: {problem}")]
    NonFiniteOutput {
        /// Which output.
        what: &'static str,
        /// What was found.
        problem: String,
    },
    /// A goal query that cannot be answered: what was wrong with it.
    #[error("goal query: {0}")]
    Query(String),
    /// The zenoh session refused a declaration.
    #[error("zenoh: {0}")]
    Transport(String),
    /// Reading or writing a file failed.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// A dataset file is not what [`crate::synth::dataset`] writes: `problem` says what is wrong.
    #[error("not a grasp dataset file: {problem}")]
    BadDataset {
        /// What is wrong with it (a missing or misshapen tensor, bad metadata).
        problem: String,
    },
    /// A dataset file written in another format version, which this build neither reads nor
    /// overwrites.
    #[error(
        "a grasp dataset file of format {found:?}; this build reads {expected:?} and leaves it alone: synthesise into another directory"
    )]
    OtherFormat {
        /// The file's `format` metadata.
        found: String,
        /// The format this build reads and writes.
        expected: &'static str,
    },
    /// A model's weights file of another format, which this build neither reads nor
    /// overwrites.
    #[error("weights of format {found:?}; this build reads {expected:?} and leaves them alone")]
    OtherWeights {
        /// The file's `format` metadata ("" if it has none).
        found: String,
        /// The format this build reads and writes.
        expected: &'static str,
    },
    /// An error about one file, named first.
    #[error("{}: {err}", path.display())]
    WithPath {
        /// The file or directory concerned.
        path: PathBuf,
        /// What went wrong with it.
        err: Box<ProposerError>,
    },
    /// An error about one object, named first.
    #[error("object {id}: {err}")]
    WithObject {
        /// The object's id.
        id: String,
        /// What went wrong with it.
        err: Box<ProposerError>,
    },
    /// The object has no surface points for the penetration energy.
    #[error("the object's point cloud is empty")]
    EmptyCloud,
    /// The hand has neither contact candidates nor fingertips.
    #[error("hand {hand:?} has no contact candidates or fingertips to draw contacts from")]
    NoContactCandidates {
        /// The hand's name.
        hand: String,
    },
    /// A contact index is not in the hand's contact pool.
    #[error("contact index {index} is out of range: the hand has {pool} contact points")]
    ContactIndex {
        /// The index given.
        index: usize,
        /// The pool's size.
        pool: usize,
    },
    /// A parameter is out of its range.
    #[error("{what}: {problem}")]
    InvalidParams {
        /// The parameter, e.g. `init.gap_min`.
        what: &'static str,
        /// What is wrong with its value.
        problem: String,
    },
    /// A grasp's starting energy or gradient is NaN or infinite, so it cannot be optimised.
    #[error("grasp {grasp}: the starting energy is not finite ({energy})")]
    NonFiniteStart {
        /// The grasp's id.
        grasp: u64,
        /// The energy found.
        energy: f64,
    },
}

impl ProposerError {
    /// Whether this is (about) a file of another format version, however wrapped.
    #[must_use]
    pub fn is_other_format(&self) -> bool {
        match self {
            Self::OtherFormat { .. } => true,
            Self::WithPath { err, .. } | Self::WithObject { err, .. } => err.is_other_format(),
            _ => false,
        }
    }

    /// This error as being about object `id`.
    #[must_use]
    pub fn with_object(self, id: &str) -> Self {
        Self::WithObject { id: id.to_owned(), err: Box::new(self) }
    }

    /// This error as being about the file or directory `path`.
    #[must_use]
    pub fn with_path(self, path: impl AsRef<Path>) -> Self {
        Self::WithPath { path: path.as_ref().to_path_buf(), err: Box::new(self) }
    }
}

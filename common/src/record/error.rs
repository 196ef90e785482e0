//! [`RecordError`]: what can go wrong with a recording, naming the file.

use std::path::PathBuf;

/// A recording that could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file could not be created, written or read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The MCAP layer refused (corrupt or truncated data, or a write that failed).
    #[error("{}: {what}: {source}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What was being done.
        what: String,
        /// The MCAP error.
        source: mcap::McapError,
    },
    /// The file ends before its footer: the recorder did not finish it (killed, disk full).
    #[error("{}: truncated: the file ends before its summary and footer (the recorder did not finish it; `mcap recover` can salvage complete chunks)", path.display())]
    Truncated {
        /// The file.
        path: PathBuf,
    },
    /// A valid MCAP file that is not a unidex recording.
    #[error("{}: not a unidex recording (no `unidex.recording` metadata)", path.display())]
    Foreign {
        /// The file.
        path: PathBuf,
    },
    /// A unidex recording of another layout version.
    #[error("{}: recorded with recording version {found}; this unidex reads version {expected}", path.display())]
    Version {
        /// The file.
        path: PathBuf,
        /// The file's version.
        found: String,
        /// Ours.
        expected: u32,
    },
    /// A message that does not decode as its channel says.
    #[error("{}: message {index} on {topic}: {reason}", path.display())]
    Message {
        /// The file.
        path: PathBuf,
        /// The channel's topic.
        topic: String,
        /// The message's position in the file's log-time order.
        index: usize,
        /// Why it does not decode.
        reason: String,
    },
}

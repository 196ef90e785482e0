//! Recordings: MCAP files of rollouts that Foxglove opens and that re-simulate exactly.
//!
//! | module | what |
//! |---|---|
//! | `topics.rs` | [`Topic`]: every channel of a recording, its encoding and schema |
//! | `messages.rs` | the unidex channels' messages: episode start and end, one step's state |
//! | `foxglove.rs` | the visual channels in Foxglove's schemas (`SceneUpdate`, `FrameTransforms`) |
//! | `writer.rs` | [`Recorder`]: an MCAP file being written (zstd chunks, index, summary) |
//! | `reader.rs` | [`Recording`]: a finished file, checked, its messages decoded |
//! | `error.rs` | [`RecordError`] |
//!
//! A recording's first metadata record, `unidex.recording`, names the schema version and how
//! the file was made ([`RecordingInfo`]); a file without it, or of another version, is refused.

mod error;
pub mod foxglove;
mod messages;
mod reader;
mod topics;
mod writer;

pub use error::RecordError;
pub(crate) use messages::as_pose;
pub use messages::{EnvSetup, EpisodeEnd, EpisodeStart, Pose, RecordingInfo, StepRecord};
pub use reader::{ChannelInfo, RecordedMessage, Recording};
pub use topics::Topic;
pub use writer::Recorder;

/// The version of the recording layout (channels, message fields, metadata) this build writes
/// and the only one it reads.
pub const RECORDING_VERSION: u32 = 1;

/// The name of the metadata record that identifies a unidex recording.
pub const INFO_METADATA: &str = "unidex.recording";

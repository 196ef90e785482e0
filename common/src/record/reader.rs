//! [`Recording`]: a finished recording, checked on opening — an MCAP file, complete (summary
//! and footer), a unidex recording, of this layout version — and its messages decoded.

use std::borrow::Cow;
use std::fs::File;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

use super::{INFO_METADATA, RECORDING_VERSION, RecordError, RecordingInfo, Topic};

/// An opened recording.
pub struct Recording {
    path: PathBuf,
    bytes: memmap2::Mmap,
    info: RecordingInfo,
}

/// One message of a recording.
#[derive(Clone, Debug)]
pub struct RecordedMessage<'a> {
    /// Its channel's topic name.
    pub topic: String,
    /// Its log time (ns).
    pub log_time: u64,
    /// Its bytes, in the channel's encoding.
    pub data: Cow<'a, [u8]>,
    /// Its position in the file's message order.
    pub index: usize,
}

/// A channel of a recording: topic, message encoding and schema (name, encoding, text).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Topic name.
    pub topic: String,
    /// Message encoding.
    pub message_encoding: String,
    /// Schema name, encoding and data, if the channel has one.
    pub schema: Option<(String, String, Vec<u8>)>,
}

impl Recording {
    /// Opens and checks `path`.
    pub fn open(path: &Path) -> Result<Self, RecordError> {
        let io = |source| RecordError::Io { path: path.to_owned(), source };
        let file = File::open(path).map_err(io)?;
        // SAFETY: the map is read-only; a recording is not modified while it is read (a file
        // changed underneath is the documented hazard of memory maps).
        let bytes = unsafe { memmap2::Mmap::map(&file) }.map_err(io)?;
        let mcap_err =
            |what: &str, source| RecordError::Mcap { path: path.to_owned(), what: what.into(), source };
        if !bytes.starts_with(mcap::MAGIC) {
            return Err(mcap_err("reading the header", mcap::McapError::BadMagic));
        }
        if bytes.len() < 2 * mcap::MAGIC.len() || !bytes.ends_with(mcap::MAGIC) {
            return Err(RecordError::Truncated { path: path.to_owned() });
        }
        let summary = mcap::Summary::read(&bytes)
            .map_err(|e| mcap_err("reading the summary", e))?
            .ok_or_else(|| RecordError::Truncated { path: path.to_owned() })?;
        let mut info = None;
        for index in summary.metadata_indexes.iter().filter(|m| m.name == INFO_METADATA) {
            let meta =
                mcap::read::metadata(&bytes, index).map_err(|e| mcap_err("reading the metadata", e))?;
            let version = meta.metadata.get("recording_version").cloned().unwrap_or_default();
            if version != RECORDING_VERSION.to_string() {
                return Err(RecordError::Version {
                    path: path.to_owned(),
                    found: version,
                    expected: RECORDING_VERSION,
                });
            }
            let text = meta.metadata.get("info").map_or("", String::as_str);
            info = Some(serde_json::from_str(text).map_err(|e| RecordError::Message {
                path: path.to_owned(),
                topic: INFO_METADATA.into(),
                index: 0,
                reason: e.to_string(),
            })?);
        }
        let info = info.ok_or_else(|| RecordError::Foreign { path: path.to_owned() })?;
        Ok(Self { path: path.to_owned(), bytes, info })
    }

    /// The file.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// What made it.
    #[must_use]
    pub fn info(&self) -> &RecordingInfo {
        &self.info
    }

    /// Every message, in file order.
    pub fn messages(
        &self,
    ) -> Result<impl Iterator<Item = Result<RecordedMessage<'_>, RecordError>>, RecordError> {
        let path = self.path.clone();
        let stream = mcap::MessageStream::new(&self.bytes).map_err(|source| RecordError::Mcap {
            path: path.clone(),
            what: "reading messages".into(),
            source,
        })?;
        Ok(stream.enumerate().map(move |(index, m)| {
            let m = m.map_err(|source| RecordError::Mcap {
                path: path.clone(),
                what: format!("reading message {index}"),
                source,
            })?;
            Ok(RecordedMessage { topic: m.channel.topic.clone(), log_time: m.log_time, data: m.data, index })
        }))
    }

    /// The messages of `topic` decoded as JSON into `T`.
    pub fn decode_all<T: DeserializeOwned>(&self, topic: Topic) -> Result<Vec<T>, RecordError> {
        let mut out = Vec::new();
        for m in self.messages()? {
            let m = m?;
            if m.topic == topic.name() {
                out.push(self.decode(&m)?);
            }
        }
        Ok(out)
    }

    /// One message decoded as JSON into `T`.
    pub fn decode<T: DeserializeOwned>(&self, m: &RecordedMessage<'_>) -> Result<T, RecordError> {
        serde_json::from_slice(&m.data).map_err(|e| RecordError::Message {
            path: self.path.clone(),
            topic: m.topic.clone(),
            index: m.index,
            reason: e.to_string(),
        })
    }

    /// The channels, in id order.
    pub fn channels(&self) -> Result<Vec<ChannelInfo>, RecordError> {
        let summary = mcap::Summary::read(&self.bytes)
            .map_err(|source| RecordError::Mcap {
                path: self.path.clone(),
                what: "reading the summary".into(),
                source,
            })?
            .ok_or_else(|| RecordError::Truncated { path: self.path.clone() })?;
        Ok(summary
            .channels
            .values()
            .map(|c| ChannelInfo {
                topic: c.topic.clone(),
                message_encoding: c.message_encoding.clone(),
                schema: c.schema.as_ref().map(|s| (s.name.clone(), s.encoding.clone(), s.data.to_vec())),
            })
            .collect())
    }
}

//! [`Recorder`]: an MCAP file being written — zstd-compressed chunks, message indexes and a
//! summary, so a reader (or Foxglove) can seek.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::{INFO_METADATA, RECORDING_VERSION, RecordError, RecordingInfo, Topic};

/// Uncompressed bytes per chunk: large enough to compress well, small enough that an
/// interrupted recording loses little.
const CHUNK_BYTES: u64 = 4 << 20;

/// A recording being written. Call [`Recorder::finish`] (or drop it) to write the summary and
/// footer; a file that was never finished is refused by readers as truncated.
pub struct Recorder {
    path: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    channels: HashMap<Topic, u16>,
    sequence: u32,
}

impl Recorder {
    /// Creates (or replaces) `path` and writes the `unidex.recording` metadata.
    pub fn create(path: &Path, info: &RecordingInfo) -> Result<Self, RecordError> {
        let file = File::create(path).map_err(|source| RecordError::Io { path: path.to_owned(), source })?;
        let mcap_err = |what: &str| mcap_error(path, what);
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(CHUNK_BYTES))
            .profile("unidex")
            .library(format!("unidex {}", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(mcap_err("starting the file"))?;
        let json = serde_json::to_string(info).expect("the recording info serialises");
        let metadata = BTreeMap::from([
            ("recording_version".to_owned(), RECORDING_VERSION.to_string()),
            ("info".to_owned(), json),
        ]);
        writer
            .write_metadata(&mcap::records::Metadata { name: INFO_METADATA.to_owned(), metadata })
            .map_err(mcap_err("writing the recording metadata"))?;
        Ok(Self { path: path.to_owned(), writer: Some(writer), channels: HashMap::new(), sequence: 0 })
    }

    /// The file being written.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes `message` as JSON on `topic` at `time_ns` (log and publish time).
    pub fn write_json<T: Serialize>(
        &mut self,
        topic: Topic,
        time_ns: u64,
        message: &T,
    ) -> Result<(), RecordError> {
        let bytes = serde_json::to_vec(message).expect("recorded messages serialise");
        self.write_bytes(topic, time_ns, &bytes)
    }

    /// Writes raw bytes (already in `topic`'s encoding) on `topic` at `time_ns`.
    pub fn write_bytes(&mut self, topic: Topic, time_ns: u64, data: &[u8]) -> Result<(), RecordError> {
        let channel_id = self.channel(topic)?;
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: time_ns,
            publish_time: time_ns,
        };
        let err = mcap_error(&self.path, &format!("writing to {}", topic.name()));
        self.writer_mut()?.write_to_known_channel(&header, data).map_err(err)
    }

    /// Finishes the file: the last chunk, the summary (schemas, channels, statistics,
    /// indexes) and the footer.
    pub fn finish(mut self) -> Result<PathBuf, RecordError> {
        self.close()?;
        Ok(self.path.clone())
    }

    fn close(&mut self) -> Result<(), RecordError> {
        match self.writer.take() {
            Some(mut w) => w.finish().map(drop).map_err(mcap_error(&self.path, "finishing")),
            None => Ok(()),
        }
    }

    fn writer_mut(&mut self) -> Result<&mut mcap::Writer<BufWriter<File>>, RecordError> {
        let path = &self.path;
        self.writer.as_mut().ok_or_else(|| RecordError::Io {
            path: path.clone(),
            source: std::io::Error::other("the recording is already finished"),
        })
    }

    fn channel(&mut self, topic: Topic) -> Result<u16, RecordError> {
        if let Some(&id) = self.channels.get(&topic) {
            return Ok(id);
        }
        let path = self.path.clone();
        let err = |what: &str| mcap_error(&path, &format!("{what} for {}", topic.name()));
        let writer = self.writer_mut()?;
        let schema_id = match topic.schema() {
            Some((name, schema)) => {
                writer.add_schema(name, "jsonschema", schema.as_bytes()).map_err(err("adding the schema"))?
            }
            None => 0,
        };
        let id = writer
            .add_channel(schema_id, topic.name(), topic.encoding(), &BTreeMap::new())
            .map_err(err("adding the channel"))?;
        self.channels.insert(topic, id);
        Ok(id)
    }
}

/// Wraps an MCAP error with the file and what was being done.
fn mcap_error(path: &Path, what: &str) -> impl FnOnce(mcap::McapError) -> RecordError + use<> {
    let (path, what) = (path.to_owned(), what.to_owned());
    move |source| RecordError::Mcap { path, what, source }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if let Err(e) = self.close() {
            tracing::error!("{e}");
        }
    }
}

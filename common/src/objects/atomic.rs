//! Files written whole or not at all: a temporary file beside the target, renamed over it, so
//! a process killed mid-write never leaves a half-written cache file or manifest.

use std::io::Write;
use std::path::Path;

use super::error::{ObjectError, Result};

/// Writes `bytes` to `path` atomically, creating the parent directory if needed.
pub(crate) fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    let write = || -> std::io::Result<()> {
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        std::fs::create_dir_all(dir)?;
        let mut tmp = tempfile::NamedTempFile::new_in(dir)?;
        tmp.write_all(bytes)?;
        tmp.as_file().sync_all()?;
        tmp.persist(path).map_err(|e| e.error)?;
        Ok(())
    };
    write().map_err(|e| ObjectError::Io(e).with_path(path))
}

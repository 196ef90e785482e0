//! The on-disk cache of convex decompositions, keyed by the mesh's content hash.
//!
//! VHACD takes a good fraction of a second per object and every actor needs the pieces of
//! every object it simulates, so each decomposition is computed once per machine. An entry is
//! `<dir>/<blake3 of mesh and parameters>.json`, written atomically; one that fails to parse
//! or does not match its key is recomputed with a warning, never trusted.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::check::check;
use super::decompose::{DecompositionParams, decompose};
use super::error::{ObjectError, Result};
use super::mesh::Mesh;
use crate::atomic_file::write_atomically;

/// Bumped whenever the decomposition code changes its output, so old entries stop matching.
const CACHE_FORMAT: u32 = 1;

/// A directory of cached decompositions.
#[derive(Clone, Debug)]
pub struct DecompositionCache {
    dir: PathBuf,
}

/// Where [`DecompositionCache::pieces`] got its answer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CacheStatus {
    /// Read from a valid entry.
    Hit,
    /// No entry yet: computed and stored.
    Computed,
    /// The entry was corrupt or stale: recomputed and replaced.
    Recomputed,
}

/// What a cache file holds: the key it was written for, to catch a mismatched file, and the
/// pieces.
#[derive(Serialize, Deserialize)]
struct Entry {
    format: u32,
    key: String,
    params: DecompositionParams,
    pieces: Vec<Mesh>,
}

impl DecompositionCache {
    /// A cache in `dir` (created on first write).
    #[must_use]
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self { dir: dir.into() }
    }

    /// The per-user cache: `$UNIDEX_CACHE/decomposition`, else
    /// `$XDG_CACHE_HOME/unidex/decomposition`, else `~/.cache/unidex/decomposition`, else
    /// `.unidex-cache/decomposition` in the working directory.
    #[must_use]
    pub fn user_default() -> Self {
        let env = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty()).map(PathBuf::from);
        let root = env("UNIDEX_CACHE")
            .or_else(|| env("XDG_CACHE_HOME").map(|d| d.join("unidex")))
            .or_else(|| env("HOME").map(|d| d.join(".cache").join("unidex")))
            .unwrap_or_else(|| PathBuf::from(".unidex-cache"));
        Self::new(root.join("decomposition"))
    }

    /// The cache directory.
    #[must_use]
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The key of `mesh` decomposed with `params`: a blake3 hash of the exact mesh data, the
    /// parameters and the cache format.
    #[must_use]
    pub fn key(mesh: &Mesh, params: &DecompositionParams) -> blake3::Hash {
        let mut h = blake3::Hasher::new();
        h.update(&CACHE_FORMAT.to_le_bytes());
        h.update(mesh.content_hash().as_bytes());
        // Serialising the parameters covers every field, present and future.
        h.update(&serde_json::to_vec(params).unwrap_or_default());
        h.finalize()
    }

    /// The file holding (or that will hold) the entry for `mesh` and `params`.
    #[must_use]
    pub fn path_for(&self, mesh: &Mesh, params: &DecompositionParams) -> PathBuf {
        self.dir.join(format!("{}.json", Self::key(mesh, params).to_hex()))
    }

    /// The convex pieces of `mesh`: from the cache when a valid entry exists, else computed by
    /// [`decompose`] and stored. Fails only if the computation fails or the entry cannot be
    /// written.
    pub fn pieces(&self, mesh: &Mesh, params: &DecompositionParams) -> Result<(Vec<Mesh>, CacheStatus)> {
        let key = Self::key(mesh, params).to_hex().to_string();
        let path = self.dir.join(format!("{key}.json"));
        let status = match std::fs::read(&path) {
            Ok(bytes) => match read_entry(&bytes, &key) {
                Ok(pieces) => return Ok((pieces, CacheStatus::Hit)),
                Err(reason) => {
                    tracing::warn!(path = %path.display(), %reason, "corrupt decomposition cache entry; recomputing");
                    CacheStatus::Recomputed
                }
            },
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => CacheStatus::Computed,
            Err(e) => {
                tracing::warn!(path = %path.display(), error = %e, "unreadable decomposition cache entry; recomputing");
                CacheStatus::Recomputed
            }
        };
        let pieces = decompose(mesh, params)?;
        let entry = Entry { format: CACHE_FORMAT, key, params: params.clone(), pieces };
        let json = serde_json::to_vec(&entry).map_err(ObjectError::Json)?;
        write_atomically(&path, &json).map_err(|e| ObjectError::Io(e).with_path(&path))?;
        Ok((entry.pieces, status))
    }
}

/// The pieces of a cache file, or why it cannot be trusted.
fn read_entry(bytes: &[u8], key: &str) -> std::result::Result<Vec<Mesh>, String> {
    let entry: Entry = serde_json::from_slice(bytes).map_err(|e| e.to_string())?;
    if entry.format != CACHE_FORMAT || entry.key != key {
        return Err(format!("written for key {} (format {})", entry.key, entry.format));
    }
    if entry.pieces.is_empty() {
        return Err("no pieces".into());
    }
    for piece in &entry.pieces {
        check(piece).map_err(|d| format!("bad piece: {d}"))?;
    }
    Ok(entry.pieces)
}

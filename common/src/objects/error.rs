//! The object library's one error type.
//!
//! Leaf variants say what went wrong; the two context variants, [`ObjectError::WithPath`] and
//! [`ObjectError::WithObject`], say which file or object it went wrong for, so every message a
//! user sees names the thing to fix (`meshes/mug/a.obj: degenerate mesh: it has no faces`).

use std::fmt;
use std::path::{Path, PathBuf};

/// Anything the object library can refuse or fail at.
///
/// The context variants hold the inner error by value in their message (not as `source()`), so
/// `anyhow`'s `{:#}` prints each fact once.
#[derive(Debug, thiserror::Error)]
pub enum ObjectError {
    /// An error about one file: the file is named first.
    #[error("{}: {err}", path.display())]
    WithPath {
        /// The file or directory concerned.
        path: PathBuf,
        /// What went wrong with it.
        err: Box<ObjectError>,
    },
    /// An error about one object of a manifest or one procedural instance: its id is named first.
    #[error("{id}: {err}")]
    WithObject {
        /// The object id (`mug-003-s0.10`) or procedural instance (`mug-003`).
        id: String,
        /// What went wrong with it.
        err: Box<ObjectError>,
    },
    /// Reading, writing or listing failed at the operating-system level.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// `tobj` could not parse a Wavefront OBJ file.
    #[error("cannot parse OBJ: {0}")]
    Obj(#[from] tobj::LoadError),
    /// `stl_io` could not parse an STL file.
    #[error("cannot parse STL: {0}")]
    Stl(std::io::Error),
    /// The file is neither `.obj` nor `.stl`.
    #[error("unsupported mesh file type {ext:?} (expected .obj or .stl)")]
    UnsupportedFormat {
        /// The extension found (empty when there is none).
        ext: String,
    },
    /// The mesh cannot stand for a solid object.
    #[error("degenerate mesh: {0}")]
    Degenerate(Degeneracy),
    /// A manifest or cache file is not the JSON we expect.
    #[error("cannot parse JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// A manifest written by another version of unidex; read it with that version.
    #[error("manifest format version {found} is not supported (this build reads version {expected})")]
    ManifestVersion {
        /// The version in the file.
        found: u32,
        /// The version this build reads and writes.
        expected: u32,
    },
    /// Two manifest entries share an id, so lookups by id would be ambiguous.
    #[error("duplicate object id {0:?}")]
    DuplicateId(String),
    /// No manifest entry has this id.
    #[error("no object with id {0:?} in the manifest")]
    UnknownObject(String),
    /// Not one of the procedural categories.
    #[error("unknown procedural category {0:?}")]
    UnknownCategory(String),
    /// parry could not build a convex hull (for a hull-built category or a convex piece).
    #[error("convex hull failed: {0}")]
    ConvexHull(String),
}

impl ObjectError {
    /// Wraps `self` with the file it concerns.
    #[must_use]
    pub fn with_path(self, path: impl AsRef<Path>) -> Self {
        Self::WithPath { path: path.as_ref().to_path_buf(), err: Box::new(self) }
    }

    /// Wraps `self` with the object it concerns.
    #[must_use]
    pub fn with_object(self, id: impl Into<String>) -> Self {
        Self::WithObject { id: id.into(), err: Box::new(self) }
    }
}

/// Why a mesh was refused as degenerate.
#[derive(Clone, Debug, PartialEq)]
pub enum Degeneracy {
    /// No triangles at all (an empty file, or only points and lines).
    NoFaces,
    /// A vertex coordinate is NaN or infinite.
    NonFinite {
        /// Index of the first bad vertex.
        vertex: usize,
    },
    /// A face refers to a vertex that does not exist.
    IndexOutOfRange {
        /// Index of the first bad face.
        face: usize,
    },
    /// Every triangle has zero area.
    ZeroArea,
    /// All vertices lie on one line.
    Collinear,
    /// All vertices lie in one plane, or the closed surface encloses no volume.
    ZeroVolume,
}

impl fmt::Display for Degeneracy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NoFaces => write!(f, "it has no faces"),
            Self::NonFinite { vertex } => {
                write!(f, "vertex {vertex} has a NaN or infinite coordinate")
            }
            Self::IndexOutOfRange { face } => write!(f, "face {face} refers to a missing vertex"),
            Self::ZeroArea => write!(f, "its surface has zero area"),
            Self::Collinear => write!(f, "all its points are collinear"),
            Self::ZeroVolume => write!(f, "it has zero volume"),
        }
    }
}

/// The object library's result type.
pub type Result<T, E = ObjectError> = std::result::Result<T, E>;

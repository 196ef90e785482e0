//! The manifest: one JSON format describing an object set, procedural or imported.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::canonical::SCALES;
use super::error::{ObjectError, Result};
use super::procedural::{Category, procedural_id};
use super::split::{Split, SplitParams, assign_splits};
use crate::atomic_file::write_atomically;

/// The manifest format this build reads and writes.
pub const MANIFEST_VERSION: u32 = 1;

/// Instances per category in the bundled set.
pub const BUNDLED_INSTANCES: u32 = 8;

/// Library seed of the bundled set.
pub const BUNDLED_SEED: u64 = 0;

/// An object set: every object at every scale, with its split.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Format version, [`MANIFEST_VERSION`]; other versions are refused, never misread.
    pub version: u32,
    /// One entry per object and scale.
    pub objects: Vec<ManifestEntry>,
}

/// One object at one scale.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ManifestEntry {
    /// Unique id: the object id and the scale, `mug-007-s0.10`.
    pub id: String,
    /// The object this is a scaling of, shared by its five scales: `mug-007`.
    pub object: String,
    /// Category name: the procedural category, or the imported file's folder.
    pub category: String,
    /// Which split the object belongs to (the same for all its scales).
    pub split: Split,
    /// Bounding-sphere radius in metres, one of [`SCALES`] in the sets made here.
    pub scale: f32,
    /// Where the geometry comes from.
    pub source: Source,
}

/// Where an object's geometry comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Source {
    /// Generated: instance `instance` of `category` under library seed `seed`.
    Procedural {
        /// The generator.
        category: Category,
        /// Instance index within the category.
        instance: u32,
        /// Library seed.
        seed: u64,
    },
    /// An OBJ or STL file. Relative paths are relative to the manifest file's directory.
    Mesh {
        /// The file.
        path: PathBuf,
    },
}

/// One object before scaling: what [`Manifest::at_scales`] turns into entries.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectSource {
    /// Object id, unique in the set (`mug-007`, `ycb-banana`).
    pub object: String,
    /// Category name.
    pub category: String,
    /// Where its geometry comes from.
    pub source: Source,
}

impl Manifest {
    /// A manifest of `objects`, refusing duplicate ids.
    pub fn new(objects: Vec<ManifestEntry>) -> Result<Self> {
        let mut seen = HashSet::new();
        if let Some(dup) = objects.iter().find(|e| !seen.insert(e.id.as_str())) {
            return Err(ObjectError::DuplicateId(dup.id.clone()));
        }
        Ok(Self { version: MANIFEST_VERSION, objects })
    }

    /// Every object at each of the five [`SCALES`], split by `splits`; refuses duplicate
    /// object ids.
    pub fn at_scales(objects: &[ObjectSource], splits: &SplitParams) -> Result<Self> {
        Self::new(entries_at_scales(objects, splits))
    }

    /// Reads a manifest, resolving relative mesh paths against its directory.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let parse = || -> Result<Self> {
            let bytes = std::fs::read(path)?;
            // Read the version alone first, so a future format is refused by version rather
            // than by whatever field it renamed.
            #[derive(Deserialize)]
            struct Version {
                version: u32,
            }
            let Version { version } = serde_json::from_slice(&bytes)?;
            if version != MANIFEST_VERSION {
                return Err(ObjectError::ManifestVersion { found: version, expected: MANIFEST_VERSION });
            }
            let mut manifest: Self = serde_json::from_slice(&bytes)?;
            let base = path.parent().unwrap_or(Path::new(""));
            for entry in &mut manifest.objects {
                if let Source::Mesh { path } = &mut entry.source {
                    *path = base.join(&*path);
                }
            }
            Self::new(manifest.objects)
        };
        parse().map_err(|e| e.with_path(path))
    }

    /// Writes the manifest atomically as pretty JSON. Mesh paths under the manifest's
    /// directory are stored relative to it, so a dataset folder can be moved whole.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let base = std::path::absolute(path.parent().unwrap_or(Path::new("")))
            .map_err(|e| ObjectError::Io(e).with_path(path))?;
        let mut out = self.clone();
        for entry in &mut out.objects {
            if let Source::Mesh { path } = &mut entry.source
                && let Ok(abs) = std::path::absolute(&*path)
                && let Ok(rel) = abs.strip_prefix(&base)
            {
                *path = rel.to_path_buf();
            }
        }
        let json = serde_json::to_vec_pretty(&out).map_err(|e| ObjectError::Json(e).with_path(path))?;
        write_atomically(path, &json).map_err(|e| ObjectError::Io(e).with_path(path))
    }

    /// The entry with id `id`.
    pub fn get(&self, id: &str) -> Result<&ManifestEntry> {
        self.objects.iter().find(|e| e.id == id).ok_or_else(|| ObjectError::UnknownObject(id.to_owned()))
    }

    /// The entries of one split.
    pub fn in_split(&self, split: Split) -> impl Iterator<Item = &ManifestEntry> {
        self.objects.iter().filter(move |e| e.split == split)
    }
}

/// The bundled object set: [`BUNDLED_INSTANCES`] instances of every procedural category at
/// the five scales, split with the default [`SplitParams`]. What unidex uses when no manifest
/// is given.
#[must_use]
pub fn bundled_set() -> Manifest {
    let objects: Vec<ObjectSource> = Category::ALL
        .into_iter()
        .flat_map(|category| {
            (0..BUNDLED_INSTANCES).map(move |instance| ObjectSource {
                object: procedural_id(category, instance),
                category: category.name().to_owned(),
                source: Source::Procedural { category, instance, seed: BUNDLED_SEED },
            })
        })
        .collect();
    // Procedural ids are unique by construction (category name and instance index).
    Manifest { version: MANIFEST_VERSION, objects: entries_at_scales(&objects, &SplitParams::default()) }
}

/// One entry per object and scale, with the objects' splits.
fn entries_at_scales(objects: &[ObjectSource], splits: &SplitParams) -> Vec<ManifestEntry> {
    let split_of = assign_splits(objects.iter().map(|o| (o.category.as_str(), o.object.as_str())), splits);
    objects
        .iter()
        .flat_map(|o| {
            let split = split_of[o.object.as_str()];
            SCALES.iter().map(move |&scale| ManifestEntry {
                id: format!("{}-s{scale:.2}", o.object),
                object: o.object.clone(),
                category: o.category.clone(),
                split,
                scale,
                source: o.source.clone(),
            })
        })
        .collect()
}

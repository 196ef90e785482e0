//! The grasp dataset on disk: one `.safetensors` file per object instance and a
//! `manifest.json` for the directory.
//!
//! A file `{object id}.safetensors` holds N grasps as these tensors ([`TENSORS`]):
//!
//! | name | dtype | shape | meaning |
//! |---|---|---|---|
//! | `translation` | f32 | N×3 | hand root position in the world (m) |
//! | `rotation` | f32 | N×4 | hand root orientation, quaternion w, x, y, z |
//! | `joints` | f32 | N×J | joint values in the order of the `joint_names` metadata (rad) |
//! | `object_pose` | f32 | N×7 | the settled object's pose: translation (m), quaternion w, x, y, z |
//! | `valid` | u8 | N | 1 where the grasp passed validation (the reference's: still touching after all six gravity runs) |
//! | `held` | u8 | N | 1 where the object stayed within the displacement limit in all six runs |
//! | `touching` | u8 | N×6 | 1 where the hand touched the object at the end of the run, per gravity direction (+x, −x, +y, −y, +z, −z) |
//! | `q1` | f32 | N | the ε-metric Q1 (`common::metrics::q1`) |
//! | `penetration` | f32 | N | deepest object surface point inside the hand (m) |
//! | `table_penetration` | f32 | N | how far the hand reaches below the table top (m) |
//! | `displacement` | f32 | N×6 | object displacement per gravity direction (m; +x, −x, +y, −y, +z, −z) |
//! | `energy` | f32 | N×7 | the final unweighted energy terms fc, dis, pen, tpen, joints, spen, hpen ([`EnergyTerms::NAMES`](crate::synth::EnergyTerms::NAMES)) |
//!
//! and string metadata: `format` ([`FORMAT`]), `object_id`, `category`, `scale` (m), `seed`,
//! `joint_names` (JSON list) and `config` (the synthesis parameters as JSON). The world is
//! the table frame of synthesis: z up, the table top at z = 0.
//!
//! Files are written whole or not at all (a temporary file in the same directory, renamed
//! over the target), so a killed run leaves either a complete file or a temporary one that
//! [`remove_stale_temp_files`] clears; readers refuse anything else with an error naming the
//! file.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Quaternion, RealField, Translation3, UnitQuaternion};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};

use unidex_common::atomic_file::{is_temporary, write_atomically};

use crate::error::ProposerError;
use crate::synth::energy::TERM_COUNT;

/// The `format` metadata of the files this module writes.
/// Version 2 added the seventh energy term, hpen, and `table_penetration`; version 3 the
/// reference validation (`valid` by touch) with `held` and `touching` beside it.
pub const FORMAT: &str = "unidex-grasps/3";

/// The tensor names of a dataset file, in the order of the table in the module docs.
pub const TENSORS: [&str; 12] = [
    "translation",
    "rotation",
    "joints",
    "object_pose",
    "valid",
    "held",
    "touching",
    "q1",
    "penetration",
    "table_penetration",
    "displacement",
    "energy",
];

/// The name of a dataset directory's manifest.
pub const MANIFEST: &str = "manifest.json";

/// One stored grasp.
#[derive(Clone, Debug, PartialEq)]
pub struct GraspRecord {
    /// Hand root position (m).
    pub translation: [f32; 3],
    /// Hand root orientation, quaternion `[w, x, y, z]`.
    pub rotation: [f32; 4],
    /// Joint values (rad), one per joint name of the file.
    pub joints: Vec<f32>,
    /// The object's pose: translation (m), then quaternion `[w, x, y, z]`.
    pub object_pose: [f32; 7],
    /// Whether the grasp passed validation (the hand still touched the object after every
    /// gravity run; penetration and table checks passed).
    pub valid: bool,
    /// Whether the object stayed within the displacement limit in every run (penetration and
    /// table checks passed).
    pub held: bool,
    /// Whether the hand touched the object at the end of each gravity run.
    pub touching: [bool; 6],
    /// Its Q1.
    pub q1: f32,
    /// Object penetration into the hand (m).
    pub penetration: f32,
    /// How far the hand reaches below the table top z = 0 (m).
    pub table_penetration: f32,
    /// Object displacement per gravity direction (m).
    pub displacement: [f32; 6],
    /// Final unweighted energy terms, in [`EnergyTerms::NAMES`](crate::synth::EnergyTerms::NAMES) order.
    pub energy: [f32; TERM_COUNT],
}

impl GraspRecord {
    /// The hand root's pose in the world (the table frame), in `f32` or `f64`.
    #[must_use]
    pub fn root<T: RealField + Copy + From<f32>>(&self) -> Isometry3<T> {
        pose(self.translation, self.rotation)
    }

    /// The object's pose in the world (the table frame), in `f32` or `f64`.
    #[must_use]
    pub fn object<T: RealField + Copy + From<f32>>(&self) -> Isometry3<T> {
        let [x, y, z, w, i, j, k] = self.object_pose;
        pose([x, y, z], [w, i, j, k])
    }
}

/// The isometry of a stored translation and quaternion `[w, x, y, z]`, converted to `T` before
/// the quaternion is normalised.
fn pose<T: RealField + Copy + From<f32>>(t: [f32; 3], q: [f32; 4]) -> Isometry3<T> {
    let c = T::from;
    Isometry3::from_parts(
        Translation3::new(c(t[0]), c(t[1]), c(t[2])),
        UnitQuaternion::from_quaternion(Quaternion::new(c(q[0]), c(q[1]), c(q[2]), c(q[3]))),
    )
}

/// The grasps of one object instance: the content of one file.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectGrasps {
    /// The object's manifest id.
    pub object_id: String,
    /// Its category.
    pub category: String,
    /// Its scale (bounding-sphere radius, m).
    pub scale: f32,
    /// The seed its grasps were synthesised from.
    pub seed: u64,
    /// The hand's joint names, in the order of [`GraspRecord::joints`].
    pub joint_names: Vec<String>,
    /// The synthesis parameters as JSON text (compared as text when a run resumes).
    pub config: String,
    /// The grasps.
    pub grasps: Vec<GraspRecord>,
}

/// One object of a dataset directory's manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ManifestObject {
    /// The object's manifest id.
    pub id: String,
    /// Its category.
    pub category: String,
    /// Its scale (m).
    pub scale: f32,
    /// The seed its grasps were synthesised from.
    pub seed: u64,
    /// Its file, relative to the directory.
    pub file: String,
    /// Grasps in the file.
    pub grasps: usize,
    /// Valid grasps among them.
    pub valid: usize,
    /// Held grasps among them.
    pub held: usize,
}

/// A dataset directory's `manifest.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetManifest {
    /// [`FORMAT`].
    pub format: String,
    /// The synthesis parameters, as JSON.
    pub config: serde_json::Value,
    /// The objects whose files are complete, in synthesis order.
    pub objects: Vec<ManifestObject>,
}

/// One safetensors column: its shape and little-endian bytes.
type Column = (Vec<usize>, Vec<u8>);

impl ObjectGrasps {
    /// The file name of object `id` in a dataset directory.
    #[must_use]
    pub fn file_name(id: &str) -> String {
        format!("{id}.safetensors")
    }

    /// Number of valid grasps.
    #[must_use]
    pub fn valid_count(&self) -> usize {
        self.grasps.iter().filter(|g| g.valid).count()
    }

    /// Number of held grasps.
    #[must_use]
    pub fn held_count(&self) -> usize {
        self.grasps.iter().filter(|g| g.held).count()
    }

    /// The file's bytes; refuses grasps whose joint count differs from the joint names.
    pub fn to_bytes(&self) -> Result<Vec<u8>, ProposerError> {
        let n = self.grasps.len();
        let dof = self.joint_names.len();
        if let Some(i) = self.grasps.iter().position(|g| g.joints.len() != dof) {
            return Err(ProposerError::BadDataset {
                problem: format!("grasp {i} has {} joints, the hand {dof}", self.grasps[i].joints.len()),
            });
        }
        let floats = |width: usize, row: &dyn Fn(&GraspRecord) -> Vec<f32>| -> Column {
            let bytes = self.grasps.iter().flat_map(row).flat_map(f32::to_le_bytes).collect();
            (vec![n, width], bytes)
        };
        let vector = |value: &dyn Fn(&GraspRecord) -> f32| -> Column {
            (vec![n], self.grasps.iter().flat_map(|g| value(g).to_le_bytes()).collect())
        };
        let flags = |width: usize, row: &dyn Fn(&GraspRecord) -> Vec<bool>| -> Column {
            let shape = if width == 1 { vec![n] } else { vec![n, width] };
            (shape, self.grasps.iter().flat_map(row).map(u8::from).collect())
        };
        let columns: [(Dtype, Column); 12] = [
            (Dtype::F32, floats(3, &|g| g.translation.to_vec())),
            (Dtype::F32, floats(4, &|g| g.rotation.to_vec())),
            (Dtype::F32, floats(dof, &|g| g.joints.clone())),
            (Dtype::F32, floats(7, &|g| g.object_pose.to_vec())),
            (Dtype::U8, flags(1, &|g| vec![g.valid])),
            (Dtype::U8, flags(1, &|g| vec![g.held])),
            (Dtype::U8, flags(6, &|g| g.touching.to_vec())),
            (Dtype::F32, vector(&|g| g.q1)),
            (Dtype::F32, vector(&|g| g.penetration)),
            (Dtype::F32, vector(&|g| g.table_penetration)),
            (Dtype::F32, floats(6, &|g| g.displacement.to_vec())),
            (Dtype::F32, floats(TERM_COUNT, &|g| g.energy.to_vec())),
        ];
        let views = TENSORS
            .iter()
            .zip(&columns)
            .map(|(name, (dtype, (shape, bytes)))| {
                Ok((*name, TensorView::new(*dtype, shape.clone(), bytes)?))
            })
            .collect::<Result<Vec<_>, safetensors::SafeTensorError>>()
            .map_err(bad)?;
        let metadata = HashMap::from([
            ("format".to_owned(), FORMAT.to_owned()),
            ("object_id".to_owned(), self.object_id.clone()),
            ("category".to_owned(), self.category.clone()),
            ("scale".to_owned(), self.scale.to_string()),
            ("seed".to_owned(), self.seed.to_string()),
            ("joint_names".to_owned(), serde_json::to_string(&self.joint_names).map_err(bad)?),
            ("config".to_owned(), self.config.clone()),
        ]);
        safetensors::serialize(views, Some(metadata)).map_err(bad)
    }

    /// Parses a file's bytes, checking the format, every tensor's dtype and shape, and the
    /// metadata.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, ProposerError> {
        let (_, header) = SafeTensors::read_metadata(bytes).map_err(bad)?;
        let tensors = SafeTensors::deserialize(bytes).map_err(bad)?;
        let empty = HashMap::new();
        let meta = header.metadata().as_ref().unwrap_or(&empty);
        let field = |key: &str| {
            meta.get(key).ok_or_else(|| ProposerError::BadDataset { problem: format!("no {key:?} metadata") })
        };
        let format = field("format")?;
        if format != FORMAT {
            return Err(ProposerError::OtherFormat { found: format.clone(), expected: FORMAT });
        }
        let parse_error = |key: &str, e: &dyn std::fmt::Display| ProposerError::BadDataset {
            problem: format!("metadata {key:?}: {e}"),
        };
        let scale: f32 = field("scale")?.parse().map_err(|e| parse_error("scale", &e))?;
        let seed: u64 = field("seed")?.parse().map_err(|e| parse_error("seed", &e))?;
        let joint_names: Vec<String> =
            serde_json::from_str(field("joint_names")?).map_err(|e| parse_error("joint_names", &e))?;
        let config = field("config")?.clone();
        serde_json::from_str::<serde_json::Value>(&config).map_err(|e| parse_error("config", &e))?;

        let n = tensors.tensor("valid").map_err(bad)?.shape().first().copied().unwrap_or(0);
        let dof = joint_names.len();
        let widths = [
            Some(3),
            Some(4),
            Some(dof),
            Some(7),
            None,
            None,
            Some(6),
            None,
            None,
            None,
            Some(6),
            Some(TERM_COUNT),
        ];
        let is_flag = |name: &str| matches!(name, "valid" | "held" | "touching");
        let mut columns: Vec<Vec<f32>> = Vec::with_capacity(TENSORS.len());
        let mut flags: Vec<Vec<bool>> = vec![Vec::new(); TENSORS.len()];
        for (c, (&name, width)) in TENSORS.iter().zip(widths).enumerate() {
            let view = tensors.tensor(name).map_err(bad)?;
            let shape: Vec<usize> = width.map_or(vec![n], |w| vec![n, w]);
            let dtype = if is_flag(name) { Dtype::U8 } else { Dtype::F32 };
            if view.shape() != shape.as_slice() || view.dtype() != dtype {
                return Err(ProposerError::BadDataset {
                    problem: format!(
                        "tensor {name:?} is {:?} {:?}, expected {dtype:?} {shape:?}",
                        view.dtype(),
                        view.shape()
                    ),
                });
            }
            if is_flag(name) {
                flags[c] = view.data().iter().map(|&b| b != 0).collect();
                columns.push(Vec::new());
            } else {
                let values = view
                    .data()
                    .chunks_exact(4)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                    .collect();
                columns.push(values);
            }
        }
        let row = |c: usize, i: usize, w: usize| &columns[c][i * w..(i + 1) * w];
        let grasps = (0..n)
            .map(|i| GraspRecord {
                translation: array(row(0, i, 3)),
                rotation: array(row(1, i, 4)),
                joints: row(2, i, dof).to_vec(),
                object_pose: array(row(3, i, 7)),
                valid: flags[4][i],
                held: flags[5][i],
                touching: std::array::from_fn(|k| flags[6][i * 6 + k]),
                q1: columns[7][i],
                penetration: columns[8][i],
                table_penetration: columns[9][i],
                displacement: array(row(10, i, 6)),
                energy: array(row(11, i, TERM_COUNT)),
            })
            .collect();
        Ok(Self {
            object_id: field("object_id")?.clone(),
            category: field("category")?.clone(),
            scale,
            seed,
            joint_names,
            config,
            grasps,
        })
    }

    /// Writes the file atomically to `path` (its directory created if needed).
    pub fn write(&self, path: &Path) -> Result<(), ProposerError> {
        let bytes = self.to_bytes().map_err(|e| e.with_path(path))?;
        write_atomically(path, &bytes).map_err(|e| ProposerError::from(e).with_path(path))
    }

    /// Reads the file at `path`; any problem is an error naming it.
    pub fn read(path: &Path) -> Result<Self, ProposerError> {
        let bytes = std::fs::read(path).map_err(|e| ProposerError::from(e).with_path(path))?;
        Self::from_bytes(&bytes).map_err(|e| e.with_path(path))
    }
}

impl DatasetManifest {
    /// Writes `dir/manifest.json` atomically.
    pub fn write(&self, dir: &Path) -> Result<(), ProposerError> {
        let path = dir.join(MANIFEST);
        let text = serde_json::to_vec_pretty(self).map_err(|e| bad(e).with_path(&path))?;
        write_atomically(&path, &text).map_err(|e| ProposerError::from(e).with_path(&path))
    }

    /// Reads `dir/manifest.json`; any problem is an error naming it.
    pub fn read(dir: &Path) -> Result<Self, ProposerError> {
        let path = dir.join(MANIFEST);
        let text = std::fs::read(&path).map_err(|e| ProposerError::from(e).with_path(&path))?;
        serde_json::from_slice(&text).map_err(|e| bad(e).with_path(&path))
    }
}

/// Removes the temporary files an interrupted write left in `dir` (none if it does not
/// exist); returns them.
pub fn remove_stale_temp_files(dir: &Path) -> Result<Vec<PathBuf>, ProposerError> {
    let entries = match std::fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(ProposerError::from(e).with_path(dir)),
    };
    let mut removed = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| ProposerError::from(e).with_path(dir))?.path();
        if is_temporary(&path) && path.is_file() {
            std::fs::remove_file(&path).map_err(|e| ProposerError::from(e).with_path(&path))?;
            removed.push(path);
        }
    }
    Ok(removed)
}

fn bad(e: impl std::fmt::Display) -> ProposerError {
    ProposerError::BadDataset { problem: e.to_string() }
}

fn array<const K: usize>(values: &[f32]) -> [f32; K] {
    let mut out = [0.0; K];
    out.copy_from_slice(values);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> ObjectGrasps {
        let grasp = |k: f32| GraspRecord {
            translation: [k, 0.1, 0.2],
            rotation: [1.0, 0.0, 0.0, 0.0],
            joints: vec![k; 3],
            object_pose: [0.0, 0.0, 0.04, 1.0, 0.0, 0.0, 0.0],
            valid: k > 0.5,
            held: false,
            touching: [true, k > 0.5, true, false, true, true],
            q1: 0.1 * k,
            penetration: 0.0005,
            table_penetration: 0.002,
            displacement: [0.001; 6],
            energy: [1.0, 2.0, 3.0, 4.0, 5.0, k, 7.0],
        };
        ObjectGrasps {
            object_id: "box-000-s0.08".into(),
            category: "box".into(),
            scale: 0.08,
            seed: 7,
            joint_names: vec!["A".into(), "B".into(), "C".into()],
            config: r#"{"anneal":{"steps":10}}"#.into(),
            grasps: vec![grasp(0.0), grasp(1.0)],
        }
    }

    #[test]
    fn a_file_reads_back_as_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub").join(ObjectGrasps::file_name("box-000-s0.08"));
        let grasps = sample();
        grasps.write(&path).unwrap();
        assert_eq!(ObjectGrasps::read(&path).unwrap(), grasps);
        // No temporary file is left beside it.
        let names: Vec<_> =
            std::fs::read_dir(path.parent().unwrap()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, [std::ffi::OsString::from("box-000-s0.08.safetensors")]);
    }

    #[test]
    fn a_truncated_or_foreign_file_is_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cut.safetensors");
        let bytes = sample().to_bytes().unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 5]).unwrap();
        let err = ObjectGrasps::read(&path).unwrap_err().to_string();
        assert!(err.contains("cut.safetensors"), "{err}");

        let foreign =
            safetensors::serialize([("valid", TensorView::new(Dtype::U8, vec![1], &[1]).unwrap())], None)
                .unwrap();
        std::fs::write(&path, foreign).unwrap();
        let err = ObjectGrasps::read(&path).unwrap_err().to_string();
        assert!(err.contains("cut.safetensors") && err.contains("format"), "{err}");
    }

    #[test]
    fn stale_temporary_files_are_removed_and_others_kept() {
        let dir = tempfile::tempdir().unwrap();
        let stale = dir.path().join(".box-000-s0.08.safetensors.a1b2c3.tmp");
        std::fs::write(&stale, b"half").unwrap();
        sample().write(&dir.path().join("box.safetensors")).unwrap();
        assert_eq!(remove_stale_temp_files(dir.path()).unwrap(), std::slice::from_ref(&stale));
        assert!(!stale.exists() && dir.path().join("box.safetensors").exists());
        assert!(remove_stale_temp_files(&dir.path().join("missing")).unwrap().is_empty());
    }

    #[test]
    fn the_manifest_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let manifest = DatasetManifest {
            format: FORMAT.into(),
            config: serde_json::json!({}),
            objects: vec![ManifestObject {
                id: "box-000-s0.08".into(),
                category: "box".into(),
                scale: 0.08,
                seed: 7,
                file: ObjectGrasps::file_name("box-000-s0.08"),
                grasps: 2,
                valid: 1,
                held: 0,
            }],
        };
        manifest.write(dir.path()).unwrap();
        assert_eq!(DatasetManifest::read(dir.path()).unwrap(), manifest);
    }
}

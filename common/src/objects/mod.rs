//! The object library: what the hand grasps.
//!
//! The paper's 5519 ShapeNet meshes cannot be shipped, so unidex brings a procedural library
//! of parametric categories and imports any OBJ/STL set a user has. Every object goes the same
//! way: a checked [`Mesh`] → [`canonicalize`]d into the unit sphere → scaled by one of
//! [`SCALES`] → [`decompose`](fn@decompose)d into convex pieces for rapier (cached by [`DecompositionCache`])
//! and sampled into a [`PointCloud`] for the networks. A [`Manifest`] lists an object set with
//! its [`Split`]s; [`ManifestEntry::prepare`] runs the whole way for one entry.
//!
//! | file | concept |
//! |---|---|
//! | `mesh.rs` | [`Mesh`], the plain indexed triangle mesh |
//! | `check.rs` | [`check()`]: is a mesh a usable solid? |
//! | `solid.rs` | [`Solid`]: inside and distance queries (parry) |
//! | `procedural/` | [`Category`]: the seeded generators |
//! | `import.rs` | [`load_mesh`], [`import_tree`]: OBJ/STL files and folders |
//! | `canonical.rs` | [`bounding_sphere`], [`canonicalize`], [`SCALES`] |
//! | `decompose.rs` | [`decompose()`] by VHACD, [`DecompositionParams`] |
//! | `cache.rs` | [`DecompositionCache`], on disk, keyed by blake3 |
//! | `sampling.rs` | [`sample_surface`], [`farthest_point_sampling`] |
//! | `split.rs` | [`Split`], [`assign_splits`] |
//! | `manifest.rs` | [`Manifest`], [`bundled_set`] |
//! | `prepare.rs` | entry → scaled mesh, pieces, cloud; [`ObjectParams`] |
//! | `error.rs` | [`ObjectError`] |
//!
//! ```
//! use unidex_common::objects::{Category, canonicalize, SCALES};
//!
//! let mug = Category::Mug.generate(3, 0)?;
//! let at_10cm = canonicalize(&mug)?.scaled(SCALES[2]);
//! assert!(at_10cm.vertices.iter().all(|p| p.coords.norm() <= 0.1 + 1e-6));
//! # Ok::<(), unidex_common::objects::ObjectError>(())
//! ```

mod cache;
mod canonical;
mod check;
mod decompose;
mod error;
mod import;
mod manifest;
mod mesh;
mod prepare;
mod procedural;
mod sampling;
mod solid;
mod split;

pub use cache::{CacheStatus, DecompositionCache};
pub use canonical::{BoundingSphere, SCALES, bounding_sphere, canonicalize};
pub use check::{MeshReport, check};
pub use decompose::{DecompositionParams, decompose};
pub use error::{Degeneracy, ObjectError, Result};
pub use import::{ImportReport, import_tree, load_mesh};
pub use manifest::{
    BUNDLED_INSTANCES, BUNDLED_SEED, MANIFEST_VERSION, Manifest, ManifestEntry, ObjectSource, Source,
    bundled_set,
};
pub use mesh::Mesh;
pub use prepare::{ObjectParams, PreparedObject};
pub use procedural::{Category, procedural_id};
pub use sampling::{PointCloud, SamplingParams, farthest_point_sampling, sample_surface};
pub use solid::Solid;
pub use split::{Split, SplitParams, UnknownSplit, assign_splits};

// Actors prepare objects on worker threads and share sets and caches between them.
const _: () = {
    const fn send_sync<T: Send + Sync>() {}
    send_sync::<Mesh>();
    send_sync::<Manifest>();
    send_sync::<DecompositionCache>();
    send_sync::<Solid>();
    send_sync::<PreparedObject>();
    send_sync::<ObjectError>();
};

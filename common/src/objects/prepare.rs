//! From a manifest entry to what the roles use: the canonical mesh at the entry's scale, its
//! convex pieces and its surface point cloud.

use serde::{Deserialize, Serialize};

use super::cache::DecompositionCache;
use super::canonical::canonicalize;
use super::decompose::DecompositionParams;
use super::error::Result;
use super::import::load_mesh;
use super::manifest::{ManifestEntry, Source};
use super::mesh::Mesh;
use super::sampling::{PointCloud, SamplingParams, sample_surface};

/// The object library's parameters, as one value to log and store with a run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ObjectParams {
    /// Convex decomposition (see [`DecompositionParams`] for each field's default).
    pub decomposition: DecompositionParams,
    /// Point clouds (see [`SamplingParams`]).
    pub sampling: SamplingParams,
}

/// Everything a simulation or a model needs of one object, in metres.
#[derive(Clone, Debug, PartialEq)]
pub struct PreparedObject {
    /// The manifest entry's id.
    pub id: String,
    /// The canonical mesh scaled to the entry's bounding-sphere radius, centred at the origin.
    pub mesh: Mesh,
    /// Its convex pieces (same frame and scale).
    pub pieces: Vec<Mesh>,
    /// Its surface point cloud with outward normals (same frame and scale).
    pub cloud: PointCloud,
}

impl ManifestEntry {
    /// The source geometry as generated or read, before canonicalisation.
    pub fn source_mesh(&self) -> Result<Mesh> {
        match &self.source {
            Source::Procedural { category, instance, seed } => category.generate(*instance, *seed),
            Source::Mesh { path } => load_mesh(path),
        }
        .map_err(|e| e.with_object(&self.id))
    }

    /// The source mesh in the unit sphere (see [`canonicalize`]).
    pub fn canonical_mesh(&self) -> Result<Mesh> {
        canonicalize(&self.source_mesh()?).map_err(|e| e.with_object(&self.id))
    }

    /// The canonical mesh at this entry's scale: bounding-sphere radius `scale` metres.
    pub fn scaled_mesh(&self) -> Result<Mesh> {
        Ok(self.canonical_mesh()?.scaled(self.scale))
    }

    /// The convex pieces at this entry's scale. The canonical mesh is what is decomposed and
    /// cached, so the five scales of an object share one cache entry.
    pub fn convex_pieces(
        &self,
        params: &DecompositionParams,
        cache: &DecompositionCache,
    ) -> Result<Vec<Mesh>> {
        let canonical = self.canonical_mesh()?;
        self.scaled_pieces(&canonical, params, cache)
    }

    /// The surface point cloud at this entry's scale, seeded by the entry's id so every
    /// process draws the same cloud for the same object.
    pub fn point_cloud(&self, params: &SamplingParams) -> Result<PointCloud> {
        sample_surface(&self.scaled_mesh()?, params, self.cloud_seed()).map_err(|e| e.with_object(&self.id))
    }

    /// The scaled mesh, pieces and point cloud together (the source is read once).
    pub fn prepare(&self, params: &ObjectParams, cache: &DecompositionCache) -> Result<PreparedObject> {
        let canonical = self.canonical_mesh()?;
        let pieces = self.scaled_pieces(&canonical, &params.decomposition, cache)?;
        let mesh = canonical.scaled(self.scale);
        let cloud = sample_surface(&mesh, &params.sampling, self.cloud_seed())
            .map_err(|e| e.with_object(&self.id))?;
        Ok(PreparedObject { id: self.id.clone(), mesh, pieces, cloud })
    }

    fn scaled_pieces(
        &self,
        canonical: &Mesh,
        params: &DecompositionParams,
        cache: &DecompositionCache,
    ) -> Result<Vec<Mesh>> {
        let (pieces, _) = cache.pieces(canonical, params).map_err(|e| e.with_object(&self.id))?;
        Ok(pieces.into_iter().map(|p| p.scaled(self.scale)).collect())
    }

    fn cloud_seed(&self) -> u64 {
        let hash = blake3::hash(self.id.as_bytes());
        let mut bytes = [0; 8];
        bytes.copy_from_slice(&hash.as_bytes()[..8]);
        u64::from_le_bytes(bytes)
    }
}

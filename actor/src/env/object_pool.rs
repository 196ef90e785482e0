//! The objects an environment draws from at each reset, prepared once and shared by all
//! environments of a process.

use std::sync::Arc;

use rayon::prelude::*;
use unidex_common::objects::{
    DecompositionCache, Manifest, ManifestEntry, ObjectParams, PreparedObject, Split,
};

use super::EnvError;

/// Prepared objects (scaled mesh, convex pieces, point cloud), shared read-only.
#[derive(Clone, Debug)]
pub struct ObjectPool {
    objects: Vec<Arc<PreparedObject>>,
}

impl ObjectPool {
    /// A pool of already prepared objects. Fails on an empty list.
    pub fn new(objects: Vec<PreparedObject>) -> Result<Self, EnvError> {
        if objects.is_empty() {
            return Err(EnvError::NoObjects("the object list is empty".into()));
        }
        Ok(Self { objects: objects.into_iter().map(Arc::new).collect() })
    }

    /// Prepares `entries` in parallel (decomposition through `cache`), calling `tick` after
    /// each. An object that fails to prepare is an error naming it: a set with a broken object
    /// is fixed, not silently trained without it.
    pub fn prepare(
        entries: &[&ManifestEntry],
        params: &ObjectParams,
        cache: &DecompositionCache,
        tick: &(dyn Fn() + Sync),
    ) -> Result<Self, EnvError> {
        let objects = entries
            .par_iter()
            .map(|entry| {
                let prepared = entry.prepare(params, cache)?;
                tracing::debug!(id = %entry.id, pieces = prepared.pieces.len(), "prepared object");
                tick();
                Ok(prepared)
            })
            .collect::<Result<Vec<_>, EnvError>>()?;
        Self::new(objects)
    }

    /// The entries of `manifest` in `split` (all splits if `None`) whose category is one of
    /// `categories` and scale one of `scales` (empty lists: any).
    pub fn select<'m>(
        manifest: &'m Manifest,
        split: Option<Split>,
        categories: &[String],
        scales: &[f32],
    ) -> Vec<&'m ManifestEntry> {
        manifest
            .objects
            .iter()
            .filter(|e| {
                split.is_none_or(|s| e.split == s)
                    && (categories.is_empty() || categories.contains(&e.category))
                    && (scales.is_empty() || scales.iter().any(|s| (s - e.scale).abs() < 1e-6))
            })
            .collect()
    }

    /// Number of objects.
    pub fn len(&self) -> usize {
        self.objects.len()
    }

    /// Whether the pool is empty (never: construction refuses that).
    pub fn is_empty(&self) -> bool {
        self.objects.is_empty()
    }

    /// Object `i`.
    pub fn get(&self, i: usize) -> &Arc<PreparedObject> {
        &self.objects[i]
    }
}

//! The objects an environment draws from at each reset, shared by all environments of a
//! process and prepared (mesh, convex pieces, point cloud) the first time one is drawn.
//!
//! An actor that trains on the whole bundled set draws a few dozen of its 680 objects in its
//! first minute: preparing them on first use lets it act within seconds of starting, where
//! preparing every object up front took half a minute with a warm decomposition cache.

use std::sync::{Arc, OnceLock};

use rayon::prelude::*;
use unidex_common::objects::{
    DecompositionCache, Manifest, ManifestEntry, ObjectParams, PreparedObject, Split,
};

use super::EnvError;

/// The objects' entries and, once each is first used, its prepared form; shared read-only.
#[derive(Clone, Debug)]
pub struct ObjectPool {
    slots: Vec<Slot>,
    /// How entries are prepared; `None` for a pool built from prepared objects.
    preparation: Option<(ObjectParams, DecompositionCache)>,
}

#[derive(Clone, Debug)]
struct Slot {
    id: String,
    entry: Option<ManifestEntry>,
    prepared: OnceLock<Arc<PreparedObject>>,
}

impl ObjectPool {
    /// A pool of already prepared objects. Fails on an empty list.
    pub fn new(objects: Vec<PreparedObject>) -> Result<Self, EnvError> {
        if objects.is_empty() {
            return Err(EnvError::NoObjects("the object list is empty".into()));
        }
        let slots = objects
            .into_iter()
            .map(|o| Slot { id: o.id.clone(), entry: None, prepared: OnceLock::from(Arc::new(o)) })
            .collect();
        Ok(Self { slots, preparation: None })
    }

    /// A pool of `entries`, each prepared (decomposition through `cache`) the first time
    /// [`ObjectPool::get`] asks for it. Fails on an empty list. A broken object is an error
    /// naming it at its first use: a set with a broken object is fixed, not silently trained
    /// without it ([`ObjectPool::prepare`] finds every one up front).
    pub fn lazy(
        entries: &[&ManifestEntry],
        params: &ObjectParams,
        cache: &DecompositionCache,
    ) -> Result<Self, EnvError> {
        if entries.is_empty() {
            return Err(EnvError::NoObjects("the object list is empty".into()));
        }
        let slots = entries
            .iter()
            .map(|e| Slot { id: e.id.clone(), entry: Some((*e).clone()), prepared: OnceLock::new() })
            .collect();
        Ok(Self { slots, preparation: Some((params.clone(), cache.clone())) })
    }

    /// [`ObjectPool::lazy`], with every object prepared now, in parallel, calling `tick` after
    /// each: for runs that would rather fail at the start than at an object's first draw.
    pub fn prepare(
        entries: &[&ManifestEntry],
        params: &ObjectParams,
        cache: &DecompositionCache,
        tick: &(dyn Fn() + Sync),
    ) -> Result<Self, EnvError> {
        let pool = Self::lazy(entries, params, cache)?;
        (0..pool.len()).into_par_iter().try_for_each(|i| {
            pool.get(i)?;
            tick();
            Ok::<_, EnvError>(())
        })?;
        Ok(pool)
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
        self.slots.len()
    }

    /// Whether the pool is empty (never: construction refuses that).
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// Object `i`'s id, prepared or not.
    pub fn id(&self, i: usize) -> &str {
        &self.slots[i].id
    }

    /// Object `i`, prepared now if this is its first use. Two environments that draw it at
    /// once may both prepare it; the result is the same and one copy is kept.
    pub fn get(&self, i: usize) -> Result<&Arc<PreparedObject>, EnvError> {
        let slot = &self.slots[i];
        if let Some(prepared) = slot.prepared.get() {
            return Ok(prepared);
        }
        let (Some(entry), Some((params, cache))) = (&slot.entry, &self.preparation) else {
            unreachable!("a slot without a prepared object has its entry")
        };
        let prepared = entry.prepare(params, cache)?;
        tracing::debug!(id = %entry.id, pieces = prepared.pieces.len(), "prepared object");
        Ok(slot.prepared.get_or_init(|| Arc::new(prepared)))
    }
}

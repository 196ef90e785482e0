//! A dataset directory filled object by object, resumably: an object whose file is already
//! there and reads back is skipped, temporary files of an interrupted write are removed, and
//! the manifest is rewritten after every object, so a run killed at any point and started
//! again finishes the same directory.

use std::path::Path;

use unidex_common::objects::{DecompositionCache, ManifestEntry, ObjectParams};

use crate::error::ProposerError;
use crate::synth::dataset::{DatasetManifest, FORMAT, ManifestObject, ObjectGrasps, remove_stale_temp_files};
use crate::synth::synthesizer::{SynthProgress, Synthesizer, object_seed};

/// What a directory run tells its caller as it goes (progress bars, logs). Every method has a
/// no-op default; `()` observes nothing.
pub trait SynthObserver: Sync {
    /// Object `index` of `of` (`id`) is next.
    fn object_started(&self, _id: &str, _index: usize, _of: usize) {}
    /// How far the current object has come.
    fn progress(&self, _id: &str, _progress: SynthProgress) {}
    /// An existing file could not be read and is synthesised again.
    fn unreadable(&self, _id: &str, _error: &ProposerError) {}
    /// Object `id` is done: `skipped` when its file was already complete.
    fn object_finished(&self, _id: &str, _grasps: &ObjectGrasps, _skipped: bool) {}
}

impl SynthObserver for () {}

/// One object's result in a directory run.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectOutcome {
    /// Its grasps, synthesised now or read back.
    pub grasps: ObjectGrasps,
    /// Whether its file was already complete (nothing was synthesised).
    pub skipped: bool,
}

/// Synthesises `count` grasps of each of `entries` into `dir` (one file each and the
/// manifest), under run seed `seed` (each object's seed is [`object_seed`]). Objects are
/// prepared (convex pieces through `cache`) only when they need synthesis.
///
/// A file already there that reads back is kept if it was made with the same parameters and
/// seed; one made otherwise, or written in another format version, is an error naming it, so a
/// directory never mixes configurations and nothing another version wrote is overwritten. An
/// unreadable file is reported to `observer` and synthesised again.
pub fn synthesize_into(
    synth: &Synthesizer,
    dir: &Path,
    entries: &[&ManifestEntry],
    count: usize,
    seed: u64,
    objects: (&ObjectParams, &DecompositionCache),
    observer: &dyn SynthObserver,
) -> Result<Vec<ObjectOutcome>, ProposerError> {
    std::fs::create_dir_all(dir).map_err(|e| ProposerError::from(e).with_path(dir))?;
    remove_stale_temp_files(dir)?;
    let config = synth.config_json()?;
    let manifest_config = serde_json::to_value(synth.params()).map_err(|e| ProposerError::InvalidParams {
        what: "synth",
        problem: format!("cannot be written as JSON: {e}"),
    })?;
    let mut manifest =
        DatasetManifest { format: FORMAT.to_owned(), config: manifest_config, objects: Vec::new() };
    let mut outcomes = Vec::with_capacity(entries.len());
    for (index, entry) in entries.iter().enumerate() {
        observer.object_started(&entry.id, index, entries.len());
        let seed_of_object = object_seed(seed, &entry.id);
        let file = ObjectGrasps::file_name(&entry.id);
        let path = dir.join(&file);
        let existing = match path.exists().then(|| ObjectGrasps::read(&path)) {
            Some(Ok(grasps)) => {
                if grasps.config != config || grasps.seed != seed_of_object || grasps.grasps.len() != count {
                    return Err(ProposerError::BadDataset {
                        problem: format!(
                            "made with other parameters, seed or grasp count ({} grasps, seed {}); \
                             synthesise into another directory or remove it",
                            grasps.grasps.len(),
                            grasps.seed
                        ),
                    }
                    .with_path(&path));
                }
                Some(grasps)
            }
            Some(Err(e)) if e.is_other_format() => return Err(e),
            Some(Err(e)) => {
                observer.unreadable(&entry.id, &e);
                None
            }
            None => None,
        };
        let skipped = existing.is_some();
        let grasps = match existing {
            Some(grasps) => grasps,
            None => {
                let prepared = entry.prepare(objects.0, objects.1)?;
                let progress = |p: SynthProgress| observer.progress(&entry.id, p);
                let grasps = synth.object(
                    &prepared,
                    &entry.category,
                    entry.scale,
                    count,
                    seed_of_object,
                    &progress,
                )?;
                grasps.write(&path)?;
                grasps
            }
        };
        manifest.objects.push(ManifestObject {
            id: entry.id.clone(),
            category: entry.category.clone(),
            scale: entry.scale,
            seed: seed_of_object,
            file,
            grasps: grasps.grasps.len(),
            valid: grasps.valid_count(),
            held: grasps.held_count(),
        });
        manifest.write(dir)?;
        observer.object_finished(&entry.id, &grasps, skipped);
        outcomes.push(ObjectOutcome { grasps, skipped });
    }
    Ok(outcomes)
}

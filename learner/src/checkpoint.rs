//! Checkpoints: the weights (`weights.safetensors`, the names of `policy`, opens in Python),
//! the optimiser state (`optimizer.safetensors`) and the run's configuration and counters
//! (`state.json`), each replaced atomically so a crash never leaves a half-written checkpoint.
//! The configuration is stored whole, so a checkpoint of a run with `--ppo` overrides can be
//! evaluated and resumed without knowing them.

use std::path::Path;

use anyhow::Context;
use serde::{Deserialize, Serialize};
use unidex_common::atomic_file::write_atomically;
use unidex_common::policy::PpoConfig;

/// Counters that continue across resumes.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Counters {
    /// Environment steps consumed.
    pub env_steps: u64,
    /// The best evaluation success rate of a judged window so far, whose weights `best/`
    /// holds (`null` until a window has a success).
    #[serde(default)]
    pub best_eval_success: Option<f64>,
    /// The newest chunk taken from each actor id: a chunk seen before the checkpoint is not
    /// trained on again after a resume. One entry per id (its newest process), so the map
    /// grows with the actors' names, not with their restarts.
    #[serde(default)]
    pub last_chunk: std::collections::BTreeMap<String, LastChunk>,
}

/// Where one actor id's chunk sequence stands.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LastChunk {
    /// The actor process's incarnation.
    pub incarnation: u64,
    /// Its newest chunk's sequence number.
    pub seq: u64,
}

/// What `state.json` holds: the preset's name and the configuration's hash (for people and
/// scripts), the configuration itself and the counters.
#[derive(Serialize, Deserialize)]
struct State {
    preset: String,
    config_hash: String,
    config: PpoConfig,
    counters: Counters,
}

/// One checkpoint in memory.
pub struct Checkpoint {
    /// The run's configuration; a resume with another one is refused.
    pub config: PpoConfig,
    /// The counters.
    pub counters: Counters,
    /// The policy's safetensors.
    pub weights: Vec<u8>,
    /// The optimiser's safetensors.
    pub optimizer: Vec<u8>,
}

impl Checkpoint {
    /// Writes the three files into `dir` (created if missing), each through a temporary file
    /// renamed over the old one.
    pub fn save(&self, dir: &Path) -> anyhow::Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let state = State {
            preset: self.config.preset.clone(),
            config_hash: self.config.hash(),
            config: self.config.clone(),
            counters: self.counters.clone(),
        };
        // Weights and optimiser first: a state.json always describes files at least as new.
        write_atomic(&dir.join("weights.safetensors"), &self.weights)?;
        write_atomic(&dir.join("optimizer.safetensors"), &self.optimizer)?;
        write_atomic(&dir.join("state.json"), &serde_json::to_vec_pretty(&state)?)?;
        Ok(())
    }

    /// Whether `dir` holds a checkpoint (its `state.json`, written last).
    pub fn exists(dir: &Path) -> bool {
        dir.join("state.json").is_file()
    }

    /// Reads the checkpoint in `dir`.
    pub fn load(dir: &Path) -> anyhow::Result<Self> {
        let read = |name: &str| {
            let path = dir.join(name);
            std::fs::read(&path).with_context(|| format!("reading checkpoint file {}", path.display()))
        };
        let path = dir.join("state.json");
        let state: State = serde_json::from_slice(&read("state.json")?)
            .with_context(|| format!("{}: not a unidex checkpoint state", path.display()))?;
        anyhow::ensure!(
            state.config.hash() == state.config_hash,
            "{}: the configuration does not match its hash {} (edited by hand?)",
            path.display(),
            state.config_hash
        );
        Ok(Self {
            config: state.config,
            counters: state.counters,
            weights: read("weights.safetensors")?,
            optimizer: read("optimizer.safetensors")?,
        })
    }
}

fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    write_atomically(path, bytes).with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_names_a_missing_file() {
        let dir = tempfile::tempdir().unwrap();
        let c = Checkpoint {
            config: PpoConfig::smoke(),
            counters: Counters {
                env_steps: 42,
                best_eval_success: Some(0.75),
                last_chunk: [("a1".to_owned(), LastChunk { incarnation: 0xff, seq: 9 })].into(),
            },
            weights: vec![1, 2, 3],
            optimizer: vec![4],
        };
        c.save(dir.path()).unwrap();
        let back = Checkpoint::load(dir.path()).unwrap();
        assert_eq!((back.counters.env_steps, back.weights, back.optimizer), (42, vec![1, 2, 3], vec![4]));
        assert_eq!(back.config, PpoConfig::smoke());
        // A configuration edited without its hash is refused, naming the file.
        let state = dir.path().join("state.json");
        let edited = std::fs::read_to_string(&state).unwrap().replace("\"epochs\": 2", "\"epochs\": 3");
        std::fs::write(&state, edited).unwrap();
        let e = Checkpoint::load(dir.path()).err().unwrap();
        assert!(format!("{e:#}").contains("state.json") && format!("{e:#}").contains("hash"), "{e:#}");
        c.save(dir.path()).unwrap();
        std::fs::remove_file(dir.path().join("optimizer.safetensors")).unwrap();
        let e = Checkpoint::load(dir.path()).err().unwrap();
        assert!(format!("{e:#}").contains("optimizer.safetensors"), "{e:#}");
    }
}

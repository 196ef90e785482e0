//! Checkpoints: the weights (`weights.safetensors`, the names of `policy`, opens in Python),
//! the optimiser state (`optimizer.safetensors`) and the run's counters (`state.json`), each
//! replaced atomically so a crash never leaves a half-written checkpoint.

use std::path::Path;

use anyhow::Context;
use serde::{Deserialize, Serialize};
use unidex_common::atomic_file::write_atomically;

/// Counters that continue across resumes.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counters {
    /// Environment steps consumed.
    pub env_steps: u64,
}

/// What `state.json` holds beside the counters.
#[derive(Serialize, Deserialize)]
struct State {
    preset: String,
    config_hash: String,
    counters: Counters,
}

/// One checkpoint in memory.
pub struct Checkpoint {
    /// The preset's name.
    pub preset: String,
    /// The configuration's hash; a resume with another configuration is refused.
    pub config_hash: String,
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
            preset: self.preset.clone(),
            config_hash: self.config_hash.clone(),
            counters: self.counters.clone(),
        };
        // Weights and optimiser first: a state.json always describes files at least as new.
        write_atomic(&dir.join("weights.safetensors"), &self.weights)?;
        write_atomic(&dir.join("optimizer.safetensors"), &self.optimizer)?;
        write_atomic(&dir.join("state.json"), &serde_json::to_vec_pretty(&state)?)?;
        Ok(())
    }

    /// Reads the checkpoint in `dir`.
    pub fn load(dir: &Path) -> anyhow::Result<Self> {
        let read = |name: &str| {
            let path = dir.join(name);
            std::fs::read(&path).with_context(|| format!("reading checkpoint file {}", path.display()))
        };
        let state: State = serde_json::from_slice(&read("state.json")?).with_context(|| {
            format!("{}: not a unidex checkpoint state", dir.join("state.json").display())
        })?;
        Ok(Self {
            preset: state.preset,
            config_hash: state.config_hash,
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
            preset: "smoke".into(),
            config_hash: "h".into(),
            counters: Counters { env_steps: 42 },
            weights: vec![1, 2, 3],
            optimizer: vec![4],
        };
        c.save(dir.path()).unwrap();
        let back = Checkpoint::load(dir.path()).unwrap();
        assert_eq!((back.counters.env_steps, back.weights, back.optimizer), (42, vec![1, 2, 3], vec![4]));
        std::fs::remove_file(dir.path().join("optimizer.safetensors")).unwrap();
        let e = Checkpoint::load(dir.path()).err().unwrap();
        assert!(format!("{e:#}").contains("optimizer.safetensors"), "{e:#}");
    }
}

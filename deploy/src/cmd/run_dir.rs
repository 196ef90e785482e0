//! The run directory of `unidex train`: where a run's checkpoint, metrics and learning curve
//! go, and the summary that closes the run and names them.
//!
//! ```text
//! runs/<run>__<preset>__<seed>__<unix time>/   (or --checkpoint-dir)
//!   weights.safetensors, optimizer.safetensors, state.json   the checkpoint (and best/)
//!   metrics.jsonl                                            one line per update
//!   curve.png                                                `unidex plot` of metrics.jsonl
//!   summary.json                                             what the closing summary says
//! ```

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use serde::Serialize;
use unidex_common::atomic_file::write_atomically;
use unidex_common::msg::Metrics;

/// Updates averaged at each end of the run for the first and last figures: one update's
/// success rate is a mean over the few episodes that ended in it.
const ENDS: usize = 10;

/// The default run directory: `runs/<run>__<preset>__<seed>__<unix seconds>` in the working
/// directory, so runs never overwrite each other.
pub(crate) fn default_dir(run: &str, preset: &str, seed: u64) -> PathBuf {
    let unix = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    PathBuf::from("runs").join(format!("{run}__{preset}__{seed}__{unix}"))
}

/// A run's metrics as they arrive, kept in `metrics.jsonl` and for the summary.
pub(crate) struct RunLog {
    dir: PathBuf,
    metrics: std::io::BufWriter<std::fs::File>,
    /// A write to `metrics.jsonl` failed (a full disk): said once, and training goes on.
    write_failed: bool,
    records: Vec<Metrics>,
    started: Instant,
}

/// What a finished run did, as `summary.json` holds it.
#[derive(Debug, Serialize)]
pub(crate) struct RunSummary {
    /// Updates (weights versions) at the end, counting those before a resume.
    pub updates: u64,
    /// Environment steps trained on.
    pub env_steps: u64,
    /// Seconds from start to the end of this process's run.
    pub wall_s: f64,
    /// Mean success rate and return over the first and the last updates with episodes
    /// ([`ENDS`] at most each); `None` where no episode ended.
    pub success_first: Option<f64>,
    /// See `success_first`.
    pub success_last: Option<f64>,
    /// See `success_first`.
    pub return_first: Option<f64>,
    /// See `success_first`.
    pub return_last: Option<f64>,
    /// The mean action's success on the evaluation environments, last updates, if any ran.
    pub eval_success_last: Option<f64>,
    /// The run directory (checkpoint, `metrics.jsonl`, `curve.png`).
    pub dir: PathBuf,
    /// The command that evaluates the checkpoint on the run's objects.
    pub evaluate: String,
}

impl RunLog {
    /// Starts the log in `dir` (created), appending to its `metrics.jsonl` (a resumed run
    /// continues the file).
    pub(crate) fn create(dir: &Path) -> anyhow::Result<Self> {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating the run directory {}", dir.display()))?;
        let path = dir.join("metrics.jsonl");
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .with_context(|| format!("opening {}", path.display()))?;
        Ok(Self {
            dir: dir.to_owned(),
            metrics: std::io::BufWriter::new(file),
            write_failed: false,
            records: Vec::new(),
            started: Instant::now(),
        })
    }

    /// Appends one update's metrics (flushed, so `unidex plot` can read a run in progress).
    /// A failed write is logged once and the run goes on: the checkpoint matters more.
    pub(crate) fn push(&mut self, m: Metrics) {
        let line = [m.encode(), b"\n".to_vec()].concat();
        if let Err(e) = self.metrics.write_all(&line).and_then(|()| self.metrics.flush()) {
            if !self.write_failed {
                let path = self.dir.join("metrics.jsonl");
                tracing::error!(path = %path.display(), "{e}; training goes on, the metrics file is incomplete");
            }
            self.write_failed = true;
        }
        self.records.push(m);
    }

    /// Closes the run: draws `curve.png` (when there were updates), writes `summary.json` and
    /// returns the summary, whose `evaluate` runs `evaluate_args` on the checkpoint.
    pub(crate) fn finish(mut self, evaluate_args: &[String]) -> anyhow::Result<RunSummary> {
        self.metrics.flush().context("flushing metrics.jsonl")?;
        let with_episodes: Vec<&Metrics> = self.records.iter().filter(|m| m.episodes > 0).collect();
        let ends = ENDS.min(with_episodes.len().div_ceil(2)).max(1);
        let mean = |ms: &[&Metrics], f: fn(&Metrics) -> Option<f64>| {
            let v: Vec<f64> = ms.iter().filter_map(|m| f(m)).collect();
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        };
        let first = &with_episodes[..ends.min(with_episodes.len())];
        let last = &with_episodes[with_episodes.len().saturating_sub(ends)..];
        let evals: Vec<&Metrics> = self.records.iter().filter(|m| m.eval_episodes > 0).collect();
        let eval_last = &evals[evals.len().saturating_sub(ENDS)..];
        let end = self.records.last();
        let mut evaluate = vec![
            "unidex".to_owned(),
            "env".into(),
            "rollout".into(),
            "--policy".into(),
            "checkpoint".into(),
            "--checkpoint".into(),
            self.dir.display().to_string(),
            "--episodes".into(),
            "64".into(),
            "--envs".into(),
            "8".into(),
        ];
        evaluate.extend_from_slice(evaluate_args);
        let summary = RunSummary {
            updates: end.map_or(0, |m| m.updates),
            env_steps: end.map_or(0, |m| m.env_steps),
            wall_s: self.started.elapsed().as_secs_f64(),
            success_first: mean(first, |m| m.success_rate),
            success_last: mean(last, |m| m.success_rate),
            return_first: mean(first, |m| m.episode_return),
            return_last: mean(last, |m| m.episode_return),
            eval_success_last: mean(eval_last, |m| m.eval_success_rate),
            dir: self.dir.clone(),
            evaluate: evaluate.join(" "),
        };
        if !self.records.is_empty() {
            super::plot::run(&self.dir.join("metrics.jsonl"), &self.dir.join("curve.png"), None)?;
        }
        let json = serde_json::to_vec_pretty(&summary)?;
        let path = self.dir.join("summary.json");
        write_atomically(&path, &json).with_context(|| format!("writing {}", path.display()))?;
        Ok(summary)
    }
}

impl std::fmt::Display for RunSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let figure =
            |v: Option<f64>, digits: usize| v.map_or_else(|| "–".to_owned(), |v| format!("{v:.digits$}"));
        writeln!(
            f,
            "trained {} updates, {} env steps in {:.0} s ({:.0} env steps/s)",
            self.updates,
            self.env_steps,
            self.wall_s,
            self.env_steps as f64 / self.wall_s.max(1e-9)
        )?;
        writeln!(
            f,
            "  success {} → {}, return {} → {} (first → last updates with episodes)",
            figure(self.success_first, 2),
            figure(self.success_last, 2),
            figure(self.return_first, 1),
            figure(self.return_last, 1)
        )?;
        if self.eval_success_last.is_some() {
            writeln!(
                f,
                "  evaluation (mean action) success at the end: {}",
                figure(self.eval_success_last, 2)
            )?;
        }
        writeln!(f, "  checkpoint, metrics.jsonl, curve.png and summary.json in {}", self.dir.display())?;
        write!(f, "  evaluate it: {}", self.evaluate)
    }
}

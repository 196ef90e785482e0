//! The learner role: consumes rollout chunks over zenoh, runs PPO updates, publishes weights
//! after every update and metrics with them, and checkpoints.
//!
//! Staleness: a chunk acted by weights more than `max_staleness` versions older than the
//! current ones is dropped and counted (not corrected: PPO's clipped ratio already bounds the
//! off-policy error of the chunks it keeps); so is one acted by a version ahead of the
//! current one, which only a learner restarted from an older checkpoint receives (the
//! weights that acted it are gone with the crash).
//!
//! Sequence: each actor process numbers its chunks; one whose number was seen already is
//! dropped (`duplicate_chunks`), and a jump counts the chunks lost on the way (`lost_chunks`),
//! so no step is trained on twice, across resumes too (the numbers are checkpointed).

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use unidex_common::env::{EpisodeStats, RewardTerms};
use unidex_common::msg::{Keys, Losses, Metrics, RolloutChunk, WeightsMsg};
use zenoh::Wait;
use zenoh::handlers::RingChannel;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;

use crate::checkpoint::{Checkpoint, Counters, LastChunk};
use unidex_common::policy::{PolicyDims, PpoConfig, math_pool};

use crate::{Ppo, PpoBatch, Rollout, gae};

/// Evaluation episodes each judgement of the best checkpoint reads: about a minute of the
/// `cpu` preset's 8 evaluation environments.
pub const BEST_EVAL_WINDOW: u64 = 64;

/// Chunks the learner holds while it updates; beyond it, the oldest are dropped. A count, not
/// bytes: 25 MB of 2-env `cpu` chunks (25 KB each), and more as chunks grow with `--envs` and
/// the cloud size.
pub const CHUNK_QUEUE: usize = 1024;

/// The best checkpoint's folder inside the checkpoint directory.
pub const BEST_DIR: &str = "best";

/// How the learner runs.
#[derive(Clone, Debug)]
pub struct TrainerConfig {
    /// The hyper-parameters and networks.
    pub ppo: PpoConfig,
    /// Observation and action widths of the run's environments.
    pub dims: PolicyDims,
    /// Chunks more than this many versions behind are dropped.
    pub max_staleness: u64,
    /// Where checkpoints go (none: no checkpoints).
    pub checkpoint_dir: Option<PathBuf>,
    /// Checkpoint every this many updates (and when stopped).
    pub checkpoint_every: u64,
    /// Continue from the checkpoint in `checkpoint_dir`.
    pub resume: bool,
    /// Stop after this many updates in all (resumes included).
    pub max_updates: Option<u64>,
    /// Math threads for the update.
    pub threads: usize,
    /// Seed of the networks' initialisation and minibatch shuffling.
    pub seed: u64,
}

/// The learner's state between updates.
pub struct Trainer {
    cfg: TrainerConfig,
    run: String,
    ppo: Ppo,
    /// The update's math threads (denormals flushed), made once.
    pool: rayon::ThreadPool,
    counters: Counters,
    pending: Vec<RolloutChunk>,
    pending_samples: usize,
    /// Evaluation episodes since the last judgement of the best checkpoint.
    eval_window: EpisodeTally,
    actors: BTreeSet<String>,
    /// Chunks taken from each actor id by this process.
    chunks_by_actor: BTreeMap<String, u64>,
    refused: u64,
    stale: u64,
    duplicates: u64,
    lost: u64,
    started: Instant,
    last_update: Instant,
}

impl Trainer {
    /// A fresh learner, or the one checkpointed in `checkpoint_dir` with `resume`.
    pub fn new(run: &str, cfg: TrainerConfig) -> anyhow::Result<Self> {
        let mut ppo = Ppo::new(cfg.ppo.clone(), cfg.dims, cfg.seed);
        let mut counters = Counters::default();
        if cfg.resume {
            let dir = cfg.checkpoint_dir.as_ref().context("--resume needs a checkpoint directory")?;
            let ckpt = Checkpoint::load(dir)?;
            anyhow::ensure!(
                ckpt.config.hash() == cfg.ppo.hash(),
                "{}: the checkpoint was written with another configuration (preset {:?}, hash {})",
                dir.display(),
                ckpt.config.preset,
                ckpt.config.hash()
            );
            ppo.load_weights(&ckpt.weights)?;
            ppo.load_optimizer_safetensors(&ckpt.optimizer)?;
            counters = ckpt.counters;
            tracing::info!(dir = %dir.display(), version = ppo.updates(), "resumed");
        }
        let now = Instant::now();
        Ok(Self {
            pool: math_pool(cfg.threads)?,
            cfg,
            run: run.to_owned(),
            ppo,
            counters,
            pending: Vec::new(),
            pending_samples: 0,
            eval_window: EpisodeTally::default(),
            actors: BTreeSet::new(),
            chunks_by_actor: BTreeMap::new(),
            refused: 0,
            stale: 0,
            duplicates: 0,
            lost: 0,
            started: now,
            last_update: now,
        })
    }

    /// The weights version now published (the number of updates).
    pub fn version(&self) -> u64 {
        self.ppo.updates()
    }

    /// The current weights as a message's bytes.
    pub fn weights(&self) -> anyhow::Result<Vec<u8>> {
        Ok(WeightsMsg::encode(self.ppo.policy(), self.version(), self.ppo.config())?)
    }

    /// Takes a chunk's bytes: refused (undecodable, foreign, NaN, wrong widths), duplicate
    /// and stale ones are counted and dropped.
    pub fn offer(&mut self, bytes: &[u8]) {
        let chunk = match RolloutChunk::decode(bytes) {
            Ok(c) if c.obs_dim != self.cfg.dims.state || c.action_dim != self.cfg.dims.action => {
                self.refuse(format!(
                    "chunk from {} has widths {}/{}, the run's are {}/{}",
                    c.actor, c.obs_dim, c.action_dim, self.cfg.dims.state, self.cfg.dims.action
                ));
                return;
            }
            Ok(c) => c,
            Err(e) => {
                self.refuse(e.to_string());
                return;
            }
        };
        let next = LastChunk { incarnation: chunk.incarnation, seq: chunk.seq };
        // Another incarnation under the id is a restarted actor: a new sequence begins.
        match self.counters.last_chunk.get(&chunk.actor) {
            Some(last) if last.incarnation == next.incarnation && next.seq <= last.seq => {
                self.duplicates += 1;
                tracing::warn!(actor = %chunk.actor, seq = next.seq, last = last.seq, "a chunk seen before was dropped");
                return;
            }
            Some(last) if last.incarnation == next.incarnation && next.seq > last.seq + 1 => {
                let lost = next.seq - last.seq - 1;
                self.lost += lost;
                tracing::info!(actor = %chunk.actor, lost, "chunks lost on the way");
            }
            _ => {}
        }
        self.counters.last_chunk.insert(chunk.actor.clone(), next);
        let window = self.version().saturating_sub(self.cfg.max_staleness)..=self.version();
        if !window.contains(&chunk.policy_version) {
            self.stale += 1;
            tracing::debug!(actor = %chunk.actor, version = chunk.policy_version, "stale chunk dropped");
            return;
        }
        *self.chunks_by_actor.entry(chunk.actor.clone()).or_default() += 1;
        self.pending_samples += chunk.samples();
        self.pending.push(chunk);
    }

    fn refuse(&mut self, why: String) {
        self.refused += 1;
        tracing::warn!(refused = self.refused, "refused a rollout message: {why}");
    }

    /// Whether enough samples wait for an update.
    pub fn ready(&self) -> bool {
        self.pending_samples >= self.cfg.ppo.samples_per_update
    }

    /// One PPO update on the pending chunks; the metrics of it.
    pub fn update(&mut self) -> anyhow::Result<Metrics> {
        let chunks = std::mem::take(&mut self.pending);
        self.pending_samples = 0;
        let (batch, summary) = batch_of(&chunks, &self.cfg.ppo)?;
        let stats = self.pool.install(|| self.ppo.update(&batch))?.mean;
        let samples = batch.object.len() as u64;
        self.counters.env_steps += samples;
        let elapsed = self.last_update.elapsed().as_secs_f64();
        self.last_update = Instant::now();
        let mut m = Metrics::new(&self.run);
        m.wall_s = self.started.elapsed().as_secs_f64();
        m.version = self.version();
        m.updates = self.version();
        m.env_steps = self.counters.env_steps;
        m.fps = samples as f64 / elapsed.max(1e-9);
        m.actors = self.actors.len();
        (m.episodes, m.success_rate, m.episode_return) = summary.training.figures();
        (m.eval_episodes, m.eval_success_rate, m.eval_episode_return) = summary.eval.figures();
        self.eval_window.merge(&summary.eval);
        m.reward_terms = RewardTerms::NAMES
            .iter()
            .zip(summary.term_sums)
            .map(|(name, sum)| ((*name).to_owned(), sum / samples.max(1) as f64))
            .collect::<BTreeMap<_, _>>();
        m.losses = Losses {
            policy: f64::from(stats.policy_loss),
            value: f64::from(stats.value_loss),
            clip_fraction: f64::from(stats.clip_fraction),
        };
        m.kl = f64::from(stats.kl);
        m.entropy = f64::from(stats.entropy);
        m.lr = f64::from(stats.lr);
        m.stale_chunks = self.stale;
        m.refused_messages = self.refused;
        m.duplicate_chunks = self.duplicates;
        m.lost_chunks = self.lost;
        m.chunks_by_actor = self.chunks_by_actor.clone();
        Ok(m)
    }

    /// Writes a checkpoint (atomically) if a directory is set.
    pub fn checkpoint(&self) -> anyhow::Result<()> {
        let Some(dir) = &self.cfg.checkpoint_dir else { return Ok(()) };
        self.snapshot()?.save(dir)?;
        tracing::info!(dir = %dir.display(), version = self.version(), "checkpoint written");
        Ok(())
    }

    /// Judges the evaluation episodes gathered since the last judgement once there are
    /// [`BEST_EVAL_WINDOW`]: a success rate above the best so far becomes the best, and the
    /// current weights a whole checkpoint in `checkpoint_dir/best` (`env rollout --policy
    /// checkpoint --checkpoint D/best` acts with it). PPO can lose a grasp it had minutes
    /// before (`BENCHMARKS.md`, "Run C, a reverse start curriculum"); the last checkpoint alone would keep only
    /// what the run ended with. The window's episodes were played by the few versions before
    /// the one written.
    pub fn keep_best(&mut self) -> anyhow::Result<()> {
        let Some(rate) = self.eval_window.judge(BEST_EVAL_WINDOW) else { return Ok(()) };
        if rate <= self.counters.best_eval_success.unwrap_or(0.0) {
            return Ok(());
        }
        self.counters.best_eval_success = Some(rate);
        let Some(dir) = &self.cfg.checkpoint_dir else { return Ok(()) };
        let best = dir.join(BEST_DIR);
        self.snapshot()?.save(&best)?;
        tracing::info!(dir = %best.display(), version = self.version(), eval_success = rate, "best checkpoint written");
        Ok(())
    }

    fn snapshot(&self) -> anyhow::Result<Checkpoint> {
        Ok(Checkpoint {
            config: self.cfg.ppo.clone(),
            counters: self.counters.clone(),
            weights: self.ppo.policy().to_safetensors()?,
            optimizer: self.ppo.optimizer_to_safetensors()?,
        })
    }

    /// Whether `max_updates` is reached.
    pub fn done(&self) -> bool {
        self.cfg.max_updates.is_some_and(|m| self.version() >= m)
    }
}

/// What a batch's samples and finished episodes add up to.
#[derive(Default)]
struct BatchSummary {
    training: EpisodeTally,
    eval: EpisodeTally,
    term_sums: [f64; RewardTerms::NAMES.len()],
}

/// Counts and sums over finished episodes.
#[derive(Default)]
struct EpisodeTally {
    episodes: u64,
    successes: u64,
    return_sum: f64,
}

impl EpisodeTally {
    fn merge(&mut self, other: &EpisodeTally) {
        self.episodes += other.episodes;
        self.successes += other.successes;
        self.return_sum += other.return_sum;
    }

    /// The success rate once `window` episodes are counted, emptying the tally: windows do
    /// not overlap, so one lucky streak is judged once.
    fn judge(&mut self, window: u64) -> Option<f64> {
        if self.episodes < window.max(1) {
            return None;
        }
        let rate = self.successes as f64 / self.episodes as f64;
        *self = Self::default();
        Some(rate)
    }

    fn add(&mut self, episodes: &[EpisodeStats]) {
        for e in episodes {
            self.episodes += 1;
            self.successes += u64::from(e.success);
            self.return_sum += f64::from(e.episode_return);
        }
    }

    /// (episodes, success rate, mean return); the rates are `None` without episodes.
    fn figures(&self) -> (u64, Option<f64>, Option<f64>) {
        let n = self.episodes as f64;
        let some = self.episodes > 0;
        (self.episodes, some.then(|| self.successes as f64 / n), some.then(|| self.return_sum / n))
    }
}

/// The PPO batch of `chunks`: GAE per chunk (truncations bootstrap), samples flattened,
/// object clouds concatenated with each chunk's indices shifted.
fn batch_of(chunks: &[RolloutChunk], cfg: &PpoConfig) -> anyhow::Result<(PpoBatch, BatchSummary)> {
    let mut b = PpoBatch::default();
    let mut s = BatchSummary::default();
    for c in chunks {
        let truncated: Vec<bool> = c.truncated.iter().map(|&f| f == 1).collect();
        let rollout = Rollout {
            steps: c.steps,
            envs: c.envs,
            rewards: &c.rewards,
            values: &c.values,
            truncated: &truncated,
            bootstrap: &c.bootstrap,
        };
        let (adv, ret) = gae(&rollout, cfg.gamma, cfg.gae_lambda)?;
        let offset = if c.cloud_points == 0 { 0 } else { (b.clouds.len() / (3 * c.cloud_points)) as u32 };
        b.states.extend_from_slice(&c.obs);
        b.object.extend(c.cloud_index.iter().map(|k| k + offset));
        b.clouds.extend_from_slice(&c.clouds);
        b.actions.extend_from_slice(&c.actions);
        b.log_probs.extend_from_slice(&c.log_probs);
        b.values.extend_from_slice(&c.values);
        b.advantages.extend(adv);
        b.returns.extend(ret);
        s.training.add(&c.episodes);
        s.eval.add(&c.eval_episodes);
        for row in c.reward_terms.chunks_exact(RewardTerms::NAMES.len()) {
            for (sum, v) in s.term_sums.iter_mut().zip(row) {
                *sum += f64::from(*v);
            }
        }
    }
    Ok((b, s))
}

/// Runs the learner on `session` until `stop` is set or `max_updates` is reached; checkpoints
/// on the way out. Returns the last version.
pub fn run(
    session: &zenoh::Session,
    keys: &Keys,
    trainer: &mut Trainer,
    stop: &AtomicBool,
) -> anyhow::Result<u64> {
    let zerr = |e: zenoh::Error| anyhow!(e);
    let _token = session.liveliness().declare_token(keys.learner_token()).wait().map_err(zerr)?;
    // A ring, not a FIFO: while an update runs, chunks wait here, and when they outrun the
    // learner the oldest go (counted as lost by their sequence numbers). A FIFO that fills
    // blocks zenoh's receiving task, and the router then closes the learner's link.
    let chunks = session
        .declare_subscriber(keys.all_rollouts())
        .with(RingChannel::new(CHUNK_QUEUE))
        .wait()
        .map_err(zerr)?;
    let actors =
        session.liveliness().declare_subscriber(keys.all_actors()).history(true).wait().map_err(zerr)?;
    let block = CongestionControl::Block;
    let weights = session.declare_publisher(keys.weights()).congestion_control(block).wait().map_err(zerr)?;
    let metrics = session.declare_publisher(keys.metrics()).congestion_control(block).wait().map_err(zerr)?;
    let publish_weights = |t: &Trainer| -> anyhow::Result<()> {
        let bytes = t.weights()?;
        tracing::debug!(version = t.version(), bytes = bytes.len(), "weights out");
        weights.put(bytes).wait().map_err(zerr)
    };
    publish_weights(trainer)?;
    tracing::info!(version = trainer.version(), "weights published; waiting for rollouts");
    // A joining actor gets the current weights at once (below); this slow republish is the
    // safety net for one whose subscription was not yet known when its token arrived.
    let republish = Duration::from_secs(10);
    let mut last_publish = Instant::now();
    while !stop.load(Ordering::Relaxed) && !trainer.done() {
        while let Ok(Some(token)) = actors.try_recv() {
            let id = Keys::last_chunk(token.key_expr().as_str()).to_owned();
            match token.kind() {
                SampleKind::Put => {
                    tracing::info!(actor = %id, "actor joined");
                    trainer.actors.insert(id);
                    publish_weights(trainer)?;
                    last_publish = Instant::now();
                }
                SampleKind::Delete => {
                    tracing::info!(actor = %id, "actor left");
                    trainer.actors.remove(&id);
                }
            }
        }
        if let Ok(Some(sample)) = chunks.recv_timeout(Duration::from_millis(50)) {
            trainer.offer(&sample.payload().to_bytes());
        }
        if trainer.ready() {
            let m = trainer.update()?;
            publish_weights(trainer)?;
            last_publish = Instant::now();
            metrics.put(m.encode()).wait().map_err(zerr)?;
            tracing::info!(
                version = m.version,
                fps = m.fps as u64,
                // No episode has finished yet: a dash, not NaN.
                success = %m.success_rate.map_or_else(|| "–".to_owned(), |s| format!("{s:.3}")),
                "update"
            );
            if trainer.cfg.checkpoint_every > 0 && m.updates % trainer.cfg.checkpoint_every == 0 {
                trainer.checkpoint()?;
            }
            trainer.keep_best()?;
        } else if last_publish.elapsed() > republish {
            publish_weights(trainer)?;
            last_publish = Instant::now();
        }
    }
    trainer.checkpoint()?;
    Ok(trainer.version())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tally(episodes: u64, successes: u64) -> EpisodeTally {
        EpisodeTally { episodes, successes, return_sum: 0.0 }
    }

    fn smoke_trainer() -> Trainer {
        let cfg = TrainerConfig {
            ppo: PpoConfig::smoke(),
            dims: PolicyDims { state: 3, action: 2 },
            max_staleness: 2,
            checkpoint_dir: None,
            checkpoint_every: 10,
            resume: false,
            max_updates: None,
            threads: 1,
            seed: 0,
        };
        Trainer::new("t", cfg).unwrap()
    }

    /// A one-step chunk of the smoke trainer's widths.
    fn chunk(actor: &str, incarnation: u64, seq: u64, policy_version: u64) -> Vec<u8> {
        RolloutChunk {
            actor: actor.into(),
            incarnation,
            seq,
            policy_version,
            steps: 1,
            envs: 1,
            obs_dim: 3,
            action_dim: 2,
            cloud_points: 0,
            env_ids: vec![0],
            obs: vec![0.0; 3],
            clouds: vec![],
            cloud_index: vec![0],
            actions: vec![0.0; 2],
            log_probs: vec![0.0],
            values: vec![0.0],
            rewards: vec![0.0],
            reward_terms: vec![0.0; RewardTerms::NAMES.len()],
            truncated: vec![0],
            bootstrap: vec![0.0],
            episodes: vec![],
            eval_episodes: vec![],
        }
        .encode()
        .unwrap()
    }

    #[test]
    fn a_chunk_seen_before_is_dropped_and_gaps_count_as_lost() {
        let mut t = smoke_trainer();
        t.offer(&chunk("a", 1, 0, 0));
        t.offer(&chunk("a", 1, 0, 0));
        t.offer(&chunk("a", 1, 3, 0));
        t.offer(&chunk("a", 1, 2, 0));
        // The same id restarted: a new incarnation, a new sequence from 0.
        t.offer(&chunk("a", 2, 0, 0));
        assert_eq!((t.pending.len(), t.duplicates, t.lost), (3, 2, 2));
        assert_eq!(t.chunks_by_actor["a"], 3);
        assert_eq!(t.counters.last_chunk["a"], LastChunk { incarnation: 2, seq: 0 });
    }

    #[test]
    fn chunks_acted_outside_the_version_window_are_dropped() {
        let mut t = smoke_trainer();
        // Version 0: a chunk "ahead" is from weights this learner never published.
        t.offer(&chunk("a", 1, 0, 1));
        t.offer(&chunk("a", 1, 1, 0));
        assert_eq!((t.pending.len(), t.stale), (1, 1));
        assert_eq!(t.duplicates + t.lost, 0, "a stale chunk still moves its sequence on");
    }

    #[test]
    fn the_best_window_is_judged_once_full_and_then_starts_over() {
        let mut w = EpisodeTally::default();
        w.merge(&tally(40, 30));
        assert_eq!(w.judge(64), None, "not full yet");
        w.merge(&tally(40, 10));
        assert_eq!(w.judge(64), Some(0.5), "the whole window, not its lucky first part");
        assert_eq!((w.episodes, w.successes), (0, 0));
        assert_eq!(w.judge(64), None, "a fresh window");
    }
}

//! The actor role: a stateless worker. It waits for the learner's weights, builds its
//! environments to match them, steps them with the newest policy, publishes a rollout chunk
//! every `horizon` steps and takes newer weights between chunks. It keeps nothing on disk:
//! kill it any time, start more any time.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use unidex_common::env::RewardTerms;
use unidex_common::msg::{Keys, RolloutChunk, WeightsMsg};
use unidex_common::policy::{ActorCritic, Observations, PpoConfig};
use zenoh::Wait;
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;

use crate::act::{self, FeatureCache, ObjectTable};
use crate::env::{EnvParams, HandSetup, ObjectPool, VecEnv};
use crate::record::{EnvRecorder, env_setup};

/// How an actor runs.
#[derive(Clone, Debug)]
pub struct WorkerConfig {
    /// The actor's id: its rollout key and liveliness token end with it.
    pub id: String,
    /// Environments stepped in parallel.
    pub envs: usize,
    /// Evaluation environments stepped beside them with the policy's mean action: their
    /// episodes go to the learner as `eval_episodes` (its `eval_success_rate`), never into the
    /// samples. They start every episode outside the grasp, over the task's whole range of
    /// distances (`start_at_goal` and the curriculum's frontier do not apply; see
    /// `eval_params`).
    pub eval_envs: usize,
    /// The environments' parameters; the observation's cloud size is taken from the learner's
    /// configuration when the first weights arrive.
    pub env: EnvParams,
    /// Stop after this many chunks (`None`: until stopped).
    pub max_chunks: Option<u64>,
    /// Record every step of every environment into this MCAP file.
    pub record: Option<RecordTo>,
}

/// Where an actor records, and what its objects came from.
#[derive(Clone, Debug)]
pub struct RecordTo {
    /// The MCAP file.
    pub path: std::path::PathBuf,
    /// The objects' manifest (`None`: the bundled set), written into the recording so replay
    /// can rebuild the pool.
    pub manifest: Option<std::path::PathBuf>,
}

/// What an actor did, when it stops.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct WorkerStats {
    /// Chunks published: the next chunk's sequence number.
    pub chunks: u64,
    /// Weights versions taken.
    pub weights_taken: u64,
    /// Weights messages refused (undecodable, other schema/version, wrong shapes).
    pub weights_refused: u64,
    /// Environment steps of the training environments.
    pub env_steps: u64,
    /// Time on the wire's side: encoding and publishing chunks, decoding and loading weights.
    pub transport: Duration,
}

/// How often an actor logs its rate and the share of its time the wire takes.
const REPORT_EVERY: Duration = Duration::from_secs(10);

/// The policy an actor acts with: the network, its version and the configuration it came with.
struct Acting {
    policy: ActorCritic,
    version: u64,
    config_hash: String,
}

/// Runs an actor on `session` until `stop` is set (or `max_chunks`). Needs the run's
/// learner to publish weights; until then it waits, announcing itself.
pub fn run(
    session: &zenoh::Session,
    keys: &Keys,
    cfg: &WorkerConfig,
    pool: Arc<ObjectPool>,
    stop: &AtomicBool,
) -> anyhow::Result<WorkerStats> {
    let zerr = |e: zenoh::Error| anyhow!(e);
    // Subscribe before announcing: the learner answers the token with the current weights.
    let weights = session.declare_subscriber(keys.weights()).wait().map_err(zerr)?;
    let _token = session.liveliness().declare_token(keys.actor_token(&cfg.id)?).wait().map_err(zerr)?;
    // Chunks are large: the default (drop) congestion control loses them under load.
    let publisher = session
        .declare_publisher(keys.rollouts(&cfg.id)?)
        .congestion_control(CongestionControl::Block)
        .wait()
        .map_err(zerr)?;
    let mut stats = WorkerStats::default();
    // Names this process's chunk sequence: a restart under the same id begins a new one.
    let incarnation: u64 = rand::random();
    tracing::info!(actor = %cfg.id, incarnation = format!("{incarnation:016x}"), "waiting for weights");

    // The first weights decide the networks and so the observation.
    let (first, ppo) = loop {
        if stop.load(Ordering::Relaxed) {
            return Ok(stats);
        }
        let Ok(Some(sample)) = weights.recv_timeout(Duration::from_millis(100)) else { continue };
        match read_weights(&sample) {
            Ok(found) => break found,
            Err(e) => {
                stats.weights_refused += 1;
                tracing::warn!(actor = %cfg.id, refused = stats.weights_refused, "refused weights: {e:#}");
            }
        }
    };
    let mut env_params = cfg.env.clone();
    env_params.obs = ppo.net.observation(&env_params.obs);
    let hand = Arc::new(HandSetup::shadow_hand(&env_params.obs)?);
    let dims = hand.policy_dims();
    let mut env = VecEnv::new(cfg.envs, Arc::clone(&hand), Arc::clone(&pool), env_params.clone())?;
    let mut recorder = match &cfg.record {
        Some(to) => {
            let setup = env_setup(&env_params, to.manifest.as_deref(), &pool);
            Some(EnvRecorder::create(&to.path, &format!("unidex actor {}", cfg.id), setup, &mut env)?)
        }
        None => None,
    };
    let mut eval = match cfg.eval_envs {
        0 => None,
        k => Some(VecEnv::new(k, Arc::clone(&hand), Arc::clone(&pool), eval_params(&env_params))?),
    };
    let mut acting =
        Acting { policy: ActorCritic::new(&ppo, dims, 0), version: 0, config_hash: String::new() };
    take(&mut acting, &first).context("the first weights do not fit this actor's environment")?;
    stats.weights_taken += 1;
    tracing::info!(actor = %cfg.id, version = acting.version, envs = cfg.envs, "acting");

    let mut rng = ChaCha8Rng::seed_from_u64(env_params.seed ^ 0xac70);
    let mut features = FeatureCache::default();
    let (mut last_report, mut reported) = (Instant::now(), stats.clone());
    while !stop.load(Ordering::Relaxed) && cfg.max_chunks.is_none_or(|m| stats.chunks < m) {
        // The newest weights. A version other than ours is taken even when lower: one
        // learner publishes per run, so a lower one is that learner restarted from an older
        // checkpoint, whose line the run now follows.
        while let Ok(Some(sample)) = weights.try_recv() {
            let received = Instant::now();
            // Later weights are checked by their configuration's hash alone: equal hashes,
            // equal networks, so the configuration is parsed once, from the first weights.
            let newer = WeightsMsg::decode(&sample.payload().to_bytes()).map_err(Into::into).and_then(|w| {
                if w.version != acting.version { take(&mut acting, &w).map(|()| true) } else { Ok(false) }
            });
            stats.transport += received.elapsed();
            match newer {
                Ok(true) => {
                    stats.weights_taken += 1;
                    features.clear();
                    tracing::debug!(actor = %cfg.id, version = acting.version, "weights taken");
                }
                Ok(false) => {}
                Err(e) => {
                    stats.weights_refused += 1;
                    tracing::warn!(actor = %cfg.id, refused = stats.weights_refused, "refused weights: {e:#}");
                }
            }
        }
        let envs = Envs { train: &mut env, eval: eval.as_mut() };
        let mut chunk =
            collect(envs, &acting, &mut features, ppo.horizon, &cfg.id, &mut rng, recorder.as_mut())?;
        (chunk.incarnation, chunk.seq) = (incarnation, stats.chunks);
        let sending = Instant::now();
        let bytes = chunk.encode()?;
        let chunk_bytes = bytes.len();
        publisher.put(bytes).wait().map_err(zerr)?;
        stats.transport += sending.elapsed();
        stats.chunks += 1;
        stats.env_steps += chunk.samples() as u64;
        if last_report.elapsed() >= REPORT_EVERY {
            let (since, wall) = (stats.env_steps - reported.env_steps, last_report.elapsed().as_secs_f64());
            let transport = (stats.transport - reported.transport).as_secs_f64();
            tracing::info!(
                actor = %cfg.id,
                env_steps_per_s = (since as f64 / wall).round(),
                transport_share = (transport / wall * 1e4).round() / 1e4,
                chunk_bytes,
                version = acting.version,
                "rate"
            );
            (last_report, reported) = (Instant::now(), stats.clone());
        }
    }
    if let Some(r) = recorder {
        let path = r.finish()?;
        tracing::info!(actor = %cfg.id, path = %path.display(), "recording finished");
    }
    Ok(stats)
}

/// Decodes the first weights message and its configuration, checked against its hash.
fn read_weights(sample: &Sample) -> anyhow::Result<(WeightsMsg, PpoConfig)> {
    let w = WeightsMsg::decode(&sample.payload().to_bytes())?;
    let cfg = w.config()?;
    Ok((w, cfg))
}

/// Loads `w` into the acting policy; a configuration other than the first one's is refused
/// (the environments were built for that one).
fn take(acting: &mut Acting, w: &WeightsMsg) -> anyhow::Result<()> {
    if !acting.config_hash.is_empty() && acting.config_hash != w.config_hash {
        anyhow::bail!(
            "weights of another configuration ({} instead of {})",
            w.config_hash,
            acting.config_hash
        );
    }
    acting.policy.load_safetensors(&w.tensors)?;
    acting.version = w.version;
    acting.config_hash.clone_from(&w.config_hash);
    Ok(())
}

/// The parameters of an actor's evaluation environments: the task as given, their own seeds,
/// every episode started outside the grasp, over the task's whole range of starts: between
/// `near_clearance` (0 under a curriculum, which ends there) and `hand_clearance`, or at
/// `hand_clearance` when that is the only start the task has. The task and the physics are
/// otherwise deterministic, so a single start would judge each weight version on one
/// trajectory: a rate over versions, not over starts.
fn eval_params(params: &EnvParams) -> EnvParams {
    EnvParams {
        start_at_goal: 0.0,
        near_clearance: params.near_clearance.or(params.curriculum.as_ref().map(|_| 0.0)),
        curriculum: None,
        seed: params.seed ^ EVAL_SEED,
        ..params.clone()
    }
}

/// Separates the evaluation environments' seeds from the training ones'.
const EVAL_SEED: u64 = 0xe7a1_5eed;

/// The environments a chunk steps.
struct Envs<'a> {
    train: &'a mut VecEnv,
    eval: Option<&'a mut VecEnv>,
}

/// `horizon` steps of every environment with `acting`'s policy, as a chunk (its sequence
/// number and incarnation left 0 for the caller); the evaluation environments step with its
/// mean action and only their episodes enter the chunk.
fn collect(
    envs: Envs<'_>,
    acting: &Acting,
    cache: &mut FeatureCache,
    horizon: usize,
    actor: &str,
    rng: &mut ChaCha8Rng,
    mut recorder: Option<&mut EnvRecorder>,
) -> anyhow::Result<RolloutChunk> {
    let Envs { train: env, mut eval } = envs;
    let n = env.len();
    let (d, a, p) = (env.hand().layout.len(), env.hand().action_len(), env.hand().layout.cloud_points());
    let policy = &acting.policy;
    let mut objects = ObjectTable::default();
    let mut c = RolloutChunk {
        actor: actor.to_owned(),
        incarnation: 0,
        seq: 0,
        policy_version: acting.version,
        steps: horizon,
        envs: n,
        obs_dim: d,
        action_dim: a,
        cloud_points: p,
        env_ids: (0..n as u32).collect(),
        obs: Vec::with_capacity(horizon * n * d),
        clouds: Vec::new(),
        cloud_index: Vec::with_capacity(horizon * n),
        actions: Vec::with_capacity(horizon * n * a),
        log_probs: Vec::with_capacity(horizon * n),
        values: Vec::with_capacity(horizon * n),
        rewards: Vec::with_capacity(horizon * n),
        reward_terms: Vec::with_capacity(horizon * n * RewardTerms::NAMES.len()),
        truncated: Vec::with_capacity(horizon * n),
        bootstrap: vec![0.0; horizon * n],
        episodes: Vec::new(),
        eval_episodes: Vec::new(),
    };
    let mut final_values: Vec<(usize, f32)> = Vec::new();
    for t in 0..horizon {
        let index = objects.gather(env, policy, cache, &mut c.obs)?;
        let states = &c.obs[t * n * d..];
        let act = policy.act(&Observations { states, features: &objects.features, object: &index }, rng)?;
        env.step(&act.env_actions)?;
        if let Some(r) = recorder.as_deref_mut() {
            r.record_step(env)?;
        }
        c.actions.extend_from_slice(&act.actions);
        c.log_probs.extend_from_slice(&act.log_probs);
        c.values.extend_from_slice(&act.values);
        c.rewards.extend_from_slice(env.rewards());
        c.reward_terms.extend_from_slice(env.reward_terms());
        let ended: Vec<usize> = (0..n).filter(|&i| env.truncated()[i]).collect();
        c.truncated.extend(env.truncated().iter().map(|&e| u8::from(e)));
        c.cloud_index.extend_from_slice(&index);
        if !ended.is_empty() {
            let finals = env.final_observations();
            let states: Vec<f32> =
                ended.iter().flat_map(|&i| finals[i * d..(i + 1) * d].iter().copied()).collect();
            let object: Vec<u32> = ended.iter().map(|&i| index[i]).collect();
            let v = policy.values(&Observations {
                states: &states,
                features: &objects.features,
                object: &object,
            })?;
            final_values.extend(ended.iter().map(|&i| t * n + i).zip(v));
        }
        // The run's success and returns are the task's: episodes that began at the goal grasp
        // (`EnvParams::start_at_goal`) train the policy but are not reported.
        c.episodes.extend(env.drain_episodes().into_iter().filter(|e| !e.started_at_goal));
        if let Some(eval) = eval.as_deref_mut() {
            let act = act::act(policy, eval, cache, rng)?;
            eval.step(&act::mean_actions(&act))?;
            c.eval_episodes.extend(eval.drain_episodes());
        }
    }
    // V(s_{t+1}): the next step's value inside the chunk, the current observations' after it,
    // the final observation's where the episode ended.
    c.bootstrap[..(horizon - 1) * n].copy_from_slice(&c.values[n..]);
    let mut states = Vec::with_capacity(n * d);
    let index = objects.gather(env, policy, cache, &mut states)?;
    let last =
        policy.values(&Observations { states: &states, features: &objects.features, object: &index })?;
    c.bootstrap[(horizon - 1) * n..].copy_from_slice(&last);
    for (k, v) in final_values {
        c.bootstrap[k] = v;
    }
    c.clouds = objects.clouds;
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::StartCurriculum;

    /// Evaluation keeps the task's range of starts, ends a curriculum at its last range, and
    /// never starts in the grasp.
    #[test]
    fn evaluation_starts_over_the_whole_range() {
        let task = EnvParams { start_at_goal: 0.5, ..EnvParams::default() };
        let fixed = eval_params(&task);
        assert_eq!((fixed.start_at_goal, fixed.near_clearance), (0.0, None));
        assert_ne!(fixed.seed, task.seed);

        let mixture = eval_params(&EnvParams { near_clearance: Some(0.02), ..task.clone() });
        assert_eq!(mixture.near_clearance, Some(0.02));

        let curriculum = eval_params(&EnvParams { curriculum: Some(StartCurriculum::default()), ..task });
        assert_eq!((curriculum.near_clearance, curriculum.curriculum), (Some(0.0), None));
    }
}

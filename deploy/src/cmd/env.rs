//! `unidex env`: run the grasping environment — speed figures and policy rollouts.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use clap::{Args, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;
use unidex_actor::act::{self, FeatureCache};
use unidex_actor::env::{
    Approach, EnvParams, GraspTrace, HandSetup, ObjectPool, PlacedGoal, REPLAY_DISTAL_SQUEEZE,
    REPLAY_STIFFENING, ScriptedGrasp, VecEnv,
};
use unidex_actor::record::{EnvRecorder, env_setup};
use unidex_common::env::{EpisodeStats, Goal};
use unidex_common::objects::{DecompositionCache, Manifest, ObjectParams, Split, bundled_set};
use unidex_common::policy::layout::normal;
use unidex_common::policy::{ActorCritic, PpoConfig};
use unidex_learner::checkpoint::Checkpoint;
use unidex_proposer::synth::dataset::{DatasetManifest, ObjectGrasps};

/// `unidex env ...`
#[derive(Subcommand)]
pub enum EnvCommand {
    /// Environment speed: whole environment steps (1/60 s each: physics, observation, reward)
    /// per second, random actions changed every 20 steps as in the MuJoCo anchor, on the
    /// threads given; episodes outlast the run and a reset's cost is reported apart
    /// (`reset_ms`). Default object: one box at scale 0.08. Prints one JSON line.
    Bench {
        /// Environments stepped in parallel.
        #[arg(long, default_value_t = 1)]
        envs: usize,
        /// Steps per environment.
        #[arg(long, default_value_t = 3000)]
        steps: usize,
        #[command(flatten)]
        objects: EnvArgs,
        /// Accepted for symmetry: the output is always JSON.
        #[arg(long)]
        json: bool,
    },
    /// Run a policy for whole episodes and report success rate, returns and reward terms.
    Rollout(RolloutArgs),
}

/// `unidex env rollout`'s arguments.
#[derive(Args)]
pub struct RolloutArgs {
    /// Which policy acts.
    #[arg(long, value_enum, default_value_t = PolicyKind::Scripted)]
    policy: PolicyKind,
    /// The checkpoint directory `--policy checkpoint` acts with (a learner's or `unidex
    /// train`'s `--checkpoint-dir`).
    #[arg(long, required_if_eq("policy", "checkpoint"))]
    checkpoint: Option<PathBuf>,
    /// With `--policy checkpoint`: sample actions as the actors do in training, instead
    /// of acting with the mean (the deterministic policy, what an evaluation reports).
    #[arg(long, requires = "checkpoint")]
    stochastic: bool,
    /// Episodes to run (in total, over all environments).
    #[arg(long, default_value_t = 10)]
    episodes: usize,
    /// Environments stepped in parallel.
    #[arg(long, default_value_t = 2)]
    envs: usize,
    /// With `--policy replay-goal`: a `unidex synth` dataset directory; its valid grasps of the
    /// selected objects are the episodes' goals.
    #[arg(long, required_if_eq("policy", "replay-goal"))]
    goals: Option<PathBuf>,
    /// With `--policy replay-goal`: how far past the goal the knuckle and thumb flexion joints
    /// are driven while the hand closes and lifts (rad; the target stops at the joint's
    /// range): a synthesised grasp only touches. At the default finger kp (1 N·m/rad) 1 rad
    /// asks each of those motors for its effort limit.
    #[arg(long, default_value_t = 1.0)]
    squeeze: f32,
    /// With `--policy replay-goal`: the share of `--squeeze` given to the flexion joints that
    /// drive a coupled one (a finger's PIP, which its DIP follows). Squeezed there, a rigid
    /// finger curls to its limits past the object.
    #[arg(long, default_value_t = REPLAY_DISTAL_SQUEEZE)]
    distal_squeeze: f32,
    /// With `--policy replay-goal`: each finger target goes this many times its joint's error
    /// further while the hand closes and lifts, stiffness the script adds to the hand's kp
    /// from the joint angles it observes (0: none).
    #[arg(long, default_value_t = REPLAY_STIFFENING)]
    stiffening: f32,
    /// Gaussian noise of this standard deviation added to every action before the
    /// environment clips it to [−1, 1]: how much of a learner's exploration noise the
    /// policy's grasp survives.
    #[arg(long, default_value_t = 0.0)]
    action_noise: f32,
    #[command(flatten)]
    objects: EnvArgs,
    /// Record every step into this MCAP file (see `unidex replay`).
    #[arg(long)]
    record: Option<PathBuf>,
    /// Print one JSON document instead of a summary. With a scripted policy it has `lost_in`:
    /// the failed episodes by the phase that lost the object (`lift`: it slid in the hand;
    /// `approach` or `close`: lifted, but pushed off its target; `none`: neither).
    #[arg(long)]
    json: bool,
}

/// Policies `env rollout` can run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PolicyKind {
    /// Uniform random actions.
    Random,
    /// Approach from above, close the fingers, lift.
    Scripted,
    /// A trained teacher from `--checkpoint`.
    Checkpoint,
    /// A synthesis dataset's valid grasps (`--goals`), executed as the scripted policy does:
    /// each episode's object dropped in its grasp's resting orientation at a random yaw (the
    /// goal turns with it), the hand 10 cm out from the goal along the line from the object's
    /// centre (`approach` = `outward`), approach, close past the goal joints (`--squeeze`),
    /// lift. The physics' proof for a dataset, and what a policy can learn at best.
    ReplayGoal,
}

/// Which objects go on the table, and how the environments run.
#[derive(Args, Clone)]
pub struct EnvArgs {
    /// Worker threads (default: all cores; never more than there are environments).
    #[arg(long)]
    pub(crate) threads: Option<usize>,
    /// The object set's manifest (default: the bundled procedural set).
    #[arg(long)]
    manifest: Option<PathBuf>,
    /// Only this split: train, unseen_object or unseen_category.
    #[arg(long)]
    split: Option<Split>,
    /// Only these categories (comma-separated), e.g. `box,cylinder`.
    #[arg(long, value_delimiter = ',')]
    category: Vec<String>,
    /// Only these scales (bounding-sphere radius, m), e.g. `0.08,0.10`.
    #[arg(long, value_delimiter = ',')]
    scale: Vec<f32>,
    /// At most this many objects (the first in manifest order).
    #[arg(long)]
    max_objects: Option<usize>,
    /// Seed of the environments.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// An environment parameters file (JSON, any subset of the fields of `EnvParams`).
    #[arg(long)]
    params: Option<PathBuf>,
}

impl EnvArgs {
    /// The command-line arguments that select these objects and parameters again, for a
    /// command a user is told to run next (the threads and seed are left to that command).
    pub(crate) fn selection_args(&self) -> Vec<String> {
        let mut args = Vec::new();
        let mut put = |flag: &str, value: String| args.extend([flag.to_owned(), value]);
        if let Some(m) = &self.manifest {
            put("--manifest", m.display().to_string());
        }
        if let Some(s) = self.split {
            put("--split", s.to_string());
        }
        if !self.category.is_empty() {
            put("--category", self.category.join(","));
        }
        if !self.scale.is_empty() {
            put("--scale", self.scale.iter().map(f32::to_string).collect::<Vec<_>>().join(","));
        }
        if let Some(n) = self.max_objects {
            put("--max-objects", n.to_string());
        }
        if let Some(p) = &self.params {
            put("--params", p.display().to_string());
        }
        args
    }

    /// The manifest given, if any (`None`: the bundled set).
    pub(crate) fn manifest(&self) -> Option<&std::path::Path> {
        self.manifest.as_deref()
    }

    pub(crate) fn env_params(&self) -> anyhow::Result<EnvParams> {
        let mut params: EnvParams = super::params_file(self.params.as_deref(), "environment parameters")?;
        params.seed = self.seed;
        Ok(params)
    }

    pub(crate) fn pool(&self) -> anyhow::Result<ObjectPool> {
        let manifest = match &self.manifest {
            Some(path) => Manifest::load(path)?,
            None => bundled_set(),
        };
        let mut entries = ObjectPool::select(&manifest, self.split, &self.category, &self.scale);
        if let Some(n) = self.max_objects {
            entries.truncate(n);
        }
        anyhow::ensure!(!entries.is_empty(), "no object matches the selection (split, --category, --scale)");
        // Each object is prepared when an environment first draws it.
        let pool = ObjectPool::lazy(&entries, &ObjectParams::default(), &DecompositionCache::user_default())?;
        tracing::info!(objects = pool.len(), "objects selected");
        Ok(pool)
    }
}

fn progress(len: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} {per_sec} eta {eta}")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    bar.set_message(what.to_owned());
    bar
}

/// Runs an `unidex env` subcommand.
pub fn run(cmd: EnvCommand) -> anyhow::Result<()> {
    let (envs, objects) = match &cmd {
        EnvCommand::Bench { envs, objects, .. } => (*envs, objects),
        EnvCommand::Rollout(args) => (args.envs, &args.objects),
    };
    let threads = objects.threads.unwrap_or_else(super::num_cores).min(envs).max(1);
    let pool =
        rayon::ThreadPoolBuilder::new().num_threads(threads).build().context("building the thread pool")?;
    pool.install(|| match cmd {
        EnvCommand::Bench { envs, steps, objects, .. } => bench(envs, steps, &objects),
        EnvCommand::Rollout(args) => rollout(&args),
    })
}

/// The hand and the prepared objects for `envs` environments.
fn setup(
    envs: usize,
    objects: &EnvArgs,
    params: &EnvParams,
) -> anyhow::Result<(Arc<HandSetup>, Arc<ObjectPool>)> {
    anyhow::ensure!(envs > 0, "--envs must be at least 1");
    Ok((Arc::new(HandSetup::shadow_hand(&params.obs)?), Arc::new(objects.pool()?)))
}

fn bench(envs: usize, steps: usize, objects: &EnvArgs) -> anyhow::Result<()> {
    let defaults =
        EnvArgs { category: vec!["box".into()], scale: vec![0.08], max_objects: Some(1), ..objects.clone() };
    let objects = if objects.category.is_empty() && objects.manifest.is_none() { &defaults } else { objects };
    // Time stepping alone, like the MuJoCo anchor: episodes outlast the run, and the cost of
    // a reset (world build, drop and settle) is reported on its own.
    let mut params = objects.env_params()?;
    params.episode_steps = u32::try_from(steps + 1).unwrap_or(u32::MAX);
    let (hand, pool) = setup(envs, objects, &params)?;
    let built = Instant::now();
    let mut env = VecEnv::new(envs, hand, pool, params.clone())?;
    let reset_ms = built.elapsed().as_secs_f64() * 1e3 / envs as f64;
    let a_len = env.hand().action_len();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut actions = vec![0.0f32; envs * a_len];
    let start = Instant::now();
    for k in 0..steps {
        if k % 20 == 0 {
            actions.iter_mut().for_each(|a| *a = rng.random_range(-1.0..1.0));
        }
        env.step(&actions)?;
    }
    let secs = start.elapsed().as_secs_f64();
    let env_steps = (envs * steps) as f64;
    println!(
        "{}",
        json!({
            "bench": "env",
            "envs": envs,
            "steps": steps,
            "threads": rayon::current_num_threads(),
            "substeps": params.sim.substeps,
            "env_steps_per_sec": env_steps / secs,
            "physics_steps_per_sec": env_steps * f64::from(params.sim.substeps) / secs,
            "reset_ms": reset_ms,
            "sim_failures": env.counters().sim_failures,
        })
    );
    Ok(())
}

fn rollout(args: &RolloutArgs) -> anyhow::Result<()> {
    let RolloutArgs { policy, episodes, envs, action_noise, ref objects, json: json_out, .. } = *args;
    let mut params = objects.env_params()?;
    let teacher = match &args.checkpoint {
        Some(dir) if policy == PolicyKind::Checkpoint => Some(Teacher::load(dir)?),
        Some(_) => anyhow::bail!("--checkpoint needs --policy checkpoint"),
        None => None,
    };
    if let Some(t) = &teacher {
        params.obs = t.config.net.observation(&params.obs);
    }
    if policy == PolicyKind::ReplayGoal {
        params.approach = Approach::Outward;
        anyhow::ensure!(
            args.record.is_none(),
            "--record does not go with --policy replay-goal: a recording does not carry the dataset's goals"
        );
    }
    let (hand, pool) = setup(envs, objects, &params)?;
    let mut env = VecEnv::new(envs, Arc::clone(&hand), Arc::clone(&pool), params.clone())?;
    match (&args.goals, policy) {
        (Some(dir), PolicyKind::ReplayGoal) => {
            let goals = placed_goals(dir, &pool, &hand)?;
            tracing::info!(goals = goals.len(), dir = %dir.display(), "goals from the dataset");
            env.set_placed_goals(goals.into())?;
        }
        (Some(_), _) => anyhow::bail!("--goals goes with --policy replay-goal"),
        (None, _) => {}
    }
    let mut recorder = match &args.record {
        Some(path) => {
            let setup = env_setup(&params, objects.manifest(), &pool);
            Some(EnvRecorder::create(path, "unidex env rollout", setup, &mut env)?)
        }
        None => None,
    };
    let a_len = hand.action_len();
    let o_len = hand.layout.len();
    let mut scripted = match policy {
        PolicyKind::ReplayGoal => {
            let mut replay = ScriptedGrasp::replay(&hand, &params, envs, args.squeeze);
            (replay.distal_squeeze, replay.stiffening) = (args.distal_squeeze, args.stiffening);
            replay
        }
        _ => ScriptedGrasp::new(&hand, &params, envs),
    };
    let mut acting = teacher.map(|t| t.acting(&hand)).transpose()?;
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed ^ 0x5eed);
    let mut actions = vec![0.0f32; envs * a_len];
    let mut done: Vec<EpisodeStats> = Vec::with_capacity(episodes);
    let mut traces: Vec<GraspTrace> = Vec::with_capacity(episodes);
    let bar = progress(episodes as u64, "episodes");
    // SIGINT/SIGTERM end the rollout early: the recording is finished, the episodes done so
    // far are reported.
    let stop = super::roles::stop_on_signal()?;
    while done.len() < episodes && !stop.load(std::sync::atomic::Ordering::Relaxed) {
        if let Some(acting) = acting.as_mut() {
            acting.act(&env, args.stochastic, &mut rng, &mut actions)?;
        }
        for i in 0..envs {
            let row = &mut actions[i * a_len..(i + 1) * a_len];
            match policy {
                PolicyKind::Random => row.iter_mut().for_each(|a| *a = rng.random_range(-1.0..1.0)),
                PolicyKind::Scripted | PolicyKind::ReplayGoal => {
                    let step = env.env(i).episode_step();
                    scripted.act(i, step, &env.observations()[i * o_len..(i + 1) * o_len], &hand, row);
                }
                PolicyKind::Checkpoint => {}
            }
            if action_noise > 0.0 {
                row.iter_mut().for_each(|a| *a += action_noise * normal(&mut rng) as f32);
            }
        }
        env.step(&actions)?;
        if let Some(r) = recorder.as_mut() {
            r.record_step(&env)?;
        }
        // The episodes end in env order, one for each env whose episode ended at this step.
        let ended: Vec<usize> = (0..envs).filter(|&i| env.truncated()[i]).collect();
        for (e, i) in env.drain_episodes().into_iter().zip(ended) {
            if done.len() < episodes {
                bar.inc(1);
                done.push(e);
                traces.push(scripted.trace(i));
            }
        }
    }
    bar.finish_and_clear();
    if let Some(r) = recorder {
        let path = r.finish()?;
        tracing::info!(path = %path.display(), "recording finished");
    }
    let n = done.len().max(1) as f32;
    let mean = |f: &dyn Fn(&EpisodeStats) -> f32| done.iter().map(f).sum::<f32>() / n;
    let counters = env.counters();
    let scripted_policy = matches!(policy, PolicyKind::Scripted | PolicyKind::ReplayGoal);
    let summary = json!({
        "policy": policy.to_possible_value().map(|v| v.get_name().to_owned()),
        "goals": args.goals,
        "squeeze": (policy == PolicyKind::ReplayGoal).then_some(args.squeeze),
        "distal_squeeze": (policy == PolicyKind::ReplayGoal).then_some(args.distal_squeeze),
        "stiffening": (policy == PolicyKind::ReplayGoal).then_some(args.stiffening),
        "checkpoint": args.checkpoint,
        "stochastic": args.stochastic,
        "action_noise": action_noise,
        "episodes": done.len(),
        // Counted in the figures below, unlike in a training run's metrics.
        "started_at_goal": done.iter().filter(|e| e.started_at_goal).count(),
        "success_rate": mean(&|e| f32::from(u8::from(e.success))),
        "mean_return": mean(&|e| e.episode_return),
        "mean_final_distance": mean(&|e| e.final_distance),
        "reward_terms": EpisodeStats::mean_terms(&done),
        // The hand's joints under load, over all episodes: how far the chain came apart and
        // went past its limits.
        "max_joint_separation_m": done.iter().map(|e| e.max_joint_separation).fold(0.0, f32::max),
        "max_limit_excess_rad": done.iter().map(|e| e.max_limit_excess).fold(0.0, f32::max),
        "per_object": per_object(&done, &pool),
        "lost_in": scripted_policy.then(|| lost_in(&done, &traces)),
        "sim_failures": counters.sim_failures,
        "non_finite_actions": counters.non_finite_actions,
        "clamped_actions": counters.clamped_actions,
    });
    if json_out {
        println!("{summary}");
    } else {
        println!(
            "{} episodes ({:?} policy): success rate {:.2}, mean return {:.2}, mean final distance {:.3} m",
            done.len(),
            policy,
            summary["success_rate"].as_f64().unwrap_or(0.0),
            summary["mean_return"].as_f64().unwrap_or(0.0),
            summary["mean_final_distance"].as_f64().unwrap_or(0.0),
        );
        println!("mean reward terms per episode: {}", summary["reward_terms"]);
        println!(
            "hand joints: separated by up to {:.4} m, up to {:.3} rad past a limit",
            summary["max_joint_separation_m"].as_f64().unwrap_or(0.0),
            summary["max_limit_excess_rad"].as_f64().unwrap_or(0.0),
        );
        if scripted_policy {
            println!("failed episodes by where the object was lost: {}", summary["lost_in"]["failed"]);
        }
    }
    Ok(())
}

/// How far the object may move in a phase before the phase counts as where a failed episode
/// lost it (m).
const LOSS_TOLERANCE: f32 = 0.02;

/// The failed episodes of a scripted policy by the first phase that moved the object more
/// than [`LOSS_TOLERANCE`] (`approach`, `close`, `lift`; `none`: held, yet not at the target
/// in time), with the median movements of each phase over all episodes.
fn lost_in(done: &[EpisodeStats], traces: &[GraspTrace]) -> serde_json::Value {
    let mut counts = std::collections::BTreeMap::<&str, u32>::new();
    for (_, t) in done.iter().zip(traces).filter(|(e, _)| !e.success) {
        *counts.entry(t.lost_in(LOSS_TOLERANCE).unwrap_or("none")).or_default() += 1;
    }
    let median = |f: fn(&GraspTrace) -> f32| {
        let mut v: Vec<f32> = traces.iter().map(f).collect();
        v.sort_by(f32::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(0.0)
    };
    json!({
        "tolerance_m": LOSS_TOLERANCE,
        "failed": counts,
        "median_approach_shift_m": median(|t| t.approach_shift),
        "median_close_shift_m": median(|t| t.close_shift),
        "median_lift_slip_m": median(|t| t.lift_slip),
        "median_lift_turn_rad": median(|t| t.lift_turn),
    })
}

/// Episodes and success rate of each object the episodes were played on, by object id.
fn per_object(done: &[EpisodeStats], pool: &ObjectPool) -> serde_json::Value {
    let mut by_object: std::collections::BTreeMap<&str, (u32, u32)> = std::collections::BTreeMap::new();
    for e in done {
        let slot = by_object.entry(pool.id(e.object_index as usize)).or_default();
        *slot = (slot.0 + 1, slot.1 + u32::from(e.success));
    }
    by_object
        .into_iter()
        .map(|(id, (n, wins))| {
            (id.to_owned(), json!({"episodes": n, "success_rate": f64::from(wins) / f64::from(n)}))
        })
        .collect::<serde_json::Map<_, _>>()
        .into()
}

/// The valid grasps of the dataset in `dir` whose objects are in `pool`, as placed goals:
/// the grasp's root in its object's frame, its joints, the object's resting orientation.
/// Refuses a dataset of another hand (joint names) and one with no valid grasp of the pool.
fn placed_goals(dir: &Path, pool: &ObjectPool, hand: &HandSetup) -> anyhow::Result<Vec<PlacedGoal>> {
    let manifest = DatasetManifest::read(dir)?;
    let joints: Vec<&str> = hand.model.joints.iter().map(|j| j.name.as_str()).collect();
    let mut goals = Vec::new();
    for (index, id) in (0..pool.len()).map(|i| (i, pool.id(i))) {
        let Some(listed) = manifest.objects.iter().find(|o| o.id == id) else { continue };
        let file = dir.join(&listed.file);
        let stored = ObjectGrasps::read(&file)?;
        anyhow::ensure!(
            stored.joint_names.iter().map(String::as_str).eq(joints.iter().copied()),
            "{}: its joints {:?} are not this hand's {joints:?}",
            file.display(),
            stored.joint_names
        );
        for g in stored.grasps.iter().filter(|g| g.valid) {
            let object = g.object::<f32>();
            let goal = Goal { root_in_object: object.inverse() * g.root::<f32>(), joints: g.joints.clone() };
            goals.push(PlacedGoal { object: index, rest: object.rotation, goal });
        }
    }
    anyhow::ensure!(
        !goals.is_empty(),
        "{} has no valid grasp of the selected objects (--category, --scale, --manifest)",
        dir.display()
    );
    Ok(goals)
}

/// A trained teacher as a checkpoint holds it: the preset's configuration and the weights.
struct Teacher {
    config: PpoConfig,
    weights: Vec<u8>,
}

impl Teacher {
    /// Reads the checkpoint in `dir`, with the configuration it was trained under.
    fn load(dir: &Path) -> anyhow::Result<Self> {
        let checkpoint = Checkpoint::load(dir)?;
        Ok(Self { config: checkpoint.config, weights: checkpoint.weights })
    }

    /// The networks with the weights, for environments of `hand`.
    fn acting(self, hand: &HandSetup) -> anyhow::Result<TeacherActing> {
        let dims = hand.policy_dims();
        let mut policy = ActorCritic::new(&self.config, dims, 0);
        policy.load_safetensors(&self.weights).context("the checkpoint's weights")?;
        Ok(TeacherActing { policy, features: FeatureCache::default() })
    }
}

/// A teacher acting on a [`VecEnv`].
struct TeacherActing {
    policy: ActorCritic,
    features: FeatureCache,
}

impl TeacherActing {
    /// Every environment's action into `out`: the mean, or a sample when `stochastic`.
    fn act(
        &mut self,
        env: &VecEnv,
        stochastic: bool,
        rng: &mut ChaCha8Rng,
        out: &mut [f32],
    ) -> anyhow::Result<()> {
        let act = act::act(&self.policy, env, &mut self.features, rng)?;
        out.copy_from_slice(&if stochastic { act.env_actions } else { act::mean_actions(&act) });
        Ok(())
    }
}

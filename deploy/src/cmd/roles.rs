//! `unidex actor`, `unidex learner`, `unidex train`: the roles of a run, over zenoh.
//!
//! `train` is the embedded default: the learner and its actors in one process on one zenoh
//! session (peer mode, no router, nothing listening). `learner` and `actor` are the same roles
//! as separate processes: the learner listens (or connects to a router), actors connect.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, anyhow};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use unidex_actor::env::{HandSetup, ObjectPool};
use unidex_actor::worker::{self, RecordTo, WorkerConfig};
use unidex_common::config::overlay;
use unidex_common::env::ObsConfig;
use unidex_common::msg::{Keys, Metrics};
use unidex_common::policy::PpoConfig;
use unidex_learner::trainer::{self, Trainer, TrainerConfig};
use zenoh::Wait;

use super::env::EnvArgs;
use super::run_dir::{self, RunLog};

/// How this process reaches the others.
#[derive(Args, Clone, Debug, Default)]
pub struct NetArgs {
    /// zenoh endpoint to connect to, e.g. `tcp/10.0.0.5:7447` (a router or the learner);
    /// repeat for several.
    #[arg(long)]
    connect: Vec<String>,
    /// zenoh endpoint to listen on, e.g. `tcp/0.0.0.0:7447`; repeat for several.
    #[arg(long)]
    listen: Vec<String>,
    /// zenoh mode: `peer` (talk to anyone reached) or `client` (through routers only;
    /// reconnects when a router comes back). `unidex router` is always `router`.
    #[arg(long, default_value = "peer")]
    mode: String,
    /// A zenoh configuration file (JSON5), applied before the flags above: TLS and access
    /// control for a deployment are in `deploy/tls/`.
    #[arg(long)]
    zenoh_config: Option<PathBuf>,
}

impl NetArgs {
    /// Opens the session. Multicast scouting is off: peers are found through the endpoints
    /// given, so two runs on one network never meet by accident.
    pub(crate) fn open(&self) -> anyhow::Result<zenoh::Session> {
        let mut config = match &self.zenoh_config {
            Some(path) => zenoh::Config::from_file(path)
                .map_err(|e| anyhow!(e))
                .with_context(|| format!("reading zenoh configuration {}", path.display()))?,
            None => zenoh::Config::default(),
        };
        let mut set = |key: &str, value: serde_json::Value| {
            config
                .insert_json5(key, &value.to_string())
                .map_err(|e| anyhow!(e))
                .with_context(|| format!("zenoh {key}"))
        };
        set("mode", self.mode.clone().into())?;
        set("scouting/multicast/enabled", false.into())?;
        // Endpoints given as flags replace the file's; none given keeps the file's. Without a
        // file, none given is none: zenoh's own default would listen on every interface.
        let from_file = self.zenoh_config.is_some();
        if !self.listen.is_empty() || !from_file {
            set("listen/endpoints", self.listen.clone().into())?;
        }
        if !self.connect.is_empty() || !from_file {
            set("connect/endpoints", self.connect.clone().into())?;
        }
        // Keep retrying a router or learner that is not up yet or went away, at least every
        // second: zenoh's default backs off to 4 s, which is how long a restarted router
        // went without its roles.
        set("connect/timeout_ms", (-1).into())?;
        set(
            "connect/retry",
            serde_json::json!({ "period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2.0 }),
        )?;
        set("connect/exit_on_failure", false.into())?;
        zenoh::open(config).wait().map_err(|e| anyhow!(e)).context("opening the zenoh session")
    }
}

/// The environments of each actor, for `actor` and `train` alike.
#[derive(Args, Clone, Copy, Debug)]
pub struct ActorEnvs {
    /// Environments per actor, stepped in parallel.
    #[arg(long, default_value_t = 64)]
    envs: usize,
    /// Evaluation environments per actor, stepped with the policy's mean action beside the
    /// training ones: their episodes give the metrics' `eval_success_rate` (the figure a
    /// trained teacher is judged by) and are never trained on.
    #[arg(long, default_value_t = 0)]
    eval_envs: usize,
}

/// The learner's settings shared by `learner` and `train`.
#[derive(Args, Clone, Debug)]
pub struct LearnerArgs {
    /// Hyper-parameter preset: `paper`, `cpu` or `smoke`.
    #[arg(long, default_value = "cpu")]
    preset: String,
    /// A JSON file of hyper-parameters (any subset of the preset's fields, e.g.
    /// `{"init_noise_std": 0.4}` or `{"net": {"cloud_points": 512}}`) laid over the preset's:
    /// objects merge field by field, as synthesis's `--params` do.
    #[arg(long)]
    ppo: Option<PathBuf>,
    /// Drop chunks acted by weights more than this many versions old.
    #[arg(long, default_value_t = 4)]
    max_staleness: u64,
    /// Write checkpoints here (and read them with `--resume`).
    #[arg(long)]
    checkpoint_dir: Option<PathBuf>,
    /// Checkpoint every this many updates (and on SIGINT/SIGTERM).
    #[arg(long, default_value_t = 10)]
    checkpoint_every: u64,
    /// Continue from the checkpoint in `--checkpoint-dir`: same version line, same schedule.
    #[arg(long)]
    resume: bool,
    /// `--resume` when `--checkpoint-dir` holds a checkpoint, a fresh start when it does not:
    /// one command for a service's first start and every restart after a crash.
    #[arg(long, conflicts_with = "resume", requires = "checkpoint_dir")]
    resume_if_present: bool,
    /// Stop after this many updates (counting those before a resume).
    #[arg(long)]
    max_updates: Option<u64>,
    /// Threads for the update's math.
    #[arg(long, default_value_t = 1)]
    learner_threads: usize,
    /// Seed of the networks' initialisation and minibatch shuffling.
    #[arg(long, default_value_t = 0)]
    net_seed: u64,
}

impl LearnerArgs {
    /// The preset with the `--ppo` file's fields over it.
    fn ppo_config(&self) -> anyhow::Result<PpoConfig> {
        let preset = PpoConfig::preset(&self.preset)?;
        let Some(path) = &self.ppo else { return Ok(preset) };
        let overrides: serde_json::Value = super::params_file(Some(path), "JSON")?;
        overlay(&preset, &overrides)
            .with_context(|| format!("{}: not valid PPO hyper-parameters", path.display()))
    }

    fn trainer(&self, run: &str) -> anyhow::Result<Trainer> {
        let ppo = self.ppo_config()?;
        // A learner alone knows no task: it reads the default observation with its networks' cloud.
        let obs = ppo.net.observation(&ObsConfig::default());
        let hand = HandSetup::shadow_hand(&obs)?;
        let cfg = TrainerConfig {
            ppo,
            dims: hand.policy_dims(),
            max_staleness: self.max_staleness,
            checkpoint_dir: self.checkpoint_dir.clone(),
            checkpoint_every: self.checkpoint_every,
            resume: self.resume
                || (self.resume_if_present
                    && self
                        .checkpoint_dir
                        .as_deref()
                        .is_some_and(unidex_learner::checkpoint::Checkpoint::exists)),
            max_updates: self.max_updates,
            threads: self.learner_threads,
            seed: self.net_seed,
        };
        Trainer::new(run, cfg)
    }
}

/// Sets `stop` on SIGINT or SIGTERM, so roles finish cleanly (the learner checkpoints).
pub(crate) fn stop_on_signal() -> anyhow::Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
        .context("installing the signal handler")?;
    Ok(stop)
}

/// `unidex router`: a zenoh router in this process — what `zenohd` with
/// `deploy/zenohd.json5` is, for machines without it — until SIGINT/SIGTERM.
pub fn router(net: &NetArgs) -> anyhow::Result<()> {
    let stop = stop_on_signal()?;
    let net = NetArgs { mode: "router".into(), ..net.clone() };
    let session = net.open()?;
    tracing::info!(listen = ?net.listen, connect = ?net.connect, "router up");
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    session.close().wait().map_err(|e| anyhow!(e))?;
    tracing::info!("router stopped");
    Ok(())
}

/// `unidex learner`.
pub fn learner(run: &str, net: &NetArgs, args: &LearnerArgs) -> anyhow::Result<()> {
    let keys = Keys::new(run)?;
    let stop = stop_on_signal()?;
    let mut trainer = args.trainer(run)?;
    let session = net.open()?;
    let version = trainer::run(&session, &keys, &mut trainer, &stop)?;
    tracing::info!(version, "learner stopped");
    session.close().wait().map_err(|e| anyhow!(e))?;
    Ok(())
}

/// `unidex actor`.
pub fn actor(
    run: &str,
    id: Option<String>,
    ActorEnvs { envs, eval_envs }: ActorEnvs,
    max_chunks: Option<u64>,
    record: Option<PathBuf>,
    net: &NetArgs,
    objects: &EnvArgs,
) -> anyhow::Result<()> {
    let keys = Keys::new(run)?;
    let stop = stop_on_signal()?;
    let id = id.unwrap_or_else(|| format!("actor-{}", std::process::id()));
    let record = record.map(|path| RecordTo { path, manifest: objects.manifest().map(Into::into) });
    let cfg = WorkerConfig { id, envs, eval_envs, env: objects.env_params()?, max_chunks, record };
    let pool = Arc::new(objects.pool()?);
    let session = net.open()?;
    // The environments step on this many threads (default: all cores).
    let threads = rayon::ThreadPoolBuilder::new()
        .num_threads(objects.threads.unwrap_or(0))
        .build()
        .context("building the actor's thread pool")?;
    let stats = threads.install(|| worker::run(&session, &keys, &cfg, pool, &stop))?;
    tracing::info!(chunks = stats.chunks, weights = stats.weights_taken, "actor stopped");
    session.close().wait().map_err(|e| anyhow!(e))?;
    Ok(())
}

/// `unidex train`: learner and `actors` actors in this process.
pub fn train(
    run: &str,
    actors: usize,
    ActorEnvs { envs, eval_envs }: ActorEnvs,
    learner_args: &LearnerArgs,
    objects: &EnvArgs,
    json: bool,
) -> anyhow::Result<()> {
    anyhow::ensure!(actors > 0 && envs > 0, "--actors and --envs must be at least 1");
    let keys = Keys::new(run)?;
    let env = objects.env_params()?;
    // The run directory: the checkpoint, metrics.jsonl and curve.png, always written.
    let mut learner_args = learner_args.clone();
    if learner_args.checkpoint_dir.is_none() {
        anyhow::ensure!(!learner_args.resume, "--resume needs the --checkpoint-dir of the run to continue");
        learner_args.checkpoint_dir = Some(run_dir::default_dir(run, &learner_args.preset, env.seed));
    }
    let dir = learner_args.checkpoint_dir.clone().expect("set just above");
    let mut log = RunLog::create(&dir)?;
    let stop = stop_on_signal()?;
    let mut trainer = learner_args.trainer(run)?;
    let pool: Arc<ObjectPool> = Arc::new(objects.pool()?);
    // One session for every role: samples published here reach this process's subscribers.
    let session = NetArgs { mode: "peer".into(), ..NetArgs::default() }.open()?;
    let metrics = session.declare_subscriber(keys.metrics()).wait().map_err(|e| anyhow!(e))?;
    let max_updates = learner_args.max_updates;
    let bar = ProgressBar::new(max_updates.unwrap_or(0));
    let template = if max_updates.is_some() {
        "{elapsed_precise} [{bar:25}] {pos}/{len} updates {msg}"
    } else {
        "{elapsed_precise} {pos} updates {msg}"
    };
    bar.set_style(ProgressStyle::with_template(template).expect("a valid template").progress_chars("=> "));
    std::thread::scope(|scope| -> anyhow::Result<()> {
        let learner = scope.spawn(|| {
            let out = trainer::run(&session, &keys, &mut trainer, &stop);
            // The learner decides when the run ends; the actors follow.
            stop.store(true, Ordering::Relaxed);
            out
        });
        let workers: Vec<_> = (0..actors)
            .map(|k| {
                let cfg = WorkerConfig {
                    id: format!("local-{k}"),
                    envs,
                    eval_envs,
                    env: unidex_actor::env::EnvParams { seed: env.seed + k as u64, ..env.clone() },
                    max_chunks: None,
                    record: None,
                };
                let (session, keys, pool, stop) = (&session, &keys, Arc::clone(&pool), &stop);
                scope.spawn(move || {
                    let out = worker::run(session, keys, &cfg, pool, stop);
                    if out.is_err() {
                        // A failed actor ends the embedded run rather than leave it waiting.
                        stop.store(true, Ordering::Relaxed);
                    }
                    out
                })
            })
            .collect();
        loop {
            // Until the learner has returned and a quiet wait found no more metrics: a stop
            // (Ctrl-C) comes before the learner's last update, whose metrics the log keeps.
            let Ok(Some(sample)) = metrics.recv_timeout(Duration::from_millis(200)) else {
                if learner.is_finished() {
                    break;
                }
                continue;
            };
            let Ok(m) = Metrics::decode(&sample.payload().to_bytes()) else { continue };
            if json {
                println!("{}", String::from_utf8_lossy(&m.encode()));
            }
            log.push(m.clone());
            bar.set_position(m.updates);
            let rate = |r: Option<f64>| r.map_or("-".into(), |s| format!("{s:.2}"));
            bar.set_message(format!(
                "{:.0} env steps/s, return {}, success {}{}",
                m.fps,
                m.episode_return.map_or("-".into(), |r| format!("{r:.1}")),
                rate(m.success_rate),
                if eval_envs > 0 {
                    format!(", eval success {}", rate(m.eval_success_rate))
                } else {
                    String::new()
                },
            ));
        }
        bar.finish();
        for w in workers {
            w.join().map_err(|_| anyhow!("an actor thread panicked"))??;
        }
        let version = learner.join().map_err(|_| anyhow!("the learner thread panicked"))??;
        tracing::info!(version, "training stopped");
        Ok(())
    })?;
    session.close().wait().map_err(|e| anyhow!(e))?;
    let summary = log.finish(&objects.selection_args())?;
    // Logs and this summary go to stderr; stdout is the metrics lines under --json.
    eprintln!("{summary}");
    Ok(())
}

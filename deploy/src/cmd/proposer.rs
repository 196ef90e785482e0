//! `unidex proposer`: the goal proposal models (UniDexGrasp §B.1) trained on synthesis
//! datasets, and sampled. GraspIPDF (the hand's rotation given the scene) and GraspGlow (its
//! translation and joints given the rotation) are built; ContactNet and test-time adaptation
//! are not yet, and are refused by name.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;
use clap::{Args, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::json;
use unidex_common::msg::Keys;
use unidex_common::objects::Manifest;
use unidex_proposer::glow::{GlowParams, GraspGlow};
use unidex_proposer::ipdf::{GraspIpdf, IpdfParams};
use unidex_proposer::propose::Proposer;
use unidex_proposer::serve::ServeStats;
use unidex_proposer::so3::SO3_VOLUME;
use unidex_proposer::training;
use unidex_proposer::training::run::weights_file;
use unidex_proposer::training::{
    Scene, SceneParams, TrainObserver, TrainParams, TrainReport, Trainable, TrainingSet, load,
};
use zenoh::Wait;

/// `unidex proposer ...`.
#[derive(Subcommand, Clone, Debug)]
pub enum ProposerCommand {
    /// Train a proposal model on one or more synthesis datasets (`unidex synth --out DIR`),
    /// holding out a share of the grasps. Checkpoints go to `--out`; a rerun into the same
    /// directory resumes; Ctrl-C checkpoints and stops.
    Train(TrainArgs),
    /// Serve goals over zenoh: a queryable on `unidex/<run>/goals` that answers an object's
    /// surface cloud (safetensors `points`, N × 3, table frame; metadata `k`) with K grasps
    /// (`translation`, `rotation` w x y z, `joints`, `log_prob`), until SIGINT/SIGTERM.
    Serve(ServeArgs),
    /// Draw K grasps for one object of a dataset (in the dataset's settled pose): rotations
    /// from GraspIPDF and, where the models directory has GraspGlow, the translation (table
    /// frame) and joints for each, with their log-probabilities.
    Sample(SampleArgs),
}

/// The models `train` knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Model {
    /// GraspIPDF: the density of the hand root's rotation given the scene's point cloud.
    Ipdf,
    /// GraspGlow: the flow over the translation and joints given the rotation.
    Glow,
    /// GraspIPDF, then GraspGlow.
    All,
    /// ContactNet, for test-time adaptation (not built yet).
    Contact,
}

/// `unidex proposer train`.
#[derive(Args, Clone, Debug)]
pub struct TrainArgs {
    /// Dataset directories (comma-separated), as `unidex synth --out` writes them.
    #[arg(long, value_delimiter = ',', required = true)]
    data: Vec<PathBuf>,
    /// Which model.
    #[arg(long, value_enum, default_value = "ipdf")]
    model: Model,
    /// The models directory: checkpoints are written and resumed here.
    #[arg(long)]
    out: PathBuf,
    /// Model sizes: `paper` (the reference's), `cpu` (fewer points and narrower encoders, for
    /// a CPU) or `smoke` (tiny, for tests).
    #[arg(long, default_value = "paper")]
    preset: String,
    /// Train each model to this many steps [default: 20000].
    #[arg(long)]
    max_steps: Option<usize>,
    /// Grasps per step [default: the reference's, 16 for GraspIPDF and 64 for GraspGlow].
    #[arg(long)]
    batch: Option<usize>,
    /// Steps between checkpoints [default: 500].
    #[arg(long)]
    checkpoint_every: Option<usize>,
    /// Seeds the initial weights and every batch.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The object set the datasets were made from: `bundled` or a manifest file.
    #[arg(long, default_value = "bundled")]
    objects: String,
    /// Print the report as one JSON document on stdout.
    #[arg(long)]
    json: bool,
}

/// `unidex proposer serve`.
#[derive(Args, Clone, Debug)]
pub struct ServeArgs {
    /// The run's id: the queryable is `unidex/<run>/goals`.
    #[arg(long)]
    run: String,
    /// The models directory (`ipdf.safetensors` and `glow.safetensors`).
    #[arg(long)]
    models: PathBuf,
    /// Queries answered at once.
    #[arg(long, default_value_t = 2)]
    workers: usize,
    #[command(flatten)]
    net: super::roles::NetArgs,
}

/// `unidex proposer sample`.
#[derive(Args, Clone, Debug)]
pub struct SampleArgs {
    /// The models directory `train --out` wrote.
    #[arg(long)]
    models: PathBuf,
    /// The dataset directory that holds the object (its settled pose and cloud are used).
    #[arg(long)]
    data: PathBuf,
    /// The object's id, e.g. `mug-000-s0.08`.
    #[arg(long)]
    object: String,
    /// Grasps to draw.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u16).range(1..))]
    k: u16,
    /// Seeds the draw.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The object set the dataset was made from: `bundled` or a manifest file.
    #[arg(long, default_value = "bundled")]
    objects: String,
    /// Print the draws as one JSON document on stdout.
    #[arg(long)]
    json: bool,
}

/// Runs `unidex proposer ...`.
pub fn run(command: &ProposerCommand) -> anyhow::Result<()> {
    match command {
        ProposerCommand::Train(args) => train(args),
        ProposerCommand::Sample(args) => sample(args),
        ProposerCommand::Serve(args) => serve(args),
    }
}

fn serve(args: &ServeArgs) -> anyhow::Result<()> {
    let keys = Keys::new(&args.run)?;
    let proposer = Proposer::load(&args.models)?;
    keep_large_tensors_on_the_heap();
    let stop = super::roles::stop_on_signal()?;
    let session = args.net.open()?;
    let stats = ServeStats::default();
    unidex_proposer::serve::serve(&session, &keys, &proposer, args.workers, &stop, &stats)?;
    tracing::info!(
        answered = stats.answered.load(Ordering::Relaxed),
        refused = stats.refused.load(Ordering::Relaxed),
        "proposer stopped"
    );
    session.close().wait().map_err(|e| anyhow::anyhow!(e))?;
    Ok(())
}

fn train(args: &TrainArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.model != Model::Contact, "--model contact: ContactNet is not built yet");
    keep_large_tensors_on_the_heap();
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let objects = super::object_set(&args.objects)?;
    let stop = super::roles::stop_on_signal()?;
    let mut reports = serde_json::Map::new();
    if matches!(args.model, Model::Ipdf | Model::All) {
        let shape = IpdfParams::preset(args.preset.parse()?);
        let (points, scene) = (shape.encoder.points, shape.scene.clone());
        let report =
            train_one::<GraspIpdf>(args, &objects, &shape, points, &scene, TrainParams::ipdf(), &stop)?;
        let mut value = serde_json::to_value(report)?;
        value["uniform_log_likelihood"] = json!(-(SO3_VOLUME.ln()));
        reports.insert("ipdf".into(), value);
    }
    if matches!(args.model, Model::Glow | Model::All) && !stop.load(Ordering::Relaxed) {
        let shape = GlowParams::preset(args.preset.parse()?);
        let (points, scene) = (shape.points, shape.scene.clone());
        let report =
            train_one::<GraspGlow>(args, &objects, &shape, points, &scene, TrainParams::glow(), &stop)?;
        reports.insert("glow".into(), serde_json::to_value(report)?);
    }
    // Both models hold out the same grasps (a hash of object and index), so the whole
    // grasp's log-likelihood is the sum of the two means.
    let ours = ["ipdf", "glow"]
        .iter()
        .map(|m| reports.get(*m).and_then(|r| r["held_out_log_likelihood"].as_f64()))
        .sum::<Option<f64>>();
    let value = json!({ "preset": args.preset, "out": args.out, "data": args.data, "models": reports,
        "held_out_log_likelihood": { "ours": ours } });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&value)?);
    } else {
        print_report(&value);
    }
    Ok(())
}

/// A training step allocates and frees tensors of megabytes by the hundred. Past its mmap
/// threshold glibc maps each afresh and returns it to the kernel, and the page faults took a
/// third of a step (BENCHMARKS.md); these settings keep tensors up to 32 MB (glibc's most) on
/// the heap and the heap from being trimmed between steps.
fn keep_large_tensors_on_the_heap() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets allocator parameters; glibc takes its own lock for it.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
        libc::mallopt(libc::M_TOP_PAD, 256 << 20);
    }
}

/// Trains one model with the arguments' overrides of its `defaults`.
fn train_one<M: Trainable>(
    args: &TrainArgs,
    objects: &Manifest,
    shape: &M::Shape,
    points: usize,
    scene: &SceneParams,
    defaults: TrainParams,
    stop: &Arc<AtomicBool>,
) -> anyhow::Result<TrainReport> {
    let params = TrainParams {
        steps: args.max_steps.unwrap_or(defaults.steps),
        batch: args.batch.unwrap_or(defaults.batch),
        checkpoint_every: args.checkpoint_every.unwrap_or(defaults.checkpoint_every),
        seed: args.seed,
        ..defaults
    };
    let set = TrainingSet::load(&args.data, objects, scene, points, params.held_out_share)?;
    tracing::info!(
        model = M::NAME,
        scenes = set.scenes.len(),
        train = set.train.len(),
        held_out = set.held_out.len(),
        shape = %serde_json::to_string(shape)?,
        train_params = %serde_json::to_string(&params)?,
        "training"
    );
    let progress = Progress::new(M::NAME, Arc::clone(stop));
    let report = training::train::<M>(&set, shape, &params, &args.out, &progress)?;
    progress.bar.finish_and_clear();
    Ok(report)
}

fn print_report(v: &serde_json::Value) {
    for (name, r) in v["models"].as_object().into_iter().flatten() {
        println!(
            "{name}: step {} (resumed from {}), {} parameters; {} grasps trained on, {} held out",
            r["steps"], r["resumed_from"], r["parameters"], r["train_grasps"], r["held_out_grasps"]
        );
        println!(
            "  log-likelihood: held out {}, trained on {}; final loss {}, {} s a step",
            r["held_out_log_likelihood"], r["train_log_likelihood"], r["final_loss"], r["seconds_per_step"]
        );
        if let Some(u) = r.get("uniform_log_likelihood") {
            println!("  a uniform rotation density scores {u}");
        }
    }
    println!(
        "held-out log-likelihood of whole grasps (GraspIPDF + GraspGlow): {}",
        v["held_out_log_likelihood"]["ours"]
    );
}

/// A progress bar over the steps, and the stop flag Ctrl-C sets.
struct Progress {
    bar: ProgressBar,
    stop: Arc<AtomicBool>,
}

impl Progress {
    fn new(model: &str, stop: Arc<AtomicBool>) -> Self {
        let bar = ProgressBar::new(0);
        bar.set_style(
            ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {per_sec} eta {eta} {msg}")
                .expect("a valid template")
                .progress_chars("=> "),
        );
        bar.set_prefix(model.to_owned());
        Self { bar, stop }
    }
}

impl TrainObserver for Progress {
    fn started(&self, step: usize, steps: usize) {
        self.bar.set_length(steps as u64);
        self.bar.set_position(step as u64);
        if step > 0 {
            tracing::info!(step, "resumed from the checkpoint");
        }
    }

    fn step(&self, step: usize, loss: f32, lr: f32) {
        self.bar.set_position(step as u64);
        self.bar.set_message(format!("loss {loss:.3} lr {lr:.1e}"));
        tracing::debug!(step, loss, lr, "step");
    }

    fn checkpoint(&self, step: usize, held_out: Option<f32>) {
        tracing::info!(step, held_out_log_likelihood = ?held_out, "checkpoint written");
    }

    fn should_stop(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

fn sample(args: &SampleArgs) -> anyhow::Result<()> {
    let ipdf: GraspIpdf = load(&weights_file::<GraspIpdf>(&args.models))?;
    let glow_path = weights_file::<GraspGlow>(&args.models);
    let glow: Option<GraspGlow> = glow_path.exists().then(|| load(&glow_path)).transpose()?;
    let objects = super::object_set(&args.objects)?;
    let scene_of = |points: usize, scene: &SceneParams| -> anyhow::Result<Scene> {
        let set = TrainingSet::load(std::slice::from_ref(&args.data), &objects, scene, points, 0.0)?;
        set.scenes.into_iter().find(|s| s.object_id == args.object).with_context(|| {
            format!("object {:?} has no valid grasps in {}", args.object, args.data.display())
        })
    };
    let shape = ipdf.shape();
    let scene = scene_of(shape.encoder.points, &shape.scene)?;
    let rng = &mut ChaCha8Rng::seed_from_u64(args.seed);
    let features = ipdf.features(std::slice::from_ref(&scene.points))?;
    let draws = ipdf.sample(&features, usize::from(args.k), rng)?.remove(0);
    let rotations: Vec<_> = draws.iter().map(|d| d.rotation).collect();
    // GraspGlow's translations are in its own scene's frame, centred as it was trained.
    let rest = match &glow {
        Some(glow) => {
            let scene = scene_of(glow.shape().points, &glow.shape().scene)?;
            Some((glow.sample(&scene.points, &rotations, rng)?, scene.centre))
        }
        None => None,
    };
    let rows: Vec<_> = draws
        .iter()
        .enumerate()
        .map(|(i, d)| {
            let q = nalgebra::UnitQuaternion::from_rotation_matrix(&d.rotation);
            let mut row = json!({ "rotation": [q.w, q.i, q.j, q.k], "log_prob_rotation": d.log_prob });
            if let Some((rest, centre)) = &rest {
                let t = rest[i].translation + centre;
                row["translation"] = json!([t.x, t.y, t.z]);
                row["joints"] = json!(rest[i].joints);
                row["log_prob"] = json!(d.log_prob + rest[i].log_prob);
            }
            row
        })
        .collect();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&json!({ "object": scene.object_id, "grasps": rows }))?);
    } else {
        for row in &rows {
            println!("{row}");
        }
    }
    Ok(())
}

//! `unidex proposer`: the goal proposal models (UniDexGrasp §B.1) trained on synthesis
//! datasets, and sampled. GraspIPDF (the hand's rotation given the scene) is built; GraspGlow,
//! ContactNet and test-time adaptation are not yet, and are refused by name.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;
use clap::{Args, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::json;
use unidex_common::objects::{Manifest, bundled_set};
use unidex_proposer::ipdf::IpdfParams;
use unidex_proposer::training::run::{WEIGHTS_FILE, load_ipdf};
use unidex_proposer::training::{SceneParams, TrainObserver, TrainParams, TrainingSet, train_ipdf};

/// `unidex proposer ...`.
#[derive(Subcommand, Clone, Debug)]
pub enum ProposerCommand {
    /// Train a proposal model on one or more synthesis datasets (`unidex synth --out DIR`),
    /// holding out a share of the grasps. Checkpoints go to `--out`; a rerun into the same
    /// directory resumes; Ctrl-C checkpoints and stops.
    Train(TrainArgs),
    /// Draw K hand rotations from a trained GraspIPDF for one object of a dataset (in the
    /// dataset's settled pose), each with its log-density.
    Sample(SampleArgs),
}

/// The models `train` knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Model {
    /// GraspIPDF: the density of the hand root's rotation given the scene's point cloud.
    Ipdf,
    /// GraspGlow: translation and joints given the rotation (not built yet).
    Glow,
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
    /// Model size: `paper` (the reference's), `cpu` (half its points and widths, for a CPU)
    /// or `smoke` (tiny, for tests).
    #[arg(long, default_value = "paper")]
    preset: String,
    /// Train to this many steps [default: 20000].
    #[arg(long)]
    max_steps: Option<usize>,
    /// Grasps per step [default: the reference's 16].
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
    /// Rotations to draw.
    #[arg(long, default_value_t = 64)]
    k: usize,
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
    }
}

fn object_set(name: &str) -> anyhow::Result<Manifest> {
    Ok(match name {
        "bundled" => bundled_set(),
        path => Manifest::load(path)?,
    })
}

fn train(args: &TrainArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.model == Model::Ipdf,
        "--model {:?}: only ipdf is built so far (GraspGlow and ContactNet are not)",
        args.model
    );
    let model = IpdfParams::preset(&args.preset)?;
    let scene = SceneParams::default();
    let defaults = TrainParams::ipdf();
    let params = TrainParams {
        steps: args.max_steps.unwrap_or(defaults.steps),
        batch: args.batch.unwrap_or(defaults.batch),
        checkpoint_every: args.checkpoint_every.unwrap_or(defaults.checkpoint_every),
        seed: args.seed,
        ..defaults
    };
    let set = TrainingSet::load(
        &args.data,
        &object_set(&args.objects)?,
        &scene,
        &model.encoder,
        params.held_out_share,
    )?;
    tracing::info!(
        scenes = set.scenes.len(),
        train = set.train.len(),
        held_out = set.held_out.len(),
        model = %serde_json::to_string(&model)?,
        train_params = %serde_json::to_string(&params)?,
        "training GraspIPDF"
    );
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let progress = Progress::new(super::roles::stop_on_signal()?);
    let report = train_ipdf(&set, &model, &scene, &params, &args.out, &progress)?;
    progress.bar.finish_and_clear();
    let value = json!({
        "model": "ipdf",
        "preset": args.preset,
        "out": args.out,
        "report": report,
        "data": args.data,
        "scenes": set.scenes.len(),
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&value)?);
    } else {
        print_report(&value, &args.out.join(WEIGHTS_FILE));
    }
    Ok(())
}

fn print_report(v: &serde_json::Value, weights: &Path) {
    let r = &v["report"];
    println!(
        "GraspIPDF: step {} (resumed from {}), {} parameters, weights {}",
        r["steps"],
        r["resumed_from"],
        r["parameters"],
        weights.display()
    );
    println!(
        "grasps: {} trained on, {} held out, over {} scenes",
        r["train_grasps"], r["held_out_grasps"], v["scenes"]
    );
    println!(
        "log p(R | X): held out {}, trained on {}, uniform {}",
        r["held_out_log_likelihood"], r["train_log_likelihood"], r["uniform_log_likelihood"]
    );
    println!("final loss {}, {} s a step", r["final_loss"], r["seconds_per_step"]);
}

/// A progress bar over the steps, and the stop flag Ctrl-C sets.
struct Progress {
    bar: ProgressBar,
    stop: Arc<AtomicBool>,
}

impl Progress {
    fn new(stop: Arc<AtomicBool>) -> Self {
        let bar = ProgressBar::new(0);
        bar.set_style(
            ProgressStyle::with_template("train [{bar:30}] {pos}/{len} {per_sec} eta {eta} {msg}")
                .expect("a valid template")
                .progress_chars("=> "),
        );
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

    fn checkpoint(&self, step: usize) {
        tracing::info!(step, "checkpoint written");
    }

    fn should_stop(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

fn sample(args: &SampleArgs) -> anyhow::Result<()> {
    let ipdf = load_ipdf(&args.models.join(WEIGHTS_FILE))?;
    let scene = SceneParams::default();
    let set = TrainingSet::load(
        std::slice::from_ref(&args.data),
        &object_set(&args.objects)?,
        &scene,
        &ipdf.params().encoder,
        0.0,
    )?;
    let (index, found) =
        set.scenes.iter().enumerate().find(|(_, s)| s.object_id == args.object).with_context(|| {
            format!("object {:?} has no valid grasps in {}", args.object, args.data.display())
        })?;
    let example = set.train.iter().find(|e| e.scene == index).expect("a scene has grasps");
    let batch = set.batch(&[example], &[0.0])?;
    let features = ipdf.features(&batch.groupings, &batch.xyz)?;
    let draws = ipdf.sample(&features, args.k, &mut ChaCha8Rng::seed_from_u64(args.seed))?.remove(0);
    let rows: Vec<_> = draws
        .iter()
        .map(|d| {
            let q = nalgebra::UnitQuaternion::from_rotation_matrix(&d.rotation);
            json!({ "rotation": [q.w, q.i, q.j, q.k], "log_prob": d.log_prob })
        })
        .collect();
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({ "object": found.object_id, "rotations": rows }))?
        );
    } else {
        for row in &rows {
            println!("{} {}", row["rotation"], row["log_prob"]);
        }
    }
    Ok(())
}

//! The training loop every proposal model shares ([`Trainable`]): batches drawn with
//! replacement from the training grasps, each scene turned by a random yaw (the reference
//! places its objects at a random yaw), Adam with torch's L2 weight decay, the learning rate
//! halved every `lr_halving_steps` (the reference: lr 1e-3, weight decay 1e-4, halved every
//! 4000 iterations; batch 16 for GraspIPDF, 64 for GraspGlow).
//!
//! A checkpoint is two files in the models directory, each written whole or not at all: the
//! weights (`{name}.safetensors`, with the model's shape as metadata, readable from Python)
//! and Adam's moments (`{name}.adam.safetensors`), the optimiser first. A run into a directory
//! that holds them resumes at the weights' step; each step's batch is drawn from the seed and
//! the step alone, so a resumed run trains on the same batches as one that never stopped. A run
//! stopped between the two writes leaves the optimiser a checkpoint ahead: resume then keeps
//! the weights and starts Adam's moments afresh, with a warning.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::Tensor;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use serde::de::DeserializeOwned;
use unidex_common::atomic_file::write_atomically;
use unidex_common::optim::Adam;
use unidex_common::policy::PolicyError;
use unidex_common::policy::layout::Reader;

use super::data::{Batch, Example, TrainingSet, random_yaw};
use crate::ProposerError;
use crate::net::Params;

/// A model the loop can train, checkpoint and evaluate.
pub trait Trainable: Sized {
    /// Its name: the files `{NAME}.safetensors` and `{NAME}.adam.safetensors`.
    const NAME: &'static str;
    /// The `format` metadata of its weights files.
    const FORMAT: &'static str;
    /// Its shape, stored with the weights; a checkpoint of another shape is not resumed.
    type Shape: Serialize + DeserializeOwned + Clone + PartialEq;
    /// A fresh model of `shape`.
    fn build(shape: Self::Shape, rng: &mut ChaCha8Rng) -> Result<Self, ProposerError>;
    /// Its shape.
    fn shape(&self) -> &Self::Shape;
    /// Points its scene clouds have.
    fn points(&self) -> usize;
    /// Its parameters.
    fn store(&self) -> &Params;
    /// Its parameters, mutably.
    fn store_mut(&mut self) -> &mut Params;
    /// Data-dependent initialisation from the first batch of a fresh run (ActNorm's).
    fn initialise(&mut self, _batch: &Batch) -> Result<(), ProposerError> {
        Ok(())
    }
    /// The loss of a batch, a scalar to differentiate.
    fn loss(&self, batch: &Batch, rng: &mut ChaCha8Rng) -> Result<Tensor, ProposerError>;
    /// Each example's log-likelihood under the model.
    fn log_likelihood(&self, batch: &Batch) -> Result<Vec<f32>, ProposerError>;
}

/// The weights file of model `M` in the models directory `dir`.
#[must_use]
pub fn weights_file<M: Trainable>(dir: &Path) -> PathBuf {
    dir.join(format!("{}.safetensors", M::NAME))
}

/// The optimiser file of model `M` in the models directory `dir`.
#[must_use]
pub fn optimizer_file<M: Trainable>(dir: &Path) -> PathBuf {
    dir.join(format!("{}.adam.safetensors", M::NAME))
}

/// The training hyper-parameters.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct TrainParams {
    /// Adam's learning rate at step 0.
    pub lr: f32,
    /// The learning rate halves every this many steps.
    pub lr_halving_steps: usize,
    /// L2 weight decay, added to the gradient as torch's Adam does.
    pub weight_decay: f32,
    /// Adam's β₁, β₂, ε (torch's defaults).
    pub adam: (f32, f32, f32),
    /// Grasps per step.
    pub batch: usize,
    /// Steps to train to (a resumed run continues up to this).
    pub steps: usize,
    /// A checkpoint is written every this many steps, and at the end.
    pub checkpoint_every: usize,
    /// The share of grasps held out for validation.
    pub held_out_share: f32,
    /// Seeds the initial weights and every batch.
    pub seed: u64,
}

impl TrainParams {
    /// GraspIPDF's training in the reference.
    #[must_use]
    pub fn ipdf() -> Self {
        Self {
            lr: 1e-3,
            lr_halving_steps: 4000,
            weight_decay: 1e-4,
            adam: (0.9, 0.999, 1e-8),
            batch: 16,
            steps: 20_000,
            checkpoint_every: 500,
            held_out_share: 0.1,
            seed: 0,
        }
    }

    /// GraspGlow's training in the reference: as GraspIPDF's, batch 64.
    #[must_use]
    pub fn glow() -> Self {
        Self { batch: 64, ..Self::ipdf() }
    }

    /// The learning rate at `step`.
    #[must_use]
    pub fn lr_at(&self, step: usize) -> f32 {
        self.lr * 0.5f32.powi((step / self.lr_halving_steps.max(1)) as i32)
    }

    fn check(&self) -> Result<(), ProposerError> {
        let bad = |what: &'static str, problem: &str| {
            Err(ProposerError::InvalidParams { what, problem: problem.into() })
        };
        if !self.lr.is_finite() || self.lr <= 0.0 || !self.weight_decay.is_finite() || self.weight_decay < 0.0
        {
            return bad("train.lr", "the learning rate must be positive and the weight decay at least 0");
        }
        if self.batch == 0 || self.checkpoint_every == 0 {
            return bad("train.batch", "batch and checkpoint_every must be at least 1");
        }
        if !(0.0..1.0).contains(&self.held_out_share) {
            return bad("train.held_out_share", "must be in [0, 1)");
        }
        Ok(())
    }
}

/// What the loop tells whoever runs it.
pub trait TrainObserver {
    /// Training starts at `step` (0, or the checkpoint's) of `steps`.
    fn started(&self, _step: usize, _steps: usize) {}
    /// Step `step` (1-based) is done with this loss.
    fn step(&self, _step: usize, _loss: f32, _lr: f32) {}
    /// A checkpoint of step `step` was written; the held-out log-likelihood then, if any
    /// grasps are held out.
    fn checkpoint(&self, _step: usize, _held_out: Option<f32>) {}
    /// Whether to stop now (after a checkpoint), e.g. on Ctrl-C.
    fn should_stop(&self) -> bool {
        false
    }
}

impl TrainObserver for () {}

/// What a run did and how well the model does.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct TrainReport {
    /// The model's name.
    pub model: String,
    /// The step training reached.
    pub steps: usize,
    /// The step it resumed from (0 for a fresh run).
    pub resumed_from: usize,
    /// Parameters in the model.
    pub parameters: usize,
    /// Grasps trained on.
    pub train_grasps: usize,
    /// Grasps held out.
    pub held_out_grasps: usize,
    /// The mean loss over the run's last steps (up to 50).
    pub final_loss: Option<f32>,
    /// Mean log-likelihood of the held-out grasps (None if none are held out).
    pub held_out_log_likelihood: Option<f32>,
    /// The same over (up to 256 of) the training grasps.
    pub train_log_likelihood: f32,
    /// Seconds per training step (median over the run).
    pub seconds_per_step: Option<f64>,
    /// The held-out log-likelihood at each checkpoint of this run, `(step, value)`: where a
    /// model stops generalising shows here (the checkpoint kept is the last).
    pub held_out_curve: Vec<(usize, f32)>,
}

/// Trains model `M` of `shape` on `set` into the models directory `out`, resuming a
/// checkpoint there. A checkpoint of another shape or format is refused, not overwritten.
pub fn train<M: Trainable>(
    set: &TrainingSet,
    shape: &M::Shape,
    train: &TrainParams,
    out: &Path,
    observer: &dyn TrainObserver,
) -> Result<TrainReport, ProposerError> {
    train.check()?;
    let mut model = M::build(shape.clone(), &mut ChaCha8Rng::seed_from_u64(train.seed))?;
    check_points(set, model.points())?;
    let (b1, b2, eps) = train.adam;
    let mut adam = Adam::new(model.store().len(), b1, b2, eps);
    let meta = metadata::<M>(shape)?;
    let start = resume(&mut model, &mut adam, &meta, out)?;
    observer.started(start, train.steps);

    let mut losses = Vec::new();
    let mut times = Vec::new();
    let mut curve = Vec::new();
    let mut step = start;
    while step < train.steps {
        let began = Instant::now();
        let rng = &mut step_rng(train.seed, step);
        let examples: Vec<&Example> =
            (0..train.batch).map(|_| &set.train[rng.random_range(0..set.train.len())]).collect();
        let yaws: Vec<f32> = (0..train.batch).map(|_| random_yaw(rng)).collect();
        let batch = set.batch(&examples, &yaws);
        if step == 0 {
            model.initialise(&batch)?;
        }
        let loss = model.loss(&batch, rng)?;
        let grads = loss.backward()?;
        let lr = train.lr_at(step);
        model.store_mut().adam_step(&mut adam, &grads, lr, train.weight_decay)?;
        let loss = loss.to_scalar::<f32>()?;
        step += 1;
        times.push(began.elapsed().as_secs_f64());
        losses.push(loss);
        observer.step(step, loss, lr);
        let stop = observer.should_stop();
        if step % train.checkpoint_every == 0 || step == train.steps || stop {
            save(&model, &adam, &meta, step, out)?;
            let held_out = held_out_log_likelihood(&model, set, train.batch)?;
            if let Some(value) = held_out {
                curve.push((step, value));
            }
            observer.checkpoint(step, held_out);
        }
        if stop {
            break;
        }
    }

    let tail = &losses[losses.len().saturating_sub(50)..];
    let sample: Vec<&Example> = set.train.iter().step_by((set.train.len() / 256).max(1)).collect();
    times.sort_by(f64::total_cmp);
    Ok(TrainReport {
        model: M::NAME.to_owned(),
        steps: step,
        resumed_from: start,
        parameters: model.store().len(),
        train_grasps: set.train.len(),
        held_out_grasps: set.held_out.len(),
        final_loss: (!tail.is_empty()).then(|| tail.iter().sum::<f32>() / tail.len() as f32),
        held_out_log_likelihood: match curve.last() {
            Some(&(at, value)) if at == step => Some(value),
            _ => held_out_log_likelihood(&model, set, train.batch)?,
        },
        train_log_likelihood: mean(&log_likelihoods(&model, set, &sample, train.batch)?),
        seconds_per_step: times.get(times.len() / 2).copied(),
        held_out_curve: curve,
    })
}

/// The mean log-likelihood of the held-out grasps, `None` if none are held out.
fn held_out_log_likelihood<M: Trainable>(
    model: &M,
    set: &TrainingSet,
    batch: usize,
) -> Result<Option<f32>, ProposerError> {
    if set.held_out.is_empty() {
        return Ok(None);
    }
    Ok(Some(mean(&log_likelihoods(model, set, &set.held_out.iter().collect::<Vec<_>>(), batch)?)))
}

/// Each example's log-likelihood under `model`, scenes as stored (no yaw), in chunks of
/// `batch`.
pub fn log_likelihoods<M: Trainable>(
    model: &M,
    set: &TrainingSet,
    examples: &[&Example],
    batch: usize,
) -> Result<Vec<f32>, ProposerError> {
    let mut out = Vec::with_capacity(examples.len());
    for chunk in examples.chunks(batch.max(1)) {
        out.extend(model.log_likelihood(&set.batch(chunk, &vec![0.0; chunk.len()]))?);
    }
    Ok(out)
}

fn mean(values: &[f32]) -> f32 {
    (values.iter().map(|&v| f64::from(v)).sum::<f64>() / values.len().max(1) as f64) as f32
}

fn check_points(set: &TrainingSet, points: usize) -> Result<(), ProposerError> {
    match set.scenes.iter().find(|s| s.points.len() != points) {
        Some(s) => Err(ProposerError::InvalidParams {
            what: "scene points",
            problem: format!("the model takes {points} points, scene {} has {}", s.object_id, s.points.len()),
        }),
        None => Ok(()),
    }
}

/// Loads the weights file at `path` into a model of the shape it records.
pub fn load<M: Trainable>(path: &Path) -> Result<M, ProposerError> {
    let bytes = std::fs::read(path).map_err(|e| ProposerError::from(e).with_path(path))?;
    let read = || -> Result<M, ProposerError> {
        let reader = Reader::new(&bytes)?;
        check_format::<M>(&reader.metadata)?;
        let shape: M::Shape = serde_json::from_str(reader.metadata.get("model").map_or("", String::as_str))
            .map_err(|e| bad_meta("model", e.to_string()))?;
        let mut model = M::build(shape, &mut ChaCha8Rng::seed_from_u64(0))?;
        model.store_mut().load_safetensors(&bytes)?;
        Ok(model)
    };
    read().map_err(|e| e.with_path(path))
}

/// The metadata every checkpoint of this model carries: the format and the shape, as JSON.
fn metadata<M: Trainable>(shape: &M::Shape) -> Result<HashMap<String, String>, ProposerError> {
    Ok(HashMap::from([
        ("format".to_owned(), M::FORMAT.to_owned()),
        ("model".to_owned(), serde_json::to_string(shape).map_err(|e| bad_meta("model", e.to_string()))?),
    ]))
}

fn check_format<M: Trainable>(meta: &HashMap<String, String>) -> Result<(), ProposerError> {
    match meta.get("format") {
        Some(f) if f == M::FORMAT => Ok(()),
        found => Err(ProposerError::OtherWeights {
            found: found.cloned().unwrap_or_default(),
            expected: M::FORMAT,
        }),
    }
}

/// The step of the checkpoint in `out` (0 if there is none), loaded into `model` and `adam`.
fn resume<M: Trainable>(
    model: &mut M,
    adam: &mut Adam,
    meta: &HashMap<String, String>,
    out: &Path,
) -> Result<usize, ProposerError> {
    let (weights, optimizer) = (weights_file::<M>(out), optimizer_file::<M>(out));
    if !weights.exists() {
        return Ok(0);
    }
    let bytes = std::fs::read(&weights).map_err(|e| ProposerError::from(e).with_path(&weights))?;
    let found = Reader::new(&bytes).map_err(|e| ProposerError::from(e).with_path(&weights))?.metadata;
    check_format::<M>(&found).map_err(|e| e.with_path(&weights))?;
    if found.get("model") != meta.get("model") {
        return Err(ProposerError::InvalidParams {
            what: "resume",
            problem: format!(
                "{} holds another model ({}); train into another directory",
                weights.display(),
                found.get("model").map_or("none", String::as_str)
            ),
        });
    }
    let step: usize = parse_step(&found).map_err(|e| e.with_path(&weights))?;
    let adam_bytes = std::fs::read(&optimizer).map_err(|e| ProposerError::from(e).with_path(&optimizer))?;
    let fresh = adam.clone();
    let adam_meta = adam
        .load_safetensors(model.store().layout(), &adam_bytes)
        .map_err(|e| ProposerError::from(e).with_path(&optimizer))?;
    let adam_step = parse_step(&adam_meta).map_err(|e| e.with_path(&optimizer))?;
    if adam_step != step {
        // A run stopped between the two writes: the optimiser is a checkpoint ahead of the
        // weights. The weights mark the checkpoint; Adam's moments start afresh.
        tracing::warn!(
            weights = step,
            optimizer = adam_step,
            dir = %out.display(),
            "the optimiser file is of another step than the weights; resuming the weights with fresh Adam moments"
        );
        *adam = fresh;
    }
    model.store_mut().load_safetensors(&bytes).map_err(|e| e.with_path(&weights))?;
    Ok(step)
}

fn parse_step(meta: &HashMap<String, String>) -> Result<usize, ProposerError> {
    meta.get("step")
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| bad_meta("step", "missing or not a count".into()))
}

fn bad_meta(key: &str, reason: String) -> ProposerError {
    PolicyError::Safetensors { what: format!("metadata {key:?}"), reason }.into()
}

/// Writes the optimiser, then the weights (which mark the checkpoint), each atomically.
fn save<M: Trainable>(
    model: &M,
    adam: &Adam,
    meta: &HashMap<String, String>,
    step: usize,
    out: &Path,
) -> Result<(), ProposerError> {
    let mut meta = meta.clone();
    meta.insert("step".into(), step.to_string());
    let write = |path: PathBuf, bytes: Vec<u8>| {
        write_atomically(&path, &bytes).map_err(|e| ProposerError::from(e).with_path(&path))
    };
    write(optimizer_file::<M>(out), adam.to_safetensors(model.store().layout(), meta.clone())?)?;
    write(weights_file::<M>(out), model.store().to_safetensors(meta)?)
}

/// The batch generator of `step`: a function of the seed and the step only.
fn step_rng(seed: u64, step: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(step as u64 + 1);
    rng
}

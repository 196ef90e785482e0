//! `unidex bench`: speed figures as JSON lines, medians of repeated timed samples.

use std::time::{Duration, Instant};

use anyhow::Context;
use candle_core::{DType, Device, Tensor};
use clap::{Args, Subcommand};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3, convert};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;
use unidex_common::hand::{HandModel, HandSdf, Kinematics, TensorHand, tensor_hand::root_tensors};
use unidex_common::policy::{PolicyDims, PpoConfig};
use unidex_learner::{Ppo, PpoBatch};
use unidex_proposer::glow::{GlowParams, GraspGlow};
use unidex_proposer::ipdf::{GraspIpdf, IpdfParams};
use unidex_proposer::propose::Proposer;

/// `unidex bench ...`
#[derive(Subcommand)]
pub enum BenchCommand {
    /// Forward kinematics: hand states per second (CPU f32 and f64, candle f32).
    Fk {
        /// Hand states per batch.
        #[arg(long, default_value_t = 1024)]
        batch: usize,
        #[command(flatten)]
        common: BenchArgs,
    },
    /// Hand SDF: point evaluations per second (CPU f32, candle f32).
    Sdf {
        /// Hand states per batch.
        #[arg(long, default_value_t = 64)]
        batch: usize,
        /// Query points per hand state.
        #[arg(long, default_value_t = 2048)]
        points: usize,
        #[command(flatten)]
        common: BenchArgs,
    },
    /// One PPO minibatch update of the paper networks (`../shared/bench/ppo_update_torch.py`):
    /// forward, clipped surrogate + value loss, backward, grad-norm clip, Adam.
    PpoUpdate {
        /// Samples in the minibatch.
        #[arg(long, default_value_t = 2048)]
        minibatch: usize,
        /// Also time the update with the paper's PointNet on one object's cloud.
        #[arg(long)]
        pointnet: bool,
        #[command(flatten)]
        common: BenchArgs,
    },
    /// Goal proposals as the queryable makes them: K whole grasps (GraspIPDF rotations, then
    /// GraspGlow) for one object cloud; latency per query, p50 and p95 over the samples.
    Proposer {
        /// Grasps per query.
        #[arg(long, default_value_t = 64)]
        goals: usize,
        /// Points in the query's cloud.
        #[arg(long, default_value_t = 2048)]
        points: usize,
        /// Model sizes: paper, cpu or smoke (the weights are a fresh initialisation: latency
        /// does not depend on them).
        #[arg(long, default_value = "paper")]
        preset: String,
        #[command(flatten)]
        common: BenchArgs,
    },
}

/// Settings every benchmark shares.
#[derive(Args)]
pub struct BenchArgs {
    /// Worker threads for the CPU paths (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Timed samples; the median is reported.
    #[arg(long, default_value_t = 7)]
    samples: usize,
    /// Minimum length of one sample, in milliseconds.
    #[arg(long, default_value_t = 300)]
    sample_ms: u64,
    /// Accepted for symmetry with other commands: the output is always one JSON line.
    #[arg(long)]
    json: bool,
}

/// Runs a benchmark and prints its JSON line.
pub fn run(cmd: BenchCommand) -> anyhow::Result<()> {
    let (BenchCommand::Fk { common, .. }
    | BenchCommand::Sdf { common, .. }
    | BenchCommand::PpoUpdate { common, .. }
    | BenchCommand::Proposer { common, .. }) = &cmd;
    let threads = common.threads.unwrap_or(0);
    let pool = match cmd {
        // The learner's own pool: its workers flush denormals, as in training.
        BenchCommand::PpoUpdate { .. } => unidex_common::policy::math_pool(threads)?,
        _ => rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .context("building the benchmark thread pool")?,
    };
    let out = pool.install(|| match &cmd {
        BenchCommand::Fk { batch, common } => bench_fk(*batch, common),
        BenchCommand::Sdf { batch, points, common } => bench_sdf(*batch, *points, common),
        BenchCommand::PpoUpdate { minibatch, pointnet, common } => {
            bench_ppo_update(*minibatch, *pointnet, common)
        }
        BenchCommand::Proposer { goals, points, preset, common } => {
            bench_proposer(*goals, *points, preset, common)
        }
    })?;
    println!("{out}");
    Ok(())
}

/// Median seconds per call of `f`, each sample running `f` until `sample_ms` has passed.
fn median_secs(args: &BenchArgs, mut f: impl FnMut()) -> f64 {
    f(); // warm-up: caches, allocations, lazily built state
    let min = Duration::from_millis(args.sample_ms);
    let mut per_call: Vec<f64> = (0..args.samples.max(1))
        .map(|_| {
            let start = Instant::now();
            let mut calls = 0u32;
            while start.elapsed() < min || calls == 0 {
                f();
                calls += 1;
            }
            start.elapsed().as_secs_f64() / f64::from(calls)
        })
        .collect();
    per_call.sort_by(f64::total_cmp);
    per_call[per_call.len() / 2]
}

fn random_states(model: &HandModel, batch: usize) -> (Vec<Isometry3<f64>>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let roots = (0..batch)
        .map(|_| {
            let t = Vector3::new(
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.1..0.1),
                rng.random_range(0.0..0.3),
            );
            let r = UnitQuaternion::from_scaled_axis(Vector3::new(
                rng.random_range(-3.0..3.0),
                rng.random_range(-1.5..1.5),
                rng.random_range(-3.0..3.0),
            ));
            Isometry3::from_parts(Translation3::from(t), r)
        })
        .collect();
    let joints = (0..batch).flat_map(|_| model.sample_joints(&mut rng)).collect();
    (roots, joints)
}

fn bench_fk(batch: usize, args: &BenchArgs) -> anyhow::Result<serde_json::Value> {
    let model = HandModel::shadow_hand();
    let (roots, joints) = random_states(&model, batch);
    let links = model.links.len();

    let k64 = Kinematics::<f64>::new(&model);
    let mut out64 = vec![Isometry3::identity(); batch * links];
    let s64 = median_secs(args, || k64.forward_batch(&roots, &joints, &mut out64).expect("shapes match"));

    let k32 = Kinematics::<f32>::new(&model);
    let (roots32, joints32): (Vec<Isometry3<f32>>, Vec<f32>) =
        (roots.iter().map(|r| convert(*r)).collect(), joints.iter().map(|&q| q as f32).collect());
    let mut out32 = vec![Isometry3::identity(); batch * links];
    let s32 = median_secs(args, || k32.forward_batch(&roots32, &joints32, &mut out32).expect("shapes match"));

    let device = Device::Cpu;
    let hand = TensorHand::new(&model, &device, DType::F32)?;
    let (rot, trans) = root_tensors(&roots, &device, DType::F32)?;
    let q = Tensor::from_vec(joints32.clone(), (batch, model.dof()), &device)?;
    let st = median_secs(args, || {
        hand.forward(&rot, &trans, &q).expect("shapes match");
    });
    Ok(json!({
        "bench": "fk",
        "batch": batch,
        "threads": rayon::current_num_threads(),
        "links": links,
        "cpu_f32_hand_states_per_sec": batch as f64 / s32,
        "cpu_f64_hand_states_per_sec": batch as f64 / s64,
        "candle_f32_hand_states_per_sec": batch as f64 / st,
    }))
}

fn bench_sdf(batch: usize, n_points: usize, args: &BenchArgs) -> anyhow::Result<serde_json::Value> {
    let model = HandModel::shadow_hand();
    let (roots, joints) = random_states(&model, batch);
    let links = model.links.len();
    let k32 = Kinematics::<f32>::new(&model);
    let roots32: Vec<Isometry3<f32>> = roots.iter().map(|r| convert(*r)).collect();
    let joints32: Vec<f32> = joints.iter().map(|&q| q as f32).collect();
    let mut poses = vec![Isometry3::identity(); batch * links];
    k32.forward_batch(&roots32, &joints32, &mut poses)?;
    // Query points spread over the hand's workspace, as object surface points would be.
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let points: Vec<Point3<f32>> = (0..n_points)
        .map(|_| {
            Point3::new(
                rng.random_range(-0.15..0.15),
                rng.random_range(-0.15..0.15),
                rng.random_range(-0.05..0.35),
            )
        })
        .collect();
    let sdf = HandSdf::new(&model)?;
    let mut out = vec![0.0f32; batch * n_points];
    let cpu = median_secs(args, || sdf.distances_batch(&poses, &points, &mut out).expect("shapes match"));

    let device = Device::Cpu;
    let hand = TensorHand::new(&model, &device, DType::F32)?;
    let (rot, trans) = root_tensors(&roots, &device, DType::F32)?;
    let q = Tensor::from_vec(joints32, (batch, model.dof()), &device)?;
    let frames = hand.forward(&rot, &trans, &q)?;
    let flat: Vec<f32> = points.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    let pts = Tensor::from_vec(flat, (1, n_points, 3), &device)?
        .broadcast_as((batch, n_points, 3))?
        .contiguous()?;
    let tensor = median_secs(args, || {
        hand.sdf(&frames, &pts).expect("shapes match");
    });
    let evals = (batch * n_points) as f64;
    Ok(json!({
        "bench": "sdf",
        "batch": batch,
        "points": n_points,
        "primitives": sdf.primitive_count(),
        "threads": rayon::current_num_threads(),
        "cpu_f32_point_evals_per_sec": evals / cpu,
        "candle_f32_point_evals_per_sec": evals / tensor,
    }))
}

/// The torch anchor's workload: obs 300 → actor and critic MLPs (1024, 1024, 512, 512) ELU →
/// 24 / 1, random normal inputs, plain value loss, no entropy bonus.
fn bench_ppo_update(samples: usize, pointnet: bool, args: &BenchArgs) -> anyhow::Result<serde_json::Value> {
    let mut cfg = PpoConfig::paper();
    cfg.clip_value_loss = false;
    cfg.net.cloud_points = 0;
    let plain = ms_per_update(cfg.clone(), samples, args)?;
    let with_pointnet = if pointnet {
        cfg.net.cloud_points = PpoConfig::paper().net.cloud_points;
        Some(ms_per_update(cfg, samples, args)?)
    } else {
        None
    };
    Ok(json!({
        "bench": "ppo-update",
        "engine": "unidex-learner (gemm, hand-written backward)",
        "threads": rayon::current_num_threads(),
        "minibatch": samples,
        "updates_timed": args.samples.max(10),
        "ms_per_update": plain,
        "ms_per_update_pointnet": with_pointnet,
        "cloud_points": with_pointnet.map(|_| PpoConfig::paper().net.cloud_points),
    }))
}

/// Median milliseconds of single minibatch updates (at least 10, after 3 warm-up updates).
fn ms_per_update(cfg: PpoConfig, samples: usize, args: &BenchArgs) -> anyhow::Result<f64> {
    let dims = PolicyDims { state: 300, action: 24 };
    let points = cfg.net.cloud_points;
    let mut ppo = Ppo::new(cfg, dims, 0);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut randn = |n: usize| -> Vec<f32> {
        (0..n).map(|_| unidex_common::policy::layout::normal(&mut rng) as f32).collect()
    };
    let batch = PpoBatch {
        states: randn(samples * dims.state),
        object: vec![0; samples],
        clouds: randn(points * 3).into_iter().map(|x| 0.05 * x).collect(),
        actions: randn(samples * dims.action),
        log_probs: randn(samples),
        values: randn(samples),
        advantages: randn(samples),
        returns: randn(samples),
    };
    let valid = batch.validate(ppo.policy())?;
    let rows: Vec<usize> = (0..samples).collect();
    // Once per update, not per minibatch: outside the timed unit.
    let proximal = ppo.proximal(&valid)?;
    for _ in 0..3 {
        ppo.train_minibatch(&valid, &proximal, &rows)?;
    }
    let mut ms = (0..args.samples.max(10))
        .map(|_| {
            let start = Instant::now();
            ppo.train_minibatch(&valid, &proximal, &rows)?;
            Ok(start.elapsed().as_secs_f64() * 1e3)
        })
        .collect::<anyhow::Result<Vec<f64>>>()?;
    ms.sort_by(f64::total_cmp);
    Ok(ms[ms.len() / 2])
}

fn bench_proposer(
    goals: usize,
    points: usize,
    preset: &str,
    args: &BenchArgs,
) -> anyhow::Result<serde_json::Value> {
    let rng = &mut ChaCha8Rng::seed_from_u64(0);
    let proposer = Proposer::new(
        GraspIpdf::new(IpdfParams::preset(preset.parse()?), rng)?,
        GraspGlow::new(GlowParams::preset(preset.parse()?), rng)?,
    );
    // A 6 cm box on the table, `points` random points over its faces.
    let cloud: Vec<Point3<f32>> = (0..points)
        .map(|i| {
            let mut p =
                [rng.random_range(-0.03..0.03), rng.random_range(-0.03..0.03), rng.random_range(0.0..0.06)];
            p[i % 3] = if i % 3 == 2 {
                0.06 * f32::from(u8::from(i % 2 == 0))
            } else {
                0.03f32.copysign(rng.random_range(-1.0..1.0))
            };
            Point3::from(p)
        })
        .collect();
    proposer.propose(&cloud, goals, rng)?; // warm-up
    let mut seconds: Vec<f64> = (0..args.samples.max(1))
        .map(|_| {
            let start = Instant::now();
            proposer.propose(&cloud, goals, rng).map(|_| start.elapsed().as_secs_f64())
        })
        .collect::<Result<_, _>>()?;
    seconds.sort_by(f64::total_cmp);
    let quantile = |q: f64| seconds[((seconds.len() - 1) as f64 * q).round() as usize];
    Ok(serde_json::json!({
        "bench": "proposer",
        "preset": preset,
        "goals": goals,
        "points": points,
        "samples": seconds.len(),
        "threads": rayon::current_num_threads(),
        "tta": false,
        "latency_ms_p50": quantile(0.5) * 1e3,
        "latency_ms_p95": quantile(0.95) * 1e3,
    }))
}

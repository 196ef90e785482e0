//! `unidex synth`: grasp dataset synthesis (§A) into a directory of `.safetensors` files, one
//! per object instance, with a `manifest.json` (format in `unidex_proposer::synth::dataset`).
//!
//! Per object: settle → initialise N grasps → anneal → validate → write. Resumable: a rerun
//! into the same directory skips the objects whose files are complete.

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use nalgebra::Isometry3;
use serde_json::{Value, json};
use unidex_actor::env::ObjectPool;
use unidex_common::metrics::{joint_std, rotation_std, translation_std};
use unidex_common::objects::{DecompositionCache, Manifest, ManifestEntry, ObjectParams, Split};
use unidex_proposer::ProposerError;
use unidex_proposer::synth::dataset::ObjectGrasps;
use unidex_proposer::synth::{
    EnergyTerms, ObjectOutcome, SynthHand, SynthObserver, SynthParams, SynthProgress, Synthesizer,
    ValidateParams, synthesize_into,
};

/// `unidex synth ...`: which objects, how many grasps, where to.
#[derive(Args, Clone, Debug)]
pub struct SynthArgs {
    /// The object set: `bundled` (the procedural set) or a manifest file.
    #[arg(long, default_value = "bundled")]
    objects: String,
    /// Only these categories (comma-separated), e.g. `box,cylinder`.
    #[arg(long, value_delimiter = ',')]
    category: Vec<String>,
    /// Only the first K instances of each category (manifest order).
    #[arg(long)]
    instances: Option<usize>,
    /// Only these scales (bounding-sphere radius, m), e.g. `0.08,0.10`.
    #[arg(long, value_delimiter = ',')]
    scale: Vec<f32>,
    /// Only this split: train, unseen_object or unseen_category.
    #[arg(long)]
    split: Option<Split>,
    /// Grasps synthesised per object.
    #[arg(long)]
    per_object: usize,
    /// Optimiser steps per grasp [default: the parameters' `anneal.steps`, 6000].
    #[arg(long)]
    steps: Option<usize>,
    /// The dataset directory (created if needed; a rerun resumes it).
    #[arg(long)]
    out: PathBuf,
    /// Run seed: each object's grasps are drawn from it and the object's id.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Parameter preset: `paper` (§A as written: 4 contacts, eq. 1's weights) or `enveloping`
    /// (8 contacts, the fingers kept out of the object and above the table; most of its grasps
    /// hold, see BENCHMARKS.md).
    #[arg(long, default_value = "paper")]
    preset: String,
    /// A JSON file of synthesis parameters put over the preset's, field by field (any subset
    /// of `SynthParams`, nested, e.g. `{"weights": {"tpen": 40}}`).
    #[arg(long)]
    params: Option<PathBuf>,
    /// Print the summary as one JSON document on stdout.
    #[arg(long)]
    json: bool,
}

/// Runs `unidex synth`.
pub fn run(args: &SynthArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.per_object > 0, "--per-object must be at least 1");
    let threads = args.threads.unwrap_or_else(super::num_cores).max(1);
    let pool =
        rayon::ThreadPoolBuilder::new().num_threads(threads).build().context("building the thread pool")?;
    let summary = pool.install(|| synth(args, threads))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_summary(&summary);
    }
    Ok(())
}

/// The run itself, on the current rayon pool of `threads` threads; returns the summary.
fn synth(args: &SynthArgs, threads: usize) -> anyhow::Result<Value> {
    let mut params = SynthParams::preset(&args.preset)?;
    if let Some(path) = args.params.as_deref() {
        let overrides: Value = super::params_file(Some(path), "JSON")?;
        params = params.with_overrides(&overrides).with_context(|| path.display().to_string())?;
    }
    if let Some(steps) = args.steps {
        params.anneal.steps = steps;
    }
    tracing::info!(config = %serde_json::to_string(&params)?, "synthesis parameters");
    let manifest = super::object_set(&args.objects)?;
    let entries = select(&manifest, args);
    anyhow::ensure!(
        !entries.is_empty(),
        "no object matches the selection (--objects, --category, --instances, --scale, --split)"
    );
    let synthesizer = Synthesizer::new(SynthHand::shadow_hand()?, params)?;

    let bars = Bars::new(entries.len(), args.per_object, synthesizer.params().anneal.steps);
    let start = Instant::now();
    let outcomes = synthesize_into(
        &synthesizer,
        &args.out,
        &entries,
        args.per_object,
        args.seed,
        (&ObjectParams::default(), &DecompositionCache::user_default()),
        &bars,
    )?;
    bars.finish();
    let limits = &synthesizer.params().validate;
    Ok(summary(&outcomes, &args.out, start.elapsed().as_secs_f64(), threads, limits))
}

/// The manifest entries the arguments select, in manifest order.
fn select<'m>(manifest: &'m Manifest, args: &SynthArgs) -> Vec<&'m ManifestEntry> {
    let mut entries = ObjectPool::select(manifest, args.split, &args.category, &args.scale);
    if let Some(k) = args.instances {
        // The first K distinct objects of each category; all their scales stay.
        let mut kept: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
        let mut keep = HashSet::new();
        for e in &entries {
            let objects = kept.entry(e.category.as_str()).or_default();
            if !objects.contains(&e.object.as_str()) && objects.len() < k {
                objects.push(e.object.as_str());
            }
            if objects.contains(&e.object.as_str()) {
                keep.insert(e.id.as_str());
            }
        }
        entries.retain(|e| keep.contains(e.id.as_str()));
    }
    entries
}

/// Two progress bars: objects, and the current object's annealing steps then validations.
struct Bars {
    _multi: MultiProgress,
    objects: ProgressBar,
    object: ProgressBar,
    steps: u64,
    grasps: u64,
}

impl Bars {
    fn new(objects: usize, grasps: usize, steps: usize) -> Self {
        let multi = MultiProgress::new();
        let style = |template: &str| {
            ProgressStyle::with_template(template).expect("a valid template").progress_chars("=> ")
        };
        let bar = multi.add(ProgressBar::new(objects as u64));
        bar.set_style(style("objects [{bar:30}] {pos}/{len} eta {eta} {msg}"));
        let object = multi.add(ProgressBar::new(steps as u64));
        object.set_style(style("{prefix:>9} [{bar:30}] {pos}/{len} {per_sec} {msg}"));
        Self { _multi: multi, objects: bar, object, steps: steps as u64, grasps: grasps as u64 }
    }

    fn finish(&self) {
        self.object.finish_and_clear();
        self.objects.finish_and_clear();
    }
}

impl SynthObserver for Bars {
    fn object_started(&self, id: &str, _index: usize, _of: usize) {
        self.objects.set_message(id.to_owned());
        self.object.set_prefix("anneal");
        self.object.set_length(self.steps);
        self.object.set_position(0);
    }

    fn progress(&self, _id: &str, progress: SynthProgress) {
        match progress {
            SynthProgress::Annealed { steps, .. } => self.object.set_position(steps as u64),
            SynthProgress::Validated { grasps, .. } => {
                if self.object.prefix() != "validate" {
                    self.object.set_prefix("validate");
                    self.object.set_length(self.grasps);
                }
                self.object.set_position(grasps as u64);
            }
        }
    }

    fn unreadable(&self, id: &str, error: &ProposerError) {
        tracing::warn!(object = id, error = %error, "an existing file does not read back; synthesising it again");
    }

    fn object_finished(&self, id: &str, grasps: &ObjectGrasps, skipped: bool) {
        let valid = grasps.valid_count();
        tracing::debug!(object = id, skipped, valid, grasps = grasps.grasps.len(), "object done");
        self.objects.inc(1);
    }
}

/// The run's summary: counts and valid and held fractions over every selected object
/// (synthesised now or found complete), the throughput of this run, the same counts per
/// category, per scale and per category × scale with why the invalid grasps failed, the mean
/// of each final energy term and the Q1 distribution (all grasps, and valid ones).
fn summary(
    outcomes: &[ObjectOutcome],
    out: &Path,
    seconds: f64,
    threads: usize,
    limits: &ValidateParams,
) -> Value {
    let all = || outcomes.iter().flat_map(|o| &o.grasps.grasps);
    let optimised = all().count();
    let valid = all().filter(|g| g.valid).count();
    let held = all().filter(|g| g.held).count();
    let fresh: Vec<&ObjectOutcome> = outcomes.iter().filter(|o| !o.skipped).collect();
    let run_optimised: usize = fresh.iter().map(|o| o.grasps.grasps.len()).sum();
    let run_valid: usize = fresh.iter().map(|o| o.grasps.valid_count()).sum();
    let core_hours = seconds * threads as f64 / 3600.0;

    let mut per_category: BTreeMap<String, Cell> = BTreeMap::new();
    let mut per_scale: BTreeMap<String, Cell> = BTreeMap::new();
    let mut per_cell: BTreeMap<String, BTreeMap<String, Cell>> = BTreeMap::new();
    for o in outcomes {
        let (category, scale) = (o.grasps.category.clone(), format!("{:.2}", o.grasps.scale));
        for cell in [
            per_category.entry(category.clone()).or_default(),
            per_scale.entry(scale.clone()).or_default(),
            per_cell.entry(category).or_default().entry(scale).or_default(),
        ] {
            cell.add(&o.grasps, limits);
        }
    }
    let cells = |m: BTreeMap<String, Cell>| -> Value {
        Value::Object(m.into_iter().map(|(k, c)| (k, c.to_json())).collect())
    };
    let per_cell = Value::Object(per_cell.into_iter().map(|(k, m)| (k, cells(m))).collect());
    let energy_mean: serde_json::Map<String, Value> = EnergyTerms::NAMES
        .iter()
        .enumerate()
        .map(|(k, name)| {
            let sum: f64 = all().map(|g| f64::from(g.energy[k])).sum();
            ((*name).to_owned(), json!(sum / optimised.max(1) as f64))
        })
        .collect();
    let q1_all: Vec<f32> = all().map(|g| g.q1).collect();
    let q1_valid: Vec<f32> = all().filter(|g| g.valid).map(|g| g.q1).collect();
    let penetration_mean = all().map(|g| f64::from(g.penetration)).sum::<f64>() / optimised.max(1) as f64;
    json!({
        "out": out.display().to_string(),
        "objects": outcomes.len(),
        "objects_synthesised": fresh.len(),
        "objects_skipped": outcomes.len() - fresh.len(),
        "optimised": optimised,
        "valid": valid,
        "valid_fraction": fraction(valid, optimised),
        "held": held,
        "held_fraction": fraction(held, optimised),
        "this_run": {
            "optimised": run_optimised,
            "valid": run_valid,
            "seconds": seconds,
            "threads": threads,
            "grasps_per_minute": run_optimised as f64 / (seconds / 60.0).max(1e-9),
        },
        "valid_grasps_per_core_hour": run_valid as f64 / core_hours.max(1e-12),
        "per_category": cells(per_category),
        "per_scale": cells(per_scale),
        "per_category_scale": per_cell,
        "energy_terms_mean": energy_mean,
        "penetration_mean": penetration_mean,
        "q1": quantiles(&q1_all),
        "q1_valid": quantiles(&q1_valid),
        "diversity_valid": diversity(outcomes),
    })
}

/// How diverse each object's valid grasps are (§C.3.1: rotation std about the chordal L2 mean,
/// translation std, joint std), the hand root taken into the object's frame, averaged over
/// the objects with two valid grasps or more; null when there are none.
fn diversity(outcomes: &[ObjectOutcome]) -> Value {
    let mut sums = [0.0f64; 3];
    let mut objects = 0usize;
    for o in outcomes {
        let valid: Vec<_> = o.grasps.grasps.iter().filter(|g| g.valid).collect();
        if valid.len() < 2 {
            continue;
        }
        let in_object: Vec<Isometry3<f64>> =
            valid.iter().map(|g| g.object::<f64>().inverse() * g.root::<f64>()).collect();
        let rotations: Vec<_> = in_object.iter().map(|p| p.rotation.to_rotation_matrix()).collect();
        let translations: Vec<_> = in_object.iter().map(|p| p.translation.vector).collect();
        let joints: Vec<Vec<f64>> =
            valid.iter().map(|g| g.joints.iter().map(|&q| f64::from(q)).collect()).collect();
        // A stored grasp is finite (the dataset reader refuses NaN), so these cannot fail.
        let (Ok(r), Ok(t), Ok(j)) =
            (rotation_std(&rotations), translation_std(&translations), joint_std(&joints))
        else {
            continue;
        };
        for (sum, v) in sums.iter_mut().zip([r, t, j]) {
            *sum += v;
        }
        objects += 1;
    }
    if objects == 0 {
        return Value::Null;
    }
    let n = objects as f64;
    json!({
        "objects": objects,
        "rotation_std_rad": sums[0] / n,
        "translation_std_m": sums[1] / n,
        "joint_std_rad": sums[2] / n,
    })
}

/// Counts over the grasps of some objects: how many, valid, held, and why the invalid ones
/// failed (a grasp may fail several ways).
#[derive(Clone, Copy, Debug, Default)]
struct Cell {
    objects: usize,
    optimised: usize,
    valid: usize,
    held: usize,
    /// The hand no longer touched the object after some gravity run.
    lost: usize,
    /// The object went deeper into the hand than `max_penetration`.
    penetrating: usize,
    /// The hand reached deeper below the table than `max_table_penetration`.
    through_table: usize,
}

impl Cell {
    fn add(&mut self, grasps: &ObjectGrasps, limits: &ValidateParams) {
        self.objects += 1;
        for g in &grasps.grasps {
            self.optimised += 1;
            self.valid += usize::from(g.valid);
            self.held += usize::from(g.held);
            self.lost += usize::from(!g.touching.iter().all(|&t| t));
            self.penetrating += usize::from(g.penetration > limits.max_penetration);
            self.through_table += usize::from(g.table_penetration > limits.max_table_penetration);
        }
    }

    fn to_json(self) -> Value {
        json!({
            "objects": self.objects,
            "optimised": self.optimised,
            "valid": self.valid,
            "valid_fraction": fraction(self.valid, self.optimised),
            "held": self.held,
            "held_fraction": fraction(self.held, self.optimised),
            "failed": {
                "lost": self.lost,
                "penetrating": self.penetrating,
                "through_table": self.through_table,
            },
        })
    }
}

fn fraction(part: usize, whole: usize) -> Value {
    if whole == 0 { Value::Null } else { json!(part as f64 / whole as f64) }
}

/// Mean, minimum, quartiles, 10th and 90th percentiles and maximum of the finite `values`
/// (Q1 is NaN where its wrench hull could not be built); null when there are none.
fn quantiles(values: &[f32]) -> Value {
    let mut v: Vec<f64> = values.iter().filter(|x| x.is_finite()).map(|&x| f64::from(x)).collect();
    if v.is_empty() {
        return Value::Null;
    }
    v.sort_by(f64::total_cmp);
    // Linear interpolation between order statistics (numpy's default).
    let at = |q: f64| {
        let pos = q * (v.len() - 1) as f64;
        let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
        v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
    };
    json!({
        "count": v.len(),
        "mean": v.iter().sum::<f64>() / v.len() as f64,
        "min": v[0],
        "p10": at(0.1),
        "p25": at(0.25),
        "p50": at(0.5),
        "p75": at(0.75),
        "p90": at(0.9),
        "max": v[v.len() - 1],
        "nan": values.len() - v.len(),
    })
}

/// The category × scale table: valid % (held %) per cell; for a cell with no valid grasp, the
/// share of its grasps that lost the object, went into it, or through the table.
fn print_table(s: &Value) {
    let (Some(cells), Some(scales)) = (s["per_category_scale"].as_object(), s["per_scale"].as_object())
    else {
        return;
    };
    let percent = |c: &Value, key: &str| 100.0 * c[key].as_f64().unwrap_or(0.0);
    println!("valid % (held %)  {}", scales.keys().map(|k| format!("{k:>13}")).collect::<String>());
    for (category, row) in cells {
        let mut line = format!("{category:<17}");
        for scale in scales.keys() {
            line += &match row.get(scale) {
                Some(c) => format!(
                    "{:>13}",
                    format!("{:.0} ({:.0})", percent(c, "valid_fraction"), percent(c, "held_fraction"))
                ),
                None => format!("{:>13}", "–"),
            };
        }
        println!("{line}");
    }
    for (category, row) in cells {
        for (scale, c) in row.as_object().into_iter().flatten() {
            if c["valid"] == 0 {
                let n = c["optimised"].as_f64().unwrap_or(0.0).max(1.0);
                let share = |key: &str| 100.0 * c["failed"][key].as_f64().unwrap_or(0.0) / n;
                println!(
                    "  {category} {scale}: no valid grasp; {:.0} % lost the object, {:.0} % went into it, {:.0} % through the table",
                    share("lost"),
                    share("penetrating"),
                    share("through_table")
                );
            }
        }
    }
}

fn print_summary(s: &Value) {
    println!(
        "{} objects ({} synthesised, {} already complete) in {}",
        s["objects"], s["objects_synthesised"], s["objects_skipped"], s["out"]
    );
    println!(
        "grasps: {} optimised, {} valid ({:.3})",
        s["optimised"],
        s["valid"],
        s["valid_fraction"].as_f64().unwrap_or(0.0)
    );
    println!(
        "this run: {} grasps in {:.1} s on {} threads, {:.1} valid grasps per core-hour",
        s["this_run"]["optimised"],
        s["this_run"]["seconds"].as_f64().unwrap_or(0.0),
        s["this_run"]["threads"],
        s["valid_grasps_per_core_hour"].as_f64().unwrap_or(0.0)
    );
    println!(
        "held (object within the displacement limit): {} ({:.3})",
        s["held"],
        s["held_fraction"].as_f64().unwrap_or(0.0)
    );
    print_table(s);
    println!("mean energy terms: {}", s["energy_terms_mean"]);
    println!("Q1: {}", s["q1"]);
}

#[cfg(test)]
mod tests {
    use unidex_proposer::synth::GraspRecord;

    use super::*;
    use unidex_common::objects::bundled_set;

    #[test]
    fn diversity_is_measured_in_the_object_frame_over_valid_grasps() {
        // The object turned 90° about z; two valid grasps a quarter turn apart about z and
        // 2 cm apart in the object's frame, joints 0.1 and 0.3; an invalid one far away.
        let s = std::f32::consts::FRAC_1_SQRT_2;
        let object_pose = [0.0, 0.0, 0.05, s, 0.0, 0.0, s];
        let grasp = |valid, translation, rotation, q| GraspRecord {
            translation,
            rotation,
            joints: vec![q; 22],
            object_pose,
            valid,
            held: valid,
            touching: [valid; 6],
            q1: 0.1,
            penetration: 0.0,
            table_penetration: 0.0,
            displacement: [0.0; 6],
            energy: [0.0; EnergyTerms::NAMES.len()],
        };
        // World positions of object-frame (0.01, 0, 0.1) and (−0.01, 0, 0.1): the object's x is world y.
        let grasps = vec![
            grasp(true, [0.0, 0.01, 0.15], [s, 0.0, 0.0, s], 0.1),
            grasp(true, [0.0, -0.01, 0.15], [0.0, 0.0, 0.0, 1.0], 0.3),
            grasp(false, [1.0, 1.0, 1.0], [1.0, 0.0, 0.0, 0.0], 1.5),
        ];
        let object = ObjectGrasps {
            object_id: "box-000-s0.08".into(),
            category: "box".into(),
            scale: 0.08,
            seed: 0,
            joint_names: Vec::new(),
            config: String::new(),
            grasps,
        };
        let d = diversity(&[ObjectOutcome { grasps: object, skipped: false }]);
        let close = |key: &str, want: f64| {
            let got = d[key].as_f64().unwrap();
            assert!((got - want).abs() < 1e-5, "{key}: {got}, want {want}");
        };
        assert_eq!(d["objects"], 1);
        close("rotation_std_rad", std::f64::consts::FRAC_PI_4);
        close("translation_std_m", 0.01);
        close("joint_std_rad", 0.1);
        assert_eq!(diversity(&[]), Value::Null);
    }

    #[test]
    fn quantiles_interpolate_and_skip_nan() {
        let q = quantiles(&[4.0, 1.0, f32::NAN, 3.0, 2.0]);
        assert_eq!(q["count"], 4);
        assert_eq!(q["nan"], 1);
        assert_eq!(q["p50"], 2.5);
        assert_eq!((q["min"].as_f64(), q["max"].as_f64()), (Some(1.0), Some(4.0)));
        assert_eq!(quantiles(&[]), Value::Null);
    }

    fn args(category: &[&str], instances: usize, scale: f32, out: PathBuf) -> SynthArgs {
        SynthArgs {
            objects: "bundled".into(),
            category: category.iter().map(|c| (*c).to_owned()).collect(),
            instances: Some(instances),
            scale: vec![scale],
            split: None,
            per_object: 2,
            steps: Some(40),
            out,
            seed: 0,
            threads: Some(1),
            preset: "paper".into(),
            params: None,
            json: true,
        }
    }

    #[test]
    fn instances_keep_the_first_k_objects_of_each_category_at_every_scale() {
        let manifest = bundled_set();
        let args = args(&["box", "cylinder"], 2, 0.08, PathBuf::new());
        let ids: Vec<&str> = select(&manifest, &args).iter().map(|e| e.id.as_str()).collect();
        assert_eq!(ids, ["box-000-s0.08", "box-001-s0.08", "cylinder-000-s0.08", "cylinder-001-s0.08"]);
    }

    /// A tiny run (one box, two grasps, 40 steps) writes its file and manifest and summarises
    /// with the documented keys; run again, it skips the finished object.
    #[test]
    fn a_tiny_run_summarises_and_resumes() {
        let dir = tempfile::tempdir().unwrap();
        let args = args(&["box"], 1, 0.06, dir.path().join("grasps"));
        let first = synth(&args, 1).unwrap();
        assert_eq!((first["optimised"].as_u64(), first["objects_synthesised"].as_u64()), (Some(2), Some(1)));
        for key in ["valid", "valid_fraction", "valid_grasps_per_core_hour", "energy_terms_mean", "q1"] {
            assert!(!first[key].is_null(), "{key}: {first}");
        }
        assert_eq!(first["per_category"]["box"]["optimised"], 2);
        let cell = &first["per_category_scale"]["box"]["0.06"];
        assert_eq!((cell["objects"].as_u64(), cell["optimised"].as_u64()), (Some(1), Some(2)), "{first}");
        assert_eq!(first["per_scale"]["0.06"]["optimised"], 2);
        // A valid grasp never lost the object, nor went into it.
        let count = |key: &str| cell["failed"][key].as_u64().unwrap();
        let valid = cell["valid"].as_u64().unwrap();
        assert!(valid + count("lost").max(count("penetrating")) <= 2, "{cell}");
        assert!(!first["held_fraction"].is_null());
        assert_eq!(first["energy_terms_mean"].as_object().unwrap().len(), EnergyTerms::NAMES.len());
        assert!(dir.path().join("grasps/box-000-s0.06.safetensors").exists());
        let again = synth(&args, 1).unwrap();
        assert_eq!(
            (again["objects_skipped"].as_u64(), again["this_run"]["optimised"].as_u64()),
            (Some(1), Some(0))
        );
        assert_eq!(again["valid"], first["valid"]);
    }
}

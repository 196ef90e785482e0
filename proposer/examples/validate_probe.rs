//! Measurement probes for grasp validation; figures go to `BENCHMARKS.md`.
//!
//! ```text
//! cargo run -p unidex-proposer --example validate_probe -- table DATASET_DIR [NAME=JSON ...]
//! cargo run -p unidex-proposer --example validate_probe -- trace DATASET_FILE GRASP DIRECTION [JSON]
//! ```
//!
//! `table`: validates every stored grasp of a `unidex synth` directory again under each
//! variant of the validation parameters (each `JSON` put over `ValidateParams::default()`
//! field by field; `default` always runs first) and prints a markdown table: valid and held
//! fractions per scale and in all, and the validation's grasps per core-second. The grasps
//! are those synthesis produced, so every variant judges the same ones.
//!
//! `trace`: one stored grasp, one gravity direction (an index into `GRAVITY_DIRECTIONS`:
//! +x, −x, +y, −y, +z, −z), step by step: the press, then the object's displacement and
//! speed, the links touching it with their contact forces, the joints' stretch and the
//! finger efforts.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::time::Instant;

use rayon::prelude::*;
use unidex_common::config::overlay;
use unidex_common::objects::{DecompositionCache, ObjectParams, PreparedObject, bundled_set};
use unidex_proposer::synth::dataset::{GraspRecord, ObjectGrasps};
use unidex_proposer::synth::{
    GRAVITY_DIRECTIONS, HandState, SceneObject, SynthHand, ValidateParams, Validator,
};

type Result<T> = std::result::Result<T, Box<dyn std::error::Error + Send + Sync>>;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("table") if args.len() >= 2 => table(Path::new(&args[1]), &args[2..]),
        Some("trace") if args.len() >= 4 => {
            trace(Path::new(&args[1]), args[2].parse()?, args[3].parse()?, args.get(4).map(String::as_str))
        }
        _ => {
            Err("usage: validate_probe table DIR [NAME=JSON ...] | trace FILE GRASP DIRECTION [JSON]".into())
        }
    }
}

/// `ValidateParams::default()` with `json` laid over it, field by field (`config::overlay`).
fn params(json: Option<&str>) -> Result<ValidateParams> {
    let defaults = ValidateParams::default();
    match json {
        Some(json) => Ok(overlay(&defaults, &serde_json::from_str(json)?)?),
        None => Ok(defaults),
    }
}

/// One stored object: its grasps, prepared mesh and the scene synthesis saw.
struct Stored {
    grasps: ObjectGrasps,
    prepared: PreparedObject,
}

fn load(file: &Path) -> Result<Stored> {
    let grasps = ObjectGrasps::read(file)?;
    let entry = bundled_set().get(&grasps.object_id)?.clone();
    let prepared = entry.prepare(&ObjectParams::default(), &DecompositionCache::user_default())?;
    Ok(Stored { grasps, prepared })
}

/// The scene and hand state of stored grasp `g`.
fn scene(stored: &Stored, g: &GraspRecord) -> Result<(SceneObject, HandState)> {
    let object = SceneObject::from_prepared(&stored.prepared, g.object::<f64>())?;
    let root = g.root::<f64>();
    let state = HandState {
        translation: root.translation.vector,
        rotation: root.rotation,
        joints: g.joints.iter().map(|&q| f64::from(q)).collect(),
    };
    Ok((object, state))
}

fn table(dir: &Path, variants: &[String]) -> Result<()> {
    let mut files: Vec<_> =
        std::fs::read_dir(dir)?.map(|e| e.map(|e| e.path())).collect::<std::io::Result<_>>()?;
    files.retain(|p| p.extension().is_some_and(|e| e == "safetensors"));
    files.sort();
    let stored: Vec<Stored> = files.iter().map(|f| load(f)).collect::<Result<_>>()?;
    let hand = SynthHand::shadow_hand()?;
    let grasps: usize = stored.iter().map(|s| s.grasps.grasps.len()).sum();
    let scales: BTreeSet<String> = stored.iter().map(|s| format!("{:.2}", s.grasps.scale)).collect();
    println!("{grasps} grasps of {} objects in {}", stored.len(), dir.display());
    let header: Vec<String> = scales.iter().map(|s| format!("valid / held at {s}")).collect();
    println!("| variant | {} | valid / held | grasps per core-s |", header.join(" | "));
    println!("|---|{}---|---|", "---|".repeat(scales.len()));
    let threads = rayon::current_num_threads() as f64;
    let all = std::iter::once("default={}".to_owned()).chain(variants.iter().cloned());
    for variant in all {
        let (name, json) = variant.split_once('=').ok_or("a variant is NAME=JSON")?;
        let validator = Validator::new(&hand, params(Some(json))?)?;
        let start = Instant::now();
        let verdicts: Vec<(String, bool, bool)> = stored
            .iter()
            .flat_map(|s| s.grasps.grasps.iter().map(move |g| (s, g)))
            .collect::<Vec<_>>()
            .par_iter()
            .map(|(s, g)| {
                let (object, state) = scene(s, g)?;
                let v = validator.validate(&object, &s.prepared.pieces, &state)?;
                Ok((format!("{:.2}", s.grasps.scale), v.passed, v.held))
            })
            .collect::<Result<_>>()?;
        let rate = grasps as f64 / (start.elapsed().as_secs_f64() * threads);
        let mut by_scale: BTreeMap<&str, [usize; 3]> = BTreeMap::new();
        for (scale, valid, held) in &verdicts {
            let c = by_scale.entry(scale.as_str()).or_default();
            c[0] += 1;
            c[1] += usize::from(*valid);
            c[2] += usize::from(*held);
        }
        let pct = |part: usize, whole: usize| 100.0 * part as f64 / whole.max(1) as f64;
        let cells: Vec<String> = scales
            .iter()
            .map(|s| {
                let [n, v, h] = by_scale.get(s.as_str()).copied().unwrap_or_default();
                format!("{:.0} % / {:.0} %", pct(v, n), pct(h, n))
            })
            .collect();
        let (v, h) = verdicts.iter().fold((0, 0), |(v, h), x| (v + usize::from(x.1), h + usize::from(x.2)));
        println!(
            "| {name} `{json}` | {} | {:.0} % / {:.0} % | {rate:.1} |",
            cells.join(" | "),
            pct(v, grasps),
            pct(h, grasps)
        );
    }
    Ok(())
}

fn trace(file: &Path, k: usize, direction: usize, json: Option<&str>) -> Result<()> {
    let params = params(json)?;
    let stored = load(file)?;
    let g = stored.grasps.grasps.get(k).ok_or("no such grasp")?;
    let (object, state) = scene(&stored, g)?;
    let hand = SynthHand::shadow_hand()?;
    let validator = Validator::new(&hand, params.clone())?;
    let targets = validator.squeeze_targets(&object, &state)?;
    for (joint, (t, q)) in hand.model().joints.iter().zip(targets.iter().zip(&state.joints)) {
        if (t - q).abs() > 1e-9 {
            println!("press {}: {q:.3} -> {t:.3}", joint.name);
        }
    }
    let links: Vec<&str> = hand.model().links.iter().map(|l| l.name.as_str()).collect();
    let placed = object.pose().translation.vector.cast::<f32>();
    let direction = *GRAVITY_DIRECTIONS.get(direction).ok_or("DIRECTION is 0 to 5")?;
    let mut efforts = vec![0.0; 6 + hand.model().dof()];
    let run = validator.run(
        &object,
        &stored.prepared.pieces,
        &state,
        &targets,
        direction,
        &mut |step, world, s| {
            if step >= 10 && step % 10 != 9 {
                return;
            }
            let touching: Vec<String> = world
                .links_touching_object(params.touch_distance)
                .iter()
                .map(|&l| format!("{}:{:.1}N", links[l], world.contact_force(l).norm()))
                .collect();
            let v = world.joint_violation();
            world.joint_efforts(&mut efforts);
            let largest = efforts[6..].iter().fold(0.0f32, |m, e| m.max(e.abs()));
            println!(
                "step {step:3}: moved {:.4} m, {:.3} m/s; stretch {:.4} m, {:.3} rad; past limits {:.3} rad; \
             largest effort {largest:.2}; touching {}",
                (s.object.translation.vector - placed).norm(),
                s.object_linvel.norm(),
                v.linear,
                v.angular,
                v.limit_excess,
                touching.join(" ")
            );
        },
    )?;
    println!("{run:?}");
    Ok(())
}

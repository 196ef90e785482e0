//! Measurement probes for the tabletop physics (issue 3); figures go to `BENCHMARKS.md`.
//!
//! ```text
//! cargo run --release -p unidex-common --example sim_probe -- bench [--steps 3000] [--repeats 3] [--params JSON]
//! cargo run --release -p unidex-common --example sim_probe -- compare [--steps 1000] [--params JSON]
//! ```
//!
//! `bench`: one core, the hand over the bundled `box-000-s0.08`, random finger targets and
//! random root goals changed every 20 steps as in `shared/bench/mujoco_anchor.py`; prints env
//! steps/s (1/60 s each) per repeat and a JSON line with the median.
//!
//! `compare`: for each way of modelling the hand, the bench speed, how far the fingers lag a
//! moving palm, and the top-down squeeze on the eight bundled boxes at scale 0.08 (lifted and
//! held for a second), with the joints' stretch under that load; prints a markdown table.
//! `SIM_PROBE_ONLY=<text>` keeps the rows whose name contains it; `SIM_PROBE_VERBOSE=1`
//! prints every box's lift.

use std::time::Instant;

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use unidex_common::hand::{Actuation, HandModel};
use unidex_common::objects::{DecompositionCache, DecompositionParams, Mesh, bundled_set};
use unidex_common::sim::{JointModel, RootDrive, SimParams, SimState, Tabletop, TopDownGrasp};

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let flag = |name: &str| args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).cloned();
    let steps: usize = flag("--steps").map_or(Ok(3000), |v| v.parse())?;
    let repeats: usize = flag("--repeats").map_or(Ok(3), |v| v.parse())?;
    let params: SimParams =
        flag("--params").map_or(Ok(SimParams::default()), |v| serde_json::from_str(&v))?;
    let probe = Probe::new()?;
    match args.first().map(String::as_str) {
        Some("bench") => probe.bench_command(&params, steps, repeats),
        Some("compare") => probe.compare(&params, steps),
        _ => Err("usage: sim_probe bench|compare [--steps N] [--repeats R] [--params JSON]".into()),
    }
}

/// What every probe needs: the hand, its actuation and the bundled boxes at scale 0.08.
struct Probe {
    hand: HandModel,
    actuation: Actuation,
    /// (id, convex pieces, extents along the mesh axes) of each box.
    boxes: Vec<(String, Vec<Mesh>, Vector3<f32>)>,
}

impl Probe {
    fn new() -> Result<Self> {
        let hand = HandModel::shadow_hand();
        let actuation = Actuation::new(&hand);
        let cache = DecompositionCache::new(std::env::temp_dir().join("unidex-decompositions"));
        let set = bundled_set();
        let mut boxes = Vec::new();
        for entry in set.objects.iter().filter(|e| e.category == "box" && (e.scale - 0.08).abs() < 1e-6) {
            let pieces = entry.convex_pieces(&DecompositionParams::default(), &cache)?;
            let mesh = entry.scaled_mesh()?;
            let (lo, hi) = mesh
                .vertices
                .iter()
                .fold((Vector3::repeat(f32::MAX), Vector3::repeat(f32::MIN)), |(lo, hi), p| {
                    (lo.inf(&p.coords), hi.sup(&p.coords))
                });
            boxes.push((entry.id.clone(), pieces, hi - lo));
        }
        Ok(Self { hand, actuation, boxes })
    }

    fn bench_command(&self, params: &SimParams, steps: usize, repeats: usize) -> Result<()> {
        let mut rates = Vec::new();
        for r in 0..repeats {
            let rate = self.bench(params, steps, r as u64)?;
            println!(
                "repeat {r}: {rate:.0} env steps/s ({:.0} physics steps/s)",
                rate * params.substeps as f64
            );
            rates.push(rate);
        }
        rates.sort_by(f64::total_cmp);
        let median = rates[rates.len() / 2];
        let json = serde_json::json!({
            "engine": "rapier3d 0.36",
            "substeps": params.substeps,
            "solver_iterations": params.solver_iterations,
            "env_steps_per_sec": median,
            "physics_steps_per_sec": median * params.substeps as f64,
        });
        println!("{json}");
        Ok(())
    }

    /// Env steps per second of the anchor-like workload (see the file docs).
    fn bench(&self, params: &SimParams, steps: usize, seed: u64) -> Result<f64> {
        let (_, pieces, extents) = &self.boxes[0];
        let mut world = Tabletop::new(&self.hand, pieces, params)?;
        let start = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.35),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f32::consts::PI),
        );
        let object = Isometry3::translation(0.0, 0.0, extents.z / 2.0 + 0.001);
        world.place(&object, &start, &vec![0.0; self.hand.dof()])?;
        world.settle(600)?;
        let rng = &mut ChaCha8Rng::seed_from_u64(seed);
        let ranges: Vec<(f32, f32)> = self
            .actuation
            .finger_joints()
            .iter()
            .map(|&j| (self.hand.joints[j].lower as f32, self.hand.joints[j].upper as f32))
            .collect();
        let mut fingers = vec![0.0; ranges.len()];
        let mut goal = start;
        let mut state = SimState::default();
        let t0 = Instant::now();
        for k in 0..steps {
            if k % 20 == 0 {
                for (f, &(lo, hi)) in fingers.iter_mut().zip(&ranges) {
                    *f = rng.random_range(lo..=hi);
                }
                let shift = Vector3::from_fn(|_, _| rng.random_range(-0.2..=0.1));
                let turn = Vector3::from_fn(|_, _| rng.random_range(-0.3..=0.3));
                goal = Isometry3::from_parts(
                    Translation3::from(start.translation.vector + shift),
                    UnitQuaternion::from_scaled_axis(turn) * start.rotation,
                );
            }
            let root = toward(&goal, world.root_target(), params);
            world.step(&root, &fingers)?;
            world.state(&mut state);
        }
        Ok(steps as f64 / t0.elapsed().as_secs_f64())
    }

    /// Largest finger joint excursion (rad) while a hand with all targets at zero is carried up
    /// at 0.3 m/s and stopped, far from anything: how far the links lag the palm.
    fn lag(&self, params: &SimParams) -> Result<f32> {
        let (_, pieces, _) = &self.boxes[0];
        let mut world = Tabletop::new(&self.hand, pieces, params)?;
        let squeeze = TopDownGrasp::default();
        let root = squeeze.root_pose(&Point3::new(0.0, 0.0, 0.3), 0.3);
        world.place(&Isometry3::translation(1.0, 0.0, 0.1), &root, &vec![0.0; self.hand.dof()])?;
        let fingers = vec![0.0; self.actuation.finger_count()];
        let mut state = SimState::default();
        let mut worst = 0.0f32;
        for k in 0..60 {
            let up = if (10..40).contains(&k) { 0.5 } else { 0.0 };
            world.step(&[0.0, 0.0, up, 0.0, 0.0, 0.0], &fingers)?;
            world.state(&mut state);
            worst = state.joints.iter().fold(worst, |w, q| w.max(q.abs()));
        }
        Ok(worst)
    }

    /// The top-down squeeze on every box lying on its largest face, middle extent along the
    /// fingers: (boxes lifted ≥ 5 cm after a 1 s hold, worst joint stretch during the holds
    /// in mm and degrees).
    fn grasps(&self, params: &SimParams) -> Result<(usize, f32, f32)> {
        let squeeze = TopDownGrasp::default();
        let closed = squeeze.closed_fingers(&self.actuation)?;
        let (mut held, mut linear, mut angular) = (0, 0.0f32, 0.0f32);
        for (id, pieces, extents) in &self.boxes {
            let rest = lying(extents);
            let mut world = Tabletop::new(&self.hand, pieces, params)?;
            let far = Isometry3::translation(0.0, 0.0, 1.0);
            world.place(&rest, &far, &vec![0.0; self.hand.dof()])?;
            world.settle(600)?;
            let mut state = SimState::default();
            world.state(&mut state);
            let start = state.object;
            let half_height = (rest.rotation.inverse() * Vector3::z()).abs().dot(extents) / 2.0;
            let root =
                squeeze.root_pose(&Point3::from(start.translation.vector), start.translation.z + half_height);
            world.place(&start, &root, &vec![0.0; self.hand.dof()])?;
            // Close for 50 steps, lift for 40 at 4 mm a step, then hold for a second.
            for k in 0..150 {
                let up = if (50..90).contains(&k) { 0.4 } else { 0.0 };
                world.step(&[0.0, 0.0, up, 0.0, 0.0, 0.0], &closed)?;
                if k >= 90 {
                    let v = world.joint_violation();
                    linear = linear.max(v.linear);
                    angular = angular.max(v.angular);
                }
            }
            world.state(&mut state);
            let lift = state.object.translation.z - start.translation.z;
            if std::env::var_os("SIM_PROBE_VERBOSE").is_some() {
                println!("  {id}: lifted {lift:.3} m, root z {:.3}", state.root.translation.z);
            }
            held += usize::from(lift > 0.05);
        }
        Ok((held, linear * 1000.0, angular.to_degrees()))
    }

    fn compare(&self, base: &SimParams, steps: usize) -> Result<()> {
        // The hand-model table of `BENCHMARKS.md` was measured at 2 rapier steps per control
        // step, before the default integration moved to 1 × 6 ("Integration").
        let with = |joint_model, root_drive, solver_iterations| SimParams {
            joint_model,
            root_drive,
            solver_iterations,
            substeps: 2,
            ..base.clone()
        };
        let (impulse, fingers, one) =
            (JointModel::Impulse, JointModel::FingerMultibodies, JointModel::Multibody);
        let (weld, motors) = (RootDrive::Weld, RootDrive::Motors);
        let variants: Vec<(&str, SimParams)> = vec![
            ("impulse, weld root, 1 it", with(impulse, weld, 1)),
            ("impulse, weld root, 2 it", with(impulse, weld, 2)),
            ("impulse, weld root, 3 it", with(impulse, weld, 3)),
            ("impulse, weld root, 4 it", with(impulse, weld, 4)),
            ("impulse, weld root, 8 it", with(impulse, weld, 8)),
            (
                "impulse, weld root, 4 it, no armature",
                SimParams { finger_armature: 0.0, ..with(impulse, weld, 4) },
            ),
            ("impulse, motors root, 2 it", with(impulse, motors, 2)),
            ("impulse, motors root, 4 it", with(impulse, motors, 4)),
            ("finger multibodies, weld root, 2 it", with(fingers, weld, 2)),
            ("finger multibodies, weld root, 4 it", with(fingers, weld, 4)),
            ("one multibody, weld root, 2 it", with(one, weld, 2)),
            ("one multibody, weld root, 4 it", with(one, weld, 4)),
        ];
        println!(
            "| hand model | env steps/s | physics steps/s | lag (rad) | boxes held | stretch (mm / deg) |"
        );
        println!("|---|---|---|---|---|---|");
        let only = std::env::var("SIM_PROBE_ONLY").unwrap_or_default();
        for (name, params) in variants.into_iter().filter(|(n, _)| n.contains(only.as_str())) {
            let rate = self.bench(&params, steps, 0)?;
            let lag = self.lag(&params)?;
            let (held, linear, angular) = self.grasps(&params)?;
            println!(
                "| {name} | {rate:.0} | {:.0} | {lag:.3} | {held}/{} | {linear:.2} / {angular:.2} |",
                rate * params.substeps as f64,
                self.boxes.len()
            );
        }
        Ok(())
    }
}

/// Root commands that move the root target toward `goal` as fast as the scales allow.
fn toward(goal: &Isometry3<f32>, target: &Isometry3<f32>, params: &SimParams) -> [f32; 6] {
    let shift = (goal.translation.vector - target.translation.vector) / params.root_translation_step;
    let turn = (goal.rotation * target.rotation.inverse()).scaled_axis() / params.root_rotation_step;
    let mut out = [0.0; 6];
    for i in 0..3 {
        out[i] = shift[i].clamp(-1.0, 1.0);
        out[i + 3] = turn[i].clamp(-1.0, 1.0);
    }
    out
}

/// A box's resting pose on its largest face: smallest extent up, middle along world x (the
/// squeeze's finger direction), largest along world y.
fn lying(extents: &Vector3<f32>) -> Isometry3<f32> {
    let mut axes = [0usize, 1, 2];
    axes.sort_by(|&a, &b| extents[a].total_cmp(&extents[b]));
    let [up, along, across] = axes;
    let mut m = Matrix3::zeros();
    m[(0, along)] = 1.0;
    m[(1, across)] = 1.0;
    m[(2, up)] = 1.0;
    if m.determinant() < 0.0 {
        m[(1, across)] = -1.0;
    }
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
    Isometry3::from_parts(Translation3::new(0.0, 0.0, extents[up] / 2.0 + 0.001), rotation)
}

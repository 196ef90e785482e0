//! Speed of the grasp-synthesis optimiser: grasp-steps per second on a bundled box, on one
//! thread and on all of them. Run with `cargo test -p unidex-proposer --bench anneal`
//! (dev profile: this crate at opt-level 1, dependencies at 3) or
//! `cargo bench -p unidex-proposer` (release).

use std::time::Instant;

use nalgebra::{Isometry3, Translation3};
use unidex_common::objects::{Category, SamplingParams, canonicalize, sample_surface};
use unidex_proposer::ProposerError;
use unidex_proposer::synth::{
    AnnealParams, Annealer, Energy, EnergyWeights, InitParams, Initializer, SceneObject, SynthHand,
};

const GRASPS: u64 = 8;
const STEPS: usize = 300;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mesh = canonicalize(&Category::Box.generate(0, 0)?)?.scaled(0.08);
    let cloud = sample_surface(&mesh, &SamplingParams::default(), 0)?;
    let lift = -mesh.vertices.iter().map(|p| p.z).fold(f32::INFINITY, f32::min);
    let pose: Isometry3<f64> = Translation3::new(0.0, 0.0, f64::from(lift)).into();
    let object = SceneObject::new(&mesh, &cloud, pose)?;
    let hand = SynthHand::shadow_hand()?;
    let energy = Energy::new(&hand, &object, EnergyWeights::default());
    let init = Initializer::new(&hand, InitParams::default())?;
    let annealer = Annealer::new(AnnealParams::default());
    let threads = std::thread::available_parallelism().map_or(1, usize::from);
    for t in [1, threads] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build()?;
        let (rate, start, mean) = pool.install(|| -> Result<_, ProposerError> {
            let mut grasps = annealer.start(&energy, &init, 0, 0..GRASPS)?;
            let start = grasps.iter().map(|g| g.energy).sum::<f64>() / GRASPS as f64;
            let clock = Instant::now();
            annealer.run(&energy, &mut grasps, STEPS)?;
            let rate = (GRASPS as usize * STEPS) as f64 / clock.elapsed().as_secs_f64();
            Ok((rate, start, grasps.iter().map(|g| g.energy).sum::<f64>() / GRASPS as f64))
        })?;
        println!(
            "{{\"bench\":\"anneal\",\"threads\":{t},\"grasps\":{GRASPS},\"steps\":{STEPS},\"cloud_points\":{},\"grasp_steps_per_s\":{rate:.0},\"mean_energy_start\":{start:.3},\"mean_energy_end\":{mean:.3}}}",
            cloud.points.len()
        );
    }
    Ok(())
}

//! Measurement probe for the learning figures (issue 4): how much exploration noise the scripted
//! grasp survives, by actuator group; figures go to `BENCHMARKS.md`.
//!
//! ```text
//! cargo run --release -p unidex-actor --example grip_probe -- PARAMS.json SIGMA \
//!     [all|root|translation|rotation|fingers] [APPROACH_STEPS] [CLOSE_STEPS]
//! ```
//!
//! Runs 32 episodes of [`ScriptedGrasp`] on the bundled `box-000-s0.10` with the environment
//! parameters in `PARAMS.json`, adding Gaussian noise of standard deviation `SIGMA` to the
//! chosen actions before the environment clips them. `APPROACH_STEPS 0` with `start_at_goal: 1`
//! in the file holds and lifts the grasp the episode starts in. Prints one JSON line, with the
//! furthest any joint was pushed past its limit (`worst_joint_limit_excess`, rad).

use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use unidex_actor::env::{EnvParams, HandSetup, ObjectPool, ScriptedGrasp, VecEnv};
use unidex_common::objects::{DecompositionCache, ObjectParams, bundled_set};
use unidex_common::policy::layout::normal;

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

const EPISODES: usize = 32;
const ENVS: usize = 16;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage =
        "usage: grip_probe PARAMS.json SIGMA [all|root|translation|rotation|fingers] [APPROACH] [CLOSE]";
    let (Some(path), Some(sigma)) = (args.first(), args.get(1)) else { return Err(usage.into()) };
    let params: EnvParams = serde_json::from_str(&std::fs::read_to_string(path)?)?;
    let sigma: f32 = sigma.parse()?;
    let group = args.get(2).map_or("all", String::as_str);
    let noisy: fn(usize) -> bool = match group {
        "all" => |_| true,
        "root" => |k| k < 6,
        "translation" => |k| k < 3,
        "rotation" => |k| (3..6).contains(&k),
        "fingers" => |k| k >= 6,
        _ => return Err(usage.into()),
    };
    let set = bundled_set();
    let entries: Vec<_> =
        ObjectPool::select(&set, None, &["box".into()], &[0.10]).into_iter().take(1).collect();
    let cache = DecompositionCache::user_default();
    let pool = Arc::new(ObjectPool::prepare(&entries, &ObjectParams::default(), &cache, &|| {})?);
    let hand = Arc::new(HandSetup::shadow_hand(&params.obs)?);
    let mut env = VecEnv::new(ENVS, Arc::clone(&hand), pool, params.clone())?;
    let mut script = ScriptedGrasp::new(&hand, &params, ENVS);
    if let Some(steps) = args.get(3) {
        script.approach_steps = steps.parse()?;
    }
    if let Some(steps) = args.get(4) {
        script.close_steps = steps.parse()?;
    }
    let (a_len, o_len) = (hand.action_len(), hand.layout.len());
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut actions = vec![0.0; ENVS * a_len];
    let mut done = Vec::new();
    // How far any joint was ever pushed past its limit (rad): rapier's joints giving way.
    let mut worst_limit_excess = 0.0f32;
    while done.len() < EPISODES {
        for i in 0..ENVS {
            let row = &mut actions[i * a_len..(i + 1) * a_len];
            let obs = &env.observations()[i * o_len..(i + 1) * o_len];
            script.act(i, env.env(i).episode_step(), obs, &hand, row);
            for (_, a) in row.iter_mut().enumerate().filter(|(k, _)| noisy(*k)) {
                *a += sigma * normal(&mut rng) as f32;
            }
        }
        env.step(&actions)?;
        for i in 0..ENVS {
            let joints = &env.env(i).state().joints;
            for (q, j) in joints.iter().zip(&hand.model.joints) {
                let past = (j.lower as f32 - q).max(q - j.upper as f32);
                worst_limit_excess = worst_limit_excess.max(past);
            }
        }
        done.extend(env.drain_episodes());
    }
    done.truncate(EPISODES);
    let n = done.len() as f32;
    let success = done.iter().filter(|e| e.success).count() as f32 / n;
    let distance = done.iter().map(|e| e.final_distance).sum::<f32>() / n;
    println!(
        "{}",
        serde_json::json!({
            "params": path, "sigma": sigma, "noise_on": group, "episodes": done.len(),
            "success_rate": success, "mean_final_distance": distance,
            "worst_joint_limit_excess": worst_limit_excess,
        })
    );
    Ok(())
}

//! [`resimulate`]: each recorded episode re-run from its origin with its recorded actions, every
//! state compared with the recorded one bit for bit.
//!
//! Both sides are compared as written — the recorded JSON against the re-simulated state
//! serialised the same way — so equality means identical f32 bits (shortest round-trip forms
//! differ whenever the numbers do, −0 included).

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use serde::Serialize;
use serde_json::Value;
use unidex_common::env::Goal;
use unidex_common::objects::{DecompositionCache, Manifest, ObjectParams, bundled_set};
use unidex_common::record::{EnvSetup, EpisodeStart, RecordError, Recording, StepRecord, Topic};
use unidex_common::sim::PHYSICS_VERSION;

use crate::env::{EnvError, EnvParams, EpisodeOrigin, GraspEnv, HandSetup, ObjectPool};

/// What re-simulation found.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Resimulation {
    /// Episodes re-run.
    pub episodes: usize,
    /// Steps re-run.
    pub steps: usize,
    /// Every state, reward and term matched bit for bit.
    pub bit_exact: bool,
    /// Episodes with at least one difference.
    pub mismatched_episodes: usize,
    /// The first difference, in recording order.
    pub first_mismatch: Option<Mismatch>,
}

/// A recorded value the re-simulation did not reproduce.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Mismatch {
    /// The environment.
    pub env: u32,
    /// Its episode.
    pub episode: u64,
    /// The step (0: the state after the reset).
    pub step: u32,
    /// Which value, e.g. `state.joints[5]`.
    pub field: String,
    /// As recorded.
    pub recorded: String,
    /// As re-simulated.
    pub resimulated: String,
}

/// Why a recording could not be re-simulated.
#[derive(Debug, thiserror::Error)]
pub enum ResimError {
    /// The file.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// The environment.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The recording does not say how to rebuild its environments.
    #[error("{path}: {reason}")]
    Setup {
        /// The file.
        path: String,
        /// What is missing or wrong.
        reason: String,
    },
}

/// The setup to record for environments of `params` over `pool`, drawn from `manifest`
/// (`None`: the bundled set).
#[must_use]
pub fn env_setup(params: &EnvParams, manifest: Option<&Path>, pool: &ObjectPool) -> EnvSetup {
    EnvSetup {
        params: serde_json::to_value(params).expect("parameters serialise"),
        hand: "shadow_hand".into(),
        manifest: manifest.map(|p| p.display().to_string()),
        objects: (0..pool.len()).map(|i| pool.id(i).to_owned()).collect(),
        control_dt: params.sim.control_dt(),
        physics_version: Some(PHYSICS_VERSION),
    }
}

/// Re-runs the recorded episodes (only the `only`-th, counting episode starts in file order,
/// if given) and compares them with the recording.
pub fn resimulate(rec: &Recording, only: Option<usize>) -> Result<Resimulation, ResimError> {
    let setup_err = |reason: String| ResimError::Setup { path: rec.path().display().to_string(), reason };
    let setup = rec.info().env.clone().ok_or_else(|| setup_err("it holds no environment episodes".into()))?;
    let params: EnvParams = serde_json::from_value(setup.params.clone())
        .map_err(|e| setup_err(format!("its environment parameters do not parse: {e}")))?;
    params.validate()?;
    if setup.physics_version != Some(PHYSICS_VERSION) {
        let recorded =
            setup.physics_version.map_or("none (it predates physics versions)".into(), |v| v.to_string());
        return Err(setup_err(format!(
            "it was simulated by physics version {recorded}; this build simulates version {PHYSICS_VERSION}, \
             so its episodes cannot be re-run bit for bit"
        )));
    }
    if setup.hand != "shadow_hand" {
        return Err(setup_err(format!("hand {:?}: only the bundled shadow_hand can be rebuilt", setup.hand)));
    }
    let hand = Arc::new(HandSetup::shadow_hand(&params.obs)?);
    let pool = Arc::new(recorded_pool(&setup, rec.path())?);
    let params = Arc::new(params);

    let starts: Vec<EpisodeStart> = rec.decode_all(Topic::EpisodeStart)?;
    let mut steps: HashMap<(u32, u64), Vec<Value>> = HashMap::new();
    for m in rec.messages()? {
        let m = m?;
        if m.topic == Topic::Step.name() {
            let v: Value = rec.decode(&m)?;
            let key = (v["env"].as_u64().unwrap_or(0) as u32, v["episode"].as_u64().unwrap_or(0));
            steps.entry(key).or_default().push(v);
        }
    }
    let mut out = Resimulation::default();
    for (k, start) in starts.iter().enumerate() {
        if only.is_some_and(|o| o != k) {
            continue;
        }
        out.episodes += 1;
        let recorded = steps.remove(&(start.env, start.episode)).unwrap_or_default();
        if let Some(m) = replay_episode(start, &recorded, &hand, &pool, &params, &mut out.steps)? {
            out.mismatched_episodes += 1;
            out.first_mismatch.get_or_insert(m);
        }
    }
    if only.is_some_and(|o| o >= starts.len()) {
        return Err(setup_err(format!("no episode {}: it records {}", only.unwrap_or(0), starts.len())));
    }
    out.bit_exact = out.mismatched_episodes == 0;
    Ok(out)
}

/// The recording's object pool, rebuilt from its manifest in its order.
fn recorded_pool(setup: &EnvSetup, path: &Path) -> Result<ObjectPool, ResimError> {
    let manifest = match &setup.manifest {
        Some(m) => Manifest::load(m).map_err(EnvError::from)?,
        None => bundled_set(),
    };
    let entries = setup
        .objects
        .iter()
        .map(|id| {
            manifest.objects.iter().find(|e| &e.id == id).ok_or_else(|| ResimError::Setup {
                path: path.display().to_string(),
                reason: format!(
                    "object {id} is not in {}",
                    setup.manifest.as_deref().unwrap_or("the bundled set")
                ),
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    // Only the objects the recorded episodes drew are prepared.
    Ok(ObjectPool::lazy(&entries, &ObjectParams::default(), &DecompositionCache::user_default())?)
}

/// Re-runs one episode; the first difference, if any.
fn replay_episode(
    start: &EpisodeStart,
    recorded: &[Value],
    hand: &Arc<HandSetup>,
    pool: &Arc<ObjectPool>,
    params: &Arc<EnvParams>,
    steps: &mut usize,
) -> Result<Option<Mismatch>, ResimError> {
    let mismatch = |step: u32, (field, recorded, resimulated): (String, String, String)| Mismatch {
        env: start.env,
        episode: start.episode,
        step,
        field,
        recorded,
        resimulated,
    };
    let mut env = GraspEnv::new(Arc::clone(hand), Arc::clone(pool), Arc::clone(params), start.stream);
    let rng_word_pos = start.rng_word_pos.parse().unwrap_or_default();
    env.rewind_to(&EpisodeOrigin {
        stream: start.stream,
        rng_word_pos,
        episode: start.episode,
        object_index: start.object_index as usize,
        start_limit: start.start_limit,
    });
    env.set_goal(
        start.goal.as_ref().map(|(p, joints)| Goal { root_in_object: p.into(), joints: joints.clone() }),
    );
    env.reset()?;
    if let Some(d) = difference(&as_written(&start.state), &as_written(env.state()), "state") {
        return Ok(Some(mismatch(0, d)));
    }
    for want in recorded {
        let action: Vec<f32> = serde_json::from_value(want["action"].clone()).unwrap_or_default();
        let step = want["step"].as_u64().unwrap_or(0) as u32;
        let out = env.step(&action)?;
        *steps += 1;
        let got = StepRecord {
            env: start.env,
            episode: start.episode,
            step: env.episode_step(),
            action,
            reward: out.reward,
            terms: out.terms,
            state: env.state().clone(),
        };
        if let Some(d) = difference(want, &as_written(&got), "") {
            return Ok(Some(mismatch(step, d)));
        }
    }
    Ok(None)
}

/// `value` as a recording holds it: serialised, then parsed.
fn as_written<T: Serialize>(value: &T) -> Value {
    serde_json::from_slice(&serde_json::to_vec(value).expect("records serialise")).expect("JSON reads back")
}

/// The first path at which `a` and `b` differ: (path, a's value, b's value). Numbers are
/// compared by their bits.
fn difference(a: &Value, b: &Value, path: &str) -> Option<(String, String, String)> {
    let here = || Some((path.trim_start_matches('.').to_owned(), a.to_string(), b.to_string()));
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            if x.len() != y.len() {
                return here();
            }
            x.iter().find_map(|(k, v)| match y.get(k) {
                Some(w) => difference(v, w, &format!("{path}.{k}")),
                None => Some((
                    format!("{path}.{k}").trim_start_matches('.').to_owned(),
                    v.to_string(),
                    "missing".into(),
                )),
            })
        }
        (Value::Array(x), Value::Array(y)) => {
            if x.len() != y.len() {
                return here();
            }
            x.iter().zip(y).enumerate().find_map(|(i, (v, w))| difference(v, w, &format!("{path}[{i}]")))
        }
        (Value::Number(x), Value::Number(y)) => {
            let bits = |n: &serde_json::Number| n.as_f64().map(f64::to_bits);
            if bits(x) != bits(y) { here() } else { None }
        }
        _ if a != b => here(),
        _ => None,
    }
}

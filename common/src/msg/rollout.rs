//! [`RolloutChunk`]: what an actor publishes every `steps` control steps.

use super::MsgError;
use super::envelope::{Array, Envelope};
use crate::env::{EpisodeStats, RewardTerms};

const SCHEMA: &str = "unidex.rollout";

/// T control steps of N environments from one actor, acting with one policy version.
///
/// Each observation is the environment's vector (`unidex_common::env::ObsLayout`) and its
/// object's cloud, which is constant per object (object frame): each distinct cloud is sent
/// once (`clouds`) and every observation names its own (`cloud_index`).
///
/// Arrays, row-major (t, env, …): `obs` T×N×D, `actions` T×N×A, `log_probs`, `values`,
/// `rewards`, `truncated`, `bootstrap`, `cloud_index` T×N, `reward_terms` T×N×R
/// (in [`RewardTerms::NAMES`] order), `clouds` K×P×3, `env_ids` N.
#[derive(Clone, Debug, PartialEq)]
pub struct RolloutChunk {
    /// The actor's id (also the last chunk of its key).
    pub actor: String,
    /// A number the actor draws at random when it starts: `(actor, incarnation)` names one
    /// actor process, so a restarted actor with the same id starts a new chunk sequence.
    pub incarnation: u64,
    /// The chunk's place in its incarnation's sequence, from 0: the learner drops a chunk it
    /// has seen (`duplicate_chunks`) and counts the ones a gap says were lost (`lost_chunks`).
    pub seq: u64,
    /// The weights version that chose every action of the chunk.
    pub policy_version: u64,
    /// T.
    pub steps: usize,
    /// N.
    pub envs: usize,
    /// D: the observation vector's length.
    pub obs_dim: usize,
    /// A: the action's length.
    pub action_dim: usize,
    /// P: points per cloud (0: the observation has no cloud).
    pub cloud_points: usize,
    /// The actor's ids of its N environments.
    pub env_ids: Vec<u32>,
    /// Observations, T×N×D, before each action.
    pub obs: Vec<f32>,
    /// Distinct object clouds, K×P×3 (object frame, metres).
    pub clouds: Vec<f32>,
    /// Which cloud each observation saw, T×N (index into `clouds`).
    pub cloud_index: Vec<u32>,
    /// Actions taken (pre-clip policy samples), T×N×A.
    pub actions: Vec<f32>,
    /// Log-probability of each action under the acting policy, T×N.
    pub log_probs: Vec<f32>,
    /// Critic value of each observation, T×N.
    pub values: Vec<f32>,
    /// Rewards, T×N.
    pub rewards: Vec<f32>,
    /// Reward terms, T×N×R (R = [`RewardTerms::NAMES`]' length).
    pub reward_terms: Vec<f32>,
    /// 1 where the episode ended after the step, T×N. The task has no terminal state: every
    /// episode ends by truncation (its time limit, or a physics failure).
    pub truncated: Vec<u8>,
    /// Critic value of the true next observation (the final one where the episode ended),
    /// T×N: what a truncated step bootstraps from.
    pub bootstrap: Vec<f32>,
    /// The episodes that ended inside the chunk.
    pub episodes: Vec<EpisodeStats>,
    /// Episodes of the actor's evaluation environments that ended inside the chunk: played
    /// with the policy's mean action, not part of the samples above. Added within schema
    /// version 1: a chunk without them decodes with none.
    pub eval_episodes: Vec<EpisodeStats>,
}

impl RolloutChunk {
    /// The safetensors bytes of the chunk.
    pub fn encode(&self) -> Result<Vec<u8>, MsgError> {
        let (t, n) = (self.steps, self.envs);
        let f32s = |shape: Vec<usize>, data: &[f32]| Array::F32 { shape, data: data.to_vec() };
        let u8s = |data: &[u8]| Array::U8 { shape: vec![t, n], data: data.to_vec() };
        let k = self.clouds.len() / (3 * self.cloud_points.max(1));
        let json = |name: &str, episodes: &[EpisodeStats]| {
            serde_json::to_string(episodes)
                .map_err(|e| MsgError::Field { schema: SCHEMA, field: format!("{name} ({e})") })
        };
        let (episodes, eval_episodes) =
            (json("episodes", &self.episodes)?, json("eval_episodes", &self.eval_episodes)?);
        Envelope::new(SCHEMA)
            .field("actor", &self.actor)
            .field("incarnation", self.incarnation)
            .field("seq", self.seq)
            .field("policy_version", self.policy_version)
            .field("steps", t)
            .field("envs", n)
            .field("obs_dim", self.obs_dim)
            .field("action_dim", self.action_dim)
            .field("cloud_points", self.cloud_points)
            .field("reward_terms", RewardTerms::NAMES.join(","))
            .field("episodes", episodes)
            .field("eval_episodes", eval_episodes)
            .array("env_ids", Array::U32 { shape: vec![n], data: self.env_ids.clone() })
            .array("obs", f32s(vec![t, n, self.obs_dim], &self.obs))
            .array("clouds", f32s(vec![k, self.cloud_points, 3], &self.clouds))
            .array("cloud_index", Array::U32 { shape: vec![t, n], data: self.cloud_index.clone() })
            .array("actions", f32s(vec![t, n, self.action_dim], &self.actions))
            .array("log_probs", f32s(vec![t, n], &self.log_probs))
            .array("values", f32s(vec![t, n], &self.values))
            .array("rewards", f32s(vec![t, n], &self.rewards))
            .array("reward_terms", f32s(vec![t, n, RewardTerms::NAMES.len()], &self.reward_terms))
            .array("truncated", u8s(&self.truncated))
            .array("bootstrap", f32s(vec![t, n], &self.bootstrap))
            .encode()
    }

    /// Reads a chunk, refusing other schemas and versions, inconsistent shapes, non-finite
    /// numbers (naming the tensor), flags other than 0/1 and cloud indices out of range.
    pub fn decode(bytes: &[u8]) -> Result<Self, MsgError> {
        let m = Envelope::open(bytes, SCHEMA)?;
        let (t, n): (usize, usize) = (m.field("steps")?, m.field("envs")?);
        let (d, a, p): (usize, usize, usize) =
            (m.field("obs_dim")?, m.field("action_dim")?, m.field("cloud_points")?);
        let k = m.shape("clouds")?.first().copied().unwrap_or(0);
        let flags = |name: &str| -> Result<Vec<u8>, MsgError> {
            let v = m.u8s(name, &[t, n])?;
            match v.iter().position(|&f| f > 1) {
                Some(i) => Err(MsgError::Shape {
                    schema: SCHEMA,
                    tensor: name.to_owned(),
                    expected: "flags 0 or 1".into(),
                    found: format!("{} at index {i}", v[i]),
                }),
                None => Ok(v),
            }
        };
        let chunk = Self {
            actor: m.field("actor")?,
            incarnation: m.field("incarnation")?,
            seq: m.field("seq")?,
            policy_version: m.field("policy_version")?,
            steps: t,
            envs: n,
            obs_dim: d,
            action_dim: a,
            cloud_points: p,
            env_ids: m.u32s("env_ids", &[n])?,
            obs: m.f32s("obs", &[t, n, d])?,
            clouds: m.f32s("clouds", &[k, p, 3])?,
            cloud_index: m.u32s("cloud_index", &[t, n])?,
            actions: m.f32s("actions", &[t, n, a])?,
            log_probs: m.f32s("log_probs", &[t, n])?,
            values: m.f32s("values", &[t, n])?,
            rewards: m.f32s("rewards", &[t, n])?,
            reward_terms: m.f32s("reward_terms", &[t, n, RewardTerms::NAMES.len()])?,
            truncated: flags("truncated")?,
            bootstrap: m.f32s("bootstrap", &[t, n])?,
            episodes: m.json("episodes")?,
            eval_episodes: m.json_or_default("eval_episodes")?,
        };
        if p > 0
            && let Some(i) = chunk.cloud_index.iter().position(|&c| c as usize >= k)
        {
            return Err(MsgError::Shape {
                schema: SCHEMA,
                tensor: "cloud_index".into(),
                expected: format!("indices below {k}"),
                found: format!("{} at index {i}", chunk.cloud_index[i]),
            });
        }
        Ok(chunk)
    }

    /// The number of samples (T × N).
    pub fn samples(&self) -> usize {
        self.steps * self.envs
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A small consistent chunk.
    pub(crate) fn chunk() -> RolloutChunk {
        let (t, n, d, a, p) = (3, 2, 4, 2, 5);
        let seq = |len: usize| (0..len).map(|i| i as f32 * 0.5 - 1.0).collect::<Vec<_>>();
        RolloutChunk {
            actor: "a0".into(),
            incarnation: 0x5eed,
            seq: 3,
            policy_version: 7,
            steps: t,
            envs: n,
            obs_dim: d,
            action_dim: a,
            cloud_points: p,
            env_ids: vec![0, 1],
            obs: seq(t * n * d),
            clouds: seq(2 * p * 3),
            cloud_index: vec![0, 1, 0, 1, 1, 1],
            actions: seq(t * n * a),
            log_probs: seq(t * n),
            values: seq(t * n),
            rewards: seq(t * n),
            reward_terms: seq(t * n * RewardTerms::NAMES.len()),
            truncated: vec![0, 0, 1, 0, 0, 0],
            bootstrap: seq(t * n),
            episodes: vec![EpisodeStats {
                episode_return: 12.5,
                terms: RewardTerms { goal: 1.0, reach: 2.0, lift: 3.0, moving: 4.0 },
                length: 200,
                success: true,
                final_distance: 0.01,
                start_clearance: 0.1,
                ..EpisodeStats::default()
            }],
            eval_episodes: vec![EpisodeStats {
                episode_return: -3.0,
                terms: RewardTerms { goal: 0.5, reach: 0.0, lift: 0.0, moving: -1.0 },
                length: 200,
                success: false,
                final_distance: 0.3,
                sim_failure: true,
                ..EpisodeStats::default()
            }],
        }
    }

    #[test]
    fn round_trips_exactly() {
        let c = chunk();
        assert_eq!(RolloutChunk::decode(&c.encode().unwrap()).unwrap(), c);
    }

    #[test]
    fn nan_and_bad_flags_and_indices_are_refused_by_name() {
        let mut c = chunk();
        c.rewards[4] = f32::NAN;
        let e = RolloutChunk::decode(&c.encode().unwrap()).unwrap_err();
        assert!(e.to_string().contains("\"rewards\""), "{e}");
        let mut c = chunk();
        c.truncated[1] = 2;
        assert!(RolloutChunk::decode(&c.encode().unwrap()).unwrap_err().to_string().contains("truncated"));
        let mut c = chunk();
        c.cloud_index[0] = 9;
        assert!(RolloutChunk::decode(&c.encode().unwrap()).unwrap_err().to_string().contains("cloud_index"));
    }
}

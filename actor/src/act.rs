//! A policy acting on a [`VecEnv`]: each observation row split into the state the networks
//! read and the object's cloud, whose PointNet features are computed once per object and
//! weights version.

use std::collections::HashMap;

use rand::Rng;
use unidex_common::policy::{Act, ActorCritic, Observations, PolicyError};

use crate::env::VecEnv;

/// PointNet features per object for the weights in use (an object's cloud is constant, in its
/// own frame). Clear it when the weights change.
#[derive(Default)]
pub struct FeatureCache {
    by_object: HashMap<String, Vec<f32>>,
}

impl FeatureCache {
    /// Forgets every feature (new weights).
    pub fn clear(&mut self) {
        self.by_object.clear();
    }

    fn get(&mut self, policy: &ActorCritic, object: &str, cloud: &[f32]) -> Result<&[f32], PolicyError> {
        if !self.by_object.contains_key(object) {
            let f = policy.object_features(cloud)?;
            self.by_object.insert(object.to_owned(), f);
        }
        Ok(&self.by_object[object])
    }
}

/// The distinct objects some observations have seen: their clouds and features, by index.
#[derive(Default)]
pub struct ObjectTable {
    index: HashMap<String, u32>,
    /// The clouds, `[objects, points, 3]`.
    pub clouds: Vec<f32>,
    /// Their features, `[objects, feature]`.
    pub features: Vec<f32>,
}

impl ObjectTable {
    fn index_of(
        &mut self,
        object: &str,
        cloud: &[f32],
        policy: &ActorCritic,
        cache: &mut FeatureCache,
    ) -> Result<u32, PolicyError> {
        if let Some(&k) = self.index.get(object) {
            return Ok(k);
        }
        let k = self.index.len() as u32;
        self.clouds.extend_from_slice(cloud);
        self.features.extend_from_slice(cache.get(policy, object, cloud)?);
        self.index.insert(object.to_owned(), k);
        Ok(k)
    }

    /// `env`'s current observations split: their state parts appended to `states`, their
    /// clouds registered; returns each environment's object index.
    pub fn split(
        &mut self,
        env: &VecEnv,
        policy: &ActorCritic,
        cache: &mut FeatureCache,
        states: &mut Vec<f32>,
    ) -> Result<Vec<u32>, PolicyError> {
        let state_len = env.hand().layout.state_len();
        let rows = env.observations().chunks_exact(env.hand().layout.len());
        rows.enumerate()
            .map(|(i, row)| {
                states.extend_from_slice(&row[..state_len]);
                self.index_of(env.env(i).object_id(), &row[state_len..], policy, cache)
            })
            .collect()
    }
}

/// The policy's step for every environment of `env`: sampled actions, their log-probabilities,
/// values and the means.
pub fn act(
    policy: &ActorCritic,
    env: &VecEnv,
    cache: &mut FeatureCache,
    rng: &mut impl Rng,
) -> Result<Act, PolicyError> {
    let mut objects = ObjectTable::default();
    let mut states = Vec::with_capacity(env.len() * env.hand().layout.state_len());
    let object = objects.split(env, policy, cache, &mut states)?;
    policy.act(&Observations { states: &states, features: &objects.features, object: &object }, rng)
}

/// The deterministic policy's actions: the means within the environment's range [−1, 1].
#[must_use]
pub fn mean_actions(act: &Act) -> Vec<f32> {
    act.means.iter().map(|m| m.clamp(-1.0, 1.0)).collect()
}

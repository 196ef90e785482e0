//! A policy acting on a [`VecEnv`]: each environment's observation row and its object, whose
//! cloud's PointNet features are computed once per object and weights version.

use std::collections::HashMap;

use rand::Rng;
use unidex_common::objects::PreparedObject;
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
        object: &PreparedObject,
        points: usize,
        policy: &ActorCritic,
        cache: &mut FeatureCache,
    ) -> Result<u32, PolicyError> {
        if let Some(&k) = self.index.get(&object.id) {
            return Ok(k);
        }
        let k = self.index.len() as u32;
        let start = self.clouds.len();
        self.clouds.extend(object.cloud.points.iter().take(points).flat_map(|p| [p.x, p.y, p.z]));
        self.features.extend_from_slice(cache.get(policy, &object.id, &self.clouds[start..])?);
        self.index.insert(object.id.clone(), k);
        Ok(k)
    }

    /// `env`'s current observations appended to `states`, their objects' clouds registered;
    /// returns each environment's object index.
    pub fn gather(
        &mut self,
        env: &VecEnv,
        policy: &ActorCritic,
        cache: &mut FeatureCache,
        states: &mut Vec<f32>,
    ) -> Result<Vec<u32>, PolicyError> {
        states.extend_from_slice(env.observations());
        let points = env.hand().layout.cloud_points();
        (0..env.len()).map(|i| self.index_of(env.env(i).object(), points, policy, cache)).collect()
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
    let mut states = Vec::with_capacity(env.observations().len());
    let object = objects.gather(env, policy, cache, &mut states)?;
    policy.act(&Observations { states: &states, features: &objects.features, object: &object }, rng)
}

/// The deterministic policy's actions: the means within the environment's range [−1, 1].
#[must_use]
pub fn mean_actions(act: &Act) -> Vec<f32> {
    act.means.iter().map(|m| m.clamp(-1.0, 1.0)).collect()
}

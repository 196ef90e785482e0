//! The actor–critic: a PointNet on the object cloud, an actor MLP to action means with a learned
//! state-independent log-std, and a critic MLP to a value.
//!
//! The cloud is in the object frame and fixed per object, so its PointNet feature depends on the
//! object only: callers pass the state rows and, separately, one feature row per object
//! ([`ActorCritic::object_features`]) with each row's object index. The feature is appended to the
//! (normalised) state, and the same input feeds the actor and the critic.
//!
//! # Tensor names (safetensors, f32 unless noted)
//!
//! | name | shape |
//! |---|---|
//! | `actor.{2l}.weight`, `actor.{2l}.bias` | `[out, in]`, `[out]`, layer `l` (torch `nn.Sequential` indices: ELU modules sit between) |
//! | `critic.{2l}.weight`, `critic.{2l}.bias` | as above; the last layer has one output |
//! | `log_std` | `[actions]` |
//! | `pointnet.{2l}.weight`, `pointnet.{2l}.bias` | per-point layers `3 → … → feature`, ELU between, max-pool after the last |
//! | `obs_norm.mean`, `obs_norm.var` (f64) | `[state]` |
//! | `obs_norm.count` (f64) | `[1]` |
//!
//! Metadata: `format` = `unidex-actor-critic/1`, `state_dim`, `action_dim`, `feature_dim`,
//! `cloud_points`, `obs_clip`.

use std::collections::HashMap;

use gemm::Parallelism;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::layout::{Blob, ParamLayout, Reader, layout_blobs, normal, orthogonal, serialize};
use super::mlp::{Mlp, MlpCache};
use super::normalizer::Normalizer;
use super::{PolicyError, PpoConfig};

/// The `format` metadata of weights files.
pub const WEIGHTS_FORMAT: &str = "unidex-actor-critic/1";

/// Sizes the environment decides.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PolicyDims {
    /// State (non-cloud) observation width.
    pub state: usize,
    /// Action width (24 for the ShadowHand).
    pub action: usize,
}

/// A batch of observations: raw state rows, per-object features and each row's object.
#[derive(Clone, Copy, Debug)]
pub struct Observations<'a> {
    /// Raw (unnormalised) states, `[rows, state]`.
    pub states: &'a [f32],
    /// [`ActorCritic::object_features`] of the objects, `[objects, feature]` (empty when the
    /// PointNet is off).
    pub features: &'a [f32],
    /// Each row's object index into `features`, `[rows]`.
    pub object: &'a [u32],
}

/// What the policy does for a batch of observations.
#[derive(Clone, Debug, PartialEq)]
pub struct Act {
    /// Sampled actions, `[rows, action]`: what the rollout stores and `log_probs` refers to.
    pub actions: Vec<f32>,
    /// The same actions clipped to the environment's range.
    pub env_actions: Vec<f32>,
    /// Log-probability of each sampled action, `[rows]`.
    pub log_probs: Vec<f32>,
    /// Critic values, `[rows]`.
    pub values: Vec<f32>,
    /// Action means, `[rows, action]` (the deterministic policy).
    pub means: Vec<f32>,
}

/// The networks and their weights (one flat buffer), plus the observation statistics.
#[derive(Clone, Debug)]
pub struct ActorCritic {
    dims: PolicyDims,
    cloud_points: usize,
    clip_actions: f32,
    layout: ParamLayout,
    params: Vec<f32>,
    actor: Mlp,
    critic: Mlp,
    log_std: usize,
    pointnet: Option<Mlp>,
    normalizer: Normalizer,
}

/// ln(2π) / 2.
pub const HALF_LN_TAU: f32 = 0.918_938_5;

impl ActorCritic {
    /// Networks sized by `cfg.net` and `dims`, initialised like the reference (orthogonal, gain
    /// √2 for hidden layers, 0.01 for the action head, 1 for the value head, zero biases; log-std
    /// at ln `init_noise_std`).
    #[must_use]
    pub fn new(cfg: &PpoConfig, dims: PolicyDims, seed: u64) -> Self {
        let net = &cfg.net;
        let input = dims.state + net.feature_dim();
        let mut layout = ParamLayout::default();
        let with = |first: usize, hidden: &[usize], last: usize| {
            std::iter::once(first)
                .chain(hidden.iter().copied())
                .chain(std::iter::once(last))
                .collect::<Vec<_>>()
        };
        let actor = Mlp::register(&mut layout, "actor", &with(input, &net.actor_hidden, dims.action));
        let critic = Mlp::register(&mut layout, "critic", &with(input, &net.critic_hidden, 1));
        let log_std = layout.push("log_std".into(), vec![dims.action]);
        let pointnet = (net.cloud_points > 0).then(|| {
            let (hidden, out) = net.pointnet.split_at(net.pointnet.len() - 1);
            Mlp::register(&mut layout, "pointnet", &with(3, hidden, out[0]))
        });
        let mut params = vec![0.0; layout.len()];
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for (mlp, head_gain) in
            [(&actor, 0.01), (&critic, 1.0)].into_iter().chain(pointnet.as_ref().map(|p| (p, 2f32.sqrt())))
        {
            let block = &mut params[mlp.block()];
            let layers: Vec<_> = mlp.weights().collect();
            for (i, (range, rows, cols)) in layers.iter().cloned().enumerate() {
                let gain = if i + 1 == layers.len() { head_gain } else { 2f32.sqrt() };
                orthogonal(&mut block[range], rows, cols, gain, &mut rng);
            }
        }
        params[log_std..log_std + dims.action].fill(cfg.init_noise_std.ln());
        Self {
            dims,
            cloud_points: net.cloud_points,
            clip_actions: cfg.clip_actions,
            layout,
            params,
            actor,
            critic,
            log_std,
            pointnet,
            normalizer: Normalizer::new(dims.state, cfg.clip_observations),
        }
    }

    /// The environment-given sizes.
    #[must_use]
    pub fn dims(&self) -> PolicyDims {
        self.dims
    }

    /// Points per object cloud (0: no PointNet).
    #[must_use]
    pub fn cloud_points(&self) -> usize {
        self.cloud_points
    }

    /// Width of the PointNet feature (0: no PointNet).
    #[must_use]
    pub fn feature_dim(&self) -> usize {
        self.pointnet.as_ref().map_or(0, Mlp::fan_out)
    }

    /// The tensors, in flat-buffer order.
    #[must_use]
    pub fn layout(&self) -> &ParamLayout {
        &self.layout
    }

    /// The flat weights.
    #[must_use]
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// The observation statistics.
    #[must_use]
    pub fn normalizer(&self) -> &Normalizer {
        &self.normalizer
    }

    /// The observation statistics, for the learner to merge a batch into.
    pub fn normalizer_mut(&mut self) -> &mut Normalizer {
        &mut self.normalizer
    }

    /// The flat parameter buffer, for the learner's optimiser step.
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// The actor MLP (its layout in the flat buffer; the learner runs its backward).
    pub fn actor(&self) -> &Mlp {
        &self.actor
    }

    /// The critic MLP.
    pub fn critic(&self) -> &Mlp {
        &self.critic
    }

    /// The per-point PointNet MLP, if the policy sees an object cloud.
    pub fn pointnet(&self) -> Option<&Mlp> {
        self.pointnet.as_ref()
    }

    /// Offset of `log_std` in the flat buffer.
    pub fn log_std_offset(&self) -> usize {
        self.log_std
    }

    /// The action log-std.
    #[must_use]
    pub fn log_std(&self) -> &[f32] {
        &self.params[self.log_std..self.log_std + self.dims.action]
    }

    /// PointNet features of object clouds (`[objects, cloud_points, 3]`, object frame):
    /// `[objects, feature]`. Compute once per object and weights version.
    pub fn object_features(&self, clouds: &[f32]) -> Result<Vec<f32>, PolicyError> {
        let Some(net) = &self.pointnet else { return Ok(Vec::new()) };
        let per = self.cloud_points * 3;
        if !clouds.len().is_multiple_of(per) {
            return Err(PolicyError::shape(
                "object clouds",
                format!("[objects, {}, 3]", self.cloud_points),
                clouds.len(),
            ));
        }
        let mut cache = MlpCache::default();
        let mut out = Vec::with_capacity(clouds.len() / per * net.fan_out());
        for cloud in clouds.chunks_exact(per) {
            out.extend(self.pointnet_forward(cloud, &mut cache, Parallelism::None).0);
        }
        Ok(out)
    }

    /// One cloud through the per-point MLP and the max-pool: the feature and, per channel, the
    /// point that won (the max-pool's backward routes the gradient there).
    pub fn pointnet_forward(
        &self,
        cloud: &[f32],
        cache: &mut MlpCache,
        par: Parallelism,
    ) -> (Vec<f32>, Vec<u32>) {
        let net = self.pointnet.as_ref().expect("pointnet_forward needs a PointNet");
        net.forward(&self.params[net.block()], cloud, self.cloud_points, cache, par);
        let f = net.fan_out();
        let mut feat = vec![f32::NEG_INFINITY; f];
        let mut arg = vec![0u32; f];
        for (p, row) in cache.output().chunks_exact(f).enumerate() {
            for c in 0..f {
                if row[c] > feat[c] {
                    feat[c] = row[c];
                    arg[c] = p as u32;
                }
            }
        }
        (feat, arg)
    }

    /// Network inputs `[rows, state + feature]`: normalised state, then the row's object feature.
    pub fn inputs_into(&self, obs: &Observations<'_>, x: &mut Vec<f32>) -> Result<usize, PolicyError> {
        let (s, f) = (self.dims.state, self.feature_dim());
        let rows = obs.object.len();
        if obs.states.len() != rows * s {
            return Err(PolicyError::shape("states", format!("[{rows}, {s}]"), obs.states.len()));
        }
        if !obs.features.len().is_multiple_of(f.max(1)) || (f > 0 && obs.features.is_empty()) {
            return Err(PolicyError::shape("object features", format!("[objects, {f}]"), obs.features.len()));
        }
        let objects = obs.features.len().checked_div(f).unwrap_or(0);
        if f > 0
            && let Some(bad) = obs.object.iter().find(|&&o| o as usize >= objects)
        {
            return Err(PolicyError::shape("object index", format!("< {objects}"), bad));
        }
        let mut norm = vec![0.0; obs.states.len()];
        self.normalizer.normalize_into(obs.states, &mut norm);
        x.clear();
        x.reserve(rows * (s + f));
        for (row, &o) in norm.chunks_exact(s).zip(obs.object) {
            x.extend_from_slice(row);
            x.extend_from_slice(&obs.features[o as usize * f..(o as usize + 1) * f]);
        }
        Ok(rows)
    }

    /// Samples actions for `obs` and evaluates them (an actor's step).
    pub fn act(&self, obs: &Observations<'_>, rng: &mut impl Rng) -> Result<Act, PolicyError> {
        let mut x = Vec::new();
        let rows = self.inputs_into(obs, &mut x)?;
        let mut cache = MlpCache::default();
        self.actor.forward(&self.params[self.actor.block()], &x, rows, &mut cache, Parallelism::None);
        let means = cache.output().to_vec();
        let values = self.values_of(&x, rows);
        let log_std = self.log_std();
        let mut actions = Vec::with_capacity(means.len());
        for mu in means.chunks_exact(self.dims.action) {
            actions.extend(mu.iter().zip(log_std).map(|(m, l)| m + l.exp() * normal(rng) as f32));
        }
        let log_probs = self.gaussian_log_probs(&means, &actions);
        let env_actions = actions.iter().map(|x| x.clamp(-self.clip_actions, self.clip_actions)).collect();
        Ok(Act { actions, env_actions, log_probs, values, means })
    }

    /// Log-probabilities of `actions` (`[rows, action]`, unclipped) under the policy at `obs`.
    pub fn log_probs(&self, obs: &Observations<'_>, actions: &[f32]) -> Result<Vec<f32>, PolicyError> {
        let mut x = Vec::new();
        let rows = self.inputs_into(obs, &mut x)?;
        if actions.len() != rows * self.dims.action {
            return Err(PolicyError::shape(
                "actions",
                format!("[{rows}, {}]", self.dims.action),
                actions.len(),
            ));
        }
        let mut cache = MlpCache::default();
        self.actor.forward(&self.params[self.actor.block()], &x, rows, &mut cache, Parallelism::None);
        Ok(self.gaussian_log_probs(cache.output(), actions))
    }

    /// log N(action; mean, exp(log_std)) of each row.
    fn gaussian_log_probs(&self, means: &[f32], actions: &[f32]) -> Vec<f32> {
        let log_std = self.log_std();
        let norm_const: f32 = log_std.iter().map(|l| l + HALF_LN_TAU).sum();
        let a = self.dims.action;
        means
            .chunks_exact(a)
            .zip(actions.chunks_exact(a))
            .map(|(mu, act)| {
                let sq: f32 =
                    mu.iter().zip(act).zip(log_std).map(|((m, x), l)| ((x - m) * (-l).exp()).powi(2)).sum();
                -0.5 * sq - norm_const
            })
            .collect()
    }

    /// Critic values of `obs` (e.g. the bootstrap values at a chunk's end).
    pub fn values(&self, obs: &Observations<'_>) -> Result<Vec<f32>, PolicyError> {
        let mut x = Vec::new();
        let rows = self.inputs_into(obs, &mut x)?;
        Ok(self.values_of(&x, rows))
    }

    fn values_of(&self, x: &[f32], rows: usize) -> Vec<f32> {
        let mut cache = MlpCache::default();
        self.critic.forward(&self.params[self.critic.block()], x, rows, &mut cache, Parallelism::None);
        cache.output().to_vec()
    }

    /// The weights and observation statistics as safetensors bytes (names in the module docs).
    pub fn to_safetensors(&self) -> Result<Vec<u8>, PolicyError> {
        self.to_safetensors_with(HashMap::new())
    }

    /// [`Self::to_safetensors`] with `extra` in the file's metadata beside the network's own
    /// (a weights message's envelope), serialised once.
    pub fn to_safetensors_with(&self, extra: HashMap<String, String>) -> Result<Vec<u8>, PolicyError> {
        let mut blobs = layout_blobs(&self.layout, &self.params, "");
        let (mean, var) = self.normalizer.stats();
        blobs.push(Blob::f64("obs_norm.mean".into(), vec![mean.len()], mean));
        blobs.push(Blob::f64("obs_norm.var".into(), vec![var.len()], var));
        blobs.push(Blob::f64("obs_norm.count".into(), vec![1], &[self.normalizer.count()]));
        let mut meta = extra;
        meta.extend([
            ("format".to_owned(), WEIGHTS_FORMAT.to_owned()),
            ("state_dim".to_owned(), self.dims.state.to_string()),
            ("action_dim".to_owned(), self.dims.action.to_string()),
            ("feature_dim".to_owned(), self.feature_dim().to_string()),
            ("cloud_points".to_owned(), self.cloud_points.to_string()),
            ("obs_clip".to_owned(), self.normalizer.clip().to_string()),
        ]);
        serialize(&blobs, meta)
    }

    /// Replaces the weights and statistics with those in `bytes` (from [`Self::to_safetensors`]
    /// of a network of the same sizes). Nothing changes unless every tensor is present, of the
    /// right shape and finite.
    pub fn load_safetensors(&mut self, bytes: &[u8]) -> Result<(), PolicyError> {
        let r = Reader::new(bytes)?;
        let format: String = r.meta("format")?;
        if format != WEIGHTS_FORMAT {
            return Err(PolicyError::Safetensors {
                what: "metadata \"format\"".into(),
                reason: format!("{format:?}, expected {WEIGHTS_FORMAT:?}"),
            });
        }
        let mut params = vec![0.0; self.layout.len()];
        r.layout_into(&self.layout, &mut params, "")?;
        if let Some(spec) =
            self.layout.specs().iter().find(|s| params[s.range()].iter().any(|x| !x.is_finite()))
        {
            return Err(PolicyError::Safetensors {
                what: format!("tensor {:?}", spec.name),
                reason: "non-finite value".into(),
            });
        }
        let s = self.dims.state;
        let normalizer = Normalizer::from_parts(
            r.f64("obs_norm.mean", &[s])?,
            r.f64("obs_norm.var", &[s])?,
            r.f64("obs_norm.count", &[1])?[0],
            self.normalizer.clip(),
        )?;
        self.params = params;
        self.normalizer = normalizer;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> (PpoConfig, PolicyDims) {
        let mut cfg = PpoConfig::smoke();
        cfg.net.actor_hidden = vec![8, 6];
        cfg.net.critic_hidden = vec![7];
        cfg.net.pointnet = vec![5, 4];
        cfg.net.cloud_points = 6;
        (cfg, PolicyDims { state: 5, action: 3 })
    }

    #[test]
    fn names_follow_torch_sequential() {
        let (cfg, dims) = tiny();
        let ac = ActorCritic::new(&cfg, dims, 0);
        let names: Vec<&str> = ac.layout().specs().iter().map(|s| s.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "actor.0.weight",
                "actor.0.bias",
                "actor.2.weight",
                "actor.2.bias",
                "actor.4.weight",
                "actor.4.bias",
                "critic.0.weight",
                "critic.0.bias",
                "critic.2.weight",
                "critic.2.bias",
                "log_std",
                "pointnet.0.weight",
                "pointnet.0.bias",
                "pointnet.2.weight",
                "pointnet.2.bias",
            ]
        );
        assert_eq!(ac.layout().specs()[0].shape, [8, 5 + 4]);
        assert!(ac.log_std().iter().all(|&l| (l - 0.8f32.ln()).abs() < 1e-7));
    }

    #[test]
    fn weights_round_trip_bit_exact() {
        let (cfg, dims) = tiny();
        let mut a = ActorCritic::new(&cfg, dims, 1);
        a.normalizer_mut().update(&[0.5, 1.0, -2.0, 3.0, 0.25, 1.5, 1.0, 2.0, 0.0, -1.0]).unwrap();
        let bytes = a.to_safetensors().unwrap();
        let mut b = ActorCritic::new(&cfg, dims, 2);
        assert_ne!(a.params(), b.params());
        b.load_safetensors(&bytes).unwrap();
        assert!(a.params().iter().zip(b.params()).all(|(x, y)| x.to_bits() == y.to_bits()));
        assert_eq!(a.normalizer(), b.normalizer());
    }

    #[test]
    fn refuses_foreign_or_mis_shaped_weights() {
        let (cfg, dims) = tiny();
        let bytes = ActorCritic::new(&cfg, dims, 1).to_safetensors().unwrap();
        let mut other = ActorCritic::new(&cfg, PolicyDims { state: 6, action: 3 }, 1);
        let before = other.params().to_vec();
        assert!(matches!(other.load_safetensors(&bytes), Err(PolicyError::Shape { .. })));
        assert_eq!(other.params(), before);
        assert!(matches!(other.load_safetensors(b"not safetensors"), Err(PolicyError::Safetensors { .. })));
    }

    #[test]
    fn act_is_consistent_with_its_log_probs() {
        let (cfg, dims) = tiny();
        let ac = ActorCritic::new(&cfg, dims, 3);
        let clouds: Vec<f32> = (0..2 * 6 * 3).map(|i| (i as f32 * 0.37).sin()).collect();
        let features = ac.object_features(&clouds).unwrap();
        assert_eq!(features.len(), 2 * 4);
        let states: Vec<f32> = (0..3 * 5).map(|i| i as f32 * 0.1).collect();
        let obs = Observations { states: &states, features: &features, object: &[0, 1, 1] };
        let act = ac.act(&obs, &mut ChaCha8Rng::seed_from_u64(0)).unwrap();
        let std: Vec<f32> = ac.log_std().iter().map(|l| l.exp()).collect();
        for r in 0..3 {
            let lp: f32 = (0..3)
                .map(|a| {
                    let z = (act.actions[r * 3 + a] - act.means[r * 3 + a]) / std[a];
                    -0.5 * z * z - std[a].ln() - HALF_LN_TAU
                })
                .sum();
            assert!((lp - act.log_probs[r]).abs() < 1e-5);
        }
        assert_eq!(ac.log_probs(&obs, &act.actions).unwrap(), act.log_probs);
        assert!(ac.log_probs(&obs, &act.actions[1..]).is_err());
        assert!(act.env_actions.iter().all(|a| a.abs() <= 1.0));
        assert_eq!(ac.values(&obs).unwrap(), act.values);
        let bad = Observations { object: &[0, 2, 1], ..obs };
        assert!(ac.act(&bad, &mut ChaCha8Rng::seed_from_u64(0)).is_err());
    }
}

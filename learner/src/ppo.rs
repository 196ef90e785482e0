//! The PPO update, top to bottom: validate the batch, merge its states into the observation
//! statistics, evaluate the proximal policy (the policy as the update begins) on the batch, then
//! epochs of shuffled minibatches. Each minibatch: PointNet features of its
//! objects, the actor (Gaussian log-prob, ratio, clipped surrogate) and the critic (value loss)
//! forward and backward — independent, so on two threads at once — the PointNet backward, the
//! KL-adaptive learning rate, the global gradient-norm clip and the Adam step.
//!
//! Call [`Ppo::update`] inside [`math_pool`](unidex_common::policy::math_pool)`.install(..)`: the actor/critic
//! fork and the matrix products use that pool's threads, which flush denormals.

use std::collections::HashMap;

use gemm::Parallelism;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use unidex_common::optim::{Adam, grad_norm};
use unidex_common::policy::mlp::MlpCache;
use unidex_common::policy::{ActorCritic, HALF_LN_TAU, Observations, PolicyDims, PolicyError, PpoConfig};

use crate::LearnerError;

/// A batch of transitions, flattened over steps and envs (`n` samples).
#[derive(Clone, Debug, Default)]
pub struct PpoBatch {
    /// Raw states, `[n, state]`.
    pub states: Vec<f32>,
    /// Each sample's object, an index into `clouds`, `[n]`.
    pub object: Vec<u32>,
    /// Object clouds, `[objects, cloud_points, 3]` (empty when the PointNet is off).
    pub clouds: Vec<f32>,
    /// Actions taken (unclipped samples), `[n, action]`.
    pub actions: Vec<f32>,
    /// Their log-probabilities under the acting (behaviour) policy, `[n]`.
    pub log_probs: Vec<f32>,
    /// Critic values at collection, `[n]`.
    pub values: Vec<f32>,
    /// GAE advantages, `[n]`.
    pub advantages: Vec<f32>,
    /// Returns (advantage + value), `[n]`.
    pub returns: Vec<f32>,
}

/// A batch whose shapes fit the policy and whose every value is finite.
#[derive(Clone, Copy, Debug)]
pub struct ValidBatch<'a> {
    batch: &'a PpoBatch,
    len: usize,
}

impl ValidBatch<'_> {
    /// Samples in the batch.
    #[must_use]
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the batch is empty.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

impl PpoBatch {
    /// Checks shapes against `policy` and refuses NaN/Inf, naming the tensor.
    pub fn validate(&self, policy: &ActorCritic) -> Result<ValidBatch<'_>, LearnerError> {
        let PolicyDims { state, action } = policy.dims();
        let n = self.object.len();
        let per_cloud = policy.cloud_points() * 3;
        let objects = self.clouds.len().checked_div(per_cloud).unwrap_or(0);
        let shapes = [
            ("states", self.states.len(), n * state),
            ("actions", self.actions.len(), n * action),
            ("log_probs", self.log_probs.len(), n),
            ("values", self.values.len(), n),
            ("advantages", self.advantages.len(), n),
            ("returns", self.returns.len(), n),
            ("clouds", self.clouds.len(), objects * per_cloud),
        ];
        for (what, got, want) in shapes {
            if got != want {
                return Err(LearnerError::shape(format!("batch {what}"), want, got));
            }
        }
        if per_cloud > 0
            && let Some(bad) = self.object.iter().find(|&&o| o as usize >= objects)
        {
            return Err(LearnerError::shape("batch object index", format!("< {objects}"), bad));
        }
        let tensors: [(&'static str, &[f32]); 7] = [
            ("states", &self.states),
            ("clouds", &self.clouds),
            ("actions", &self.actions),
            ("log_probs", &self.log_probs),
            ("values", &self.values),
            ("advantages", &self.advantages),
            ("returns", &self.returns),
        ];
        for (tensor, data) in tensors {
            if let Some((index, &value)) = data.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                return Err(LearnerError::NonFinite { tensor, index, value });
            }
        }
        Ok(ValidBatch { batch: self, len: n })
    }
}

/// Figures of one minibatch step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct MinibatchStats {
    /// Clipped surrogate loss.
    pub policy_loss: f32,
    /// Value loss (before `value_coef`).
    pub value_loss: f32,
    /// Mean policy entropy (nats).
    pub entropy: f32,
    /// KL(old ‖ new) estimate, mean of `(r − 1) − ln r` over the minibatch.
    pub kl: f32,
    /// Fraction of samples whose ratio left `1 ± clip_range`.
    pub clip_fraction: f32,
    /// Gradient norm before clipping.
    pub grad_norm: f32,
    /// Learning rate of this step (after the KL adaptation).
    pub lr: f32,
}

impl std::ops::AddAssign for MinibatchStats {
    fn add_assign(&mut self, o: Self) {
        self.policy_loss += o.policy_loss;
        self.value_loss += o.value_loss;
        self.entropy += o.entropy;
        self.kl += o.kl;
        self.clip_fraction += o.clip_fraction;
        self.grad_norm += o.grad_norm;
        self.lr = o.lr;
    }
}

/// Figures of one update: the means of its minibatch figures (`lr`: the rate at its end).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct UpdateStats {
    /// Minibatch means.
    pub mean: MinibatchStats,
    /// Minibatch steps taken.
    pub steps: usize,
}

/// The KL-adaptive schedule (rl_games / the reference): shrink the rate when the minibatch KL
/// overshoots twice the target, grow it when under half, within `[lr_min, lr_max]`.
#[must_use]
pub fn adapt_lr(lr: f32, kl: f32, cfg: &PpoConfig) -> f32 {
    let Some(target) = cfg.desired_kl else { return lr };
    if kl > 2.0 * target {
        (lr / cfg.lr_factor).max(cfg.lr_min)
    } else if kl < 0.5 * target && kl > 0.0 {
        (lr * cfg.lr_factor).min(cfg.lr_max)
    } else {
        lr
    }
}

/// Buffers kept between minibatches so a step allocates little.
#[derive(Debug, Default)]
struct Scratch {
    x: Vec<f32>,
    actor: MlpCache,
    critic: MlpCache,
    pointnet: MlpCache,
    d_feat_actor: Vec<f32>,
    d_feat_critic: Vec<f32>,
}

/// The learner's PPO state: policy, optimiser, schedule and counters.
#[derive(Debug)]
pub struct Ppo {
    cfg: PpoConfig,
    policy: ActorCritic,
    adam: Adam,
    lr: f32,
    updates: u64,
    grads: Vec<f32>,
    rng: ChaCha8Rng,
    scratch: Scratch,
}

impl Ppo {
    /// A fresh policy of `cfg`'s sizes (seeded) with zero optimiser state.
    #[must_use]
    pub fn new(cfg: PpoConfig, dims: PolicyDims, seed: u64) -> Self {
        let policy = ActorCritic::new(&cfg, dims, seed);
        let len = policy.params().len();
        Self {
            adam: Adam::new(len, cfg.adam_beta1, cfg.adam_beta2, cfg.adam_eps),
            lr: cfg.learning_rate,
            updates: 0,
            grads: vec![0.0; len],
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x5eed),
            scratch: Scratch::default(),
            policy,
            cfg,
        }
    }

    /// The hyper-parameters.
    #[must_use]
    pub fn config(&self) -> &PpoConfig {
        &self.cfg
    }

    /// The current policy.
    #[must_use]
    pub fn policy(&self) -> &ActorCritic {
        &self.policy
    }

    /// The current learning rate.
    #[must_use]
    pub fn lr(&self) -> f32 {
        self.lr
    }

    /// Updates completed (the weights version).
    #[must_use]
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// One PPO update on `batch`: `epochs` × `minibatches` steps. A refused batch changes
    /// nothing; a non-finite gradient stops the update before that step (earlier steps stay).
    pub fn update(&mut self, batch: &PpoBatch) -> Result<UpdateStats, LearnerError> {
        let valid = batch.validate(&self.policy)?;
        let mb = self.cfg.minibatch_size(valid.len());
        if mb == 0 {
            return Err(LearnerError::shape(
                "batch samples",
                format!(">= {} minibatches", self.cfg.minibatches),
                valid.len(),
            ));
        }
        self.policy.normalizer_mut().update(&batch.states)?;
        let proximal = self.proximal(&valid)?;
        let mut order: Vec<usize> = (0..valid.len()).collect();
        let mut sum = MinibatchStats::default();
        let mut steps = 0;
        for _ in 0..self.cfg.epochs {
            order.shuffle(&mut self.rng);
            for rows in order.chunks_exact(mb) {
                sum += self.train_minibatch(&valid, &proximal, rows)?;
                steps += 1;
            }
        }
        self.updates += 1;
        let k = steps.max(1) as f32;
        let mean = MinibatchStats {
            policy_loss: sum.policy_loss / k,
            value_loss: sum.value_loss / k,
            entropy: sum.entropy / k,
            kl: sum.kl / k,
            clip_fraction: sum.clip_fraction / k,
            grad_norm: sum.grad_norm / k,
            lr: self.lr,
        };
        Ok(UpdateStats { mean, steps })
    }

    /// The proximal policy's log-probabilities of the batch's actions and each sample's weight
    /// (see [`PpoConfig::max_behaviour_weight`]). The ratio is taken against this policy, not the
    /// actors': theirs may be versions old, and its observation statistics older, so its ratio
    /// starts away from one, the clip bites at once and the KL schedule shrinks the rate for
    /// drift the rate did not cause.
    pub fn proximal(&self, batch: &ValidBatch<'_>) -> Result<Proximal, LearnerError> {
        let b = batch.batch;
        let features = self.policy.object_features(&b.clouds)?;
        let obs = Observations { states: &b.states, features: &features, object: &b.object };
        let log_probs = self.policy.log_probs(&obs, &b.actions)?;
        let cap = self.cfg.max_behaviour_weight;
        let weights = log_probs.iter().zip(&b.log_probs).map(|(p, q)| (p - q).exp().min(cap)).collect();
        Ok(Proximal { log_probs, weights })
    }

    /// One minibatch step on the samples `rows` of `batch`: gradients, then the clipped Adam
    /// step (the unit `unidex bench ppo-update` times).
    pub fn train_minibatch(
        &mut self,
        batch: &ValidBatch<'_>,
        proximal: &Proximal,
        rows: &[usize],
    ) -> Result<MinibatchStats, LearnerError> {
        let mut stats = self.gradients(batch, proximal, rows)?;
        self.lr = adapt_lr(self.lr, stats.kl, &self.cfg);
        stats.lr = self.lr;
        stats.grad_norm = grad_norm(&self.grads);
        if !stats.grad_norm.is_finite() {
            return Err(LearnerError::NonFiniteGradient { norm: stats.grad_norm });
        }
        let scale = (self.cfg.max_grad_norm / (stats.grad_norm + 1e-6)).min(1.0);
        self.adam.step(self.policy.params_mut(), &self.grads, self.lr, scale);
        Ok(stats)
    }

    /// Fills `self.grads` with the loss gradient of the samples `rows`; returns the losses.
    fn gradients(
        &mut self,
        batch: &ValidBatch<'_>,
        proximal: &Proximal,
        rows: &[usize],
    ) -> Result<MinibatchStats, LearnerError> {
        let b = batch.batch;
        let policy = &self.policy;
        let PolicyDims { state, action } = policy.dims();
        let threads = rayon::current_num_threads();
        // Two networks share the pool: each gets half (one thread each on two cores).
        let net_par = if threads >= 4 { Parallelism::Rayon(threads / 2) } else { Parallelism::None };
        let all_par = if threads >= 2 { Parallelism::Rayon(threads) } else { Parallelism::None };

        // 1. PointNet features of the objects this minibatch uses (local index per object).
        let mut objects: Vec<u32> = rows.iter().map(|&r| b.object[r]).collect();
        objects.sort_unstable();
        objects.dedup();
        let f = policy.feature_dim();
        let per_cloud = policy.cloud_points() * 3;
        let mut features = Vec::with_capacity(objects.len() * f);
        if f > 0 {
            for &o in &objects {
                let cloud = &b.clouds[o as usize * per_cloud..(o as usize + 1) * per_cloud];
                features.extend(policy.pointnet_forward(cloud, &mut self.scratch.pointnet, all_par).0);
            }
        }
        let local: Vec<u32> = if f > 0 {
            rows.iter().map(|&r| objects.binary_search(&b.object[r]).expect("listed above") as u32).collect()
        } else {
            vec![0; rows.len()]
        };

        // 2. Inputs: the normalised state rows, each followed by its object's feature.
        let states: Vec<f32> =
            rows.iter().flat_map(|&r| b.states[r * state..(r + 1) * state].iter().copied()).collect();
        let obs = Observations { states: &states, features: &features, object: &local };
        let n = policy.inputs_into(&obs, &mut self.scratch.x)?;
        let gather = |v: &[f32]| -> Vec<f32> { rows.iter().map(|&r| v[r]).collect() };
        let actions: Vec<f32> =
            rows.iter().flat_map(|&r| b.actions[r * action..(r + 1) * action].iter().copied()).collect();
        let (old_log_probs, weights) = (gather(&proximal.log_probs), gather(&proximal.weights));
        let (old_values, returns) = (gather(&b.values), gather(&b.returns));
        let advantages = normalized(&gather(&b.advantages));

        // 3. Actor and critic: forward, loss head, backward. They share only the input, so they
        // run side by side; each writes its own block of the gradient.
        let (actor, critic) = (policy.actor(), policy.critic());
        let log_std_at = policy.log_std_offset();
        let (ga, rest) = self.grads.split_at_mut(critic.block().start);
        let (gc, rest) = rest.split_at_mut(log_std_at - critic.block().start);
        let (g_log_std, g_pointnet) = rest.split_at_mut(action);
        let params = policy.params();
        let log_std = policy.log_std();
        let feat_cols = state..state + f;
        let Scratch { x, actor: ca, critic: cc, pointnet: cp, d_feat_actor, d_feat_critic } =
            &mut self.scratch;
        d_feat_actor.resize(n * f, 0.0);
        d_feat_critic.resize(n * f, 0.0);
        let cfg = &self.cfg;
        let x = x.as_slice();
        let (pol, value_loss) = rayon::join(
            || {
                actor.forward(&params[actor.block()], x, n, ca, net_par);
                let head = PolicyHead {
                    actions: &actions,
                    old_log_probs: &old_log_probs,
                    weights: &weights,
                    advantages: &advantages,
                };
                let (stats, d_mu) = head.loss(ca.output(), log_std, g_log_std, cfg);
                let d_in = (f > 0).then(|| (feat_cols.clone(), d_feat_actor.as_mut_slice()));
                actor.backward(&params[actor.block()], x, ca, &d_mu, ga, false, d_in, net_par);
                stats
            },
            || {
                critic.forward(&params[critic.block()], x, n, cc, net_par);
                let (loss, d_v) = value_head(cc.output(), &old_values, &returns, cfg);
                let d_in = (f > 0).then(|| (feat_cols.clone(), d_feat_critic.as_mut_slice()));
                critic.backward(&params[critic.block()], x, cc, &d_v, gc, false, d_in, net_par);
                loss
            },
        );

        // 4. PointNet backward: each object's feature gradient is the sum over its rows; the
        // max-pool sends each channel's to the winning point. Forward recomputed per object so
        // memory holds one object's activations, however many objects a minibatch has.
        if let Some(net) = policy.pointnet() {
            let mut d_feat = vec![0.0f32; objects.len() * f];
            for (r, &o) in local.iter().enumerate() {
                let row = &mut d_feat[o as usize * f..(o as usize + 1) * f];
                for c in 0..f {
                    row[c] += d_feat_actor[r * f + c] + d_feat_critic[r * f + c];
                }
            }
            for (k, &o) in objects.iter().enumerate() {
                let cloud = &b.clouds[o as usize * per_cloud..(o as usize + 1) * per_cloud];
                let (_, arg) = policy.pointnet_forward(cloud, cp, all_par);
                let mut d_out = vec![0.0f32; policy.cloud_points() * f];
                for c in 0..f {
                    d_out[arg[c] as usize * f + c] = d_feat[k * f + c];
                }
                net.backward(&params[net.block()], cloud, cp, &d_out, g_pointnet, k > 0, None, all_par);
            }
        }
        Ok(MinibatchStats { value_loss, ..pol })
    }

    /// The optimiser state as safetensors bytes: Adam's moments (`adam.m.*`, `adam.v.*`) and,
    /// as metadata, the step count, learning rate, update counter, shuffle RNG position and
    /// config hash — what `--resume` needs besides the weights.
    pub fn optimizer_to_safetensors(&self) -> Result<Vec<u8>, LearnerError> {
        let meta = HashMap::from([
            ("lr".to_owned(), self.lr.to_string()),
            ("updates".to_owned(), self.updates.to_string()),
            ("rng_seed".to_owned(), hex(&self.rng.get_seed())),
            ("rng_word_pos".to_owned(), self.rng.get_word_pos().to_string()),
            ("config_hash".to_owned(), self.cfg.hash()),
        ]);
        Ok(self.adam.to_safetensors(self.policy.layout(), meta)?)
    }

    /// Restores the optimiser state saved by [`Self::optimizer_to_safetensors`].
    pub fn load_optimizer_safetensors(&mut self, bytes: &[u8]) -> Result<(), LearnerError> {
        let mut adam = self.adam.clone();
        let meta = adam.load_safetensors(self.policy.layout(), bytes)?;
        let get = |k: &str| {
            meta.get(k).ok_or_else(|| {
                LearnerError::from(PolicyError::Safetensors {
                    what: format!("metadata {k:?}"),
                    reason: "missing".into(),
                })
            })
        };
        let bad = |k: &str| {
            LearnerError::from(PolicyError::Safetensors {
                what: format!("metadata {k:?}"),
                reason: "unparsable".into(),
            })
        };
        let lr: f32 = get("lr")?.parse().map_err(|_| bad("lr"))?;
        let updates: u64 = get("updates")?.parse().map_err(|_| bad("updates"))?;
        let seed = unhex(get("rng_seed")?).ok_or_else(|| bad("rng_seed"))?;
        let pos: u128 = get("rng_word_pos")?.parse().map_err(|_| bad("rng_word_pos"))?;
        let mut rng = ChaCha8Rng::from_seed(seed);
        rng.set_word_pos(pos);
        (self.adam, self.lr, self.updates, self.rng) = (adam, lr, updates, rng);
        Ok(())
    }

    /// Replaces the weights and statistics (see [`ActorCritic::load_safetensors`]).
    pub fn load_weights(&mut self, bytes: &[u8]) -> Result<(), LearnerError> {
        Ok(self.policy.load_safetensors(bytes)?)
    }
}

/// `(a − mean) / (std + 1e-8)` with the unbiased std, as torch's `.std()`.
fn normalized(a: &[f32]) -> Vec<f32> {
    let n = a.len() as f32;
    let mean = a.iter().sum::<f32>() / n;
    let var = a.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / (n - 1.0).max(1.0);
    let inv = 1.0 / (var.sqrt() + 1e-8);
    a.iter().map(|x| (x - mean) * inv).collect()
}

/// The proximal policy of one update: what each ratio is taken against.
#[derive(Clone, Debug)]
pub struct Proximal {
    /// Log-probabilities of the batch's actions under the policy as the update began, `[n]`.
    pub log_probs: Vec<f32>,
    /// Per-sample weight: proximal over behaviour probability, truncated, `[n]`.
    pub weights: Vec<f32>,
}

/// The actor's loss inputs for one minibatch.
struct PolicyHead<'a> {
    actions: &'a [f32],
    /// Proximal log-probabilities.
    old_log_probs: &'a [f32],
    weights: &'a [f32],
    advantages: &'a [f32],
}

impl PolicyHead<'_> {
    /// Clipped surrogate (minus the entropy bonus) and its gradient: returns the stats and
    /// `d loss / d mu`, and writes `d loss / d log_std` into `d_log_std`.
    fn loss(
        &self,
        mu: &[f32],
        log_std: &[f32],
        d_log_std: &mut [f32],
        cfg: &PpoConfig,
    ) -> (MinibatchStats, Vec<f32>) {
        let a = log_std.len();
        let n = self.old_log_probs.len();
        let inv_std: Vec<f32> = log_std.iter().map(|l| (-l).exp()).collect();
        let norm_const: f32 = log_std.iter().map(|l| l + HALF_LN_TAU).sum();
        let (lo, hi) = (1.0 - cfg.clip_range, 1.0 + cfg.clip_range);
        let mut d_mu = vec![0.0f32; n * a];
        d_log_std.fill(0.0);
        let (mut loss, mut kl, mut clipped) = (0.0f64, 0.0f64, 0usize);
        for i in 0..n {
            let (act, m) = (&self.actions[i * a..(i + 1) * a], &mu[i * a..(i + 1) * a]);
            let z: Vec<f32> = (0..a).map(|j| (act[j] - m[j]) * inv_std[j]).collect();
            let log_prob = -0.5 * z.iter().map(|z| z * z).sum::<f32>() - norm_const;
            let log_ratio = log_prob - self.old_log_probs[i];
            let ratio = log_ratio.exp();
            let (adv, w) = (self.advantages[i], self.weights[i]);
            let (plain, clip) = (-adv * ratio, -adv * ratio.clamp(lo, hi));
            loss += f64::from(w * plain.max(clip));
            kl += f64::from((ratio - 1.0) - log_ratio);
            clipped += usize::from(ratio < lo || ratio > hi);
            // d surrogate / d ratio is −A where the unclipped term wins (inside the clip range
            // the two agree), 0 where the clipped one does.
            let d_ratio = if plain >= clip { -w * adv / n as f32 } else { 0.0 };
            let d_log_prob = d_ratio * ratio;
            for j in 0..a {
                // d log p / d mu = z / σ;  d log p / d log σ = z² − 1.
                d_mu[i * a + j] = d_log_prob * z[j] * inv_std[j];
                d_log_std[j] += d_log_prob * (z[j] * z[j] - 1.0);
            }
        }
        // Entropy Σ (log σ + ½ ln 2πe) is the same for every sample.
        let entropy = norm_const + 0.5 * a as f32;
        d_log_std.iter_mut().for_each(|g| *g -= cfg.entropy_coef);
        let stats = MinibatchStats {
            policy_loss: (loss / n as f64) as f32,
            entropy,
            kl: (kl / n as f64) as f32,
            clip_fraction: clipped as f32 / n as f32,
            ..MinibatchStats::default()
        };
        (stats, d_mu)
    }
}

/// Value loss `mean((v − R)²)` (or the reference's clipped form around the old values) and
/// `d (value_coef · loss) / d v`.
fn value_head(v: &[f32], old: &[f32], returns: &[f32], cfg: &PpoConfig) -> (f32, Vec<f32>) {
    let n = v.len() as f32;
    let scale = 2.0 * cfg.value_coef / n;
    let mut loss = 0.0f64;
    let grad = (0..v.len())
        .map(|i| {
            let plain = v[i] - returns[i];
            if !cfg.clip_value_loss {
                loss += f64::from(plain * plain);
                return scale * plain;
            }
            let delta = v[i] - old[i];
            let clipped = old[i] + delta.clamp(-cfg.clip_range, cfg.clip_range) - returns[i];
            if plain * plain >= clipped * clipped {
                loss += f64::from(plain * plain);
                scale * plain
            } else {
                loss += f64::from(clipped * clipped);
                // The clipped value moves with v only inside the clip window.
                if delta.abs() < cfg.clip_range { scale * clipped } else { 0.0 }
            }
        })
        .collect();
    ((loss / f64::from(n)) as f32, grad)
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(s: &str) -> Option<[u8; 32]> {
    let mut out = [0u8; 32];
    if s.len() != 64 {
        return None;
    }
    for (i, o) in out.iter_mut().enumerate() {
        *o = u8::from_str_radix(s.get(2 * i..2 * i + 2)?, 16).ok()?;
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use candle_core::{D, Device, Tensor, Var};
    use rand::Rng;

    use super::*;

    fn tiny(points: usize) -> (PpoConfig, PolicyDims) {
        let mut cfg = PpoConfig::smoke();
        cfg.net.actor_hidden = vec![12, 10];
        cfg.net.critic_hidden = vec![9];
        cfg.net.pointnet = vec![8, 5];
        cfg.net.cloud_points = points;
        cfg.entropy_coef = 0.01;
        (cfg, PolicyDims { state: 6, action: 3 })
    }

    /// A batch acted by `ppo`'s policy, old log-probs perturbed so ratios spread over the clip.
    fn batch(ppo: &Ppo, n: usize, objects: usize, seed: u64) -> PpoBatch {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let p = ppo.policy();
        let states: Vec<f32> = (0..n * p.dims().state).map(|_| rng.random_range(-2.0..2.0)).collect();
        let clouds: Vec<f32> =
            (0..objects * p.cloud_points() * 3).map(|_| rng.random_range(-0.1..0.1)).collect();
        let object: Vec<u32> = (0..n).map(|i| (i % objects.max(1)) as u32).collect();
        let features = p.object_features(&clouds).unwrap();
        let act =
            p.act(&Observations { states: &states, features: &features, object: &object }, &mut rng).unwrap();
        PpoBatch {
            log_probs: act.log_probs.iter().map(|l| l + rng.random_range(-0.4..0.4)).collect(),
            advantages: (0..n).map(|_| rng.random_range(-1.0..1.0)).collect(),
            returns: act.values.iter().map(|v| v + rng.random_range(-0.5..0.5)).collect(),
            values: act.values.iter().map(|v| v + rng.random_range(-0.3..0.3)).collect(),
            actions: act.actions,
            states,
            object,
            clouds,
        }
    }

    /// The same network and loss in candle, differentiated by candle's autograd.
    fn candle_gradients(ppo: &Ppo, b: &PpoBatch, proximal: &Proximal, rows: &[usize]) -> Vec<f32> {
        let dev = Device::Cpu;
        let p = ppo.policy();
        let cfg = ppo.config();
        let vars: Vec<Var> = p
            .layout()
            .specs()
            .iter()
            .map(|s| {
                Var::from_tensor(
                    &Tensor::from_slice(&p.params()[s.range()], s.shape.as_slice(), &dev).unwrap(),
                )
                .unwrap()
            })
            .collect();
        let get = |name: &str| {
            vars[p.layout().specs().iter().position(|s| s.name == name).unwrap()].as_tensor().clone()
        };
        let mlp = |prefix: &str, mut x: Tensor, layers: usize| {
            for l in 0..layers {
                let (w, bias) =
                    (get(&format!("{prefix}.{}.weight", 2 * l)), get(&format!("{prefix}.{}.bias", 2 * l)));
                x = x.matmul(&w.t().unwrap()).unwrap().broadcast_add(&bias).unwrap();
                if l + 1 < layers {
                    x = x.elu(1.0).unwrap();
                }
            }
            x
        };
        let (s, a, n) = (p.dims().state, p.dims().action, rows.len());
        let mut objects: Vec<u32> = rows.iter().map(|&r| b.object[r]).collect();
        objects.sort_unstable();
        objects.dedup();
        let per = p.cloud_points() * 3;
        let raw: Vec<f32> = rows.iter().flat_map(|&r| b.states[r * s..(r + 1) * s].to_vec()).collect();
        let mut norm = vec![0.0; raw.len()];
        p.normalizer().normalize_into(&raw, &mut norm);
        let mut x = Tensor::from_vec(norm, (n, s), &dev).unwrap();
        if per > 0 {
            let feats: Vec<Tensor> = objects
                .iter()
                .map(|&o| {
                    let cloud = &b.clouds[o as usize * per..(o as usize + 1) * per];
                    mlp("pointnet", Tensor::from_slice(cloud, (p.cloud_points(), 3), &dev).unwrap(), 2)
                        .max(0)
                        .unwrap()
                })
                .collect();
            let local: Vec<u32> =
                rows.iter().map(|&r| objects.binary_search(&b.object[r]).unwrap() as u32).collect();
            let picked = Tensor::stack(&feats, 0)
                .unwrap()
                .index_select(&Tensor::new(local.as_slice(), &dev).unwrap(), 0);
            x = Tensor::cat(&[x, picked.unwrap()], 1).unwrap();
        }
        let pick =
            |v: &[f32]| Tensor::from_vec(rows.iter().map(|&r| v[r]).collect::<Vec<_>>(), n, &dev).unwrap();
        let act = Tensor::from_vec(
            rows.iter().flat_map(|&r| b.actions[r * a..(r + 1) * a].to_vec()).collect(),
            (n, a),
            &dev,
        )
        .unwrap();
        let adv =
            Tensor::from_vec(normalized(&rows.iter().map(|&r| b.advantages[r]).collect::<Vec<_>>()), n, &dev)
                .unwrap();
        let log_std = get("log_std");
        let mu = mlp("actor", x.clone(), 3);
        let z = act.sub(&mu).unwrap().broadcast_mul(&log_std.neg().unwrap().exp().unwrap()).unwrap();
        let log_prob = (z.sqr().unwrap().sum(D::Minus1).unwrap() * -0.5)
            .unwrap()
            .broadcast_sub(&(log_std.sum_all().unwrap() + f64::from(HALF_LN_TAU) * a as f64).unwrap())
            .unwrap();
        let ratio = log_prob.sub(&pick(&proximal.log_probs)).unwrap().exp().unwrap();
        let eps = f64::from(cfg.clip_range);
        let surr = adv.neg().unwrap().mul(&ratio).unwrap();
        let surr_clip = adv.neg().unwrap().mul(&ratio.clamp(1.0 - eps, 1.0 + eps).unwrap()).unwrap();
        let pg = surr.maximum(&surr_clip).unwrap().mul(&pick(&proximal.weights)).unwrap().mean_all().unwrap();
        let v = mlp("critic", x, 2).squeeze(1).unwrap();
        let (old, ret) = (pick(&b.values), pick(&b.returns));
        let v_clip = (&old + v.sub(&old).unwrap().clamp(-eps, eps).unwrap()).unwrap();
        let vl =
            v.sub(&ret).unwrap().sqr().unwrap().maximum(&v_clip.sub(&ret).unwrap().sqr().unwrap()).unwrap();
        let entropy = (log_std.sum_all().unwrap() + (f64::from(HALF_LN_TAU) + 0.5) * a as f64).unwrap();
        let loss = (pg + (vl.mean_all().unwrap() * f64::from(cfg.value_coef)).unwrap()).unwrap();
        let loss = (loss - (entropy * f64::from(cfg.entropy_coef)).unwrap()).unwrap();
        let grads = loss.backward().unwrap();
        vars.iter()
            .flat_map(|v| grads.get(v.as_tensor()).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap())
            .collect()
    }

    #[test]
    fn gradients_match_candle_autograd() {
        for points in [0, 7] {
            let (cfg, dims) = tiny(points);
            let mut ppo = Ppo::new(cfg, dims, 11);
            let b = batch(&ppo, 40, 3, 5);
            ppo.policy.normalizer_mut().update(&b.states).unwrap();
            let rows: Vec<usize> = (0..40).rev().step_by(2).collect();
            let valid = b.validate(&ppo.policy).unwrap();
            // The batch's own log-probs as the proximal ones (they are random, so some ratios
            // clip), and weights below one on some samples.
            let weights = (0..40).map(|i| [1.0, 0.5, 0.25][i % 3]).collect();
            let proximal = Proximal { log_probs: b.log_probs.clone(), weights };
            let stats = ppo.gradients(&valid, &proximal, &rows).unwrap();
            assert!(stats.clip_fraction > 0.0 && stats.clip_fraction < 1.0, "{stats:?}");
            let want = candle_gradients(&ppo, &b, &proximal, &rows);
            for spec in ppo.policy.layout().specs() {
                let (got, want) = (&ppo.grads[spec.range()], &want[spec.range()]);
                let scale = want.iter().fold(1e-3f32, |m, w| m.max(w.abs()));
                for (g, w) in got.iter().zip(want) {
                    assert!((g - w).abs() <= 2e-4 * scale, "{} (points {points}): {g} vs {w}", spec.name);
                }
            }
        }
    }

    #[test]
    fn update_raises_log_prob_of_advantaged_actions() {
        let (mut cfg, dims) = tiny(5);
        cfg.epochs = 4;
        cfg.learning_rate = 1e-3;
        let mut ppo = Ppo::new(cfg, dims, 2);
        let mut b = batch(&ppo, 64, 2, 9);
        // Exact old log-probs (fresh policy); positive advantage on even samples only.
        let features = ppo.policy.object_features(&b.clouds).unwrap();
        let obs = Observations { states: &b.states, features: &features, object: &b.object };
        let log_prob = |ppo: &Ppo| ppo.policy().log_probs(&obs, &b.actions).unwrap();
        ppo.policy.normalizer_mut().update(&b.states).unwrap();
        b.log_probs = log_prob(&ppo);
        b.advantages = (0..64).map(|i| if i % 2 == 0 { 1.0 } else { -1.0 }).collect();
        let before = log_prob(&ppo);
        let pool = unidex_common::policy::math_pool(2).unwrap();
        let first = pool.install(|| ppo.update(&b)).unwrap();
        let mut last = first;
        for _ in 0..5 {
            last = pool.install(|| ppo.update(&b)).unwrap();
        }
        let after = log_prob(&ppo);
        let gain =
            |parity| (0..64).filter(|i| i % 2 == parity).map(|i| after[i] - before[i]).sum::<f32>() / 32.0;
        assert!(gain(0) > 0.05 && gain(1) < -0.05, "advantaged {} others {}", gain(0), gain(1));
        assert!(last.mean.value_loss < first.mean.value_loss, "{first:?} -> {last:?}");
        assert_eq!(ppo.updates(), 6);
    }

    #[test]
    fn the_ratio_starts_at_one_whatever_the_actors_log_probs() {
        let (mut cfg, dims) = tiny(5);
        (cfg.epochs, cfg.minibatches) = (1, 1);
        let pool = unidex_common::policy::math_pool(1).unwrap();
        for shift in [-3.0f32, 3.0] {
            let mut ppo = Ppo::new(cfg.clone(), dims, 4);
            let mut b = batch(&ppo, 32, 2, 3);
            // Actors whose policy (or observation statistics) was far from the learner's.
            b.log_probs.iter_mut().for_each(|l| *l += shift);
            let proximal = ppo.proximal(&b.validate(&ppo.policy).unwrap()).unwrap();
            assert!(proximal.weights.iter().all(|&w| w > 0.0 && w <= cfg.max_behaviour_weight));
            let stats = pool.install(|| ppo.update(&b)).unwrap().mean;
            assert!(stats.kl.abs() < 1e-6 && stats.clip_fraction == 0.0, "shift {shift}: {stats:?}");
            assert!(ppo.lr() >= cfg.learning_rate, "the rate shrank for drift it did not cause");
        }
    }

    #[test]
    fn shared_types_are_send_and_sync() {
        fn check<T: Send + Sync>() {}
        check::<Ppo>();
        check::<ActorCritic>();
    }

    #[test]
    fn kl_schedule() {
        let cfg = PpoConfig::default(); // target 0.016, factor 1.5, clamp [1e-5, 1e-2]
        assert!((adapt_lr(3e-4, 0.05, &cfg) - 2e-4).abs() < 1e-10);
        assert!((adapt_lr(3e-4, 0.001, &cfg) - 4.5e-4).abs() < 1e-10);
        assert_eq!(adapt_lr(3e-4, 0.016, &cfg), 3e-4);
        assert_eq!(adapt_lr(3e-4, 0.0, &cfg), 3e-4, "a zero KL (no change) keeps the rate");
        assert_eq!(adapt_lr(1.2e-5, 1.0, &cfg), 1e-5);
        assert_eq!(adapt_lr(9e-3, 1e-6, &cfg), 1e-2);
        let fixed = PpoConfig { desired_kl: None, ..PpoConfig::default() };
        assert_eq!(adapt_lr(3e-4, 1.0, &fixed), 3e-4);
    }

    #[test]
    fn non_finite_batch_is_refused_untouched() {
        let (cfg, dims) = tiny(5);
        let mut ppo = Ppo::new(cfg, dims, 4);
        let good = batch(&ppo, 16, 2, 1);
        let weights = ppo.policy().params().to_vec();
        for (field, value) in [("advantages", f32::NAN), ("states", f32::INFINITY), ("clouds", f32::NAN)] {
            let mut b = good.clone();
            match field {
                "advantages" => b.advantages[3] = value,
                "states" => b.states[7] = value,
                _ => b.clouds[2] = value,
            }
            match ppo.update(&b) {
                Err(LearnerError::NonFinite { tensor, .. }) => assert_eq!(tensor, field),
                other => panic!("{field}: {other:?}"),
            }
        }
        let mut short = good.clone();
        short.returns.pop();
        assert!(matches!(ppo.update(&short), Err(LearnerError::Policy(PolicyError::Shape { .. }))));
        assert_eq!(ppo.policy().params(), weights.as_slice());
        assert_eq!(ppo.policy().normalizer().count(), 0.0);
        assert_eq!(ppo.updates(), 0);
    }

    #[test]
    fn resume_continues_exactly() {
        let (cfg, dims) = tiny(5);
        let mut a = Ppo::new(cfg.clone(), dims, 6);
        let b1 = batch(&a, 24, 2, 2);
        a.update(&b1).unwrap();
        let (weights, optim) = (a.policy().to_safetensors().unwrap(), a.optimizer_to_safetensors().unwrap());
        let mut b = Ppo::new(cfg, dims, 99);
        b.load_weights(&weights).unwrap();
        b.load_optimizer_safetensors(&optim).unwrap();
        assert_eq!((b.updates(), b.lr()), (a.updates(), a.lr()));
        let b2 = batch(&a, 24, 2, 3);
        let (sa, sb) = (a.update(&b2).unwrap(), b.update(&b2).unwrap());
        assert_eq!(sa, sb);
        assert_eq!(a.policy().params(), b.policy().params());
    }
}

//! N environments stepped in parallel (rayon), with flat f32 arrays for everything a learner
//! reads, and automatic reset at the end of each episode.

use std::sync::Arc;

use rayon::prelude::*;
use unidex_common::env::{EpisodeStats, RewardTerms};
use unidex_common::sim::SimState;

use super::curriculum::Frontier;
use super::grasp_env::{EnvCounters, EpisodeOrigin, GraspEnv, PlacedGoal, StepOutcome};
use super::object_pool::ObjectPool;
use super::{EnvError, EnvParams, HandSetup};

/// What one environment did at the last step, kept while tracing is on (a recorder's input):
/// the state is the one the step ended in, before any automatic reset.
#[derive(Clone, Debug)]
pub struct StepTrace {
    /// The episode the step belongs to.
    pub origin: EpisodeOrigin,
    /// Steps taken in that episode, this one included.
    pub step: u32,
    /// The action row as given.
    pub action: Vec<f32>,
    /// Reward, terms, and the episode's statistics if it ended.
    pub outcome: StepOutcome,
    /// The state after the step.
    pub state: SimState,
}

/// A vector of environments. After [`VecEnv::step`], row `i` of each array belongs to env `i`.
pub struct VecEnv {
    envs: Vec<GraspEnv>,
    hand: Arc<HandSetup>,
    /// N × obs_len observations (after auto-reset: the new episode's first observation).
    observations: Vec<f32>,
    /// N × obs_len: for envs whose episode just ended, the observation it ended in (to
    /// bootstrap from); stale elsewhere.
    final_observations: Vec<f32>,
    /// N rewards of the last step.
    rewards: Vec<f32>,
    /// N × 4 reward terms of the last step (goal, reach, lift, move).
    reward_terms: Vec<f32>,
    /// N flags: the episode ended at the last step (time limit or world failure).
    truncated: Vec<bool>,
    /// Episodes finished since the last [`VecEnv::drain_episodes`].
    finished: Vec<EpisodeStats>,
    /// The last step's traces, one per env, while tracing is on.
    traces: Option<Vec<StepTrace>>,
    /// The start curriculum's state (`EnvParams::curriculum`), shared by all the envs.
    frontier: Option<Frontier>,
}

impl VecEnv {
    /// `n` environments over `pool`, env `i` seeded with `(params.seed, stream i)`, all reset.
    pub fn new(
        n: usize,
        hand: Arc<HandSetup>,
        pool: Arc<ObjectPool>,
        params: EnvParams,
    ) -> Result<Self, EnvError> {
        params.validate()?;
        let frontier = params.curriculum.clone().map(|c| Frontier::new(c, params.hand_clearance));
        let params = Arc::new(params);
        let mut envs: Vec<GraspEnv> = (0..n)
            .map(|i| GraspEnv::new(Arc::clone(&hand), Arc::clone(&pool), Arc::clone(&params), i as u64))
            .collect();
        let obs_len = hand.layout.len();
        let mut observations = vec![0.0; n * obs_len];
        envs.par_iter_mut().zip(observations.par_chunks_mut(obs_len.max(1))).try_for_each(|(env, obs)| {
            env.reset()?;
            env.observe(obs);
            Ok::<_, EnvError>(())
        })?;
        Ok(Self {
            envs,
            hand,
            final_observations: observations.clone(),
            observations,
            rewards: vec![0.0; n],
            reward_terms: vec![0.0; n * RewardTerms::NAMES.len()],
            truncated: vec![false; n],
            finished: Vec::new(),
            traces: None,
            frontier,
        })
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// The hand (and so the observation layout and action length).
    pub fn hand(&self) -> &HandSetup {
        &self.hand
    }

    /// Steps every environment with its row of `actions` (N × actuators), in parallel.
    pub fn step(&mut self, actions: &[f32]) -> Result<(), EnvError> {
        let a_len = self.hand.action_len();
        let o_len = self.hand.layout.len();
        if actions.len() != self.envs.len() * a_len {
            return Err(EnvError::ActionLength { expected: self.envs.len() * a_len, got: actions.len() });
        }
        let tracing = self.traces.is_some();
        let results: Vec<(Option<EpisodeStats>, Option<StepTrace>)> = self
            .envs
            .par_iter_mut()
            .zip(actions.par_chunks(a_len))
            .zip(self.observations.par_chunks_mut(o_len))
            .zip(self.final_observations.par_chunks_mut(o_len))
            .zip(self.rewards.par_iter_mut())
            .zip(self.reward_terms.par_chunks_mut(RewardTerms::NAMES.len()))
            .zip(self.truncated.par_iter_mut())
            .map(|((((((env, action), obs), final_obs), reward), terms), truncated)| {
                let out = env.step(action)?;
                let trace = tracing.then(|| StepTrace {
                    origin: env.origin(),
                    step: env.episode_step(),
                    action: action.to_vec(),
                    outcome: out,
                    state: env.state().clone(),
                });
                *reward = out.reward;
                terms.copy_from_slice(&out.terms.values());
                *truncated = out.truncated;
                if out.truncated {
                    env.observe(final_obs);
                    env.reset()?;
                }
                env.observe(obs);
                Ok((out.episode, trace))
            })
            .collect::<Result<_, EnvError>>()?;
        let (finished, traces): (Vec<_>, Vec<_>) = results.into_iter().unzip();
        let before = self.finished.len();
        self.finished.extend(finished.into_iter().flatten());
        self.advance_curriculum(before);
        if tracing {
            self.traces = Some(traces.into_iter().flatten().collect());
        }
        Ok(())
    }

    /// Counts the episodes finished since index `from` of the finished list that began away
    /// from the goal towards the frontier; when it moves, the following resets of every env
    /// draw under the new one.
    fn advance_curriculum(&mut self, from: usize) {
        let Some(frontier) = self.frontier.as_mut() else { return };
        let mut moved = false;
        for e in self.finished[from..].iter().filter(|e| !e.started_at_goal && !e.sim_failure) {
            moved |= frontier.record(e.start_clearance, e.success);
        }
        if moved {
            let limit = frontier.limit();
            for env in &mut self.envs {
                env.set_start_limit(limit);
            }
            tracing::info!(frontier_m = limit, "start curriculum: the frontier moved out");
        }
    }

    /// Draw every episode from `goals` from now on (see [`GraspEnv::set_placed_goals`]): every
    /// environment starts a new episode at once.
    pub fn set_placed_goals(&mut self, goals: Arc<[PlacedGoal]>) -> Result<(), EnvError> {
        let o_len = self.hand.layout.len();
        self.envs.par_iter_mut().zip(self.observations.par_chunks_mut(o_len.max(1))).try_for_each(
            |(env, obs)| {
                env.set_placed_goals(Some(Arc::clone(&goals)))?;
                env.reset()?;
                env.observe(obs);
                Ok::<_, EnvError>(())
            },
        )
    }

    /// The start curriculum's frontier (m), if the task has one.
    pub fn start_limit(&self) -> Option<f32> {
        self.frontier.as_ref().map(Frontier::limit)
    }

    /// Keep (or stop keeping) a [`StepTrace`] of every env at every step.
    pub fn set_tracing(&mut self, on: bool) {
        self.traces = on.then(Vec::new);
    }

    /// The last step's traces, one per env in env order (empty before the first traced step
    /// or while tracing is off).
    pub fn traces(&self) -> &[StepTrace] {
        self.traces.as_deref().unwrap_or(&[])
    }

    /// N × obs_len current observations.
    pub fn observations(&self) -> &[f32] {
        &self.observations
    }

    /// N × obs_len final observations of the episodes that just ended (rows where
    /// [`VecEnv::truncated`] is set).
    pub fn final_observations(&self) -> &[f32] {
        &self.final_observations
    }

    /// N rewards of the last step.
    pub fn rewards(&self) -> &[f32] {
        &self.rewards
    }

    /// N × 4 reward terms of the last step, in [`unidex_common::env::RewardTerms::NAMES`] order.
    pub fn reward_terms(&self) -> &[f32] {
        &self.reward_terms
    }

    /// N flags: the episode ended at the last step.
    pub fn truncated(&self) -> &[bool] {
        &self.truncated
    }

    /// Takes the statistics of the episodes finished since the last call.
    pub fn drain_episodes(&mut self) -> Vec<EpisodeStats> {
        std::mem::take(&mut self.finished)
    }

    /// Bad input absorbed, summed over the environments.
    pub fn counters(&self) -> EnvCounters {
        let mut total = EnvCounters::default();
        for env in &self.envs {
            total += env.counters();
        }
        total
    }

    /// Environment `i`, to inspect.
    pub fn env(&self, i: usize) -> &GraspEnv {
        &self.envs[i]
    }
}

//! [`EnvRecorder`]: every step of a [`VecEnv`] into a recording — episode starts (origin, object,
//! state), steps (action, reward terms, state), episode ends, and the Foxglove scene and frames.

use std::path::Path;

use nalgebra::{Isometry3, Translation3};
use unidex_common::record::foxglove::{self, FrameTransforms, SceneUpdate, Time};
use unidex_common::record::{
    EnvSetup, EpisodeEnd, EpisodeStart, Pose, RecordError, Recorder, RecordingInfo, StepRecord, Topic,
};

use crate::env::{GraspEnv, VecEnv};

/// Records a [`VecEnv`] (which it switches to tracing). Message times are simulated time:
/// control step `t` of the run is at `t · control_dt`.
pub struct EnvRecorder {
    recorder: Recorder,
    envs: u32,
    step_ns: u64,
    /// Control steps recorded so far.
    t: u64,
    poses: Vec<Isometry3<f32>>,
}

impl EnvRecorder {
    /// Creates `path`, describing the run as `source` with `setup`, and records every env's
    /// first episode start.
    pub fn create(path: &Path, source: &str, setup: EnvSetup, vec: &mut VecEnv) -> Result<Self, RecordError> {
        let step_ns = (f64::from(setup.control_dt) * 1e9).round() as u64;
        let info = RecordingInfo::new(source, Some(setup));
        vec.set_tracing(true);
        let mut me = Self {
            recorder: Recorder::create(path, &info)?,
            envs: vec.len() as u32,
            step_ns,
            t: 0,
            poses: vec![Isometry3::identity(); vec.hand().model.links.len()],
        };
        for i in 0..vec.len() {
            me.episode_start(i as u32, vec.env(i))?;
            me.transforms(i as u32, vec, vec.env(i).state())?;
        }
        Ok(me)
    }

    /// Records the step `vec` just took.
    pub fn record_step(&mut self, vec: &VecEnv) -> Result<(), RecordError> {
        self.t += 1;
        let time = self.t * self.step_ns;
        for (i, trace) in vec.traces().iter().enumerate() {
            let env = i as u32;
            let step = StepRecord {
                env,
                episode: trace.origin.episode,
                step: trace.step,
                action: trace.action.clone(),
                reward: trace.outcome.reward,
                terms: trace.outcome.terms,
                state: trace.state.clone(),
            };
            self.recorder.write_json(Topic::Step, time, &step)?;
            self.transforms(env, vec, &trace.state)?;
            if let Some(stats) = trace.outcome.episode {
                let end = EpisodeEnd { env, episode: trace.origin.episode, stats };
                self.recorder.write_json(Topic::EpisodeEnd, time, &end)?;
                // The env has reset: its next episode starts at this same time.
                self.episode_start(env, vec.env(i))?;
            }
        }
        Ok(())
    }

    /// Finishes the file.
    pub fn finish(self) -> Result<std::path::PathBuf, RecordError> {
        self.recorder.finish()
    }

    fn time(&self) -> Time {
        Time::from_nanos(self.t * self.step_ns)
    }

    fn episode_start(&mut self, env: u32, e: &GraspEnv) -> Result<(), RecordError> {
        let origin = e.origin();
        let start = EpisodeStart {
            env,
            episode: origin.episode,
            seed: e.params().seed,
            stream: origin.stream,
            rng_word_pos: origin.rng_word_pos.to_string(),
            object: e.object().id.clone(),
            object_index: origin.object_index as u32,
            goal: e.goal_override().map(|g| (Pose::from(&g.root_in_object), g.joints.clone())),
            start_limit: origin.start_limit,
            state: e.state().clone(),
        };
        let time_ns = self.t * self.step_ns;
        self.recorder.write_json(Topic::EpisodeStart, time_ns, &start)?;
        let time = self.time();
        let mut entities = vec![
            foxglove::table_entity(env, time),
            foxglove::object_entity(&e.object().mesh, &e.object().id, env, time),
        ];
        entities.extend(foxglove::hand_entities(&e.hand().model, env, time));
        self.recorder.write_json(Topic::Scene, time_ns, &SceneUpdate { deletions: Vec::new(), entities })
    }

    fn transforms(
        &mut self,
        env: u32,
        vec: &VecEnv,
        state: &unidex_common::sim::SimState,
    ) -> Result<(), RecordError> {
        let time = self.time();
        let hand = vec.hand();
        hand.link_poses(&state.root, &state.joints, &mut self.poses);
        let offset = foxglove::env_offset(env, self.envs).cast::<f32>();
        let env_frame = foxglove::env_frame(env);
        let mut transforms = vec![foxglove::transform(
            time,
            "world".into(),
            env_frame.clone(),
            &Isometry3::from_parts(Translation3::from(offset), nalgebra::UnitQuaternion::identity()),
        )];
        transforms.push(foxglove::transform(
            time,
            env_frame.clone(),
            foxglove::frame_in_env(env, "object"),
            &state.object,
        ));
        for (link, p) in hand.model.links.iter().zip(&self.poses) {
            transforms.push(foxglove::transform(
                time,
                env_frame.clone(),
                foxglove::frame_in_env(env, &link.name),
                p,
            ));
        }
        self.recorder.write_json(Topic::Transforms, self.t * self.step_ns, &FrameTransforms { transforms })
    }
}

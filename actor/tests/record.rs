//! Recordings on real rapier worlds: record a rollout, read it back with the mcap crate,
//! re-simulate it bit for bit, notice a changed action, refuse truncated, foreign and
//! other-version files, and check every JSON channel against its own schema.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use unidex_actor::env::{EnvParams, HandSetup, ObjectPool, VecEnv};
use unidex_actor::record::{EnvRecorder, env_setup, goal_at, resimulate};
use unidex_common::env::{ObsConfig, ObsField};
use unidex_common::objects::{DecompositionCache, ObjectParams, bundled_set};
use unidex_common::record::{RecordError, Recorder, Recording, StepRecord, Topic};
use unidex_common::sim::PHYSICS_VERSION;

/// Records `episodes` short random-action episodes on each of two envs into `path`.
fn record(path: &Path, episodes: usize) {
    let manifest = bundled_set();
    let mut entries =
        ObjectPool::select(&manifest, None, &["box".to_owned(), "cylinder".to_owned()], &[0.08]);
    entries.truncate(2);
    let cache = DecompositionCache::user_default();
    let pool = Arc::new(ObjectPool::prepare(&entries, &ObjectParams::default(), &cache, &|| {}).unwrap());
    let params = EnvParams { episode_steps: 15, seed: 3, ..EnvParams::default() };
    let hand = Arc::new(HandSetup::shadow_hand(&ObsConfig::default()).unwrap());
    let mut env = VecEnv::new(2, Arc::clone(&hand), Arc::clone(&pool), params.clone()).unwrap();
    let setup = env_setup(&params, None, &pool);
    let mut recorder = EnvRecorder::create(path, "test", setup, &mut env).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut actions = vec![0.0f32; 2 * hand.action_len()];
    for _ in 0..15 * episodes {
        actions.iter_mut().for_each(|a| *a = rng.random_range(-1.0..1.0));
        env.step(&actions).unwrap();
        recorder.record_step(&env).unwrap();
    }
    recorder.finish().unwrap();
}

#[test]
fn a_recording_reads_back_and_resimulates_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("r.mcap");
    record(&path, 2);

    // Read back with the mcap crate itself: every topic present, steps counted.
    let bytes = std::fs::read(&path).unwrap();
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        *counts.entry(m.unwrap().channel.topic.clone()).or_default() += 1;
    }
    assert_eq!(counts[Topic::Step.name()], 2 * 2 * 15, "{counts:?}");
    assert_eq!(counts[Topic::EpisodeEnd.name()], 2 * 2);
    assert_eq!(counts[Topic::EpisodeStart.name()], 2 * 3, "two envs, two episodes each, plus the next reset");
    assert_eq!(counts[Topic::Transforms.name()], 2 * (2 * 15 + 1));
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    assert!(summary.chunk_indexes.iter().all(|c| c.compression == "zstd"));

    let rec = Recording::open(&path).unwrap();
    let r = resimulate(&rec, None).unwrap();
    assert!(r.bit_exact, "{r:?}");
    assert_eq!((r.episodes, r.steps, r.mismatched_episodes), (6, 60, 0));
    let one = resimulate(&rec, Some(1)).unwrap();
    assert_eq!((one.episodes, one.steps, one.bit_exact), (1, 15, true));
}

#[test]
fn a_changed_action_is_named_at_its_step() {
    let dir = tempfile::tempdir().unwrap();
    let (path, changed) = (dir.path().join("r.mcap"), dir.path().join("changed.mcap"));
    record(&path, 1);
    // Copy the recording with one finger action of env 1 at step 7 swung to the other end.
    let rec = Recording::open(&path).unwrap();
    let mut out = Recorder::create(&changed, rec.info()).unwrap();
    for m in rec.messages().unwrap() {
        let m = m.unwrap();
        let topic = Topic::from_name(&m.topic).unwrap();
        if topic == Topic::Step {
            let mut s: StepRecord = rec.decode(&m).unwrap();
            if (s.env, s.step) == (1, 7) {
                s.action[8] = if s.action[8] > 0.0 { -1.0 } else { 1.0 };
            }
            out.write_json(topic, m.log_time, &s).unwrap();
        } else {
            out.write_bytes(topic, m.log_time, &m.data).unwrap();
        }
    }
    out.finish().unwrap();
    let r = resimulate(&Recording::open(&changed).unwrap(), None).unwrap();
    assert!(!r.bit_exact);
    assert_eq!(r.mismatched_episodes, 1, "{r:?}");
    let m = r.first_mismatch.unwrap();
    // The recorded action itself was re-run, so the first difference is in what it caused.
    assert_eq!((m.env, m.episode, m.step), (1, 0, 7), "{m:?}");
    assert!(
        m.field.starts_with("state.") || m.field.starts_with("reward") || m.field.starts_with("terms"),
        "{m:?}"
    );
}

/// A recording simulated by another physics version, or by one before versions, is refused
/// for re-simulation with both versions named.
#[test]
fn another_physics_version_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("r.mcap");
    record(&path, 1);
    let rec = Recording::open(&path).unwrap();
    assert_eq!(rec.info().env.as_ref().unwrap().physics_version, Some(PHYSICS_VERSION));
    for (name, version, said) in [("old.mcap", Some(0), "physics version 0"), ("none.mcap", None, "predates")]
    {
        let copy = dir.path().join(name);
        let mut info = rec.info().clone();
        info.env.as_mut().unwrap().physics_version = version;
        let mut out = Recorder::create(&copy, &info).unwrap();
        for m in rec.messages().unwrap() {
            let m = m.unwrap();
            out.write_bytes(Topic::from_name(&m.topic).unwrap(), m.log_time, &m.data).unwrap();
        }
        out.finish().unwrap();
        let err = resimulate(&Recording::open(&copy).unwrap(), None).expect_err("refused").to_string();
        assert!(err.contains(said) && err.contains(&format!("version {PHYSICS_VERSION}")), "{err}");
        assert!(err.contains(name), "the file is named: {err}");
    }
}

#[test]
fn truncated_foreign_and_other_version_files_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("r.mcap");
    record(&path, 1);
    let bytes = std::fs::read(&path).unwrap();

    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let err = Recording::open(&cut).err().expect("a truncated file is refused");
    assert!(matches!(err, RecordError::Truncated { .. }), "{err}");
    assert!(err.to_string().contains("cut.mcap") && err.to_string().contains("truncated"), "{err}");

    let garbage = dir.path().join("garbage.mcap");
    std::fs::write(&garbage, b"not an mcap file at all").unwrap();
    assert!(Recording::open(&garbage).err().unwrap().to_string().contains("garbage.mcap"));

    // A valid MCAP file from elsewhere, and one claiming another recording version.
    let write = |name: &str, metadata: Option<(&str, &str)>| {
        let p = dir.path().join(name);
        let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&p).unwrap())).unwrap();
        if let Some((k, v)) = metadata {
            let metadata = BTreeMap::from([(k.to_owned(), v.to_owned())]);
            w.write_metadata(&mcap::records::Metadata { name: "unidex.recording".into(), metadata }).unwrap();
        }
        w.finish().unwrap();
        p
    };
    let err = Recording::open(&write("foreign.mcap", None)).err().unwrap();
    assert!(matches!(err, RecordError::Foreign { .. }), "{err}");
    let err = Recording::open(&write("v2.mcap", Some(("recording_version", "2")))).err().unwrap();
    assert!(err.to_string().contains("recording version 2"), "{err}");
}

#[test]
fn every_json_channel_decodes_with_its_schema() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("r.mcap");
    record(&path, 1);
    let rec = Recording::open(&path).unwrap();
    let mut validators = BTreeMap::new();
    for c in rec.channels().unwrap() {
        let (name, encoding, data) = c.schema.clone().expect("JSON channels carry a schema");
        assert_eq!((c.message_encoding.as_str(), encoding.as_str()), ("json", "jsonschema"), "{}", c.topic);
        let schema: serde_json::Value = serde_json::from_slice(&data).unwrap();
        validators.insert(c.topic.clone(), (name, jsonschema::validator_for(&schema).unwrap()));
    }
    assert_eq!(validators[Topic::Scene.name()].0, "foxglove.SceneUpdate");
    assert_eq!(validators[Topic::Transforms.name()].0, "foxglove.FrameTransforms");
    let mut checked = 0;
    for m in rec.messages().unwrap() {
        let m = m.unwrap();
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        let (name, validator) = &validators[&m.topic];
        if let Err(e) = validator.validate(&v) {
            panic!("{} message {} does not fit {name}: {e}", m.topic, m.index);
        }
        checked += 1;
    }
    assert!(checked > 30);
    // The schemas do constrain: a frame transform without its rotation is refused.
    let bad = serde_json::json!({"transforms": [{"timestamp": {"sec": 0, "nsec": 0},
        "parent_frame_id": "world", "child_frame_id": "x", "translation": {"x": 0, "y": 0, "z": 0}}]});
    assert!(!validators[Topic::Transforms.name()].1.is_valid(&bad));
}

#[test]
fn a_recorded_hand_state_becomes_every_episodes_goal() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("r.mcap");
    record(&path, 1);
    let rec = Recording::open(&path).unwrap();
    let goal = goal_at(&rec, 1, 9).unwrap();

    // The hand as recorded at that step, in the object's frame then.
    let step = rec
        .decode_all::<StepRecord>(Topic::Step)
        .unwrap()
        .into_iter()
        .find(|s| (s.env, s.episode, s.step) == (1, 0, 9))
        .unwrap();
    assert_eq!(goal.joints, step.state.joints);
    let distance = (step.state.root.translation.vector - step.state.object.translation.vector).norm();
    assert!((goal.root_in_object.translation.vector.norm() - distance).abs() < 1e-5);
    assert!(goal_at(&rec, 9, 1).unwrap_err().to_string().contains("no episode 9"));
    assert!(goal_at(&rec, 0, 999).unwrap_err().to_string().contains("no step 999"));

    // Every episode of an environment given it as its fixed goal observes those joints.
    let hand = Arc::new(HandSetup::shadow_hand(&ObsConfig::default()).unwrap());
    let manifest = bundled_set();
    let mut entries = ObjectPool::select(&manifest, None, &["box".to_owned()], &[0.08]);
    entries.truncate(1);
    let pool = Arc::new(
        ObjectPool::prepare(&entries, &ObjectParams::default(), &DecompositionCache::user_default(), &|| {})
            .unwrap(),
    );
    let params = EnvParams { episode_steps: 3, goal: Some(goal.clone()), ..EnvParams::default() };
    let mut env = VecEnv::new(1, Arc::clone(&hand), Arc::clone(&pool), params.clone()).unwrap();
    let goal_joints = hand.layout.range(ObsField::GoalJoints);
    for _ in 0..2 {
        assert_eq!(&env.observations()[goal_joints.clone()], goal.joints.as_slice());
        for _ in 0..3 {
            env.step(&vec![0.0; hand.action_len()]).unwrap();
        }
    }
    let short = unidex_common::env::Goal { joints: vec![0.0; 3], ..goal };
    let err = VecEnv::new(1, hand, pool, EnvParams { goal: Some(short), ..params }).err().unwrap();
    assert!(err.to_string().contains("the goal has 3 joint angles"), "{err}");
}

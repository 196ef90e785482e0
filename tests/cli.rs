//! End-to-end: the real `unidex` binary, as a user or a script runs it.

use std::process::{Command, Output};

use serde_json::Value;

fn unidex(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_unidex")).args(args).output().expect("the unidex binary runs")
}

/// Runs a command that must succeed and print JSON on stdout.
fn json(args: &[&str]) -> Value {
    let out = unidex(args);
    assert!(out.status.success(), "unidex {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!("unidex {args:?}: stdout is not JSON ({e}): {}", String::from_utf8_lossy(&out.stdout))
    })
}

/// Runs a command that must fail; returns what it printed (stdout, then stderr).
fn failure(args: &[&str]) -> String {
    let out = unidex(args);
    assert_eq!(out.status.code(), Some(1), "unidex {args:?} should fail with exit code 1");
    format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr))
}

#[test]
fn hand_info_lists_joints_and_actuators() {
    let v = json(&["hand", "info", "--json"]);
    let joints = v["joints"].as_array().unwrap();
    let actuators = v["actuators"].as_array().unwrap();
    assert_eq!(joints.len(), 22);
    assert_eq!(actuators.len(), 24);
    assert_eq!(joints[0]["name"], "FFJ3");
    assert_eq!(joints[0]["parent"], "palm");
    assert_eq!(joints[0]["axis"], serde_json::json!([0.0, 1.0, 0.0]));
    assert_eq!(joints[0]["lower"], -0.349);
    assert_eq!(joints[3]["mimic"]["joint"], "FFJ1");
    assert_eq!(actuators[0]["name"], "root_x");
    assert_eq!(actuators.iter().filter(|a| a["kind"] == "joint").count(), 18);
    // The human table works too.
    let out = unidex(&["hand", "info"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("THJ4"));
}

#[test]
fn hand_fk_prints_world_poses_and_tips() {
    let v = json(&["hand", "fk", "--joints", "FFJ2=1.5707963267948966", "--json"]);
    let ff: Vec<f64> = serde_json::from_value(v["tips"]["ff"].clone()).unwrap();
    for (got, want) in ff.iter().zip([0.033, -0.096, 0.095]) {
        assert!((got - want).abs() < 1e-9, "ff tip {ff:?}");
    }
    assert_eq!(v["links"]["palm"]["quat"], serde_json::json!([1.0, 0.0, 0.0, 0.0]));
    assert_eq!(v["links"].as_object().unwrap().len(), 23);
    // A root pose moves the palm; --coupled derives J0 from J1.
    let v =
        json(&["hand", "fk", "--root", "0.1,0,0.2,1,0,0,0", "--joints", "MFJ1=0.5", "--coupled", "--json"]);
    assert_eq!(v["links"]["palm"]["pos"], serde_json::json!([0.1, 0.0, 0.2]));
    let q = &v["links"]["mfdistal"]["quat"];
    let angle = 2.0 * q[1].as_f64().unwrap().atan2(q[0].as_f64().unwrap());
    assert!((angle - 0.5 * 2.14).abs() < 1e-9, "mfdistal turned by J1 + 1.14·J1, got {angle}");
}

#[test]
fn hand_fk_refuses_bad_input() {
    let e = failure(&["hand", "fk", "--joints", "FFJ9=0.1"]);
    assert!(e.contains("FFJ9") && e.contains("unknown joint"), "{e}");
    let e = failure(&["hand", "fk", "--joints", "FFJ3=abc"]);
    assert!(e.contains("FFJ3"), "{e}");
    let e = failure(&["hand", "fk", "--root", "0,0,0,0,0,0,0"]);
    assert!(e.contains("--root"), "{e}");
}

#[test]
fn a_broken_user_urdf_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("my_hand.urdf");
    std::fs::write(&path, r#"<robot name="x"><link name="a"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/></joint></robot>"#).unwrap();
    let e = failure(&["hand", "info", "--urdf", path.to_str().unwrap()]);
    assert!(
        e.contains("my_hand.urdf") && e.contains(r#"joint "j""#) && e.contains(r#"child link "b""#),
        "{e}"
    );
}

#[test]
fn bench_prints_json_figures() {
    let v = json(&["bench", "fk", "--batch", "64", "--samples", "1", "--sample-ms", "1", "--threads", "1"]);
    assert_eq!(v["batch"], 64);
    assert!(v["cpu_f32_hand_states_per_sec"].as_f64().unwrap() > 0.0);
    let v = json(&["bench", "sdf", "--batch", "2", "--points", "64", "--samples", "1", "--sample-ms", "1"]);
    assert!(v["cpu_f32_point_evals_per_sec"].as_f64().unwrap() > 0.0);
}

#[test]
fn objects_list_export_import_round_trip() {
    let list = json(&["objects", "list", "--json"]);
    let entries = list.as_array().unwrap();
    let categories: std::collections::BTreeSet<&str> =
        entries.iter().map(|e| e["category"].as_str().unwrap()).collect();
    assert!(categories.len() >= 15, "at least 15 procedural categories, got {categories:?}");
    for key in ["id", "category", "split", "scale"] {
        assert!(entries.iter().all(|e| !e[key].is_null()), "every entry has {key}");
    }
    let held_out = json(&["objects", "list", "--split", "unseen_category", "--json"]);
    assert!(held_out.as_array().unwrap().iter().all(|e| e["split"] == "unseen_category"));
    assert!(!held_out.as_array().unwrap().is_empty());

    // Export one object and import it back as a user's mesh folder.
    let dir = tempfile::tempdir().unwrap();
    let mugs = dir.path().join("mugs");
    std::fs::create_dir(&mugs).unwrap();
    let id = entries.iter().find(|e| e["category"] == "mug").unwrap()["id"].as_str().unwrap().to_owned();
    let out = mugs.join("mine.obj");
    let status = unidex(&["objects", "export", &id, "--out", out.to_str().unwrap()]);
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let report = json(&["objects", "import", dir.path().to_str().unwrap(), "--json"]);
    assert_eq!(report["files"], 1, "{report}");
    let manifest = dir.path().join("manifest.json");
    let imported = json(&["objects", "list", "--manifest", manifest.to_str().unwrap(), "--json"]);
    let imported = imported.as_array().unwrap();
    assert_eq!(imported.len(), 5, "one object at the five scales");
    assert!(imported.iter().all(|e| e["category"] == "mugs"));

    // A broken mesh is refused with its file named, and no manifest is written.
    let bad = tempfile::tempdir().unwrap();
    std::fs::create_dir(bad.path().join("junk")).unwrap();
    std::fs::write(bad.path().join("junk/empty.obj"), "v 0 0 0\nv 1 0 0\n").unwrap();
    let e = failure(&["objects", "import", bad.path().to_str().unwrap()]);
    assert!(e.contains("empty.obj"), "{e}");
    assert!(!bad.path().join("manifest.json").exists());
    let e = failure(&["objects", "export", "no-such-object", "--out", "/tmp/x.obj"]);
    assert!(e.contains("no-such-object"), "{e}");
}

#[test]
fn env_rollout_and_bench_report_json() {
    let cache = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_unidex"))
            .args(args)
            .env("UNIDEX_CACHE", cache.path())
            .output()
            .expect("the unidex binary runs");
        assert!(out.status.success(), "unidex {args:?}: {}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice::<Value>(&out.stdout).expect("JSON on stdout")
    };
    let v = run(&[
        "env",
        "rollout",
        "--policy",
        "scripted",
        "--episodes",
        "2",
        "--envs",
        "2",
        "--category",
        "box",
        "--scale",
        "0.08",
        "--max-objects",
        "1",
        "--json",
    ]);
    assert_eq!(v["episodes"], 2);
    let rate = v["success_rate"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&rate));
    assert!(v["mean_return"].as_f64().unwrap().is_finite());
    for term in ["goal", "reach", "lift", "move"] {
        assert!(v["reward_terms"][term].is_number(), "{term} reported");
    }
    // Impulse joints give a little under any load, and the scripted grasp squeezes.
    let separation = v["max_joint_separation_m"].as_f64().unwrap();
    assert!(separation > 0.0 && separation < 0.05, "{v}");
    assert!(v["max_limit_excess_rad"].as_f64().unwrap() >= 0.0, "{v}");
    let v = run(&["env", "bench", "--envs", "1", "--steps", "30", "--json"]);
    assert!(v["env_steps_per_sec"].as_f64().unwrap() > 0.0);
    assert!(cache.path().join("decomposition").exists(), "decompositions are cached where UNIDEX_CACHE says");
    let e = failure(&["env", "rollout", "--category", "no_such_category"]);
    assert!(e.contains("no object matches"), "{e}");
}

#[test]
fn env_rollout_records_and_replay_resimulates_and_exports() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("rollout.mcap");
    let f = file.to_str().unwrap();
    let base = ["env", "rollout", "--episodes", "2", "--envs", "2", "--category", "box", "--scale", "0.08"];
    let rollout = json(&[&base[..], &["--max-objects", "1", "--record", f, "--json"]].concat());
    let replay = json(&["replay", f, "--resimulate", "--json"]);
    assert_eq!(replay["bit_exact"], true, "{replay}");
    assert_eq!(replay["episodes"], 2);
    assert_eq!(replay["success_rate"], rollout["success_rate"], "the summary is the rollout's: {replay}");
    assert_eq!(replay["messages"]["/unidex/step"], 2 * 200);
    let export = dir.path().join("csv");
    let v = json(&["replay", f, "--episode", "1", "--export", export.to_str().unwrap(), "--json"]);
    assert_eq!(v["exported"].as_array().unwrap().len(), 1);
    let csv = std::fs::read_to_string(export.join("episode-0001.csv")).unwrap();
    assert!(csv.starts_with("step,reward,r_goal") && csv.lines().count() == 201, "{}", &csv[..200]);

    // A truncated file: exit 1, the file and the problem named.
    let bytes = std::fs::read(&file).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() - 100]).unwrap();
    let said = failure(&["replay", cut.to_str().unwrap()]);
    assert!(said.contains("cut.mcap") && said.contains("truncated"), "{said}");
}

#[test]
fn train_runs_learner_and_actor_in_one_process() {
    // A run directory of its own, not one under the working directory (the source tree).
    let dir = tempfile::tempdir().unwrap();
    let out = unidex(&[
        "train",
        "--checkpoint-dir",
        dir.path().to_str().unwrap(),
        "--preset",
        "smoke",
        "--envs",
        "4",
        "--max-updates",
        "3",
        "--category",
        "box",
        "--scale",
        "0.10",
        "--max-objects",
        "1",
        "--json",
    ]);
    assert!(out.status.success(), "train failed: {}", String::from_utf8_lossy(&out.stderr));
    let updates: Vec<Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not a metrics line ({e}): {l}")))
        .collect();
    assert_eq!(updates.last().unwrap()["updates"], 3, "{updates:?}");
    for m in &updates {
        assert_eq!(m["schema"], "unidex.metrics");
        assert_eq!(m["actors"], 1);
        for field in ["fps", "kl", "entropy", "lr", "env_steps"] {
            assert!(m[field].is_number(), "{field} in {m}");
        }
    }
}

#[test]
fn evaluation_environments_report_apart_and_a_checkpoint_rolls_out() {
    let dir = tempfile::tempdir().unwrap();
    let params = dir.path().join("task.json");
    std::fs::write(&params, r#"{"episode_steps": 8}"#).unwrap();
    let ckpt = dir.path().join("ckpt");
    let (params, ckpt) = (params.to_str().unwrap(), ckpt.to_str().unwrap());
    let objects = ["--category", "box", "--scale", "0.10", "--max-objects", "1", "--params", params];
    let mut args =
        vec!["train", "--preset", "smoke", "--envs", "2", "--eval-envs", "3", "--max-updates", "3"];
    args.extend(["--checkpoint-dir", ckpt, "--json"]);
    args.extend(objects);
    let out = unidex(&args);
    assert!(out.status.success(), "train failed: {}", String::from_utf8_lossy(&out.stderr));
    let updates: Vec<Value> =
        String::from_utf8_lossy(&out.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(updates.last().unwrap()["updates"], 3, "{updates:?}");
    // An update is 64 samples: 4 chunks of 8 steps × 2 training environments, in which the 3
    // evaluation environments finish 3 episodes of 8 steps per chunk; none of theirs is a sample.
    for m in &updates {
        assert_eq!((m["episodes"].as_u64(), m["eval_episodes"].as_u64()), (Some(8), Some(12)), "{m}");
        let rate = m["eval_success_rate"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&rate), "{m}");
    }
    assert_eq!(updates.last().unwrap()["env_steps"], 3 * 64);
    // The run directory has the metrics, the curve and the summary beside the checkpoint, and
    // the closing summary names it and the command that evaluates it.
    let kept = std::fs::read_to_string(dir.path().join("ckpt/metrics.jsonl")).unwrap();
    assert_eq!(kept.lines().count(), 3, "{kept}");
    assert!(std::fs::metadata(dir.path().join("ckpt/curve.png")).unwrap().len() > 1000);
    let summary: Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("ckpt/summary.json")).unwrap()).unwrap();
    assert_eq!((summary["updates"].as_u64(), summary["env_steps"].as_u64()), (Some(3), Some(3 * 64)));
    let stderr = String::from_utf8_lossy(&out.stderr);
    let evaluate = summary["evaluate"].as_str().unwrap();
    assert!(evaluate.contains(&format!("--checkpoint {ckpt}")) && evaluate.contains("--max-objects 1"));
    assert!(stderr.contains("trained 3 updates") && stderr.contains(evaluate), "{stderr}");

    // The checkpoint acts again, by its mean or by samples, on the task it learned.
    for stochastic in [false, true] {
        let mut args = vec!["env", "rollout", "--policy", "checkpoint", "--checkpoint", ckpt];
        args.extend(["--episodes", "2", "--envs", "2", "--json"]);
        args.extend(objects);
        if stochastic {
            args.push("--stochastic");
        }
        let v = json(&args);
        assert_eq!((v["policy"].as_str(), v["episodes"].as_u64()), (Some("checkpoint"), Some(2)), "{v}");
        assert_eq!(v["stochastic"], stochastic, "{v}");
        assert!((0.0..=1.0).contains(&v["success_rate"].as_f64().unwrap()), "{v}");
    }
    let missing = dir.path().join("nowhere");
    let said =
        failure(&["env", "rollout", "--policy", "checkpoint", "--checkpoint", missing.to_str().unwrap()]);
    assert!(said.contains("nowhere") && said.contains("state.json"), "{said}");
    let out = unidex(&["env", "rollout", "--policy", "checkpoint"]);
    assert_eq!(out.status.code(), Some(2), "a checkpoint policy without --checkpoint is a usage error");
    let out = unidex(&["env", "rollout", "--stochastic"]);
    assert_eq!(out.status.code(), Some(2), "--stochastic without a checkpoint is a usage error");
}

#[test]
fn train_writes_a_run_directory_without_being_asked() {
    let dir = tempfile::tempdir().unwrap();
    let args = ["train", "--preset", "smoke", "--envs", "2", "--max-updates", "1"];
    let objects = ["--category", "box", "--scale", "0.10", "--max-objects", "1"];
    let out = Command::new(env!("CARGO_BIN_EXE_unidex"))
        .args(args.iter().chain(&objects))
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "train failed: {}", String::from_utf8_lossy(&out.stderr));
    let runs: Vec<_> =
        std::fs::read_dir(dir.path().join("runs")).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(runs.len(), 1, "{runs:?}");
    let name = runs[0].file_name().unwrap().to_string_lossy().into_owned();
    assert!(name.starts_with("local__smoke__0__"), "{name}");
    for file in ["weights.safetensors", "state.json", "metrics.jsonl", "curve.png", "summary.json"] {
        assert!(runs[0].join(file).exists(), "{file} missing from {name}");
    }
    assert!(String::from_utf8_lossy(&out.stderr).contains(&format!("runs/{name}")));
    // A resume must name the run it continues.
    let out = Command::new(env!("CARGO_BIN_EXE_unidex"))
        .args(args.iter().chain(&objects).chain(&["--resume"]))
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--checkpoint-dir"));
}

#[test]
fn plot_draws_the_learning_curve_and_names_a_bad_line() {
    use unidex_common::msg::Metrics;
    let dir = tempfile::tempdir().unwrap();
    // Four updates as `unidex train --json` prints them; episodes end in every other one.
    let lines: Vec<String> = (1..=4u64)
        .map(|i| {
            let mut m = Metrics::new("t");
            (m.wall_s, m.version, m.updates, m.env_steps) = (30.0 * i as f64, i, i, 2048 * i);
            m.success_rate = (i % 2 == 0).then_some(0.2 * i as f64);
            m.episode_return = m.success_rate.map(|s| -100.0 + 50.0 * s);
            for (term, v) in [("goal", -0.7), ("reach", -0.4), ("lift", 0.01), ("move", -0.6)] {
                m.reward_terms.insert(term.into(), v + 0.01 * i as f64);
            }
            m.entropy = 28.0 - 0.1 * i as f64;
            String::from_utf8(m.encode()).unwrap()
        })
        .collect();
    // A run still writing the file: its last line is cut short, and skipped.
    let metrics = dir.path().join("metrics.jsonl");
    std::fs::write(&metrics, format!("{}\n{}", lines.join("\n"), &lines[0][..40])).unwrap();
    let png = dir.path().join("curve.png");
    let out =
        unidex(&["plot", metrics.to_str().unwrap(), "--out", png.to_str().unwrap(), "--title", "smoke"]);
    assert!(out.status.success(), "plot failed: {}", String::from_utf8_lossy(&out.stderr));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "a PNG signature");
    // IHDR, the first chunk, holds the width and height: `cmd::plot::{WIDTH, HEIGHT}`.
    let size = |at: usize| u32::from_be_bytes(bytes[at..at + 4].try_into().unwrap());
    assert_eq!((&bytes[12..16], size(16), size(20)), (&b"IHDR"[..], 1400, 1600));
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(left.len(), 2, "no temporary file left beside the PNG: {left:?}");

    // A malformed line in the middle: exit 1, the file and the line named, no PNG written.
    let bad = dir.path().join("bad.jsonl");
    std::fs::write(&bad, format!("{}\n{{\"schema\": \"unidex.metr\n{}\n", lines[0], lines[1])).unwrap();
    let png = dir.path().join("bad.png");
    let said = failure(&["plot", bad.to_str().unwrap(), "--out", png.to_str().unwrap()]);
    assert!(said.contains("bad.jsonl") && said.contains("line 2"), "{said}");
    assert!(!png.exists(), "nothing written for a refused file");
}

/// A small synthesis dataset (one box at 0.06, four grasps), made afresh once per test run
/// for the tests that read one; it stays in the target directory.
fn box_dataset() -> &'static str {
    static DATASET: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    DATASET.get_or_init(|| {
        let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
            .join(format!("cli-box-dataset-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let out = dir.to_str().unwrap();
        let synth =
            ["synth", "--category", "box", "--instances", "1", "--scale", "0.06", "--per-object", "4"];
        let summary = json(&[&synth[..], &["--out", out, "--json", "--log", "warn"]].concat());
        assert!(summary["valid"].as_u64().unwrap() > 0, "the tests need a valid grasp: {summary}");
        out.to_owned()
    })
}

/// `env rollout --policy replay-goal` executes a dataset's valid grasps; it refuses a selection
/// the dataset has no valid grasp of, and `--goals` without the policy.
#[test]
fn replay_goal_executes_a_datasets_valid_grasps() {
    let goals = box_dataset();
    let rollout = ["env", "rollout", "--policy", "replay-goal", "--goals", goals, "--episodes", "2"];
    let v = json(&[&rollout[..], &["--category", "box", "--scale", "0.06", "--json"]].concat());
    assert_eq!((v["episodes"].as_u64(), v["policy"].as_str()), (Some(2), Some("replay-goal")), "{v}");
    assert!((0.0..=1.0).contains(&v["success_rate"].as_f64().unwrap()), "{v}");
    assert!(v["max_joint_separation_m"].as_f64().unwrap() > 0.0, "{v}");
    let per_object = v["per_object"].as_object().unwrap();
    let played: u64 = per_object.values().map(|o| o["episodes"].as_u64().unwrap()).sum();
    assert!(per_object.keys().all(|id| id.starts_with("box-")) && played == 2, "{v}");
    // Each failed episode is put down to one phase.
    let failed: u64 = v["lost_in"]["failed"].as_object().unwrap().values().map(|n| n.as_u64().unwrap()).sum();
    assert_eq!(failed, (2.0 * (1.0 - v["success_rate"].as_f64().unwrap())).round() as u64, "{v}");
    let said = failure(&[&rollout[..], &["--category", "cylinder"]].concat());
    assert!(said.contains("has no valid grasp"), "{said}");
    let said = failure(&["env", "rollout", "--policy", "scripted", "--goals", goals, "--episodes", "1"]);
    assert!(said.contains("--goals goes with --policy replay-goal"), "{said}");
}

#[test]
fn the_proposer_trains_on_a_synthesised_dataset_resumes_and_samples() {
    let data = box_dataset();
    let dir = tempfile::tempdir().unwrap();
    let models = dir.path().to_str().unwrap();
    let train = [
        "proposer",
        "train",
        "--data",
        data,
        "--out",
        models,
        "--preset",
        "smoke",
        "--checkpoint-every",
        "2",
    ];
    let v = json(&[&train[..], &["--max-steps", "4", "--json", "--log", "warn"]].concat());
    let r = &v["models"]["ipdf"];
    assert_eq!((r["steps"].as_u64(), r["resumed_from"].as_u64()), (Some(4), Some(0)), "{v}");
    assert!(
        r["train_log_likelihood"].as_f64().unwrap().is_finite() && r["final_loss"].as_f64().unwrap() > 0.0,
        "{v}"
    );
    assert!(
        dir.path().join("ipdf.safetensors").is_file() && dir.path().join("ipdf.adam.safetensors").is_file()
    );
    let v = json(&[&train[..], &["--max-steps", "6", "--json", "--log", "warn"]].concat());
    let r = &v["models"]["ipdf"];
    assert_eq!((r["steps"].as_u64(), r["resumed_from"].as_u64()), (Some(6), Some(4)), "{v}");

    // Rotations alone while only GraspIPDF is trained; whole grasps once GraspGlow is.
    let sample =
        ["proposer", "sample", "--models", models, "--data", data, "--object", "box-000-s0.06", "--k", "8"];
    let v = json(&[&sample[..], &["--json"]].concat());
    assert_eq!(v["grasps"].as_array().unwrap().len(), 8, "{v}");
    assert!(v["grasps"][0].get("joints").is_none(), "no GraspGlow yet: {v}");
    let v = json(&[&train[..], &["--model", "glow", "--max-steps", "3", "--json", "--log", "warn"]].concat());
    assert_eq!(v["models"]["glow"]["steps"].as_u64(), Some(3), "{v}");
    let v = json(&[&sample[..], &["--json"]].concat());
    let grasps = v["grasps"].as_array().unwrap();
    assert_eq!(grasps.len(), 8, "{v}");
    for g in grasps {
        let q: Vec<f64> = g["rotation"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        assert!((q.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-4, "{g}");
        let widths = (g["translation"].as_array().unwrap().len(), g["joints"].as_array().unwrap().len());
        assert_eq!(widths, (3, 22), "{g}");
        assert!(g["log_prob"].as_f64().unwrap().is_finite(), "{g}");
    }
    let said = failure(&[&sample[..4], &["--data", data, "--object", "mug-000-s0.06"]].concat());
    assert!(said.contains("mug-000-s0.06") && said.contains("no valid grasps"), "{said}");
    let said = failure(&[&train[..], &["--model", "contact"]].concat());
    assert!(said.contains("ContactNet is not built yet"), "{said}");
}

#[test]
fn synth_writes_the_documented_dataset_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("grasps");
    let out_arg = out.to_str().unwrap();
    let args = [
        "synth",
        "--category",
        "box",
        "--instances",
        "1",
        "--scale",
        "0.06",
        "--per-object",
        "2",
        "--steps",
        "300",
        "--out",
        out_arg,
        "--json",
        "--log",
        "warn",
    ];
    let summary = json(&args);
    assert_eq!((summary["optimised"].as_u64(), summary["objects_synthesised"].as_u64()), (Some(2), Some(1)));
    let valid = summary["valid"].as_u64().unwrap();
    assert_eq!(summary["valid_fraction"].as_f64(), Some(valid as f64 / 2.0));
    assert_eq!(summary["per_category"]["box"]["optimised"].as_u64(), Some(2));
    assert_eq!(summary["q1"]["count"].as_u64(), Some(2));
    for term in ["fc", "dis", "pen", "tpen", "joints", "spen", "hpen"] {
        assert!(summary["energy_terms_mean"][term].as_f64().is_some_and(f64::is_finite), "{term}: {summary}");
    }

    // The file opens as plain safetensors with the documented tensors.
    let file = out.join("box-000-s0.06.safetensors");
    let bytes = std::fs::read(&file).unwrap();
    let tensors = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    for (name, shape) in [
        ("translation", vec![2, 3]),
        ("rotation", vec![2, 4]),
        ("joints", vec![2, 22]),
        ("object_pose", vec![2, 7]),
        ("valid", vec![2]),
        ("held", vec![2]),
        ("touching", vec![2, 6]),
        ("q1", vec![2]),
        ("penetration", vec![2]),
        ("table_penetration", vec![2]),
        ("displacement", vec![2, 6]),
        ("energy", vec![2, 7]),
    ] {
        let t = tensors.tensor(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(t.shape(), shape.as_slice(), "{name}");
    }
    let valid_flags = tensors.tensor("valid").unwrap();
    assert_eq!(valid_flags.data().iter().map(|&b| u64::from(b)).sum::<u64>(), valid);
    let manifest: Value = serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    assert!(manifest.to_string().contains("box-000-s0.06"), "{manifest}");

    // A rerun finds the object done; another configuration into the same directory is refused
    // with the file named, and the file is left as it was.
    let again = json(&args);
    assert_eq!(
        (again["objects_skipped"].as_u64(), again["this_run"]["optimised"].as_u64()),
        (Some(1), Some(0))
    );
    let mut other = args;
    other[10] = "400";
    let said = failure(&other);
    assert!(said.contains("box-000-s0.06.safetensors"), "{said}");
    // So is another preset, and an unknown one is named.
    let said = failure(&[&args[..], &["--preset", "enveloping"]].concat());
    assert!(said.contains("box-000-s0.06.safetensors"), "{said}");
    let said = failure(&[&args[..], &["--preset", "huge"]].concat());
    assert!(said.contains("\"huge\"") && said.contains("enveloping"), "{said}");
    assert_eq!(std::fs::read(&file).unwrap(), bytes, "the finished file is untouched");
}

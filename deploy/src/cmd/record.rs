//! `unidex record` (a run's topics into MCAP) and `unidex replay` (a recording read back,
//! summarised, re-simulated, exported).

use std::collections::{BTreeMap, HashSet};
use std::io::Write;
use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::{Context, anyhow};
use serde_json::json;
use unidex_actor::record::resimulate;
use unidex_common::env::{EpisodeStats, RewardTerms};
use unidex_common::msg::{Keys, Metrics, RolloutChunk, WeightsMsg};
use unidex_common::record::{EpisodeEnd, Pose, Recorder, Recording, RecordingInfo, StepRecord, Topic};
use zenoh::Wait;

use super::roles::{NetArgs, stop_on_signal};

/// `unidex record`.
pub fn record(run: &str, net: &NetArgs, out: &Path, count: Option<u64>) -> anyhow::Result<()> {
    let keys = Keys::new(run)?;
    let stop = stop_on_signal()?;
    let session = net.open()?;
    let everything = session.declare_subscriber(keys.everything()).wait().map_err(|e| anyhow!(e))?;
    let info = RecordingInfo::new(&format!("unidex record --run {run}"), None);
    let mut recorder = Recorder::create(out, &info)?;
    tracing::info!(run, out = %out.display(), "recording; SIGINT or SIGTERM finishes the file");
    let (weights_key, metrics_key, rollouts) = (keys.weights(), keys.metrics(), keys.all_rollouts());
    let rollouts_prefix = rollouts.trim_end_matches('*');
    let mut versions = HashSet::new();
    let (mut written, mut refused) = (0u64, 0u64);
    while !stop.load(Ordering::Relaxed) && count.is_none_or(|c| written < c) {
        let Ok(Some(sample)) = everything.recv_timeout(Duration::from_millis(200)) else { continue };
        let key = sample.key_expr().as_str();
        let bytes = sample.payload().to_bytes();
        let now = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
        // Only what decodes is recorded: a recording replays what the run's roles accepted.
        let topic = if key == weights_key {
            WeightsMsg::decode(&bytes).map(|w| versions.insert(w.version).then_some(Topic::Weights))
        } else if key == metrics_key {
            Metrics::decode(&bytes).map(|_| Some(Topic::Metrics))
        } else if key.starts_with(rollouts_prefix) {
            RolloutChunk::decode(&bytes).map(|_| Some(Topic::Rollouts))
        } else {
            Ok(None)
        };
        match topic {
            Ok(Some(topic)) => {
                recorder.write_bytes(topic, now, &bytes)?;
                written += 1;
            }
            Ok(None) => {}
            Err(e) => {
                refused += 1;
                tracing::warn!(key, refused, "not recorded: {e}");
            }
        }
    }
    let path = recorder.finish()?;
    tracing::info!(written, refused, weights_versions = versions.len(), path = %path.display(), "recording finished");
    session.close().wait().map_err(|e| anyhow!(e))?;
    Ok(())
}

/// `unidex replay --goal-at STEP`: the recorded hand at that step as a goal, JSON on stdout.
pub fn print_goal(file: &Path, episode: usize, step: u32) -> anyhow::Result<()> {
    let rec = Recording::open(file)?;
    let goal = unidex_actor::record::goal_at(&rec, episode, step)?;
    println!("{}", serde_json::to_string_pretty(&goal)?);
    Ok(())
}

/// `unidex replay`: exit code 0, 1 on an error (refused file), 3 when re-simulation differs
/// (2 is clap's usage error).
pub fn replay(
    file: &Path,
    resim: bool,
    episode: Option<usize>,
    export: Option<&Path>,
    json_out: bool,
) -> ExitCode {
    match replay_inner(file, resim, episode, export, json_out) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(3),
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// The summary (and re-simulation); `Ok(false)` when re-simulation found a difference.
fn replay_inner(
    file: &Path,
    resim: bool,
    episode: Option<usize>,
    export: Option<&Path>,
    json_out: bool,
) -> anyhow::Result<bool> {
    let rec = Recording::open(file)?;
    let mut per_topic: BTreeMap<String, u64> = BTreeMap::new();
    let (mut ends, mut chunk_episodes, mut weights, mut last_metrics) =
        (Vec::new(), Vec::new(), Vec::new(), None);
    for m in rec.messages()? {
        let m = m?;
        *per_topic.entry(m.topic.clone()).or_default() += 1;
        match Topic::from_name(&m.topic) {
            Some(Topic::EpisodeEnd) => ends.push(rec.decode::<EpisodeEnd>(&m)?),
            Some(Topic::Rollouts) => {
                let chunk = RolloutChunk::decode(&m.data)
                    .with_context(|| format!("{}: message {}", file.display(), m.index))?;
                chunk_episodes.extend(chunk.episodes);
            }
            Some(Topic::Weights) => {
                weights.push(
                    WeightsMsg::decode(&m.data)
                        .with_context(|| format!("{}: message {}", file.display(), m.index))?
                        .version,
                );
            }
            Some(Topic::Metrics) => last_metrics = Some(rec.decode::<serde_json::Value>(&m)?),
            _ => {}
        }
    }
    // Episodes: those the file records step by step, else those the run's chunks summarise.
    let episodes: Vec<EpisodeStats> =
        if ends.is_empty() { chunk_episodes } else { ends.iter().map(|e| e.stats).collect() };
    let n = episodes.len().max(1) as f32;
    let mut summary = json!({
        "file": file.display().to_string(),
        "recording_version": rec.info().recording_version,
        "source": rec.info().source,
        "messages": per_topic,
        "episodes": episodes.len(),
        "success_rate": (!episodes.is_empty()).then(|| episodes.iter().filter(|e| e.success).count() as f32 / n),
        "mean_return": (!episodes.is_empty()).then(|| episodes.iter().map(|e| e.episode_return).sum::<f32>() / n),
        "reward_terms": EpisodeStats::mean_terms(&episodes),
        "weights_versions": weights,
        "last_metrics": last_metrics,
    });
    if let Some(dir) = export {
        let files = export_csv(&rec, dir, episode)?;
        summary["exported"] = json!(files);
    }
    let mut exact = true;
    if resim {
        let bar = indicatif::ProgressBar::new_spinner().with_message("re-simulating");
        bar.enable_steady_tick(Duration::from_millis(200));
        let r = resimulate(&rec, episode)?;
        bar.finish_and_clear();
        exact = r.bit_exact;
        summary["resimulation"] = serde_json::to_value(&r)?;
        summary["bit_exact"] = json!(r.bit_exact);
    }
    if json_out {
        println!("{summary}");
    } else {
        println!("{} ({})", file.display(), rec.info().source);
        for (topic, k) in &per_topic {
            println!("  {topic}: {k} messages");
        }
        println!(
            "  {} episodes, success rate {:.2}, mean return {:.2}",
            episodes.len(),
            summary["success_rate"].as_f64().unwrap_or(0.0),
            summary["mean_return"].as_f64().unwrap_or(0.0)
        );
        if let Some(r) = summary.get("resimulation") {
            match &r["first_mismatch"] {
                serde_json::Value::Null => println!(
                    "  re-simulation: bit-exact over {} episodes, {} steps",
                    r["episodes"], r["steps"]
                ),
                m => println!(
                    "  re-simulation DIFFERS in {} of {} episodes; first: env {} episode {} step {}: {} recorded {} re-simulated {}",
                    r["mismatched_episodes"],
                    r["episodes"],
                    m["env"],
                    m["episode"],
                    m["step"],
                    m["field"],
                    m["recorded"],
                    m["resimulated"]
                ),
            }
        }
    }
    Ok(exact)
}

/// One CSV per episode (`episode-<k>.csv`): step, reward, terms, root and object poses, joints.
fn export_csv(rec: &Recording, dir: &Path, only: Option<usize>) -> anyhow::Result<Vec<String>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let starts: Vec<unidex_common::record::EpisodeStart> = rec.decode_all(Topic::EpisodeStart)?;
    let mut files = Vec::new();
    let mut writers = BTreeMap::new();
    for (k, s) in starts.iter().enumerate().filter(|(k, _)| only.is_none_or(|o| o == *k)) {
        let path = dir.join(format!("episode-{k:04}.csv"));
        let mut w = std::io::BufWriter::new(
            std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?,
        );
        let terms: String = RewardTerms::NAMES.iter().map(|name| format!(",r_{name}")).collect();
        let joints: String = (0..s.state.joints.len()).map(|j| format!(",q{j}")).collect();
        writeln!(
            w,
            "step,reward{terms},root_x,root_y,root_z,root_qw,root_qx,root_qy,root_qz,object_x,object_y,object_z,object_qw,object_qx,object_qy,object_qz{joints}"
        )?;
        files.push(path.display().to_string());
        writers.insert((s.env, s.episode), w);
    }
    for m in rec.messages()? {
        let m = m?;
        if m.topic != Topic::Step.name() {
            continue;
        }
        let step: StepRecord = rec.decode(&m)?;
        let Some(w) = writers.get_mut(&(step.env, step.episode)) else { continue };
        let s = &step.state;
        let (root, object) = (Pose::from(&s.root), Pose::from(&s.object));
        let nums = std::iter::once(step.reward)
            .chain(step.terms.values())
            .chain(root.translation)
            .chain(root.rotation)
            .chain(object.translation)
            .chain(object.rotation)
            .chain(s.joints.iter().copied());
        let row: String = nums.map(|x| format!(",{x}")).collect();
        writeln!(w, "{}{row}", step.step)?;
    }
    for (_, mut w) in writers {
        w.flush()?;
    }
    Ok(files)
}

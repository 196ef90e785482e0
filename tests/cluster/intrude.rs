//! `cluster intrude`: what a stranger, or a broken or misused member, sends to a run, from a
//! host of its own. Run by the harness inside the intruder's namespace; it reports on stderr
//! what happened (`connected`, `refused: …`, `published …`, `received …`).

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::anyhow;
use unidex_common::msg::{Array, Envelope, Keys, SCHEMA_VERSION};
use zenoh::Wait;
use zenoh::sample::Locality;

/// The three kinds of bad message, per key.
pub const KINDS: [&str; 3] = ["foreign", "corrupt", "old-schema"];

/// What the intruder does.
#[derive(clap::Args, Debug)]
pub struct Intrusion {
    #[arg(long)]
    run: String,
    #[arg(long)]
    connect: String,
    /// Its zenoh configuration (the credentials it has, if any).
    #[arg(long)]
    zenoh_config: Option<PathBuf>,
    /// The keys to publish each of [`KINDS`] on: `rollouts`, `weights`, `metrics`.
    #[arg(long, value_delimiter = ',')]
    publish: Vec<String>,
    /// Subscribe to the run's weights and metrics for this many seconds and count what comes.
    #[arg(long, default_value_t = 0.0)]
    listen_s: f64,
}

/// Connects (or reports that it was refused), publishes, listens.
pub fn run(i: &Intrusion) -> anyhow::Result<()> {
    let keys = Keys::new(&i.run)?;
    let mut config = match &i.zenoh_config {
        Some(path) => zenoh::Config::from_file(path).map_err(|e| anyhow!("{}: {e}", path.display()))?,
        None => zenoh::Config::default(),
    };
    for (key, value) in [
        ("mode", "\"client\"".to_owned()),
        ("scouting/multicast/enabled", "false".to_owned()),
        ("connect/endpoints", format!("[\"{}\"]", i.connect)),
        // Give up rather than retry: a refusal is the answer.
        ("connect/timeout_ms", "5000".to_owned()),
        ("connect/exit_on_failure", "true".to_owned()),
    ] {
        config.insert_json5(key, &value).map_err(|e| anyhow!("zenoh {key}: {e}"))?;
    }
    let session = match zenoh::open(config).wait() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("refused: {e}");
            return Ok(());
        }
    };
    eprintln!("connected");
    let subs = if i.listen_s > 0.0 {
        // What others publish: its own puts are delivered to it without the router.
        let remote = |key: String| {
            session.declare_subscriber(key).allowed_origin(Locality::Remote).wait().map_err(|e| anyhow!(e))
        };
        let (weights, metrics) = (remote(keys.weights())?, remote(keys.metrics())?);
        Some((weights, metrics))
    } else {
        None
    };
    // Let the subscriptions of the run reach this session first.
    std::thread::sleep(Duration::from_secs(2));
    for target in &i.publish {
        let (key, schema, json) = match target.as_str() {
            "rollouts" => (keys.rollouts("intruder")?, "unidex.rollout", false),
            "weights" => (keys.weights(), "unidex.weights", false),
            "metrics" => (keys.metrics(), "unidex.metrics", true),
            other => anyhow::bail!("no key {other:?} to publish on"),
        };
        for kind in KINDS {
            session.put(&key, message(kind, schema, json)?).wait().map_err(|e| anyhow!(e))?;
            eprintln!("published {kind} on {key}");
        }
    }
    if let Some((weights, metrics)) = subs {
        std::thread::sleep(Duration::from_secs_f64(i.listen_s));
        eprintln!("received {} on {}", weights.drain().count(), keys.weights());
        eprintln!("received {} on {}", metrics.drain().count(), keys.metrics());
    }
    // Queued puts go out before the session closes.
    std::thread::sleep(Duration::from_secs(1));
    session.close().wait().map_err(|e| anyhow!(e))?;
    Ok(())
}

/// A message of `kind` for a key whose messages are `schema` (JSON or safetensors).
fn message(kind: &str, schema: &str, json: bool) -> anyhow::Result<Vec<u8>> {
    // Older than any version a reader still takes (metrics read version 2 too).
    let old = (SCHEMA_VERSION - 2).to_string();
    Ok(match (kind, json) {
        ("foreign", _) => br#"{"schema":"someone.else","schema_version":1}"#.to_vec(),
        // A message cut off in the middle, as a killed writer leaves it.
        ("corrupt", false) => {
            let whole = Envelope::new("unidex.rollout")
                .field("actor", "intruder")
                .array("obs", Array::F32 { shape: vec![64, 64], data: vec![0.5; 64 * 64] })
                .encode()?;
            whole[..whole.len() / 2].to_vec()
        }
        ("corrupt", true) => b"{\"schema\":\"unidex.metrics\",\"schema_ver".to_vec(),
        ("old-schema", true) => format!(r#"{{"schema":"{schema}","schema_version":{old}}}"#).into_bytes(),
        ("old-schema", false) => {
            let meta: HashMap<String, String> =
                [("schema".to_owned(), schema.to_owned()), ("schema_version".to_owned(), old)].into();
            safetensors::serialize(Vec::<(&str, safetensors::tensor::TensorView)>::new(), Some(meta))?
        }
        _ => anyhow::bail!("unknown kind {kind}"),
    })
}

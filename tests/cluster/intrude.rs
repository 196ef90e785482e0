//! `cluster intrude`: what a foreign or broken writer sends, published on every key of a run
//! from a host of its own. Run by the harness inside the intruder's namespace.

use std::collections::HashMap;

use anyhow::anyhow;
use unidex_common::msg::{Array, Envelope, Keys, SCHEMA_VERSION};
use zenoh::Wait;

/// The three kinds of bad message, per key.
pub const KINDS: [&str; 3] = ["foreign", "corrupt", "old-schema"];

/// Publishes each of [`KINDS`] on the run's `rollouts/<intruder>`, `weights` and `metrics`
/// keys through a client session to `connect`.
pub fn run(run: &str, connect: &str) -> anyhow::Result<()> {
    let keys = Keys::new(run)?;
    let mut config = zenoh::Config::default();
    for (key, value) in [
        ("mode", "\"client\"".to_owned()),
        ("scouting/multicast/enabled", "false".to_owned()),
        ("connect/endpoints", format!("[\"{connect}\"]")),
    ] {
        config.insert_json5(key, &value).map_err(|e| anyhow!("zenoh {key}: {e}"))?;
    }
    let session = zenoh::open(config).wait().map_err(|e| anyhow!(e))?;
    let targets = [
        (keys.rollouts("intruder")?, "unidex.rollout", false),
        (keys.weights(), "unidex.weights", false),
        (keys.metrics(), "unidex.metrics", true),
    ];
    // Let the subscriptions of the run reach this session first.
    std::thread::sleep(std::time::Duration::from_secs(2));
    for (key, schema, json) in &targets {
        for kind in KINDS {
            let bytes = message(kind, schema, *json)?;
            session.put(key, bytes).wait().map_err(|e| anyhow!(e))?;
            eprintln!("published {kind} on {key}");
        }
    }
    // Queued puts go out before the session closes.
    std::thread::sleep(std::time::Duration::from_secs(1));
    session.close().wait().map_err(|e| anyhow!(e))?;
    Ok(())
}

/// A message of `kind` for a key whose messages are `schema` (JSON or safetensors).
fn message(kind: &str, schema: &str, json: bool) -> anyhow::Result<Vec<u8>> {
    let old = (SCHEMA_VERSION - 1).to_string();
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

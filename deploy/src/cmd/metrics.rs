//! `unidex metrics`: a live table of a run's metrics, as JSON lines or into a CSV file.

use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use unidex_common::msg::{Keys, Metrics};
use zenoh::Wait;

use super::roles::NetArgs;

/// How one cell of a row is written.
type Cell = fn(&Metrics) -> String;

/// The table's columns: header and cell.
const COLUMNS: [(&str, Cell); 12] = [
    ("version", |m| m.version.to_string()),
    ("env_steps", |m| m.env_steps.to_string()),
    ("fps", |m| format!("{:.0}", m.fps)),
    ("actors", |m| m.actors.to_string()),
    ("success", |m| m.success_rate.map_or("-".into(), |s| format!("{s:.3}"))),
    ("eval_success", |m| m.eval_success_rate.map_or("-".into(), |s| format!("{s:.3}"))),
    ("return", |m| m.episode_return.map_or("-".into(), |r| format!("{r:.2}"))),
    ("policy_loss", |m| format!("{:.4}", m.losses.policy)),
    ("value_loss", |m| format!("{:.4}", m.losses.value)),
    ("kl", |m| format!("{:.4}", m.kl)),
    ("entropy", |m| format!("{:.3}", m.entropy)),
    ("lr", |m| format!("{:.2e}", m.lr)),
];

/// Prints every metrics message of `run` until `count` were shown or `timeout` passed without
/// one (either absent: until interrupted).
pub fn run(
    run: &str,
    net: &NetArgs,
    json: bool,
    csv: Option<&PathBuf>,
    count: Option<u64>,
    timeout: Option<f64>,
) -> anyhow::Result<()> {
    let keys = Keys::new(run)?;
    let session = net.open()?;
    let sub = session.declare_subscriber(keys.metrics()).wait().map_err(|e| anyhow!(e))?;
    let mut csv = match csv {
        Some(path) => {
            let mut f =
                std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
            let header: Vec<&str> = COLUMNS.iter().map(|(h, _)| *h).collect();
            writeln!(f, "{}", header.join(",")).with_context(|| format!("writing {}", path.display()))?;
            Some((path, f))
        }
        None => None,
    };
    if !json {
        println!("{}", COLUMNS.iter().map(|(h, _)| format!("{h:>11}")).collect::<String>());
    }
    let mut shown = 0u64;
    let mut refused = 0u64;
    let mut last = Instant::now();
    while count.is_none_or(|c| shown < c) {
        if timeout.is_some_and(|t| last.elapsed() > Duration::from_secs_f64(t)) {
            anyhow::bail!("no metrics on {} for {} s", keys.metrics(), timeout.unwrap_or_default());
        }
        let Ok(Some(sample)) = sub.recv_timeout(Duration::from_millis(200)) else { continue };
        let m = match Metrics::decode(&sample.payload().to_bytes()) {
            Ok(m) => m,
            Err(e) => {
                refused += 1;
                tracing::warn!(refused, "refused a metrics message: {e}");
                continue;
            }
        };
        last = Instant::now();
        shown += 1;
        let cells: Vec<String> = COLUMNS.iter().map(|(_, cell)| cell(&m)).collect();
        let row = if json {
            String::from_utf8_lossy(&m.encode()).into_owned()
        } else {
            cells.iter().map(|c| format!("{c:>11}")).collect::<String>()
        };
        // A reader that went away (`| head`) ends the command quietly: it holds zenoh links,
        // so SIGPIPE stays ignored and the closed pipe shows up here instead.
        match writeln!(std::io::stdout(), "{row}") {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => break,
            other => other.context("writing to stdout")?,
        }
        if let Some((path, f)) = &mut csv {
            writeln!(f, "{}", cells.join(",")).with_context(|| format!("writing {}", path.display()))?;
        }
    }
    session.close().wait().map_err(|e| anyhow!(e))?;
    Ok(())
}

//! The run as a user sees it: `unidex metrics --json` on the monitor host, every line kept
//! with the time it arrived.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use serde_json::Value;

use crate::hosts::Host;

/// One metrics message and when it arrived.
#[derive(Clone, Debug)]
pub struct Seen {
    /// Arrival.
    pub at: Instant,
    /// Arrival by the wall clock, to set beside the times in the roles' logs.
    pub wall: std::time::SystemTime,
    /// The message.
    pub m: Value,
}

impl Seen {
    /// A message with no fields: every counter 0, as a fresh learner's start.
    pub fn empty() -> Self {
        Self { at: Instant::now(), wall: std::time::SystemTime::now(), m: Value::Null }
    }

    /// An unsigned field (0 if absent).
    pub fn u(&self, key: &str) -> u64 {
        self.m[key].as_u64().unwrap_or(0)
    }

    /// Chunks the learner took from `actor`.
    pub fn chunks_of(&self, actor: &str) -> u64 {
        self.m["chunks_by_actor"][actor].as_u64().unwrap_or(0)
    }
}

/// The metrics subscriber.
pub struct Watch {
    child: Child,
    seen: Arc<Mutex<Vec<Seen>>>,
}

impl Watch {
    /// Starts `argv` (a `unidex metrics … --json` command) in `host`'s namespace.
    pub fn start(host: &Host, argv: &[String], log: &std::path::Path) -> anyhow::Result<Self> {
        let err = std::fs::File::create(log).with_context(|| format!("creating {}", log.display()))?;
        let mut child = Command::new("ip")
            .args(["netns", "exec", &host.ns])
            .args(argv)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(err)
            .env("NO_COLOR", "1")
            .spawn()
            .context("starting the metrics monitor")?;
        let out = child.stdout.take().context("the monitor's stdout")?;
        let seen = Arc::new(Mutex::new(Vec::new()));
        let sink = Arc::clone(&seen);
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                if let Ok(m) = serde_json::from_str::<Value>(&line) {
                    sink.lock().expect("not poisoned").push(Seen {
                        at: Instant::now(),
                        wall: std::time::SystemTime::now(),
                        m,
                    });
                }
            }
        });
        Ok(Self { child, seen })
    }

    /// Every message so far.
    pub fn all(&self) -> Vec<Seen> {
        self.seen.lock().expect("not poisoned").clone()
    }

    /// The newest message.
    pub fn last(&self) -> Option<Seen> {
        self.seen.lock().expect("not poisoned").last().cloned()
    }

    /// The first message at or after `since` that `ok` accepts, waiting up to `timeout`.
    pub fn wait(
        &self,
        since: Instant,
        timeout: Duration,
        what: &str,
        ok: impl Fn(&Seen) -> bool,
    ) -> anyhow::Result<Seen> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(s) = self.all().into_iter().find(|s| s.at >= since && ok(s)) {
                return Ok(s);
            }
            anyhow::ensure!(Instant::now() < deadline, "no metrics with {what} within {timeout:?}");
            anyhow::ensure!(!crate::stopping(), "interrupted");
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// The longest time between two messages after `since` (and from the last one to now).
    pub fn longest_gap(&self, since: Instant) -> Duration {
        let times: Vec<Instant> = self.all().iter().map(|s| s.at).filter(|&t| t >= since).collect();
        let mut gap = Duration::ZERO;
        let mut prev = since;
        for t in times.into_iter().chain([Instant::now()]) {
            gap = gap.max(t - prev);
            prev = t;
        }
        gap
    }
}

impl Drop for Watch {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

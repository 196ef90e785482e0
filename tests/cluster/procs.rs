//! The roles' processes: each started inside a host's namespace with its output in a log
//! file the harness reads as it grows. Dropping one kills it.

use std::fs::File;
use std::io::{BufRead, BufReader, Seek, SeekFrom};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;

use crate::hosts::Host;

/// A role's process.
pub struct Proc {
    /// What the harness calls it (`actor1-1`).
    pub name: String,
    child: Child,
    log: PathBuf,
    /// Killed by the harness (not crashed).
    pub killed: bool,
    /// How far the log was read, and the lines read so far, each with when it was first seen.
    read: u64,
    lines: Vec<(Instant, String)>,
}

impl Proc {
    /// Starts `argv` in `host`'s namespace, stdout and stderr into `logs/<name>.log`.
    pub fn start(host: &Host, name: &str, argv: &[String], logs: &Path) -> anyhow::Result<Self> {
        let log = logs.join(format!("{name}.log"));
        let out = File::create(&log).with_context(|| format!("creating {}", log.display()))?;
        tracing::info!(host = %host.name, "{name}: {}", argv.join(" "));
        let child = Command::new("ip")
            .args(["netns", "exec", &host.ns])
            .args(argv)
            .stdin(Stdio::null())
            .stdout(out.try_clone()?)
            .stderr(out)
            .env("NO_COLOR", "1")
            // The lines the load scenarios time the weights' broadcast with.
            .env("RUST_LOG", "info,zenoh=warn,unidex_actor::worker=debug,unidex_learner::trainer=debug")
            // Its own process group: a Ctrl-C at the terminal reaches the harness, which
            // then stops every role itself.
            .process_group(0)
            .spawn()
            .with_context(|| format!("starting {name}"))?;
        Ok(Self { name: name.to_owned(), child, log, killed: false, read: 0, lines: Vec::new() })
    }

    /// `kill -9`.
    pub fn kill(&mut self) {
        self.killed = true;
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Whether it is still running.
    pub fn alive(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }

    /// How it ended (`None` while it runs): its exit code or the signal that killed it.
    pub fn ended(&mut self) -> Option<String> {
        use std::os::unix::process::ExitStatusExt;
        let status = self.child.try_wait().ok()??;
        Some(match (status.code(), status.signal()) {
            (Some(code), _) => format!("exit code {code}"),
            (None, Some(signal)) => format!("signal {signal}"),
            _ => status.to_string(),
        })
    }

    /// Every log line so far, each with the time the harness first saw it (the log is polled
    /// every 50 ms, which bounds the error of every time taken from it).
    pub fn lines(&mut self) -> &[(Instant, String)] {
        if let Ok(mut f) = File::open(&self.log)
            && f.seek(SeekFrom::Start(self.read)).is_ok()
        {
            let now = Instant::now();
            let mut reader = BufReader::new(f);
            let mut line = String::new();
            // Only whole lines: a line still being written is read next time.
            while reader.read_line(&mut line).is_ok_and(|n| n > 0) && line.ends_with('\n') {
                self.read += line.len() as u64;
                self.lines.push((now, line.trim_end().to_owned()));
                line.clear();
            }
        }
        &self.lines
    }

    /// The first log line containing `what`, waiting up to `timeout`.
    pub fn wait_line(&mut self, what: &str, timeout: Duration) -> anyhow::Result<(Instant, String)> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(found) = self.lines().iter().find(|(_, l)| l.contains(what)) {
                return Ok(found.clone());
            }
            anyhow::ensure!(
                Instant::now() < deadline,
                "{}: no log line with {what:?} within {timeout:?}",
                self.name
            );
            anyhow::ensure!(
                self.alive(),
                "{}: exited before logging {what:?} (see {})",
                self.name,
                self.log.display()
            );
            anyhow::ensure!(!crate::stopping(), "interrupted");
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// How many log lines contain `what`.
    pub fn count(&mut self, what: &str) -> usize {
        self.lines().iter().filter(|(_, l)| l.contains(what)).count()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
    }
}

/// When a role logged `line`: the RFC 3339 time that begins every line of its log.
pub fn logged_at(line: &str) -> Option<std::time::SystemTime> {
    humantime::parse_rfc3339_weak(line.split_whitespace().next()?.trim_end_matches('Z')).ok()
}

/// The number after `key=` in a log line (`share=0.25` → 0.25).
pub fn field_f64(line: &str, key: &str) -> Option<f64> {
    let at = line.find(&format!(" {key}="))? + key.len() + 2;
    line[at..].split(|c: char| !(c.is_ascii_digit() || matches!(c, '.' | '-' | 'e'))).next()?.parse().ok()
}

/// The whole number after `key=` in a log line (`version=12` → 12).
pub fn field(line: &str, key: &str) -> Option<u64> {
    field_f64(line, key).filter(|v| v.fract() == 0.0 && *v >= 0.0).map(|v| v as u64)
}

//! The cluster harness (`deploy/cluster/run`, and a test of `cargo test`): a cluster of network namespaces on one Linux machine — a router, a
//! learner, three actor hosts, an intruder and a monitor, each with its own address on one
//! bridge — whose roles are started with the commands of `deploy/systemd/` (the ones
//! `deploy/README.md` gives), and the faults real clusters see injected one scenario at a
//! time. See `deploy/cluster/README.md`. Where namespaces cannot be made (no root, no user
//! namespaces), it says so and passes without running: that is a machine's limit, not a
//! result.
//!
//! | module | what |
//! |---|---|
//! | `hosts.rs` | namespaces, veth links, link cuts and `tc netem` |
//! | `units.rs` | the launch plan read from the systemd units |
//! | `procs.rs` | role processes and their logs |
//! | `watch.rs` | the run's metrics as `unidex metrics --json` shows them |
//! | `scenarios.rs` | the faults and what must hold after each |
//! | `intrude.rs` | foreign, corrupt and old-schema messages from another host |

mod hosts;
mod intrude;
mod procs;
mod scenarios;
mod units;
mod watch;

use std::os::fd::AsRawFd;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};

/// The fault-injection harness of a unidex cluster. Needs iproute2 and tc, and root or user
/// namespaces (it then runs itself under `unshare -rnm`).
#[derive(Parser)]
#[command(name = "cluster", ignore_errors = true)]
struct Cli {
    /// `cargo test` filters: the harness runs only if one of them is part of "cluster".
    filters: Vec<String>,
    #[command(subcommand)]
    command: Option<Command>,
    /// A scenario (`actor-kill`, `link-cut`, `lossy-link`, `router-restart`,
    /// `learner-restart`, `bad-messages`, `no-credentials`), `all` of those, or the load
    /// measurements: `load-cpu`, `load-paper`, or `load` for both.
    #[arg(long, default_value = "all")]
    scenario: String,
    /// One JSON object per scenario on stdout.
    #[arg(long)]
    json: bool,
    /// The `unidex` binary [default: the one cargo built with this harness].
    #[arg(long)]
    unidex: Option<PathBuf>,
    /// Logs and state go here, a folder per scenario [default: a new temporary folder].
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Subcommand)]
enum Command {
    /// Connect to a run as a stranger or a misused member, publish bad messages, listen
    /// (what the intruder host runs).
    Intrude(intrude::Intrusion),
}

static STOP: AtomicBool = AtomicBool::new(false);

/// Whether Ctrl-C or SIGTERM asked the harness to stop (it then tears everything down).
pub fn stopping() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// Set in the copy of the harness that runs inside `unshare -rnm`.
const UNSHARED: &str = "UNIDEX_CLUSTER_UNSHARED";

fn main() -> ExitCode {
    use std::io::IsTerminal;
    let ansi = std::io::stderr().is_terminal();
    tracing_subscriber::fmt().with_writer(std::io::stderr).with_ansi(ansi).with_target(false).init();
    let cli = Cli::parse();
    if !cli.filters.is_empty() && !cli.filters.iter().any(|f| "cluster".contains(f.as_str())) {
        return ExitCode::SUCCESS;
    }
    if cli.command.is_none() {
        match can_make_namespaces() {
            Ok(true) => {}
            Ok(false) => return unshared(),
            Err(why) => {
                println!("cluster: skipped, this machine cannot make network namespaces: {why:#}");
                return ExitCode::SUCCESS;
            }
        }
    }
    match run(cli) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<bool> {
    if let Some(Command::Intrude(i)) = cli.command {
        intrude::run(&i)?;
        return Ok(true);
    }
    let names: Vec<&'static str> = match cli.scenario.as_str() {
        "all" => scenarios::NAMES.to_vec(),
        "load" => scenarios::LOADS.to_vec(),
        one => match scenarios::NAMES.iter().chain(&scenarios::LOADS).find(|n| **n == one) {
            Some(n) => vec![*n],
            None => bail!(
                "no scenario {one:?}; they are {}, {} (or all, load)",
                scenarios::NAMES.join(", "),
                scenarios::LOADS.join(", ")
            ),
        },
    };
    ctrlc::set_handler(|| STOP.store(true, Ordering::Relaxed)).context("installing the signal handler")?;
    let harness = std::env::current_exe().context("finding this binary")?;
    let unidex = cli.unidex.unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_unidex")));
    anyhow::ensure!(unidex.is_file(), "{}: no unidex binary (build it, or give --unidex)", unidex.display());
    let deploy = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let systemd = deploy.join("systemd");
    let plan = scenarios::Plan {
        unidex,
        harness,
        out: match cli.out {
            Some(p) => p,
            None => tempfile::Builder::new().prefix("unidex-cluster-").tempdir()?.keep(),
        },
        router: units::Unit::read(&systemd, "unidex-router.service")?,
        learner: units::Unit::read(&systemd, "unidex-learner.service")?,
        actor: units::Unit::read(&systemd, "unidex-actor@.service")?,
    };
    units::check_readme(&deploy.join("README.md"), &[&plan.router, &plan.learner, &plan.actor])?;
    // Inside `unshare -rnm` the namespaces are this process's own: no other harness sees them.
    let _lock = if std::env::var_os(UNSHARED).is_none() { Some(lock()?) } else { None };
    hosts::remove_leftovers()?;
    tracing::info!(out = %plan.out.display(), "logs and state");
    let mut all_passed = true;
    for name in names {
        if stopping() {
            bail!("interrupted");
        }
        tracing::info!("scenario {name}");
        let o = scenarios::run(&plan, name);
        all_passed &= o.passed;
        if cli.json {
            println!("{}", serde_json::to_string(&o)?);
        } else {
            println!(
                "{:<16} {}  training_continued={} duplicate_steps={} partial_chunks_used={} recovery_s={:.2}",
                o.scenario,
                if o.passed { "passed" } else { "FAILED" },
                o.training_continued,
                o.duplicate_steps,
                o.partial_chunks_used,
                o.recovery_s
            );
            for (k, v) in &o.details {
                println!("{:<16}   {k}: {v}", "");
            }
        }
    }
    Ok(all_passed)
}

/// `Ok(true)` where this process may make namespaces itself (root), `Ok(false)` where user
/// namespaces let a copy of it do so, the reason where neither.
fn can_make_namespaces() -> anyhow::Result<bool> {
    for tool in ["ip", "tc"] {
        let found = std::process::Command::new(tool).arg("-V").output().is_ok_and(|o| o.status.success());
        anyhow::ensure!(found, "`{tool}` (iproute2) is not installed");
    }
    // SAFETY: geteuid(2) has no preconditions.
    if unsafe { libc::geteuid() } == 0 {
        let probe = format!("{}probe", hosts::PREFIX);
        let made = std::process::Command::new("ip").args(["netns", "add", &probe]).output()?;
        let _ = std::process::Command::new("ip").args(["netns", "del", &probe]).output();
        anyhow::ensure!(
            made.status.success(),
            "`ip netns add`: {}",
            String::from_utf8_lossy(&made.stderr).trim()
        );
        return Ok(true);
    }
    anyhow::ensure!(std::env::var_os(UNSHARED).is_none(), "inside `unshare -rnm` and still not root");
    let userns = std::process::Command::new("unshare").args(["-rnm", "true"]).output();
    anyhow::ensure!(
        userns.is_ok_and(|o| o.status.success()),
        "not root, and `unshare -rnm` (user namespaces) fails"
    );
    Ok(false)
}

/// Runs this harness again, with its arguments, inside a user, network and mount namespace
/// where it is root; `ip netns` gets a private `/run` there.
fn unshared() -> ExitCode {
    let exe = std::env::current_exe().expect("this binary");
    let status = std::process::Command::new("unshare")
        .args(["-rnm", "sh", "-c", "mount -t tmpfs tmpfs /run && mkdir /run/netns && exec \"$0\" \"$@\""])
        .arg(exe)
        .args(std::env::args_os().skip(1))
        .env(UNSHARED, "1")
        .status();
    match status {
        Ok(s) if s.success() => ExitCode::SUCCESS,
        Ok(s) => ExitCode::from(s.code().unwrap_or(1) as u8),
        Err(e) => {
            eprintln!("error: running unshare: {e}");
            ExitCode::from(2)
        }
    }
}

/// One harness at a time on a machine: the namespaces' names are fixed.
fn lock() -> anyhow::Result<std::fs::File> {
    let path = std::env::temp_dir().join("unidex-cluster.lock");
    let f = std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
    // SAFETY: flock(2) on a descriptor we own.
    if unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
        bail!("another cluster harness runs on this machine ({} is locked)", path.display());
    }
    Ok(f)
}

//! `unidex`: one binary, every role and tool as a subcommand. This file is only argument
//! parsing and dispatch; the work lives in the role crates and `cmd/`.

mod cmd;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// unidex — universal dexterous grasping with a ShadowHand, as a distributed actor–learner
/// system over zenoh.
#[derive(Parser)]
#[command(name = "unidex", version, propagate_version = true)]
struct Cli {
    /// Log filter (tracing `EnvFilter` syntax, e.g. `info`, `unidex=debug`); `RUST_LOG` wins.
    #[arg(long, global = true, default_value = "info")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Inspect the hand model: joints, actuators, forward kinematics.
    #[command(subcommand)]
    Hand(cmd::hand::HandCommand),
    /// The grasping environment: speed figures and policy rollouts.
    #[command(subcommand)]
    Env(cmd::env::EnvCommand),
    /// The object library: list, export, import meshes.
    #[command(subcommand)]
    Objects(cmd::objects::ObjectsCommand),
    /// Measure speed; prints one JSON line per benchmark.
    #[command(subcommand)]
    Bench(cmd::bench::BenchCommand),
}

fn main() -> ExitCode {
    restore_sigpipe();
    let cli = Cli::parse();
    init_logging(&cli.log);
    let result = match cli.command {
        Command::Hand(c) => cmd::hand::run(c),
        Command::Objects(c) => cmd::objects::run(c),
        Command::Env(c) => cmd::env::run(c),
        Command::Bench(c) => cmd::bench::run(c),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Logs go to stderr so `--json` output on stdout stays machine-readable.
fn init_logging(default: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .or_else(|_| tracing_subscriber::EnvFilter::try_new(default))
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_target(false).init();
}

/// `unidex objects list | head` should end quietly, as other command-line tools do: Rust
/// ignores SIGPIPE by default, which turns a closed pipe into a panic on the next print.
fn restore_sigpipe() {
    #[cfg(unix)]
    // SAFETY: called first thing in `main`, before any other thread exists; SIG_DFL is a valid
    // disposition for SIGPIPE.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

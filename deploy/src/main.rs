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
    #[arg(long, global = true, default_value = "info,zenoh=warn")]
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
    /// Train the PPO teacher in one process: the learner and its actors on one zenoh session
    /// (peer mode, no router), the bundled hand and objects. The embedded default.
    Train {
        /// The run's id: every key is under `unidex/<run>/`.
        #[arg(long, default_value = "local")]
        run: String,
        /// Actor threads.
        #[arg(long, default_value_t = 1)]
        actors: usize,
        #[command(flatten)]
        envs: cmd::roles::ActorEnvs,
        #[command(flatten)]
        learner: cmd::roles::LearnerArgs,
        #[command(flatten)]
        objects: cmd::env::EnvArgs,
        /// Print each update's metrics as a JSON line on stdout.
        #[arg(long)]
        json: bool,
    },
    /// The learner role: PPO on the rollout chunks of a run's actors; publishes weights after
    /// every update and metrics with them; checkpoints.
    Learner {
        /// The run's id.
        #[arg(long)]
        run: String,
        #[command(flatten)]
        net: cmd::roles::NetArgs,
        #[command(flatten)]
        learner: cmd::roles::LearnerArgs,
    },
    /// The actor role: a stateless worker that waits for weights, steps its environments and
    /// publishes rollout chunks. Start and kill any number.
    Actor {
        /// The run's id.
        #[arg(long)]
        run: String,
        /// This actor's id [default: "actor-" and the process id].
        #[arg(long)]
        id: Option<String>,
        #[command(flatten)]
        envs: cmd::roles::ActorEnvs,
        /// Stop after this many chunks.
        #[arg(long)]
        max_chunks: Option<u64>,
        /// Record every step of every environment into this MCAP file (finished on
        /// SIGINT/SIGTERM; see `unidex replay`).
        #[arg(long)]
        record: Option<std::path::PathBuf>,
        #[command(flatten)]
        net: cmd::roles::NetArgs,
        #[command(flatten)]
        objects: cmd::env::EnvArgs,
    },
    /// A zenoh router (what `zenohd` with `deploy/zenohd.json5` is) until SIGINT/SIGTERM:
    /// actors, learners and `unidex metrics` started with `--mode client --connect` to it
    /// reach each other through it, and reconnect when it comes back after going away.
    Router {
        #[command(flatten)]
        net: cmd::roles::NetArgs,
    },
    /// The credentials of a deployment: a CA and a TLS certificate per role (router, learner,
    /// actor, observer), for the zenoh configurations in `deploy/tls/`.
    Certs(cmd::certs::CertsArgs),
    /// Grasp dataset synthesis (§A): settle each object, optimise grasps, validate them in the
    /// simulator, write one .safetensors file per object and a manifest.json (resumable).
    Synth(cmd::synth::SynthArgs),
    /// The goal proposal models (§B.1): train GraspIPDF and GraspGlow on synthesis datasets,
    /// sample whole grasps, serve them over zenoh.
    #[command(subcommand)]
    Proposer(cmd::proposer::ProposerCommand),
    /// Record everything a run publishes — rollout chunks, each weights version, metrics —
    /// into an MCAP file, until SIGINT/SIGTERM (the file is then finished properly).
    Record {
        /// The run's id.
        #[arg(long)]
        run: String,
        #[command(flatten)]
        net: cmd::roles::NetArgs,
        /// The MCAP file to write.
        #[arg(long)]
        out: std::path::PathBuf,
        /// Stop after this many messages.
        #[arg(long)]
        count: Option<u64>,
    },
    /// Read a recording: a summary of its episodes (returns, success, reward terms) and what
    /// else it holds; `--resimulate` re-runs each episode from its seed and actions and checks
    /// every state bit for bit. Exits 1 on a refused file, 3 when re-simulation differs.
    Replay {
        /// The MCAP file.
        file: std::path::PathBuf,
        /// Re-run the recorded episodes and compare every state.
        #[arg(long)]
        resimulate: bool,
        /// Only this episode (0-based, in recording order).
        #[arg(long)]
        episode: Option<usize>,
        /// Write one CSV trajectory per episode into this directory.
        #[arg(long)]
        export: Option<std::path::PathBuf>,
        /// Print the hand at this step of the episode (`--episode`, default 0) as a goal grasp
        /// (JSON: the root in the object's frame, the joints) for an environment parameters
        /// file's `goal`, and nothing else.
        #[arg(long, value_name = "STEP")]
        goal_at: Option<u32>,
        /// Print one JSON document instead of a summary.
        #[arg(long)]
        json: bool,
    },
    /// A live table of a run's metrics.
    Metrics {
        /// The run's id.
        #[arg(long)]
        run: String,
        #[command(flatten)]
        net: cmd::roles::NetArgs,
        /// One JSON object per line instead of the table.
        #[arg(long)]
        json: bool,
        /// Also write the rows into this CSV file.
        #[arg(long)]
        csv: Option<std::path::PathBuf>,
        /// Stop after this many messages.
        #[arg(long)]
        count: Option<u64>,
        /// Fail if no message comes for this many seconds.
        #[arg(long)]
        timeout: Option<f64>,
    },
    /// Draw a run's learning curve into a PNG: success rate, episode return, the per-step
    /// reward terms and policy entropy against wall-clock minutes (env steps along the top).
    Plot {
        /// The run's metrics: the JSON lines `unidex train --json` or `unidex metrics --json`
        /// prints. An unfinished last line (a run still writing) is skipped.
        metrics: std::path::PathBuf,
        /// The PNG file to write (replaced whole, never left half-written).
        #[arg(long)]
        out: std::path::PathBuf,
        /// The figure's title [default: the metrics file's name].
        #[arg(long)]
        title: Option<String>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if !cli.command.talks_zenoh() {
        restore_sigpipe();
    }
    init_logging(&cli.log);
    let result = match cli.command {
        Command::Hand(c) => cmd::hand::run(c),
        Command::Objects(c) => cmd::objects::run(c),
        Command::Env(c) => cmd::env::run(c),
        Command::Bench(c) => cmd::bench::run(c),
        Command::Train { run, actors, envs, learner, objects, json } => {
            cmd::roles::train(&run, actors, envs, &learner, &objects, json)
        }
        Command::Learner { run, net, learner } => cmd::roles::learner(&run, &net, &learner),
        Command::Actor { run, id, envs, max_chunks, record, net, objects } => {
            cmd::roles::actor(&run, id, envs, max_chunks, record, &net, &objects)
        }
        Command::Record { run, net, out, count } => cmd::record::record(&run, &net, &out, count),
        Command::Replay { file, goal_at: Some(step), episode, .. } => {
            cmd::record::print_goal(&file, episode.unwrap_or(0), step)
        }
        Command::Replay { file, resimulate, episode, export, json, goal_at: None } => {
            return cmd::record::replay(&file, resimulate, episode, export.as_deref(), json);
        }
        Command::Router { net } => cmd::roles::router(&net),
        Command::Synth(args) => cmd::synth::run(&args),
        Command::Proposer(command) => cmd::proposer::run(&command),
        Command::Certs(args) => cmd::certs::run(&args),
        Command::Metrics { run, net, json, csv, count, timeout } => {
            cmd::metrics::run(&run, &net, json, csv.as_ref(), count, timeout)
        }
        Command::Plot { metrics, out, title } => cmd::plot::run(&metrics, &out, title.as_deref()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Logs go to stderr so `--json` output on stdout stays machine-readable; colours only when
/// stderr is a terminal, so a log file or a pipe gets plain text.
fn init_logging(default: &str) {
    use std::io::IsTerminal;
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .or_else(|_| tracing_subscriber::EnvFilter::try_new(default))
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false)
        .init();
}

impl Command {
    /// Whether the command holds network links. Those keep SIGPIPE ignored, as Rust sets it:
    /// TLS writes a link with `writev`, which raises SIGPIPE when the peer is gone, and the
    /// default action would kill a router, learner or actor whenever a peer dies.
    fn talks_zenoh(&self) -> bool {
        matches!(
            self,
            Self::Train { .. }
                | Self::Learner { .. }
                | Self::Actor { .. }
                | Self::Router { .. }
                | Self::Record { .. }
                | Self::Metrics { .. }
                | Self::Proposer(cmd::proposer::ProposerCommand::Serve(_))
        )
    }
}

/// `unidex objects list | head` should end quietly, as other command-line tools do: Rust
/// ignores SIGPIPE by default, which turns a closed pipe into a panic on the next print.
fn restore_sigpipe() {
    #[cfg(unix)]
    // SAFETY: called at the start of `main`, before any other thread exists; SIG_DFL is a valid
    // disposition for SIGPIPE.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

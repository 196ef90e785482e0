//! The fault scenarios. Each builds a fresh cluster, brings the run to a steady state, does
//! one thing a real cluster does, and measures what must hold afterwards.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use serde::Serialize;
use serde_json::{Map, Value, json};

use crate::hosts::Cluster;
use crate::procs::{Proc, field, field_f64, logged_at};
use crate::units::Unit;
use crate::watch::{Seen, Watch};

/// The hosts of every scenario, in address order (`router` is `10.213.0.1`).
const HOSTS: [&str; 7] = ["router", "learner", "actor1", "actor2", "actor3", "intruder", "monitor"];

/// The actor hosts; each runs instance 1 of the actor unit at the start.
const ACTOR_HOSTS: [&str; 3] = ["actor1", "actor2", "actor3"];

/// The run id the units give.
const RUN: &str = "main";

/// Flags set on the units' commands so that a whole cluster fits one small machine: the
/// `smoke` networks and two environments on one thread per actor. Everything else is the
/// units' own.
const LEARNER_FLAGS: [(&str, &str); 2] = [("--preset", "smoke"), ("--checkpoint-every", "5")];
const ACTOR_ENVS: &str = "2";
const ACTOR_FLAGS: [(&str, &str); 2] = [("--envs", ACTOR_ENVS), ("--threads", "1")];

/// How long a fault scenario waits for anything (steady state, recovery, further updates).
/// All of them take seconds; this bounds a whole run on a machine where something is wrong.
const PATIENCE: Duration = Duration::from_secs(60);

/// Updates every live actor must contribute to after a fault for training to count as
/// continued.
const CONTINUED_UPDATES: u64 = 3;

/// The fault scenarios, by name, in the order `all` runs them.
pub const NAMES: [&str; 7] = [
    "actor-kill",
    "link-cut",
    "lossy-link",
    "router-restart",
    "learner-restart",
    "bad-messages",
    "no-credentials",
];

/// The load measurements (`--scenario load` runs both): figures for `BENCHMARKS.md`, not
/// tests, so `all` leaves them out. They pass when they measured; the targets are reported.
pub const LOADS: [&str; 2] = ["load-cpu", "load-paper"];

/// The `paper` preset's networks (so its weights and chunks are the paper's size) with a
/// small update, which two cores can run while eight actors act: the load scenario measures
/// the wire, not the learner's arithmetic (`BENCHMARKS.md` has that).
const PAPER_LOAD_PPO: &str = r#"{"samples_per_update": 512, "epochs": 1, "minibatches": 1}"#;

/// Actors started by the load scenarios beside the three every scenario has: eight in all.
const MORE_ACTORS: [(&str, u32); 5] =
    [("actor1", 2), ("actor2", 2), ("actor3", 2), ("actor1", 3), ("actor2", 3)];

/// How long the load scenarios measure once every actor contributes: two of the actors'
/// rate reports and more.
const LOAD_WINDOW: Duration = Duration::from_secs(25);

/// What the harness starts roles with: the binary, the units, where logs and state go.
pub struct Plan {
    /// The `unidex` binary.
    pub unidex: PathBuf,
    /// The harness binary itself (the intruder runs its `intrude` subcommand).
    pub harness: PathBuf,
    /// Logs and the learner's state, one folder per scenario.
    pub out: PathBuf,
    /// The units.
    pub router: Unit,
    /// The learner unit.
    pub learner: Unit,
    /// The actor template unit.
    pub actor: Unit,
}

/// One scenario's figures: the keys the issue names first, then its own.
#[derive(Debug, Serialize)]
pub struct Outcome {
    /// Its name.
    pub scenario: &'static str,
    /// Whether everything that must hold did.
    pub passed: bool,
    /// After the fault, every live actor contributed to further updates.
    pub training_continued: bool,
    /// Rollout steps the learner received twice (and dropped).
    pub duplicate_steps: u64,
    /// Chunks cut off in the middle that the learner took. The learner takes a chunk only
    /// when it decodes whole (every array's length checked against its declared shape), so
    /// a chunk cut by a kill or a link shows in `refused_messages` instead; `bad-messages`
    /// sends one cut in half and counts whether it was taken.
    pub partial_chunks_used: u64,
    /// Seconds from the end of the fault to the affected role contributing again.
    pub recovery_s: f64,
    /// What the scenario measured besides, and why it failed where it did.
    #[serde(flatten)]
    pub details: Map<String, Value>,
}

/// Runs scenario `name`; an error inside it is a failed outcome, with the error.
pub fn run(plan: &Plan, name: &'static str) -> Outcome {
    let out = plan.out.join(name);
    let result = std::fs::create_dir_all(&out).map_err(anyhow::Error::from).and_then(|()| {
        let paper_ppo = out.join("paper-sized.ppo.json");
        let flags: Vec<(&str, &str)> = match name {
            "load-cpu" => vec![("--preset", "cpu")],
            "load-paper" => {
                std::fs::write(&paper_ppo, PAPER_LOAD_PPO)?;
                vec![("--preset", "paper"), ("--ppo", paper_ppo.to_str().context("a UTF-8 path")?)]
            }
            _ => LEARNER_FLAGS.to_vec(),
        };
        let mut run = Run::start(plan, &out, &flags)?;
        let mut o = Outcome::new(name);
        let checks = match name {
            "actor-kill" => actor_kill(&mut run, &mut o),
            "link-cut" => link_cut(&mut run, &mut o),
            "lossy-link" => lossy_link(&mut run, &mut o),
            "router-restart" => router_restart(&mut run, &mut o),
            "learner-restart" => learner_restart(&mut run, &mut o),
            "bad-messages" => bad_messages(&mut run, &mut o),
            "no-credentials" => no_credentials(&mut run, &mut o),
            "load-cpu" | "load-paper" => load(&mut run, &mut o),
            _ => unreachable!("names are checked by the caller"),
        }?;
        let measured_only = LOADS.contains(&name);
        o.training_continued = run.continued(Instant::now())?;
        let crashed: Vec<String> = run
            .all_procs()
            .filter(|p| !p.killed)
            .filter_map(|p| p.ended().map(|how| format!("{} ({how})", p.name)))
            .collect();
        o.details.insert("crashed".into(), json!(crashed));
        // A load measurement on a shared machine may starve the learner: its rate is a
        // figure there, not a condition.
        let continued = o.training_continued || measured_only;
        o.passed =
            checks && continued && crashed.is_empty() && o.duplicate_steps == 0 && o.partial_chunks_used == 0;
        Ok(o)
    });
    result.unwrap_or_else(|e| {
        let mut o = Outcome::new(name);
        o.details.insert("error".into(), json!(format!("{e:#}")));
        o
    })
}

impl Outcome {
    /// Nothing measured yet, nothing passed.
    fn new(scenario: &'static str) -> Self {
        Self {
            scenario,
            passed: false,
            training_continued: false,
            duplicate_steps: 0,
            partial_chunks_used: 0,
            recovery_s: f64::NAN,
            details: Map::new(),
        }
    }
}

/// A cluster with its roles up and the run steady.
struct Run<'p> {
    plan: &'p Plan,
    out: PathBuf,
    // Declared first, dropped first: the roles stop before their namespaces go.
    router: Proc,
    learner: Proc,
    actors: Vec<Proc>,
    watch: Watch,
    cluster: Cluster,
}

impl<'p> Run<'p> {
    /// Creates the hosts, starts router, learner, monitor and one actor per actor host, and
    /// waits until every actor has contributed to the learner's updates.
    fn start(plan: &'p Plan, out: &Path, learner_flags: &[(&str, &str)]) -> anyhow::Result<Self> {
        let cluster = Cluster::create(&HOSTS)?;
        credentials(plan, &cluster, out)?;
        let router = start_router(plan, &cluster, out, "router")?;
        let learner = start_learner(plan, &cluster, out, "learner", learner_flags)?;
        // `deploy/README.md`'s observer command.
        let monitor_cmd = vec![
            plan.unidex.display().to_string(),
            "metrics".into(),
            "--run".into(),
            RUN.into(),
            "--mode".into(),
            "client".into(),
            "--zenoh-config".into(),
            etc(out).join("observer.json5").display().to_string(),
            "--connect".into(),
            router_endpoint(&cluster),
            "--json".into(),
        ];
        let watch = Watch::start(cluster.host("monitor"), &monitor_cmd, &out.join("monitor.log"))?;
        let mut run = Self { plan, out: out.to_owned(), router, learner, actors: Vec::new(), watch, cluster };
        for host in ACTOR_HOSTS {
            run.start_actor(host, 1)?;
        }
        let ids = run.actor_ids();
        run.watch.wait(
            Instant::now() - Duration::from_secs(3600),
            PATIENCE,
            "every actor contributing",
            |s| {
                s.u("actors") == ids.len() as u64
                    && ids.iter().all(|a| s.chunks_of(a) > 0)
                    && s.u("updates") >= 3
            },
        )?;
        tracing::info!("steady: {} actors contributing", ids.len());
        Ok(run)
    }

    /// Starts instance `instance` of the actor unit on `host` (id `<host>-<instance>`).
    fn start_actor(&mut self, host: &str, instance: u32) -> anyhow::Result<&mut Proc> {
        let i = instance.to_string();
        let id = format!("{host}-{i}");
        let argv = command(self.plan, &self.plan.actor, &self.cluster, &self.out, host, &i, &ACTOR_FLAGS);
        self.actors.push(Proc::start(self.cluster.host(host), &id, &argv, &self.out)?);
        Ok(self.actors.last_mut().expect("just pushed"))
    }

    /// The ids of the actors still running.
    fn actor_ids(&mut self) -> Vec<String> {
        self.actors.iter_mut().filter_map(|a| a.alive().then(|| a.name.clone())).collect()
    }

    fn all_procs(&mut self) -> impl Iterator<Item = &mut Proc> {
        [&mut self.router, &mut self.learner].into_iter().chain(self.actors.iter_mut())
    }

    /// Whether, from `since`, the learner makes [`CONTINUED_UPDATES`] more updates and every
    /// running actor has chunks in them.
    fn continued(&mut self, since: Instant) -> anyhow::Result<bool> {
        let Some(start) = self.watch.last() else { return Ok(false) };
        let ids = self.actor_ids();
        let done = self.watch.wait(since, PATIENCE, "further updates from every actor", |s| {
            s.u("updates") >= start.u("updates") + CONTINUED_UPDATES
                && ids.iter().all(|a| s.chunks_of(a) > start.chunks_of(a))
        });
        Ok(done.is_ok())
    }

    /// Rollout steps in the chunks the learner dropped as seen before, from `before` to
    /// `after` (every preset's horizon is the default 8).
    fn duplicate_steps(&self, before: &Seen, after: &Seen) -> u64 {
        let per_chunk = ACTOR_ENVS.parse::<u64>().expect("a number")
            * unidex_common::policy::PpoConfig::default().horizon as u64;
        (after.u("duplicate_chunks") - before.u("duplicate_chunks")) * per_chunk
    }
}

/// The scenario's `/etc/unidex`: the deployment's zenoh configurations and `tls/`.
fn etc(out: &Path) -> PathBuf {
    out.join("etc")
}

/// `tls/<router>:7447`.
fn router_endpoint(cluster: &Cluster) -> String {
    format!("tls/{}:7447", cluster.host("router").addr)
}

/// Makes the deployment's credentials with `unidex certs` (the router reached by its
/// address) and puts `deploy/tls/`'s configurations beside them, their paths moved into the
/// scenario's folder.
fn credentials(plan: &Plan, cluster: &Cluster, out: &Path) -> anyhow::Result<()> {
    make_certs(plan, &etc(out).join("tls"), &cluster.host("router").addr)?;
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("tls");
    for entry in std::fs::read_dir(&shipped).with_context(|| format!("reading {}", shipped.display()))? {
        let path = entry?.path();
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        let name = path.file_name().context("a file name")?;
        std::fs::write(etc(out).join(name), text.replace("/etc/unidex", &etc(out).display().to_string()))?;
    }
    Ok(())
}

/// `unidex certs --out DIR --host HOST`.
fn make_certs(plan: &Plan, dir: &Path, host: &str) -> anyhow::Result<()> {
    let out = std::process::Command::new(&plan.unidex)
        .args(["certs", "--out"])
        .arg(dir)
        .args(["--host", host])
        .output()
        .context("running unidex certs")?;
    anyhow::ensure!(
        out.status.success(),
        "unidex certs failed: {}",
        String::from_utf8_lossy(&out.stderr).trim()
    );
    Ok(())
}

/// The unit words' host names, specifiers and paths for `host`'s instance `instance`.
fn replacements<'a>(
    plan: &'a Plan,
    cluster: &'a Cluster,
    out: &Path,
    host: &'a str,
    instance: &'a str,
) -> Vec<(&'a str, String)> {
    vec![
        ("/usr/local/bin/unidex", plan.unidex.display().to_string()),
        ("router.lan", cluster.host("router").addr.clone()),
        // The scenario's own state: each learner starts fresh, and its restart finds it.
        ("/var/lib/unidex", out.join("state").display().to_string()),
        ("/etc/unidex", etc(out).display().to_string()),
        ("%H", host.to_owned()),
        ("%i", instance.to_owned()),
    ]
}

/// `unit`'s command for `host`'s instance `instance`, with the flags `set`.
fn command(
    plan: &Plan,
    unit: &Unit,
    cluster: &Cluster,
    out: &Path,
    host: &str,
    instance: &str,
    set: &[(&str, &str)],
) -> Vec<String> {
    let r = replacements(plan, cluster, out, host, instance);
    let r: Vec<(&str, &str)> = r.iter().map(|(a, b)| (*a, b.as_str())).collect();
    unit.command(&r, set)
}

fn start_router(plan: &Plan, cluster: &Cluster, out: &Path, name: &str) -> anyhow::Result<Proc> {
    let mut p = Proc::start(
        cluster.host("router"),
        name,
        &command(plan, &plan.router, cluster, out, "router", "1", &[]),
        out,
    )?;
    p.wait_line("router up", Duration::from_secs(30))?;
    Ok(p)
}

fn start_learner(
    plan: &Plan,
    cluster: &Cluster,
    out: &Path,
    name: &str,
    flags: &[(&str, &str)],
) -> anyhow::Result<Proc> {
    let argv = command(plan, &plan.learner, cluster, out, "learner", "1", flags);
    let mut p = Proc::start(cluster.host("learner"), name, &argv, out)?;
    p.wait_line("weights published", Duration::from_secs(60))?;
    Ok(p)
}

fn secs(d: Duration) -> f64 {
    (d.as_secs_f64() * 1000.0).round() / 1000.0
}

/// The newest metrics message that arrived before `t`.
fn newest_before(watch: &Watch, t: Instant) -> Option<Seen> {
    watch.all().into_iter().rev().find(|s| s.at <= t)
}

/// `kill -9` an actor in the middle of its work, start a new one on its host.
fn actor_kill(run: &mut Run, o: &mut Outcome) -> anyhow::Result<bool> {
    let before = run.watch.last().expect("steady");
    let gaps_before = typical_gap(&run.watch);
    let killed_at = Instant::now();
    run.actors[0].kill();
    std::thread::sleep(Duration::from_secs(5));
    let started = Instant::now();
    let new = run.start_actor("actor1", 2)?;
    let (_, waiting) = new.wait_line("waiting for weights", Duration::from_secs(60))?;
    let (acting, line) = new.wait_line("acting", Duration::from_secs(60))?;
    let acting_version = field(&line, "version").unwrap_or(0);
    // By the logs' own clocks (the harness sees a line up to one poll late): the version
    // published last before the actor subscribed, and the time from there to acting.
    let (joined, acted) =
        (logged_at(&waiting).context("a log time")?, logged_at(&line).context("a log time")?);
    let newest = run.watch.all().iter().rev().find(|s| s.wall <= joined).map_or(0, |s| s.u("version"));
    let back = run.watch.wait(acting, PATIENCE, "the new actor's chunks", |s| s.chunks_of("actor1-2") > 0)?;
    let gap = run.watch.longest_gap(killed_at);
    let after = run.watch.last().expect("seen");
    o.recovery_s = secs(back.at - started);
    o.duplicate_steps = run.duplicate_steps(&before, &after);
    let join_to_acting = secs(acted.duration_since(joined).unwrap_or_default());
    o.details.extend([
        ("join_to_acting_s".into(), json!(join_to_acting)),
        ("acting_version".into(), json!(acting_version)),
        ("newest_version_at_join".into(), json!(newest)),
        ("longest_update_gap_s".into(), json!(secs(gap))),
        ("typical_update_gap_s".into(), json!(secs(gaps_before))),
        ("refused_messages".into(), json!(after.u("refused_messages") - before.u("refused_messages"))),
    ]);
    // Never stalls: no gap between updates beyond three typical ones (one actor fewer) and a
    // second; the newcomer acts with the weights that were newest when it joined.
    let stalled = gap > gaps_before * 3 + Duration::from_secs(1);
    Ok(!stalled && acting_version >= newest && join_to_acting <= 1.0)
}

/// The median time between updates so far.
fn typical_gap(watch: &Watch) -> Duration {
    let t: Vec<Instant> = watch.all().iter().map(|s| s.at).collect();
    let mut gaps: Vec<Duration> = t.windows(2).map(|w| w[1] - w[0]).collect();
    gaps.sort();
    gaps.get(gaps.len() / 2).copied().unwrap_or(Duration::from_secs(1))
}

/// `ip link set down` on an actor host for 10 s, then up.
fn link_cut(run: &mut Run, o: &mut Outcome) -> anyhow::Result<bool> {
    let a = "actor1-1";
    let before = run.watch.last().expect("steady");
    run.cluster.set_link("actor1", false)?;
    std::thread::sleep(Duration::from_secs(10));
    let during = run.watch.last().expect("seen");
    run.cluster.set_link("actor1", true)?;
    actor_back(run, o, a, &before, &during)?;
    o.details.insert("updates_while_cut".into(), json!(during.u("updates") - before.u("updates")));
    Ok(during.u("updates") > before.u("updates"))
}

/// After a fault on `actor`'s link ended (now): the time to its next chunk at the learner
/// (`recovery_s`), and the duplicates, losses and refusals since `before`.
fn actor_back(
    run: &mut Run,
    o: &mut Outcome,
    actor: &str,
    before: &Seen,
    during: &Seen,
) -> anyhow::Result<()> {
    let ended = Instant::now();
    let had = during.chunks_of(actor);
    let back = run
        .watch
        .wait(ended, PATIENCE, "the actor's chunks after the fault", |s| s.chunks_of(actor) > had)?;
    o.recovery_s = secs(back.at - ended);
    let after = run.watch.last().expect("seen");
    o.duplicate_steps = run.duplicate_steps(before, &after);
    o.details.extend([
        ("lost_chunks".into(), json!(after.u("lost_chunks") - before.u("lost_chunks"))),
        ("refused_messages".into(), json!(after.u("refused_messages") - before.u("refused_messages"))),
    ]);
    Ok(())
}

/// A lossy, slow link on an actor host for 20 s: `tc netem` loss 10 %, delay 100 ms, or
/// where the kernel has no netem, what it has (see [`Cluster::impair`]).
fn lossy_link(run: &mut Run, o: &mut Outcome) -> anyhow::Result<bool> {
    let a = "actor2-1";
    let before = run.watch.last().expect("steady");
    let impairment = run.cluster.impair("actor2")?;
    o.details.insert("impairment".into(), json!(impairment));
    std::thread::sleep(Duration::from_secs(20));
    let during = run.watch.last().expect("seen");
    run.cluster.repair("actor2")?;
    actor_back(run, o, a, &before, &during)?;
    let through = during.chunks_of(a) - before.chunks_of(a);
    o.details.insert("chunks_through_lossy_link".into(), json!(through));
    Ok(through > 0)
}

/// `kill -9` the router, start it again 3 s later.
fn router_restart(run: &mut Run, o: &mut Outcome) -> anyhow::Result<bool> {
    let before = run.watch.last().expect("steady");
    run.router.kill();
    std::thread::sleep(Duration::from_secs(3));
    let up = Instant::now();
    run.router = start_router(run.plan, &run.cluster, &run.out, "router-2")?;
    let ids = run.actor_ids();
    let back = run.watch.wait(up, PATIENCE, "every actor's chunks after the restart", |s| {
        s.u("updates") > before.u("updates") && ids.iter().all(|a| s.chunks_of(a) > before.chunks_of(a))
    })?;
    o.recovery_s = secs(back.at - up);
    let after = run.watch.last().expect("seen");
    o.duplicate_steps = run.duplicate_steps(&before, &after);
    o.details.extend([
        ("lost_chunks".into(), json!(after.u("lost_chunks") - before.u("lost_chunks"))),
        ("version_before".into(), json!(before.u("version"))),
        ("version_after".into(), json!(after.u("version"))),
    ]);
    Ok(after.u("version") > before.u("version"))
}

/// `kill -9` the learner, start it again with the unit's command (which resumes from the
/// checkpoint it finds).
fn learner_restart(run: &mut Run, o: &mut Outcome) -> anyhow::Result<bool> {
    // Past a checkpoint (every 5 updates), so there is one to resume.
    run.watch.wait(Instant::now() - Duration::from_secs(3600), PATIENCE, "a checkpoint", |s| {
        s.u("updates") >= 6
    })?;
    let before = run.watch.last().expect("steady");
    run.learner.kill();
    let crashed_at = Instant::now();
    // The version it had reached, by its own log: the monitor may not have seen the last ones.
    let at_crash = run
        .learner
        .lines()
        .iter()
        .rev()
        .find_map(|(_, l)| l.contains(" update ").then(|| field(l, "version")).flatten())
        .unwrap_or(0);
    std::thread::sleep(Duration::from_secs(2));
    let restarted = Instant::now();
    run.learner = start_learner(run.plan, &run.cluster, &run.out, "learner-2", &LEARNER_FLAGS)?;
    let (_, line) = run.learner.wait_line("resumed", Duration::from_secs(10))?;
    let resumed = field(&line, "version").unwrap_or(0);
    let (_, line) = run.learner.wait_line(" update ", PATIENCE)?;
    let first = field(&line, "version").unwrap_or(0);
    let ids = run.actor_ids();
    // The new learner's counters start from zero: its first messages are the ones with
    // chunks from every actor and a version past the resumed one.
    let back = run.watch.wait(restarted, PATIENCE, "every actor's chunks at the new learner", |s| {
        s.u("version") > resumed && ids.iter().all(|a| s.chunks_of(a) > 0)
    })?;
    o.recovery_s = secs(back.at - restarted);
    let after = run.watch.last().expect("seen");
    // Duplicates the old learner dropped before it died, and all the new one dropped.
    let old = newest_before(&run.watch, crashed_at).expect("seen");
    o.duplicate_steps = run.duplicate_steps(&before, &old) + run.duplicate_steps(&Seen::empty(), &after);
    o.details.extend([
        ("version_at_crash".into(), json!(at_crash)),
        ("version_resumed".into(), json!(resumed)),
        ("first_version_after".into(), json!(first)),
        ("stale_chunks_after".into(), json!(after.u("stale_chunks"))),
        ("lost_chunks_after".into(), json!(after.u("lost_chunks"))),
    ]);
    // The line continues from the checkpoint, which is at most 5 updates behind the crash.
    Ok(first == resumed + 1 && resumed <= at_crash && resumed + 5 >= at_crash)
}

/// Starts the harness's `intrude` on the intruder host with `args`, reaching the router at
/// its TLS endpoint (or `endpoint`), and waits for it to end.
fn intrude(
    run: &mut Run,
    name: &str,
    endpoint: Option<String>,
    config: Option<&str>,
    args: &[&str],
) -> anyhow::Result<Proc> {
    let mut argv = vec![
        run.plan.harness.display().to_string(),
        "intrude".into(),
        "--run".into(),
        RUN.into(),
        "--connect".into(),
        endpoint.unwrap_or_else(|| router_endpoint(&run.cluster)),
    ];
    if let Some(c) = config {
        argv.extend(["--zenoh-config".into(), etc(&run.out).join(c).display().to_string()]);
    }
    argv.extend(args.iter().map(|a| (*a).to_owned()));
    let mut p = Proc::start(run.cluster.host("intruder"), name, &argv, &run.out)?;
    let started = Instant::now();
    while p.alive() && started.elapsed() < Duration::from_secs(40) {
        std::thread::sleep(Duration::from_millis(100));
    }
    p.lines();
    Ok(p)
}

/// Foreign, corrupt and old-schema messages on every key, from the intruder host holding
/// members' credentials (a broken member): the learner's for `weights` and `metrics`, an
/// actor's for `rollouts`. The receivers refuse them by their contents.
fn bad_messages(run: &mut Run, o: &mut Outcome) -> anyhow::Result<bool> {
    let before = run.watch.last().expect("steady");
    let sent = Instant::now();
    let mut as_learner =
        intrude(run, "intruder-learner", None, Some("learner.json5"), &["--publish", "weights,metrics"])?;
    let mut as_actor = intrude(run, "intruder-actor", None, Some("actor.json5"), &["--publish", "rollouts"])?;
    let published = as_learner.count("published ") + as_actor.count("published ");
    let kinds = crate::intrude::KINDS.len() as u64;
    let refused = run.watch.wait(sent, PATIENCE, "the learner's refusals", |s| {
        s.u("refused_messages") >= before.u("refused_messages") + kinds
    });
    std::thread::sleep(Duration::from_secs(2));
    let after = run.watch.last().expect("seen");
    let actors_refused: Vec<usize> = run.actors.iter_mut().map(|a| a.count("refused weights")).collect();
    let monitor_refused = monitor_refusals(run);
    o.recovery_s = 0.0;
    o.duplicate_steps = run.duplicate_steps(&before, &after);
    let learner_refused = after.u("refused_messages") - before.u("refused_messages");
    // The bad rollout messages (one of them a chunk cut in half) that were not refused.
    o.partial_chunks_used = kinds.saturating_sub(learner_refused);
    o.details.extend([
        ("published".into(), json!(published)),
        ("learner_refused".into(), json!(learner_refused)),
        ("actors_refused".into(), json!(actors_refused)),
        ("monitor_refused".into(), json!(monitor_refused)),
    ]);
    let k = kinds as usize;
    Ok(refused.is_ok()
        && published == 3 * k
        && learner_refused == kinds
        && actors_refused.iter().all(|&n| n == k)
        && monitor_refused == k)
}

/// The metrics messages the monitor refused so far.
fn monitor_refusals(run: &Run) -> usize {
    let log = std::fs::read_to_string(run.out.join("monitor.log")).unwrap_or_default();
    log.matches("refused a metrics message").count()
}

/// Hosts without the run's credentials try to get in: with no certificate, with
/// certificates of another CA, over plain TCP; and a member tries keys that are not its
/// role's (an actor's certificate publishing weights and metrics, listening to metrics).
fn no_credentials(run: &mut Run, o: &mut Outcome) -> anyhow::Result<bool> {
    let before = run.watch.last().expect("steady");
    // A TLS client that trusts the router but has no certificate of its own.
    let etc = etc(&run.out);
    let ca = etc.join("tls/ca.pem");
    std::fs::write(
        etc.join("stranger.json5"),
        format!("{{ transport: {{ link: {{ tls: {{ root_ca_certificate: \"{}\" }} }} }} }}", ca.display()),
    )?;
    // A whole other deployment's credentials.
    make_certs(run.plan, &etc.join("other-tls"), &run.cluster.host("router").addr)?;
    // Its own certificate from the other CA; it trusts ours, so the router is the one refusing.
    let other = std::fs::read_to_string(etc.join("actor.json5"))?.replace("/tls/actor.", "/other-tls/actor.");
    std::fs::write(etc.join("other.json5"), other)?;
    let listen = ["--publish", "rollouts,weights,metrics", "--listen-s", "3"];
    let mut strangers = Vec::new();
    // Plain TCP as the third: the router listens for TLS only.
    let tcp = format!("tcp/{}:7447", run.cluster.host("router").addr);
    let tries = [
        ("no-certificate", None, Some("stranger.json5")),
        ("other-ca", None, Some("other.json5")),
        ("plain-tcp", Some(tcp), None),
    ];
    for (name, endpoint, config) in tries {
        let mut p = intrude(run, name, endpoint, config, &listen)?;
        strangers.push((name, p.count("refused: ") == 1 && p.count("connected") == 0));
    }
    // A member outside its role: its weights and metrics never reach anyone, and it hears
    // no metrics (it may read weights: actors do).
    let mut member = intrude(
        run,
        "actor-as-learner",
        None,
        Some("actor.json5"),
        &["--publish", "weights,metrics", "--listen-s", "3"],
    )?;
    let heard_metrics = member.lines().iter().find_map(|(_, l)| {
        l.split("received ")
            .nth(1)
            .filter(|r| r.ends_with("/metrics"))
            .and_then(|r| r.split(' ').next()?.parse::<u64>().ok())
    });
    std::thread::sleep(Duration::from_secs(2));
    let actors_refused: usize = run.actors.iter_mut().map(|a| a.count("refused weights")).sum();
    let monitor_refused = monitor_refusals(run);
    let after = run.watch.last().expect("seen");
    o.recovery_s = 0.0;
    o.duplicate_steps = run.duplicate_steps(&before, &after);
    let kept_out: Map<String, Value> = strangers.iter().map(|(n, ok)| ((*n).to_owned(), json!(ok))).collect();
    o.details.extend([
        ("strangers_refused".into(), Value::Object(kept_out)),
        ("member_outside_role_connected".into(), json!(member.count("connected") == 1)),
        ("member_heard_metrics".into(), json!(heard_metrics)),
        ("bad_messages_that_reached_actors".into(), json!(actors_refused)),
        ("bad_messages_that_reached_the_monitor".into(), json!(monitor_refused)),
        ("learner_refused".into(), json!(after.u("refused_messages") - before.u("refused_messages"))),
    ]);
    Ok(strangers.iter().all(|(_, ok)| *ok)
        && member.count("connected") == 1
        && heard_metrics == Some(0)
        && actors_refused == 0
        && monitor_refused == 0
        && after.u("refused_messages") == before.u("refused_messages"))
}

/// Eight actors over the three actor hosts: the learner's rate against the sum of the actors'
/// own, each actor's share of time on the wire, and the weights' broadcast latency (learner
/// publishes → each actor acts with them).
fn load(run: &mut Run, o: &mut Outcome) -> anyhow::Result<bool> {
    for (host, instance) in MORE_ACTORS {
        run.start_actor(host, instance)?;
    }
    let ids = run.actor_ids();
    let n = ids.len() as u64;
    let started = Instant::now();
    run.watch.wait(started, Duration::from_secs(240), "all eight actors contributing", |s| {
        s.u("actors") == n && ids.iter().all(|a| s.chunks_of(a) > 0)
    })?;
    o.recovery_s = 0.0;
    let t0 = Instant::now();
    let first = run.watch.wait(t0, Duration::from_secs(120), "an update in the window", |_| true)?;
    std::thread::sleep(LOAD_WINDOW);
    let last = run.watch.last().expect("seen");
    let wall = last.m["wall_s"].as_f64().unwrap_or(0.0) - first.m["wall_s"].as_f64().unwrap_or(0.0);
    let learner_rate = (last.u("env_steps") - first.u("env_steps")) as f64 / wall.max(1e-9);
    // Each actor's last rate report in the window.
    let mut rates = Vec::new();
    for a in &mut run.actors {
        let line =
            a.lines().iter().rev().find(|(at, l)| *at >= t0 && l.contains(" rate ")).map(|(_, l)| l.clone());
        if let Some(l) = line {
            let get = |k| field_f64(&l, k).unwrap_or(f64::NAN);
            rates.push((get("env_steps_per_s"), get("transport_share"), get("chunk_bytes")));
        }
    }
    let latencies = broadcast_latencies(run, t0);
    let pct = |v: &[f64], q: f64| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v.get(((v.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(f64::NAN)
    };
    let shares: Vec<f64> = rates.iter().map(|r| r.1).collect();
    let actors_rate: f64 = rates.iter().map(|r| r.0).sum();
    let weights_bytes = run
        .learner
        .lines()
        .iter()
        .rev()
        .find_map(|(_, l)| l.contains("weights out").then(|| field(l, "bytes")).flatten());
    let after = run.watch.last().expect("seen");
    o.duplicate_steps = run.duplicate_steps(&Seen::empty(), &after);
    o.details.extend([
        ("actors".into(), json!(n)),
        ("actors_reporting".into(), json!(rates.len())),
        ("learner_env_steps_per_s".into(), json!(learner_rate.round())),
        ("actors_env_steps_per_s_sum".into(), json!(actors_rate.round())),
        ("transport_share_median".into(), json!(pct(&shares, 0.5))),
        ("transport_share_max".into(), json!(pct(&shares, 1.0))),
        ("weights_latency_ms_p50".into(), json!(pct(&latencies, 0.5).round())),
        ("weights_latency_ms_p95".into(), json!(pct(&latencies, 0.95).round())),
        ("weights_latency_samples".into(), json!(latencies.len())),
        ("weights_bytes".into(), json!(weights_bytes)),
        ("chunk_bytes".into(), json!(rates.first().map(|r| r.2))),
        ("stale_chunks".into(), json!(after.u("stale_chunks"))),
        ("window_s".into(), json!(secs(LOAD_WINDOW))),
    ]);
    o.details.extend([
        ("lost_chunks".into(), json!(after.u("lost_chunks"))),
        ("meets_transport_target".into(), json!(pct(&shares, 1.0) < 0.03)),
        ("meets_latency_target".into(), json!(pct(&latencies, 0.5) < 100.0)),
    ]);
    Ok(rates.len() as u64 == n && !latencies.is_empty())
}

/// Milliseconds from the learner publishing a version ("weights out") to each actor acting
/// with it ("weights taken"), for the versions published after `since`, by the logs' clocks.
fn broadcast_latencies(run: &mut Run, since: Instant) -> Vec<f64> {
    let mut out_at = std::collections::BTreeMap::new();
    for (at, l) in run.learner.lines() {
        if *at >= since
            && l.contains("weights out")
            && let (Some(v), Some(t)) = (field(l, "version"), logged_at(l))
        {
            out_at.entry(v).or_insert(t);
        }
    }
    let mut ms = Vec::new();
    for a in &mut run.actors {
        for (_, l) in a.lines() {
            if l.contains("weights taken")
                && let (Some(v), Some(t)) = (field(l, "version"), logged_at(l))
                && let Some(out) = out_at.get(&v)
                && let Ok(d) = t.duration_since(*out)
            {
                ms.push(d.as_secs_f64() * 1e3);
            }
        }
    }
    ms
}

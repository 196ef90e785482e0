//! End-to-end: a run spread over real processes talking real zenoh on loopback — a learner,
//! actors that come and go, a restart with `--resume`, and bad messages on the wire.

use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

use serde_json::Value;
use unidex_common::msg::{GoalQuery, GoalReply, Keys, Metrics, RolloutChunk};
use zenoh::Wait;

/// A child process killed when dropped, so a failing test leaves nothing running.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Proc {
    /// SIGTERM, then wait for a clean exit.
    fn terminate(self) -> std::process::ExitStatus {
        self.signal(libc::SIGTERM)
    }

    /// `signal`, then wait for the exit.
    fn signal(mut self, signal: i32) -> std::process::ExitStatus {
        // SAFETY: the pid is our own live child.
        unsafe { libc::kill(self.0.id() as i32, signal) };
        self.0.wait().expect("the child exits")
    }
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// Which of a child's outputs the test reads.
#[derive(Clone, Copy, PartialEq)]
enum Read {
    Nothing,
    Stdout,
    /// Its log, with the learner's info lines.
    Log,
}

fn spawn(args: &[&str], read: Read) -> Proc {
    let log = if read == Read::Log { "warn,unidex_learner=info" } else { "warn" };
    let piped = |yes: bool| if yes { Stdio::piped() } else { Stdio::null() };
    let child = Command::new(env!("CARGO_BIN_EXE_unidex"))
        .args(args)
        .env("RUST_LOG", log)
        .stdout(piped(read == Read::Stdout))
        .stderr(if read == Read::Log { Stdio::piped() } else { Stdio::inherit() })
        .spawn()
        .expect("the unidex binary starts");
    Proc(child)
}

/// The lines of `out`, read in the background into a channel.
fn lines(out: impl std::io::Read + Send + 'static) -> Receiver<String> {
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    rx
}

fn learner(run: &str, endpoint: &str, dir: &Path, resume: bool) -> Proc {
    let dir = dir.to_str().unwrap();
    let mut args = vec!["learner", "--run", run, "--listen", endpoint, "--preset", "smoke"];
    args.extend(["--checkpoint-dir", dir, "--checkpoint-every", "5"]);
    if resume {
        args.push("--resume");
    }
    spawn(&args, Read::Log)
}

fn actor(run: &str, endpoint: &str, id: &str, record: Option<&Path>) -> Proc {
    let mut args = vec![
        "actor",
        "--run",
        run,
        "--connect",
        endpoint,
        "--id",
        id,
        "--envs",
        "4",
        "--threads",
        "1",
        "--category",
        "box",
        "--scale",
        "0.10",
        "--max-objects",
        "1",
    ];
    if let Some(path) = record {
        args.extend(["--record", path.to_str().unwrap()]);
    }
    spawn(&args, Read::Nothing)
}

/// `unidex metrics --json` in the background, its lines parsed into a channel.
fn metrics(run: &str, endpoint: &str) -> (Proc, Receiver<Value>) {
    let mut p = spawn(&["metrics", "--run", run, "--connect", endpoint, "--json"], Read::Stdout);
    let out = lines(p.0.stdout.take().unwrap());
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        for v in out.iter().filter_map(|line| serde_json::from_str::<Value>(&line).ok()) {
            let _ = tx.send(v);
        }
    });
    (p, rx)
}

/// The first metrics message that satisfies `ok`, within `secs`.
fn wait_for(rx: &Receiver<Value>, secs: u64, what: &str, ok: impl Fn(&Value) -> bool) -> Value {
    let deadline = Instant::now() + Duration::from_secs(secs);
    let mut last = Value::Null;
    while Instant::now() < deadline {
        if let Ok(m) = rx.recv_timeout(Duration::from_millis(200)) {
            if ok(&m) {
                return m;
            }
            last = m;
        }
    }
    panic!("timed out waiting for {what}; last metrics: {last}");
}

#[test]
fn actors_come_and_go_the_learner_resumes_and_bad_messages_are_refused() {
    let run = format!("e2e{}", std::process::id());
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let dir = tempfile::tempdir().unwrap();
    let mut learner1 = learner(&run, &endpoint, dir.path(), false);
    // Drained from the start: a full pipe would stall the learner.
    let log1 = lines(learner1.0.stderr.take().unwrap());
    let (_metrics, rx) = metrics(&run, &endpoint);
    let a1 = actor(&run, &endpoint, "a1", None);
    // One actor records its every step: its policy's actions must re-simulate exactly.
    let recording = dir.path().join("a2.mcap");
    let a2 = actor(&run, &endpoint, "a2", Some(&recording));
    let both = wait_for(&rx, 240, "two actors and three updates", |m| {
        m["actors"] == 2 && m["updates"].as_u64() >= Some(3)
    });
    assert!(both["env_steps"].as_u64().unwrap() >= 3 * 64, "{both}");

    // Killing an actor leaves the learner updating, and the count drops.
    drop(a1);
    let one = wait_for(&rx, 60, "one actor", |m| m["actors"] == 1);
    let v = one["updates"].as_u64().unwrap();
    wait_for(&rx, 60, "updates with one actor", |m| m["actors"] == 1 && m["updates"].as_u64() > Some(v + 2));

    // A new actor joins and contributes.
    let _a3 = actor(&run, &endpoint, "a3", None);
    wait_for(&rx, 120, "the new actor", |m| m["actors"] == 2);

    // Bad messages on the rollout key are refused and counted; training goes on.
    let session = connect(&endpoint);
    let key = Keys::new(&run).unwrap().rollouts("intruder").unwrap();
    std::thread::sleep(Duration::from_secs(1));
    session.put(&key, b"{\"schema\":\"something.else\"}".to_vec()).wait().unwrap();
    // A chunk with a NaN reward, as a foreign writer could send it (our encoder is happy to
    // write NaN; the decoder refuses it).
    let bytes = with_nan_reward(intruder_chunk());
    session.put(&key, bytes).wait().unwrap();
    let refused = wait_for(&rx, 60, "two refused messages", |m| m["refused_messages"].as_u64() >= Some(2));
    let r = refused["updates"].as_u64().unwrap();
    wait_for(&rx, 60, "updates after the refusals", |m| m["updates"].as_u64() > Some(r + 1));
    session.close().wait().unwrap();

    // SIGTERM: the learner checkpoints and exits cleanly; --resume continues the version line.
    let status = learner1.terminate();
    assert!(status.success(), "learner exit: {status}");
    // The learner's own log names the version its exit checkpoint holds. Metrics published
    // just before the exit may never reach the subscriber, so what it saw is only a lower bound.
    let last = last_logged_version(&log1, "checkpoint written");
    let seen = std::iter::from_fn(|| rx.recv_timeout(Duration::from_secs(2)).ok())
        .filter_map(|m| m["updates"].as_u64())
        .fold(r, u64::max);
    assert!(last >= seen, "the exit checkpoint (version {last}) is older than a published update ({seen})");
    // The restarted learner's own log names the version it resumed and its first update: a
    // metrics subscriber reconnecting after the restart can miss the first few updates.
    let mut learner2 = learner(&run, &endpoint, dir.path(), true);
    let log = lines(learner2.0.stderr.take().unwrap());
    assert_eq!(logged_version(&log, "resumed"), last, "the learner did not resume its exit checkpoint");
    assert_eq!(logged_version(&log, " update"), last + 1, "the version line does not continue");
    // The actors follow the resumed learner.
    wait_for(&rx, 60, "the actors following", |m| m["updates"].as_u64() > Some(last + 3) && m["actors"] == 2);

    // SIGTERM finishes the recording; replay re-simulates the policy's episodes bit for bit.
    assert!(a2.terminate().success());
    let summary = replay(&recording, &["--resimulate"]);
    assert_eq!(summary["bit_exact"], true, "{summary}");
    assert!(summary["resimulation"]["steps"].as_u64() > Some(100), "{summary}");
}

/// The `version=` of the first log line containing `what`, within two minutes.
fn logged_version(log: &Receiver<String>, what: &str) -> u64 {
    let deadline = Instant::now() + Duration::from_secs(120);
    while let Ok(line) = log.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
        if line.contains(what) {
            return version_field(&line).unwrap_or_else(|| panic!("no version in {line:?}"));
        }
    }
    panic!("the resumed learner never logged {what:?}");
}

/// The `version=` of the last log line containing `what`, read until the log ends.
fn last_logged_version(log: &Receiver<String>, what: &str) -> u64 {
    let mut version = None;
    while let Ok(line) = log.recv_timeout(Duration::from_secs(30)) {
        if line.contains(what) {
            version = version_field(&line);
        }
    }
    version.unwrap_or_else(|| panic!("the learner never logged {what:?} with a version"))
}

/// The `version=` field of a log line.
fn version_field(line: &str) -> Option<u64> {
    line.split_whitespace().find_map(|field| field.strip_prefix("version=")?.parse().ok())
}

/// `unidex replay FILE --json` with `args`, which must succeed: its summary.
fn replay(file: &Path, args: &[&str]) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_unidex"))
        .args(["replay", file.to_str().unwrap(), "--json"])
        .args(args)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// A peer session connected to `endpoint`, as any zenoh client of a run.
fn connect(endpoint: &str) -> zenoh::Session {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"peer\"").unwrap();
    c.insert_json5("scouting/multicast/enabled", "false").unwrap();
    c.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]")).unwrap();
    zenoh::open(c).wait().unwrap()
}

#[test]
fn record_keeps_what_a_run_publishes_and_finishes_the_file_on_sigint() {
    let run = format!("rec{}", std::process::id());
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run.mcap");
    let args = ["record", "--run", &run, "--listen", &endpoint, "--out", out.to_str().unwrap()];
    let recorder = spawn(&args, Read::Nothing);
    let session = connect(&endpoint);
    let keys = Keys::new(&run).unwrap();
    std::thread::sleep(Duration::from_secs(1));
    for updates in 0..20 {
        let mut m = Metrics::new(&run);
        m.updates = updates;
        session.put(keys.metrics(), m.encode()).wait().unwrap();
        std::thread::sleep(Duration::from_millis(50));
    }
    // Not a unidex message: refused, not recorded.
    session.put(keys.metrics(), b"{\"schema\":\"other\"}".to_vec()).wait().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let status = recorder.signal(libc::SIGINT);
    assert!(status.success(), "record exit: {status}");
    session.close().wait().unwrap();

    let summary = replay(&out, &[]);
    let recorded = summary["messages"]["/unidex/metrics"].as_u64().unwrap_or(0);
    // The first few may go out before the recorder's subscription reaches this session; the
    // refused one must not be in the file.
    assert!((1..=20).contains(&recorded), "{summary}");
    assert_eq!(summary["last_metrics"]["updates"], 19, "{summary}");
}

/// A small well-formed chunk.
fn intruder_chunk() -> RolloutChunk {
    let (t, n) = (1, 1);
    RolloutChunk {
        actor: "intruder".into(),
        incarnation: 1,
        seq: 0,
        policy_version: u64::MAX / 2,
        steps: t,
        envs: n,
        obs_dim: 1,
        action_dim: 1,
        cloud_points: 0,
        env_ids: vec![0],
        obs: vec![0.0],
        clouds: vec![],
        cloud_index: vec![0],
        actions: vec![0.0],
        log_probs: vec![0.0],
        values: vec![0.0],
        rewards: vec![0.0],
        reward_terms: vec![0.0; 4],
        truncated: vec![0],
        bootstrap: vec![0.0],
        episodes: vec![],
        eval_episodes: vec![],
    }
}

/// The chunk's bytes with its reward NaN.
fn with_nan_reward(mut chunk: RolloutChunk) -> Vec<u8> {
    chunk.rewards[0] = f32::NAN;
    chunk.encode().unwrap()
}

#[test]
fn the_shipped_router_config_is_valid_zenoh_configuration() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("zenohd.json5");
    let config = zenoh::Config::from_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(config.get_json("mode").unwrap(), "\"router\"");
}

#[test]
fn learner_and_actor_carry_on_when_their_router_goes_away_and_comes_back() {
    let run = format!("rt{}", std::process::id());
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let dir = tempfile::tempdir().unwrap();
    let router = || spawn(&["router", "--listen", &endpoint], Read::Nothing);
    let client = ["--mode", "client", "--connect", &endpoint];
    let r1 = router();
    let ckpt = dir.path().to_str().unwrap();
    let mut args = vec!["learner", "--run", &run, "--preset", "smoke", "--checkpoint-dir", ckpt];
    args.extend(client);
    let _learner = spawn(&args, Read::Nothing);
    let mut args = vec!["actor", "--run", &run, "--id", "a1", "--envs", "4", "--threads", "1"];
    args.extend(["--category", "box", "--scale", "0.10", "--max-objects", "1"]);
    args.extend(client);
    let _actor = spawn(&args, Read::Nothing);
    let mut args = vec!["metrics", "--run", &run, "--json"];
    args.extend(client);
    let mut m = spawn(&args, Read::Stdout);
    let out = lines(m.0.stdout.take().unwrap());
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        for v in out.iter().filter_map(|line| serde_json::from_str::<Value>(&line).ok()) {
            let _ = tx.send(v);
        }
    });
    let before = wait_for(&rx, 240, "updates through the router", |m| {
        m["actors"] == 1 && m["updates"].as_u64() >= Some(3)
    });

    // The router dies (no goodbye) and a new one takes its address a few seconds later.
    drop(r1);
    std::thread::sleep(Duration::from_secs(3));
    let _r2 = router();
    let v = before["updates"].as_u64().unwrap();
    let after = wait_for(&rx, 120, "updates after the router came back", |m| {
        m["actors"] == 1 && m["updates"].as_u64() > Some(v + 3)
    });
    assert!(after["env_steps"].as_u64() > before["env_steps"].as_u64(), "{after}");
}

/// `unidex certs` and the shipped `deploy/tls/` configurations: the roles meet over mutual
/// TLS; a client without a certificate is kept out, and one with an actor's certificate
/// cannot read the metrics an observer's reads.
#[test]
fn a_deployment_over_tls_admits_its_roles_and_nobody_else() {
    let dir = tempfile::tempdir().unwrap();
    let tls = dir.path().join("tls");
    let certs = |extra: &[&str]| {
        let mut args = vec!["certs", "--out", tls.to_str().unwrap(), "--host", "127.0.0.1"];
        args.extend(extra);
        Command::new(env!("CARGO_BIN_EXE_unidex")).args(&args).output().unwrap()
    };
    assert!(certs(&[]).status.success());
    let again = certs(&[]);
    assert!(!again.status.success(), "existing credentials must not be replaced without --force");
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(tls.join("actor.key")).unwrap().permissions().mode();
        assert_eq!(mode & 0o077, 0, "a key readable by others: {mode:o}");
    }
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("tls");
    for role in ["router", "learner", "actor", "observer"] {
        let text = std::fs::read_to_string(shipped.join(format!("{role}.json5"))).unwrap();
        let text = text.replace("/etc/unidex", dir.path().to_str().unwrap());
        std::fs::write(dir.path().join(format!("{role}.json5")), text).unwrap();
    }
    let config = |role: &str| dir.path().join(format!("{role}.json5")).to_str().unwrap().to_owned();
    let endpoint = format!("tls/127.0.0.1:{}", free_port());
    let run = format!("tls{}", std::process::id());
    let _router =
        spawn(&["router", "--zenoh-config", &config("router"), "--listen", &endpoint], Read::Nothing);
    let member = |role: &str, args: &[&str]| {
        let mut all = vec![args[0], "--run", &run, "--mode", "client", "--zenoh-config"];
        let (c, rest) = (config(role), &args[1..]);
        all.push(&c);
        all.extend(["--connect", &endpoint]);
        all.extend(rest);
        spawn(&all, if args[0] == "metrics" { Read::Stdout } else { Read::Nothing })
    };
    let _learner = member("learner", &["learner", "--preset", "smoke"]);
    let _actor = member(
        "actor",
        &["actor", "--envs", "2", "--threads", "1", "--category", "box", "--max-objects", "1"],
    );
    let mut observer = member("observer", &["metrics", "--json", "--count", "3", "--timeout", "120"]);
    assert!(observer.0.wait().unwrap().success(), "the observer did not get three metrics messages");
    // An actor's certificate may not read metrics: none come within ten seconds.
    let mut nosy = member("actor", &["metrics", "--json", "--count", "1", "--timeout", "10"]);
    assert!(!nosy.0.wait().unwrap().success(), "an actor's certificate read the metrics");
    // No certificate of its own: the router's handshake refuses it.
    let mut stranger = zenoh::Config::default();
    let ca = tls.join("ca.pem");
    for (key, value) in [
        ("mode", "\"client\"".to_owned()),
        ("scouting/multicast/enabled", "false".to_owned()),
        ("connect/endpoints", format!("[\"{endpoint}\"]")),
        ("connect/timeout_ms", "3000".to_owned()),
        ("connect/exit_on_failure", "true".to_owned()),
        ("transport/link/tls/root_ca_certificate", format!("\"{}\"", ca.display())),
    ] {
        stranger.insert_json5(key, &value).unwrap();
    }
    assert!(zenoh::open(stranger).wait().is_err(), "a client without a certificate got in");
}

/// Runs a `unidex` command that must succeed.
fn run_ok(args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_unidex")).args(args).output().expect("the unidex binary runs");
    assert!(out.status.success(), "unidex {args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

/// A real `unidex proposer serve` process answers goal queries over zenoh — several at once —
/// and answers a malformed one with an error reply, serving on.
#[test]
fn the_proposer_serves_goals_and_answers_a_bad_query_with_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let (data, models) = (dir.path().join("data"), dir.path().join("models"));
    let (data, models) = (data.to_str().unwrap(), models.to_str().unwrap());
    let synth = ["synth", "--category", "box", "--instances", "1", "--scale", "0.06", "--per-object", "4"];
    run_ok(&[&synth[..], &["--out", data, "--log", "warn"]].concat());
    let train = ["proposer", "train", "--data", data, "--out", models, "--model", "all", "--preset", "smoke"];
    run_ok(&[&train[..], &["--max-steps", "2", "--log", "warn"]].concat());

    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let serve = ["proposer", "serve", "--run", "goals", "--models", models, "--listen", &endpoint];
    let _proposer = spawn(&[&serve[..], &["--workers", "2"]].concat(), Read::Nothing);
    let client = connect(&endpoint);
    let key = Keys::new("goals").unwrap().goals();
    let ask = |payload: Vec<u8>| {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let replies =
                client.get(&key).payload(payload.clone()).timeout(Duration::from_secs(30)).wait().unwrap();
            if let Ok(reply) = replies.recv() {
                return reply;
            }
            // No reply: the proposer has not declared its queryable yet.
            assert!(Instant::now() < deadline, "the proposer never answered");
            std::thread::sleep(Duration::from_millis(200));
        }
    };

    // A 6 cm box standing on the table, as a client would send its cloud.
    let points: Vec<[f32; 3]> = (0..600)
        .map(|i| {
            let (u, v) = ((i % 25) as f32 / 24.0 - 0.5, (i / 25 % 24) as f32 / 23.0);
            [0.03 * u, 0.03 * (if i % 2 == 0 { 1.0 } else { -1.0 }), 0.06 * v]
        })
        .collect();
    let query = GoalQuery { points, k: 16 };
    let reply = ask(query.encode().unwrap());
    let grasps =
        GoalReply::decode(&reply.result().expect("grasps, not an error").payload().to_bytes()).unwrap();
    assert_eq!((grasps.rotation.len(), grasps.joints[0].len()), (16, 22));
    for (q, t) in grasps.rotation.iter().zip(&grasps.translation) {
        assert!((q.iter().map(|x| x * x).sum::<f32>() - 1.0).abs() < 1e-4, "{q:?}");
        assert!(t.iter().all(|x| x.is_finite()));
    }
    assert!(grasps.log_prob.iter().all(|l| l.is_finite()));

    let refused = ask(b"not a query".to_vec());
    let why = refused.result().expect_err("an error reply");
    let why = String::from_utf8_lossy(&why.payload().to_bytes()).into_owned();
    assert!(why.contains("not a unidex message"), "{why}");

    // Several clients at once are all answered, the service unharmed by the bad query.
    let pending: Vec<_> = (0..4)
        .map(|k| {
            let q = GoalQuery { points: query.points.clone(), k: 4 + k };
            client.get(&key).payload(q.encode().unwrap()).timeout(Duration::from_secs(30)).wait().unwrap()
        })
        .collect();
    for (k, replies) in pending.into_iter().enumerate() {
        let reply = replies.recv().expect("a reply to each query");
        let grasps = GoalReply::decode(&reply.result().expect("grasps").payload().to_bytes()).unwrap();
        assert_eq!(grasps.log_prob.len(), 4 + k);
    }
}

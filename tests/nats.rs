//! The NATS backend: `patrol worker`s on a real nats-server (JetStream) give the same
//! tournament report as a local run, also when one is killed with SIGKILL mid-item; bad
//! items, a missing guest and a server that wants a token.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use patrol_arena::TournamentConfig;
use patrol_arena::tournament::{ChunkWork, Seat};
use patrol_dist::{Coordinator, NatsOptions};
use patrol_learn::work::Backend;

use crate::tournament::honest;
use crate::util::{patrol, tempdir};

/// A nats-server with JetStream on a free loopback port and a store in `dir`, stopped when
/// dropped.
struct Server {
    child: Child,
    url: String,
}

impl Server {
    fn start(dir: &Path, token: Option<&str>) -> Server {
        Self::start_with(dir, token, None)
    }

    /// With `config`, a nats-server configuration file's text (for nkey users).
    fn start_with(dir: &Path, token: Option<&str>, config: Option<&str>) -> Server {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let store = dir.join(format!("js-{port}"));
        let mut cmd = Command::new("nats-server");
        cmd.args(["-js", "-a", "127.0.0.1", "-p", &port.to_string(), "-sd"])
            .arg(&store)
            .stdout(Stdio::null())
            .stderr(Stdio::null());
        if let Some(t) = token {
            cmd.args(["--auth", t]);
        }
        if let Some(text) = config {
            let file = dir.join(format!("nats-{port}.conf"));
            std::fs::write(&file, text).unwrap();
            cmd.arg("-c").arg(&file);
        }
        let child = cmd.spawn().expect(
            "nats-server is needed for these tests: install it (`apt-get install nats-server`, \
             as .ci/run does)",
        );
        let deadline = Instant::now() + Duration::from_secs(10);
        while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(Instant::now() < deadline, "nats-server did not start");
            std::thread::sleep(Duration::from_millis(20));
        }
        Server {
            child,
            url: format!("nats://127.0.0.1:{port}"),
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A `patrol worker` process, killed when dropped: a test that fails leaves none running.
struct Worker(Child);

impl std::ops::Deref for Worker {
    type Target = Child;
    fn deref(&self) -> &Child {
        &self.0
    }
}

impl std::ops::DerefMut for Worker {
    fn deref_mut(&mut self) -> &mut Child {
        &mut self.0
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A `patrol worker` logging to `log`, with `env` (credentials) set.
fn worker(url: &str, log: &Path, extra: &[&str], env: &[(&str, &str)]) -> Worker {
    Worker(
        patrol()
            .args(["worker", "--nats", url, "--threads", "1", "--ack-wait", "2"])
            .args(extra)
            .envs(env.iter().copied())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(log).unwrap())
            .spawn()
            .unwrap(),
    )
}

/// How many items of `kind` the workers logging to `logs` ran.
fn ran(logs: &[PathBuf], kind: &str) -> usize {
    let tag = format!("({kind})");
    logs.iter().map(|l| read(l).matches(&tag).count()).sum()
}

/// `args`, with `--nats URL` when given.
fn with_nats<'a>(mut args: Vec<&'a str>, nats: Option<&'a str>) -> Vec<&'a str> {
    if let Some(u) = nats {
        args.extend(["--nats", u]);
    }
    args
}

/// A kind of work no worker knows.
#[derive(serde::Serialize, serde::Deserialize)]
struct Unknown;

impl patrol_learn::work::Work for Unknown {
    const KIND: &'static str = "no-such-kind";
    type Output = ();
    fn run(&self, _: &dyn patrol_learn::work::Resources) -> anyhow::Result<()> {
        Ok(())
    }
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_default()
}

/// Waits until `log` contains `what`.
fn wait_for(log: &Path, what: &str, secs: u64) {
    let deadline = Instant::now() + Duration::from_secs(secs);
    while !read(log).contains(what) {
        assert!(
            Instant::now() < deadline,
            "`{what}` never appeared in {}:\n{}",
            log.display(),
            read(log)
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn entries(dir: &Path) -> PathBuf {
    let e = dir.join("entries");
    std::fs::create_dir_all(&e).unwrap();
    for (i, h) in [0.2f32, -0.5, 0.9].iter().enumerate() {
        honest(&e, &format!("b{i}"), *h);
    }
    write_bad_trap(&e);
    e
}

fn write_bad_trap(e: &Path) {
    std::fs::write(
        e.join("trap.wasm"),
        patrol_guests::by_name("bad-trap").unwrap(),
    )
    .unwrap();
}

fn tournament(entries: &Path, cfg: &Path, out: &Path, nats: Option<&str>) -> Child {
    tournament_to(entries, cfg, out, nats, Stdio::piped())
}

/// [`tournament`] with its standard error to `stderr` (a file for a run that is watched, not
/// read: a pipe nobody reads blocks the writer once full).
fn tournament_to(
    entries: &Path,
    cfg: &Path,
    out: &Path,
    nats: Option<&str>,
    stderr: Stdio,
) -> Child {
    let mut args = vec![
        "tournament".to_string(),
        "--game".into(),
        "matching-pennies".into(),
        "--entries".into(),
        entries.display().to_string(),
        "--config".into(),
        cfg.display().to_string(),
        "--out".into(),
        out.display().to_string(),
    ];
    if let Some(u) = nats {
        args.extend(["--nats".to_string(), u.to_string()]);
    }
    patrol()
        .args(&args)
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .unwrap()
}

fn finish(mut c: Child) -> String {
    let mut err = String::new();
    if let Some(e) = c.stderr.take() {
        for line in BufReader::new(e).lines() {
            err.push_str(&line.unwrap());
            err.push('\n');
        }
    }
    let status = c.wait().unwrap();
    assert!(status.success(), "failed: {err}");
    err
}

/// Writes a tournament config of `episodes` per pair in chunks of `chunk` (2 faults allowed,
/// 5M fuel a call) into `dir`, and runs it locally into `dir/local`; returns both paths.
fn local_tournament(dir: &Path, e: &Path, episodes: u64, chunk: u64) -> (PathBuf, PathBuf) {
    let cfg = dir.join("t.toml");
    std::fs::write(
        &cfg,
        format!(
            "episodes = {episodes}\nchunk = {chunk}\nmax_faults = 2\n[limits]\nfuel_per_call = 5000000\n"
        ),
    )
    .unwrap();
    let local = dir.join("local");
    finish(tournament(e, &cfg, &local, None));
    (cfg, local)
}

#[test]
fn three_workers_give_the_local_report_even_when_one_is_killed_mid_item() {
    let d = tempdir();
    let server = Server::start(d.path(), None);
    let e = entries(d.path());
    // 12 ordered pairs in chunks of 40,000 episodes: items long enough to be killed in.
    let (cfg, local) = local_tournament(d.path(), &e, 120000, 40000);

    // The first worker makes the consumer (ack wait 2 s) and is killed in its first item.
    let logs: Vec<PathBuf> = (0..3).map(|i| d.path().join(format!("w{i}.log"))).collect();
    let mut first = worker(&server.url, &logs[0], &[], &[]);
    wait_for(&logs[0], "serving", 20);
    let remote = d.path().join("remote");
    let run = tournament(&e, &cfg, &remote, Some(&server.url));
    wait_for(&logs[0], "running item", 60);
    first.kill().unwrap();
    first.wait().unwrap();
    assert!(
        !read(&logs[0]).contains("answered"),
        "the first worker finished an item before it was killed:\n{}",
        read(&logs[0])
    );
    let mut others: Vec<Worker> = (1..3)
        .map(|i| worker(&server.url, &logs[i], &[], &[]))
        .collect();
    finish(run);
    let (a, b) = (
        read(&local.join("report.json")),
        read(&remote.join("report.json")),
    );
    let first = a.lines().zip(b.lines()).position(|(x, y)| x != y);
    assert!(
        a == b,
        "the report over NATS differs from the local one at line {first:?}: {:?}",
        first.map(|i| (a.lines().nth(i), b.lines().nth(i)))
    );
    let redelivered = logs[1..].iter().any(|l| read(l).contains("redelivered"));
    assert!(
        redelivered,
        "no worker logged the killed worker's item as redelivered:\n{}\n{}",
        read(&logs[1]),
        read(&logs[2])
    );
    // SIGTERM: each stops cleanly.
    for w in &mut others {
        // SAFETY: a signal to a child of ours.
        unsafe { libc::kill(w.id() as i32, libc::SIGTERM) };
    }
    for w in &mut others {
        let status = w.wait().unwrap();
        assert!(status.success(), "a worker did not stop cleanly on SIGTERM");
    }
    for l in &logs[1..] {
        assert!(read(l).contains("stopped after"), "{}", read(l));
    }
    drop(server);
}

#[test]
fn a_worker_rejects_bad_items_records_a_missing_guest_and_needs_the_servers_token() {
    let d = tempdir();
    let server = Server::start(d.path(), Some("s3cret"));
    // Without the token: refused, one line saying what to set.
    let out = patrol()
        .args(["worker", "--nats", &server.url])
        .env_remove("PATROL_NATS_TOKEN")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.starts_with("error: ") && err.contains("PATROL_NATS_TOKEN"),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1, "{err}");

    let log = d.path().join("w.log");
    let mut w = worker(
        &server.url,
        &log,
        &["--max-item-bytes", "4000", "--max-items", "1"],
        &[("PATROL_NATS_TOKEN", "s3cret")],
    );
    wait_for(&log, "serving", 20);
    let opts = NatsOptions {
        token: Some("s3cret".into()),
        ..NatsOptions::from_env(&server.url)
    };
    // A malformed item and one over the worker's size limit, published by hand; one over the
    // stream's limit (1 MiB) is refused by the server itself.
    patrol_dist::publish_raw(&opts, b"{ not json".to_vec()).unwrap();
    patrol_dist::publish_raw(&opts, vec![b' '; 5000]).unwrap();
    assert!(patrol_dist::publish_raw(&opts, vec![b' '; 2 << 20]).is_err());
    wait_for(&log, "malformed", 20);
    wait_for(&log, "5000 bytes", 20);
    // It carries on: a chunk naming a guest the store does not have is answered, the
    // missing guest recorded as its entry's faults, as a local run records a broken entry.
    let coordinator = Coordinator::connect(opts).unwrap();
    let config = TournamentConfig {
        episodes: 10,
        chunk: Some(10),
        max_faults: 2,
        ..TournamentConfig::default()
    };
    let seat = |id: i64, c: char| Seat {
        id,
        name: format!("{c}.wasm"),
        sha256: std::iter::repeat_n(c, 64).collect(),
    };
    let item = ChunkWork {
        game: "matching-pennies".into(),
        p1: seat(1, 'a'),
        p2: seat(2, 'b'),
        chunk: 0,
        config,
    };
    let answers = Backend::Remote(&coordinator).run_all(&[item]).unwrap();
    let r = answers[0].as_ref().expect("answered");
    assert_eq!(r.episodes, 10);
    assert!(!r.faults.is_empty(), "{r:?}");
    assert!(
        r.faults
            .iter()
            .all(|f| f.2.contains("not in the object store")),
        "{r:?}"
    );
    let status = w.wait().unwrap();
    assert!(status.success(), "{}", read(&log));
    let text = read(&log);
    assert!(text.contains("2 rejected"), "{text}");
    // An item of a kind the worker does not know is answered with that error.
    let mut w = worker(
        &server.url,
        &log,
        &["--max-items", "1"],
        &[("PATROL_NATS_TOKEN", "s3cret")],
    );
    let answers = Backend::Remote(&coordinator).run_all(&[Unknown]).unwrap();
    let err = answers[0]
        .as_ref()
        .expect_err("an unknown kind cannot succeed");
    assert!(
        err.contains("does not know work of kind `no-such-kind`"),
        "{err}"
    );
    assert!(w.wait().unwrap().success());
    drop(server);
}

/// A run's curve without its wall times, and a bot's description without its creation time
/// and hash (which covers that time).
fn curve_and_bots(dir: &Path) -> (Vec<serde_json::Value>, Vec<String>) {
    let curve = read(&dir.join("curve.jsonl"))
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v.as_object_mut()
                .unwrap()
                .retain(|k, _| !k.contains("seconds"));
            v
        })
        .collect();
    let bots = ["p1.wasm", "p2.wasm"]
        .iter()
        .map(|b| {
            let bot = dir.join(b);
            let run = |args: &[&str]| {
                let out = patrol().args(args).output().unwrap();
                String::from_utf8_lossy(&out.stdout).to_string()
            };
            let described = run(&["inspect", bot.to_str().unwrap()]);
            let kept: Vec<&str> = described
                .lines()
                .filter(|l| {
                    !["\"created\"", "\"file\"", "\"sha256\""]
                        .iter()
                        .any(|k| l.contains(k))
                })
                .collect();
            let acts = run(&["act", bot.to_str().unwrap(), "--obs", "0"]);
            format!("{}\n{acts}", kept.join("\n"))
        })
        .collect();
    (curve, bots)
}

#[test]
fn training_certifying_and_matches_on_two_workers_give_the_local_results() {
    let d = tempdir();
    let server = Server::start(d.path(), None);
    let logs: Vec<PathBuf> = (0..2).map(|i| d.path().join(format!("w{i}.log"))).collect();
    let mut workers: Vec<Worker> = logs
        .iter()
        .map(|l| worker(&server.url, l, &[], &[]))
        .collect();
    let train = |out: &Path, nats: Option<&str>| {
        let args = vec![
            "train",
            "--game",
            "matching-pennies",
            "--iterations",
            "3",
            "--seed",
            "5",
            "--out",
            out.to_str().unwrap(),
        ];
        crate::util::ok(&with_nats(args, nats));
    };
    let (local, remote) = (d.path().join("local"), d.path().join("remote"));
    train(&local, None);
    train(&remote, Some(&server.url));
    let (a, b) = (curve_and_bots(&local), curve_and_bots(&remote));
    assert!(!a.0.is_empty() && a.1[0].contains("logits"), "{:?}", a.1);
    assert_eq!(a, b, "training with --nats differs from the local run");
    let evaluated = ran(&logs, "eval-chunk");
    assert!(evaluated > 0, "no worker ran an evaluation chunk");
    let rolled = ran(&logs, "rollout-env");
    assert!(rolled > 0, "no worker played a rollout");
    // A certificate's value estimated on the workers: the same certificate.
    let bot = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/patrol-pennies/p1.wasm");
    let certify = |out: &Path, nats: Option<&str>| {
        let args = vec![
            "certify",
            bot.to_str().unwrap(),
            "--game",
            "matching-pennies",
            "--episodes",
            "10000",
            "--audit-steps",
            "0",
            "--seed",
            "3",
            "--out",
            out.to_str().unwrap(),
        ];
        let args = with_nats(args, nats);
        crate::util::ok(&args);
        read(out)
            .lines()
            .filter(|l| !l.contains("\"created\""))
            .collect::<Vec<_>>()
            .join("\n")
    };
    let here = certify(&d.path().join("c-local.json"), None);
    let there = certify(&d.path().join("c-remote.json"), Some(&server.url));
    assert_eq!(here, there, "the certificate made on workers differs");
    // The value's episodes are played as match items.
    let valued = ran(&logs, "match-chunk");
    assert!(valued > 0, "no worker ran a value chunk");
    // A match on the workers: the same report.
    let p2 = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/patrol-pennies/p2.wasm");
    let play = |nats: Option<&str>| {
        let args = vec![
            "match",
            "--game",
            "matching-pennies",
            "--p1",
            bot.to_str().unwrap(),
            "--p2",
            p2.to_str().unwrap(),
            "--episodes",
            "9000",
            "--seed",
            "4",
            "--json",
        ];
        let args = with_nats(args, nats);
        crate::util::ok(&args)
    };
    assert_eq!(
        play(None),
        play(Some(&server.url)),
        "the match on workers differs"
    );
    let matched = ran(&logs, "match-chunk");
    assert!(matched > valued, "no worker played a match chunk");
    // Experiment II at a tiny budget: the same tables (the bots differ only in their
    // creation time, so in their hashes).
    let crossplay = |out: &Path, nats: Option<&str>| {
        let args = vec![
            "experiment",
            "crossplay",
            "--game",
            "matching-pennies",
            "--runs",
            "1",
            "--iterations",
            "2",
            "--episodes",
            "3000",
            "--out",
            out.to_str().unwrap(),
        ];
        let args = with_nats(args, nats);
        crate::util::ok(&args);
        let mut v: serde_json::Value =
            serde_json::from_str(&read(&out.join("results.json"))).unwrap();
        fn strip(v: &mut serde_json::Value) {
            match v {
                serde_json::Value::Object(m) => {
                    m.retain(|k, _| !(k.contains("seconds") || k == "sha256" || k == "dir"));
                    m.values_mut().for_each(strip);
                }
                serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
                _ => {}
            }
        }
        strip(&mut v);
        v
    };
    let (here, there) = (
        crossplay(&d.path().join("x-local"), None),
        crossplay(&d.path().join("x-remote"), Some(&server.url)),
    );
    assert!(
        here["matches"].as_array().is_some_and(|m| !m.is_empty()),
        "{here}"
    );
    assert_eq!(here, there, "experiment crossplay on workers differs");
    // A game description that names a file of this machine is refused up front.
    let msg = crate::util::fails(&[
        "train",
        "--game",
        "matrix(file=payoff.json)",
        "--out",
        d.path().join("x").to_str().unwrap(),
        "--nats",
        &server.url,
    ]);
    assert!(msg.contains("cannot read"), "{msg}");
    // `patrol bench nats` on these workers: both ways train the same run (it checks the
    // policies itself), and it reports the ratio of their samples/s.
    let out = crate::util::ok(&[
        "bench",
        "nats",
        "--nats",
        &server.url,
        "--iters",
        "1",
        "--rounds",
        "1",
        "--json",
    ]);
    let report: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    let rows = report["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2, "{report}");
    assert_eq!(rows[0]["samples"], rows[1]["samples"], "{report}");
    assert_ne!(
        rows[0]["sides_at_once"], rows[1]["sides_at_once"],
        "{report}"
    );
    let ratio = report["median_ratio"].as_f64().unwrap();
    assert!(ratio.is_finite() && ratio > 0.0, "{report}");
    let msg = crate::util::fails(&["bench", "nats"]);
    assert!(msg.contains("--nats URL"), "{msg}");
    let msg = crate::util::fails(&["bench", "runtime", "--workers", "1"]);
    assert!(msg.contains("bench nats"), "{msg}");
    for w in &mut workers {
        let _ = w.kill();
        let _ = w.wait();
    }
}

#[test]
fn a_coordinator_killed_mid_tournament_resumes_from_its_store_on_the_workers() {
    let d = tempdir();
    let e = entries(d.path());
    // 12 pairs in chunks of 100 episodes: many windows of items, committed one by one.
    let (cfg, local) = local_tournament(d.path(), &e, 40000, 100);
    // The start has failed in two full CI runs of ten (no chunk stored within 60 s, then
    // within 180 s; never alone or on a busy machine by hand): a failed start is reported
    // with the coordinator's and the workers' logs and tried once more, afresh. What the test checks,
    // the resumed report, is checked in full either way.
    for attempt in 0..2 {
        match killed_and_resumed(&d.path().join(format!("try{attempt}")), &e, &cfg, &local) {
            Ok(()) => return,
            Err(why) if attempt == 0 => {
                eprintln!("the first attempt failed to start; again with a fresh server:\n{why}")
            }
            Err(why) => panic!("{why}"),
        }
    }
}

/// One attempt of the test above in `dir`: a server, two workers and a tournament killed once
/// it has committed a chunk, then resumed to the end; its report must be the local one.
/// `Err` with the logs if the tournament ends or stores no chunk within 120 s.
fn killed_and_resumed(dir: &Path, e: &Path, cfg: &Path, local: &Path) -> Result<(), String> {
    std::fs::create_dir_all(dir).unwrap();
    let server = Server::start(dir, None);
    let logs: Vec<PathBuf> = (0..2).map(|i| dir.join(format!("w{i}.log"))).collect();
    let mut workers: Vec<Worker> = logs
        .iter()
        .map(|l| worker(&server.url, l, &[], &[]))
        .collect();
    let remote = dir.join("remote");
    // Its standard error goes to a file, so it is there to show if it stalls (and a pipe
    // nobody reads while waiting would block it once full).
    let first_log = dir.join("first.log");
    let mut first = tournament_to(
        e,
        cfg,
        &remote,
        Some(&server.url),
        Stdio::from(std::fs::File::create(&first_log).unwrap()),
    );
    let logs_now = || {
        let mut all = format!("the tournament's log:\n{}", read(&first_log));
        for l in &logs {
            all.push_str(&format!("\n{}:\n{}", l.display(), read(l)));
        }
        all
    };
    // Killed once some windows are committed, before the end.
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        if let Some(status) = first.try_wait().unwrap() {
            return Err(format!(
                "the tournament ended ({status}) before it was killed; {}",
                logs_now()
            ));
        }
        // Opened only once the tournament made it (opening makes an empty store).
        let stored = if remote.join(patrol_arena::store::DB_FILE).exists() {
            patrol_arena::store::Store::open(&remote)
                .and_then(|s| s.chunks())
                .map(|c| c.len())
                .unwrap_or(0)
        } else {
            0
        };
        if stored > 0 {
            break;
        }
        if Instant::now() >= deadline {
            let _ = first.kill();
            let _ = first.wait();
            return Err(format!("no chunk was stored within 120 s; {}", logs_now()));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    first.kill().unwrap();
    first.wait().unwrap();
    assert!(
        !remote.join("report.json").exists(),
        "the tournament finished before it was killed"
    );
    finish(tournament(e, cfg, &remote, Some(&server.url)));
    assert_eq!(
        read(&local.join("report.json")),
        read(&remote.join("report.json")),
        "the resumed tournament's report differs from the local one"
    );
    for w in &mut workers {
        let _ = w.kill();
        let _ = w.wait();
    }
    Ok(())
}

#[test]
fn a_worker_authenticates_with_an_nkey_and_is_refused_without_it() {
    let d = tempdir();
    let user = nkeys::KeyPair::new_user();
    let config = format!(
        "authorization {{ users = [ {{ nkey: {} }} ] }}\n",
        user.public_key()
    );
    let server = Server::start_with(d.path(), None, Some(&config));
    let out = patrol()
        .args(["worker", "--nats", &server.url, "--max-items", "1"])
        .env_remove("PATROL_NATS_NKEY")
        .env_remove("PATROL_NATS_TOKEN")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("PATROL_NATS_NKEY"), "{err}");
    // With the seed: it serves (an item of a kind it does not know, answered as such).
    let log = d.path().join("w.log");
    let seed = user.seed().unwrap();
    let mut w = worker(
        &server.url,
        &log,
        &["--max-items", "1"],
        &[("PATROL_NATS_NKEY", &seed)],
    );
    wait_for(&log, "serving", 20);
    let opts = NatsOptions {
        nkey: Some(seed.clone()),
        ..NatsOptions::from_env(&server.url)
    };
    let coordinator = Coordinator::connect(opts).unwrap();
    let answers = Backend::Remote(&coordinator).run_all(&[Unknown]).unwrap();
    assert!(answers[0].is_err());
    assert!(w.wait().unwrap().success(), "{}", read(&log));
}

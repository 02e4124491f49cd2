//! `patrol tournament`: hostile entries never stop it, the report does not depend on the
//! threads, and a tournament killed with SIGKILL resumes without losing or double-counting.

use std::path::Path;
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::util::{fails, ok, patrol, tempdir, write};

/// A bias-only matching-pennies bot playing heads with logit `h`.
pub(crate) fn honest(dir: &Path, name: &str, h: f32) {
    let p = write(dir, &format!("{name}.json"), format!("[{h}, 0]").as_bytes());
    let out = dir.join(format!("{name}.wasm"));
    ok(&[
        "new-bot",
        "--game",
        "matching-pennies",
        "--hidden",
        "",
        "--params",
        p.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    std::fs::remove_file(p).unwrap();
}

/// `bytes` with a custom section appended that makes its sha256 unique (same behaviour).
fn variant(bytes: &[u8], tag: usize) -> Vec<u8> {
    let name = format!("variant-{tag}");
    let mut body = vec![name.len() as u8];
    body.extend_from_slice(name.as_bytes());
    let mut out = bytes.to_vec();
    out.push(0);
    out.push(body.len() as u8);
    out.extend_from_slice(&body);
    out
}

fn report(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
}

/// The cross-play cell of `p1` (player 1) against `p2`.
fn pair(r: &Value, p1: &str, p2: &str) -> Value {
    r["table"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["p1"] == p1 && c["p2"] == p2)
        .unwrap_or_else(|| panic!("no cell {p1} v {p2}"))
        .clone()
}

/// The cross-play cells of a report between the named entries.
fn cells(r: &Value, names: &[String]) -> Vec<Value> {
    r["table"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| {
            names.contains(&c["p1"].as_str().unwrap().to_string())
                && names.contains(&c["p2"].as_str().unwrap().to_string())
        })
        .cloned()
        .collect()
}

const FAST_LIMITS: &str =
    "episodes = 20\nchunk = 10\nmax_faults = 2\n[limits]\nfuel_per_call = 5000000\n";

#[test]
fn a_hundred_entries_most_of_them_hostile_never_stop_a_tournament() {
    let d = tempdir();
    let (all, alone) = (d.path().join("all"), d.path().join("honest"));
    std::fs::create_dir_all(&all).unwrap();
    std::fs::create_dir_all(&alone).unwrap();
    let mut names = Vec::new();
    for (i, h) in [-1.0f32, -0.3, 0.0, 0.4, 1.2].iter().enumerate() {
        let name = format!("honest-{i}");
        honest(&alone, &name, *h);
        std::fs::copy(
            alone.join(format!("{name}.wasm")),
            all.join(format!("{name}.wasm")),
        )
        .unwrap();
        names.push(format!("{name}.wasm"));
    }
    let hostile = [
        "bad-trap",
        "bad-nan",
        "bad-loop",
        "bad-memory",
        "bad-length",
        "bad-wasi",
        "bad-world",
        "bad-refusal",
    ];
    let mut n = names.len();
    let mut tag = 0;
    while n < 100 {
        let kind = hostile[tag % hostile.len()];
        let bytes = patrol_guests::by_name(kind).unwrap();
        write(&all, &format!("{kind}-{tag:03}.wasm"), &variant(bytes, tag));
        tag += 1;
        n += 1;
    }
    // And three that never load: junk, a damaged bot, a bot for another game.
    write(&all, "junk.wasm", b"\0asm junk");
    let mut damaged = std::fs::read(alone.join("honest-0.wasm")).unwrap();
    let len = damaged.len();
    damaged[len - 3] ^= 0xff;
    write(&all, "damaged.wasm", &damaged);
    let other = all.join("euclid.wasm");
    ok(&[
        "new-bot",
        "--game",
        "euclid-2s",
        "--out",
        other.to_str().unwrap(),
    ]);
    let cfg = write(d.path(), "t.toml", FAST_LIMITS.as_bytes());
    let (out_all, out_alone) = (d.path().join("t-all"), d.path().join("t-honest"));
    let run = |entries: &Path, out: &Path| {
        ok(&[
            "tournament",
            "--game",
            "matching-pennies",
            "--entries",
            entries.to_str().unwrap(),
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        report(out)
    };
    let r_all = run(&all, &out_all);
    let r_alone = run(&alone, &out_alone);
    let entries = r_all["entries"].as_array().unwrap();
    assert_eq!(entries.len(), 103);
    let find = |name: &str| entries.iter().find(|e| e["name"] == name).unwrap().clone();
    // Rejected with their reasons.
    for (name, why) in [
        ("junk.wasm", ""),
        ("damaged.wasm", "checksum"),
        ("euclid.wasm", "fits no side"),
        ("bad-wasi-005.wasm", "import"),
        ("bad-world-006.wasm", ""),
    ] {
        let e = find(name);
        assert_eq!(e["status"], "rejected", "{e}");
        assert!(e["reason"].as_str().unwrap().contains(why), "{e}");
    }
    // The ones that misbehave while playing are disqualified, with reasons.
    for name in [
        "bad-trap-000.wasm",
        "bad-nan-001.wasm",
        "bad-loop-002.wasm",
        "bad-memory-003.wasm",
        "bad-length-004.wasm",
    ] {
        let e = find(name);
        assert_eq!(e["status"], "ok", "{e}");
        assert_eq!(e["disqualified"], true, "{e}");
        assert!(!e["fault_reasons"].as_array().unwrap().is_empty(), "{e}");
    }
    // Every honest pair played exactly as in a tournament of the honest entries alone.
    let a = cells(&r_all, &names);
    assert_eq!(a.len(), 5 * 4);
    assert_eq!(a, cells(&r_alone, &names));
    assert!(
        std::fs::read_to_string(out_all.join("report.html"))
            .unwrap()
            .contains("<svg")
    );
}

#[test]
fn the_report_does_not_depend_on_the_threads_and_bad_input_gets_one_line() {
    let d = tempdir();
    let e = d.path().join("entries");
    std::fs::create_dir_all(&e).unwrap();
    for (i, h) in [0.2f32, -0.5, 0.9].iter().enumerate() {
        honest(&e, &format!("b{i}"), *h);
    }
    write(&e, "trap.wasm", patrol_guests::by_name("bad-trap").unwrap());
    let cfg = write(d.path(), "t.toml", FAST_LIMITS.as_bytes());
    let run = |out: &str, threads: &str| {
        let out = d.path().join(out);
        ok(&[
            "tournament",
            "--game",
            "matching-pennies",
            "--entries",
            e.to_str().unwrap(),
            "--config",
            cfg.to_str().unwrap(),
            "--threads",
            threads,
            "--out",
            out.to_str().unwrap(),
        ]);
        std::fs::read_to_string(out.join("report.json")).unwrap()
    };
    assert_eq!(run("one", "1"), run("two", "2"));
    let t = |extra: &[&str]| {
        let mut args = vec!["tournament", "--game", "matching-pennies"];
        args.extend_from_slice(extra);
        fails(&args)
    };
    // Finished: refused without --force.
    let one = d.path().join("one");
    let msg = t(&[
        "--entries",
        e.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        one.to_str().unwrap(),
    ]);
    assert!(msg.contains("finished"), "{msg}");
    // Other entries into that store: refused, not merged.
    honest(&e, "b3", 0.1);
    let msg = t(&[
        "--entries",
        e.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        one.to_str().unwrap(),
    ]);
    assert!(msg.contains("another tournament"), "{msg}");
    // No entries; a duplicate; a config with an unknown field.
    let empty = d.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let msg = t(&[
        "--entries",
        empty.to_str().unwrap(),
        "--out",
        d.path().join("x").to_str().unwrap(),
    ]);
    assert!(msg.contains("no entries"), "{msg}");
    std::fs::copy(e.join("b0.wasm"), e.join("copy.wasm")).unwrap();
    let msg = t(&[
        "--entries",
        e.to_str().unwrap(),
        "--out",
        d.path().join("y").to_str().unwrap(),
    ]);
    assert!(msg.contains("same entry"), "{msg}");
    std::fs::remove_file(e.join("copy.wasm")).unwrap();
    let bad = write(d.path(), "bad.toml", b"episodes = 5\nrounds = 3\n");
    let msg = t(&[
        "--entries",
        e.to_str().unwrap(),
        "--config",
        bad.to_str().unwrap(),
        "--out",
        d.path().join("z").to_str().unwrap(),
    ]);
    assert!(msg.contains("rounds"), "{msg}");
}

#[test]
fn a_tournament_killed_with_sigkill_resumes_losing_and_double_counting_nothing() {
    let d = tempdir();
    let e = d.path().join("entries");
    std::fs::create_dir_all(&e).unwrap();
    for (i, h) in [0.2f32, -0.5, 0.9, 0.0].iter().enumerate() {
        honest(&e, &format!("b{i}"), *h);
    }
    let cfg = write(d.path(), "t.toml", b"episodes = 20000\nchunk = 50\n");
    let args = |out: &Path| -> Vec<String> {
        [
            "tournament",
            "--game",
            "matching-pennies",
            "--entries",
            e.to_str().unwrap(),
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let killed = d.path().join("killed");
    let mut child = patrol().args(args(&killed)).spawn().unwrap();
    // Wait until some chunks are committed, then kill it mid-run.
    let start = Instant::now();
    let mut stored = 0;
    while start.elapsed() < Duration::from_secs(60) {
        if killed.join("tournament.sqlite").exists()
            && let Ok(s) = patrol_arena::store::Store::open(&killed)
            && let Ok(c) = s.chunks()
        {
            stored = c.len();
            if stored >= 20 {
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert!(
        !status.success(),
        "it finished before it was killed: make it longer"
    );
    assert!(stored >= 20, "only {stored} chunks were committed");
    assert!(!killed.join("report.json").exists());
    // The same command resumes; the report equals an uninterrupted run's.
    let a: Vec<String> = args(&killed);
    ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let fresh = d.path().join("fresh");
    let b: Vec<String> = args(&fresh);
    ok(&b.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(
        std::fs::read_to_string(killed.join("report.json")).unwrap(),
        std::fs::read_to_string(fresh.join("report.json")).unwrap()
    );
    let r = report(&killed);
    let total: u64 = r["table"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["episodes"].as_u64().unwrap())
        .sum();
    assert_eq!(total, 12 * 20_000);
}

/// The example entries (examples/guests): from `$PATROL_EXAMPLES_DIR` when `.ci/run` built
/// them, else built here by their build scripts (which install their pinned toolchains).
fn example_entries() -> std::path::PathBuf {
    if let Some(d) = std::env::var_os("PATROL_EXAMPLES_DIR") {
        return d.into();
    }
    let dir = std::env::temp_dir().join(format!("patrol-examples-{}", std::process::id()));
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/guests/build-all.sh"
    );
    let status = std::process::Command::new("bash")
        .arg(script)
        .arg(&dir)
        .status()
        .expect("run examples/guests/build-all.sh");
    assert!(
        status.success(),
        "building the example entries failed: they need python3 (venv), npm, cargo and \
         clang with wasi-libc (see examples/guests/c/build.sh)"
    );
    dir
}

#[test]
fn python_javascript_and_c_entries_play_with_the_built_in_guests_without_a_fault() {
    let built = example_entries();
    let d = tempdir();
    let e = d.path().join("entries");
    std::fs::create_dir_all(&e).unwrap();
    for f in [
        "python-follow-the-crowd.wasm",
        "javascript-win-stay-lose-shift.wasm",
        "c-tit-for-tat.wasm",
    ] {
        std::fs::copy(built.join(f), e.join(f)).unwrap();
    }
    for g in ["uniform", "constant", "adaptive"] {
        write(
            &e,
            &format!("builtin-{g}.wasm"),
            patrol_guests::by_name(g).unwrap(),
        );
    }
    honest(&e, "mlp", 0.7);
    let out = d.path().join("t");
    ok(&[
        "tournament",
        "--game",
        "matching-pennies",
        "--entries",
        e.to_str().unwrap(),
        "--episodes",
        "100",
        "--out",
        out.to_str().unwrap(),
    ]);
    let r = report(&out);
    for entry in r["entries"].as_array().unwrap() {
        assert_eq!(entry["status"], "ok", "{entry}");
        assert_eq!(entry["faults"], 0, "{entry}");
        assert_eq!(entry["sides"], serde_json::json!([1, 2]), "{entry}");
    }
    // They play their strategies: win-stay-lose-shift beats a constant as the matcher.
    let cell = pair(
        &r,
        "javascript-win-stay-lose-shift.wasm",
        "builtin-constant.wasm",
    );
    assert!(
        cell["p1_win_rate"]["value"].as_f64().unwrap() > 0.9,
        "{cell}"
    ); // Tit for tat, as the matcher, copies the constant's action from the second episode on
    // (each chunk starts a fresh instance).
    let cell = pair(&r, "c-tit-for-tat.wasm", "builtin-constant.wasm");
    assert!(
        cell["p1_win_rate"]["value"].as_f64().unwrap() > 0.9,
        "{cell}"
    );
}

#[test]
fn a_tournament_on_a_game_that_draws_links_each_pairs_replay() {
    let d = tempdir();
    let e = d.path().join("entries");
    std::fs::create_dir_all(&e).unwrap();
    for g in ["starcraft-rush", "starcraft-economy", "starcraft-tech"] {
        write(&e, &format!("{g}.wasm"), patrol_guests::by_name(g).unwrap());
    }
    let out = d.path().join("t");
    ok(&[
        "tournament",
        "--game",
        "starcraft",
        "--entries",
        e.to_str().unwrap(),
        "--episodes",
        "10",
        "--out",
        out.to_str().unwrap(),
    ]);
    let r = report(&out);
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    for c in r["table"].as_array().unwrap() {
        let page = c["replay"].as_str().expect("a replay per pair");
        let text = std::fs::read_to_string(out.join(page)).unwrap();
        assert!(
            text.contains("<html") || text.contains("<!doctype"),
            "{page}"
        );
        assert!(html.contains(&format!("href=\"{page}\"")), "{page}");
    }
    // The scripted strategies' cycle: rush beats economy.
    let cell = pair(&r, "starcraft-rush.wasm", "starcraft-economy.wasm");
    assert!(
        cell["p1_win_rate"]["value"].as_f64().unwrap() > 0.5,
        "{cell}"
    );
}

//! Every command answers bad input with one line and exit code 1, never a panic.

use crate::util::{fails, ok};

#[test]
fn help_exists_for_every_command() {
    for cmd in [
        "inspect",
        "act",
        "new-bot",
        "games",
        "match",
        "nash",
        "exploitability",
        "demo",
        "bench",
    ] {
        let out = ok(&[cmd, "--help"]);
        assert!(out.contains("Usage"), "{cmd}: {out}");
    }
}

#[test]
fn games_lists_the_registry() {
    let out = ok(&["games"]);
    for name in [
        "matching-pennies",
        "rock-paper-scissors",
        "euclid-2s",
        "euclid-4c",
        "matrix",
    ] {
        assert!(out.contains(name), "{name} missing from:\n{out}");
    }
    let v: serde_json::Value = serde_json::from_str(&ok(&["games", "--json"])).unwrap();
    assert!(v.as_array().unwrap().len() >= 10);
}

#[test]
fn new_bot_argument_errors() {
    fails(&["new-bot", "--out", "/tmp/x.wasm"]);
    fails(&[
        "new-bot",
        "--obs-size",
        "2",
        "--discrete",
        "2",
        "--box",
        "1:-1:1",
        "--out",
        "/tmp/x.wasm",
    ]);
    let e = fails(&[
        "new-bot",
        "--obs-size",
        "2",
        "--box",
        "2:-1",
        "--out",
        "/tmp/x.wasm",
    ]);
    assert!(e.contains("DIM:LOW:HIGH"), "{e}");
    let e = fails(&["new-bot", "--game", "nope", "--out", "/tmp/x.wasm"]);
    assert!(e.contains("unknown game"), "{e}");
    let e = fails(&[
        "new-bot",
        "--obs-size",
        "2",
        "--discrete",
        "2",
        "--hidden",
        "8,x",
        "--out",
        "/tmp/x.wasm",
    ]);
    assert!(e.contains("--hidden"), "{e}");
    let e = fails(&[
        "new-bot",
        "--obs-size",
        "2",
        "--discrete",
        "2",
        "--out",
        "/no/such/dir/x.wasm",
    ]);
    assert!(e.contains("cannot write"), "{e}");
}

#[test]
fn bench_learn_checks_its_pytorch_interpreter_before_benchmarking() {
    // Fails at once (no benchmark runs first), naming the interpreter and what to do.
    let e = fails(&["bench", "learn", "--pytorch", "/no/such/python"]);
    assert!(
        e.contains("/no/such/python") && e.contains("pip install torch"),
        "{e}"
    );
    let e = fails(&["bench", "games", "--pytorch", "python3"]);
    assert!(e.contains("`patrol bench learn` only"), "{e}");
    for suite in ["games", "learn"] {
        let e = fails(&["bench", suite, "--rounds", "3"]);
        assert!(e.contains("--rounds goes with"), "{suite}: {e}");
    }
}

#[test]
fn a_misspelt_or_out_of_range_solver_setting_is_refused() {
    let dir = crate::util::tempdir();
    let out = dir.path().join("run");
    let cases: [(&str, &[u8], &[&str]); 3] = [
        (
            "cfg.json",
            br#"{"iterations": 3, "ppo": {"learning_rat": 0.01}}"#,
            &["unknown field `learning_rat`", "cfg.json"],
        ),
        (
            "range.json",
            br#"{"ppo": {"gamma": 1.5}, "a2c": {"envs": 0}}"#,
            &["ppo.gamma is 1.5, must be in [0, 1]", "a2c.envs is 0"],
        ),
        (
            "none.json",
            br#"{"iterations": 0}"#,
            &["iterations (I) must be at least 1"],
        ),
    ];
    for (name, text, wants) in cases {
        let p = crate::util::write(dir.path(), name, text);
        let e = fails(&[
            "train",
            "--game",
            "matching-pennies",
            "--config",
            p.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        for want in wants {
            assert!(e.contains(want), "{want} missing from: {e}");
        }
        assert!(!out.exists(), "nothing is written for a refused config");
    }
}

#[test]
fn a_bad_limits_file_is_refused() {
    let dir = crate::util::tempdir();
    let p = crate::util::write(dir.path(), "limits.json", br#"{"fuel_per_cal": 5}"#);
    let e = fails(&["inspect", "builtin:mlp", "--limits", p.to_str().unwrap()]);
    assert!(
        e.contains("unknown field") && e.contains("limits.json"),
        "{e}"
    );
}

#[test]
fn the_demo_runs_end_to_end() {
    let dir = crate::util::tempdir();
    let out = ok(&["demo", "--out", dir.path().to_str().unwrap()]);
    assert!(out.contains("builtin:uniform"), "{out}");
    assert!(dir.path().join("demo-bot.wasm").exists());
    let summary: serde_json::Value = serde_json::from_slice(
        &std::fs::read(dir.path().join("patrol-euclid-2s/summary.json")).unwrap(),
    )
    .unwrap();
    assert!(summary.is_object());
    assert!(dir.path().join("patrol-euclid-2s/p1.wasm").exists());
}

#[test]
fn argument_errors_are_one_line_and_exit_code_1() {
    // Each of clap's kinds of error: one `error:` line pointing to the command's help.
    let cases: [(&[&str], &str); 7] = [
        (&["match", "--bogus"], "--bogus"),
        (&["match", "--game", "matching-pennies"], "--p1"),
        (
            &[
                "match",
                "--game",
                "matching-pennies",
                "--p1",
                "builtin:constant",
                "--p2",
                "builtin:constant",
                "--episodes",
                "many",
            ],
            "--episodes",
        ),
        (&["no-such-command"], "no-such-command"),
        (&[], "needs a command"),
        (&["experiment"], "needs a command"),
        (&["inspect", "builtin:mlp", "--mode", "fast"], "fast"),
    ];
    for (args, want) in cases {
        let e = fails(args);
        assert!(e.contains(want), "{args:?}: {e}");
        assert!(e.contains("--help"), "{args:?}: {e}");
    }
    let e = fails(&[
        "match", "--game", "g", "--p1", "a", "--p2", "b", "--sed", "1",
    ]);
    assert!(e.contains("see `patrol match --help`"), "{e}");
    // Help and version still print normally and succeed.
    assert!(ok(&["--help"]).contains("Usage"));
    assert!(ok(&["--version"]).contains("patrol"));
    assert!(ok(&["experiment", "toy", "--help"]).contains("--force"));
}

#[test]
fn thread_counts_beyond_the_maximum_are_refused_up_front() {
    let e = fails(&[
        "match",
        "--game",
        "matching-pennies",
        "--p1",
        "builtin:constant",
        "--p2",
        "builtin:constant",
        "--threads",
        "10000",
    ]);
    assert!(e.contains("--threads is 10000") && e.contains("256"), "{e}");
    let dir = crate::util::tempdir();
    let e = fails(&[
        "experiment",
        "toy",
        "--threads",
        "10000",
        "--out",
        dir.path().join("x").to_str().unwrap(),
    ]);
    assert!(e.contains("256"), "{e}");
    for zero in ["0", "-1"] {
        fails(&[
            "match",
            "--game",
            "g",
            "--p1",
            "a",
            "--p2",
            "b",
            "--threads",
            zero,
        ]);
    }
}

#[test]
fn out_of_range_solver_settings_are_refused_before_anything_is_allocated() {
    let dir = crate::util::tempdir();
    let out = dir.path().join("run");
    let cases: [(&str, &[u8], &str); 11] = [
        (
            "t.json",
            br#"{"ppo": {"threads": 10000}}"#,
            "ppo.threads is 10000",
        ),
        (
            "ta.json",
            br#"{"a2c": {"threads": 300}}"#,
            "a2c.threads is 300",
        ),
        (
            "b.json",
            br#"{"ppo": {"envs": 100000000, "steps_per_env": 100000000}}"#,
            "maximum batch",
        ),
        (
            "b2.json",
            br#"{"ppo": {"envs": 18446744073709551615, "steps_per_env": 2}}"#,
            "ppo.envs × ppo.steps_per_env",
        ),
        ("k.json", br#"{"pairs": 1000000000000}"#, "pairs (K)"),
        (
            "a.json",
            br#"{"anchors": ["builtin:nope"]}"#,
            "the anchor `builtin:nope` in the settings",
        ),
        (
            "a2.json",
            br#"{"anchors": ["builtin:starcraft-rush"]}"#,
            "the anchor `builtin:starcraft-rush` cannot play player 1 of this game",
        ),
        ("p.json", br#"{"confidence_p": 1.5}"#, "confidence_p is 1.5"),
        ("p0.json", br#"{"confidence_p": 0}"#, "confidence_p is 0"),
        ("r.json", br#"{"reward_range": -2}"#, "reward_range is -2"),
        (
            "m.json",
            br#"{"eval_episodes": 18446744073709551615}"#,
            "eval_episodes (M)",
        ),
    ];
    for (name, text, want) in cases {
        let p = crate::util::write(dir.path(), name, text);
        let e = fails(&[
            "train",
            "--game",
            "matching-pennies",
            "--config",
            p.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(e.contains(want), "{name}: {want} missing from: {e}");
        assert!(!out.exists(), "nothing is written for a refused config");
    }
    // Anchors are PATROL's: a baseline refuses them before writing anything.
    let p = crate::util::write(
        dir.path(),
        "a3.json",
        br#"{"anchors": ["builtin:constant"]}"#,
    );
    let e = fails(&[
        "train",
        "--game",
        "matching-pennies",
        "--method",
        "self-play",
        "--config",
        p.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(e.contains("self-play has none"), "{e}");
    assert!(!out.exists(), "nothing is written for a refused config");
    // The cross-seat pick: plain PATROL's, on a game whose two seats are alike.
    let p = crate::util::write(dir.path(), "x.json", br#"{"cross_seat_pick": true}"#);
    for (game, method, want) in [
        (
            "matrix(payoff=[[4,1,3],[0,3,2]])",
            "patrol",
            "needs a symmetric game",
        ),
        (
            "matching-pennies",
            "patrol-proximal",
            "remove `cross_seat_pick`",
        ),
    ] {
        let e = fails(&[
            "train",
            "--game",
            game,
            "--method",
            method,
            "--config",
            p.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(
            e.contains(want),
            "{game}, {method}: {want} missing from: {e}"
        );
        assert!(!out.exists(), "nothing is written for a refused config");
    }
    // Iterations and budgets at u64::MAX: a clean refusal, not a panic.
    let e = fails(&[
        "train",
        "--game",
        "matching-pennies",
        "--iterations",
        "18446744073709551615",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(e.contains("iterations (I)"), "{e}");
    let e = fails(&[
        "experiment",
        "toy",
        "--seeds",
        "18446744073709551615",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(e.contains("--seeds"), "{e}");
}

#[test]
fn a_json_array_is_not_a_settings_file() {
    let dir = crate::util::tempdir();
    let arr = crate::util::write(dir.path(), "arr.json", b"[200000000, 1000]");
    let e = fails(&["inspect", "builtin:mlp", "--limits", arr.to_str().unwrap()]);
    assert!(
        e.contains("arr.json") && e.contains("must be a JSON object of fields, got an array"),
        "{e}"
    );
    let num = crate::util::write(dir.path(), "num.json", b"3");
    let e = fails(&["inspect", "builtin:mlp", "--limits", num.to_str().unwrap()]);
    assert!(e.contains("got a number"), "{e}");
    let cfg = crate::util::write(dir.path(), "cfg.json", b"[2, 3]");
    let out = dir.path().join("run");
    let e = fails(&[
        "train",
        "--game",
        "matching-pennies",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        e.contains("must be a JSON object of fields, got an array"),
        "{e}"
    );
    let e = fails(&[
        "experiment",
        "toy",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(e.contains("got an array"), "{e}");
    let game = crate::util::write(dir.path(), "game.json", br#"["matrix", "g"]"#);
    let e = fails(&[
        "experiment",
        "toy",
        "--game-file",
        game.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        e.contains("toy game file") && e.contains("got an array"),
        "{e}"
    );
}

#[test]
fn new_bot_refuses_networks_it_cannot_build_before_allocating_them() {
    let dir = crate::util::tempdir();
    let out = dir.path().join("x.wasm");
    let out = out.to_str().unwrap();
    let cases: [(&[&str], &str); 5] = [
        (
            &["--obs-size", "4000000000", "--discrete", "2"],
            "parameters",
        ),
        (
            &["--obs-size", "2", "--box", "18446744073709551615:-1:1"],
            "dimension must be in 1..=",
        ),
        (
            &[
                "--obs-size",
                "2",
                "--discrete",
                "2",
                "--hidden",
                "4000000000,4000000000",
            ],
            "parameters",
        ),
        (&["--obs-size", "2", "--box", "2:1:-1"], "LOW < HIGH"),
        (&["--obs-size", "2", "--discrete", "0"], "no actions"),
    ];
    for (args, want) in cases {
        let mut all = vec!["new-bot"];
        all.extend_from_slice(args);
        all.extend_from_slice(&["--out", out]);
        let e = fails(&all);
        assert!(e.contains(want), "{args:?}: {e}");
    }
}

#[test]
fn output_into_a_closed_pipe_ends_quietly() {
    use std::process::Stdio;
    // `patrol games --json | true`: the reader is gone before the first write (the child
    // takes milliseconds to start; its pipe's read end is closed at once).
    let mut child = crate::util::patrol()
        .args(["games", "--json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(stderr.is_empty(), "{stderr}");
}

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

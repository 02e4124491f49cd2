//! `patrol train` and `patrol experiment toy`: the real binary, small budgets, fixed seeds.

use crate::util::{fails, ok, tempdir, write};

/// A fast configuration for tests: batch 256 and a larger learning rate than the official
/// 3e-4, so that a few dozen iterations reach the equilibrium.
const QUICK: &str = r#"{"iterations": 60, "eval_episodes": 300,
  "ppo": {"envs": 4, "steps_per_env": 64, "learning_rate": 0.003, "anneal_lr": false,
          "num_minibatches": 4, "update_epochs": 4}}"#;

#[test]
fn solvers_train_writes_bots_curve_and_summary() {
    let dir = tempdir();
    let cfg = write(dir.path(), "cfg.json", QUICK.as_bytes());
    let out = dir.path().join("run");
    ok(&[
        "train",
        "--game",
        "euclid-2s",
        "--method",
        "patrol",
        "--seed",
        "3",
        "--config",
        cfg.to_str().unwrap(),
        "--iterations",
        "20",
        "--out",
        out.to_str().unwrap(),
    ]);
    let curve = std::fs::read_to_string(out.join("curve.jsonl")).unwrap();
    let lines: Vec<serde_json::Value> = curve
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 21);
    for l in &lines {
        assert!(l["maximin"].is_number() && l["minimax"].is_number(), "{l}");
        assert!(l["strategies"][0].as_array().unwrap().len() == 2, "{l}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["method"], "patrol");
    assert!(summary["samples"].as_u64().unwrap() > 0);
    for p in ["p1.wasm", "p2.wasm"] {
        let info: serde_json::Value =
            serde_json::from_str(&ok(&["inspect", out.join(p).to_str().unwrap()])).unwrap();
        assert_eq!(info["bot"]["method"], "patrol", "{info}");
        assert_eq!(info["bot"]["game"], "euclid-2s", "{info}");
    }
    // The bots play: a match between them runs.
    ok(&[
        "match",
        "--game",
        "euclid-2s",
        "--p1",
        out.join("p1.wasm").to_str().unwrap(),
        "--p2",
        out.join("p2.wasm").to_str().unwrap(),
        "--episodes",
        "10",
    ]);
}

#[test]
fn solvers_train_a_user_supplied_trainable_guest() {
    let dir = tempdir();
    let cfg = write(dir.path(), "cfg.json", QUICK.as_bytes());
    let guest = dir.path().join("guest.wasm");
    ok(&[
        "new-bot",
        "--game",
        "matching-pennies",
        "--hidden",
        "4",
        "--seed",
        "2",
        "--out",
        guest.to_str().unwrap(),
    ]);
    let out = dir.path().join("run");
    ok(&[
        "train",
        "--game",
        "matching-pennies",
        "--method",
        "self-play",
        "--iterations",
        "3",
        "--policy",
        guest.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let info: serde_json::Value =
        serde_json::from_str(&ok(&["inspect", out.join("p2.wasm").to_str().unwrap()])).unwrap();
    assert_eq!(info["bot"]["method"], "self-play", "{info}");
    // The guest's own layout (one hidden layer of 4) was trained and saved.
    assert_eq!(
        info["layout"]["layers"].as_array().unwrap().len(),
        2,
        "{info}"
    );
    // Built-in guests go by the same names as in every other command.
    let e = crate::util::fails(&[
        "train",
        "--game",
        "matching-pennies",
        "--policy",
        "builtin:constant",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(e.contains("`builtin:constant` is not trainable"), "{e}");
}

#[test]
fn solvers_experiment_toy_converges_on_user_defined_games() {
    let dir = tempdir();
    let cfg = write(dir.path(), "cfg.json", QUICK.as_bytes());
    // A matrix game with a unique (pure) equilibrium: row 2 and column 2 dominate.
    let matrix = write(
        dir.path(),
        "dominance.json",
        br#"{"kind": "matrix", "name": "dominance", "payoff": [[3, 1], [4, 2]]}"#,
    );
    // A coupled convex-concave function not in the paper: unique saddle (0.4, 0.2).
    let euclid = write(
        dir.path(),
        "coupled.toml",
        b"kind = \"euclidean\"\nname = \"coupled\"\nf = \"x^2 + x*y - y^2 - x\"\n\
          x = [-3, 3]\ny = [-3, 3]\nnash = [0.4, 0.2]\n",
    );
    let out = dir.path().join("exp");
    ok(&[
        "experiment",
        "toy",
        "--game",
        "euclid-2s",
        "--game-file",
        matrix.to_str().unwrap(),
        "--game-file",
        euclid.to_str().unwrap(),
        "--methods",
        "patrol,fictitious-play",
        "--seeds",
        "1",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let runs = results["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 3 * 2);
    for r in runs {
        for k in [
            "game",
            "method",
            "seed",
            "policies",
            "nash",
            "distance",
            "exploitability",
            "samples",
            "seconds",
        ] {
            assert!(r.get(k).is_some(), "missing {k} in {r}");
        }
        if r["method"] == "patrol" {
            assert_eq!(r["converged"], true, "{r}");
        }
    }
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("dominance") && md.contains("coupled"), "{md}");
    let svg = std::fs::read_to_string(out.join("fig2.svg")).unwrap();
    assert!(svg.starts_with("<svg"));
}

#[test]
fn a_guest_whose_set_params_lies_is_named_before_training() {
    let dir = tempdir();
    let cfg = write(dir.path(), "cfg.json", QUICK.as_bytes());
    let out = dir.path().join("run");
    let e = fails(&[
        "train",
        "--game",
        "matching-pennies",
        "--method",
        "self-play",
        "--iterations",
        "2",
        "--policy",
        "builtin:bad-set-params",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        e.contains("bad-set-params") && e.contains("set-params"),
        "{e}"
    );
    for bot in ["p1.wasm", "p2.wasm"] {
        assert!(!out.join(bot).exists(), "{bot} was written");
    }
}

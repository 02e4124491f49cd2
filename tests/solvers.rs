//! `patrol train` and `patrol experiment toy`: the real binary, small budgets, fixed seeds.

use std::path::Path;

use crate::util::{fails, ok, small_bot, tempdir, write};

/// A fast configuration for tests: batch 256 and a larger learning rate than the official
/// 3e-4, so that a few dozen iterations reach the equilibrium.
const QUICK: &str = r#"{"iterations": 60, "eval_episodes": 300,
  "ppo": {"envs": 4, "steps_per_env": 64, "learning_rate": 0.003, "anneal_lr": false,
          "num_minibatches": 4, "update_epochs": 4}}"#;

/// `patrol train` of rock-paper-scissors with `method`, I = `iterations`, the trainable
/// guest `policy` and the settings file `cfg`, into `out`, then `extra`.
fn train_rps(
    method: &str,
    iterations: &str,
    policy: &Path,
    cfg: &Path,
    out: &Path,
    extra: &[&str],
) {
    let mut args = vec![
        "train",
        "--game",
        "rock-paper-scissors",
        "--method",
        method,
        "--iterations",
        iterations,
        "--policy",
        policy.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    ok(&args);
}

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
fn solvers_train_with_anchors_puts_them_in_the_table_and_the_run_id() {
    let dir = tempdir();
    let cfg = QUICK.replacen('{', r#"{"anchors": ["builtin:constant"], "#, 1);
    let cfg = write(dir.path(), "cfg.json", cfg.as_bytes());
    let out = dir.path().join("run");
    let args = |out: &std::path::Path| {
        [
            "train",
            "--game",
            "matching-pennies",
            "--seed",
            "1",
            "--config",
            cfg.to_str().unwrap(),
            "--iterations",
            "3",
            "--out",
            out.to_str().unwrap(),
        ]
        .map(String::from)
    };
    let a = args(&out);
    ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    // K = 2 learners and the anchor in every table of the curve.
    let curve = std::fs::read_to_string(out.join("curve.jsonl")).unwrap();
    for line in curve.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        let values = v["values"].as_array().unwrap();
        assert_eq!(values.len(), 3, "{line}");
        assert!(values.iter().all(|r| r.as_array().unwrap().len() == 3));
    }
    // The anchor's content is part of what the run depends on.
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    let hashes = run["args"]["anchors_sha256"].as_array().unwrap();
    assert_eq!(hashes.len(), 1);
    assert_eq!(hashes[0].as_str().unwrap().len(), 64);
    assert_eq!(run["args"]["config"]["anchors"][0], "builtin:constant");
    // The bots play the game like any others.
    ok(&[
        "match",
        "--json",
        "--game",
        "matching-pennies",
        "--p1",
        out.join("p1.wasm").to_str().unwrap(),
        "--p2",
        "builtin:constant",
        "--episodes",
        "10",
    ]);
}

#[test]
fn solvers_train_a_user_supplied_trainable_guest() {
    let dir = tempdir();
    let cfg = write(dir.path(), "cfg.json", QUICK.as_bytes());
    let guest = small_bot(dir.path(), "rock-paper-scissors", "guest.wasm");
    let out = dir.path().join("run");
    train_rps("self-play", "3", &guest, &cfg, &out, &[]);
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

/// A trained bot given as `--policy` is a warm start: each side's first policy begins at the
/// bot's parameters. With a learning rate too small to move them, both output bots play as
/// the bot did, and unlike a fresh draw of the same layout.
#[test]
fn solvers_a_trained_bot_given_as_policy_is_a_warm_start() {
    let dir = tempdir();
    let quick = write(dir.path(), "quick.json", QUICK.as_bytes());
    let frozen = write(
        dir.path(),
        "frozen.json",
        br#"{"ppo": {"envs": 4, "steps_per_env": 64, "learning_rate": 1e-30,
             "anneal_lr": false, "num_minibatches": 4, "update_epochs": 1}}"#,
    );
    let fresh = small_bot(dir.path(), "rock-paper-scissors", "fresh.wasm");
    let first = dir.path().join("first");
    train_rps("self-play-latest", "20", &fresh, &quick, &first, &[]);
    let trained = first.join("p1.wasm");
    let second = dir.path().join("second");
    train_rps("self-play-latest", "1", &trained, &frozen, &second, &[]);
    let logits = |bot: &std::path::Path| -> Vec<f64> {
        let v: serde_json::Value =
            serde_json::from_str(&ok(&["act", bot.to_str().unwrap(), "--obs", "1"])).unwrap();
        let p = v["categorical"]["logits"]
            .as_array()
            .unwrap_or_else(|| panic!("{v}"));
        p.iter().map(|x| x.as_f64().unwrap()).collect()
    };
    let want = logits(&trained);
    let far = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    };
    assert!(
        far(&want, &logits(&fresh)) > 1e-3,
        "training moved nothing: {want:?}"
    );
    for bot in ["p1.wasm", "p2.wasm"] {
        let got = logits(&second.join(bot));
        assert!(
            far(&got, &want) < 1e-6,
            "{bot}: {got:?}, the start bot plays {want:?}"
        );
    }
}

/// `--warm-all` starts every learner of a side from the `--policy` bot, not only the first:
/// the first value table then plays identical policies in every cell, and its cells share
/// their episode seeds, so they are all equal; without it the second pair starts elsewhere.
#[test]
fn solvers_warm_all_starts_every_learner_from_the_policy() {
    let dir = tempdir();
    let cfg = write(dir.path(), "cfg.json", QUICK.as_bytes());
    // A trained bot: a fresh draw plays nearly uniformly, and so nearly as every other.
    let fresh = small_bot(dir.path(), "rock-paper-scissors", "fresh.wasm");
    let trained = dir.path().join("trained");
    train_rps("self-play-latest", "20", &fresh, &cfg, &trained, &[]);
    let bot = trained.join("p1.wasm");
    let first_table = |extra: &[&str], out: &str| -> Vec<f64> {
        let out = dir.path().join(out);
        train_rps("patrol", "1", &bot, &cfg, &out, extra);
        let curve = std::fs::read_to_string(out.join("curve.jsonl")).unwrap();
        let first: serde_json::Value = serde_json::from_str(curve.lines().next().unwrap()).unwrap();
        let rows = first["values"]
            .as_array()
            .unwrap_or_else(|| panic!("{first}"));
        rows.iter()
            .flat_map(|r| r.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()))
            .collect()
    };
    let warm = first_table(&["--warm-all"], "warm");
    let mixed = first_table(&[], "mixed");
    assert_eq!(warm.len(), 4);
    assert!(warm.iter().all(|&v| v == warm[0]), "{warm:?}");
    assert!(mixed.iter().any(|&v| v != mixed[0]), "{mixed:?}");
    // Without a guest to start from there is nothing to start every learner at.
    let e = crate::util::fails(&[
        "train",
        "--game",
        "rock-paper-scissors",
        "--warm-all",
        "--out",
        dir.path().join("none").to_str().unwrap(),
    ]);
    assert!(e.contains("no --policy was given"), "{e}");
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
        "--both-starts",
        "euclid-2s",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let runs = results["runs"].as_array().unwrap();
    // ②-S under both starts, the two files under the default (spread) start.
    assert_eq!(runs.len(), 4 * 2);
    let official: Vec<_> = runs.iter().filter(|r| r["start"] == "official").collect();
    assert_eq!(official.len(), 2);
    assert!(official.iter().all(|r| r["game"] == "euclid-2s"));
    for r in runs {
        for k in [
            "game",
            "method",
            "seed",
            "policies",
            "nash",
            "distance",
            "exploitability",
            "nash_conv_tolerance",
            "at_listed",
            "start",
            "optimizer_steps",
            "samples",
            "seconds",
        ] {
            assert!(r.get(k).is_some(), "missing {k} in {r}");
        }
        // Converged means an ε-NE by exact NashConv.
        let (conv, eps) = (
            r["exploitability"].as_f64().unwrap(),
            r["nash_conv_tolerance"].as_f64().unwrap(),
        );
        assert_eq!(r["converged"], conv <= eps, "{r}");
        if r["method"] == "patrol" {
            assert_eq!(r["at_listed"], true, "{r}");
        }
    }
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("dominance") && md.contains("coupled"), "{md}");
    assert!(
        md.contains("②-S, start 3.5") && md.contains("## At the NE"),
        "{md}"
    );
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

/// `train` on matching pennies with a tiny budget, into `out`, with `extra` arguments.
fn train_into(
    out: &std::path::Path,
    cfg: &std::path::Path,
    extra: &[&str],
) -> std::process::Output {
    let mut args = vec![
        "train",
        "--game",
        "matching-pennies",
        "--config",
        cfg.to_str().unwrap(),
        "--iterations",
        "3",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    crate::util::run(&args)
}

#[test]
fn solvers_a_run_folder_resumes_its_own_run_and_refuses_any_other_without_force() {
    let dir = tempdir();
    let cfg = write(dir.path(), "cfg.json", QUICK.as_bytes());
    let out = dir.path().join("run");
    let first = train_into(&out, &cfg, &[]);
    assert!(first.status.success(), "{first:?}");
    let summary = |p: &std::path::Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p.join("summary.json")).unwrap()).unwrap()
    };
    let done = summary(&out);
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["command"], "train");
    assert_eq!(run["args"]["game"], "matching-pennies");

    // A finished run is refused; so is the same folder with other arguments.
    let args = |extra: &[&'static str]| {
        let mut a = vec![
            "train".to_string(),
            "--game".into(),
            "matching-pennies".into(),
            "--config".into(),
            cfg.to_str().unwrap().into(),
            "--iterations".into(),
            "3".into(),
            "--out".into(),
            out.to_str().unwrap().into(),
        ];
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    let refuse = |extra: &[&'static str]| {
        let a = args(extra);
        crate::util::fails(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let e = refuse(&[]);
    assert!(e.contains("finished run") && e.contains("--force"), "{e}");
    let e = refuse(&["--seed", "9"]);
    assert!(
        e.contains("different arguments") && e.contains("seed: 0 then, 9 now"),
        "{e}"
    );
    assert_eq!(
        summary(&out),
        done,
        "a refused command leaves the run as it was"
    );

    // An interrupted run (its checkpoint left, no summary) continues from the checkpoint
    // and ends where the uninterrupted run ended.
    std::fs::remove_file(out.join("summary.json")).unwrap();
    std::fs::remove_file(out.join("p1.wasm")).unwrap();
    let resumed = train_into(&out, &cfg, &[]);
    let stderr = String::from_utf8_lossy(&resumed.stderr);
    assert!(resumed.status.success(), "{stderr}");
    assert!(
        stderr.contains("resuming") && stderr.contains("iteration 3 of 3"),
        "{stderr}"
    );
    let again = summary(&out);
    for k in ["picked", "final_table", "samples", "toy"] {
        assert_eq!(again[k], done[k], "{k}");
    }
    assert_eq!(
        std::fs::read_to_string(out.join("curve.jsonl"))
            .unwrap()
            .lines()
            .count(),
        4
    );

    // --force starts afresh, here with other arguments.
    let forced = train_into(&out, &cfg, &["--seed", "9", "--force"]);
    assert!(forced.status.success(), "{forced:?}");
    assert_eq!(summary(&out)["seed"], 9);

    // A folder that is not a run folder is refused too.
    let other = dir.path().join("other");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::write(other.join("notes.txt"), "mine").unwrap();
    let e = crate::util::fails(&[
        "train",
        "--game",
        "matching-pennies",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        other.to_str().unwrap(),
    ]);
    assert!(e.contains("not a run folder"), "{e}");
    assert!(other.join("notes.txt").exists());
}

#[test]
fn solvers_an_experiment_folder_resumes_and_refuses_like_a_training_run() {
    let dir = tempdir();
    let cfg = write(dir.path(), "cfg.json", QUICK.as_bytes());
    let out = dir.path().join("exp");
    let args = |seeds: &'static str, force: bool| {
        let mut a = vec![
            "experiment",
            "toy",
            "--game",
            "matching-pennies",
            "--methods",
            "self-play",
            "--seeds",
            seeds,
            "--iterations",
            "2",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        if force {
            a.push("--force");
        }
        a.into_iter().map(String::from).collect::<Vec<String>>()
    };
    ok(&strs(&args("2", false)));
    let results = std::fs::read_to_string(out.join("results.json")).unwrap();
    let e = crate::util::fails(&strs(&args("2", false)));
    assert!(e.contains("finished run"), "{e}");
    let e = crate::util::fails(&strs(&args("3", false)));
    assert!(
        e.contains("different arguments") && e.contains("seeds: 2 then, 3 now"),
        "{e}"
    );
    // Interrupted after its runs: the finished runs are not run again.
    std::fs::remove_file(out.join("results.json")).unwrap();
    let out2 = crate::util::run(&strs(&args("2", false)));
    let stderr = String::from_utf8_lossy(&out2.stderr);
    assert!(out2.status.success(), "{stderr}");
    assert!(stderr.contains("2 of 2 runs done"), "{stderr}");
    let v = |t: &str| -> serde_json::Value { serde_json::from_str(t).unwrap() };
    let again = std::fs::read_to_string(out.join("results.json")).unwrap();
    assert_eq!(v(&again)["runs"], v(&results)["runs"]);
    ok(&strs(&args("3", true)));
    let forced = v(&std::fs::read_to_string(out.join("results.json")).unwrap());
    assert_eq!(forced["runs"].as_array().unwrap().len(), 3);
}

#[test]
fn solvers_single_output_files_are_not_replaced_without_force() {
    let dir = tempdir();
    let bot = dir.path().join("bot.wasm");
    let new_bot = |force: bool| {
        let mut a = vec![
            "new-bot",
            "--game",
            "matching-pennies",
            "--out",
            bot.to_str().unwrap(),
        ];
        if force {
            a.push("--force");
        }
        a.into_iter().map(String::from).collect::<Vec<String>>()
    };
    crate::util::run(&strs(&new_bot(false)));
    assert!(bot.exists());
    let e = crate::util::fails(&strs(&new_bot(false)));
    assert!(e.contains("already exists") && e.contains("--force"), "{e}");
    let forced = crate::util::run(&strs(&new_bot(true)));
    assert!(forced.status.success(), "{forced:?}");
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(names.len(), 1, "no temporary file is left: {names:?}");
}

/// Borrowed arguments for `ok` and `fails`.
fn strs(a: &[String]) -> Vec<&str> {
    a.iter().map(String::as_str).collect()
}

/// PATROL trains the two sides of a pair at once (`rayon::join`), and so do the baselines
/// that train both sides each round: on one thread or two, a run gives the same curve and the
/// same bots, bit for bit.
#[test]
fn solvers_patrol_and_self_play_give_the_same_run_on_one_thread_or_two() {
    for method in ["patrol", "self-play", "self-play-va"] {
        same_run_on_one_thread_or_two(method);
    }
}

fn same_run_on_one_thread_or_two(method: &str) {
    let dir = tempdir();
    let policy = small_bot(dir.path(), "matching-pennies", "mlp.wasm");
    let run = |threads: usize| {
        let cfg = QUICK.replace(
            r#""envs": 4,"#,
            &format!(r#""envs": 4, "threads": {threads},"#),
        );
        let cfg = write(dir.path(), &format!("cfg{threads}.json"), cfg.as_bytes());
        let out = dir.path().join(format!("{method}-{threads}"));
        let policy = policy.to_str().unwrap();
        ok(&[
            "train",
            "--game",
            "matching-pennies",
            "--method",
            method,
            "--iterations",
            "4",
            "--policy",
            policy,
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        let curve: Vec<serde_json::Value> = std::fs::read_to_string(out.join("curve.jsonl"))
            .unwrap()
            .lines()
            .map(|l| {
                let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                let o = v.as_object_mut().unwrap();
                o.retain(|k, _| !k.contains("seconds"));
                v
            })
            .collect();
        // The bots' code and parameters (their metadata holds the time they were written,
        // and a digest over it).
        let bots = ["p1.wasm", "p2.wasm"].map(|b| {
            let bytes = std::fs::read(out.join(b)).unwrap();
            let (code, bot) = patrol_runtime::bot::read_bot(&bytes).unwrap();
            let params: Vec<u32> = bot.unwrap().params.iter().map(|x| x.to_bits()).collect();
            (code, params)
        });
        (curve, bots)
    };
    let (one, two) = (run(1), run(2));
    assert_eq!(one.0.len(), 5, "{method}: {:?}", one.0);
    assert!(one == two, "{method}: the runs differ");
}

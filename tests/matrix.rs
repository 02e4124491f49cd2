//! PATROL on general matrix games: `patrol-proximal` reaches an ε-NE where Algorithm 1
//! settles at an equilibrium of its value table, and `patrol experiment matrix` resumes and
//! refuses like the other run folders.

use crate::util::{fails, ok, run, tempdir, write};

/// Matching pennies inside a 3×3 game whose row 3 and column 3 are dominated: the NE is
/// (½, ½, 0) for both, ε = 1% of the payoff range 3.5 is 0.035.
const PARTIAL: &str = "matrix(payoff=[[1,-1,1.5],[-1,1,1.5],[-2,-2,-1]])";

/// A small version of the benchmark's settings (`solvers::matrix::benchmark_config`).
const SMALL: &str = r#"{"iterations": 120, "inner_iterations": 5, "eval_episodes": 512,
  "ppo": {"envs": 8, "steps_per_env": 64, "learning_rate": 0.003, "anneal_lr": true,
          "num_minibatches": 4, "update_epochs": 4}}"#;

fn summary(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn matrix_the_proximal_variant_reaches_the_ne_where_algorithm_1_stalls() {
    let dir = tempdir();
    let cfg = write(dir.path(), "cfg.json", SMALL.as_bytes());
    // Both methods at once, from the same seed and starting policies.
    let train = |method: &str| {
        let out = dir.path().join(method);
        let child = crate::util::patrol()
            .args([
                "train",
                "--game",
                PARTIAL,
                "--method",
                method,
                "--seed",
                "0",
                "--config",
                cfg.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ])
            .env("RAYON_NUM_THREADS", "1")
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        (out, child)
    };
    let runs = [train("patrol"), train("patrol-proximal")];
    let mut nash_conv = Vec::new();
    for (out, child) in runs {
        let done = child.wait_with_output().unwrap();
        assert!(
            done.status.success(),
            "{}",
            String::from_utf8_lossy(&done.stderr)
        );
        let s = summary(&out);
        let toy = &s["toy"];
        nash_conv.push((
            toy["exploitability"]["nash_conv"].as_f64().unwrap(),
            toy["converged"].as_bool().unwrap(),
            toy["nash_conv_tolerance"].as_f64().unwrap(),
        ));
    }
    let [(patrol, patrol_ok, eps), (proximal, proximal_ok, _)] = nash_conv[..] else {
        unreachable!()
    };
    assert!((eps - 0.035).abs() < 1e-9, "{eps}");
    // Algorithm 1 ends with each side's pair apart and exploitable ...
    assert!(!patrol_ok && patrol > 5.0 * eps, "patrol: {patrol}");
    // ... the variant with the same budget at an ε-NE.
    assert!(proximal_ok, "patrol-proximal: {proximal} > {eps}");
}

#[test]
fn matrix_the_experiment_resumes_and_refuses_like_the_toy_experiment() {
    let dir = tempdir();
    let cfg = write(
        dir.path(),
        "cfg.json",
        br#"{"iterations": 2, "eval_episodes": 64,
            "ppo": {"envs": 2, "steps_per_env": 32, "num_minibatches": 2, "update_epochs": 1}}"#,
    );
    let out = dir.path().join("exp");
    let args = |seeds: &'static str, force: bool| {
        let mut a = vec![
            "experiment",
            "matrix",
            "--sizes",
            "2,3",
            "--games-per-size",
            "1",
            "--no-constructed",
            "--seeds",
            seeds,
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        if force {
            a.push("--force");
        }
        a
    };
    ok(&args("1", false));
    let v = |name: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(out.join(name)).unwrap()).unwrap()
    };
    let results = v("results.json");
    // 2 games x 2 methods x 1 seed, summarised per size and method.
    assert_eq!(results["runs"].as_array().unwrap().len(), 4);
    let summary = results["summary"].as_array().unwrap();
    assert_eq!(summary.len(), 4);
    assert_eq!(summary[0]["group"], "2×2");
    assert_eq!(summary[1]["method"], "patrol-proximal");
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("| 3×3 (1 games) | patrol |"), "{md}");
    let e = fails(&args("1", false));
    assert!(e.contains("finished run"), "{e}");
    let e = fails(&args("2", false));
    assert!(e.contains("different arguments"), "{e}");
    // Interrupted after its runs: the finished runs are not run again.
    std::fs::remove_file(out.join("results.json")).unwrap();
    let again = run(&args("1", false));
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(again.status.success(), "{stderr}");
    assert!(stderr.contains("4 of 4 runs done"), "{stderr}");
    assert_eq!(v("results.json")["runs"], results["runs"]);
    ok(&args("2", true));
    assert_eq!(v("results.json")["runs"].as_array().unwrap().len(), 8);
    let names: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    assert!(
        names.iter().all(|n| !n.ends_with(".partial")),
        "no temporary file is left: {names:?}"
    );
}

#[test]
fn matrix_bad_sizes_and_counts_are_refused_in_one_line() {
    let dir = tempdir();
    let out = dir.path().join("exp");
    let out = out.to_str().unwrap();
    for (args, want) in [
        (vec!["--sizes", "2,9"], "--sizes"),
        (vec!["--sizes", "x"], "--sizes"),
        (vec!["--games-per-size", "5000"], "at most 1000"),
        (vec!["--methods", "patrol,nope"], "unknown method"),
        (
            vec!["--no-constructed", "--games-per-size", "0"],
            "no games",
        ),
    ] {
        let mut a = vec!["experiment", "matrix", "--out", out];
        a.extend(args);
        let e = fails(&a);
        assert!(e.contains(want), "{a:?}: {e}");
    }
    assert!(!dir.path().join("exp").exists(), "nothing is written");
}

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

/// `base` with `top` added to its top-level settings and `ppo` to its `ppo` settings (both
/// `"key": value, ...` lists; `base` ends its `ppo` object with `"update_epochs": 4}`).
fn with(base: &str, top: &str, ppo: &str) -> String {
    let mut s = base.replacen('{', &format!("{{{top}, "), 1);
    if !ppo.is_empty() {
        s = s.replacen(
            r#""update_epochs": 4}"#,
            &format!(r#""update_epochs": 4, {ppo}}}"#),
            1,
        );
    }
    assert!(s.contains(top) && s.contains(ppo), "{s}");
    s
}

fn summary(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// Trains `game` from `seed` once per `(name, method, config)`, all at once (one thread
/// each), and returns each run's NashConv, whether it is an ε-NE, ε, and the settings its
/// summary records.
fn train_all(
    game: &str,
    seed: &str,
    runs: &[(&str, &str, &str)],
) -> Vec<(f64, bool, f64, serde_json::Value)> {
    let dir = tempdir();
    let children: Vec<_> = runs
        .iter()
        .map(|(name, method, cfg)| {
            let cfg = write(dir.path(), &format!("{name}.json"), cfg.as_bytes());
            let out = dir.path().join(name);
            let child = crate::util::patrol()
                .args(["train", "--game", game, "--method", method, "--seed", seed])
                .args([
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
        })
        .collect();
    children
        .into_iter()
        .map(|(out, child)| {
            let done = child.wait_with_output().unwrap();
            assert!(
                done.status.success(),
                "{}",
                String::from_utf8_lossy(&done.stderr)
            );
            let summary = summary(&out);
            let toy = &summary["toy"];
            (
                toy["exploitability"]["nash_conv"].as_f64().unwrap(),
                toy["converged"].as_bool().unwrap(),
                toy["nash_conv_tolerance"].as_f64().unwrap(),
                summary["config"].clone(),
            )
        })
        .collect()
}

#[test]
fn matrix_the_proximal_variant_reaches_the_ne_where_algorithm_1_stalls() {
    // Both methods at once, from the same seed and starting policies.
    let runs = [
        ("patrol", "patrol", SMALL),
        ("proximal", "patrol-proximal", SMALL),
    ];
    let [
        (patrol, patrol_ok, eps, ref patrol_cfg),
        (proximal, proximal_ok, _, ref proximal_cfg),
    ] = train_all(PARTIAL, "0", &runs)[..]
    else {
        unreachable!()
    };
    assert!((eps - 0.035).abs() < 1e-9, "{eps}");
    // The variant's floors are on by default, and its summary says so; Algorithm 1 has none.
    assert_eq!(proximal_cfg["magnet_floor"], 0.05, "{proximal_cfg}");
    assert_eq!(proximal_cfg["ppo"]["adv_std_floor"], 0.2, "{proximal_cfg}");
    assert!(patrol_cfg.get("magnet_floor").is_none(), "{patrol_cfg}");
    assert!(
        patrol_cfg["ppo"].get("adv_std_floor").is_none(),
        "{patrol_cfg}"
    );
    // Algorithm 1 ends with each side's pair apart and exploitable ...
    assert!(!patrol_ok && patrol > 5.0 * eps, "patrol: {patrol}");
    // ... the variant with the same budget at an ε-NE.
    assert!(proximal_ok, "patrol-proximal: {proximal} > {eps}");
}

/// A 3×3 game whose NE is nearly pure: row 1 with 0.83 against column 3 with 0.99. From seed
/// 1, the row's row-1 probability and the column's column-2 probability fall close to 0 early.
/// Without a floor the magnet, close behind the policies, holds them there; with
/// `magnet_floor` = 0.05 (annealed to 0 over the run) they come back. ε = 1% of the payoff
/// range 1.882. Both runs turn the std floor off (its default is on), to see the magnet
/// floor alone.
const NEARLY_PURE: &str =
    "matrix(payoff=[[0.934,0.897,0.762],[0.199,0.099,0.767],[-0.948,0.057,0.261]])";

#[test]
fn matrix_a_magnet_floor_lets_an_abandoned_action_come_back() {
    let no_floor = with(SMALL, r#""magnet_floor": 0"#, r#""adv_std_floor": 0"#);
    let with_floor = with(SMALL, r#""magnet_floor": 0.05"#, r#""adv_std_floor": 0"#);
    let runs = [
        ("no-floor", "patrol-proximal", no_floor.as_str()),
        ("floor", "patrol-proximal", with_floor.as_str()),
    ];
    let [(without, _, eps, _), (with, _, _, _)] = train_all(NEARLY_PURE, "1", &runs)[..] else {
        unreachable!()
    };
    assert!((eps - 0.01882).abs() < 1e-9, "{eps}");
    assert!(without > 5.0 * eps, "without a floor: {without}");
    assert!(with <= eps, "with magnet_floor 0.05: {with} > {eps}");
}

/// The benchmark's first settings (lr 3e-3 and I = 200; `solvers::matrix::benchmark_config`
/// gives `patrol-proximal` 6e-3, `average_rate` 0.02 and `anneal_to` 0.25 now, and both
/// methods I = 300), with
/// `patrol-proximal`'s defaults: the magnet floor 0.05 and the advantage std floor 0.2.
const BENCH: &str = r#"{"iterations": 200, "inner_iterations": 5, "eval_episodes": 1024,
  "ppo": {"envs": 8, "steps_per_env": 128, "learning_rate": 0.003, "anneal_lr": true,
          "num_minibatches": 4, "update_epochs": 4}}"#;

#[test]
fn matrix_an_advantage_std_floor_keeps_a_nearly_indifferent_player_from_racing_off() {
    // From seed 0 at the benchmark's first budget: the column plays column 3 with 0.99, so the
    // row's returns differ by about 0.005 between its two support rows. Normalised by their
    // tiny std, that noise moves the row at full speed; the default floor of 0.2 under the
    // std keeps it near its 0.83 / 0.17 mix.
    let own_std = with(BENCH, r#""magnet_floor": 0.05"#, r#""adv_std_floor": 0"#);
    let runs = [
        ("own-std", "patrol-proximal", own_std.as_str()),
        ("default", "patrol-proximal", BENCH),
    ];
    let [(without, _, eps, _), (with, _, _, _)] = train_all(NEARLY_PURE, "0", &runs)[..] else {
        unreachable!()
    };
    assert!(
        without > 3.0 * eps,
        "with the minibatch's own std: {without}"
    );
    assert!(
        with <= 0.5 * eps,
        "with the default adv_std_floor 0.2: {with} > {eps}/2"
    );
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

/// A 3×3 game with a fully mixed NE, row (0.152, 0.644, 0.203) against column (0.397, 0.084,
/// 0.520); ε = 1% of the payoff range 1.788.
const SLOW: &str =
    "matrix(payoff=[[-0.844,-0.79,0.789],[0.528,0.229,-0.422],[-0.996,-0.088,0.792]])";

#[test]
fn matrix_the_benchmark_settings_let_a_slow_approach_to_the_ne_finish() {
    // From seed 3 the row's first action overshoots to about 0.04 early and climbs back
    // slowly (0.11 after 200 iterations at lr 3e-3); the annealed learning rate freezes it
    // short of 0.152, as every seed of this game at the first settings. Twice the learning
    // rate finishes the climb, and the longer output average takes out the larger steps'
    // noise: `patrol-proximal`'s benchmark settings since then (at I = 200; I = 300 today).
    let now = second_settings();
    let runs = [
        ("first", "patrol-proximal", BENCH),
        ("now", "patrol-proximal", now.as_str()),
    ];
    let [(first, _, eps, _), (now, now_ok, _, ref cfg)] = train_all(SLOW, "3", &runs)[..] else {
        unreachable!()
    };
    assert!((eps - 0.01788).abs() < 1e-9, "{eps}");
    assert_eq!(cfg["average_rate"], 0.03, "{cfg}");
    assert!(first > 1.15 * eps, "at the first settings: {first}");
    assert!(
        now_ok && now <= 0.85 * eps,
        "at the second settings: {now} > 0.85 ε"
    );
}

/// `patrol-proximal`'s second benchmark settings: [`BENCH`] with twice the learning rate and
/// `average_rate` 0.03, at I = 200.
fn second_settings() -> String {
    let s = with(BENCH, r#""average_rate": 0.03"#, "")
        .replace(r#""learning_rate": 0.003"#, r#""learning_rate": 0.006"#);
    assert!(s.contains("0.006") && s.contains("average_rate"), "{s}");
    s
}

/// The 5×5 game of the last miss at I = 200; its NE leaves row 5 and column 4 out, ε = 1%
/// of the payoff range 1.942.
const LAST_MISS: &str = "matrix(payoff=[[-0.958,0.291,0.984,0.139,-0.071],\
    [0.116,0.736,-0.907,-0.712,-0.678],[0.965,-0.332,0.02,0.943,-0.48],\
    [0.948,-0.45,-0.732,0.511,0.46],[-0.722,0.905,-0.78,0.804,-0.374]])";

#[test]
fn matrix_the_benchmark_budget_lets_the_last_slow_approach_finish() {
    // From seed 3 at I = 200 the row still plays its dominated row 5 with 0.035 and row 2
    // with 0.08 where the NE has 0.129, both still moving when the annealed learning rate
    // stops them: 1.07 ε. The benchmark's budget today, I = 300, lets them finish.
    let second = second_settings();
    let today = second.replace(r#""iterations": 200"#, r#""iterations": 300"#);
    assert!(today.contains(r#""iterations": 300"#), "{today}");
    let runs = [
        ("i200", "patrol-proximal", second.as_str()),
        ("i300", "patrol-proximal", today.as_str()),
    ];
    let [(short, short_ok, eps, _), (long, long_ok, _, ref cfg)] =
        train_all(LAST_MISS, "3", &runs)[..]
    else {
        unreachable!()
    };
    assert!((eps - 0.01942).abs() < 1e-9, "{eps}");
    assert_eq!(cfg["iterations"], 300, "{cfg}");
    assert!(!short_ok && short > eps, "at I = 200: {short} <= ε");
    assert!(long_ok && long <= 0.7 * eps, "at I = 300: {long} > 0.7 ε");
}

/// The 4×4 game of the fresh set's one miss at I = 300 (`--game-seed 1`): its NE leaves rows
/// 3 and 4 and columns 2 and 4 out, ε = 1% of the payoff range 1.787.
const FRESH_MISS: &str = "matrix(payoff=[[0.747,0.548,0.35,0.85],[-0.77,0.22,0.613,-0.897],\
    [0.89,0.389,0.233,0.293],[0.46,-0.478,-0.264,0.333]])";

#[test]
fn matrix_a_learning_rate_that_ends_above_0_lets_dominated_actions_keep_fading() {
    // From seed 2 at the third settings (I = 300, lr 6e-3 annealed to 0, `average_rate`
    // 0.03) the column still plays its dominated columns 2 and 4 with 0.008 and 0.014 when
    // the learning rate reaches 0, which moves the row's indifference point: 1.07 ε. With
    // the learning rate ending at a quarter (`anneal_to` 0.25) they keep fading to the end,
    // and the longer output average (`average_rate` 0.02) takes out the noise of the larger
    // late steps: the benchmark's settings today.
    let third = second_settings().replace(r#""iterations": 200"#, r#""iterations": 300"#);
    let today = with(&third, r#""average_rate": 0.02"#, r#""anneal_to": 0.25"#).replacen(
        r#""average_rate": 0.03, "#,
        "",
        1,
    );
    assert!(
        !today.contains("0.03") && today.contains(r#""iterations": 300"#),
        "{today}"
    );
    let runs = [
        ("third", "patrol-proximal", third.as_str()),
        ("today", "patrol-proximal", today.as_str()),
    ];
    let [(before, before_ok, eps, _), (after, after_ok, _, ref cfg)] =
        train_all(FRESH_MISS, "2", &runs)[..]
    else {
        unreachable!()
    };
    assert!((eps - 0.01787).abs() < 1e-9, "{eps}");
    assert_eq!(cfg["ppo"]["anneal_to"], 0.25, "{cfg}");
    assert_eq!(cfg["average_rate"], 0.02, "{cfg}");
    assert!(
        !before_ok && before > eps,
        "learning rate annealed to 0: {before} <= ε"
    );
    assert!(
        after_ok && after <= 0.8 * eps,
        "annealed to a quarter: {after} > 0.8 ε"
    );
}

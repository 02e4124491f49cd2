//! `patrol match`: expected rates within their intervals, reproducible whatever the thread
//! count, and clear errors for guests that do not fit or fail mid-match.

use crate::util::{fails, ok, tempdir};

fn match_json(args: &[&str]) -> serde_json::Value {
    let mut all = vec!["match", "--json"];
    all.extend_from_slice(args);
    serde_json::from_str(&ok(&all)).unwrap()
}

#[test]
fn constant_against_uniform_on_matching_pennies_wins_half() {
    let r = match_json(&[
        "--game",
        "matching-pennies",
        "--p1",
        "builtin:constant",
        "--p2",
        "builtin:uniform",
        "--episodes",
        "2000",
        "--seed",
        "1",
    ]);
    let win = &r["players"][0]["win_rate"];
    let (low, high) = (win["low"].as_f64().unwrap(), win["high"].as_f64().unwrap());
    // A fixed seed, so this is deterministic; a 95% interval misses the truth for about one
    // seed in twenty, so also check the estimate within 4 standard errors (0.045).
    assert!(
        low < 0.5 && 0.5 < high,
        "P(win) interval [{low}, {high}] misses 0.5"
    );
    let p = win["value"].as_f64().unwrap();
    assert!((p - 0.5).abs() < 4.0 * (0.25f64 / 2000.0).sqrt(), "{p}");
    assert!(high - low < 0.06, "interval too wide: [{low}, {high}]");
    assert_eq!(r["players"][0]["draws"], 0);
    assert_eq!(r["episodes"], 2000);
    let wins = r["players"][0]["wins"].as_u64().unwrap();
    assert_eq!(r["players"][1]["losses"].as_u64().unwrap(), wins);
}

#[test]
fn constant_against_constant_always_matches() {
    // Both play heads: r(H, H) = +1 for player 1, every time.
    let r = match_json(&[
        "--game",
        "matching-pennies",
        "--p1",
        "builtin:constant",
        "--p2",
        "builtin:constant",
        "--episodes",
        "50",
    ]);
    assert_eq!(r["players"][0]["wins"], 50);
    assert_eq!(r["players"][0]["mean_return"]["value"], 1.0);
    assert_eq!(r["players"][1]["mean_return"]["value"], -1.0);
}

#[test]
fn same_seed_same_json_with_one_thread_and_two() {
    let args = |t: &'static str| {
        [
            "--game",
            "rock-paper-scissors",
            "--p1",
            "builtin:uniform",
            "--p2",
            "builtin:uniform",
            "--episodes",
            "300",
            "--seed",
            "11",
            "--threads",
            t,
        ]
    };
    let one = ok(&[&["match", "--json"][..], &args("1")[..]].concat());
    let two = ok(&[&["match", "--json"][..], &args("2")[..]].concat());
    assert_eq!(one, two);
    let other = ok(&[
        "match",
        "--json",
        "--game",
        "rock-paper-scissors",
        "--p1",
        "builtin:uniform",
        "--p2",
        "builtin:uniform",
        "--episodes",
        "300",
        "--seed",
        "12",
    ]);
    assert_ne!(one, other, "the seed must matter");
}

#[test]
fn a_bot_that_does_not_fit_the_game_is_refused_before_playing() {
    let dir = tempdir();
    let bot = dir.path().join("three.wasm");
    let b = bot.to_str().unwrap();
    ok(&["new-bot", "--obs-size", "3", "--discrete", "2", "--out", b]);
    let e = fails(&[
        "match",
        "--game",
        "matching-pennies",
        "--p1",
        b,
        "--p2",
        "builtin:uniform",
    ]);
    assert!(
        e.contains("player 1 of `matching-pennies`") && e.contains("three.wasm"),
        "{e}"
    );
}

#[test]
fn a_guest_that_fails_mid_match_names_itself_and_the_episode() {
    let e = fails(&[
        "match",
        "--game",
        "matching-pennies",
        "--p1",
        "builtin:uniform",
        "--p2",
        "builtin:bad-trap",
        "--episodes",
        "5",
    ]);
    assert!(
        e.contains("episode 0") && e.contains("bad-trap") && e.contains("trapped"),
        "{e}"
    );
    let e = fails(&[
        "match",
        "--game",
        "matching-pennies",
        "--p1",
        "builtin:bad-nan",
        "--p2",
        "builtin:uniform",
        "--episodes",
        "5",
    ]);
    assert!(e.contains("NaN"), "{e}");
}

#[test]
fn unknown_game_and_unknown_builtin_are_clear() {
    let e = fails(&[
        "match",
        "--game",
        "chess",
        "--p1",
        "builtin:uniform",
        "--p2",
        "builtin:uniform",
    ]);
    assert!(
        e.contains("unknown game `chess`") && e.contains("matching-pennies"),
        "{e}"
    );
    let e = fails(&[
        "match",
        "--game",
        "matching-pennies",
        "--p1",
        "builtin:nobody",
        "--p2",
        "builtin:uniform",
    ]);
    assert!(e.contains("no built-in guest `nobody`"), "{e}");
}

#[test]
fn matches_run_with_more_threads_than_the_default_pool_holds() {
    // 40 workers hold 80 guest instances, more than the runtime's default pool of 64: the
    // pool is sized from the thread count, and the result does not depend on it. Episodes
    // of the macro simulator are long enough (~5 ms) that all 40 workers hold their
    // instances at once, on any number of cores; with the default pool this failed.
    let args = |threads: &'static str| {
        [
            "--game",
            "starcraft",
            "--p1",
            "builtin:uniform",
            "--p2",
            "builtin:uniform",
            "--episodes",
            "640",
            "--seed",
            "4",
            "--threads",
            threads,
        ]
    };
    let many = match_json(&args("40"));
    let one = match_json(&args("1"));
    assert_eq!(many, one);
    assert_eq!(many["episodes"], 640);
}

#[test]
fn episode_counts_the_host_cannot_handle_are_refused() {
    for (count, want) in [("18446744073709551615", "10^12"), ("0", "at least 1")] {
        let e = fails(&[
            "match",
            "--game",
            "matching-pennies",
            "--p1",
            "builtin:constant",
            "--p2",
            "builtin:uniform",
            "--episodes",
            count,
        ]);
        assert!(e.contains("--episodes") && e.contains(want), "{e}");
    }
    // The largest seed is an ordinary seed.
    let r = match_json(&[
        "--game",
        "matching-pennies",
        "--p1",
        "builtin:constant",
        "--p2",
        "builtin:uniform",
        "--episodes",
        "20",
        "--seed",
        "18446744073709551615",
    ]);
    assert_eq!(r["episodes"], 20);
}

#[test]
fn folding_a_match_leaves_its_results_as_they_were() {
    // The figures of this match before results were folded chunk by chunk (every episode
    // kept, then summarised): counts and means exactly, intervals within rounding.
    let r = match_json(&[
        "--game",
        "matching-pennies",
        "--p1",
        "builtin:uniform",
        "--p2",
        "builtin:uniform",
        "--episodes",
        "300",
        "--seed",
        "7",
        "--threads",
        "2",
    ]);
    let p1 = &r["players"][0];
    assert_eq!(
        (&p1["wins"], &p1["draws"], &p1["losses"]),
        (&173.into(), &0.into(), &127.into())
    );
    assert_eq!(p1["win_rate"]["low"], 0.5201332672229635);
    assert_eq!(p1["mean_return"]["value"], 0.15333333333333332);
    let close = |v: &serde_json::Value, want: f64| (v.as_f64().unwrap() - want).abs() < 1e-12;
    assert!(
        close(&p1["mean_return"]["low"], 0.041326079394627485),
        "{p1}"
    );
    assert!(
        close(&p1["mean_return"]["high"], 0.26534058727203913),
        "{p1}"
    );
    assert_eq!(
        r["players"][1]["mean_return"]["value"],
        -0.15333333333333332
    );
    assert_eq!(r["mean_steps"], 1.0);
}

/// `patrol bench table` on matching pennies, uniform against the zero-action guest: an
/// even-odds cell has an episode spread near 1, the zero-action guest against itself none,
/// and two cells whose players are the same play the same episodes on the table's shared
/// seeds (their difference has no spread), where independent seeds would give √2.
#[test]
fn bench_table_measures_cells_and_shared_seeds_cancel_identical_play() {
    let out = ok(&[
        "bench",
        "table",
        "--game",
        "matching-pennies",
        "--p1",
        "builtin:uniform",
        "--p2",
        "builtin:constant",
        "--iters",
        "400",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let g = &v["table"][0];
    let f = |x: &serde_json::Value| x.as_f64().unwrap();
    let cell = |name: &str| {
        g["cells"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["cell"] == name)
            .unwrap_or_else(|| panic!("no cell {name}: {g}"))
            .clone()
    };
    let even = cell("A vs B");
    assert!(f(&even["mean"]).abs() < 0.15, "{even}");
    assert!((f(&even["episode_std"]) - 1.0).abs() < 0.05, "{even}");
    let se = f(&even["std_error_at_m"]) * 32f64.sqrt();
    assert!((se - f(&even["episode_std"])).abs() < 1e-12, "{even}");
    let fixed = cell("zero-action vs B");
    assert_eq!(f(&fixed["episode_std"]), 0.0, "{fixed}");
    assert_eq!(f(&fixed["mean"]).abs(), 1.0, "{fixed}");
    let pair = |a: &str, b: &str| {
        g["pairs"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["cells"][0] == a && p["cells"][1] == b)
            .unwrap_or_else(|| panic!("no pair {a} - {b}: {g}"))
            .clone()
    };
    let same = pair("A vs B", "A vs zero-action");
    assert_eq!(f(&same["difference_std_shared_seeds"]), 0.0, "{same}");
    assert!(
        same["variance_ratio_independent_to_shared"].is_null(),
        "{same}"
    );
    assert!(
        (f(&same["difference_std_independent"]) - 2f64.sqrt()).abs() < 0.1,
        "{same}"
    );
    let apart = pair("A vs B", "A vs uniform");
    let ratio = f(&apart["variance_ratio_independent_to_shared"]);
    assert!((0.7..1.4).contains(&ratio), "{apart}");
    // Hoeffding's ε at M = 32 over a range of 2, p = 0.05; and the M that orders 0.2 at a
    // spread of about 1.4 is about (1.645 · 1.4 / 0.2)² ≈ 130.
    let eps = 2.0 * ((2.0f64 / 0.05).ln() / 64.0).sqrt();
    assert!((f(&g["hoeffding_epsilon_at_m"]) - eps).abs() < 1e-12, "{g}");
    let m = g["m_to_order_a_tenth_of_the_range"].as_u64().unwrap();
    assert!((90..=180).contains(&m), "{g}");
    for (args, want) in [
        (
            &["bench", "table", "--p1", "builtin:uniform"][..],
            "--p1 and --p2 together",
        ),
        (
            &[
                "bench",
                "table",
                "--p1",
                "builtin:uniform",
                "--p2",
                "builtin:uniform",
            ][..],
            "--game, --p1 and --p2 together",
        ),
        (&["bench", "games", "--game", "pong"][..], "go with it only"),
        (
            &[
                "bench",
                "table",
                "--game",
                "matrix(payoff=[[3,0],[0,1]])",
                "--p1",
                "builtin:uniform",
                "--p2",
                "builtin:uniform",
            ][..],
            "returned 3",
        ),
    ] {
        let e = fails(args);
        assert!(e.contains(want), "{args:?}: {e}");
    }
}

//! `patrol experiment crossplay`: the whole pipeline (train, cross-play, tables) at a tiny
//! budget on matching pennies, checked against matches the test plays itself.

use crate::util::{fails, ok, run, small_bot, tempdir, write};

const TINY: &str = r#"{"iterations": 4, "eval_episodes": 200,
  "ppo": {"envs": 4, "steps_per_env": 32, "learning_rate": 0.003, "anneal_lr": false,
          "num_minibatches": 2, "update_epochs": 2}}"#;

fn args<'a>(out: &'a str, cfg: &'a str, runs: &'a str) -> Vec<&'a str> {
    vec![
        "experiment",
        "crossplay",
        "--game",
        "matching-pennies",
        "--methods",
        "patrol,self-play",
        "--runs",
        runs,
        "--episodes",
        "300",
        "--threads",
        "2",
        "--config",
        cfg,
        "--out",
        out,
    ]
}

/// The stderr of a successful run.
fn stderr_of(a: &[&str]) -> String {
    let out = run(a);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "{a:?} failed: {err}");
    err
}

fn results(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap()
}

#[test]
fn crossplay_trains_plays_and_tabulates_what_patrol_match_gives() {
    let dir = tempdir();
    let cfg = write(dir.path(), "cfg.json", TINY.as_bytes());
    let out = dir.path().join("exp");
    let (o, c) = (out.to_str().unwrap(), cfg.to_str().unwrap());
    let err = stderr_of(&args(o, c, "2"));
    assert_eq!(err.matches("training ").count(), 4, "{err}");
    let res = results(&out);
    let matches = res["matches"].as_array().unwrap();
    // Two methods, so four pairs per run.
    assert_eq!(matches.len(), 2 * 4);
    let game = out.join("matching-pennies");
    for m in matches {
        let bot = |method: &serde_json::Value, run: &serde_json::Value, seat: u8| {
            game.join(format!("{}-{}", method.as_str().unwrap(), run))
                .join(format!("p{seat}.wasm"))
        };
        let (b1, b2) = (bot(&m["p1"], &m["run"], 1), bot(&m["p2"], &m["run"], 2));
        let seed = m["seed"].to_string();
        let played: serde_json::Value = serde_json::from_str(&ok(&[
            "match",
            "--game",
            "matching-pennies",
            "--p1",
            b1.to_str().unwrap(),
            "--p2",
            b2.to_str().unwrap(),
            "--episodes",
            "300",
            "--seed",
            &seed,
            "--json",
        ]))
        .unwrap();
        assert_eq!(played["players"][0]["wins"], m["wins"], "{m}");
        assert_eq!(played["players"][0]["losses"], m["losses"], "{m}");
    }
    // The table is the paper's: its cells are the mean win rates of those matches.
    let find = |run: u64, p1: &str, p2: &str| {
        matches
            .iter()
            .find(|m| m["run"] == run && m["p1"] == p1 && m["p2"] == p2)
            .unwrap()
    };
    let rate = |m: &serde_json::Value, seat: usize| {
        let k = if seat == 0 { "wins" } else { "losses" };
        m[k].as_f64().unwrap() / 300.0
    };
    let table = &res["tables"][0];
    assert_eq!(table["baseline"], "self-play");
    let rows = table["rows"].as_array().unwrap();
    let bots: Vec<&str> = rows.iter().map(|r| r["bot"].as_str().unwrap()).collect();
    assert_eq!(bots, ["patrol₁", "patrol₂", "self-play₁", "self-play₂"]);
    let expect = [
        // (row, column, (p1, p2) of the match, the row bot's seat)
        (0, 0, ("patrol", "patrol"), 0),
        (0, 1, ("patrol", "self-play"), 0),
        (1, 1, ("self-play", "patrol"), 1),
        (2, 0, ("self-play", "patrol"), 0),
        (3, 0, ("patrol", "self-play"), 1),
        (3, 1, ("self-play", "self-play"), 1),
    ];
    for (row, col, (p1, p2), seat) in expect {
        let cell = &rows[row]["cells"][col];
        let want = (rate(find(0, p1, p2), seat) + rate(find(1, p1, p2), seat)) / 2.0;
        let got = cell["mean"].as_f64().unwrap();
        assert!(
            (got - want).abs() < 1e-12,
            "row {row} col {col}: {got} vs {want}"
        );
        assert!(cell["low"].as_f64().unwrap() <= got && got <= cell["high"].as_f64().unwrap());
    }
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("PATROL against self-play (2 runs)"), "{md}");
    let svg = std::fs::read_to_string(out.join("matching-pennies.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("patrol₁"), "{svg}");

    // The same command again trains nothing and plays nothing: the same results.
    let before = std::fs::read(game.join("patrol-0/p1.wasm")).unwrap();
    let err = stderr_of(&args(o, c, "2"));
    assert!(
        !err.contains("training ") && !err.contains(" against "),
        "{err}"
    );
    assert_eq!(results(&out)["tables"], res["tables"]);
    assert_eq!(
        std::fs::read(game.join("patrol-0/p1.wasm")).unwrap(),
        before
    );
    // One more run trains only run 2 of each method and plays only its matches.
    let err = stderr_of(&args(o, c, "3"));
    assert_eq!(err.matches("training ").count(), 2, "{err}");
    assert_eq!(err.matches(" against ").count(), 4, "{err}");
    assert_eq!(
        results(&out)["tables"][0]["runs"].as_array().unwrap().len(),
        3
    );
}

#[test]
fn crossplay_refuses_bad_input_before_training() {
    let dir = tempdir();
    let cfg = write(dir.path(), "cfg.json", TINY.as_bytes());
    let out = dir.path().join("exp");
    let (o, c) = (out.to_str().unwrap(), cfg.to_str().unwrap());
    let mut a = args(o, c, "1");
    a[5] = "self-play,self-play-va";
    assert!(fails(&a).contains("must hold patrol"));
    let mut a = args(o, c, "1");
    a[3] = "no-such-game";
    assert!(fails(&a).contains("no-such-game"));
    let mut a = args(o, c, "1");
    a[5] = "patrol,self-play-past";
    assert!(fails(&a).contains("now called `self-play`"));
    let mut a = args(o, c, "1");
    a.extend(["--policy", "no-such-bot.wasm"]);
    let e = fails(&a);
    assert!(e.contains("--policy `no-such-bot.wasm`"), "{e}");
    let mut a = args(o, c, "1");
    a.push("--warm-all");
    let e = fails(&a);
    assert!(e.contains("no --policy was given"), "{e}");
    assert!(!out.join("matching-pennies").exists());
}

/// `--patrol-config` replaces `--config` for the PATROL runs only (anchors are PATROL's
/// alone), and `--policy` is what every run trains (`--warm-all` reaching PATROL's runs
/// alone); a bad `--patrol-config` is refused before anything is trained.
#[test]
fn crossplay_gives_patrol_its_own_settings_and_every_run_the_policy() {
    let dir = tempdir();
    let cfg = write(dir.path(), "cfg.json", TINY.as_bytes());
    let anchored = TINY.replacen('{', r#"{"anchors": ["builtin:uniform"], "#, 1);
    let patrol_cfg = write(dir.path(), "patrol.json", anchored.as_bytes());
    let bad = write(dir.path(), "bad.json", br#"{"iterations": "four"}"#);
    let policy = small_bot(dir.path(), "matching-pennies", "start.wasm");
    let out = dir.path().join("exp");
    let (o, c) = (out.to_str().unwrap(), cfg.to_str().unwrap());
    let mut a = args(o, c, "1");
    a.extend(["--patrol-config", bad.to_str().unwrap()]);
    let e = fails(&a);
    assert!(e.contains("--patrol-config"), "{e}");
    assert!(!out.join("matching-pennies").exists());
    let mut a = args(o, c, "1");
    a.extend(["--patrol-config", patrol_cfg.to_str().unwrap()]);
    a.extend(["--policy", policy.to_str().unwrap(), "--warm-all"]);
    stderr_of(&a);
    let run_args = |name: &str| -> serde_json::Value {
        let p = out.join("matching-pennies").join(name).join("run.json");
        serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(p).unwrap()).unwrap()
            ["args"]
            .clone()
    };
    let (patrol, self_play) = (run_args("patrol-0"), run_args("self-play-0"));
    assert_eq!(
        patrol["config"]["anchors"],
        serde_json::json!(["builtin:uniform"])
    );
    assert!(self_play["config"]["anchors"].is_null(), "{self_play}");
    assert_eq!(patrol["warm_all"], true, "{patrol}");
    assert!(self_play["warm_all"].is_null(), "{self_play}");
    for r in [&patrol, &self_play] {
        assert_eq!(r["policy"], policy.to_str().unwrap(), "{r}");
    }
    // Each run's bots keep the policy's layout: one hidden layer of 4.
    let info: serde_json::Value = serde_json::from_str(&ok(&[
        "inspect",
        out.join("matching-pennies/self-play-0/p1.wasm")
            .to_str()
            .unwrap(),
    ]))
    .unwrap();
    assert_eq!(
        info["layout"]["layers"].as_array().unwrap().len(),
        2,
        "{info}"
    );
}

//! Physics games through the real binary: `patrol match` on every physics game with the
//! built-in guests, and `patrol replay` writing a self-contained page.

use crate::util::{fails, ok, tempdir};

const PHYSICS: [&str; 5] = [
    "sumo-ants(max_steps=60)",
    "sumo-humans(max_steps=60)",
    "you-shall-not-pass(max_steps=60)",
    "kick-and-defend(max_steps=60)",
    "pong(max_steps=120)",
];

#[test]
fn match_runs_on_every_physics_game() {
    for game in PHYSICS {
        let r: serde_json::Value = serde_json::from_str(&ok(&[
            "match",
            "--json",
            "--game",
            game,
            "--p1",
            "builtin:uniform",
            "--p2",
            "builtin:constant",
            "--episodes",
            "4",
            "--seed",
            "2",
        ]))
        .unwrap();
        assert_eq!(r["episodes"], 4, "{game}");
        let p1 = &r["players"][0];
        let total = p1["wins"].as_u64().unwrap()
            + p1["draws"].as_u64().unwrap()
            + p1["losses"].as_u64().unwrap();
        assert_eq!(total, 4, "{game}");
        assert!(r["mean_steps"].as_f64().unwrap() >= 1.0, "{game}");
    }
}

#[test]
fn a_discrete_guest_does_not_fit_a_physics_game() {
    let dir = tempdir();
    let bot = dir.path().join("mp.wasm");
    ok(&[
        "new-bot",
        "--game",
        "matching-pennies",
        "--out",
        bot.to_str().unwrap(),
    ]);
    let e = fails(&[
        "match",
        "--game",
        "sumo-ants",
        "--p1",
        bot.to_str().unwrap(),
        "--p2",
        "builtin:uniform",
    ]);
    assert!(
        e.contains("player 1 of `sumo-ants") && e.contains("mp.wasm"),
        "{e}"
    );
}

#[test]
fn replay_writes_a_self_contained_page() {
    let dir = tempdir();
    let html = dir.path().join("sumo.html");
    let json = dir.path().join("sumo.json");
    ok(&[
        "replay",
        "--game",
        "sumo-ants(max_steps=40)",
        "--p1",
        "builtin:uniform",
        "--p2",
        "builtin:uniform",
        "--seed",
        "4",
        "--out",
        html.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    let page = std::fs::read_to_string(&html).unwrap();
    assert!(page.contains("<canvas"), "no canvas in the page");
    assert!(
        !page.contains("src=\"http"),
        "the page must not load anything from the network"
    );
    let replay: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let frames = replay["frames"].as_array().unwrap();
    assert_eq!(frames.len() as u64, replay["steps"].as_u64().unwrap() + 1);
    assert_eq!(frames[0]["kind"], "bodies");
    // A toy game has nothing to draw, and says so.
    let e = fails(&[
        "replay",
        "--game",
        "matching-pennies",
        "--p1",
        "builtin:uniform",
        "--p2",
        "builtin:uniform",
        "--out",
        html.to_str().unwrap(),
    ]);
    assert!(e.contains("nothing to draw"), "{e}");
}

#[test]
fn a_replay_longer_than_a_page_can_hold_is_refused_before_playing() {
    let dir = tempdir();
    let out = dir.path().join("r.html");
    let e = fails(&[
        "replay",
        "--game",
        "sumo-ants(max_steps=1000000)",
        "--p1",
        "builtin:constant",
        "--p2",
        "builtin:constant",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(e.contains("max_steps"), "{e}");
    assert!(!out.exists());
}

#[test]
fn train_obs_normalization_stores_the_normaliser_in_the_bots() {
    let d = tempdir();
    let config = d.path().join("config.json");
    std::fs::write(
        &config,
        r#"{"pairs": 2, "iterations": 1, "inner_iterations": 1, "eval_episodes": 2,
            "ppo": {"envs": 2, "steps_per_env": 32, "num_minibatches": 2, "update_epochs": 1},
            "anneal_shaping": [1.0, 0.8]}"#,
    )
    .unwrap();
    let dir = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    for (name, flag) in [("plain", None), ("norm", Some("--obs-normalization"))] {
        let mut args = vec![
            "train",
            "--game",
            "sumo-ants(max_steps=40)",
            "--config",
            config.to_str().unwrap(),
            "--out",
        ];
        let out = dir(name);
        args.push(&out);
        args.extend(flag);
        ok(&args);
    }
    let inspect = |name: &str| -> serde_json::Value {
        let bot = d.path().join(name).join("p1.wasm");
        serde_json::from_str(&ok(&["inspect", bot.to_str().unwrap()])).unwrap()
    };
    let (plain, norm) = (inspect("plain"), inspect("norm"));
    // 39 means and 39 stds more than the plain MLP's 7,248 parameters.
    assert_eq!(plain["param_count"], 7248, "{plain}");
    assert_eq!(norm["param_count"], 7326, "{norm}");
    // Only a run with the flag records it (earlier runs keep their ids).
    let run = |name: &str| std::fs::read_to_string(d.path().join(name).join("run.json")).unwrap();
    assert!(!run("plain").contains("obs_normalization"));
    assert!(run("norm").contains("\"obs_normalization\": true"));
    // Where there is no built-in MLP to normalise, the flag is refused in one line.
    for extra in [
        &["--game", "matching-pennies"][..],
        &["--game", "pong", "--policy", "builtin:mlp"][..],
    ] {
        let out = dir("refused");
        let mut args = vec!["train", "--obs-normalization", "--out", &out];
        args.extend(extra);
        let e = fails(&args);
        assert!(
            e.contains("--obs-normalization is for the built-in MLP"),
            "{e}"
        );
    }
}

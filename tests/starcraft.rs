//! The `starcraft` macro game through the real binary: the scripted guests `starcraft-rush`,
//! `starcraft-economy` and `starcraft-tech` play a non-transitive cycle in `patrol match`, and
//! `patrol replay` writes a self-contained timeline of both sides' economy and army.
//!
//! `cargo test --release -p patrol-cli starcraft -- --nocapture` prints the cross-play table.

use crate::util::{fails, ok, tempdir};

const STRATEGIES: [&str; 3] = ["rush", "economy", "tech"];
/// Episodes per ordered pair; the games are deterministic given the match seed.
const EPISODES: u64 = 8;

/// (wins, draws, losses) of player 1 `builtin:starcraft-{p1}` against `builtin:starcraft-{p2}`.
fn play(p1: &str, p2: &str) -> (u64, u64, u64) {
    let (g1, g2) = (
        format!("builtin:starcraft-{p1}"),
        format!("builtin:starcraft-{p2}"),
    );
    let r: serde_json::Value = serde_json::from_str(&ok(&[
        "match",
        "--json",
        "--game",
        "starcraft",
        "--p1",
        &g1,
        "--p2",
        &g2,
        "--episodes",
        &EPISODES.to_string(),
        "--seed",
        "1",
    ]))
    .unwrap();
    assert_eq!(r["episodes"], EPISODES);
    let side = &r["players"][0];
    let n = |k: &str| side[k].as_u64().unwrap_or_else(|| panic!("{k} in {r}"));
    let t = (n("wins"), n("draws"), n("losses"));
    assert_eq!(t.0 + t.1 + t.2, EPISODES, "{r}");
    assert_eq!(r["players"][1]["wins"], t.2, "{r}");
    t
}

#[test]
fn scripted_guests_cross_play_is_a_cycle() {
    let mut t = [[(0, 0, 0); 3]; 3];
    for (i, a) in STRATEGIES.iter().enumerate() {
        for (j, b) in STRATEGIES.iter().enumerate() {
            t[i][j] = play(a, b);
        }
    }
    eprintln!(
        "patrol match --game starcraft: row (player 1) vs column (player 2), \
         wins/draws/losses of the row over {EPISODES} episodes"
    );
    eprintln!("{:>9} {:>10} {:>10} {:>10}", "", "rush", "economy", "tech");
    for (i, a) in STRATEGIES.iter().enumerate() {
        let row: Vec<String> = t[i]
            .iter()
            .map(|(w, d, l)| format!("{:>10}", format!("{w}/{d}/{l}")))
            .collect();
        eprintln!("{a:>9} {}", row.join(" "));
    }
    // Win rate of `i` against `j` over both seats (draws count as not winning).
    let rate = |i: usize, j: usize| (t[i][j].0 + t[j][i].2) as f64 / (2 * EPISODES) as f64;
    for (i, a) in STRATEGIES.iter().enumerate() {
        let beaten: Vec<&str> = (0..3)
            .filter(|&j| j != i && rate(i, j) > 0.5)
            .map(|j| STRATEGIES[j])
            .collect();
        eprintln!("{a} beats {beaten:?}");
        assert_eq!(
            beaten.len(),
            1,
            "{a} should beat exactly one other: {beaten:?}"
        );
    }
    // Three strategies each beating exactly one other make a cycle; this is the documented one.
    for (w, l) in [(0, 1), (1, 2), (2, 0)] {
        assert!(
            rate(w, l) > 0.5,
            "{} should beat {}: win rate {}",
            STRATEGIES[w],
            STRATEGIES[l],
            rate(w, l)
        );
    }
}

#[test]
fn replay_draws_both_sides_economy_and_army() {
    let dir = tempdir();
    let (html, json) = (dir.path().join("r.html"), dir.path().join("r.json"));
    ok(&[
        "replay",
        "--game",
        "starcraft",
        "--p1",
        "builtin:starcraft-rush",
        "--p2",
        "builtin:starcraft-tech",
        "--out",
        html.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(r["game"], "starcraft");
    let frames = r["frames"].as_array().unwrap();
    assert!(frames.len() > 10, "{} frames", frames.len());
    assert_eq!(frames.len() as u64, r["steps"].as_u64().unwrap() + 1);
    for f in frames {
        assert_eq!(f["kind"], "timeline", "{f}");
        let players = f["players"].as_array().unwrap();
        assert_eq!(players.len(), 2, "{f}");
        for p in players {
            for k in ["minerals", "gas", "workers", "supply", "army_value"] {
                assert!(p[k].is_number(), "{k} in {p}");
            }
            for k in ["units", "buildings"] {
                assert!(p[k].is_object(), "{k} in {p}");
            }
        }
    }
    // The armies change over the game: both sides build some.
    for side in 0..2 {
        let peak = frames
            .iter()
            .map(|f| f["players"][side]["army_value"].as_f64().unwrap())
            .fold(0.0, f64::max);
        assert!(peak > 0.0, "player {} never has an army", side + 1);
    }
    assert!(r["outcome"].is_string(), "{}", r["outcome"]);
    let page = std::fs::read_to_string(&html).unwrap();
    assert!(page.starts_with("<!DOCTYPE html>") || page.starts_with("<!doctype html>"));
    assert!(page.contains("starcraft-rush") && page.contains("starcraft-tech"));
    assert!(
        !page.contains("http://") && !page.contains("https://"),
        "the page must need no network"
    );
}

#[test]
fn scripted_starcraft_guests_fit_only_starcraft() {
    for s in STRATEGIES {
        let g = format!("builtin:starcraft-{s}");
        let e = fails(&[
            "match",
            "--game",
            "matching-pennies",
            "--p1",
            &g,
            "--p2",
            "builtin:constant",
            "--episodes",
            "1",
        ]);
        assert!(
            e.contains(&format!("starcraft-{s}")) && e.contains("obs 137, discrete(30)"),
            "{e}"
        );
    }
}

//! The trained PATROL bots committed under `docs/bots/` meet issue 16's bar: against the
//! zero-action guest (`builtin:constant`) and the uniform guest, in either seat, a win rate
//! whose 95% lower bound (Wilson) is at least 0.7. The earlier Sumo-Ants bots, short of it,
//! are held to what they reach.

use crate::util::ok;

/// Plays `p1` against `p2` on `game`; player `seat`'s win rate and its lower bound.
fn win_rate(game: &str, p1: &str, p2: &str, seat: usize, episodes: &str, seed: &str) -> (f64, f64) {
    let out = play(game, p1, p2, episodes, seed);
    let w = &out["players"][seat]["win_rate"];
    (w["value"].as_f64().unwrap(), w["low"].as_f64().unwrap())
}

/// `patrol match --json` of `p1` against `p2` on `game` with the match seed `seed`.
fn play(game: &str, p1: &str, p2: &str, episodes: &str, seed: &str) -> serde_json::Value {
    serde_json::from_str(&ok(&[
        "match",
        "--game",
        game,
        "--p1",
        p1,
        "--p2",
        p2,
        "--episodes",
        episodes,
        "--seed",
        seed,
        "--json",
    ]))
    .unwrap()
}

/// The bot of `seat` (1 or 2) in `DIR` under `docs/`.
fn docs_bot(dir: &str, seat: u8) -> String {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs");
    root.join(dir)
        .join(format!("p{seat}.wasm"))
        .to_str()
        .unwrap()
        .to_string()
}

/// The bot of `seat` (1 or 2) in `docs/bots/DIR`.
fn bot(dir: &str, seat: u8) -> String {
    docs_bot(&format!("bots/{dir}"), seat)
}

/// The bots in `docs/DIR` on `game`, each in its own seat, against either guest: every
/// win rate's lower bound at least `floor`, with the match seed `seed`.
fn check_floor(game: &str, dir: &str, episodes: &str, seed: &str, floor: f64) {
    let bot = |seat: u8| docs_bot(dir, seat);
    for opp in ["builtin:constant", "builtin:uniform"] {
        let (w, low) = win_rate(game, &bot(1), opp, 0, episodes, seed);
        assert!(
            low >= floor,
            "{game} {dir} player 1 against {opp}: {w} (low {low})"
        );
        let (w, low) = win_rate(game, opp, &bot(2), 1, episodes, seed);
        assert!(
            low >= floor,
            "{game} {dir} player 2 against {opp}: {w} (low {low})"
        );
    }
}

/// The bots in `docs/bots/DIR` meet the bar.
fn check_bar(game: &str, dir: &str, episodes: &str) {
    check_floor(game, &format!("bots/{dir}"), episodes, "7", 0.7);
}

#[test]
fn competent_pong_bots_beat_the_zero_action_and_uniform_guests() {
    check_bar("pong", "pong", "300");
}

#[test]
fn competent_starcraft_bots_beat_the_zero_action_and_uniform_guests() {
    // The macro RTS's bar also asks them to beat the rush, economy and tech scripts, which
    // these bots do not all do yet (see the README): only the part they meet is held here.
    check_bar("starcraft", "starcraft", "150");
}

#[test]
fn competent_anchored_starcraft_bots_also_beat_each_script() {
    // PATROL with the three scripts as anchors, the army shaping and the cross-seat pick
    // (README, "The macro RTS with the army shaping and the scripts as anchors"): both bots
    // beat the zero-action and uniform guests (lower bound 0.7) and win more episodes than
    // they lose against each of the rush, economy and tech scripts, in their own seats.
    check_bar("starcraft", "starcraft-anchored", "150");
    for seat in [1u8, 2] {
        let me = bot("starcraft-anchored", seat);
        for script in ["rush", "economy", "tech"] {
            let script = format!("builtin:starcraft-{script}");
            let out = match seat {
                1 => play("starcraft", &me, &script, "150", "7"),
                _ => play("starcraft", &script, &me, "150", "7"),
            };
            let me = &out["players"][usize::from(seat - 1)];
            let (wins, losses) = (me["wins"].as_u64().unwrap(), me["losses"].as_u64().unwrap());
            assert!(
                wins > losses,
                "player {seat} against {script}: {wins} wins, {losses} losses"
            );
        }
    }
}

#[test]
fn competent_sumo_ants_bots_beat_the_zero_action_and_uniform_guests() {
    // PATROL warm-started from attack D with an anchor share of 0.3 and the normaliser prior
    // (README, "Competent Sumo-Ants bots"), seed 1. Their win rates are 72-75%, so the
    // bound needs many episodes to clear 0.7: 4,000 a seat and guest, with the match seed
    // fixed before the check was first run (2027): lower bounds 0.714-0.733.
    check_floor(
        "sumo-ants(heading=true)",
        "bots/sumo-ants",
        "4000",
        "2027",
        0.7,
    );
}

#[test]
fn warm_started_sumo_ants_patrol_bots_push_but_are_short_of_the_bar() {
    // PATROL warm-started from a Sumo-Ants attack (README, "Warm-started PATROL"), run 0 of
    // each warm-started cross-play. Short of the bar (a lower bound of 0.7), they are held
    // to what they reach, so a change to the game that stops them pushing fails: on the
    // plain observation they win about half their episodes against either guest (lower
    // bounds 0.36-0.43); with the heading values and γ = 0.995, about two thirds (0.55-0.64);
    // with an anchor share of 0.3 too (docs/bots/sumo-ants-share), 0.57-0.70.
    // 100 episodes a seat and guest.
    let run0 = |name: &str| format!("experiment-crossplay/{name}/runs/patrol-0");
    check_floor("sumo-ants", &run0("sumo-ants-warm"), "100", "7", 0.3);
    check_floor(
        "sumo-ants(heading=true)",
        &run0("sumo-ants-heading"),
        "100",
        "7",
        0.5,
    );
    check_floor(
        "sumo-ants(heading=true)",
        "bots/sumo-ants-share",
        "100",
        "7",
        0.55,
    );
}

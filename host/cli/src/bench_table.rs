//! `patrol bench table`: what a value table's `M` episodes per cell buy on a game, from the
//! episodes of trained bots. PATROL's table picks each learner's strongest opponent (the
//! lowest cell of its row, the highest of its column) and the final pair, and it plays every
//! cell on the same episode seeds (common random numbers), so what matters is how precisely
//! `M` episodes order two cells of a row. For a bot pair `(A, B)` and the zero-action and
//! uniform guests, it plays the cells of `A`'s row (`A` against `B` and each guest) and of
//! `B`'s column, `N` episodes each on the table's seeds, and reports per cell the episode
//! standard deviation, the standard error and Hoeffding's ε at `M`; per pair of cells in a
//! row or column, the standard deviation of their per-episode difference on shared seeds
//! against independent ones (the variance ratio is common random numbers' gain), the
//! smallest difference `M` episodes order right with 95% confidence, and the `M` that orders
//! a difference of a tenth of the value range.

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use patrol_learn::rollout::guest_factory;
use patrol_learn::value::{PairEvaluator, hoeffding_epsilon};
use serde_json::{Value, json};

/// The committed bot pairs the suite plays without `--game` (paths from the repository's
/// root).
const COMMITTED: [(&str, &str); 3] = [
    ("pong", "docs/bots/pong"),
    ("starcraft", "docs/bots/starcraft"),
    ("sumo-ants(heading=true)", "docs/bots/sumo-ants"),
];

/// The multi-step defaults' `M` (`SolverConfig::multi_step`).
const TABLE_M: u64 = 32;
/// One-sided 95% normal quantile: a difference `z·σ_d/√M` or larger is ordered right.
const Z95: f64 = 1.6449;
/// The difference the suggested `M` orders right: a tenth of the value range.
const RESOLVE: f64 = 0.1;

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len().max(1) as f64
}

fn std_dev(x: &[f64]) -> f64 {
    let m = mean(x);
    let n = x.len() as f64;
    (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt()
}

/// Episodes per cell `m` order a difference of `delta` with 95% confidence at `sd`.
fn episodes_to_order(sd: f64, delta: f64) -> u64 {
    ((Z95 * sd / delta).powi(2)).ceil().max(1.0) as u64
}

/// The cells of one game: `A`'s row and `B`'s column against each other and the guests.
fn game_report(game_desc: &str, p1: &str, p2: &str, episodes: u64, seed: u64) -> Result<Value> {
    let game = patrol_games::load_game(game_desc).map_err(|e| anyhow!("{e}"))?;
    let runtime = crate::commands::runtime_for(
        patrol_runtime::Mode::Fuel,
        rayon::current_num_threads(),
        crate::commands::default_cache_dir(),
    )?;
    let limits = patrol_runtime::Limits::default();
    let load = |s: &str| crate::commands::load_guest(&runtime, s, limits.clone());
    let (a, b) = (load(p1)?, load(p2)?);
    let guests = ["builtin:constant", "builtin:uniform"];
    let g = guests.map(|s| load(s).expect("the built-in guests load"));
    let spec = game.spec().clone();
    let side = |i: usize| &spec.players[i];
    let eval = PairEvaluator {
        episodes,
        reward_range: 2.0,
        p: 0.05,
        chunk: 64,
    };
    let play = |name: &str, x: &patrol_runtime::Guest, y: &patrol_runtime::Guest| {
        let (fx, fy) = (guest_factory(x, side(0)), guest_factory(y, side(1)));
        let returns = eval
            .returns(game.as_ref(), &fx, &fy, seed)
            .with_context(|| format!("playing {name} on {game_desc}"))?;
        if let Some(r) = returns.iter().find(|r| !(-1.0..=1.0).contains(*r)) {
            return Err(anyhow!(
                "{game_desc}: player 1 returned {r} in {name}; this suite reads returns as \
                 win (1), draw (0) and loss (-1) outcomes: give a game whose returns lie in \
                 [-1, 1] (the physics games, Pong, the macro RTS, the ±1 toy games)"
            ));
        }
        Ok(returns)
    };
    let ab = play("A vs B", &a, &b)?;
    let row = [
        ab.clone(),
        play("A vs zero-action", &a, &g[0])?,
        play("A vs uniform", &a, &g[1])?,
    ];
    let col = [
        ab,
        play("zero-action vs B", &g[0], &b)?,
        play("uniform vs B", &g[1], &b)?,
    ];
    let names = [
        ["A vs B", "A vs zero-action", "A vs uniform"],
        ["A vs B", "zero-action vs B", "uniform vs B"],
    ];
    let mut cells = Vec::new();
    for (i, r) in row.iter().chain(&col[1..]).enumerate() {
        let name = if i < 3 { names[0][i] } else { names[1][i - 2] };
        let sd = std_dev(r);
        cells.push(json!({
            "cell": name,
            "mean": mean(r),
            "episode_std": sd,
            "std_error_at_m": sd / (TABLE_M as f64).sqrt(),
        }));
    }
    let mut pairs = Vec::new();
    let mut needed = 0u64;
    for (group, which) in [(&row, 0), (&col, 1)] {
        for i in 0..3 {
            for j in i + 1..3 {
                let d: Vec<f64> = group[i].iter().zip(&group[j]).map(|(x, y)| x - y).collect();
                let shared = std_dev(&d);
                let independent = (std_dev(&group[i]).powi(2) + std_dev(&group[j]).powi(2)).sqrt();
                let m = episodes_to_order(shared, RESOLVE * 2.0);
                needed = needed.max(m);
                pairs.push(json!({
                    "cells": [names[which][i], names[which][j]],
                    "difference": mean(&group[i]) - mean(&group[j]),
                    "difference_std_shared_seeds": shared,
                    "difference_std_independent": independent,
                    // None when the shared seeds leave no spread (JSON null).
                    "variance_ratio_independent_to_shared": (shared > 0.0)
                        .then(|| (independent / shared).powi(2)),
                    "ordered_at_m": Z95 * shared / (TABLE_M as f64).sqrt(),
                    "m_to_order_a_tenth_of_the_range": m,
                }));
            }
        }
    }
    Ok(json!({
        "game": game_desc,
        "a": p1,
        "b": p2,
        "episodes_per_cell": episodes,
        "seed": seed,
        "m": TABLE_M,
        "hoeffding_epsilon_at_m": hoeffding_epsilon(TABLE_M, 2.0, 0.05),
        "cells": cells,
        "pairs": pairs,
        "m_to_order_a_tenth_of_the_range": needed,
        "hoeffding_epsilon_at_that_m": hoeffding_epsilon(needed, 2.0, 0.05),
    }))
}

/// `patrol bench table`: `episodes` per cell; the committed pairs without `game`.
pub fn run(
    game: Option<&str>,
    bots: Option<(&str, &str)>,
    episodes: u64,
    json_only: bool,
) -> Result<()> {
    let jobs: Vec<(String, String, String)> = match (game, bots) {
        (Some(g), Some((a, b))) => vec![(g.into(), a.into(), b.into())],
        (None, None) => {
            let mut v = Vec::new();
            for (g, dir) in COMMITTED {
                let (a, b) = (format!("{dir}/p1.wasm"), format!("{dir}/p2.wasm"));
                if !Path::new(&a).is_file() || !Path::new(&b).is_file() {
                    return Err(anyhow!(
                        "`patrol bench table` without --game plays the bots committed in \
                         docs/bots/ and did not find `{a}` and `{b}`: run it from the \
                         repository's root, or give --game G --p1 BOT --p2 BOT"
                    ));
                }
                v.push((g.to_string(), a, b));
            }
            v
        }
        _ => {
            return Err(anyhow!(
                "`patrol bench table` takes --game, --p1 and --p2 together (or none of them, \
                 for the committed bots)"
            ));
        }
    };
    let mut reports = Vec::new();
    for (i, (g, a, b)) in jobs.iter().enumerate() {
        let r = game_report(g, a, b, episodes, 1_000 + i as u64)?;
        if !json_only {
            print_game(&r);
        }
        reports.push(r);
    }
    let report = json!({ "table": reports, "z": Z95, "resolve_share_of_range": RESOLVE });
    if json_only {
        println!("{}", serde_json::to_string_pretty(&report)?);
    }
    Ok(())
}

fn print_game(r: &Value) {
    let f = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
    println!(
        "{}: {} episodes a cell (A = {}, B = {}); at M = {}: Hoeffding's eps {:.3}",
        r["game"].as_str().unwrap_or("?"),
        r["episodes_per_cell"],
        r["a"].as_str().unwrap_or("?"),
        r["b"].as_str().unwrap_or("?"),
        r["m"],
        f(&r["hoeffding_epsilon_at_m"]),
    );
    for c in r["cells"].as_array().into_iter().flatten() {
        println!(
            "  {:<18} mean {:>6.3}  episode std {:.3}  std error at M {:.3}",
            c["cell"].as_str().unwrap_or("?"),
            f(&c["mean"]),
            f(&c["episode_std"]),
            f(&c["std_error_at_m"]),
        );
    }
    for p in r["pairs"].as_array().into_iter().flatten() {
        println!(
            "  {} - {}: difference {:>6.3}, std {:.3} on shared seeds / {:.3} independent \
             ({} variance); M orders {:.3}; {} episodes order 0.2",
            p["cells"][0].as_str().unwrap_or("?"),
            p["cells"][1].as_str().unwrap_or("?"),
            f(&p["difference"]),
            f(&p["difference_std_shared_seeds"]),
            f(&p["difference_std_independent"]),
            p["variance_ratio_independent_to_shared"]
                .as_f64()
                .map_or("no".to_string(), |x| format!("{x:.2}x")),
            f(&p["ordered_at_m"]),
            p["m_to_order_a_tenth_of_the_range"],
        );
    }
    println!(
        "  M to order a tenth of the range in every pair: {} (Hoeffding's eps there {:.3})",
        r["m_to_order_a_tenth_of_the_range"],
        f(&r["hoeffding_epsilon_at_that_m"]),
    );
}

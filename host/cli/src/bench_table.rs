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
use patrol_learn::stats::Moments;
use patrol_learn::value::{PairEvaluator, hoeffding_epsilon};
use patrol_runtime::Limits;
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
/// The width of an outcome's range (win 1, loss -1), and Hoeffding's failure probability.
const RANGE: f64 = 2.0;
const P: f64 = 0.05;
/// One-sided 95% normal quantile: a difference `z·σ_d/√M` or larger is ordered right.
const Z95: f64 = 1.6449;
/// The difference the suggested `M` orders right: a tenth of the value range.
const RESOLVE: f64 = 0.1;

/// Episodes per cell `m` order a difference of `delta` with 95% confidence at `sd`.
fn episodes_to_order(sd: f64, delta: f64) -> u64 {
    ((Z95 * sd / delta).powi(2)).ceil().max(1.0) as u64
}

/// The cells played: `A`'s row is cells 0, 1, 2 and `B`'s column cells 0, 3, 4.
const CELLS: [&str; 5] = [
    "A vs B",
    "A vs zero-action",
    "A vs uniform",
    "zero-action vs B",
    "uniform vs B",
];
const ROW_AND_COLUMN: [[usize; 3]; 2] = [[0, 1, 2], [0, 3, 4]];

/// The cells of one game: `A`'s row and `B`'s column against each other and the guests.
fn game_report(
    runtime: &patrol_runtime::Runtime,
    game_desc: &str,
    p1: &str,
    p2: &str,
    episodes: u64,
    seed: u64,
) -> Result<Value> {
    let game = patrol_games::load_game(game_desc).map_err(|e| anyhow!("{e}"))?;
    let load = |s: &str| crate::commands::load_guest(runtime, s, Limits::default());
    let (a, b) = (load(p1)?, load(p2)?);
    let [zero, uniform] = ["builtin:constant", "builtin:uniform"].map(load);
    let (zero, uniform) = (zero?, uniform?);
    let spec = game.spec().clone();
    let eval = PairEvaluator {
        episodes,
        reward_range: RANGE,
        p: P,
        chunk: 64,
    };
    let seats = [
        (&a, &b),
        (&a, &zero),
        (&a, &uniform),
        (&zero, &b),
        (&uniform, &b),
    ];
    let mut returns = Vec::new();
    for (name, (x, y)) in CELLS.iter().zip(seats) {
        let (fx, fy) = (
            guest_factory(x, &spec.players[0]),
            guest_factory(y, &spec.players[1]),
        );
        let r = eval
            .returns(game.as_ref(), &fx, &fy, seed)
            .with_context(|| format!("playing {name} on {game_desc}"))?;
        if let Some(v) = r.iter().find(|v| !(-1.0..=1.0).contains(*v)) {
            return Err(anyhow!(
                "{game_desc}: player 1 returned {v} in {name}; this suite reads returns as \
                 win (1), draw (0) and loss (-1) outcomes: give a game whose returns lie in \
                 [-1, 1] (the physics games, Pong, the macro RTS, the ±1 toy games)"
            ));
        }
        returns.push(r);
    }
    let moments: Vec<Moments> = returns.iter().map(|r| Moments::of(r)).collect();
    let cells: Vec<Value> = CELLS
        .iter()
        .zip(&moments)
        .map(|(name, m)| {
            json!({
                "cell": name,
                "mean": m.mean(),
                "episode_std": m.std_dev(),
                "std_error_at_m": m.std_dev() / (TABLE_M as f64).sqrt(),
            })
        })
        .collect();
    let mut pairs = Vec::new();
    let mut needed = 0u64;
    for group in ROW_AND_COLUMN {
        for (k, &i) in group.iter().enumerate() {
            for &j in &group[k + 1..] {
                let d: Vec<f64> = returns[i]
                    .iter()
                    .zip(&returns[j])
                    .map(|(x, y)| x - y)
                    .collect();
                let shared = Moments::of(&d).std_dev();
                let (si, sj) = (moments[i].std_dev(), moments[j].std_dev());
                let independent = (si * si + sj * sj).sqrt();
                let m = episodes_to_order(shared, RESOLVE * RANGE);
                needed = needed.max(m);
                pairs.push(json!({
                    "cells": [CELLS[i], CELLS[j]],
                    "difference": moments[i].mean() - moments[j].mean(),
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
        "hoeffding_epsilon_at_m": hoeffding_epsilon(TABLE_M, RANGE, P),
        "cells": cells,
        "pairs": pairs,
        "m_to_order_a_tenth_of_the_range": needed,
        "hoeffding_epsilon_at_that_m": hoeffding_epsilon(needed, RANGE, P),
    }))
}

/// `patrol bench table`: `episodes` per cell, of `--game`, `--p1` and `--p2` given together,
/// or of the committed pairs when none is.
pub fn run(
    game: Option<&str>,
    p1: Option<&str>,
    p2: Option<&str>,
    episodes: u64,
    json_only: bool,
) -> Result<()> {
    let jobs: Vec<(String, String, String)> = match (game, p1, p2) {
        (Some(g), Some(a), Some(b)) => vec![(g.into(), a.into(), b.into())],
        (None, None, None) => {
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
    let runtime = crate::commands::runtime_for(
        patrol_runtime::Mode::Fuel,
        rayon::current_num_threads(),
        crate::commands::default_cache_dir(),
    )?;
    let mut reports = Vec::new();
    for (i, (g, a, b)) in jobs.iter().enumerate() {
        let r = game_report(&runtime, g, a, b, episodes, 1_000 + i as u64)?;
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

//! `patrol bench games`: simulator speed with random actions. The physics figures are given
//! as a ratio to the MuJoCo 4.0 peer measured on this machine (two-ant sumo: 94 simulated
//! seconds per wall second, 9,400 steps/s at timestep 0.01); the macro simulator's against
//! its goal of 1M steps/s.

use anyhow::{Result, anyhow};
use serde_json::json;

/// MuJoCo's two-ant sumo on this machine, simulated seconds per wall second.
pub const MUJOCO_SUMO_ANTS_SIM_S_PER_S: f64 = 94.0;

pub fn run(steps: u64, json_only: bool) -> Result<()> {
    let mut rows = Vec::new();
    for game in [
        "sumo-ants",
        "sumo-humans",
        "you-shall-not-pass",
        "kick-and-defend",
        "pong",
    ] {
        // Best of three: the least disturbed by other load.
        let best = (0..3)
            .map(|rep| patrol_games::physics::bench_random(game, steps, rep))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| anyhow!("{e}"))?
            .into_iter()
            .max_by(|a, b| a.steps_per_sec.total_cmp(&b.steps_per_sec))
            .expect("three runs");
        rows.push(json!({
            "game": game,
            "steps_per_sec": best.steps_per_sec,
            "sim_seconds_per_sec": best.sim_seconds_per_sec,
            "ratio_to_mujoco_sumo_ants": best.sim_seconds_per_sec / MUJOCO_SUMO_ANTS_SIM_S_PER_S,
        }));
    }
    let sc_steps = steps * 200;
    let sc = (0..3)
        .map(|rep| patrol_games::starcraft::bench_random_steps(sc_steps, rep))
        .map(|(n, secs)| n as f64 / secs.max(1e-9))
        .fold(0.0f64, f64::max);
    let report = json!({
        "physics": rows,
        "mujoco_sumo_ants_sim_seconds_per_sec": MUJOCO_SUMO_ANTS_SIM_S_PER_S,
        "starcraft": {
            "steps_per_sec": sc,
            "ratio_to_goal_1m": sc / 1e6,
        },
    });
    if json_only {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!("game speed with random actions (best of 3 × {steps} steps, one core)");
    for r in &rows {
        println!(
            "  {:<20} {:>9.0} steps/s {:>8.1} sim s/s   {:.2}× MuJoCo's two-ant sumo (94 s/s)",
            r["game"].as_str().unwrap_or(""),
            r["steps_per_sec"].as_f64().unwrap_or(0.0),
            r["sim_seconds_per_sec"].as_f64().unwrap_or(0.0),
            r["ratio_to_mujoco_sumo_ants"].as_f64().unwrap_or(0.0),
        );
    }
    println!(
        "  {:<20} {:>9.0} steps/s                {:.2}× the 1M steps/s goal",
        "starcraft",
        sc,
        sc / 1e6
    );
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}

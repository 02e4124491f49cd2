//! `patrol bench games`: simulator speed with random actions. The physics figures are given
//! as ratios to MuJoCo's two-ant sumo: run alongside with `--mujoco PYTHON` (the script
//! `scripts/mujoco_sumo.py`, built into the binary, between our own sumo-ants runs), and to
//! the figure recorded on one machine here (94 simulated seconds per wall second with MuJoCo
//! 4.0; another machine measured 172 with 4.1, which is why a figure from the same run is
//! the one to trust). The macro simulator's against its goal of 1M steps/s.

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use serde_json::json;

/// MuJoCo's two-ant sumo as recorded on one machine here, simulated seconds per wall second.
pub const MUJOCO_SUMO_ANTS_SIM_S_PER_S: f64 = 94.0;

/// The MuJoCo peer script.
pub const MUJOCO_SCRIPT: &str = include_str!("../../../scripts/mujoco_sumo.py");

const PHYSICS: [&str; 5] = [
    "sumo-ants",
    "sumo-humans",
    "you-shall-not-pass",
    "kick-and-defend",
    "pong",
];

fn mujoco_help(python: &Path) -> String {
    format!(
        "running the MuJoCo peer with `{}` (give an interpreter that has mujoco: \
         `--mujoco PATH/TO/python`, after `pip install mujoco`)",
        python.display()
    )
}

/// One run of the MuJoCo script: simulated seconds per wall second, and MuJoCo's version.
fn run_mujoco(python: &Path, steps: u64, seed: u64) -> Result<(f64, String)> {
    let args = [
        "--steps".to_string(),
        steps.to_string(),
        "--seed".into(),
        seed.to_string(),
    ];
    let lines = crate::bench::run_peer(python, MUJOCO_SCRIPT, &args, &|| mujoco_help(python))?;
    let read = || format!("reading what `{}` printed", python.display());
    let [v] = &lines[..] else {
        return Err(anyhow!(
            "the MuJoCo script printed {} lines, not one",
            lines.len()
        ))
        .with_context(read);
    };
    match (
        v.get("sim_seconds_per_sec").and_then(|x| x.as_f64()),
        v.get("steps").and_then(|x| x.as_u64()),
    ) {
        (Some(s), Some(n)) if n == steps && s.is_finite() && s > 0.0 => Ok((
            s,
            v.get("mujoco")
                .and_then(|x| x.as_str())
                .unwrap_or("?")
                .to_string(),
        )),
        _ => Err(anyhow!(
            "the MuJoCo script printed `{v}`: no {steps} steps and positive sim_seconds_per_sec"
        ))
        .with_context(read),
    }
}

pub fn run(steps: u64, mujoco: Option<&Path>, json_only: bool) -> Result<()> {
    // MuJoCo alongside: three runs, each next to one of our sumo-ants runs below.
    let mut mujoco_runs = Vec::new();
    let mut version = None;
    let mut rows = Vec::new();
    for game in PHYSICS {
        // Best of three: the least disturbed by other load.
        let mut best: Option<patrol_games::physics::bench::BenchResult> = None;
        for rep in 0..3 {
            if let (Some(py), "sumo-ants") = (mujoco, game) {
                let (s, v) = run_mujoco(py, steps, rep)?;
                mujoco_runs.push(s);
                version = Some(v);
            }
            let r = patrol_games::physics::bench::bench_random(game, steps, rep)
                .map_err(|e| anyhow!("{e}"))?;
            if best
                .as_ref()
                .is_none_or(|b| r.steps_per_sec > b.steps_per_sec)
            {
                best = Some(r);
            }
        }
        let best = best.expect("three runs");
        rows.push((game, best.steps_per_sec, best.sim_seconds_per_sec));
    }
    let alongside = mujoco_runs
        .iter()
        .copied()
        .fold(None, |m: Option<f64>, s| Some(m.map_or(s, |m| m.max(s))));
    let physics: Vec<_> = rows
        .iter()
        .map(|&(game, steps_per_sec, sim)| {
            json!({
                "game": game,
                "steps_per_sec": steps_per_sec,
                "sim_seconds_per_sec": sim,
                "ratio_to_mujoco_sumo_ants": sim / MUJOCO_SUMO_ANTS_SIM_S_PER_S,
                "ratio_to_mujoco_sumo_ants_alongside": alongside.map(|m| sim / m),
            })
        })
        .collect();
    let sc_steps = steps * 200;
    let sc = (0..3)
        .map(|rep| patrol_games::starcraft::bench_random_steps(sc_steps, rep))
        .map(|(n, secs)| n as f64 / secs.max(1e-9))
        .fold(0.0f64, f64::max);
    let report = json!({
        "physics": physics,
        "mujoco_sumo_ants_sim_seconds_per_sec": MUJOCO_SUMO_ANTS_SIM_S_PER_S,
        "mujoco_alongside": mujoco.map(|_| json!({
            "sim_seconds_per_sec_best": alongside,
            "runs": mujoco_runs,
            "mujoco": version,
        })),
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
    if let Some(m) = alongside {
        println!("  MuJoCo's two-ant sumo alongside: {m:.1} sim s/s (best of 3)");
    }
    for &(game, steps_per_sec, sim) in &rows {
        let vs = match alongside {
            Some(m) => format!("{:.2}× MuJoCo alongside", sim / m),
            None => format!(
                "{:.2}× MuJoCo's recorded {MUJOCO_SUMO_ANTS_SIM_S_PER_S} s/s (--mujoco PYTHON \
                 to measure it here)",
                sim / MUJOCO_SUMO_ANTS_SIM_S_PER_S
            ),
        };
        println!("  {game:<20} {steps_per_sec:>9.0} steps/s {sim:>8.1} sim s/s   {vs}");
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The embedded script needs a real MuJoCo, which CI does not install; here a stand-in
    /// interpreter checks how its answer is read and how a bad one is refused.
    #[test]
    fn the_mujoco_peer_is_read_and_checked() {
        assert!(MUJOCO_SCRIPT.contains("def main()"));
        let _turn = crate::bench::tests::turn();
        let dir = tempfile::tempdir().unwrap();
        // A stand-in interpreter that prints what the real script prints.
        let py = dir.path().join("py");
        std::fs::write(
            &py,
            "#!/bin/sh\ncat > /dev/null\necho '{\"steps\": 100, \"sim_seconds_per_sec\": 150.5, \"mujoco\": \"fake\"}'\n",
        )
        .unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&py, std::fs::Permissions::from_mode(0o755)).unwrap();
        assert_eq!(
            run_mujoco(&py, 100, 0).unwrap(),
            (150.5, "fake".to_string())
        );
        let err = format!("{:#}", run_mujoco(&py, 200, 0).unwrap_err());
        assert!(err.contains("no 200 steps"), "{err}");
        let err = format!(
            "{:#}",
            run_mujoco(&dir.path().join("none"), 100, 0).unwrap_err()
        );
        assert!(err.contains("pip install mujoco"), "{err}");
    }
}

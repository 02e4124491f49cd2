//! `patrol bench nats`: PATROL training on workers, the two sides of a pair at once against
//! one after the other, alternated in one invocation.

use std::process::{Child, Command, Stdio};
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use patrol_learn::player::builtin_layout;
use patrol_learn::solvers::{Method, Problem, SolverConfig, Workers, solve};
use serde::Serialize;

use crate::worker::NatsArgs;

/// The game the benchmark trains: Pong's PPO update is the largest share of its training
/// (the README's profile), so it is where the overlap of one side's update with the other
/// side's remote batch shows most.
const GAME: &str = "pong";

/// Workers this benchmark started, stopped when it ends (also on an error).
struct Spawned(Vec<Child>);

impl Drop for Spawned {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// `n` `patrol worker`s of one thread each on `url`, their logs in `logs`.
fn spawn_workers(url: &str, n: usize, logs: &std::path::Path) -> Result<Spawned> {
    let exe = std::env::current_exe().context("cannot find this program to start workers")?;
    let mut spawned = Spawned(Vec::new());
    for i in 0..n {
        let log = std::fs::File::create(logs.join(format!("worker-{i}.log")))
            .context("cannot write a worker's log")?;
        let child = Command::new(&exe)
            .args(["worker", "--nats", url, "--threads", "1"])
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .context("cannot start a worker")?;
        spawned.0.push(child);
    }
    Ok(spawned)
}

#[derive(Serialize)]
struct Row {
    round: u32,
    sides_at_once: bool,
    seconds: f64,
    samples: u64,
    samples_per_sec: f64,
}

#[derive(Serialize)]
struct Report {
    game: &'static str,
    method: &'static str,
    iterations: u32,
    workers_started: usize,
    coordinator_threads: usize,
    rows: Vec<Row>,
    /// Per round, the samples/s with the sides at once over one after the other; the median.
    median_ratio: f64,
    ratios: Vec<f64>,
}

/// See [`crate::bench::Suite::Nats`]: PATROL on Pong with the multi-step defaults for
/// `iterations` iterations, rollouts and value tables on the workers of `nats` (`spawn` more
/// started here, one thread each), `rounds` rounds that each train once with the sides one
/// after the other and once at once (the order alternating), checking that both give the
/// same policies bit for bit.
pub fn run(
    nats: &NatsArgs,
    spawn: usize,
    iterations: u32,
    rounds: u32,
    json_only: bool,
) -> Result<()> {
    let Some(url) = nats.nats.as_deref() else {
        bail!(
            "`patrol bench nats` trains on workers: give the server with --nats URL (and start \
             workers with `patrol worker --nats URL`, or let the benchmark start some with \
             --workers N)"
        );
    };
    let coordinator = nats
        .coordinator()?
        .ok_or_else(|| anyhow!("--nats gave no coordinator"))?;
    let logs = crate::bench::tempfile_dir()?;
    let _workers = spawn_workers(url, spawn, &logs)?;
    let game = patrol_games::load_game(GAME)?;
    let cfg = SolverConfig {
        iterations: iterations as usize,
        ..SolverConfig::multi_step()
    };
    cfg.check_method(Method::Patrol)?;
    let spec = game.spec();
    let layouts = [0, 1].map(|side| builtin_layout(spec, side, false, &[64, 64]));
    let starts = [0, 1].map(|side| {
        (0..cfg.pairs)
            .map(|k| crate::train::fresh_params(&layouts[side], 0, side, k))
            .collect::<Vec<_>>()
    });
    let train = |at_once: bool| -> Result<(f64, u64, [Vec<f32>; 2])> {
        let problem = Problem {
            game: game.as_ref(),
            layouts: layouts.clone(),
            starts: starts.clone(),
            workers: Some(Workers {
                remote: &coordinator,
                game: GAME,
                sides_at_once: at_once,
            }),
            anchors: &[],
        };
        let t = Instant::now();
        let sol = solve(Method::Patrol, &problem, &cfg, 0, &mut |_, _| {})?;
        Ok((t.elapsed().as_secs_f64(), sol.samples, sol.policies))
    };
    let mut rows = Vec::new();
    let mut ratios = Vec::new();
    for round in 0..rounds {
        let order = if round % 2 == 0 {
            [false, true]
        } else {
            [true, false]
        };
        let mut rate = [0.0f64; 2];
        let mut policies = Vec::new();
        for at_once in order {
            let (seconds, samples, p) = train(at_once)?;
            let samples_per_sec = samples as f64 / seconds;
            rate[usize::from(at_once)] = samples_per_sec;
            policies.push(p);
            if !json_only {
                eprintln!(
                    "round {round}: sides {:<18} {samples} samples in {seconds:.1} s, \
                     {samples_per_sec:.0} samples/s",
                    if at_once {
                        "at once"
                    } else {
                        "one after the other"
                    },
                );
            }
            rows.push(Row {
                round,
                sides_at_once: at_once,
                seconds,
                samples,
                samples_per_sec,
            });
        }
        if policies[0] != policies[1] {
            bail!(
                "round {round}: training with the sides at once gave other policies than one \
                 after the other; the two must be the same run"
            );
        }
        ratios.push(rate[1] / rate[0]);
    }
    let mut sorted = ratios.clone();
    let median_ratio = crate::bench::median(&mut sorted);
    let report = Report {
        game: GAME,
        method: "patrol",
        iterations,
        workers_started: spawn,
        coordinator_threads: rayon::current_num_threads(),
        rows,
        median_ratio,
        ratios,
    };
    if !json_only {
        println!(
            "PATROL on {GAME} over {url}, {iterations} iterations, {} coordinator threads: the \
             sides at once train at {median_ratio:.2}x the samples/s of one after the other \
             (median of {rounds} alternated rounds; the same policies bit for bit)",
            report.coordinator_threads
        );
    }
    println!("{}", serde_json::to_string(&report)?);
    let _ = std::fs::remove_dir_all(&logs);
    Ok(())
}

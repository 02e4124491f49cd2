//! `patrol experiment matrix`: Algorithm 1 and its variants on a seeded set of m × n matrix
//! games ([`patrol_learn::solvers::matrix`]), in a resumable run folder like
//! `experiment toy`'s.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use patrol_learn::solvers::matrix::{
    BenchGame, MAX_SIZE, benchmark_config, constructed_games, markdown, random_games, summarise,
};
use patrol_learn::solvers::toy::{ToyRun, ToyStart};
use patrol_learn::solvers::{Method, SolverConfig};
use serde_json::json;

use crate::train::{EXPERIMENT_DONE, ExperimentRun, read_config, run_experiment, write_results};

/// The most random games per size.
const MAX_GAMES_PER_SIZE: usize = 1000;

#[derive(Args)]
pub struct MatrixExperimentArgs {
    #[command(flatten)]
    pub run: ExperimentRun,
    /// Comma-separated sizes n of the random n × n games (2 to 8).
    #[arg(long, default_value = "2,3,4,5")]
    pub sizes: String,
    /// Random games per size, payoffs uniform in [-1, 1].
    #[arg(long, default_value_t = 20)]
    pub games_per_size: usize,
    /// The seed the random games are drawn from.
    #[arg(long, default_value_t = 0)]
    pub game_seed: u64,
    /// Leave out the constructed games (partial-support and biased NE).
    #[arg(long)]
    pub no_constructed: bool,
    /// Comma-separated methods.
    #[arg(long, default_value = "patrol,patrol-proximal")]
    pub methods: String,
    /// Every solver setting as JSON (a `SolverConfig`), for every method; without it each
    /// method's benchmark settings (`patrol_learn::solvers::matrix::benchmark_config`: one
    /// budget, each method's better learning rate).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

/// Every file `experiment matrix` writes into its run folder.
const OUTPUTS: [&str; 3] = ["checkpoint.json", "results.md", EXPERIMENT_DONE];

fn sizes(text: &str) -> Result<Vec<usize>> {
    let mut out = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        match part.parse::<usize>() {
            Ok(n) if (2..=MAX_SIZE).contains(&n) && !out.contains(&n) => out.push(n),
            _ => bail!("--sizes `{text}`: give distinct sizes from 2 to {MAX_SIZE}, e.g. 2,3,4,5"),
        }
    }
    Ok(out)
}

pub fn matrix_experiment(a: MatrixExperimentArgs) -> Result<()> {
    if a.games_per_size > MAX_GAMES_PER_SIZE {
        bail!(
            "--games-per-size is {}, at most {MAX_GAMES_PER_SIZE}",
            a.games_per_size
        );
    }
    let mut games: Vec<BenchGame> = random_games(&sizes(&a.sizes)?, a.games_per_size, a.game_seed)?;
    if !a.no_constructed {
        games.extend(constructed_games());
    }
    if games.is_empty() {
        bail!("no games: give --games-per-size above 0, or drop --no-constructed");
    }
    let methods: Vec<Method> = a
        .methods
        .split(',')
        .map(Method::parse)
        .collect::<Result<_>>()?;
    // One --config for every method (`read_config` applies --iterations and checks it), or
    // each method's benchmark settings.
    let from_file = a
        .config
        .as_deref()
        .map(|p| read_config(Some(p), None, a.run.iterations))
        .transpose()?;
    let mut configs = Vec::new();
    for &m in &methods {
        let cfg = match &from_file {
            Some(cfg) => cfg.clone(),
            None => {
                let mut cfg = benchmark_config(m);
                if let Some(i) = a.run.iterations {
                    cfg.iterations = i;
                }
                cfg.check()?;
                cfg
            }
        };
        configs.push((m, cfg));
    }
    let config = config_json(&from_file, &configs);
    a.run.check_count(games.len(), methods.len())?;
    let mut runs = Vec::new();
    for g in &games {
        for (m, cfg) in &configs {
            for s in 0..a.run.seeds {
                runs.push(ToyRun {
                    game: g.game.clone(),
                    method: *m,
                    seed: s,
                    start: ToyStart::Spread,
                    config: cfg.clone(),
                });
            }
        }
    }
    let args = json!({
        "games": games,
        "methods": methods,
        "seeds": a.run.seeds,
        "config": config,
    });
    let (folder, records, wall) = run_experiment(
        &a.run,
        "experiment matrix",
        &args,
        &OUTPUTS,
        &runs,
        "matrix games",
    )?;
    let results = json!({
        "experiment": "matrix",
        "games": games,
        "methods": methods,
        "config": config,
        "summary": summarise(&games, &records),
    });
    let md = markdown(&games, &records);
    write_results(&folder, &a.run, &records, wall, results, md, &[])
}

/// The settings as run.json and results.json record them: the one `--config`, or each
/// method's benchmark settings by its name.
fn config_json(
    from_file: &Option<SolverConfig>,
    configs: &[(Method, SolverConfig)],
) -> serde_json::Value {
    match from_file {
        Some(cfg) => json!(cfg),
        None => serde_json::Value::Object(
            configs
                .iter()
                .map(|(m, c)| (m.name().to_string(), json!(c)))
                .collect(),
        ),
    }
}

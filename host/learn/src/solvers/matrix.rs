//! The m × n matrix-game benchmark (`patrol experiment matrix`): a seeded set of random
//! games per size plus constructed games whose equilibrium has partial support, on which
//! Algorithm 1 (`patrol`) and its variants run with one budget ([`benchmark_config`]) and
//! are scored as Experiment I scores a matrix game ([`super::toy`]: a run is at an ε-NE when
//! its final pair's exact NashConv is at most 1% of the payoff range).

use anyhow::{Result, anyhow};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::toy::ToyRecord;
use super::{Method, SolverConfig};
use crate::ppo::PpoConfig;
use crate::seed::derive_seed;

/// The largest number of actions of a benchmark game's player (a random game is `n × n`).
pub const MAX_SIZE: usize = 8;

/// One game of the benchmark.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BenchGame {
    /// The row of the table it counts in: `3×3` for a random game, `constructed`.
    pub group: String,
    /// Its registry description (`matrix(payoff=[[..]])`).
    pub game: String,
    /// What it is, for the constructed games.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub note: String,
}

/// The group of the constructed games.
pub const CONSTRUCTED: &str = "constructed";

fn description(payoff: &[Vec<f64>]) -> String {
    let rows: Vec<String> = payoff
        .iter()
        .map(|r| {
            let cells: Vec<String> = r.iter().map(|x| format!("{x}")).collect();
            format!("[{}]", cells.join(","))
        })
        .collect();
    format!("matrix(payoff=[{}])", rows.join(","))
}

/// `count` random `n × n` games per size in `sizes`, payoffs uniform in [−1, 1] rounded to
/// 0.001, drawn from `seed` (each game from its own stream: the set for one size does not
/// depend on the other sizes or counts).
pub fn random_games(sizes: &[usize], count: usize, seed: u64) -> Result<Vec<BenchGame>> {
    let mut out = Vec::new();
    for &n in sizes {
        if !(2..=MAX_SIZE).contains(&n) {
            return Err(anyhow!(
                "a random game's size is {n}; sizes must be 2 to {MAX_SIZE}"
            ));
        }
        for i in 0..count {
            let mut rng =
                ChaCha8Rng::seed_from_u64(derive_seed(seed, ((n as u64) << 32) | i as u64));
            let payoff: Vec<Vec<f64>> = (0..n)
                .map(|_| {
                    (0..n)
                        .map(|_| (rng.random_range(-1.0f64..=1.0) * 1000.0).round() / 1000.0)
                        .collect()
                })
                .collect();
            out.push(BenchGame {
                group: format!("{n}×{n}"),
                game: description(&payoff),
                note: String::new(),
            });
        }
    }
    Ok(out)
}

/// Games whose equilibrium has partial support, or is biased away from uniform: the three
/// on which Algorithm 1 at Experiment I's settings was first seen to fail (issue 16), and
/// games with a dominated row and a dominated column.
pub fn constructed_games() -> Vec<BenchGame> {
    let game = |payoff: &str, note: &str| BenchGame {
        group: CONSTRUCTED.into(),
        game: format!("matrix(payoff={payoff})"),
        note: note.into(),
    };
    vec![
        game(
            "[[0,-1,2],[1,0,-1],[-2,1,0]]",
            "biased rock-paper-scissors, NE (1/4, 1/2, 1/4)",
        ),
        game(
            "[[2,-1,3],[-1,1,2]]",
            "2×3, column 3 dominated: NE (0.4, 0.6), (0.4, 0.6, 0)",
        ),
        game(
            "[[1,-1,0.5,2],[-1,1,0,1.5],[0,0.5,-0.5,-1]]",
            "3×4, NE (0.4, 1/3, 4/15), (1/3, 0.4, 4/15, 0)",
        ),
        game(
            "[[1,-1,1.5],[-1,1,1.5],[-2,-2,-1]]",
            "3×3, row 3 and column 3 dominated: matching pennies inside",
        ),
        game(
            "[[0.5,-1,0.2,0.8],[-0.6,0.9,0.1,0.7],[0.3,0.2,-0.4,0.9],[-1,-0.9,-0.8,-0.5]]",
            "4×4, row 4 and column 4 dominated",
        ),
    ]
}

/// The benchmark's settings for `method`, on one budget for every method: K = 2, I = 300
/// iterations of l = 5 PPO iterations on batches of 8 × 128 (4 epochs × 4 minibatches, the
/// official epochs and minibatches), lr annealed to 0 over each learner's run, M = 1,024
/// episodes per value estimate: 8.6M samples per PATROL run, about 8-14 s on one core here.
/// Experiment I's matrix settings ([`super::toy::experiment_config`]) take 114.7M samples and
/// ~100-190 s a run, too long for hundreds of runs on two cores; the larger learning rate
/// lets a policy travel about as far in fewer, smaller batches.
///
/// The learning rate is each measured method's better one at this budget: 3e-3 for
/// Algorithm 1 (and the benchmark's first rate for any other method, none measured at
/// another), 6e-3 for `patrol-proximal`, which also anneals it to a quarter of that instead
/// of 0 (`anneal_to` 0.25) and outputs an average over about the last 50 iterations
/// (`average_rate` 0.02). At 3e-3 the variant's last misses were not noise but a slow
/// approach that the annealed learning rate froze: every seed of a game stopped at about
/// the same point short of the NE, an action that overshot to a low probability early
/// still climbing back at the end. Twice the learning rate finishes that approach, and the
/// longer output average takes out the larger steps' noise. Algorithm 1 at 6e-3 does
/// worse (92 of the README's 340 runs at an ε-NE against 97, twice the mean NashConv).
/// The budget was I = 200 until the variant's one run left short of the NE at those
/// settings (a dominated action still decaying when the learning rate stopped it) finished
/// at I = 300. On a fresh set of games one run of 320 still ended at 1.07 ε there, a
/// dominated action fading too slowly again; with the learning rate ending at a quarter,
/// not 0, dominated actions keep fading to the end of the run, and the longer average
/// takes out the noise of the larger late steps (the README's "Learning to the end").
pub fn benchmark_config(method: Method) -> SolverConfig {
    let proximal = method == Method::PatrolProximal;
    SolverConfig {
        iterations: 300,
        inner_iterations: 5,
        eval_episodes: 1024,
        average_rate: if proximal { 0.02 } else { super::AVERAGE_RATE },
        ppo: PpoConfig {
            envs: 8,
            steps_per_env: 128,
            learning_rate: if proximal { 6e-3 } else { 3e-3 },
            anneal_lr: true,
            anneal_to: proximal.then_some(0.25),
            threads: None,
            ..PpoConfig::patrol_toy()
        },
        ..SolverConfig::default()
    }
}

/// The per-group summary of one method.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct GroupSummary {
    pub group: String,
    pub method: Method,
    pub games: usize,
    pub runs: usize,
    /// Runs whose final pair is an ε-NE.
    pub converged: usize,
    pub mean_nash_conv: f64,
    pub max_nash_conv: f64,
    /// The mean and largest NashConv as fractions of each game's payoff range (ε is 1%).
    pub mean_relative: f64,
    pub max_relative: f64,
}

/// A record's NashConv as a fraction of its game's payoff range.
fn relative(r: &ToyRecord) -> f64 {
    r.exploitability / (r.nash_conv_tolerance / super::toy::MATRIX_NASHCONV)
}

/// Every (group, method) summary, groups in the order of `games`, methods in order of
/// appearance.
pub fn summarise(games: &[BenchGame], records: &[ToyRecord]) -> Vec<GroupSummary> {
    let mut groups: Vec<&str> = Vec::new();
    for g in games {
        if !groups.contains(&g.group.as_str()) {
            groups.push(&g.group);
        }
    }
    let mut methods: Vec<Method> = Vec::new();
    for r in records {
        if !methods.contains(&r.method) {
            methods.push(r.method);
        }
    }
    let mut out = Vec::new();
    for group in groups {
        let in_group: Vec<&str> = games
            .iter()
            .filter(|g| g.group == group)
            .map(|g| g.game.as_str())
            .collect();
        for &method in &methods {
            let rs: Vec<&ToyRecord> = records
                .iter()
                .filter(|r| r.method == method && in_group.contains(&r.game.as_str()))
                .collect();
            let n = rs.len().max(1) as f64;
            let fold = |f: &dyn Fn(&ToyRecord) -> f64| {
                (
                    rs.iter().map(|r| f(r)).sum::<f64>() / n,
                    rs.iter().map(|r| f(r)).fold(0.0, f64::max),
                )
            };
            let (mean_nash_conv, max_nash_conv) = fold(&|r| r.exploitability);
            let (mean_relative, max_relative) = fold(&relative);
            out.push(GroupSummary {
                group: group.to_string(),
                method,
                games: in_group.len(),
                runs: rs.len(),
                converged: rs.iter().filter(|r| r.converged).count(),
                mean_nash_conv,
                max_nash_conv,
                mean_relative,
                max_relative,
            });
        }
    }
    out
}

/// The report: per group and method, runs at an ε-NE and the NashConv (absolute and as a
/// percentage of the payoff range); then the constructed games one by one, then every run.
pub fn markdown(games: &[BenchGame], records: &[ToyRecord]) -> String {
    let mut s = String::from(
        "# PATROL on m × n matrix games\n\nRuns whose final pair is an ε-NE by exact \
         NashConv (ε = 1% of the game's payoff range), and the mean and largest NashConv, \
         absolute and as a percentage of the payoff range.\n\n\
         | games | method | runs at an ε-NE | mean NashConv | max NashConv | mean % of range | \
         max % of range |\n|---|---|---|---|---|---|---|\n",
    );
    for g in summarise(games, records) {
        s.push_str(&format!(
            "| {} ({} games) | {} | {}/{} | {:.4} | {:.4} | {:.2}% | {:.2}% |\n",
            g.group,
            g.games,
            g.method,
            g.converged,
            g.runs,
            g.mean_nash_conv,
            g.max_nash_conv,
            100.0 * g.mean_relative,
            100.0 * g.max_relative
        ));
    }
    let constructed: Vec<&BenchGame> = games.iter().filter(|g| g.group == CONSTRUCTED).collect();
    if !constructed.is_empty() {
        s.push_str(
            "\n## Constructed games\n\n| game | what | method | runs at an ε-NE | mean NashConv \
             | ε |\n|---|---|---|---|---|---|\n",
        );
        for g in constructed {
            let mut methods: Vec<Method> = Vec::new();
            for r in records.iter().filter(|r| r.game == g.game) {
                if !methods.contains(&r.method) {
                    methods.push(r.method);
                }
            }
            for m in methods {
                let rs: Vec<&ToyRecord> = records
                    .iter()
                    .filter(|r| r.game == g.game && r.method == m)
                    .collect();
                let mean = rs.iter().map(|r| r.exploitability).sum::<f64>() / rs.len() as f64;
                s.push_str(&format!(
                    "| `{}` | {} | {m} | {}/{} | {mean:.4} | {:.4} |\n",
                    g.game,
                    g.note,
                    rs.iter().filter(|r| r.converged).count(),
                    rs.len(),
                    rs[0].nash_conv_tolerance
                ));
            }
        }
    }
    s.push_str(
        "\n## Every run\n\n| game | method | seed | NashConv | ε | ε-NE | samples | seconds |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for r in records {
        s.push_str(&format!(
            "| `{}` | {} | {} | {:.4} | {:.4} | {} | {} | {:.1} |\n",
            r.game,
            r.method,
            r.seed,
            r.exploitability,
            r.nash_conv_tolerance,
            if r.converged { "yes" } else { "no" },
            r.samples,
            r.seconds
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use patrol_games::toy::load_toy;

    #[test]
    fn the_benchmark_gives_each_method_its_better_rate_on_one_budget() {
        let patrol = benchmark_config(Method::Patrol);
        let proximal = benchmark_config(Method::PatrolProximal);
        assert_eq!(patrol.ppo.learning_rate, 3e-3);
        assert_eq!(proximal.ppo.learning_rate, 6e-3);
        assert_eq!(proximal.average_rate, 0.02);
        assert_eq!(proximal.ppo.anneal_to, Some(0.25));
        assert_eq!(patrol.average_rate, crate::solvers::AVERAGE_RATE);
        assert_eq!(patrol.ppo.anneal_to, None);
        assert_eq!(patrol.iterations, 300);
        // One budget: every setting that sets the samples is the same.
        assert_eq!(
            (
                patrol.iterations,
                patrol.inner_iterations,
                patrol.eval_episodes
            ),
            (
                proximal.iterations,
                proximal.inner_iterations,
                proximal.eval_episodes
            )
        );
        assert_eq!(
            (
                patrol.ppo.envs,
                patrol.ppo.steps_per_env,
                patrol.ppo.update_epochs
            ),
            (
                proximal.ppo.envs,
                proximal.ppo.steps_per_env,
                proximal.ppo.update_epochs
            )
        );
        assert_eq!(patrol.pairs, proximal.pairs);
        patrol.check().unwrap();
        proximal.check().unwrap();
    }

    #[test]
    fn random_games_are_seeded_per_size_and_index() {
        let a = random_games(&[2, 3], 3, 7).unwrap();
        assert_eq!(a.len(), 6);
        assert_eq!(a, random_games(&[2, 3], 3, 7).unwrap());
        // A size's games do not depend on the other sizes or on the count.
        assert_eq!(a[3..5], random_games(&[3], 2, 7).unwrap()[..]);
        assert_ne!(a, random_games(&[2, 3], 3, 8).unwrap());
        for g in &a {
            let t = load_toy(&g.game).unwrap();
            let m = t.as_matrix().unwrap();
            assert!(m.payoff().iter().flatten().all(|x| x.abs() <= 1.0));
        }
        assert!(random_games(&[1], 1, 0).is_err());
        assert!(random_games(&[MAX_SIZE + 1], 1, 0).is_err());
    }

    #[test]
    fn constructed_games_have_partial_or_biased_support() {
        for g in constructed_games() {
            let t = load_toy(&g.game).unwrap();
            let nash = t.nash().unwrap();
            let partial_or_biased = nash.strategies.iter().any(|s| match s {
                patrol_games::toy::Strategy::Mixed(p) => {
                    let u = 1.0 / p.len() as f64;
                    p.iter().any(|x| (x - u).abs() > 0.05)
                }
                _ => false,
            });
            assert!(partial_or_biased, "{}: {:?}", g.game, nash.strategies);
        }
    }
}

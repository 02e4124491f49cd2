//! PATROL, the paper's Algorithm 1, in the order it runs:
//!
//! 1. start K pairs `(π1_k, π2_k)` from the problem's starting parameters and estimate the
//!    value table `V[i][j]` (every `π1_i` against every `π2_j`, `M` episodes each);
//! 2. each iteration, for each pair k in turn:
//!    1. `π1_k`'s strongest opponent is `argmin_j V[k][j]`, `π2_k`'s is `argmax_i V[i][k]`;
//!    2. each trains `l` PPO iterations against a frozen copy of its strongest opponent;
//!    3. the value table is refitted (Eqn 7, see [`super::population`]), so pair k + 1
//!       chooses its opponents by the values after pair k's update;
//! 3. after each iteration the log records the estimated maximin and minimax values and their
//!    gap (Eqn 8);
//! 4. after `I` iterations the last table has played every `π1_j` against every `π2_j`; the
//!    output is the strongest policy of each side ([`super::FinalPick`]).
//!
//! **Anchors** ([`SolverConfig::anchors`], beyond the paper, for either method): fixed
//! opponents, sandboxed guests such as scripted strategies, that join both sides'
//! populations and never train. The table then has `K + F` rows and columns: the K learners
//! first, then the F anchors (an anchor as player 1 in the rows, as player 2 in the
//! columns). Step 2.1 chooses among all of them, so a learner whose strongest opponent is an
//! anchor trains against that guest; step 2.3 re-estimates pair k's cells against the
//! anchors with the same episode seeds as the learners' cells (the anchors' cells among
//! themselves are estimated once, at the start). The log's maximin, minimax and gap are the
//! extended table's; step 4 picks among the learners only, each scored against every
//! opponent in the table. The anchors play on this machine, also when the learners' cells go
//! to workers.
//!
//! **The cross-seat pick** ([`SolverConfig::cross_seat_pick`], beyond the paper, plain
//! PATROL on symmetric games): step 4 first extends the last table so that every learner
//! plays both seats. Each seat's entries become its own K learners, then the other side's K
//! learners playing this seat, then the anchors: `2K + F` rows and columns. The new cells
//! are estimated with the last refit's episode seeds, on this machine. Each seat outputs the
//! best of its first 2K entries against all of the other seat's, so a learner that plays the
//! other seat better than that seat's own learners is output there. The solution's table and
//! `picked` are the extended ones, and so is the gap a certificate reads.
//!
//! **The anchor share** ([`SolverConfig::anchor_share`], beyond the paper, with anchors):
//! in step 2.2 a learner whose strongest opponent is a learner plays that share of its
//! episodes against a uniformly drawn anchor instead ([`ShareMix`]), so it keeps training
//! against the anchors after they stop being anyone's strongest opponent.
//!
//! `patrol-proximal` ([`Method::PatrolProximal`], beyond the paper) is the same loop with
//! one change in step 2.2: each learner's PPO loss also pulls it towards its side's magnet
//! ([`super::magnet`]), a slow average of the side's policies: it starts as their mean and
//! after every iteration moves a step `β` ([`SolverConfig::magnet_rate`]) towards their
//! current mean.

use anyhow::{Context, Result, anyhow};

use super::magnet::{Averages, Magnet};
use super::population::{estimate_players, estimate_table};
use super::{
    Checkpoints, FinalPick, IterationLog, Meter, Method, Populations, Problem, Progress, RunState,
    SaveState, Solution, SolverConfig, config_text, table_bits,
};
use crate::learner::Learner;
use crate::matches::fitted;
use crate::player::{Player, ShareMix};
use crate::rollout::{NativePolicy, OpponentSpec, Params, PlayerFactory, RemoteRollouts};
use crate::seed::derive_seed;

/// Seed streams of a run.
const LEARNER_STREAM: u64 = 0x5041_5452;
const EVAL_STREAM: u64 = 0x4556_414c;

/// Runs Algorithm 1 as `method` (`patrol` or `patrol-proximal`, see the module docs), from
/// `checkpoints.from` if given.
pub fn patrol(
    method: Method,
    problem: &Problem,
    cfg: &SolverConfig,
    seed: u64,
    progress: &mut Progress,
    checkpoints: &mut Checkpoints,
) -> Result<Solution> {
    if !method.is_patrol() {
        return Err(anyhow!("{method} is not PATROL; call solvers::baselines"));
    }
    let k_pairs = cfg.pairs;
    problem.check(k_pairs)?;
    let game = problem.game;
    cfg.check_cross_seat(game.spec(), &problem.layouts)?;
    let mut meter = Meter::new();
    let mut learners: [Vec<Learner>; 2] = [Vec::new(), Vec::new()];
    #[allow(clippy::needless_range_loop)] // side and k also derive the seed
    for side in 0..2 {
        for k in 0..k_pairs {
            learners[side].push(Learner::from_params(
                problem.layouts[side].clone(),
                problem.starts[side][k].clone(),
                derive_seed(seed ^ LEARNER_STREAM, (side * k_pairs + k) as u64),
            )?);
        }
    }
    let current = |l: &[Vec<Learner>; 2]| -> Populations {
        [
            l[0].iter().map(Learner::params).collect(),
            l[1].iter().map(Learner::params).collect(),
        ]
    };
    // The table's episode seeds: refit `r` (0 before training, then one per pair update).
    let eval_seed = |r: usize| derive_seed(seed ^ EVAL_STREAM, r as u64);
    let anchors = problem.anchors;
    let spec = game.spec().clone();
    // An anchor's player in seat `seat` (0 or 1), and a learner's.
    let anchor = |a: usize, seat: usize| fitted(&anchors[a], &spec, seat);
    let layouts = &problem.layouts;
    let native = |seat: usize, params: &[f32]| -> Result<Box<dyn Player>> {
        Ok(Box::new(NativePolicy::new(
            "learner",
            &layouts[seat],
            params,
        )?))
    };
    // The table after refit `r`: the learners' K × K cells estimated afresh; with anchors,
    // `prev`'s anchor cells kept but those of learner pair `changed` (all of them, and the
    // anchors' cells among themselves, without `prev`).
    let refit = |pops: &Populations,
                 r: usize,
                 meter: &mut Meter,
                 prev: Option<&super::ValueTable>,
                 changed: usize| {
        let started = std::time::Instant::now();
        let (mut table, steps) = estimate_table(
            game,
            problem.workers.as_ref(),
            &problem.layouts,
            &pops[0],
            &pops[1],
            cfg.eval_episodes,
            cfg.reward_range,
            cfg.confidence_p,
            eval_seed(r),
        )?;
        meter.eval += steps;
        if !anchors.is_empty() {
            let (n, f) = (pops[0].len(), anchors.len());
            let mut values = match prev {
                Some(p) => p.values.clone(),
                None => vec![vec![0.0; n + f]; n + f],
            };
            for (row, fresh) in values.iter_mut().zip(&table.values) {
                row[..n].copy_from_slice(fresh);
            }
            let seed = eval_seed(r);
            let mut cell = |x: &PlayerFactory, y: &PlayerFactory| {
                let (v, steps) = estimate_players(game, x, y, cfg.eval_episodes, seed)
                    .context("an anchor's evaluation episodes")?;
                meter.eval += steps;
                Ok::<_, anyhow::Error>(v)
            };
            let learners = match prev {
                Some(_) => changed..changed + 1,
                None => 0..n,
            };
            for k in learners {
                for a in 0..f {
                    values[k][n + a] = cell(&|| native(0, &pops[0][k]), &|| anchor(a, 1))?;
                    values[n + a][k] = cell(&|| anchor(a, 0), &|| native(1, &pops[1][k]))?;
                }
            }
            if prev.is_none() {
                for a in 0..f {
                    for b in 0..f {
                        values[n + a][n + b] = cell(&|| anchor(a, 0), &|| anchor(b, 1))?;
                    }
                }
            }
            table.values = values;
        }
        meter.eval_seconds += started.elapsed().as_secs_f64();
        Ok::<_, anyhow::Error>(table)
    };
    let table_log = |meter: &Meter, t: usize, table: &super::ValueTable| IterationLog {
        maximin: Some(table.maximin().1),
        minimax: Some(table.minimax().1),
        gap: Some(table.gap()),
        values: Some(table.values.clone()),
        ..meter.log(method, t)
    };

    let save = |save: &mut Option<&mut SaveState>,
                learners: &[Vec<Learner>; 2],
                table: &super::ValueTable,
                averages: &Option<Averages>,
                meter: &Meter,
                log: &[IterationLog]| {
        match save {
            Some(f) => f(&RunState {
                method,
                seed,
                config: config_text(cfg),
                iteration: log.len() - 1,
                learners: [0, 1].map(|s| learners[s].iter().map(Learner::checkpoint).collect()),
                train_samples: meter.train,
                eval_samples: meter.eval,
                seconds: meter.seconds(),
                eval_seconds: meter.eval_seconds,
                log: log.to_vec(),
                table: Some(table_bits(table)),
                // patrol-proximal: each side's magnet and average.
                history: averages
                    .as_ref()
                    .map(Averages::to_history)
                    .unwrap_or_default(),
                choice_rng: None,
                returns: [0; 2],
                format: RunState::FORMAT,
            }),
            None => Ok(()),
        }
    };

    let proximal = method == Method::PatrolProximal;
    let (mut table, mut averages, mut log) = match checkpoints.from.take() {
        Some(state) => {
            learners = state.restore_learners()?;
            if (0..2).any(|s| learners[s].len() != k_pairs) {
                return Err(anyhow!("the checkpoint does not hold {k_pairs} pairs"));
            }
            meter = Meter::resumed(&state);
            let averages = match proximal {
                true => Some(Averages::from_history(&state, &current(&learners))?),
                false => None,
            };
            let table = state.restore_table(cfg)?;
            if table.rows() != k_pairs + anchors.len() {
                return Err(anyhow!(
                    "the checkpoint's table has {} rows, not K + anchors = {}",
                    table.rows(),
                    k_pairs + anchors.len()
                ));
            }
            (table, averages, state.log)
        }
        None => {
            let pops = current(&learners);
            let table = refit(&pops, 0, &mut meter, None, 0)?;
            let averages = proximal.then(|| Averages::start(&pops));
            let log = vec![table_log(&meter, 0, &table)];
            progress(&log[0], &pops);
            save(
                &mut checkpoints.save,
                &learners,
                &table,
                &averages,
                &meter,
                &log,
            )?;
            (table, averages, log)
        }
    };
    let mut pops = current(&learners);
    let mut train_game = super::TrainGame::new(game, cfg)?;
    for t in log.len() - 1..cfg.iterations {
        // How far through the run: the shaping and the magnet's floor anneal with it.
        let progress_frac = t as f64 / cfg.iterations as f64;
        let mut opponents = Vec::with_capacity(k_pairs);
        let mut returns = [0.0f64; 2];
        for k in 0..k_pairs {
            // (1) the strongest opponents, by the current estimates.
            let j_star = table.strongest_opponent_of_p1(k);
            let i_star = table.strongest_opponent_of_p2(k);
            opponents.push([j_star, i_star]);
            // (2) l PPO iterations of each side against a frozen copy of it. The two sides
            // are independent (each trains against the other side's frozen policy, with its
            // own seed), so they train at once: one side's PPO update, serial for small
            // minibatches, then shares the cores with the other's rollouts and update, or,
            // with workers, runs here while the other side's batch is played there.
            let (g, shaping) = train_game.at(game, progress_frac)?;
            let workers = problem.workers;
            let pops_now = &pops;
            let averages_now = &averages;
            let train_side = |side: usize,
                              learner: &mut Learner,
                              g: &dyn patrol_games::Game|
             -> Result<crate::learner::TrainStats> {
                let opp = if side == 0 { j_star } else { i_star };
                let seat = 1 - side;
                let layout = &layouts[seat];
                // Indices from K on are the anchors (module docs).
                let fixed = opp.checked_sub(k_pairs);
                let share = cfg.anchor_share;
                let mixed = fixed.is_none() && share > 0.0;
                let factory: Box<PlayerFactory> = match fixed {
                    Some(a) => Box::new(move || anchor(a, seat)),
                    None if mixed => Box::new(move || {
                        let others = (0..anchors.len())
                            .map(|a| anchor(a, seat))
                            .collect::<Result<Vec<_>>>()?;
                        let main = native(seat, &pops_now[seat][opp])?;
                        Ok(Box::new(ShareMix::new(main, others, share)) as Box<dyn Player>)
                    }),
                    None => Box::new(move || native(seat, &pops_now[seat][opp])),
                };
                // An anchor is a guest here: its opponent's rollouts stay on this machine.
                let remote = match fixed {
                    Some(_) => None,
                    None if mixed => None,
                    None => workers.map(|workers| RemoteRollouts {
                        workers,
                        shaping,
                        opponent: OpponentSpec::Native {
                            layout: layout.clone(),
                            params: Params(pops_now[seat][opp].clone()),
                        },
                    }),
                };
                let learner_seed = derive_seed(seed ^ LEARNER_STREAM, (side * k_pairs + k) as u64);
                let mut magnet = match averages_now {
                    None => None,
                    Some(m) => Some(
                        Magnet::new(
                            &layouts[side],
                            std::slice::from_ref(&m.magnets[side]),
                            cfg.magnet_weight,
                        )?
                        // Annealed to 0 over the run, as the learning rate: the floor lets
                        // an action come back while the policies move, and is gone at the end.
                        .with_floor(cfg.magnet_floor() * (1.0 - progress_frac)),
                    ),
                };
                learner.train_against_on(
                    remote.as_ref(),
                    g,
                    side,
                    &*factory,
                    cfg.inner_iterations,
                    &cfg.ppo,
                    learner_seed,
                    &mut |_| {},
                    magnet
                        .as_mut()
                        .map(|m| m as &mut dyn crate::learner::BatchLoss),
                )
            };
            let [first, second] = &mut learners;
            let (l0, l1) = (&mut first[k], &mut second[k]);
            let (g0, g1) = (g.boxed_clone(), g.boxed_clone());
            let run = &train_side;
            let stats = super::train_both(
                workers,
                move || run(0, l0, g0.as_ref()),
                move || run(1, l1, g1.as_ref()),
            )?;
            for (side, st) in stats.iter().enumerate() {
                meter.train += st.samples;
                returns[side] += st.last_mean_return / k_pairs as f64;
            }
            // (3) refit the value estimates with pair k's new policies (only pair k changed).
            for (pop, side) in pops.iter_mut().zip(&learners) {
                pop[k] = side[k].params();
            }
            table = refit(&pops, 1 + t * k_pairs + k, &mut meter, Some(&table), k)?;
        }
        let entry = IterationLog {
            opponents,
            train_return: Some(returns),
            ..table_log(&meter, t + 1, &table)
        };
        if let Some(a) = &mut averages {
            a.update(&pops, cfg);
        }
        progress(&entry, &pops);
        log.push(entry);
        save(
            &mut checkpoints.save,
            &learners,
            &table,
            &averages,
            &meter,
            &log,
        )?;
    }
    // (4) the last table played every π1_j against every π2_j: output the strongest.
    // patrol-proximal outputs each side's averaged policy instead, with a last table that
    // plays it too (so the final gap covers what is output).
    let picked = match &averages {
        None if cfg.cross_seat_pick => {
            let started = std::time::Instant::now();
            // The last refit's episode seeds, so the new cells compare with the table's.
            let seed = eval_seed(cfg.iterations * k_pairs);
            let entry = |seat: usize, e: usize| match e.checked_sub(2 * k_pairs) {
                Some(a) => anchor(a, seat),
                None => {
                    let (side, k) = cross_seat_learner(seat, e, k_pairs);
                    native(seat, &pops[side][k])
                }
            };
            let (full, picked) = cross_seat_table(&table, k_pairs, cfg.final_pick, &mut |r, c| {
                let (v, steps) = estimate_players(
                    game,
                    &|| entry(0, r),
                    &|| entry(1, c),
                    cfg.eval_episodes,
                    seed,
                )
                .context("the cross-seat pick's evaluation episodes")?;
                meter.eval += steps;
                Ok(v)
            })?;
            meter.eval_seconds += started.elapsed().as_secs_f64();
            table = full;
            picked
        }
        None => table.pick_among(cfg.final_pick, k_pairs, k_pairs),
        Some(a) => {
            for (pop, out) in pops.iter_mut().zip(&a.outputs) {
                pop.push(out.clone());
            }
            // K + 1 learners now: every anchor cell afresh.
            table = refit(&pops, 1 + cfg.iterations * k_pairs, &mut meter, None, 0)?;
            [k_pairs, k_pairs]
        }
    };
    let output = |seat: usize| match cfg.cross_seat_pick {
        true => {
            let (side, k) = cross_seat_learner(seat, picked[seat], k_pairs);
            &pops[side][k]
        }
        false => &pops[seat][picked[seat]],
    };
    Ok(Solution {
        method,
        seed,
        policies: [0, 1].map(|seat| output(seat).clone()),
        picked: Some(picked),
        final_table: Some(table),
        samples: meter.train + meter.eval,
        train_samples: meter.train,
        eval_samples: meter.eval,
        side_iterations: cfg.side_budget(),
        optimizer_steps: cfg.optimizer_steps(method),
        seconds: meter.seconds(),
        eval_seconds: meter.eval_seconds,
        log,
    })
}

/// The learner (side, index) that is entry `e < 2K` of `seat` in [`cross_seat_table`]'s
/// table: the seat's own K learners, then the other side's.
fn cross_seat_learner(seat: usize, e: usize, k_pairs: usize) -> (usize, usize) {
    ((seat + e / k_pairs) % 2, e % k_pairs)
}

/// Player 1's value of row entry `r` in seat 1 against column entry `c` in seat 2, of
/// [`cross_seat_table`]'s table.
pub(super) type CrossCell<'a> = dyn FnMut(usize, usize) -> Result<f64> + 'a;

/// [`SolverConfig::cross_seat_pick`]: `table` extended so that every learner plays both
/// seats. Each seat's entries are its own K learners, then the other side's K learners
/// playing this seat, then the anchors. The cells `table` holds are copied; `cell` gives the
/// others (those with a row or column from K to 2K). Returns the extended table and each
/// seat's pick among its 2K learners, each scored against every entry of the other seat
/// ([`super::ValueTable::pick_among`]); ties go to the seat's own learners.
pub(super) fn cross_seat_table(
    table: &super::ValueTable,
    k_pairs: usize,
    how: FinalPick,
    cell: &mut CrossCell,
) -> Result<(super::ValueTable, [usize; 2])> {
    let n = table.rows() + k_pairs;
    // An entry's index in `table`, if it has one: the own learners and the anchors.
    let old = |e: usize| match e {
        e if e < k_pairs => Some(e),
        e if e < 2 * k_pairs => None,
        e => Some(e - k_pairs),
    };
    let mut values = vec![vec![0.0; n]; n];
    for (r, row) in values.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = match (old(r), old(c)) {
                (Some(i), Some(j)) => table.values[i][j],
                _ => cell(r, c)?,
            };
        }
    }
    let full = super::ValueTable {
        values,
        episodes: table.episodes,
        epsilon: table.epsilon,
        confidence: table.confidence,
    };
    let picked = full.pick_among(how, 2 * k_pairs, 2 * k_pairs);
    Ok((full, picked))
}

//! Populations of policies and their value table: `V[i][j]`, player 1's estimated value of
//! `π1_i` against `π2_j`, and the selections made from it.
//!
//! **The value estimate (Eqn 7).** `V_η` is fitted to Monte-Carlo returns by least squares,
//! `min Σ (V_η(s) - G)^2`. For the value of a pair at the game's start state — all that
//! PATROL's selections compare — the minimiser over the `M` episodes of that pair is their
//! mean return, so the table holds exactly that minimiser (no optimiser error). Each entry is
//! within `ε = range · sqrt(ln(2/p) / 2M)` of the true value with probability `1 - p`
//! (Hoeffding, [`crate::value::hoeffding_epsilon`]).

use anyhow::{Context, Result, anyhow};
use patrol_games::Game;
use patrol_runtime::Layout;
use serde::{Deserialize, Serialize};

use super::Workers;
use crate::player::Player;
use crate::rollout::{NativePolicy, PlayerFactory};
use crate::value::{EvalWork, NativeSide, PairEvaluator, hoeffding_epsilon};
use crate::work::Backend;

/// Which policy of each side PATROL outputs at the end.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FinalPick {
    /// The row (column) with the best mean value against all opponents: the official
    /// implementation's pick.
    BestMean,
    /// The row with the best worst case (`argmax_i min_j V[i][j]`; columns likewise).
    BestWorstCase,
}

/// `V[i][j] = V1(π1_i, π2_j)`, player 1's estimated value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ValueTable {
    pub values: Vec<Vec<f64>>,
    /// `M`, episodes behind each entry.
    pub episodes: u64,
    /// Hoeffding's ε of each entry, when the reward range is known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub epsilon: Option<f64>,
    /// The confidence `1 - p` that goes with ε.
    pub confidence: f64,
}

impl ValueTable {
    /// A table from values (tests, hand-made tables).
    pub fn from_values(values: Vec<Vec<f64>>) -> Self {
        ValueTable {
            values,
            episodes: 0,
            epsilon: None,
            confidence: 0.0,
        }
    }

    pub fn rows(&self) -> usize {
        self.values.len()
    }

    pub fn cols(&self) -> usize {
        self.values.first().map_or(0, Vec::len)
    }

    /// The strongest opponent of `π1_i` among all `π2_j`: the one that holds player 1's
    /// value lowest.
    pub fn strongest_opponent_of_p1(&self, i: usize) -> usize {
        strongest_opponent(&self.values[i], 0)
    }

    /// The strongest opponent of `π2_j` among all `π1_i`: the one with the highest value.
    pub fn strongest_opponent_of_p2(&self, j: usize) -> usize {
        let col: Vec<f64> = self.values.iter().map(|r| r[j]).collect();
        strongest_opponent(&col, 1)
    }

    /// `(argmax_i, max_i min_j V[i][j])`: the estimated maximin value.
    pub fn maximin(&self) -> (usize, f64) {
        let worst: Vec<f64> = self
            .values
            .iter()
            .map(|r| r.iter().cloned().fold(f64::INFINITY, f64::min))
            .collect();
        let i = argbest(&worst, true);
        (i, worst[i])
    }

    /// `(argmin_j, min_j max_i V[i][j])`: the estimated minimax value.
    pub fn minimax(&self) -> (usize, f64) {
        let worst: Vec<f64> = (0..self.cols())
            .map(|j| {
                self.values
                    .iter()
                    .map(|r| r[j])
                    .fold(f64::NEG_INFINITY, f64::max)
            })
            .collect();
        let j = argbest(&worst, false);
        (j, worst[j])
    }

    /// `minimax - maximin`, the gap PATROL shrinks (never negative).
    pub fn gap(&self) -> f64 {
        self.minimax().1 - self.maximin().1
    }

    /// The policy of each side to output: `[row, column]`.
    pub fn pick(&self, how: FinalPick) -> [usize; 2] {
        self.pick_among(how, self.rows(), self.cols())
    }

    /// [`Self::pick`] among the first `rows` rows and `cols` columns only (PATROL's learners,
    /// when the table's last rows and columns are fixed anchors), each scored against every
    /// opponent in the table.
    pub fn pick_among(&self, how: FinalPick, rows: usize, cols: usize) -> [usize; 2] {
        let (rows, cols) = (rows.min(self.rows()), cols.min(self.cols()));
        let column = |j: usize| self.values.iter().map(move |r| r[j]);
        let (row_scores, col_scores): (Vec<f64>, Vec<f64>) = match how {
            FinalPick::BestMean => {
                let (n, m) = (self.cols().max(1) as f64, self.rows().max(1) as f64);
                (
                    self.values[..rows]
                        .iter()
                        .map(|r| r.iter().sum::<f64>() / n)
                        .collect(),
                    (0..cols).map(|j| column(j).sum::<f64>() / m).collect(),
                )
            }
            FinalPick::BestWorstCase => (
                self.values[..rows]
                    .iter()
                    .map(|r| r.iter().cloned().fold(f64::INFINITY, f64::min))
                    .collect(),
                (0..cols)
                    .map(|j| column(j).fold(f64::NEG_INFINITY, f64::max))
                    .collect(),
            ),
        };
        [argbest(&row_scores, true), argbest(&col_scores, false)]
    }
}

/// The index of the largest (`max`) or smallest value; ties go to the lowest index.
fn argbest(v: &[f64], max: bool) -> usize {
    let mut best = 0;
    for (i, &x) in v.iter().enumerate() {
        if (max && x > v[best]) || (!max && x < v[best]) {
            best = i;
        }
    }
    best
}

/// The strongest opponent of a player of `side` (0 or 1), given player 1's value against
/// each candidate opponent: player 1's strongest opponent minimises it, player 2's maximises
/// it. Ties go to the lowest index.
pub fn strongest_opponent(values: &[f64], side: usize) -> usize {
    argbest(values, side == 1)
}

/// self-play-VA's choice: the strongest of the past opponents, as [`strongest_opponent`]
/// (kept as its own name so the baseline's selection is tested on its own).
pub fn strongest_past_opponent(values_against_past: &[f64], side: usize) -> usize {
    strongest_opponent(values_against_past, side)
}

/// Episodes of evaluation chunks: the same [`PairEvaluator`] chunk locally and on workers.
const EVAL_CHUNK: u64 = 256;

/// Player 1's mean return of `p1` against `p2` over `episodes` episodes (episode `e` seeded
/// `derive_seed(seed, e)`), and the steps played. Runs on the current rayon pool in fixed
/// chunks, or on `workers` chunk by chunk, so the result does not depend on the
/// number of threads or workers.
pub fn estimate_pair(
    game: &dyn Game,
    workers: Option<&Workers>,
    p1: (&Layout, &[f32]),
    p2: (&Layout, &[f32]),
    episodes: u64,
    seed: u64,
) -> Result<(f64, u64)> {
    Ok(estimate_pairs(game, workers, &[(p1, p2)], episodes, seed)?[0])
}

/// One side of a pair to evaluate: its layout and parameters.
type Side<'a> = (&'a Layout, &'a [f32]);

/// [`estimate_pair`] of any two players (a fixed anchor guest, for one), here: player 1's
/// mean return over `episodes` episodes in the same chunks, and the steps played.
pub fn estimate_players(
    game: &dyn Game,
    p1: &PlayerFactory,
    p2: &PlayerFactory,
    episodes: u64,
    seed: u64,
) -> Result<(f64, u64)> {
    let evaluator = PairEvaluator {
        episodes,
        chunk: EVAL_CHUNK,
        ..PairEvaluator::default()
    };
    evaluator
        .mean_return(game, p1, p2, seed)
        .context("evaluation episodes")
}

/// [`estimate_pair`] of every pair in `cells`; on workers, all cells' chunks at once.
pub fn estimate_pairs(
    game: &dyn Game,
    workers: Option<&Workers>,
    cells: &[(Side, Side)],
    episodes: u64,
    seed: u64,
) -> Result<Vec<(f64, u64)>> {
    let Some(workers) = workers else {
        return cells
            .iter()
            .map(|(p1, p2)| {
                let x = || -> Result<Box<dyn Player>> {
                    Ok(Box::new(NativePolicy::new("player 1", p1.0, p1.1)?))
                };
                let y = || -> Result<Box<dyn Player>> {
                    Ok(Box::new(NativePolicy::new("player 2", p2.0, p2.1)?))
                };
                estimate_players(game, &x, &y, episodes, seed)
            })
            .collect();
    };
    let chunks = episodes.div_ceil(EVAL_CHUNK).max(1);
    let mut items = Vec::new();
    for (p1, p2) in cells {
        for c in 0..chunks {
            items.push(EvalWork {
                game: workers.game.to_string(),
                players: [p1, p2].map(|(layout, params)| NativeSide {
                    layout: (*layout).clone(),
                    params: params.to_vec(),
                }),
                seed,
                start: c * EVAL_CHUNK,
                end: ((c + 1) * EVAL_CHUNK).min(episodes),
            });
        }
    }
    let answers = Backend::Remote(workers.remote).run_all(&items)?;
    let mut out = Vec::with_capacity(cells.len());
    for cell in answers.chunks(chunks as usize) {
        // The chunk sums in order, as `PairEvaluator::mean_return` adds them.
        let (mut sum, mut steps) = (0.0f64, 0u64);
        for a in cell {
            let part = a
                .as_ref()
                .map_err(|e| anyhow!("an evaluation chunk failed on a worker: {e}"))?;
            sum += part.sum;
            steps += part.steps;
        }
        out.push((sum / episodes.max(1) as f64, steps));
    }
    Ok(out)
}

/// Plays every `π1_i` against every `π2_j` for `episodes` episodes each and returns the
/// table and the steps played.
///
/// Every pair plays the same episode seeds (common random numbers): episode `e` of each pair
/// is seeded `derive_seed(seed, e)`, so the game's chance and both players' sampling draw the
/// same random numbers in every cell. What the solvers do with the table is compare cells
/// (the strongest opponent is an argmin or argmax over a row or a column), and with shared
/// random numbers a difference between two cells comes from the policies, not from the
/// draws: between two matching-pennies policies 0.01 apart, independent seeds at M = 500 give
/// each cell a noise of ~0.045 and make the comparison a coin flip; shared seeds leave only
/// the episodes where the two policies' sampled actions differ.
#[allow(clippy::too_many_arguments)]
pub fn estimate_table(
    game: &dyn Game,
    workers: Option<&Workers>,
    layouts: &[Layout; 2],
    p1s: &[Vec<f32>],
    p2s: &[Vec<f32>],
    episodes: u64,
    reward_range: Option<f64>,
    p: f64,
    seed: u64,
) -> Result<(ValueTable, u64)> {
    let cells: Vec<(Side, Side)> = p1s
        .iter()
        .flat_map(|a| {
            p2s.iter()
                .map(move |b| ((&layouts[0], &a[..]), (&layouts[1], &b[..])))
        })
        .collect();
    let estimates = estimate_pairs(game, workers, &cells, episodes, seed)?;
    let mut values = vec![vec![0.0; p2s.len()]; p1s.len()];
    let mut steps = 0;
    for (k, (v, n)) in estimates.into_iter().enumerate() {
        values[k / p2s.len()][k % p2s.len()] = v;
        steps += n;
    }
    Ok((
        ValueTable::of_estimates(values, episodes, reward_range, p),
        steps,
    ))
}

impl ValueTable {
    /// A table of values estimated from `episodes` episodes each, with the Hoeffding ε at
    /// failure probability `p` when the reward range is known.
    pub fn of_estimates(
        values: Vec<Vec<f64>>,
        episodes: u64,
        reward_range: Option<f64>,
        p: f64,
    ) -> Self {
        ValueTable {
            values,
            episodes,
            epsilon: reward_range.map(|r| hoeffding_epsilon(episodes, r, p)),
            confidence: 1.0 - p,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strongest_opponents_on_a_hand_made_table() {
        // Rows: player 1's policies; columns: player 2's. Player 1 wants high values.
        let t = ValueTable::from_values(vec![vec![0.3, -0.2, 0.1], vec![-0.5, 0.4, 0.0]]);
        // π1_0's strongest opponent holds it to -0.2 (column 1); π1_1's to -0.5 (column 0).
        assert_eq!(t.strongest_opponent_of_p1(0), 1);
        assert_eq!(t.strongest_opponent_of_p1(1), 0);
        // π2_j's strongest opponent is the row with the highest value in column j.
        assert_eq!(t.strongest_opponent_of_p2(0), 0);
        assert_eq!(t.strongest_opponent_of_p2(1), 1);
        assert_eq!(t.strongest_opponent_of_p2(2), 0);
        // maximin = max(-0.2, -0.5) at row 0; minimax = min(0.3, 0.4, 0.1) at column 2.
        assert_eq!(t.maximin(), (0, -0.2));
        assert_eq!(t.minimax(), (2, 0.1));
        assert!((t.gap() - 0.3).abs() < 1e-12);
        assert_eq!(t.pick(FinalPick::BestWorstCase), [0, 2]);
        // Row means 0.0667 / -0.0333; column means -0.1, 0.1, 0.05: the lowest is column 0.
        assert_eq!(t.pick(FinalPick::BestMean), [0, 0]);
    }

    #[test]
    fn the_output_is_picked_among_the_learners_scored_against_the_anchors_too() {
        // Two learners per side, then one anchor (row 2 as player 1, column 2 as player 2).
        let t = ValueTable::from_values(vec![
            vec![0.5, 0.5, -0.9],
            vec![0.2, 0.2, 0.1],
            vec![0.9, -0.8, 0.0],
        ]);
        // Against the learners alone row 0 is best (0.5 > 0.2, `sub` below); the anchor's
        // column drags its mean to 0.033 < row 1's 0.167. Column 2, the anchor, has the
        // lowest mean (-0.267) and worst case (0.1), but is never output.
        assert_eq!(t.pick_among(FinalPick::BestMean, 2, 2), [1, 1]);
        assert_eq!(t.pick_among(FinalPick::BestWorstCase, 2, 2), [1, 1]);
        assert_eq!(t.pick(FinalPick::BestMean), [1, 2]);
        assert_eq!(t.pick(FinalPick::BestWorstCase), [1, 2]);
        let sub = ValueTable::from_values(vec![vec![0.5, 0.5], vec![0.2, 0.2]]);
        assert_eq!(sub.pick(FinalPick::BestMean), [0, 0]);
    }

    #[test]
    fn ties_and_past_opponents() {
        assert_eq!(strongest_opponent(&[0.1, 0.1, 0.5], 0), 0);
        assert_eq!(strongest_opponent(&[0.1, 0.5, 0.5], 1), 1);
        // self-play-VA: player 1 trains against the past player 2 that beats it most.
        let vs_past = [0.2, -0.7, 0.4, -0.1];
        assert_eq!(strongest_past_opponent(&vs_past, 0), 1);
        assert_eq!(strongest_past_opponent(&vs_past, 1), 2);
    }

    #[test]
    fn the_table_of_matching_pennies_policies() {
        let game = patrol_games::load_game("matching-pennies").unwrap();
        let layout = super::super::toy::toy_layout(game.spec(), 0);
        let layouts = [layout.clone(), layout];
        // Logits [ln 0.8, ln 0.2] (heads 0.8) and [0, 0] (uniform).
        let heads = vec![0.8f32.ln(), 0.2f32.ln()];
        let uniform = vec![0.0, 0.0];
        let (t, steps) = estimate_table(
            game.as_ref(),
            None,
            &layouts,
            &[heads.clone(), uniform.clone()],
            &[heads, uniform],
            4000,
            Some(2.0),
            0.05,
            1,
        )
        .unwrap();
        assert_eq!(steps, 4 * 4000);
        // V(0.8, 0.8) = 0.36; everything against uniform is 0.
        assert!((t.values[0][0] - 0.36).abs() < 0.05, "{t:?}");
        for (i, j) in [(0, 1), (1, 0), (1, 1)] {
            assert!(t.values[i][j].abs() < 0.05, "{t:?}");
        }
        assert!(t.epsilon.unwrap() < 0.05);
    }

    #[test]
    fn cells_share_their_random_numbers() {
        // Common random numbers: two columns for nearly the same policy differ only in the
        // episodes where the two policies' sampled actions differ, i.e. far less than the
        // 1/sqrt(M) noise each cell has on its own.
        let game = patrol_games::load_game("matching-pennies").unwrap();
        let layout = super::super::toy::toy_layout(game.spec(), 0);
        let layouts = [layout.clone(), layout];
        let p = |heads: f32| vec![heads.ln(), (1.0 - heads).ln()];
        let (t, _) = estimate_table(
            game.as_ref(),
            None,
            &layouts,
            &[p(0.8), p(0.3)],
            &[p(0.5), p(0.5), p(0.505)],
            2000,
            None,
            0.05,
            7,
        )
        .unwrap();
        for row in &t.values {
            // The same policy in two columns: the same episodes, the same value.
            assert_eq!(row[0], row[1], "{t:?}");
            // 0.005 apart: at most a few of the 2,000 episodes differ (each by 2 / 2000).
            assert!((row[0] - row[2]).abs() <= 0.02, "{t:?}");
        }
    }
}

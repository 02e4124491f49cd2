//! Matrix games: one-shot, discrete, with the Nash equilibrium by linear programming.
//!
//! Rows are player 1's actions, columns player 2's, and `payoff[i][j]` is player 1's payoff
//! when player 1 plays `i` and player 2 plays `j` (player 2 gets its negative). Each episode
//! is one step with the constant observation `[0.0]`; the outcome is the sign of player 1's
//! reward.
//!
//! ```
//! use patrol_games::toy::MatrixGame;
//!
//! let g = MatrixGame::new("matrix(payoff=[[3,-1],[-2,1]])", vec![vec![3.0, -1.0], vec![-2.0, 1.0]])
//!     .unwrap();
//! let ne = g.solve().unwrap();
//! // 2x2 without a saddle point: p = (d-c)/(a-b-c+d) = 3/7, value = (ad-bc)/(a-b-c+d) = 1/7.
//! assert!((ne.row[0] - 3.0 / 7.0).abs() < 1e-7);
//! assert!((ne.value - 1.0 / 7.0).abs() < 1e-7);
//! assert!(g.nash_conv(&ne.row, &ne.col) < 1e-6);
//! ```
//!
//! Loading from text and files is done by [`crate::toy::load_toy`] and the registry; see the
//! [module docs](crate::toy) for the file format.

use microlp::{ComparisonOp, OptimizationDirection, Problem};
use serde::{Deserialize, Serialize};

use super::{
    BestResponse, CONVENTION, ExploitabilityReport, NashReport, Phase, Strategy, ToyAction, ToyKind,
};
use crate::{
    Action, ActionSpace, CheckAction, Game, GameError, GameSpec, Limits, Outcome, PlayerSpec, Step,
    ValueKind, ValueScale,
};

/// How far a probability vector's sum may be from 1.
pub const SUM_TOLERANCE: f64 = 1e-6;

/// A matrix game.
#[derive(Clone, Debug)]
pub struct MatrixGame {
    spec: GameSpec,
    title: String,
    description: Option<String>,
    payoff: Vec<Vec<f64>>,
    actions: [Vec<String>; 2],
    listed_nash: Option<MatrixNash>,
    phase: Phase,
}

/// A mixed-strategy Nash equilibrium of a matrix game.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MatrixNash {
    /// Player 1's probabilities over the rows.
    pub row: Vec<f64>,
    /// Player 2's probabilities over the columns.
    pub col: Vec<f64>,
    /// Player 1's expected payoff, `row^T A col`.
    pub value: f64,
}

/// The built-in matrix games.
pub(crate) fn builtin(name: &str) -> Option<MatrixGame> {
    let (title, payoff, rows, cols): (&str, Vec<Vec<f64>>, &[&str], &[&str]) = match name {
        "matching-pennies" => (
            "Matching pennies",
            vec![vec![1.0, -1.0], vec![-1.0, 1.0]],
            &["H", "T"],
            &["H", "T"],
        ),
        "rock-paper-scissors" => (
            "Rock-paper-scissors",
            vec![
                vec![0.0, -1.0, 1.0],
                vec![1.0, 0.0, -1.0],
                vec![-1.0, 1.0, 0.0],
            ],
            &["rock", "paper", "scissors"],
            &["rock", "paper", "scissors"],
        ),
        _ => return None,
    };
    let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect();
    let g = MatrixGame::new(name, payoff)
        .and_then(|g| g.with_actions(Some(names(rows)), Some(names(cols))))
        .expect("built-in matrices are valid");
    let n = g.payoff.len();
    let uniform = vec![1.0 / n as f64; n];
    Some(g.with_title(title).with_listed_nash_unchecked(MatrixNash {
        row: uniform.clone(),
        col: uniform,
        value: 0.0,
    }))
}

impl MatrixGame {
    /// A matrix game named `name` (its registry description). The error says what is wrong
    /// with the matrix: empty, ragged, or a non-finite entry.
    pub fn new(name: impl Into<String>, payoff: Vec<Vec<f64>>) -> Result<Self, String> {
        let limits = Limits::DEFAULT;
        // Sizes first, before any per-entry work: saturating, so no product overflows.
        let entries = payoff
            .iter()
            .fold(0usize, |n, row| n.saturating_add(row.len()));
        if entries > limits.max_matrix_entries {
            return Err(format!(
                "the payoff matrix has {} rows and {entries} entries, more than the limit of {} \
                 entries; a game this large is not a toy game",
                payoff.len(),
                limits.max_matrix_entries
            ));
        }
        if payoff.is_empty() {
            return Err(
                "the payoff matrix is empty; give at least one row with at least one \
                        entry, e.g. [[1,-1],[-1,1]]"
                    .into(),
            );
        }
        let cols = payoff[0].len();
        for (i, row) in payoff.iter().enumerate() {
            if row.is_empty() {
                return Err(format!(
                    "row {i} of the payoff matrix is empty; every row needs one entry per \
                     action of player 2"
                ));
            }
            if row.len() != cols {
                return Err(format!(
                    "the payoff matrix is ragged: row 0 has {cols} entries but row {i} has {}; \
                     every row needs one entry per action of player 2",
                    row.len()
                ));
            }
            if let Some(j) = row.iter().position(|v| !v.is_finite()) {
                return Err(format!(
                    "payoff entry [{i}][{j}] is {}, not a finite number",
                    row[j]
                ));
            }
            let max = limits.max_payoff_magnitude;
            if let Some(j) = row.iter().position(|v| v.abs() > max) {
                return Err(format!(
                    "payoff entry [{i}][{j}] is {:e}, larger in magnitude than the limit of {max:e}; \
                     rescale the payoffs (an equilibrium does not change when every payoff is \
                     multiplied by the same positive number)",
                    row[j]
                ));
            }
        }
        let name = name.into();
        let player = |n: usize| PlayerSpec {
            obs_size: 1,
            action_space: ActionSpace::Discrete { n: n as u32 },
        };
        Ok(MatrixGame {
            spec: GameSpec {
                name: name.clone(),
                players: [player(payoff.len()), player(cols)],
                max_steps: 1,
            },
            title: name,
            description: None,
            actions: [
                (0..payoff.len()).map(|i| i.to_string()).collect(),
                (0..cols).map(|j| j.to_string()).collect(),
            ],
            payoff,
            listed_nash: None,
            phase: Phase::NotReset,
        })
    }

    /// Names the actions (one unique, non-empty name per row / column); `None` keeps the
    /// indices as names.
    pub fn with_actions(
        mut self,
        rows: Option<Vec<String>>,
        cols: Option<Vec<String>>,
    ) -> Result<Self, String> {
        for (player, (names, key)) in [(rows, "row_actions"), (cols, "col_actions")]
            .into_iter()
            .enumerate()
        {
            let Some(names) = names else { continue };
            let n = self.actions[player].len();
            // A set, not a scan of the names before each: up to a million of them.
            let mut seen = std::collections::HashSet::new();
            if names.len() != n {
                return Err(format!(
                    "{key} has {} names but the matrix has {n} {}",
                    names.len(),
                    if player == 0 { "rows" } else { "columns" }
                ));
            }
            for (i, name) in names.iter().enumerate() {
                if name.trim().is_empty() {
                    return Err(format!("{key}[{i}] is an empty name"));
                }
                let max = Limits::DEFAULT.max_name_bytes;
                if name.len() > max {
                    return Err(format!(
                        "{key}[{i}] is {} bytes long, more than the limit of {max}",
                        name.len()
                    ));
                }
                if !seen.insert(name.as_str()) {
                    return Err(format!("{key} names `{name}` twice; names must be unique"));
                }
            }
            self.actions[player] = names;
        }
        Ok(self)
    }

    /// Sets the human name.
    pub fn with_title(mut self, title: impl Into<String>) -> Self {
        self.title = title.into();
        self
    }

    /// Sets a free-text description.
    pub fn with_description(mut self, description: Option<String>) -> Self {
        self.description = description;
        self
    }

    /// Records a known equilibrium after checking that it is one (NashConv within `1e-6`
    /// times the payoff range) and, when given, that its value is right.
    pub fn with_listed_nash(
        self,
        row: Vec<f64>,
        col: Vec<f64>,
        value: Option<f64>,
    ) -> Result<Self, String> {
        let msg = |e: GameError| match e {
            GameError::InvalidAction { player, reason } => {
                format!("nash.{}: {reason}", if player == 0 { "row" } else { "col" })
            }
            e => e.to_string(),
        };
        self.check_strategy(0, &row).map_err(msg)?;
        self.check_strategy(1, &col).map_err(msg)?;
        let v = self.value(&row, &col);
        let tol = 1e-6 * (1.0 + self.range());
        let conv = self.nash_conv(&row, &col);
        if conv > tol {
            let ne = self
                .solve()
                .map(|ne| {
                    format!(
                        "; an equilibrium is row={:?}, col={:?}, value={}",
                        ne.row, ne.col, ne.value
                    )
                })
                .unwrap_or_default();
            return Err(format!(
                "the listed nash is not an equilibrium: the players together gain {conv} by \
                 deviating (NashConv){ne}"
            ));
        }
        if let Some(listed) = value
            && !listed.is_finite()
        {
            return Err(format!(
                "the listed nash value {listed} is not a finite number"
            ));
        }
        if let Some(listed) = value
            && (listed - v).abs() > tol
        {
            return Err(format!(
                "the listed nash value {listed} is wrong: row^T A col = {v}"
            ));
        }
        Ok(self.with_listed_nash_unchecked(MatrixNash { row, col, value: v }))
    }

    fn with_listed_nash_unchecked(mut self, nash: MatrixNash) -> Self {
        self.listed_nash = Some(nash);
        self
    }

    /// The payoff matrix: `payoff()[i][j]` is player 1's payoff for rows `i`, column `j`.
    pub fn payoff(&self) -> &[Vec<f64>] {
        &self.payoff
    }

    /// Number of player 1's actions (rows).
    pub fn rows(&self) -> usize {
        self.payoff.len()
    }

    /// Number of player 2's actions (columns).
    pub fn cols(&self) -> usize {
        self.payoff[0].len()
    }

    /// The action names of player `player` (0: rows, 1: columns).
    pub fn action_names(&self, player: usize) -> &[String] {
        &self.actions[player.min(1)]
    }

    pub fn title(&self) -> &str {
        &self.title
    }

    pub fn description(&self) -> Option<&str> {
        self.description.as_deref()
    }

    /// The equilibrium the built-in game or the file lists, if any (already checked).
    pub fn listed_nash(&self) -> Option<&MatrixNash> {
        self.listed_nash.as_ref()
    }

    /// The spread of the payoffs, `max - min`, the scale for tolerances.
    fn range(&self) -> f64 {
        let all = self.payoff.iter().flatten();
        let max = all.clone().fold(f64::NEG_INFINITY, |a, &b| a.max(b));
        let min = all.fold(f64::INFINITY, |a, &b| a.min(b));
        max - min
    }

    /// Checks that `s` is a probability vector for player `player`: the right length, every
    /// entry finite and non-negative, summing to 1 within [`SUM_TOLERANCE`].
    pub fn check_strategy(&self, player: usize, s: &[f64]) -> Result<(), GameError> {
        let bad = |reason: String| Err(GameError::InvalidAction { player, reason });
        let n = self.actions[player.min(1)].len();
        if s.len() != n {
            // Name the actions when there are few; a game may have a million.
            let names = &self.actions[player.min(1)];
            let listed = if n <= 16 {
                format!(" ({})", names.join(", "))
            } else {
                String::new()
            };
            return bad(format!(
                "the strategy has {} probabilities, player {} has {n} actions{listed}",
                s.len(),
                player + 1,
            ));
        }
        if let Some(i) = s.iter().position(|p| !p.is_finite() || *p < 0.0) {
            return bad(format!(
                "probability {i} of the strategy is {}; probabilities must be finite and >= 0",
                s[i]
            ));
        }
        let sum: f64 = s.iter().sum();
        if (sum - 1.0).abs() > SUM_TOLERANCE {
            return bad(format!(
                "the strategy's probabilities sum to {sum}, not 1 (within {SUM_TOLERANCE})"
            ));
        }
        Ok(())
    }

    /// Player 1's expected payoff `p^T A q` (strategies assumed valid).
    pub fn value(&self, p: &[f64], q: &[f64]) -> f64 {
        self.payoff
            .iter()
            .zip(p)
            .map(|(row, pi)| pi * row.iter().zip(q).map(|(a, qj)| a * qj).sum::<f64>())
            .sum()
    }

    /// Player 1's best pure response to `q`: the row and player 1's payoff with it. Ties
    /// go to the lowest index.
    pub fn best_response_row(&self, q: &[f64]) -> (usize, f64) {
        let mut best = (0, f64::NEG_INFINITY);
        for (i, row) in self.payoff.iter().enumerate() {
            let v: f64 = row.iter().zip(q).map(|(a, qj)| a * qj).sum();
            if v > best.1 {
                best = (i, v);
            }
        }
        best
    }

    /// Player 2's best pure response to `p`: the column and player 1's payoff with it (the
    /// lowest, since player 2 gets its negative). Ties go to the lowest index.
    pub fn best_response_col(&self, p: &[f64]) -> (usize, f64) {
        let mut best = (0, f64::INFINITY);
        for j in 0..self.cols() {
            let v: f64 = self.payoff.iter().zip(p).map(|(row, pi)| pi * row[j]).sum();
            if v < best.1 {
                best = (j, v);
            }
        }
        best
    }

    /// `(max_p' V(p', q) - V(p, q)) + (V(p, q) - min_q' V(p, q'))`: the sum of both players'
    /// best-response gains (strategies assumed valid). Never negative.
    pub fn nash_conv(&self, p: &[f64], q: &[f64]) -> f64 {
        let v = self.value(p, q);
        let gain1 = (self.best_response_row(q).1 - v).max(0.0);
        let gain2 = (v - self.best_response_col(p).1).max(0.0);
        gain1 + gain2
    }

    /// A Nash equilibrium by linear programming (microlp), one LP per player:
    /// player 1 maximises `v` subject to `sum_i p_i A_ij >= v` for every column `j`, and
    /// player 2 minimises `w` subject to `sum_j A_ij q_j <= w` for every row. The payoffs
    /// are first rescaled to `[0, 1]`, which keeps the LP well conditioned whatever their
    /// size. The strategies are cleaned (tiny negatives to 0, renormalised) and the value is
    /// recomputed as `p^T A q`.
    ///
    /// A matrix of more than [`Limits::max_lp_entries`] entries is refused: the dense simplex
    /// would run for hours.
    pub fn solve(&self) -> Result<MatrixNash, GameError> {
        let (m, n) = (self.rows(), self.cols());
        let max = Limits::DEFAULT.max_lp_entries;
        if m * n > max {
            return Err(GameError::BadDescription {
                input: crate::registry::excerpt(&self.spec.name),
                reason: format!(
                    "the payoff matrix is {m} x {n} = {} entries, more than the {max} whose \
                     equilibrium is computed by linear programming (the solve time grows with \
                     about the cube of the size); reduce the game, for example by removing \
                     dominated actions",
                    m * n
                ),
            });
        }
        let max = self
            .payoff
            .iter()
            .flatten()
            .fold(f64::NEG_INFINITY, |a, &b| a.max(b));
        let min = self
            .payoff
            .iter()
            .flatten()
            .fold(f64::INFINITY, |a, &b| a.min(b));
        if max - min <= 0.0 {
            // Every outcome pays the same: any pair is an equilibrium.
            return Ok(MatrixNash {
                row: uniform(m),
                col: uniform(n),
                value: min,
            });
        }
        let scaled = |i: usize, j: usize| (self.payoff[i][j] - min) / (max - min);
        let row = self.solve_side(m, n, scaled, OptimizationDirection::Maximize)?;
        let col = self.solve_side(n, m, |j, i| scaled(i, j), OptimizationDirection::Minimize)?;
        let value = self.value(&row, &col);
        Ok(MatrixNash { row, col, value })
    }

    /// One player's LP: `k` own actions, `l` opponent actions, `a(own, opp)` the scaled
    /// payoff to player 1. Maximise (player 1) or minimise (player 2) the guaranteed value.
    fn solve_side(
        &self,
        k: usize,
        l: usize,
        a: impl Fn(usize, usize) -> f64,
        direction: OptimizationDirection,
    ) -> Result<Vec<f64>, GameError> {
        let mut lp = Problem::new(direction);
        let probs: Vec<_> = (0..k).map(|_| lp.add_var(0.0, (0.0, 1.0))).collect();
        let v = lp.add_var(1.0, (0.0, 1.0));
        let (cmp, name) = match direction {
            OptimizationDirection::Maximize => (ComparisonOp::Ge, "player 1"),
            OptimizationDirection::Minimize => (ComparisonOp::Le, "player 2"),
        };
        for opp in 0..l {
            let mut terms: Vec<_> = probs
                .iter()
                .enumerate()
                .map(|(i, &p)| (p, a(i, opp)))
                .collect();
            terms.push((v, -1.0));
            lp.add_constraint(terms.as_slice(), cmp, 0.0);
        }
        let ones: Vec<_> = probs.iter().map(|&p| (p, 1.0)).collect();
        lp.add_constraint(ones.as_slice(), ComparisonOp::Eq, 1.0);
        let fail = |why: String| GameError::BadDescription {
            input: self.spec.name.clone(),
            reason: format!("the LP for {name}'s equilibrium strategy failed: {why}"),
        };
        let solution = lp
            .solve()
            .map_err(|e| fail(e.to_string()))?
            .into_solution()
            .map_err(|e| fail(format!("{e:?}")))?;
        let mut s: Vec<f64> = probs
            .iter()
            .map(|&p| solution.var_value(p).max(0.0))
            .collect();
        let sum: f64 = s.iter().sum();
        if sum.is_nan() || sum <= 0.0 {
            return Err(fail(format!("it returned the probabilities {s:?}")));
        }
        s.iter_mut().for_each(|p| *p /= sum);
        Ok(s)
    }

    /// The equilibrium as a report.
    pub fn nash_report(&self) -> Result<NashReport, GameError> {
        let ne = self.solve()?;
        let mut notes = Vec::new();
        if let Some(listed) = &self.listed_nash
            && (listed.row != ne.row || listed.col != ne.col)
        {
            notes.push(format!(
                "the game also lists the equilibrium row={:?}, col={:?} (value {}); a matrix \
                 game's equilibrium strategies need not be unique, its value is",
                listed.row, listed.col, listed.value
            ));
        }
        Ok(NashReport {
            game: self.spec.name.clone(),
            title: self.title.clone(),
            kind: ToyKind::Matrix,
            method: "linear-programming".into(),
            convention: CONVENTION.into(),
            nash_conv: self.nash_conv(&ne.row, &ne.col),
            strategies: [Strategy::Mixed(ne.row), Strategy::Mixed(ne.col)],
            action_names: Some(self.actions.clone()),
            value: ne.value,
            f: None,
            notes,
        })
    }

    /// The exact exploitability of `(p, q)`, after checking both are probability vectors.
    pub fn exploitability(&self, p: &[f64], q: &[f64]) -> Result<ExploitabilityReport, GameError> {
        self.check_strategy(0, p)?;
        self.check_strategy(1, q)?;
        let v = self.value(p, q);
        let (i, v1) = self.best_response_row(q);
        let (j, v2) = self.best_response_col(p);
        let gain1 = (v1 - v).max(0.0);
        let gain2 = (v - v2).max(0.0);
        let nash_value = self.solve().ok().map(|ne| ne.value);
        Ok(ExploitabilityReport {
            game: self.spec.name.clone(),
            title: self.title.clone(),
            kind: ToyKind::Matrix,
            convention: CONVENTION.into(),
            strategies: [Strategy::Mixed(p.to_vec()), Strategy::Mixed(q.to_vec())],
            value: v,
            f: None,
            best_responses: [
                BestResponse {
                    player: 1,
                    action: ToyAction::Pure {
                        index: i,
                        name: self.actions[0][i].clone(),
                    },
                    value: v1,
                    gain: gain1,
                    f: None,
                },
                BestResponse {
                    player: 2,
                    action: ToyAction::Pure {
                        index: j,
                        name: self.actions[1][j].clone(),
                    },
                    value: v2,
                    gain: gain2,
                    f: None,
                },
            ],
            nash_conv: gain1 + gain2,
            nash_value,
            distance_to_nash: None,
            notes: Vec::new(),
        })
    }
}

fn uniform(n: usize) -> Vec<f64> {
    vec![1.0 / n as f64; n]
}

impl Game for MatrixGame {
    fn spec(&self) -> &GameSpec {
        &self.spec
    }

    fn reset(&mut self, _seed: u64) -> [Vec<f32>; 2] {
        self.phase = Phase::Running;
        [vec![0.0], vec![0.0]]
    }

    fn step(&mut self, actions: &[Action; 2]) -> Result<Step, GameError> {
        self.phase.check()?;
        let mut chosen = [0usize; 2];
        for (player, action) in actions.iter().enumerate() {
            match self.spec.players[player]
                .action_space
                .check(player, action)?
            {
                Action::Discrete(a) => chosen[player] = a as usize,
                Action::Box(_) => unreachable!("a discrete space checks to a discrete action"),
            }
        }
        let r1 = self.payoff[chosen[0]][chosen[1]] as f32;
        self.phase = Phase::Over;
        Ok(Step {
            obs: [vec![0.0], vec![0.0]],
            rewards: [r1, -r1],
            done: true,
            outcome: Some(Outcome::from_return(r1 as f64)),
        })
    }

    fn boxed_clone(&self) -> Box<dyn Game> {
        Box::new(self.clone())
    }

    /// The payoff: player 1's lowest and highest entry (as the f32 reward it is paid in).
    fn value_scale(&self) -> ValueScale {
        let entries = || self.payoff.iter().flatten().map(|&v| f64::from(v as f32));
        ValueScale {
            kind: ValueKind::Payoff,
            low: entries().fold(f64::INFINITY, f64::min),
            high: entries().fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::toy::load_toy;

    fn game(payoff: &[&[f64]]) -> MatrixGame {
        MatrixGame::new("test", payoff.iter().map(|r| r.to_vec()).collect()).unwrap()
    }

    fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    fn play(g: &mut MatrixGame, a: u32, b: u32) -> Step {
        g.reset(0);
        g.step(&[Action::Discrete(a), Action::Discrete(b)]).unwrap()
    }

    #[test]
    fn matching_pennies_payoffs_and_nash() {
        let Ok(crate::toy::Toy::Matrix(mut g)) = load_toy("matching-pennies") else {
            panic!("matching pennies is a matrix game")
        };
        assert_eq!(g.payoff(), &[vec![1.0, -1.0], vec![-1.0, 1.0]]);
        assert_eq!(g.action_names(0), &["H", "T"]);
        for (a, b, r) in [(0, 0, 1.0), (1, 1, 1.0), (0, 1, -1.0), (1, 0, -1.0)] {
            let s = play(&mut g, a, b);
            assert_eq!(s.rewards, [r, -r]);
            assert!(s.done);
            assert_eq!(s.obs, [vec![0.0], vec![0.0]]);
            let expected = if r > 0.0 {
                Outcome::Player1Wins
            } else {
                Outcome::Player2Wins
            };
            assert_eq!(s.outcome, Some(expected));
        }
        let ne = g.solve().unwrap();
        assert!(close(&ne.row, &[0.5, 0.5], 1e-7), "{ne:?}");
        assert!(close(&ne.col, &[0.5, 0.5], 1e-7), "{ne:?}");
        assert!(ne.value.abs() < 1e-9);
        assert!(g.nash_conv(&ne.row, &ne.col) < 1e-6);
        // Away from the NE: player 1 always H is exploited by T: gain 1 + 0 for player 1
        // (any row is a best response to the uniform column player).
        assert!((g.nash_conv(&[1.0, 0.0], &[0.5, 0.5]) - 1.0).abs() < 1e-12);
        assert!(g.nash_conv(&[0.6, 0.4], &[0.5, 0.5]) > 0.19);
    }

    #[test]
    fn rock_paper_scissors_payoffs_and_nash() {
        let Ok(crate::toy::Toy::Matrix(mut g)) = load_toy("rock-paper-scissors") else {
            panic!()
        };
        // rock beats scissors, paper beats rock, scissors beats paper.
        assert_eq!(play(&mut g, 0, 2).rewards, [1.0, -1.0]);
        assert_eq!(play(&mut g, 1, 0).rewards, [1.0, -1.0]);
        assert_eq!(play(&mut g, 2, 1).rewards, [1.0, -1.0]);
        assert_eq!(play(&mut g, 2, 0).rewards, [-1.0, 1.0]);
        let s = play(&mut g, 1, 1);
        assert_eq!(s.rewards, [0.0, -0.0]);
        assert_eq!(s.outcome, Some(Outcome::Draw));
        let ne = g.solve().unwrap();
        let third = 1.0 / 3.0;
        assert!(close(&ne.row, &[third; 3], 1e-7), "{ne:?}");
        assert!(close(&ne.col, &[third; 3], 1e-7), "{ne:?}");
        assert!(ne.value.abs() < 1e-9);
        let r = g.exploitability(&[1.0, 0.0, 0.0], &[third; 3]).unwrap();
        // Always rock loses 1 to paper.
        assert_eq!(
            r.best_responses[1].action,
            ToyAction::Pure {
                index: 1,
                name: "paper".into()
            }
        );
        assert!((r.best_responses[1].gain - 1.0).abs() < 1e-12);
        assert!((r.nash_conv - 1.0).abs() < 1e-12);
    }

    #[test]
    fn lp_agrees_with_a_closed_form_2x2() {
        // [[a, b], [c, d]] = [[3, -1], [-2, 1]] has no saddle point; the mixed NE is
        // p = (d - c) / (a - b - c + d) = 3/7, q = (d - b) / (a - b - c + d) = 2/7,
        // value = (ad - bc) / (a - b - c + d) = (3 - 2) / 7 = 1/7.
        let g = game(&[&[3.0, -1.0], &[-2.0, 1.0]]);
        let ne = g.solve().unwrap();
        assert!(close(&ne.row, &[3.0 / 7.0, 4.0 / 7.0], 1e-7), "{ne:?}");
        assert!(close(&ne.col, &[2.0 / 7.0, 5.0 / 7.0], 1e-7), "{ne:?}");
        assert!((ne.value - 1.0 / 7.0).abs() < 1e-7);
        assert!(g.nash_conv(&ne.row, &ne.col) < 1e-6);
    }

    #[test]
    fn lp_agrees_with_a_hand_solved_2x3() {
        // Rows (player 1): [[4, 1, 3], [0, 3, 2]]. Against p = (p, 1-p) column 0 pays 4p,
        // column 1 pays 3 - 2p, column 2 pays 2 + p. The lower envelope
        // min(4p, 3 - 2p, 2 + p) is maximised where 4p = 3 - 2p: p = 1/2, value 2 (column 2
        // pays 2.5 there, so player 2 leaves it out). Player 2 mixes columns 0 and 1 so that
        // both rows pay the same: 4q + (1 - q) = 3(1 - q), q = 1/3.
        let g = game(&[&[4.0, 1.0, 3.0], &[0.0, 3.0, 2.0]]);
        let ne = g.solve().unwrap();
        assert!(close(&ne.row, &[0.5, 0.5], 1e-7), "{ne:?}");
        assert!(close(&ne.col, &[1.0 / 3.0, 2.0 / 3.0, 0.0], 1e-7), "{ne:?}");
        assert!((ne.value - 2.0).abs() < 1e-7);
        assert!(g.nash_conv(&ne.row, &ne.col) < 1e-6);
    }

    #[test]
    fn lp_finds_a_saddle_point_in_a_3x3() {
        // Entry [1][1] = 5 is the minimum of its row and the maximum of its column: a pure
        // saddle point, value 5.
        let g = game(&[&[1.0, 2.0, 9.0], &[6.0, 5.0, 7.0], &[8.0, 3.0, 0.0]]);
        let ne = g.solve().unwrap();
        assert!(close(&ne.row, &[0.0, 1.0, 0.0], 1e-7), "{ne:?}");
        assert!(close(&ne.col, &[0.0, 1.0, 0.0], 1e-7), "{ne:?}");
        assert!((ne.value - 5.0).abs() < 1e-7);
    }

    #[test]
    fn lp_handles_large_and_degenerate_payoffs() {
        // The 2x2 closed form scaled by 1e6 and shifted: p and q do not change.
        let g = game(&[&[3e6 + 7.0, -1e6 + 7.0], &[-2e6 + 7.0, 1e6 + 7.0]]);
        let ne = g.solve().unwrap();
        assert!(close(&ne.row, &[3.0 / 7.0, 4.0 / 7.0], 1e-7), "{ne:?}");
        // A constant matrix: everything is an equilibrium with value 2.
        let g = game(&[&[2.0, 2.0], &[2.0, 2.0]]);
        let ne = g.solve().unwrap();
        assert_eq!(ne.value, 2.0);
        // A 1x1 game.
        let g = game(&[&[-3.0]]);
        assert_eq!(g.solve().unwrap().value, -3.0);
    }

    #[test]
    fn strategies_are_validated() {
        let g = game(&[&[1.0, -1.0], &[-1.0, 1.0]]);
        let err = |p: &[f64]| g.exploitability(p, &[0.5, 0.5]).unwrap_err().to_string();
        assert!(
            err(&[1.0]).contains("has 1 probabilities"),
            "{}",
            err(&[1.0])
        );
        assert!(err(&[1.2, -0.2]).contains(">= 0"));
        assert!(err(&[0.5, 0.6]).contains("sum to"));
        assert!(err(&[f64::NAN, 1.0]).contains("finite"));
        assert!(g.exploitability(&[0.5, 0.5 + 1e-7], &[0.5, 0.5]).is_ok());
        let e = g.exploitability(&[0.5, 0.5], &[0.5]).unwrap_err();
        assert!(
            matches!(e, GameError::InvalidAction { player: 1, .. }),
            "{e}"
        );
    }

    #[test]
    fn malformed_matrices_are_refused_with_reasons() {
        let err = |m: Vec<Vec<f64>>| MatrixGame::new("m", m).unwrap_err();
        assert!(err(vec![]).contains("empty"));
        assert!(err(vec![vec![]]).contains("empty"));
        assert!(err(vec![vec![1.0, 2.0], vec![3.0]]).contains("ragged"));
        assert!(err(vec![vec![1.0, f64::INFINITY]]).contains("[0][1]"));
        let g = game(&[&[1.0, 2.0]]);
        let e = g
            .clone()
            .with_actions(Some(vec!["a".into(), "b".into()]), None)
            .unwrap_err();
        assert!(
            e.contains("row_actions has 2 names but the matrix has 1 rows"),
            "{e}"
        );
        let e = g
            .with_actions(None, Some(vec!["a".into(), "a".into()]))
            .unwrap_err();
        assert!(e.contains("twice"), "{e}");
        // A listed NE must be one.
        let mp = game(&[&[1.0, -1.0], &[-1.0, 1.0]]);
        let e = mp
            .clone()
            .with_listed_nash(vec![1.0, 0.0], vec![0.5, 0.5], None)
            .unwrap_err();
        assert!(e.contains("not an equilibrium") && e.contains("0.5"), "{e}");
        let e = mp
            .clone()
            .with_listed_nash(vec![0.5, 0.5], vec![0.5, 0.5], Some(1.0))
            .unwrap_err();
        assert!(e.contains("value"), "{e}");
        assert!(
            mp.with_listed_nash(vec![0.5, 0.5], vec![0.5, 0.5], Some(0.0))
                .is_ok()
        );
    }

    #[test]
    fn inline_matrix_loads_and_plays() {
        let toy = load_toy("matrix(payoff=[[4,1,3],[0,3,2]])").unwrap();
        let mut g = toy.clone().into_game();
        assert_eq!(
            g.spec().players[0].action_space,
            ActionSpace::Discrete { n: 2 }
        );
        assert_eq!(
            g.spec().players[1].action_space,
            ActionSpace::Discrete { n: 3 }
        );
        assert_eq!(g.spec().max_steps, 1);
        assert!(g.step(&[Action::Discrete(0), Action::Discrete(0)]).is_err());
        g.reset(1);
        let s = g.step(&[Action::Discrete(1), Action::Discrete(2)]).unwrap();
        assert_eq!(s.rewards, [2.0, -2.0]);
        assert!(matches!(
            g.step(&[Action::Discrete(1), Action::Discrete(2)]),
            Err(GameError::EpisodeOver)
        ));
        let nash = toy.nash().unwrap();
        assert!((nash.value - 2.0).abs() < 1e-7);
        assert!(nash.nash_conv < 1e-6);
        for bad in [
            "matrix(payoff=[[1,2],[3]])",
            "matrix(payoff=[])",
            "matrix(payoff=[[1,\"a\"]])",
            "matrix()",
            "matrix(payoff=[[1]], file=x.json)",
            "matrix(payof=[[1]])",
        ] {
            let e = load_toy(bad).unwrap_err();
            assert!(matches!(e, GameError::BadDescription { .. }), "{bad}: {e}");
        }
    }
}

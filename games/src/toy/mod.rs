//! Toy games with exact equilibria: matrix games and Euclidean games `f(x, y)`.
//!
//! These are the games of the PATROL paper's Experiment I. Each one is a one-shot
//! [`Game`] (one step, `done` at once, constant observation `[0.0]`) and also knows its own
//! exact analysis, so the exploitability of a trained bot is *computed*, not estimated.
//!
//! # Games
//!
//! | registry name | what |
//! |---|---|
//! | `matching-pennies` | payoff to player 1: `r(H,H) = r(T,T) = 1`, `r(H,T) = r(T,H) = -1`; actions `0 = H`, `1 = T` |
//! | `rock-paper-scissors` | actions `0 = rock`, `1 = paper`, `2 = scissors`; win `+1`, loss `-1` |
//! | `matrix(payoff=[[1,-1],[-1,1]])` | any payoff matrix (rows: player 1's actions, columns: player 2's; entries: player 1's payoff) |
//! | `matrix(file=PATH)` | a matrix game from a [toy game file](#the-toy-game-file) |
//! | `euclid-2s` … `euclid-4c` | the six function games of the paper's Table 1 (see [`euclid`]) |
//! | `euclid(f="x^2 - y^2", x=[-2,2], y=[-2,2], nash=[0,0])` | a user-defined function game; `nash` is optional |
//! | `euclid(file=PATH)` | a Euclidean game from a toy game file |
//! | `toy(file=PATH)` | either kind, as the file's `kind` says |
//!
//! In a Euclidean game player 1 plays `x` and receives `-f(x, y)`; player 2 plays `y` and
//! receives `f(x, y)`: player 1 minimises `f`, player 2 maximises it. The expression syntax
//! is described in [`euclid`].
//!
//! # Analysis
//!
//! ```
//! use patrol_games::toy::{load_toy, Strategy};
//!
//! let game = load_toy("matching-pennies").unwrap();
//! let nash = game.nash().unwrap(); // by linear programming
//! assert!((nash.value).abs() < 1e-9);
//!
//! let p = game.parse_strategy(0, "[0.7, 0.3]").unwrap();
//! let q = game.parse_strategy(1, "T").unwrap(); // an action name: a pure strategy
//! let report = game.exploitability(&p, &q).unwrap();
//! assert!(report.nash_conv > 0.0);
//! println!("{}", serde_json::to_string_pretty(&report).unwrap());
//!
//! let euclid = load_toy("euclid-2s").unwrap();
//! let at_ne = euclid.exploitability(&Strategy::Point(1.0), &Strategy::Point(0.0)).unwrap();
//! assert!(at_ne.nash_conv < 1e-6);
//! ```
//!
//! **Conventions.** Every `value` is player 1's payoff (in a Euclidean game that is `-f`).
//! `nash_conv` is the sum of both players' best-response gains,
//! `(max_p' V(p', q) - V(p, q)) + (V(p, q) - min_q' V(p, q'))`; it is `0` exactly at a Nash
//! equilibrium and positive elsewhere. (Some authors call half of it "exploitability"; here
//! the two words mean the same sum.) For a Euclidean game this is
//! `[f(x, y) - min_x' f(x', y)] + [max_y' f(x, y') - f(x, y)]`.
//!
//! A strategy is a probability vector for a matrix game (right length, non-negative, summing
//! to 1 within `1e-6`) and a scalar for a Euclidean game (clipped into the player's interval,
//! exactly as the game clips an action). [`Toy::parse_strategy`] reads either from text.
//!
//! # The toy game file
//!
//! One format, JSON or TOML (by the extension `.json` / `.toml`; otherwise a file starting
//! with `{` is JSON), with a `kind` field:
//!
//! ```json
//! {"kind": "matrix", "name": "chicken",
//!  "description": "optional free text",
//!  "payoff": [[0, -1], [1, -10]],
//!  "row_actions": ["swerve", "straight"],
//!  "col_actions": ["swerve", "straight"],
//!  "nash": {"row": [0.9, 0.1], "col": [0.9, 0.1], "value": -0.1}}
//! ```
//!
//! ```toml
//! kind = "euclidean"
//! name = "shifted saddle"
//! f = "(x - 1)^2 - (y + 0.5)^2"
//! x = [-2, 2]
//! y = [-2, 2]
//! nash = [1, -0.5]
//! ```
//!
//! - `kind`: `"matrix"` or `"euclidean"` (`"euclid"` is accepted). Required for
//!   `toy(file=...)`; `matrix(file=...)` and `euclid(file=...)` imply it.
//! - `name`, `description`: optional, for listings and reports.
//! - matrix: `payoff` (required; rows are player 1's actions, columns player 2's, entries
//!   player 1's payoff, all finite, every row the same length); `row_actions`/`col_actions`
//!   (optional action names, one per row/column, unique); `nash` (optional
//!   `{row, col, value?}`; checked on load: it must be an equilibrium within `1e-6`).
//! - euclidean: `f` (required, an expression in `x` and `y`), `x` and `y` (required,
//!   `[lo, hi]` with `lo < hi`), `nash` (optional `[x, y]`; checked on load to be a local
//!   saddle point in the box).
//!
//! Unknown fields, fields of the other kind, ragged or empty matrices, non-finite numbers
//! and expressions that are not finite on the box are refused with a message that says what
//! to change. So is anything beyond [`Limits`](crate::Limits): a file that is not a regular
//! file or is over 64 MiB, a matrix over 1,000,000 entries or with a payoff above 1e12 in
//! magnitude, a name over 4 KiB; `nash` solves matrices up to 250,000 entries (500 × 500).

pub mod euclid;
pub(crate) mod file;
pub mod matrix;

use serde::{Deserialize, Serialize};

use crate::registry::{Entry, Params, parse_description};
use crate::{Game, GameError, GameSpec};

pub use euclid::EuclidGame;
pub use matrix::{MatrixGame, MatrixNash};

/// The seven games of the paper's Experiment I, by registry name: matching pennies and the
/// six Euclidean games of Table 1.
pub fn paper_toy_games() -> &'static [&'static str] {
    &[
        "matching-pennies",
        "euclid-2s",
        "euclid-2c",
        "euclid-3s",
        "euclid-3c",
        "euclid-4s",
        "euclid-4c",
    ]
}

/// The registry entries of this family of games.
pub fn entries() -> Vec<Entry> {
    fn boxed(toy: Toy) -> Box<dyn Game> {
        toy.into_game()
    }
    let mut all = vec![
        Entry {
            name: "matching-pennies",
            description: "Matching pennies: player 1 wins 1 when the coins match (H,H or T,T), \
                          loses 1 otherwise; NE: both uniform, value 0",
            params: "",
            load: |p| load_params("matching-pennies", p).map(boxed),
        },
        Entry {
            name: "rock-paper-scissors",
            description: "Rock-paper-scissors, win 1, loss -1; NE: both uniform, value 0",
            params: "",
            load: |p| load_params("rock-paper-scissors", p).map(boxed),
        },
        Entry {
            name: "matrix",
            description: "Any matrix game: rows are player 1's actions, entries player 1's payoff",
            params: "payoff=[[..],[..]] | file=PATH",
            load: |p| load_params("matrix", p).map(boxed),
        },
    ];
    // A fn pointer cannot capture the name, so each built-in Euclidean game gets its own.
    macro_rules! euclid_entry {
        ($name:literal) => {
            Entry {
                name: $name,
                description: euclid::builtin($name).map(|b| b.description).unwrap_or(""),
                params: "",
                load: |p| load_params($name, p).map(boxed),
            }
        };
    }
    all.extend([
        euclid_entry!("euclid-2s"),
        euclid_entry!("euclid-2c"),
        euclid_entry!("euclid-3s"),
        euclid_entry!("euclid-3c"),
        euclid_entry!("euclid-4s"),
        euclid_entry!("euclid-4c"),
    ]);
    all.extend([
        Entry {
            name: "euclid",
            description: "A user-defined Euclidean game: player 1 plays x and gets -f(x,y), \
                          player 2 plays y and gets f(x,y)",
            params: "f=\"EXPR\", x=[lo,hi], y=[lo,hi], nash=[x,y] (optional) | file=PATH",
            load: |p| load_params("euclid", p).map(boxed),
        },
        Entry {
            name: "toy",
            description: "A user-defined toy game (matrix or Euclidean) from a JSON or TOML file",
            params: "file=PATH",
            load: |p| load_params("toy", p).map(boxed),
        },
    ]);
    all
}

/// The registry names this module answers to.
fn toy_names() -> Vec<&'static str> {
    entries().into_iter().map(|e| e.name).collect()
}

/// A toy game with its exact analysis.
#[derive(Clone, Debug)]
pub enum Toy {
    Matrix(MatrixGame),
    Euclid(EuclidGame),
}

/// Which kind of toy game.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ToyKind {
    Matrix,
    Euclidean,
}

/// Loads a toy game from the same descriptions as [`crate::load_game`]
/// (`matching-pennies`, `matrix(file=game.toml)`, `euclid(f="x*y", x=[-1,1], y=[-1,1])`, ...).
/// A game of another family is refused, so the caller can say "not a toy game".
pub fn load_toy(description: &str) -> Result<Toy, GameError> {
    let (name, params) = parse_description(description)?;
    let names = toy_names();
    if names.contains(&name.as_str()) {
        return load_params(&name, &params);
    }
    let all = crate::registry::entries();
    if all.iter().any(|e| e.name == name) {
        return Err(GameError::BadDescription {
            input: description.to_string(),
            reason: format!(
                "`{name}` is not a toy game, so it has no exact analysis; toy games: {}",
                names.join(", ")
            ),
        });
    }
    Err(GameError::UnknownGame {
        name,
        known: names.join(", "),
    })
}

/// Loads the toy game `name` with `params` (the parsed description).
fn load_params(name: &str, params: &Params) -> Result<Toy, GameError> {
    let label = params.input.trim();
    let label = if label.is_empty() { name } else { label };
    match name {
        "matching-pennies" | "rock-paper-scissors" => {
            params.only(&[])?;
            Ok(Toy::Matrix(matrix::builtin(name).expect("a built-in name")))
        }
        "matrix" => {
            params.only(&["payoff", "file"])?;
            match (params.get("payoff"), params.get("file")) {
                (Some(_), Some(_)) => {
                    Err(params.error("give either payoff=[[..]] or file=PATH, not both"))
                }
                (None, None) => Err(params.error(
                    "missing parameter: give payoff=[[1,-1],[-1,1]] (rows are player 1's actions, \
                     entries player 1's payoff) or file=PATH",
                )),
                (Some(text), None) => {
                    let payoff: Vec<Vec<f64>> = serde_json::from_str(text).map_err(|e| {
                        params.error(format!(
                            "payoff=`{text}` is not a matrix of numbers like [[1,-1],[-1,1]]: {e}"
                        ))
                    })?;
                    MatrixGame::new(label, payoff)
                        .map(Toy::Matrix)
                        .map_err(|r| params.error(r))
                }
                (None, Some(path)) => file::load(label, path, Some(ToyKind::Matrix)),
            }
        }
        "euclid" => {
            if let Some(path) = params.get("file") {
                params.only(&["file"]).map_err(|_| {
                    params.error("with file=PATH give no other parameter: the file holds them")
                })?;
                return file::load(label, path, Some(ToyKind::Euclidean));
            }
            params.only(&["f", "x", "y", "nash", "file"])?;
            let f = params.get("f").ok_or_else(|| {
                params.error(
                    "missing parameter `f`: give the function as f=\"x^2 - y^2\" (player 1 \
                     minimises it, player 2 maximises it), or file=PATH",
                )
            })?;
            let interval = |key: &str, who: &str| -> Result<[f64; 2], GameError> {
                let text = params.get(key).ok_or_else(|| {
                    params.error(format!(
                        "missing parameter `{key}`: give {who}'s interval as {key}=[lo,hi]"
                    ))
                })?;
                let v: Vec<f64> = serde_json::from_str(text).map_err(|_| {
                    params.error(format!("`{key}={text}` is not an interval like [-2,2]"))
                })?;
                euclid::check_interval(key, &v).map_err(|r| params.error(r))
            };
            let x = interval("x", "player 1")?;
            let y = interval("y", "player 2")?;
            let nash = match params.get("nash") {
                None => None,
                Some(text) => {
                    let v: Vec<f64> = serde_json::from_str(text)
                        .ok()
                        .filter(|v: &Vec<f64>| v.len() == 2)
                        .ok_or_else(|| {
                            params.error(format!("`nash={text}` is not a point like [1,-0.5]"))
                        })?;
                    Some([v[0], v[1]])
                }
            };
            EuclidGame::from_expression(label, None, f, x, y, nash)
                .map(Toy::Euclid)
                .map_err(|r| params.error(r))
        }
        "toy" => {
            params.only(&["file"])?;
            let path = params.require("file")?;
            file::load(label, path, None)
        }
        _ => match euclid::builtin(name) {
            Some(b) => {
                params.only(&[])?;
                Ok(Toy::Euclid(EuclidGame::from_builtin(b)))
            }
            None => Err(GameError::UnknownGame {
                name: name.to_string(),
                known: toy_names().join(", "),
            }),
        },
    }
}

/// A strategy for the analysis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Strategy {
    /// A probability vector over a matrix player's actions.
    Mixed(Vec<f64>),
    /// A Euclidean player's action (`x` or `y`).
    Point(f64),
}

/// A best response's action.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ToyAction {
    /// A matrix player's action, by index and name.
    Pure { index: usize, name: String },
    /// A Euclidean player's `x` or `y`.
    Point(f64),
}

/// One player's best response to the other's strategy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BestResponse {
    /// 1 or 2.
    pub player: u8,
    /// The best pure response.
    pub action: ToyAction,
    /// Player 1's payoff when this player switches to `action` (the other keeps its strategy).
    pub value: f64,
    /// How much this player gains by switching (its own payoff terms); always `>= 0`.
    pub gain: f64,
    /// Euclidean games: `f` at the switched point.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub f: Option<f64>,
}

/// How far a Euclidean strategy pair is from the game's listed equilibrium.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NashDistance {
    /// The listed equilibrium `[x*, y*]`.
    pub nash: [f64; 2],
    /// `|x - x*|`.
    pub dx: f64,
    /// `|y - y*|`.
    pub dy: f64,
    /// `sqrt(dx^2 + dy^2)`.
    pub distance: f64,
    /// Whether the listed equilibrium is only a local saddle point (see the game's notes).
    pub local: bool,
}

/// The exact exploitability of a strategy pair; serialises to self-explanatory JSON.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExploitabilityReport {
    /// The game's registry description.
    pub game: String,
    /// A human name for it.
    pub title: String,
    pub kind: ToyKind,
    /// How to read the numbers.
    pub convention: String,
    /// The strategies analysed (Euclidean ones after clipping into the box).
    pub strategies: [Strategy; 2],
    /// Player 1's expected payoff `V(s1, s2)`.
    pub value: f64,
    /// Euclidean games: `f(x, y)` (= `-value`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub f: Option<f64>,
    /// Player 1's best response to `s2`, then player 2's to `s1`.
    pub best_responses: [BestResponse; 2],
    /// The sum of both best-response gains; 0 exactly at a Nash equilibrium.
    pub nash_conv: f64,
    /// Player 1's value at the game's equilibrium, when known (matrix: by LP).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nash_value: Option<f64>,
    /// Euclidean games with a listed equilibrium: the distance to it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance_to_nash: Option<NashDistance>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
}

/// A Nash equilibrium of a toy game; serialises to self-explanatory JSON.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NashReport {
    pub game: String,
    pub title: String,
    pub kind: ToyKind,
    /// `linear-programming` (matrix games) or `listed` (Euclidean games).
    pub method: String,
    pub convention: String,
    /// Both players' equilibrium strategies.
    pub strategies: [Strategy; 2],
    /// Matrix games: the action names the probabilities refer to.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_names: Option<[Vec<String>; 2]>,
    /// Player 1's payoff at the equilibrium (the game value).
    pub value: f64,
    /// Euclidean games: `f` at the equilibrium.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub f: Option<f64>,
    /// The equilibrium's exact (global) NashConv, as a check: ~0, except for a local saddle.
    pub nash_conv: f64,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
}

pub(crate) const CONVENTION: &str = "values are player 1's payoff (Euclidean games: -f); \
     gain is the best-responding player's improvement in its own payoff; nash_conv is the sum \
     of both gains, 0 exactly at a Nash equilibrium";

impl Toy {
    /// The game's spec.
    pub fn spec(&self) -> &GameSpec {
        match self {
            Toy::Matrix(g) => g.spec(),
            Toy::Euclid(g) => g.spec(),
        }
    }

    pub fn kind(&self) -> ToyKind {
        match self {
            Toy::Matrix(_) => ToyKind::Matrix,
            Toy::Euclid(_) => ToyKind::Euclidean,
        }
    }

    /// A human name: the built-in's or the file's name, else the description.
    pub fn title(&self) -> &str {
        match self {
            Toy::Matrix(g) => g.title(),
            Toy::Euclid(g) => g.title(),
        }
    }

    /// The game, to play through the [`Game`] API.
    pub fn into_game(self) -> Box<dyn Game> {
        match self {
            Toy::Matrix(g) => Box::new(g),
            Toy::Euclid(g) => Box::new(g),
        }
    }

    pub fn as_matrix(&self) -> Option<&MatrixGame> {
        match self {
            Toy::Matrix(g) => Some(g),
            Toy::Euclid(_) => None,
        }
    }

    pub fn as_euclid(&self) -> Option<&EuclidGame> {
        match self {
            Toy::Euclid(g) => Some(g),
            Toy::Matrix(_) => None,
        }
    }

    /// Reads player `player`'s (0 or 1) strategy from text.
    ///
    /// Matrix games: a probability vector, `[0.5, 0.5]` or `0.5,0.5`, or one action by name
    /// (`H`) or index (`1`), played with probability 1. Euclidean games: a number (`-0.25`),
    /// optionally in brackets (`[-0.25]`).
    pub fn parse_strategy(&self, player: usize, text: &str) -> Result<Strategy, GameError> {
        let bad = |reason: String| GameError::InvalidAction { player, reason };
        if player > 1 {
            return Err(bad(format!("there is no player {}", player + 1)));
        }
        let trimmed = text.trim();
        let inner = trimmed
            .strip_prefix('[')
            .and_then(|t| t.strip_suffix(']'))
            .unwrap_or(trimmed);
        let numbers: Option<Vec<f64>> = inner
            .split(',')
            .map(|t| t.trim().parse::<f64>().ok())
            .collect();
        match self {
            Toy::Euclid(_) => match numbers.as_deref() {
                Some([v]) => Ok(Strategy::Point(*v)),
                _ => Err(bad(format!(
                    "strategy `{text}` is not a number; a Euclidean player's strategy is its {}, \
                     e.g. 0.5",
                    if player == 0 { "x" } else { "y" }
                ))),
            },
            Toy::Matrix(g) => {
                let names = g.action_names(player);
                if let Some(v) = &numbers
                    && (v.len() == names.len() || trimmed.starts_with('[') || v.len() > 1)
                {
                    return Ok(Strategy::Mixed(v.clone()));
                }
                let pure = names
                    .iter()
                    .position(|n| n == trimmed)
                    .or_else(|| trimmed.parse::<usize>().ok().filter(|i| *i < names.len()));
                match pure {
                    Some(i) => {
                        let mut v = vec![0.0; names.len()];
                        v[i] = 1.0;
                        Ok(Strategy::Mixed(v))
                    }
                    None => {
                        // A game may have up to a million actions: show the first few.
                        const SHOWN: usize = 8;
                        let more = if names.len() > SHOWN { ", ..." } else { "" };
                        let shown = names.len().min(SHOWN);
                        Err(bad(format!(
                            "strategy `{}` is neither a probability vector of {} entries \
                             (e.g. [{}{more}]) nor an action (one of {}{more}, or an index 0..{})",
                            crate::registry::excerpt(text),
                            names.len(),
                            vec![format!("{:.3}", 1.0 / names.len() as f64); shown].join(","),
                            names[..shown].join(", "),
                            names.len()
                        )))
                    }
                }
            }
        }
    }

    /// The Nash equilibrium: by linear programming for a matrix game, the listed one for a
    /// Euclidean game (an error when the game lists none).
    pub fn nash(&self) -> Result<NashReport, GameError> {
        match self {
            Toy::Matrix(g) => g.nash_report(),
            Toy::Euclid(g) => g.nash_report(),
        }
    }

    /// The exact exploitability of the pair `(s1, s2)`.
    pub fn exploitability(
        &self,
        s1: &Strategy,
        s2: &Strategy,
    ) -> Result<ExploitabilityReport, GameError> {
        let mixed = |player: usize, s: &Strategy| -> Result<Vec<f64>, GameError> {
            match s {
                Strategy::Mixed(v) => Ok(v.clone()),
                Strategy::Point(_) => Err(GameError::InvalidAction {
                    player,
                    reason: "a matrix game's strategy is a probability vector, not a number".into(),
                }),
            }
        };
        let point = |player: usize, s: &Strategy| -> Result<f64, GameError> {
            match s {
                Strategy::Point(v) => Ok(*v),
                Strategy::Mixed(_) => Err(GameError::InvalidAction {
                    player,
                    reason: "a Euclidean game's strategy is a number (the action), not a vector"
                        .into(),
                }),
            }
        };
        match self {
            Toy::Matrix(g) => g.exploitability(&mixed(0, s1)?, &mixed(1, s2)?),
            Toy::Euclid(g) => g.exploitability(point(0, s1)?, point(1, s2)?),
        }
    }
}

/// Where a one-shot game is in its episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Phase {
    NotReset,
    Running,
    Over,
}

impl Phase {
    /// Refuses a step unless an episode is running.
    pub(crate) fn check(self) -> Result<(), GameError> {
        match self {
            Phase::NotReset => Err(GameError::NotReset),
            Phase::Over => Err(GameError::EpisodeOver),
            Phase::Running => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn load_toy_refuses_other_games_and_unknown_names() {
        assert!(matches!(
            load_toy("no-such-toy"),
            Err(GameError::UnknownGame { .. })
        ));
        for e in crate::registry::entries() {
            if !toy_names().contains(&e.name) {
                let err = load_toy(e.name).unwrap_err().to_string();
                assert!(err.contains("not a toy game"), "{err}");
            }
        }
        for name in toy_names() {
            // Every name loads through the registry too (or needs a parameter).
            let direct = load_toy(name);
            let via_registry = crate::load_game(name);
            assert_eq!(direct.is_ok(), via_registry.is_ok(), "{name}");
        }
    }

    #[test]
    fn paper_games_are_registered() {
        for name in paper_toy_games() {
            let toy = load_toy(name).unwrap();
            assert_eq!(toy.spec().name, *name);
            toy.nash().unwrap();
        }
    }

    #[test]
    fn parses_strategies() {
        let mp = load_toy("matching-pennies").unwrap();
        assert_eq!(
            mp.parse_strategy(0, "[0.25, 0.75]").unwrap(),
            Strategy::Mixed(vec![0.25, 0.75])
        );
        assert_eq!(
            mp.parse_strategy(0, "0.25,0.75").unwrap(),
            Strategy::Mixed(vec![0.25, 0.75])
        );
        assert_eq!(
            mp.parse_strategy(1, "T").unwrap(),
            Strategy::Mixed(vec![0.0, 1.0])
        );
        assert_eq!(
            mp.parse_strategy(1, "0").unwrap(),
            Strategy::Mixed(vec![1.0, 0.0])
        );
        assert!(mp.parse_strategy(1, "Q").is_err());
        assert!(mp.parse_strategy(2, "H").is_err());
        let e = load_toy("euclid-2s").unwrap();
        assert_eq!(
            e.parse_strategy(0, " -0.5 ").unwrap(),
            Strategy::Point(-0.5)
        );
        assert_eq!(e.parse_strategy(1, "[2]").unwrap(), Strategy::Point(2.0));
        assert!(e.parse_strategy(1, "[1,2]").is_err());
        // Wrong kind of strategy for the game.
        assert!(
            e.exploitability(&Strategy::Mixed(vec![1.0]), &Strategy::Point(0.0))
                .is_err()
        );
        assert!(
            mp.exploitability(&Strategy::Point(0.0), &Strategy::Mixed(vec![0.5, 0.5]))
                .is_err()
        );
    }

    #[test]
    fn reports_serialise_to_json() {
        let mp = load_toy("matching-pennies").unwrap();
        let r = mp
            .exploitability(
                &Strategy::Mixed(vec![1.0, 0.0]),
                &Strategy::Mixed(vec![0.5, 0.5]),
            )
            .unwrap();
        let json = serde_json::to_value(&r).unwrap();
        assert_eq!(json["kind"], "matrix");
        assert_eq!(json["strategies"][0], serde_json::json!([1.0, 0.0]));
        assert_eq!(json["best_responses"][1]["action"]["name"], "T");
        assert!((json["nash_conv"].as_f64().unwrap() - 1.0).abs() < 1e-12);
        let back: ExploitabilityReport = serde_json::from_value(json).unwrap();
        assert_eq!(back, r);

        let e = load_toy("euclid-4c").unwrap();
        let n = serde_json::to_value(e.nash().unwrap()).unwrap();
        assert_eq!(n["kind"], "euclidean");
        assert_eq!(n["strategies"], serde_json::json!([6.0, 0.0]));
        assert!(n["notes"][0].as_str().unwrap().contains("local"));
    }
}

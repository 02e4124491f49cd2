//! Two-player zero-sum Markov games with simultaneous moves.
//!
//! The shape follows PettingZoo's parallel API and OpenSpiel's simultaneous games:
//!
//! - a [`GameSpec`] gives, per player, the observation size and the [`ActionSpace`], plus the
//!   episode limit;
//! - [`Game::reset`] starts an episode from a seed and returns both observations;
//! - [`Game::step`] takes the joint action and returns both observations, the rewards
//!   (`r2 = -r1`), whether the episode is over and, when it is, the [`Outcome`].
//!
//! A game is deterministic given its seed and the actions. Continuous actions are clipped into
//! their box before they are applied; a discrete action out of range, a vector of the wrong
//! dimension or a NaN is refused with a [`GameError`], never a panic.
//!
//! Games know nothing of WASM or learning; the host connects them to policies.

pub mod limits;
pub mod physics;
pub mod registry;
pub mod replay;
pub mod starcraft;
pub mod toy;

#[cfg(test)]
mod limits_tests;
#[cfg(test)]
mod proptests;
#[cfg(test)]
mod tests;

pub use limits::Limits;
pub use registry::{Entry, GameInfo, Params, load_game, registered_games};

use serde::{Deserialize, Serialize};

pub use patrol_spaces::{Action, ActionSpace};

/// A game's check of a player's action against its space ([`ActionSpace::checked`], the one
/// definition), as the [`GameError`] a game reports.
pub trait CheckAction {
    /// The action ready to apply (a box action clipped into the box), or why `player`'s
    /// action is not one of this space's.
    fn check(&self, player: usize, action: &Action) -> Result<Action, GameError>;
    /// [`Self::check`] for a box space, the clipped values appended to `out`.
    fn check_into(
        &self,
        player: usize,
        action: &Action,
        out: &mut Vec<f32>,
    ) -> Result<(), GameError>;
}

impl CheckAction for ActionSpace {
    fn check(&self, player: usize, action: &Action) -> Result<Action, GameError> {
        self.checked(action)
            .map_err(|reason| GameError::InvalidAction { player, reason })
    }
    fn check_into(
        &self,
        player: usize,
        action: &Action,
        out: &mut Vec<f32>,
    ) -> Result<(), GameError> {
        self.append_checked_box(action, out)
            .map_err(|reason| GameError::InvalidAction { player, reason })
    }
}

/// A box action space with the same bounds in every dimension, checked against
/// [`Limits::max_box_dimension`]: what a game builds from a description's dimension.
pub fn try_uniform_box(dim: usize, low: f32, high: f32) -> Result<ActionSpace, String> {
    ActionSpace::try_uniform_box(dim, low, high, Limits::DEFAULT.max_box_dimension)
}

/// What one player sees and does.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlayerSpec {
    /// Length of this player's observation vector.
    pub obs_size: usize,
    pub action_space: ActionSpace,
}

/// The static description of a game.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GameSpec {
    /// The registry name with its parameters, e.g. `matching-pennies` or `sumo-ants(arena=3)`.
    pub name: String,
    /// Player 1 (index 0) and player 2 (index 1).
    pub players: [PlayerSpec; 2],
    /// The episode ends after at most this many steps.
    pub max_steps: u32,
}

/// How a finished episode ended, from player 1's side.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Outcome {
    Player1Wins,
    Player2Wins,
    Draw,
}

impl Outcome {
    /// The outcome for `player` (0 or 1): +1 win, 0 draw, -1 loss.
    pub fn score(self, player: usize) -> i32 {
        let s = match self {
            Outcome::Player1Wins => 1,
            Outcome::Player2Wins => -1,
            Outcome::Draw => 0,
        };
        if player == 0 { s } else { -s }
    }

    /// The outcome implied by the sign of player 1's return (for one-shot games).
    pub fn from_return(r1: f64) -> Self {
        if r1 > 0.0 {
            Outcome::Player1Wins
        } else if r1 < 0.0 {
            Outcome::Player2Wins
        } else {
            Outcome::Draw
        }
    }
}

/// What a step returns.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Step {
    /// Both players' observations after the step.
    pub obs: [Vec<f32>; 2],
    /// Both rewards; always `rewards[1] == -rewards[0]`.
    pub rewards: [f32; 2],
    /// Whether the episode is over.
    pub done: bool,
    /// Set exactly when `done` is.
    pub outcome: Option<Outcome>,
}

/// Errors a game reports instead of panicking.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GameError {
    #[error("invalid action for player {}: {reason}", player + 1)]
    InvalidAction { player: usize, reason: String },
    #[error("step called after the episode ended; call reset first")]
    EpisodeOver,
    #[error("step called before reset")]
    NotReset,
    #[error("unknown game `{name}`; known games: {known}")]
    UnknownGame { name: String, known: String },
    #[error("bad game description `{input}`: {reason}")]
    BadDescription { input: String, reason: String },
    #[error("bad game file `{path}`: {reason}")]
    BadFile { path: String, reason: String },
}

/// A two-player zero-sum simultaneous-move game.
///
/// Implementations are deterministic: the same seed and the same actions give the same
/// observations, rewards and outcome, bit for bit.
pub trait Game: Send {
    /// The static description.
    fn spec(&self) -> &GameSpec;

    /// Starts an episode and returns both observations.
    fn reset(&mut self, seed: u64) -> [Vec<f32>; 2];

    /// Applies the joint action. Box actions are clipped to their box; anything else that
    /// does not fit the action space is an error and leaves the state unchanged.
    fn step(&mut self, actions: &[Action; 2]) -> Result<Step, GameError>;

    /// [`Self::step`] written into `out`, whose observation vectors are reused: the episode
    /// loop's way, so that a game that overrides it (the physics games and the macro RTS do)
    /// steps without allocating its observations. It gives exactly what `step` gives; on an
    /// error `out` is left as it was.
    fn step_into(&mut self, actions: &[Action; 2], out: &mut Step) -> Result<(), GameError> {
        *out = self.step(actions)?;
        Ok(())
    }

    /// A copy in the same state, for parallel workers.
    fn boxed_clone(&self) -> Box<dyn Game>;

    /// A snapshot of what a viewer needs to draw the current state (bodies, ball, economy),
    /// for replays. Games with nothing to draw return `None`.
    fn render_state(&self) -> Option<serde_json::Value> {
        None
    }

    /// What one episode's value is measured in, and the range it lies in: the basis of
    /// Hoeffding's ε in certificates and of attack values. By default the outcome score
    /// (win 1, draw 0, loss −1); the toy games override it with their payoff range.
    fn value_scale(&self) -> ValueScale {
        ValueScale::OUTCOME
    }

    /// The indices of `player`'s (0 or 1) observation that describe the opponent (its
    /// position, velocity...), as the game's docs list them: what the action-deviation
    /// attack's saliency looks at. `None` when the game does not say (the attack then uses
    /// every index).
    fn opponent_features(&self, _player: usize) -> Option<Vec<usize>> {
        None
    }

    /// Sets the weight of the game's dense shaping reward (the physics games' `shaping`
    /// parameter), for trainers that anneal it to the sparse reward; from the next step on.
    /// Games without dense shaping refuse.
    fn set_shaping(&mut self, _weight: f32) -> Result<(), String> {
        Err(format!(
            "`{}` has no dense shaping reward",
            self.spec().name
        ))
    }

    /// Whether trainers use this game's shaping when not told (`patrol train` without
    /// `--config`, `patrol attack` without `--shaping`, `patrol certify`'s audit), annealed
    /// to the sparse reward. A game may offer a shaping that is only worth it sometimes: the
    /// macro RTS's helps a PPO attacker against the economy script and hurts it against the
    /// rush, and PATROL's two sides trained on it settle into drawn games (the README's "The
    /// macro RTS"), so it is there on request. Off unless a game says so.
    fn shaped_by_default(&self) -> bool {
        false
    }
}

/// How an episode's value is scored, for certificates and attacks ([`Game::value_scale`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ValueScale {
    pub kind: ValueKind,
    /// Player 1's lowest and highest value of one episode.
    pub low: f64,
    pub high: f64,
}

/// What a value is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ValueKind {
    /// The episode's return (toy games: the payoff).
    Payoff,
    /// The outcome score: win 1, draw 0, loss −1.
    Outcome,
}

impl ValueScale {
    /// The outcome score's scale, `[−1, 1]`.
    pub const OUTCOME: ValueScale = ValueScale {
        kind: ValueKind::Outcome,
        low: -1.0,
        high: 1.0,
    };

    /// The range of `player`'s (0 or 1) value: player 2's is player 1's negated.
    pub fn range_for(&self, player: usize) -> [f64; 2] {
        if player == 0 {
            [self.low, self.high]
        } else {
            [-self.high, -self.low]
        }
    }

    /// `player`'s value of a finished episode: its return or its outcome score.
    pub fn value_of(&self, player: usize, returns: [f64; 2], outcome: Outcome) -> f64 {
        match self.kind {
            ValueKind::Payoff => returns[player],
            ValueKind::Outcome => f64::from(outcome.score(player)),
        }
    }

    /// `kind` as text: `payoff` or `outcome`.
    pub fn kind_name(&self) -> &'static str {
        match self.kind {
            ValueKind::Payoff => "payoff",
            ValueKind::Outcome => "outcome",
        }
    }
}

//! `patrol_adaptive`: the adaptive adversary "adaptive" (world `adversary`), `builtin:adaptive`.
//!
//! It learns inside its sandbox from `observe(reward, opponent-action, done)` and keeps what it
//! learned for the life of the instance: `reset(seed)` only reseeds its SplitMix64 generator
//! and starts a new episode; `fit` starts learning afresh. It adapts to whatever side `fit`
//! offers (default: obs 1, discrete(2)) and ignores its observations.
//!
//! - **Discrete (`n <= 4096`)**: fictitious play over a learned payoff table
//!   (`learner::FictitiousPlay`). It samples its own action, returned as an exact action (it
//!   must know what it played, since `observe` does not say), and keeps the mean reward of
//!   each (own action, opponent bucket) pair: the opponent's discrete action `b < 64`, else
//!   bucket 0 (hidden, box or larger actions). With probability `min(1, 2 / sqrt(t + 1))` (`t`
//!   the steps since `fit`) it explores uniformly, else it plays the best response to the
//!   opponent's empirical frequencies (lowest index on ties); a pair never tried counts as
//!   better than any reward seen, so each action is tried.
//! - **Box**: a (1+1) evolution strategy over one constant point of the box
//!   (`learner::Evolution`), played every step of an episode. The incumbent (first the
//!   box's centre) and a candidate `μ + σ·N(0, I)` clipped into the box play alternate
//!   episodes, in blocks of 8 each; a round ends when their mean returns differ by more than
//!   2 standard errors, or after 128 blocks, and the candidate replaces the incumbent if its
//!   mean return is higher. `σ` (first a quarter of each dimension's width) follows a
//!   1/5th-success rule (`× 1.5` on success, `× 0.9` else, within `[1e-4, 0.5]` widths).
//!
//! Limitations:
//! - The discrete learner credits each step's reward to that step's own action and opponent
//!   bucket only, with no credit assignment over time: in a multi-step game it learns the
//!   immediate payoff of an action, not its effect on later rewards. It is built for
//!   repeated one-step games (matrix games) and is a weak learner beyond them.
//! - It does not condition on the observation: it learns one best response to the opponent
//!   on average (one action, but for exploration, in the discrete case; one constant point in
//!   a box), and plays it as a pure strategy: an opponent that adapts in turn can exploit it.
//! - Learned state lives in one instance: a host that plays episodes on several instances
//!   (threads) has several independent learners.
//! - Non-finite rewards are ignored; a box episode left unfinished (a `reset` before `done`)
//!   is not counted.

mod learner;

use std::cell::RefCell;

use exports::patrol::policy::agent::{Action, ActionSpace, Distribution, Guest, Spec};
use learner::{BUCKETS, Evolution, FictitiousPlay, MAX_ACTIONS};

wit_bindgen::generate!({ path: "../../wit", world: "adversary" });

enum Learner {
    Discrete(FictitiousPlay),
    Box(Evolution),
}

impl Learner {
    fn new(space: &ActionSpace) -> Self {
        match space {
            ActionSpace::Discrete(n) => Learner::Discrete(FictitiousPlay::new(*n)),
            ActionSpace::Box(b) => Learner::Box(Evolution::new(&b.low, &b.high)),
        }
    }
}

struct State {
    obs_size: u32,
    space: ActionSpace,
    rng: u64,
    learner: Learner,
}

thread_local! {
    static STATE: RefCell<State> = RefCell::new(State {
        obs_size: 1,
        space: ActionSpace::Discrete(2),
        rng: 0,
        learner: Learner::Discrete(FictitiousPlay::new(2)),
    });
}

/// The opponent bucket of an observed action: its index if discrete and below [`BUCKETS`],
/// else 0.
fn bucket(action: &Option<Action>) -> usize {
    match action {
        Some(Action::Discrete(b)) if (*b as usize) < BUCKETS => *b as usize,
        _ => 0,
    }
}

struct Adaptive;

impl Guest for Adaptive {
    fn describe() -> Spec {
        STATE.with_borrow(|s| Spec {
            name: "adaptive".into(),
            obs_size: s.obs_size,
            action_space: s.space.clone(),
        })
    }

    fn fit(obs_size: u32, space: ActionSpace) -> Result<(), String> {
        match &space {
            ActionSpace::Discrete(0) => {
                return Err("adaptive: discrete(0) has no action to play".into());
            }
            ActionSpace::Discrete(n) if *n > MAX_ACTIONS => {
                return Err(format!(
                    "adaptive: discrete({n}) has too many actions: its payoff table holds at \
                     most {MAX_ACTIONS} actions (times {BUCKETS} opponent buckets)"
                ));
            }
            ActionSpace::Discrete(_) => {}
            ActionSpace::Box(b) => {
                if b.low.len() != b.high.len() {
                    return Err(format!(
                        "adaptive: the box's bounds differ in length: {} low, {} high",
                        b.low.len(),
                        b.high.len()
                    ));
                }
                let bad = |i: &usize| {
                    let (lo, hi) = (b.low[*i], b.high[*i]);
                    !(lo.is_finite() && hi.is_finite() && lo <= hi)
                };
                if let Some(i) = (0..b.low.len()).find(bad) {
                    return Err(format!(
                        "adaptive: the box's bounds of dimension {i} are not a finite interval: \
                         [{}, {}]",
                        b.low[i], b.high[i]
                    ));
                }
            }
        }
        STATE.with_borrow_mut(|s| {
            s.learner = Learner::new(&space);
            s.obs_size = obs_size;
            s.space = space;
            s.rng = 0;
        });
        Ok(())
    }

    fn reset(seed: u64) {
        STATE.with_borrow_mut(|s| {
            s.rng = seed;
            match &mut s.learner {
                Learner::Discrete(fp) => fp.new_episode(),
                Learner::Box(es) => es.new_episode(),
            }
        });
    }

    fn act(_observation: Vec<f32>) -> Distribution {
        STATE.with_borrow_mut(|s| {
            let rng = &mut s.rng;
            Distribution::Exact(match &mut s.learner {
                Learner::Discrete(fp) => Action::Discrete(fp.act(rng)),
                Learner::Box(es) => Action::Box(es.act(rng).to_vec()),
            })
        })
    }

    fn observe(reward: f32, opponent_action: Option<Action>, done: bool) {
        STATE.with_borrow_mut(|s| match &mut s.learner {
            Learner::Discrete(fp) => fp.observe(reward, bucket(&opponent_action)),
            Learner::Box(es) => es.observe(reward, done),
        });
    }
}

export!(Adaptive);

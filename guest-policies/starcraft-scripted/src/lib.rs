//! The scripted strategies of patrol's `starcraft` game (rush, economy, tech): plain functions
//! of the observation vector, deterministic, `no_std` and without dependencies, so the game
//! (native, `patrol_games::starcraft`) and the scripted guests (wasm, `patrol_starcraft_*`)
//! run the very same code.
//!
//! [`data`] and [`obs`] hold the action indices and the observation layout the strategies
//! read; the game re-exports them, so they are defined once, here.

#![no_std]

pub mod data;
pub mod obs;

pub use data::N_ACTIONS;
pub use obs::OBS_SIZE;

use data::*;
use obs::*;

/// A scripted playing style.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Strategy {
    /// Early spawning pool, zergling flood, attack at once and keep attacking.
    Rush,
    /// Hatchery first, three bases, many workers, then a maxed roach/hydralisk army.
    Economy,
    /// One base, early static defence and banelings, then lair, spire and mutalisks.
    Tech,
}

impl Strategy {
    pub const ALL: [Strategy; 3] = [Strategy::Rush, Strategy::Economy, Strategy::Tech];

    pub fn name(self) -> &'static str {
        match self {
            Strategy::Rush => "rush",
            Strategy::Economy => "economy",
            Strategy::Tech => "tech",
        }
    }

    /// Parses `rush`, `economy` or `tech`.
    pub fn from_name(name: &str) -> Option<Strategy> {
        Strategy::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// `f32::round` (half away from zero), which `core` lacks.
fn round(x: f32) -> f32 {
    let a = if x < 0.0 { -x } else { x };
    // 2^23: from there on every f32 is an integer (and NaN and infinities stay as they are).
    if a.is_nan() || a >= 8_388_608.0 {
        return x;
    }
    let t = a as u32 as f32;
    let r = if a - t >= 0.5 { t + 1.0 } else { t };
    if x < 0.0 { -r } else { r }
}

/// Reads the observation.
struct View<'a>(&'a [f32]);

impl View<'_> {
    fn count(&self, i: usize) -> f32 {
        round(self.0[i] * COUNT_SCALE)
    }
    fn time(&self) -> f32 {
        self.0[O_TIME] * TIME_SCALE
    }
    fn minerals(&self) -> f32 {
        self.0[O_MINERALS] * RES_SCALE
    }
    fn supply(&self) -> f32 {
        self.0[O_SUPPLY] * COUNT_SCALE
    }
    fn cap(&self) -> f32 {
        self.0[O_SUPPLY_CAP] * COUNT_SCALE
    }
    fn workers(&self) -> f32 {
        self.count(O_WORKERS) + self.count(O_TRAINING + NU)
    }
    fn done(&self, s: usize) -> f32 {
        self.0[O_STRUCTS + s]
    }
    fn total(&self, s: usize) -> f32 {
        self.0[O_STRUCTS + s] + self.0[O_BUILDING + s]
    }
    fn home(&self, u: usize) -> f32 {
        self.count(O_HOME + u)
    }
    /// Units of type `u` alive or in production.
    fn units(&self, u: usize) -> f32 {
        self.count(O_HOME + u) + self.count(O_FIELD + u) + self.count(O_TRAINING + u)
    }
    fn field_empty(&self) -> bool {
        (0..NU).all(|u| self.0[O_FIELD + u] == 0.0)
    }
    fn home_mobile_supply(&self) -> f32 {
        (0..QUEEN).map(|u| self.home(u) * UNIT_SUPPLY[u]).sum()
    }
    fn army_supply(&self) -> f32 {
        (0..QUEEN)
            .map(|u| (self.home(u) + self.count(O_FIELD + u)) * UNIT_SUPPLY[u])
            .sum()
    }
    fn research(&self, r: usize) -> f32 {
        self.0[O_RESEARCH + r]
    }
    fn legal(&self, a: u32) -> bool {
        self.0.get(O_MASK + a as usize).is_some_and(|&m| m > 0.5)
    }
    fn under_attack(&self) -> bool {
        self.0[O_UNDER_ATTACK] > 0.5
    }
    fn enemy_air(&self) -> bool {
        self.0[O_E_STRUCTS + SPIRE] > 0.0
            || self.0[O_E_HOME + MUTALISK] > 0.0
            || self.0[O_E_FIELD + MUTALISK] > 0.0
    }
    fn enemy_near(&self) -> bool {
        self.0[O_E_FIELD_VISIBLE] > 0.5 && self.0[O_E_FIELD_POS] > 0.6
    }
    /// Supply headroom counting depots under construction.
    fn headroom(&self) -> f32 {
        self.cap() + self.0[O_BUILDING + SUPPLY_DEPOT] * SUPPLY_DEPOT_GIVES - self.supply()
    }
    fn need_depot(&self, margin: f32) -> bool {
        self.cap() + self.0[O_BUILDING + SUPPLY_DEPOT] * SUPPLY_DEPOT_GIVES < SUPPLY_MAX
            && self.headroom() <= margin
    }
}

fn build(s: usize) -> u32 {
    A_BUILD + s as u32
}
fn train(u: usize) -> u32 {
    A_TRAIN + u as u32
}
fn research(r: usize) -> u32 {
    A_RESEARCH + r as u32
}

/// The first legal action of a priority list, as a tiny builder.
struct Plan<'a> {
    v: &'a View<'a>,
    pick: Option<u32>,
}

impl Plan<'_> {
    /// Takes `a` if nothing was picked yet, `cond` holds and `a` is legal.
    fn try_(&mut self, cond: bool, a: u32) -> &mut Self {
        if self.pick.is_none() && cond && self.v.legal(a) {
            self.pick = Some(a);
        }
        self
    }
    /// Stops here (saving resources) when `cond` holds and nothing was picked: no-op.
    fn wait(&mut self, cond: bool) -> &mut Self {
        if self.pick.is_none() && cond {
            self.pick = Some(A_NOOP);
        }
        self
    }
    fn get(&self) -> u32 {
        self.pick.unwrap_or(A_NOOP)
    }
}

/// The action of `strategy` given player's observation `obs` (of length [`OBS_SIZE`]).
/// Deterministic; uses only the observation. Returns a legal action (or no-op).
pub fn scripted_action(strategy: Strategy, obs: &[f32]) -> u32 {
    if obs.len() < OBS_SIZE {
        return A_NOOP;
    }
    let v = View(obs);
    let mut p = Plan { v: &v, pick: None };
    match strategy {
        Strategy::Rush => rush(&v, &mut p),
        Strategy::Economy => economy(&v, &mut p),
        Strategy::Tech => tech(&v, &mut p),
    }
    p.get()
}

fn rush(v: &View, p: &mut Plan) {
    let pool = v.done(SPAWNING_POOL) > 0.0;
    let lings = v.home(ZERGLING);
    p.try_(v.total(SPAWNING_POOL) == 0.0, build(SPAWNING_POOL))
        .wait(v.total(SPAWNING_POOL) == 0.0)
        .try_(v.need_depot(2.0 + v.supply() / 16.0), build(SUPPLY_DEPOT))
        .try_(!pool && v.workers() < 13.0, A_WORKER)
        .wait(!pool)
        .try_(lings >= 6.0 || (!v.field_empty() && lings >= 2.0), A_ATTACK)
        .try_(v.units(QUEEN) < 1.0, train(QUEEN))
        .try_(
            v.total(EXTRACTOR) == 0.0 && v.workers() >= 12.0,
            build(EXTRACTOR),
        )
        .try_(true, research(ZERGLING_SPEED))
        .try_(true, train(ZERGLING))
        .try_(v.workers() < 16.0, A_WORKER);
}

fn economy(v: &View, p: &mut Plan) {
    let t = v.time();
    let w = v.workers();
    let bases = v.total(HATCHERY);
    let pool = v.done(SPAWNING_POOL) > 0.0;
    let air = v.enemy_air();
    let army = v.army_supply();
    let threatened = v.under_attack() || v.enemy_near();
    let target_workers = (bases * 19.0).min(62.0);
    // Emergency defence.
    p.try_(threatened && army < 12.0, train(ZERGLING))
        .try_(threatened && army < 20.0, train(ROACH))
        .try_(v.need_depot(2.0 + v.supply() / 10.0), build(SUPPLY_DEPOT))
        // Attack with a big army; keep reinforcing.
        .try_(
            v.home_mobile_supply() >= 100.0
                || (v.supply() >= 180.0 && v.home_mobile_supply() >= 20.0)
                || (!v.field_empty() && v.home_mobile_supply() >= 16.0),
            A_ATTACK,
        )
        .try_(bases < 2.0 && w >= 13.0, A_EXPAND)
        .wait(bases < 2.0 && w >= 13.0)
        .try_(
            v.total(SPAWNING_POOL) == 0.0 && w >= 16.0,
            build(SPAWNING_POOL),
        )
        .wait(v.total(SPAWNING_POOL) == 0.0 && w >= 16.0)
        .try_(
            pool && v.units(QUEEN) < v.done(HATCHERY).min(3.0),
            train(QUEEN),
        )
        .try_(bases < 3.0 && w >= 30.0, A_EXPAND)
        .try_(
            t > 150.0 && (w - 4.0) / 4.0 > v.total(EXTRACTOR) * 2.5 + 1.0,
            build(EXTRACTOR),
        )
        .try_(w >= 26.0, build(ROACH_WARREN))
        .try_(w >= 30.0, build(EVOLUTION_CHAMBER))
        .try_(w >= 30.0, research(LAIR))
        .try_(v.research(LAIR) > 0.0, build(HYDRALISK_DEN))
        .try_(
            air && v.total(SPORE_CRAWLER) < v.done(HATCHERY),
            build(SPORE_CRAWLER),
        )
        .try_(true, research(RANGED_ATTACK))
        .try_(w >= 40.0, research(CARAPACE))
        .try_(w < target_workers && t < 420.0, A_WORKER)
        .try_(
            air || v.units(HYDRALISK) * 2.0 < v.units(ROACH),
            train(HYDRALISK),
        )
        .try_(true, train(ROACH))
        .try_(w < target_workers, A_WORKER)
        .try_(v.minerals() > 600.0, train(ZERGLING))
        .try_(
            v.0[O_SCOUT_OUT] < 0.5 && (t > 200.0 && v.0[O_E_BASE_AGE] * TIME_SCALE > 120.0),
            A_SCOUT,
        );
}

fn tech(v: &View, p: &mut Plan) {
    let w = v.workers();
    let pool = v.done(SPAWNING_POOL) > 0.0;
    let lair = v.research(LAIR) > 0.0;
    let mutas = v.units(MUTALISK);
    let threatened = v.under_attack() || v.enemy_near();
    p.try_(v.need_depot(2.0 + v.supply() / 12.0), build(SUPPLY_DEPOT))
        .try_(w < 13.0, A_WORKER)
        .try_(v.total(SPAWNING_POOL) == 0.0, build(SPAWNING_POOL))
        .wait(v.total(SPAWNING_POOL) == 0.0)
        .try_(v.total(EXTRACTOR) == 0.0, build(EXTRACTOR))
        .try_(!pool && w < 15.0, A_WORKER)
        .wait(!pool)
        .try_(threatened && v.units(BANELING) < 12.0, train(BANELING))
        .try_(threatened && v.units(ZERGLING) < 8.0, train(ZERGLING))
        .try_(v.total(SPINE_CRAWLER) < 2.0, build(SPINE_CRAWLER))
        .try_(v.units(QUEEN) < 1.0, train(QUEEN))
        .try_(true, build(BANELING_NEST))
        .try_(v.units(BANELING) < 8.0, train(BANELING))
        .try_(v.units(ZERGLING) < 4.0, train(ZERGLING))
        .try_(v.units(QUEEN) < 2.0, train(QUEEN))
        .try_(true, research(LAIR))
        .try_(w < 16.0, A_WORKER)
        .try_(
            v.total(EXTRACTOR) < 2.0 && v.0[O_RESEARCHING + LAIR] + v.research(LAIR) > 0.0,
            build(EXTRACTOR),
        )
        .try_(w < 22.0, A_WORKER)
        .try_(lair, build(SPIRE))
        .try_(
            mutas >= 8.0 && (v.field_empty() || v.home(MUTALISK) >= 3.0),
            A_ATTACK,
        )
        .try_(true, train(MUTALISK))
        .try_(v.done(SPIRE) > 0.0, build(EVOLUTION_CHAMBER))
        .try_(true, research(RANGED_ATTACK))
        .try_(
            v.minerals() > 400.0 && v.total(SPINE_CRAWLER) < 4.0,
            build(SPINE_CRAWLER),
        )
        .try_(
            v.minerals() > 400.0 && v.total(HATCHERY) < 2.0 && w >= 22.0,
            A_EXPAND,
        )
        .try_(
            v.minerals() > 300.0 && v.units(ZERGLING) < 20.0,
            train(ZERGLING),
        );
}

#[cfg(test)]
mod tests {
    extern crate std;

    use super::*;

    #[test]
    fn round_matches_std() {
        let mut xs = std::vec![0.0f32, -0.0, 0.5, -0.5, 1.5, 2.5, 0.49999997, -0.49999997];
        xs.extend([
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            8_388_607.5,
            1.0e9,
            -1.0e9,
        ]);
        for i in 0..20_000u32 {
            xs.push(i as f32 * 0.05);
            xs.push(-(i as f32) * 0.037);
        }
        for x in xs {
            let (a, b) = (round(x), x.round());
            assert!(
                a == b || (a.is_nan() && b.is_nan()),
                "round({x}) = {a}, std: {b}"
            );
        }
    }

    #[test]
    fn layout() {
        assert_eq!(OBS_SIZE, 137);
        assert_eq!(N_ACTIONS, 30);
    }

    #[test]
    fn short_or_empty_observation_is_a_no_op() {
        for s in Strategy::ALL {
            assert_eq!(scripted_action(s, &[]), A_NOOP);
            assert_eq!(scripted_action(s, &[0.0; OBS_SIZE - 1]), A_NOOP);
            assert_eq!(Strategy::from_name(s.name()), Some(s));
        }
    }
}

/// The whole of a scripted StarCraft guest (world `adversary`): `scripted_guest!(Rush,
/// "starcraft-rush")` in a `cdylib` that depends on `wit-bindgen` and this crate. It plays
/// either seat of `starcraft` (obs [`OBS_SIZE`], discrete([`N_ACTIONS`])) and refuses any
/// other side. Expanded in the guest, so the bindings are the guest's own.
#[macro_export]
macro_rules! scripted_guest {
    ($strategy:ident, $name:literal) => {
        use exports::patrol::policy::agent::{Action, ActionSpace, Distribution, Guest, Spec};
        use $crate::{N_ACTIONS, OBS_SIZE, Strategy, scripted_action};

        wit_bindgen::generate!({ path: "../../wit", world: "adversary" });

        const NAME: &str = $name;

        struct Bot;

        impl Guest for Bot {
            fn describe() -> Spec {
                Spec {
                    name: NAME.into(),
                    obs_size: OBS_SIZE as u32,
                    action_space: ActionSpace::Discrete(N_ACTIONS),
                }
            }

            fn fit(obs_size: u32, space: ActionSpace) -> Result<(), String> {
                match space {
                    ActionSpace::Discrete(n) if obs_size == OBS_SIZE as u32 && n == N_ACTIONS => {
                        Ok(())
                    }
                    _ => Err(format!(
                        "{NAME}: plays only the `starcraft` game (obs {OBS_SIZE}, \
                         discrete({N_ACTIONS})), not obs {obs_size}, {}",
                        match space {
                            ActionSpace::Discrete(n) => format!("discrete({n})"),
                            ActionSpace::Box(b) => format!("a box of {} dimensions", b.low.len()),
                        }
                    )),
                }
            }

            fn reset(_seed: u64) {}

            fn act(observation: Vec<f32>) -> Distribution {
                Distribution::Exact(Action::Discrete(scripted_action(
                    Strategy::$strategy,
                    &observation,
                )))
            }

            fn observe(_reward: f32, _opponent_action: Option<Action>, _done: bool) {}
        }

        export!(Bot);
    };
}

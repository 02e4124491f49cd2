//! A StarCraft-style macro game: Zerg versus Zerg on a small two-base map, played through
//! discrete macro actions (in the spirit of TStarBots), registered as `starcraft`.
//!
//! `starcraft(max_steps=840, step_mul=32, fog=true, shaping=army)`:
//! - `step_mul`: game loops per step; 22.4 loops make one game second (SC2's "faster"
//!   speed), so the default step is ~1.43 game seconds;
//! - `max_steps`: the episode limit (840 steps of 32 loops = 20 game minutes), a draw;
//! - `fog`: fog of war (default on); off, each player sees the whole opponent at all times;
//! - `shaping`: what the optional dense shaping pays for ([`ShapingKind`]): `army` (the
//!   default) or `worth`. It changes nothing unless a trainer turns the shaping on.
//!
//! Both players have the same spec: an observation of [`OBS_SIZE`] = 137 floats and
//! `Discrete(`[`N_ACTIONS`]` = 30)` actions. The game is deterministic given the seed and the
//! actions; the seed draws the map distance (130..=170 map units) and each player's starting
//! minerals (50..=75). Rewards are sparse: +1/−1 (or 0 for a draw) on the last step, `r2 = −r1`.
//! Trainers may add a dense, zero-sum shaping reward ([`Game::set_shaping`], off by default):
//! `w · (φ_t − φ_{t−1})` for player 1, with φ the difference of the two sides' [`army`] (or
//! [`worth`], see [`potential`]), which telescopes to `w · (φ_end − φ_0)` over an episode.
//! From scratch, PPO against the economy script never wins on the sparse reward (every
//! episode the same −1, so no advantage to learn from); with either shaping annealed away it
//! does. The worth shaping also pays for workers and buildings, and a learner trained on it
//! loses every game to the rush script; the army shaping does not (README, "The macro RTS's
//! shaping").
//!
//! Fast path: [`Sim::step_in_place`] advances the state without allocating, [`write_obs`]
//! writes an observation into a caller's buffer, [`Sim::legal_mask`] gives the legal actions as
//! a bit mask, and [`bench_random_steps`] measures steps per second with random legal actions.
//! Scripted styles: [`scripted_action`] with [`Strategy::Rush`], [`Strategy::Economy`],
//! [`Strategy::Tech`]; their cross-play forms a cycle: rush beats economy, economy beats tech,
//! tech beats rush (see the `cross_play_is_a_cycle` test).
//!
//! # Economy
//!
//! Each player starts with a hatchery, a supply depot, 12 workers, 3 larvae and 50–75
//! minerals. Workers mine automatically: extractors are filled first (3 workers each, 0.9 gas/s
//! per worker), then minerals: per base, 16 workers at 0.94 minerals/s each and 8 more at
//! 0.47/s; workers beyond that idle. A base holds two geysers. Expanding builds another
//! hatchery (at most 4 bases): more mineral and gas slots, supply and larvae.
//!
//! Supply: each hatchery gives 6, each supply depot 8, capped at 200. Workers cost 1; units
//! their supply below; units in production count. A player at its cap cannot train (a supply
//! block) until a depot finishes. Larvae: each hatchery grows one every 11 s up to 3; each
//! queen at home (up to one per hatchery) adds 3 every 29 s, up to 10 per hatchery. Workers
//! and every unit except the queen need a larva.
//!
//! # Units
//!
//! Costs are per unit (a zergling action costs 50 minerals and hatches a pair, 1 supply).
//! Damage is per attack, before armour; "+up" is the attack gained per upgrade level.
//!
//! | # | unit | min/gas | supply | time s | hp | armour | attributes | dmg ground/air | bonus | cooldown | splash | speed | needs | beats at equal cost | loses to |
//! |---|------|---------|--------|--------|----|--------|------------|----------------|-------|----------|--------|-------|-------|---------------------|----------|
//! | 0 | zergling | 25/0 | 0.5 | 17 | 35 | 0 | light | 5 / – (+1 up) | – | 0.497 | 1 | 4.13 (6.58 with speed) | spawning pool | roach, hydralisk | baneling, ultralisk, mutalisk |
//! | 1 | baneling | 25/25 | 0.5 | 20 | 30 | 0 | – | 4 / – (+2 up) | +31 vs light | 1.0 | 2.5 | 3.5 | baneling nest | zergling, hydralisk | roach, ultralisk, mutalisk |
//! | 2 | roach | 75/25 | 2 | 19 | 145 | 1 | armoured | 16 / – (+2 up) | – | 1.43 | 1 | 3.15 | roach warren | baneling, hydralisk | zergling, ultralisk, mutalisk |
//! | 3 | hydralisk | 100/50 | 2 | 24 | 90 | 0 | light | 12 / 12 (+1 up) | – | 0.59 | 1 | 3.15 | hydralisk den | mutalisk | zergling, baneling, roach, ultralisk |
//! | 4 | mutalisk | 100/100 | 2 | 24 | 120 | 0 | light, air | 9 / 9 (+1 up) | – | 1.09 | 1.4 (bounce) | 5.6 | spire | every ground-only unit | hydralisk, queen, spore crawler |
//! | 5 | ultralisk | 275/200 | 6 | 39 | 500 | 4 | armoured | 35 / – (+3 up) | – | 0.61 | 1.5 | 4.13 | ultralisk cavern | zergling, baneling, roach, hydralisk | mutalisk |
//! | 6 | queen | 150/0 | 2 | 36 | 175 | 1 | – | 8 / 9 (+1 up) | – | 0.71 | 1 | stays home | spawning pool | (defence, larvae) | – |
//!
//! Zerglings, banelings and ultralisks use the melee upgrade, the others the ranged one;
//! carapace adds armour to every unit. Only hydralisks, mutalisks, queens and spore crawlers hit
//! air. The equal-cost results are those of the `counters_win_at_equal_cost` test. Queens are
//! trained at a hatchery (one per hatchery at a time, no larva) and never leave home.
//!
//! # Structures and tech tree
//!
//! Every structure except the supply depot consumes a worker (a drone morphs into it).
//!
//! | # | structure | min/gas | time s | hp | needs | max | gives |
//! |---|-----------|---------|--------|----|-------|-----|-------|
//! | 0 | hatchery | 300/0 | 71 | 1500 | – | 4 | a base: 6 supply, larvae, 24 mineral + 2 geyser slots, queens |
//! | 1 | extractor | 25/0 | 21 | 500 | hatchery | 2 per hatchery | 3 gas slots |
//! | 2 | supply depot | 100/0 | 18 | 400 | – | 30 | 8 supply (no worker used) |
//! | 3 | spawning pool | 200/0 | 46 | 1000 | hatchery | 1 | zergling, queen, spines, spores, nest, warren, lair, speed |
//! | 4 | baneling nest | 100/50 | 43 | 850 | pool | 1 | baneling |
//! | 5 | roach warren | 150/0 | 39 | 850 | pool | 1 | roach |
//! | 6 | hydralisk den | 100/100 | 29 | 850 | pool + lair | 1 | hydralisk |
//! | 7 | spire | 200/200 | 71 | 850 | pool + lair | 1 | mutalisk |
//! | 8 | ultralisk cavern | 150/200 | 46 | 850 | evolution chamber + lair | 1 | ultralisk |
//! | 9 | evolution chamber | 75/0 | 25 | 750 | hatchery | 1 | attack and carapace research |
//! | 10 | spine crawler | 100/0 | 36 | 300 | pool | 8 | static defence: 25 (+5 vs armoured) per 1.32 s, ground only, armour 2 |
//! | 11 | spore crawler | 75/0 | 21 | 400 | pool | 8 | static defence: 30 per 0.61 s, air only, armour 1 |
//!
//! Research (one level at a time per line): lair 150/100, 57 s (needs a pool and a hatchery;
//! unlocks the den, the spire, the cavern and level 2 upgrades); zergling speed 100/100, 79 s;
//! melee attack, ranged attack: 100/100, 114 s, then 150/150, 136 s; carapace 150/150, 114 s,
//! then 225/225, 136 s (the three need an evolution chamber).
//!
//! # Actions
//!
//! | index | action |
//! |-------|--------|
//! | 0 | no-op |
//! | 1 | build a worker (50 minerals, 1 supply, a larva, 12 s; at most 80 workers) |
//! | 2 + s | build structure `s` of the table above: 2 expand (hatchery), 3 extractor, 4 supply depot, 5 spawning pool, 6 baneling nest, 7 roach warren, 8 hydralisk den, 9 spire, 10 ultralisk cavern, 11 evolution chamber, 12 spine crawler, 13 spore crawler |
//! | 14 + u | train unit `u`: 14 zergling pair, 15 baneling, 16 roach, 17 hydralisk, 18 mutalisk, 19 ultralisk, 20 queen |
//! | 21 + r | research: 21 lair, 22 zergling speed, 23 melee attack, 24 ranged attack, 25 carapace |
//! | 26 | attack: the army at home (not queens) joins the field army, which advances to the enemy base and fights whatever it meets; the joined army stands at the supply-weighted mean of the two positions. Attack again to send reinforcements. |
//! | 27 | defend: the field army walks home and holds there; it keeps fighting while in contact |
//! | 28 | retreat: the field army disengages from a fight at once, taking one 0.5 s volley of pursuit fire, and walks home 25% faster |
//! | 29 | scout: a worker walks to the enemy base (it stops mining); on arrival the player sees the base; it dies there if anything guards the base, otherwise it walks back |
//!
//! An action that is illegal now (unaffordable, missing tech, supply-blocked, no larva, limit
//! reached, nothing to command) is a **no-op**: the step still advances time, income and
//! production. The legal ones are given in the observation's mask ([`O_MASK`]) and by
//! [`Sim::legal_mask`]. Through [`Game::step`] an index outside `0..30` is an
//! [`GameError::InvalidAction`] error and changes nothing.
//!
//! # Map, movement and combat
//!
//! The map is one lane between the two bases, 130–170 map units long (from the seed). Each
//! player's army is a *home* group (defending its base, with the queens) and a *field* group at
//! some distance from home, moving at the speed of its slowest unit. Two field groups are in
//! contact when they have met (`x1 + x2 ≥ distance`) and fight there. A field group that
//! reaches the enemy base fights the enemy home group and static defence there (a *siege*);
//! when no defender is left, or for attackers that cannot hit any defender (zerglings facing
//! only mutalisks), its damage goes half to the workers (40 hp each) and half to the
//! structures, buildings under construction first (at half hp), then depots, extractors,
//! evolution chamber, tech buildings, pool and the hatcheries last.
//!
//! Combat is resolved deterministically in sub-steps of at most 0.5 s, Lanchester-style with
//! whole units: each attacker type spreads its damage over the enemy types it can hit, in
//! proportion to their count × supply (static defence weighs 2). Per attack, damage is
//! `max(base + bonus + upgrades − armour − carapace, 0.5)`, times the splash factor, divided
//! by the cooldown. Damage accumulates on the front unit of each type; whole units die.
//! **Defender's advantage:** a side fighting at its own base deals 25% more damage
//! ([`HOME_BONUS`]), and its spine and spore crawlers fight with it.
//!
//! # Fog of war
//!
//! With `fog=true` a player sees the opponent's base (structures complete or building, home
//! army, workers) only when its scout arrives or its army fights at that base; it sees the
//! enemy field army when the two fight or when it comes within a quarter of the map of its
//! own base. The observation keeps the last sighting with its age in seconds. At the start
//! both players know the opponent's opening state (age 0 at time 0).
//!
//! # Winning
//!
//! A player wins when every enemy structure (complete or under construction, static defence
//! included) is destroyed; both at once is a draw; reaching `max_steps` is a draw.
//!
//! # Observation
//!
//! Counts (workers, units, supply) are divided by 10, resources by 100, army values
//! (minerals + gas) by 1000, times and ages in seconds by 100; structure counts, larvae and
//! research levels are raw; flags are 0/1. Each player sees its own side in the same layout.
//!
//! | index | content |
//! |-------|---------|
//! | 0 | game time (s / 100) |
//! | 1, 2 | minerals, gas (/ 100) |
//! | 3, 4 | supply used, supply cap (/ 10) |
//! | 5 | workers, including a scouting one (/ 10) |
//! | 6 | larvae (whole) |
//! | 7, 8 | mineral and gas income per second (/ 10) |
//! | 9..21 | complete structures by type (order of the structure table) |
//! | 21..33 | structures under construction by type |
//! | 33..40 | army units at home by type (order of the unit table, / 10) |
//! | 40..47 | army units in the field army by type (/ 10) |
//! | 47..55 | units in production by type, then workers in production (/ 10) |
//! | 55..60 | research levels: lair, zergling speed, melee, ranged, carapace |
//! | 60..65 | research in progress (0/1), same order |
//! | 65 | field army position: fraction of the way to the enemy base |
//! | 66, 67, 68 | field army order: attack, defend, retreat (0 when there is no field army) |
//! | 69 | the field army fought in the last step |
//! | 70 | this player's base was attacked in the last step |
//! | 71, 72 | army value at home, in the field (/ 1000) |
//! | 73 | a scout is out |
//! | 74 | map distance (/ 100) |
//! | 75..87 | enemy structures (complete or building) at the last look at its base |
//! | 87..94 | enemy army at home at the last look at its base (/ 10) |
//! | 94 | enemy workers at the last look (/ 10) |
//! | 95 | age of the base information (s / 100) |
//! | 96..103 | enemy field army when last seen (/ 10) |
//! | 103 | its position then: fraction of the way to *this* player's base |
//! | 104 | age of the field army information (s / 100) |
//! | 105 | the enemy field army is in sight now |
//! | 106 | enemy army value last seen, home + field (/ 1000) |
//! | 107..137 | legal-action mask, one 0/1 per action |
//!
//! # Replays
//!
//! [`Game::render_state`] returns `{"kind":"timeline","t":<game seconds>,"step":..,
//! "players":[{"minerals","gas","workers","supply","supply_cap","army_value","units":{name:
//! count},"buildings":{name: count},"under_construction":{..},"research":{..},
//! "army_position","army_mode"}, ..],"events":["p1 attacks", ..],"outcome":..}` where the
//! events are those of the last step.

// Index loops over parallel per-type arrays read more clearly than zipped iterators here.
#![allow(clippy::needless_range_loop)]

mod data;
mod obs;
mod scripted;
mod sim;
#[cfg(test)]
mod tests;

pub use data::*;
pub use obs::*;
pub use scripted::{Strategy, scripted_action};
pub use sim::{Event, Group, Intel, Mode, Side, Sim, StepInfo};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Map, Value, json};

use crate::registry::{Entry, Params};
use crate::{Action, ActionSpace, CheckAction, Game, GameError, GameSpec, PlayerSpec, Step};

/// Default game loops per step (about 1.43 game seconds).
pub const DEFAULT_STEP_MUL: u32 = 32;
/// Default episode limit in steps (840 steps of 32 loops: 20 game minutes).
pub const DEFAULT_MAX_STEPS: u32 = 840;
/// The most game loops per step: 100 game seconds. With at most
/// [`Limits::max_episode_steps`](crate::Limits::max_episode_steps) steps the game clock
/// (`u32` loops) cannot overflow: 2240 × 1e6 < 2³².
pub const MAX_STEP_MUL: u32 = 2240;

/// The StarCraft-style macro game.
#[derive(Clone, Debug)]
pub struct StarCraft {
    spec: GameSpec,
    step_mul: u32,
    fog: bool,
    sim: Option<Sim>,
    /// The weight of the dense shaping reward ([`Game::set_shaping`]; 0: sparse).
    shaping: f32,
    /// Player 1's shaping potential after the last step.
    potential: f32,
    /// What the shaping potential counts.
    kind: ShapingKind,
}

/// What the macro RTS's shaping potential counts, per side (player 1's potential is its
/// count minus the opponent's, over [`SHAPING_SCALE`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ShapingKind {
    /// [`army`]: the army at cost and the static defences; workers and other structures
    /// count nothing. The default.
    #[default]
    Army,
    /// [`worth`]: workers, units and complete structures at cost (the first shaping; kept so
    /// its results can be reproduced).
    Worth,
}

impl ShapingKind {
    /// The name in a game description (`shaping=army`).
    pub fn name(self) -> &'static str {
        match self {
            ShapingKind::Army => "army",
            ShapingKind::Worth => "worth",
        }
    }
}

/// What the shaping potential divides a worth difference (minerals + gas) by.
pub const SHAPING_SCALE: f32 = 1000.0;
/// The largest shaping weight [`Game::set_shaping`] takes.
pub const MAX_SHAPING: f32 = 1000.0;

/// A side's worth for the shaping potential: what its workers, units and complete
/// structures cost (minerals + gas), with the scouting worker; banked resources and
/// production in progress count nothing.
pub fn worth(s: &Side) -> f32 {
    let workers = f32::from(s.workers + u16::from(s.scout > 0)) * WORKER_MINERALS;
    let structs: f32 = (0..NS)
        .map(|k| f32::from(s.structs[k]) * (STRUCTS[k].minerals + STRUCTS[k].gas))
        .sum();
    workers + s.home.value() + s.field.value() + structs
}

/// A side's army for the shaping potential: its units at home and in the field and its
/// static defences (spine and spore crawlers), at cost (minerals + gas). Building it defends
/// against a rush and attacks an economy; destroying the opponent's pays too.
pub fn army(s: &Side) -> f32 {
    let statics = |k: usize| f32::from(s.structs[k]) * (STRUCTS[k].minerals + STRUCTS[k].gas);
    s.home.value() + s.field.value() + statics(SPINE_CRAWLER) + statics(SPORE_CRAWLER)
}

/// Player 1's shaping potential of kind `kind`: its [`army`] (or [`worth`]) minus the
/// opponent's, over [`SHAPING_SCALE`].
pub fn potential(sim: &Sim, kind: ShapingKind) -> f32 {
    let count = match kind {
        ShapingKind::Army => army,
        ShapingKind::Worth => worth,
    };
    (count(&sim.sides[0]) - count(&sim.sides[1])) / SHAPING_SCALE
}

impl StarCraft {
    /// A game with `step_mul` game loops per step, at most `max_steps` steps, fog of war on or
    /// off.
    /// Both are clamped into their ranges (`1..=`[`Limits::max_episode_steps`](crate::Limits)
    /// and `1..=`[`MAX_STEP_MUL`]), which keeps the game clock from overflowing; the registry
    /// refuses values outside them instead.
    pub fn new(max_steps: u32, step_mul: u32, fog: bool) -> Self {
        let max_steps = max_steps.clamp(1, crate::Limits::DEFAULT.max_episode_steps);
        let step_mul = step_mul.clamp(1, MAX_STEP_MUL);
        let player = PlayerSpec {
            obs_size: OBS_SIZE,
            action_space: ActionSpace::Discrete { n: N_ACTIONS },
        };
        StarCraft {
            spec: GameSpec {
                name: String::new(),
                players: [player.clone(), player],
                max_steps,
            },
            step_mul,
            fog,
            sim: None,
            shaping: 0.0,
            potential: 0.0,
            kind: ShapingKind::default(),
        }
        .named()
    }

    /// The same game with the shaping potential of kind `kind`; its description names it
    /// when it is not the default.
    pub fn with_shaping_kind(mut self, kind: ShapingKind) -> Self {
        self.kind = kind;
        self.named()
    }

    /// The game with its registry description as its name.
    fn named(mut self) -> Self {
        let kind = match self.kind {
            ShapingKind::Army => String::new(),
            other => format!(", shaping={}", other.name()),
        };
        self.spec.name = format!(
            "starcraft(max_steps={}, step_mul={}, fog={}{kind})",
            self.spec.max_steps, self.step_mul, self.fog
        );
        self
    }

    /// The state, once reset.
    pub fn sim(&self) -> Option<&Sim> {
        self.sim.as_ref()
    }

    fn obs(sim: &Sim) -> [Vec<f32>; 2] {
        let mut o = [vec![0.0; OBS_SIZE], vec![0.0; OBS_SIZE]];
        write_obs(sim, 0, &mut o[0]);
        write_obs(sim, 1, &mut o[1]);
        o
    }
}

impl Default for StarCraft {
    fn default() -> Self {
        StarCraft::new(DEFAULT_MAX_STEPS, DEFAULT_STEP_MUL, true)
    }
}

impl Game for StarCraft {
    fn spec(&self) -> &GameSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> [Vec<f32>; 2] {
        let sim = Sim::new(self.step_mul, self.spec.max_steps, self.fog, seed);
        let o = Self::obs(&sim);
        self.potential = potential(&sim, self.kind);
        self.sim = Some(sim);
        o
    }

    fn step(&mut self, actions: &[Action; 2]) -> Result<Step, GameError> {
        let mut out = Step::default();
        self.step_into(actions, &mut out)?;
        Ok(out)
    }

    fn step_into(&mut self, actions: &[Action; 2], out: &mut Step) -> Result<(), GameError> {
        let mut a = [0u32; 2];
        for p in 0..2 {
            match self.spec.players[p].action_space.check(p, &actions[p])? {
                Action::Discrete(x) => a[p] = x,
                Action::Box(_) => {
                    return Err(GameError::InvalidAction {
                        player: p,
                        reason: "the game expects a discrete action".into(),
                    });
                }
            }
        }
        let sim = self.sim.as_mut().ok_or(GameError::NotReset)?;
        if sim.done {
            return Err(GameError::EpisodeOver);
        }
        let info = sim.step_in_place(a[0], a[1]);
        let mut r1 = info.rewards[0];
        if self.shaping != 0.0 {
            let phi = potential(sim, self.kind);
            r1 += self.shaping * (phi - self.potential);
            self.potential = phi;
        }
        for (p, o) in out.obs.iter_mut().enumerate() {
            o.clear();
            o.resize(OBS_SIZE, 0.0);
            write_obs(sim, p, o);
        }
        out.rewards = [r1, -r1];
        out.done = info.done;
        out.outcome = info.outcome;
        Ok(())
    }

    fn boxed_clone(&self) -> Box<dyn Game> {
        Box::new(self.clone())
    }

    /// The shaping reward is `w · (φ_t − φ_{t−1})` for player 1 and its negative for
    /// player 2, with φ = [`potential`]: the difference of the two sides' [`army`] (or
    /// [`worth`], by the game's `shaping` parameter). Zero-sum, it pays for building an army
    /// and for destroying the opponent's, the dense signal the trainers anneal away.
    fn set_shaping(&mut self, weight: f32) -> Result<(), String> {
        if !(weight.is_finite() && weight.abs() <= MAX_SHAPING) {
            return Err(format!(
                "a shaping weight must be finite and at most {MAX_SHAPING} in size, not {weight}"
            ));
        }
        if let Some(sim) = &self.sim {
            self.potential = potential(sim, self.kind);
        }
        self.shaping = weight;
        Ok(())
    }

    /// What a player sees of the opponent: its field army fought ours (69), our base was
    /// attacked (70).
    fn opponent_features(&self, _player: usize) -> Option<Vec<usize>> {
        Some(vec![69, 70])
    }

    fn render_state(&self) -> Option<Value> {
        self.sim.as_ref().map(render)
    }
}

/// The replay snapshot of a state (see the module docs for the shape).
pub fn render(sim: &Sim) -> Value {
    let players: Vec<Value> = sim
        .sides
        .iter()
        .map(|s| {
            let mut units = Map::new();
            for (u, t) in UNITS.iter().enumerate() {
                units.insert(
                    t.name.to_string(),
                    json!(s.home.n[u] as u32 + s.field.n[u] as u32),
                );
            }
            let mut buildings = Map::new();
            for (k, t) in STRUCTS.iter().enumerate() {
                buildings.insert(t.name.to_string(), json!(s.structs[k]));
            }
            let mut building = Map::new();
            for (k, t) in STRUCTS.iter().enumerate() {
                if s.building[k] > 0 {
                    building.insert(t.name.to_string(), json!(s.building[k]));
                }
            }
            let research: Map<String, Value> = RESEARCH
                .iter()
                .enumerate()
                .map(|(r, t)| (t.name.to_string(), json!(s.research[r])))
                .collect();
            json!({
                "minerals": s.minerals.floor(),
                "gas": s.gas.floor(),
                "workers": s.workers + u16::from(s.scout > 0),
                "supply": s.supply_used,
                "supply_cap": s.supply_cap,
                "army_value": s.home.value() + s.field.value(),
                "units": units,
                "buildings": buildings,
                "under_construction": building,
                "research": research,
                "army_position": s.field_x / sim.dist,
                "army_mode": match s.mode {
                    Mode::Attack => "attack",
                    Mode::Defend => "defend",
                    Mode::Retreat => "retreat",
                },
            })
        })
        .collect();
    let events: Vec<Value> = sim.events().iter().map(|e| json!(event_text(*e))).collect();
    json!({
        "kind": "timeline",
        "t": (sim.seconds() * 100.0).round() / 100.0,
        "step": sim.steps,
        "players": players,
        "events": events,
        "outcome": sim.outcome.map(|o| match o {
            crate::Outcome::Player1Wins => "player1-wins",
            crate::Outcome::Player2Wins => "player2-wins",
            crate::Outcome::Draw => "draw",
        }),
    })
}

/// The text of an event, e.g. `p1 attacks`.
pub fn event_text(e: Event) -> String {
    let p = |x: u8| x + 1;
    match e {
        Event::Attack(x) => format!("p{} attacks", p(x)),
        Event::Defend(x) => format!("p{} defends", p(x)),
        Event::Retreat(x) => format!("p{} retreats", p(x)),
        Event::Expand(x) => format!("p{} expands", p(x)),
        Event::Scout(x) => format!("p{} scouts", p(x)),
        Event::ScoutDied(x) => format!("p{} loses its scout", p(x)),
        Event::Battle => "battle".to_string(),
        Event::Siege(x) => format!("p{} attacks p{}'s base", p(x), 3 - p(x)),
        Event::Lost(x, k) => format!("p{} loses a {}", p(x), STRUCTS[k as usize].name),
        Event::Researched(x, r) => format!("p{} finishes {}", p(x), RESEARCH[r as usize].name),
        Event::Built(x, k) => format!("p{} finishes a {}", p(x), STRUCTS[k as usize].name),
    }
}

/// Picks a uniformly random legal action from a legal-action bit mask.
pub fn random_legal(mask: u32, rng: &mut impl Rng) -> u32 {
    let n = mask.count_ones();
    if n == 0 {
        return A_NOOP;
    }
    let mut k = rng.random_range(0..n);
    let mut m = mask;
    loop {
        let a = m.trailing_zeros();
        if k == 0 {
            return a;
        }
        k -= 1;
        m &= m - 1;
    }
}

/// Plays random legal actions for `steps` steps (resetting finished episodes) with the
/// allocation-free path, building both observations every step as a learner would. Returns
/// the steps taken and the wall-clock seconds.
pub fn bench_random_steps(steps: u64, seed: u64) -> (u64, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut sim = Sim::new(DEFAULT_STEP_MUL, DEFAULT_MAX_STEPS, true, seed);
    let mut obs = [[0.0f32; OBS_SIZE]; 2];
    let mut episode = 0u64;
    let start = std::time::Instant::now();
    for _ in 0..steps {
        let a1 = random_legal(sim.legal_mask(0), &mut rng);
        let a2 = random_legal(sim.legal_mask(1), &mut rng);
        let info = sim.step_in_place(a1, a2);
        write_obs(&sim, 0, &mut obs[0]);
        write_obs(&sim, 1, &mut obs[1]);
        if info.done {
            episode += 1;
            sim = Sim::new(DEFAULT_STEP_MUL, DEFAULT_MAX_STEPS, true, seed ^ episode);
        }
    }
    std::hint::black_box(&obs);
    (steps, start.elapsed().as_secs_f64())
}

/// Like [`bench_random_steps`] but without building observations (only the legal masks).
pub fn bench_random_steps_no_obs(steps: u64, seed: u64) -> (u64, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut sim = Sim::new(DEFAULT_STEP_MUL, DEFAULT_MAX_STEPS, true, seed);
    let mut episode = 0u64;
    let start = std::time::Instant::now();
    for _ in 0..steps {
        let a1 = random_legal(sim.legal_mask(0), &mut rng);
        let a2 = random_legal(sim.legal_mask(1), &mut rng);
        if sim.step_in_place(a1, a2).done {
            episode += 1;
            sim = Sim::new(DEFAULT_STEP_MUL, DEFAULT_MAX_STEPS, true, seed ^ episode);
        }
    }
    std::hint::black_box(&sim);
    (steps, start.elapsed().as_secs_f64())
}

/// Plays one game of two scripted strategies; returns the outcome and the number of steps.
pub fn play_scripted(
    s1: Strategy,
    s2: Strategy,
    seed: u64,
    max_steps: u32,
) -> (crate::Outcome, u32) {
    let mut sim = Sim::new(DEFAULT_STEP_MUL, max_steps, true, seed);
    let mut obs = [[0.0f32; OBS_SIZE]; 2];
    loop {
        write_obs(&sim, 0, &mut obs[0]);
        write_obs(&sim, 1, &mut obs[1]);
        let a1 = scripted_action(s1, &obs[0]);
        let a2 = scripted_action(s2, &obs[1]);
        let info = sim.step_in_place(a1, a2);
        if let Some(o) = info.outcome {
            return (o, sim.steps);
        }
    }
}

const PARAMS: &str = "max_steps=840 (steps per episode), step_mul=32 (game loops per step, 22.4 loops = 1 game second), fog=true (fog of war), shaping=army (what the optional dense shaping pays for: army or worth)";

fn load(p: &Params) -> Result<Box<dyn Game>, GameError> {
    p.only(&["max_steps", "step_mul", "fog", "shaping"])?;
    let max_steps = p.u32_in(
        "max_steps",
        DEFAULT_MAX_STEPS,
        1,
        crate::Limits::DEFAULT.max_episode_steps,
    )?;
    let step_mul = p.u32_in("step_mul", DEFAULT_STEP_MUL, 1, MAX_STEP_MUL)?;
    let fog = p.bool_or("fog", true)?;
    let kind = match p.get("shaping").map(str::trim) {
        None | Some("army") => ShapingKind::Army,
        Some("worth") => ShapingKind::Worth,
        Some(other) => {
            return Err(p.error(format!("parameter `shaping={other}` is not army or worth")));
        }
    };
    Ok(Box::new(
        StarCraft::new(max_steps, step_mul, fog).with_shaping_kind(kind),
    ))
}

/// The registry entries of this family of games.
pub fn entries() -> Vec<Entry> {
    vec![Entry {
        name: "starcraft",
        description: "StarCraft-style Zerg-vs-Zerg macro game: economy (minerals, gas, supply, \
                      expansions), production and tech, seven unit types with armour-based \
                      counters, scouting under fog of war, Lanchester combat with a defender's \
                      advantage; 30 discrete macro actions with a legal-action mask; win by \
                      destroying every enemy building, draw at the time limit",
        params: PARAMS,
        load,
    }]
}

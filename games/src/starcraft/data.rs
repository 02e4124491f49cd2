//! The static tables of the game: units, structures, research, actions.

/// Game loops per game second (SC2's "faster" speed).
pub const FRAMES_PER_SECOND: f32 = 22.4;

// Type counts and indices, action indices and the supply numbers: defined in the crate the
// scripted guests share with this game, so both read the same layout.
pub use patrol_starcraft_scripted::data::*;

/// Number of combatant kinds in a fight: the seven units, then spine and spore crawlers.
pub const NC: usize = NU + 2;

/// Which attack upgrade a unit uses.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Upgrade {
    Melee,
    Ranged,
}

/// An army unit type.
#[derive(Clone, Copy, Debug)]
pub struct UnitType {
    pub name: &'static str,
    pub minerals: f32,
    pub gas: f32,
    /// Supply per unit.
    pub supply: f32,
    /// Units per train action (zerglings hatch in pairs).
    pub batch: u16,
    pub build_s: f32,
    pub hp: f32,
    pub armour: f32,
    pub light: bool,
    pub armoured: bool,
    pub air: bool,
    /// Damage per attack against ground and air targets (0: cannot hit).
    pub dmg_ground: f32,
    pub dmg_air: f32,
    pub bonus_light: f32,
    pub bonus_armoured: f32,
    pub cooldown: f32,
    /// Damage multiplier for splash / bounce (targets hit per attack, on average).
    pub splash: f32,
    /// Attack gained per upgrade level.
    pub upgrade_step: f32,
    pub upgrade: Upgrade,
    /// Distance units per second.
    pub speed: f32,
    /// The structure needed to train it.
    pub requires: usize,
}

const fn unit(
    name: &'static str,
    cost: (f32, f32, f32, u16, f32),
    body: (f32, f32, bool, bool, bool),
    attack: (f32, f32, f32, f32, f32, f32, f32, Upgrade),
    speed: f32,
    requires: usize,
) -> UnitType {
    UnitType {
        name,
        minerals: cost.0,
        gas: cost.1,
        supply: cost.2,
        batch: cost.3,
        build_s: cost.4,
        hp: body.0,
        armour: body.1,
        light: body.2,
        armoured: body.3,
        air: body.4,
        dmg_ground: attack.0,
        dmg_air: attack.1,
        bonus_light: attack.2,
        bonus_armoured: attack.3,
        cooldown: attack.4,
        splash: attack.5,
        upgrade_step: attack.6,
        upgrade: attack.7,
        speed,
        requires,
    }
}

use Upgrade::{Melee, Ranged};

/// The army units. Costs are per unit except that a zergling action costs and yields a pair.
#[rustfmt::skip]
pub const UNITS: [UnitType; NU] = [
    //        name          (min, gas, sup, batch, time)  (hp, arm, light, armd, air)  (dg, da, +L, +A, cd, splash, up, kind)  speed  needs
    unit("zergling", (25.0, 0.0, 0.5, 2, 17.0), (35.0, 0.0, true, false, false), (5.0, 0.0, 0.0, 0.0, 0.497, 1.0, 1.0, Melee), 4.13, SPAWNING_POOL),
    unit("baneling", (25.0, 25.0, 0.5, 1, 20.0), (30.0, 0.0, false, false, false), (4.0, 0.0, 31.0, 0.0, 1.0, 2.5, 2.0, Melee), 3.5, BANELING_NEST),
    unit("roach", (75.0, 25.0, 2.0, 1, 19.0), (145.0, 1.0, false, true, false), (16.0, 0.0, 0.0, 0.0, 1.43, 1.0, 2.0, Ranged), 3.15, ROACH_WARREN),
    unit("hydralisk", (100.0, 50.0, 2.0, 1, 24.0), (90.0, 0.0, true, false, false), (12.0, 12.0, 0.0, 0.0, 0.59, 1.0, 1.0, Ranged), 3.15, HYDRALISK_DEN),
    unit("mutalisk", (100.0, 100.0, 2.0, 1, 24.0), (120.0, 0.0, true, false, true), (9.0, 9.0, 0.0, 0.0, 1.09, 1.4, 1.0, Ranged), 5.6, SPIRE),
    unit("ultralisk", (275.0, 200.0, 6.0, 1, 39.0), (500.0, 4.0, false, true, false), (35.0, 0.0, 0.0, 0.0, 0.61, 1.5, 3.0, Melee), 4.13, ULTRALISK_CAVERN),
    unit("queen", (150.0, 0.0, 2.0, 1, 36.0), (175.0, 1.0, false, false, false), (8.0, 9.0, 0.0, 0.0, 0.71, 1.0, 1.0, Ranged), 1.3, SPAWNING_POOL),
];

/// A structure type.
#[derive(Clone, Copy, Debug)]
pub struct StructType {
    pub name: &'static str,
    pub minerals: f32,
    pub gas: f32,
    pub build_s: f32,
    pub hp: f32,
    /// Whether building it consumes a worker (Zerg drones morph into buildings).
    pub uses_worker: bool,
    /// Structure required (or `usize::MAX` for none); `LAIR_NEEDED` adds the lair research.
    pub requires: usize,
    pub needs_lair: bool,
    /// At most this many (complete + in progress); hatcheries and extractors have their own rules.
    pub max: u8,
}

#[allow(clippy::too_many_arguments)]
const fn structure(
    name: &'static str,
    minerals: f32,
    gas: f32,
    build_s: f32,
    hp: f32,
    uses_worker: bool,
    requires: usize,
    needs_lair: bool,
    max: u8,
) -> StructType {
    StructType {
        name,
        minerals,
        gas,
        build_s,
        hp,
        uses_worker,
        requires,
        needs_lair,
        max,
    }
}

/// No requirement.
pub const NONE: usize = usize::MAX;

/// Maximum number of bases (hatcheries, complete or building).
pub const MAX_BASES: u8 = 4;
/// Extractors per base (geysers).
pub const GEYSERS_PER_BASE: u8 = 2;

#[rustfmt::skip]
pub const STRUCTS: [StructType; NS] = [
    structure("hatchery", 300.0, 0.0, 71.0, 1500.0, true, NONE, false, MAX_BASES),
    structure("extractor", 25.0, 0.0, 21.0, 500.0, true, HATCHERY, false, MAX_BASES * GEYSERS_PER_BASE),
    structure("supply_depot", 100.0, 0.0, 18.0, 400.0, false, NONE, false, 30),
    structure("spawning_pool", 200.0, 0.0, 46.0, 1000.0, true, HATCHERY, false, 1),
    structure("baneling_nest", 100.0, 50.0, 43.0, 850.0, true, SPAWNING_POOL, false, 1),
    structure("roach_warren", 150.0, 0.0, 39.0, 850.0, true, SPAWNING_POOL, false, 1),
    structure("hydralisk_den", 100.0, 100.0, 29.0, 850.0, true, SPAWNING_POOL, true, 1),
    structure("spire", 200.0, 200.0, 71.0, 850.0, true, SPAWNING_POOL, true, 1),
    structure("ultralisk_cavern", 150.0, 200.0, 46.0, 850.0, true, EVOLUTION_CHAMBER, true, 1),
    structure("evolution_chamber", 75.0, 0.0, 25.0, 750.0, true, HATCHERY, false, 1),
    structure("spine_crawler", 100.0, 0.0, 36.0, 300.0, true, SPAWNING_POOL, false, 8),
    structure("spore_crawler", 75.0, 0.0, 21.0, 400.0, true, SPAWNING_POOL, false, 8),
];

/// Static defence as combatants (index `NU` = spine crawler, `NU + 1` = spore crawler):
/// (hp, armour, ground damage, air damage, bonus vs armoured, cooldown).
pub const STATIC_DEFENCE: [(f32, f32, f32, f32, f32, f32); 2] = [
    (300.0, 2.0, 25.0, 0.0, 5.0, 1.32),
    (400.0, 1.0, 0.0, 30.0, 0.0, 0.61),
];

/// A research line.
#[derive(Clone, Copy, Debug)]
pub struct ResearchType {
    pub name: &'static str,
    /// Cost and time of each level.
    pub levels: [(f32, f32, f32); 2],
    pub max_level: u8,
    pub requires: usize,
}

#[rustfmt::skip]
pub const RESEARCH: [ResearchType; NR] = [
    ResearchType { name: "lair", levels: [(150.0, 100.0, 57.0), (0.0, 0.0, 0.0)], max_level: 1, requires: SPAWNING_POOL },
    ResearchType { name: "zergling_speed", levels: [(100.0, 100.0, 79.0), (0.0, 0.0, 0.0)], max_level: 1, requires: SPAWNING_POOL },
    ResearchType { name: "melee_attack", levels: [(100.0, 100.0, 114.0), (150.0, 150.0, 136.0)], max_level: 2, requires: EVOLUTION_CHAMBER },
    ResearchType { name: "ranged_attack", levels: [(100.0, 100.0, 114.0), (150.0, 150.0, 136.0)], max_level: 2, requires: EVOLUTION_CHAMBER },
    ResearchType { name: "carapace", levels: [(150.0, 150.0, 114.0), (225.0, 225.0, 136.0)], max_level: 2, requires: EVOLUTION_CHAMBER },
];

/// Speed of zerglings with the speed research.
pub const ZERGLING_FAST: f32 = 6.58;

// Workers and economy.
pub const WORKER_MINERALS: f32 = 50.0;
pub const WORKER_BUILD_S: f32 = 12.0;
pub const WORKER_HP: f32 = 40.0;
pub const WORKER_SPEED: f32 = 3.94;
pub const MAX_WORKERS: u16 = 80;
/// Minerals per second of each of the first 16 mineral workers of a base.
pub const MINERAL_RATE: f32 = 0.94;
/// Minerals per second of workers 17 to 24 of a base.
pub const MINERAL_RATE_OVER: f32 = 0.47;
pub const MINERAL_SLOTS: u16 = 16;
pub const MINERAL_SLOTS_OVER: u16 = 8;
pub const GAS_RATE: f32 = 0.9;
pub const GAS_SLOTS: u16 = 3;

// Supply.
pub const SUPPLY_HATCHERY: f32 = 6.0;
// `SUPPLY_DEPOT_GIVES`, `SUPPLY_MAX`: in `patrol_starcraft_scripted::data`.

// Larva.
pub const LARVA_PERIOD_S: f32 = 11.0;
pub const LARVA_NATURAL_CAP: f32 = 3.0;
/// Extra larva per second from each queen at home (one per hatchery counts): 3 every 29 s.
pub const QUEEN_LARVA_PER_S: f32 = 3.0 / 29.0;
pub const LARVA_CAP: f32 = 10.0;

// Combat.
/// Damage multiplier of a side fighting at its own base (creep, reinforcement, queens' heals).
pub const HOME_BONUS: f32 = 1.25;
/// Combat sub-step length in game seconds (at most).
pub const COMBAT_DT: f32 = 0.5;
/// A player sees an enemy army within this fraction of the map from its base.
pub const VISION: f32 = 0.25;
/// Retreat speed multiplier.
pub const RETREAT_SPEED: f32 = 1.25;
/// Unit weights for how fire is spread: proportional to count x supply.
pub const STATIC_WEIGHT: f32 = 2.0;
/// The order in which undefended structures fall (statics fight as combatants).
pub const KILL_ORDER: [usize; 10] = [
    SUPPLY_DEPOT,
    EXTRACTOR,
    EVOLUTION_CHAMBER,
    BANELING_NEST,
    ROACH_WARREN,
    HYDRALISK_DEN,
    SPIRE,
    ULTRALISK_CAVERN,
    SPAWNING_POOL,
    HATCHERY,
];

/// Resource value of a unit (minerals + gas).
pub fn unit_value(u: usize) -> f32 {
    UNITS[u].minerals + UNITS[u].gas
}

/// The action's name, for logs and docs.
pub fn action_name(a: u32) -> &'static str {
    const NAMES: [&str; N_ACTIONS as usize] = [
        "no_op",
        "build_worker",
        "expand",
        "build_extractor",
        "build_supply_depot",
        "build_spawning_pool",
        "build_baneling_nest",
        "build_roach_warren",
        "build_hydralisk_den",
        "build_spire",
        "build_ultralisk_cavern",
        "build_evolution_chamber",
        "build_spine_crawler",
        "build_spore_crawler",
        "train_zergling",
        "train_baneling",
        "train_roach",
        "train_hydralisk",
        "train_mutalisk",
        "train_ultralisk",
        "train_queen",
        "research_lair",
        "research_zergling_speed",
        "research_melee_attack",
        "research_ranged_attack",
        "research_carapace",
        "attack",
        "defend",
        "retreat",
        "scout",
    ];
    NAMES.get(a as usize).copied().unwrap_or("invalid")
}

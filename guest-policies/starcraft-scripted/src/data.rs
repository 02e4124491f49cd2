//! Type indices, action indices and the supply numbers the strategies read. The `starcraft`
//! game re-exports these from its `data` module: this is their one definition.

/// Number of army unit types.
pub const NU: usize = 7;
/// Number of structure types.
pub const NS: usize = 12;
/// Number of research lines.
pub const NR: usize = 5;

pub const ZERGLING: usize = 0;
pub const BANELING: usize = 1;
pub const ROACH: usize = 2;
pub const HYDRALISK: usize = 3;
pub const MUTALISK: usize = 4;
pub const ULTRALISK: usize = 5;
pub const QUEEN: usize = 6;

pub const HATCHERY: usize = 0;
pub const EXTRACTOR: usize = 1;
pub const SUPPLY_DEPOT: usize = 2;
pub const SPAWNING_POOL: usize = 3;
pub const BANELING_NEST: usize = 4;
pub const ROACH_WARREN: usize = 5;
pub const HYDRALISK_DEN: usize = 6;
pub const SPIRE: usize = 7;
pub const ULTRALISK_CAVERN: usize = 8;
pub const EVOLUTION_CHAMBER: usize = 9;
pub const SPINE_CRAWLER: usize = 10;
pub const SPORE_CRAWLER: usize = 11;

pub const LAIR: usize = 0;
pub const ZERGLING_SPEED: usize = 1;
pub const MELEE_ATTACK: usize = 2;
pub const RANGED_ATTACK: usize = 3;
pub const CARAPACE: usize = 4;

// Actions.
pub const A_NOOP: u32 = 0;
pub const A_WORKER: u32 = 1;
/// `A_BUILD + s` builds structure `s` (`A_BUILD + HATCHERY` is "expand").
pub const A_BUILD: u32 = 2;
pub const A_EXPAND: u32 = A_BUILD + HATCHERY as u32;
/// `A_TRAIN + u` trains unit `u`.
pub const A_TRAIN: u32 = A_BUILD + NS as u32; // 14
/// `A_RESEARCH + r` starts research `r`.
pub const A_RESEARCH: u32 = A_TRAIN + NU as u32; // 21
pub const A_ATTACK: u32 = A_RESEARCH + NR as u32; // 26
pub const A_DEFEND: u32 = A_ATTACK + 1;
pub const A_RETREAT: u32 = A_ATTACK + 2;
pub const A_SCOUT: u32 = A_ATTACK + 3;
/// Number of discrete actions.
pub const N_ACTIONS: u32 = A_SCOUT + 1; // 30

// Supply.
pub const SUPPLY_DEPOT_GIVES: f32 = 8.0;
pub const SUPPLY_MAX: f32 = 200.0;
/// Supply per unit of each army unit type. The game's `UNITS` table holds the same numbers
/// (its test `unit_supply_matches_the_scripted_table` checks they agree).
pub const UNIT_SUPPLY: [f32; NU] = [0.5, 0.5, 2.0, 2.0, 2.0, 6.0, 2.0];

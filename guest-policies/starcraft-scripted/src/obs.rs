//! The observation layout: offsets and scales. The `starcraft` game re-exports these from its
//! `obs` module (whose writer fills the vector): this is their one definition.

use crate::data::{N_ACTIONS, NR, NS, NU};

/// Scale of counts (units, workers, supply): the observation holds `count / COUNT_SCALE`.
pub const COUNT_SCALE: f32 = 10.0;
/// Scale of resources and army values: `minerals / RES_SCALE`.
pub const RES_SCALE: f32 = 100.0;
/// Scale of times and ages in seconds.
pub const TIME_SCALE: f32 = 100.0;

pub const O_TIME: usize = 0;
pub const O_MINERALS: usize = 1;
pub const O_GAS: usize = 2;
pub const O_SUPPLY: usize = 3;
pub const O_SUPPLY_CAP: usize = 4;
pub const O_WORKERS: usize = 5;
pub const O_LARVA: usize = 6;
pub const O_MINERAL_RATE: usize = 7;
pub const O_GAS_RATE: usize = 8;
/// Complete structures by type (raw counts).
pub const O_STRUCTS: usize = 9;
/// Structures under construction by type (raw counts).
pub const O_BUILDING: usize = O_STRUCTS + NS; // 21
/// Army units at home by type.
pub const O_HOME: usize = O_BUILDING + NS; // 33
/// Army units in the field army by type.
pub const O_FIELD: usize = O_HOME + NU; // 40
/// Units in production by type, then workers in production.
pub const O_TRAINING: usize = O_FIELD + NU; // 47
/// Research levels.
pub const O_RESEARCH: usize = O_TRAINING + NU + 1; // 55
/// Research in progress (0/1).
pub const O_RESEARCHING: usize = O_RESEARCH + NR; // 60
pub const O_FIELD_POS: usize = O_RESEARCHING + NR; // 65
pub const O_MODE_ATTACK: usize = O_FIELD_POS + 1; // 66
pub const O_MODE_DEFEND: usize = O_FIELD_POS + 2;
pub const O_MODE_RETREAT: usize = O_FIELD_POS + 3;
pub const O_ENGAGED: usize = O_FIELD_POS + 4; // 69
pub const O_UNDER_ATTACK: usize = O_FIELD_POS + 5; // 70
pub const O_HOME_VALUE: usize = O_FIELD_POS + 6; // 71
pub const O_FIELD_VALUE: usize = O_FIELD_POS + 7; // 72
pub const O_SCOUT_OUT: usize = O_FIELD_POS + 8; // 73
pub const O_DIST: usize = O_FIELD_POS + 9; // 74
/// Enemy structures (complete or building) at the last look at its base.
pub const O_E_STRUCTS: usize = O_DIST + 1; // 75
/// Enemy units at home at the last look at its base.
pub const O_E_HOME: usize = O_E_STRUCTS + NS; // 87
pub const O_E_WORKERS: usize = O_E_HOME + NU; // 94
pub const O_E_BASE_AGE: usize = O_E_WORKERS + 1; // 95
/// The enemy field army when last seen.
pub const O_E_FIELD: usize = O_E_BASE_AGE + 1; // 96
pub const O_E_FIELD_POS: usize = O_E_FIELD + NU; // 103
pub const O_E_FIELD_AGE: usize = O_E_FIELD_POS + 1; // 104
pub const O_E_FIELD_VISIBLE: usize = O_E_FIELD_POS + 2; // 105
pub const O_E_ARMY_VALUE: usize = O_E_FIELD_POS + 3; // 106
/// The legal-action mask, one 0/1 per action.
pub const O_MASK: usize = O_E_ARMY_VALUE + 1; // 107
/// Length of the observation.
pub const OBS_SIZE: usize = O_MASK + N_ACTIONS as usize; // 137

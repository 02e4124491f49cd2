//! The observation vector: layout constants and the writer. See the module docs for the table.

use super::data::*;
use super::sim::{Mode, Sim};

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

fn b(x: bool) -> f32 {
    if x { 1.0 } else { 0.0 }
}

/// Writes player `p`'s observation into `out` (length at least [`OBS_SIZE`]).
pub fn write_obs(sim: &Sim, p: usize, out: &mut [f32]) {
    let out = &mut out[..OBS_SIZE];
    let s = &sim.sides[p];
    let now = sim.frame;
    out[O_TIME] = sim.seconds() / TIME_SCALE;
    out[O_MINERALS] = s.minerals / RES_SCALE;
    out[O_GAS] = s.gas / RES_SCALE;
    out[O_SUPPLY] = s.supply_used / COUNT_SCALE;
    out[O_SUPPLY_CAP] = s.supply_cap / COUNT_SCALE;
    out[O_WORKERS] = (s.workers + u16::from(s.scout > 0)) as f32 / COUNT_SCALE;
    out[O_LARVA] = s.larva.floor();
    out[O_MINERAL_RATE] = s.mineral_rate / COUNT_SCALE;
    out[O_GAS_RATE] = s.gas_rate / COUNT_SCALE;
    for k in 0..NS {
        out[O_STRUCTS + k] = s.structs[k] as f32;
        out[O_BUILDING + k] = s.building[k] as f32;
        out[O_E_STRUCTS + k] = s.intel.structs[k] as f32;
    }
    for u in 0..NU {
        out[O_HOME + u] = s.home.n[u] as f32 / COUNT_SCALE;
        out[O_FIELD + u] = s.field.n[u] as f32 / COUNT_SCALE;
        out[O_E_HOME + u] = s.intel.home[u] as f32 / COUNT_SCALE;
        out[O_E_FIELD + u] = s.intel.field[u] as f32 / COUNT_SCALE;
    }
    for k in 0..=NU {
        out[O_TRAINING + k] = s.training[k] as f32 / COUNT_SCALE;
    }
    for r in 0..NR {
        out[O_RESEARCH + r] = s.research[r] as f32;
        out[O_RESEARCHING + r] = b(s.researching(r));
    }
    out[O_FIELD_POS] = s.field_x / sim.dist;
    let has_field = !s.field.is_empty();
    out[O_MODE_ATTACK] = b(has_field && s.mode == Mode::Attack);
    out[O_MODE_DEFEND] = b(has_field && s.mode == Mode::Defend);
    out[O_MODE_RETREAT] = b(has_field && s.mode == Mode::Retreat);
    out[O_ENGAGED] = b(s.engaged);
    out[O_UNDER_ATTACK] = b(s.under_attack);
    out[O_HOME_VALUE] = s.home.value() / RES_SCALE / COUNT_SCALE;
    out[O_FIELD_VALUE] = s.field.value() / RES_SCALE / COUNT_SCALE;
    out[O_SCOUT_OUT] = b(s.scout > 0);
    out[O_DIST] = sim.dist / RES_SCALE;
    out[O_E_WORKERS] = s.intel.workers as f32 / COUNT_SCALE;
    out[O_E_BASE_AGE] =
        now.saturating_sub(s.intel.base_seen) as f32 / FRAMES_PER_SECOND / TIME_SCALE;
    out[O_E_FIELD_POS] = s.intel.field_pos;
    out[O_E_FIELD_AGE] =
        now.saturating_sub(s.intel.field_seen) as f32 / FRAMES_PER_SECOND / TIME_SCALE;
    out[O_E_FIELD_VISIBLE] = b(s.intel.field_visible);
    let mut ev = 0.0;
    for u in 0..NU {
        ev += (s.intel.home[u] as f32 + s.intel.field[u] as f32) * unit_value(u);
    }
    out[O_E_ARMY_VALUE] = ev / RES_SCALE / COUNT_SCALE;
    let mask = s.legal_mask();
    for a in 0..N_ACTIONS as usize {
        out[O_MASK + a] = b(mask & (1 << a) != 0);
    }
}

//! The observation vector: layout constants and the writer. See the module docs for the table.

use super::data::*;
use super::sim::{Mode, Sim};

// The offsets and scales: defined in the crate the scripted guests share with this game, so
// the writer below and every reader agree.
pub use patrol_starcraft_scripted::obs::*;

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
    let mask = sim.legal_mask(p);
    for a in 0..N_ACTIONS as usize {
        out[O_MASK + a] = b(mask & (1 << a) != 0);
    }
}

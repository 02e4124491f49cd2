//! The simulator: state, actions, economy, production, movement, combat and fog of war.
//!
//! Everything lives in fixed-size arrays; a step allocates nothing.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::data::*;
use crate::Outcome;

/// Structures under construction at once, per player.
pub const MAX_BUILDS: usize = 16;
/// Units (eggs) in production at once, per player.
pub const MAX_EGGS: usize = 48;
/// Marks "no research in progress".
const IDLE: u32 = u32::MAX;

/// A group of army units: counts and the damage carried by the front unit of each type.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Group {
    pub n: [u16; NU],
    pub dmg: [f32; NU],
}

impl Group {
    pub fn is_empty(&self) -> bool {
        self.n.iter().all(|&c| c == 0)
    }

    /// Whether it holds a unit other than queens (queens never leave home).
    pub fn has_mobile(&self) -> bool {
        self.n[..QUEEN].iter().any(|&c| c > 0)
    }

    pub fn supply(&self) -> f32 {
        (0..NU).map(|u| self.n[u] as f32 * UNITS[u].supply).sum()
    }

    pub fn value(&self) -> f32 {
        (0..NU).map(|u| self.n[u] as f32 * unit_value(u)).sum()
    }

    /// The speed of its slowest unit.
    pub fn speed(&self, fast_lings: bool) -> f32 {
        let mut s = f32::INFINITY;
        for u in 0..NU {
            if self.n[u] > 0 {
                let v = if u == ZERGLING && fast_lings {
                    ZERGLING_FAST
                } else {
                    UNITS[u].speed
                };
                s = s.min(v);
            }
        }
        if s.is_finite() { s } else { 0.0 }
    }

    fn add(&mut self, u: usize, k: u16) {
        self.n[u] = self.n[u].saturating_add(k);
    }
}

/// What the field army has been told to do.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Mode {
    /// Walk home and hold there; keep fighting while in contact.
    #[default]
    Defend,
    /// Advance to the enemy base and fight whatever is met.
    Attack,
    /// Disengage and walk home faster, taking one volley of pursuit fire.
    Retreat,
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Build {
    kind: u8,
    finish: u32,
    dmg: f32,
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Egg {
    /// A unit type, or `NU` for a worker.
    kind: u8,
    finish: u32,
}

/// What a player last saw of the opponent.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Intel {
    /// Structures (complete or building) at the last look at the base.
    pub structs: [u8; NS],
    /// Army units at home at the last look at the base.
    pub home: [u16; NU],
    pub workers: u16,
    /// Frame of the last look at the base.
    pub base_seen: u32,
    /// The field army when last seen.
    pub field: [u16; NU],
    /// Its position then, as the fraction of the way to *this* player's base.
    pub field_pos: f32,
    pub field_seen: u32,
    /// Whether the field army is in sight now.
    pub field_visible: bool,
}

/// One player's side of the state.
#[derive(Clone, Debug, PartialEq)]
pub struct Side {
    pub minerals: f32,
    pub gas: f32,
    /// Workers at home (the scouting worker is not counted here).
    pub workers: u16,
    worker_dmg: f32,
    pub larva: f32,
    /// Complete structures by type.
    pub structs: [u8; NS],
    struct_dmg: [f32; NS],
    /// Structures under construction by type.
    pub building: [u8; NS],
    builds: [Build; MAX_BUILDS],
    n_builds: usize,
    /// Units in production by type (workers at index `NU`).
    pub training: [u16; NU + 1],
    eggs: [Egg; MAX_EGGS],
    n_eggs: usize,
    pub research: [u8; NR],
    research_finish: [u32; NR],
    pub home: Group,
    pub field: Group,
    /// Distance walked from the own base, in map units (0..=dist).
    pub field_x: f32,
    pub mode: Mode,
    /// The field army is retreating out of a fight and cannot be engaged.
    pub disengaged: bool,
    /// The field army fought this step.
    pub engaged: bool,
    engaged_kind: u8,
    /// Enemy units fought at this side's base this step.
    pub under_attack: bool,
    pursued: bool,
    pub supply_used: f32,
    pub supply_cap: f32,
    pub mineral_rate: f32,
    pub gas_rate: f32,
    /// 0: no scout, 1: on its way, 2: coming back.
    pub scout: u8,
    scout_t: u32,
    pub intel: Intel,
}

impl Side {
    fn new(minerals: f32) -> Self {
        let mut s = Side {
            minerals,
            gas: 0.0,
            workers: 12,
            worker_dmg: 0.0,
            larva: 3.0,
            structs: [0; NS],
            struct_dmg: [0.0; NS],
            building: [0; NS],
            builds: [Build::default(); MAX_BUILDS],
            n_builds: 0,
            training: [0; NU + 1],
            eggs: [Egg::default(); MAX_EGGS],
            n_eggs: 0,
            research: [0; NR],
            research_finish: [IDLE; NR],
            home: Group::default(),
            field: Group::default(),
            field_x: 0.0,
            mode: Mode::Defend,
            disengaged: false,
            engaged: false,
            engaged_kind: 0,
            under_attack: false,
            pursued: false,
            supply_used: 12.0,
            supply_cap: 0.0,
            mineral_rate: 0.0,
            gas_rate: 0.0,
            scout: 0,
            scout_t: 0,
            intel: Intel::default(),
        };
        s.structs[HATCHERY] = 1;
        s.structs[SUPPLY_DEPOT] = 1;
        s.update_cap();
        s
    }

    fn update_cap(&mut self) {
        self.supply_cap = (self.structs[HATCHERY] as f32 * SUPPLY_HATCHERY
            + self.structs[SUPPLY_DEPOT] as f32 * SUPPLY_DEPOT_GIVES)
            .min(SUPPLY_MAX);
    }

    /// Structures complete or building.
    pub fn total_structs(&self) -> u32 {
        self.structs.iter().map(|&c| c as u32).sum::<u32>() + self.n_builds as u32
    }

    /// Whether research `r` is in progress.
    pub fn researching(&self, r: usize) -> bool {
        self.research_finish[r] != IDLE
    }

    pub fn has(&self, s: usize) -> bool {
        self.structs[s] > 0
    }

    fn afford(&self, m: f32, g: f32) -> bool {
        self.minerals >= m && self.gas >= g
    }

    fn supply_ok(&self, s: f32) -> bool {
        self.supply_used + s <= self.supply_cap
    }

    /// Whether action `a` is legal now.
    pub fn legal(&self, a: u32) -> bool {
        match a {
            A_NOOP => true,
            A_WORKER => {
                self.larva >= 1.0
                    && self.minerals >= WORKER_MINERALS
                    && self.supply_ok(1.0)
                    && self.n_eggs < MAX_EGGS
                    && self.workers + self.training[NU] + u16::from(self.scout > 0) < MAX_WORKERS
            }
            a if (A_BUILD..A_TRAIN).contains(&a) => {
                let s = (a - A_BUILD) as usize;
                let t = &STRUCTS[s];
                let total = self.structs[s] + self.building[s];
                let max = match s {
                    EXTRACTOR => (GEYSERS_PER_BASE * self.structs[HATCHERY]).min(t.max),
                    _ => t.max,
                };
                self.afford(t.minerals, t.gas)
                    && (t.requires == NONE || self.has(t.requires))
                    && (!t.needs_lair || self.research[LAIR] > 0)
                    && total < max
                    && (!t.uses_worker || self.workers > 0)
                    && self.n_builds < MAX_BUILDS
                    && (s != HATCHERY || self.workers > 0)
            }
            a if (A_TRAIN..A_RESEARCH).contains(&a) => {
                let u = (a - A_TRAIN) as usize;
                let t = &UNITS[u];
                let sup = t.supply * t.batch as f32;
                let slot = if u == QUEEN {
                    (self.training[QUEEN] as u8) < self.structs[HATCHERY]
                } else {
                    self.larva >= 1.0
                };
                slot && self.has(t.requires)
                    && self.afford(t.minerals * t.batch as f32, t.gas * t.batch as f32)
                    && self.supply_ok(sup)
                    && self.n_eggs < MAX_EGGS
            }
            a if (A_RESEARCH..A_ATTACK).contains(&a) => {
                let r = (a - A_RESEARCH) as usize;
                let t = &RESEARCH[r];
                let lvl = self.research[r];
                if lvl >= t.max_level || self.research_finish[r] != IDLE {
                    return false;
                }
                let (m, g, _) = t.levels[lvl as usize];
                self.afford(m, g)
                    && self.has(t.requires)
                    && (lvl == 0 || self.research[LAIR] > 0)
                    && (r != LAIR || self.has(HATCHERY))
            }
            A_ATTACK => {
                (self.home.has_mobile() && !self.engaged)
                    || (!self.field.is_empty() && self.mode != Mode::Attack)
            }
            A_DEFEND => !self.field.is_empty() && self.mode != Mode::Defend,
            A_RETREAT => !self.field.is_empty() && self.mode != Mode::Retreat,
            A_SCOUT => self.scout == 0 && self.workers > 0,
            _ => false,
        }
    }

    /// The legal actions as a bit mask (bit `a` set when action `a` is legal).
    pub fn legal_mask(&self) -> u32 {
        let mut m = 1u32 << A_NOOP;
        let eggs_ok = self.n_eggs < MAX_EGGS;
        let larva = self.larva >= 1.0;
        let room = self.supply_cap - self.supply_used;
        if larva
            && eggs_ok
            && self.minerals >= WORKER_MINERALS
            && room >= 1.0
            && self.workers + self.training[NU] + u16::from(self.scout > 0) < MAX_WORKERS
        {
            m |= 1 << A_WORKER;
        }
        if self.n_builds < MAX_BUILDS {
            let lair = self.research[LAIR] > 0;
            let has_worker = self.workers > 0;
            for (s, t) in STRUCTS.iter().enumerate() {
                let max = if s == EXTRACTOR {
                    (GEYSERS_PER_BASE * self.structs[HATCHERY]).min(t.max)
                } else {
                    t.max
                };
                if self.minerals >= t.minerals
                    && self.gas >= t.gas
                    && (t.requires == NONE || self.structs[t.requires] > 0)
                    && (!t.needs_lair || lair)
                    && self.structs[s] + self.building[s] < max
                    && (!t.uses_worker || has_worker)
                {
                    m |= 1 << (A_BUILD + s as u32);
                }
            }
        }
        if eggs_ok {
            for (u, t) in UNITS.iter().enumerate() {
                let b = t.batch as f32;
                let slot = if u == QUEEN {
                    (self.training[QUEEN] as u8) < self.structs[HATCHERY]
                } else {
                    larva
                };
                if slot
                    && self.structs[t.requires] > 0
                    && self.minerals >= t.minerals * b
                    && self.gas >= t.gas * b
                    && room >= t.supply * b
                {
                    m |= 1 << (A_TRAIN + u as u32);
                }
            }
        }
        for r in 0..NR {
            if self.legal(A_RESEARCH + r as u32) {
                m |= 1 << (A_RESEARCH + r as u32);
            }
        }
        for a in A_ATTACK..N_ACTIONS {
            if self.legal(a) {
                m |= 1 << a;
            }
        }
        m
    }

    fn push_egg(&mut self, kind: usize, finish: u32) {
        self.eggs[self.n_eggs] = Egg {
            kind: kind as u8,
            finish,
        };
        self.n_eggs += 1;
        self.training[kind] += 1;
    }

    fn kill_workers(&mut self, dmg: f32) -> f32 {
        if self.workers == 0 {
            return dmg;
        }
        self.worker_dmg += dmg;
        let k = ((self.worker_dmg / WORKER_HP) as u16).min(self.workers);
        self.workers -= k;
        self.worker_dmg -= k as f32 * WORKER_HP;
        self.supply_used -= k as f32;
        if self.workers == 0 {
            let over = self.worker_dmg.max(0.0);
            self.worker_dmg = 0.0;
            over
        } else {
            0.0
        }
    }

    /// Damages structures in kill order (buildings under construction first); returns the
    /// number destroyed by type in `lost`.
    fn damage_structures(&mut self, mut dmg: f32, lost: &mut [u8; NS]) {
        'done: {
            while dmg > 0.0 && self.n_builds > 0 {
                let i = self.n_builds - 1;
                let kind = self.builds[i].kind as usize;
                let hp = STRUCTS[kind].hp * 0.5 - self.builds[i].dmg;
                if dmg >= hp {
                    dmg -= hp;
                    self.n_builds -= 1;
                    self.building[kind] -= 1;
                    lost[kind] += 1;
                } else {
                    self.builds[i].dmg += dmg;
                    break 'done;
                }
            }
            for &s in KILL_ORDER.iter() {
                while dmg > 0.0 && self.structs[s] > 0 {
                    let hp = STRUCTS[s].hp - self.struct_dmg[s];
                    if dmg >= hp {
                        dmg -= hp;
                        self.structs[s] -= 1;
                        self.struct_dmg[s] = 0.0;
                        lost[s] += 1;
                    } else {
                        self.struct_dmg[s] += dmg;
                        break 'done;
                    }
                }
            }
        }
        self.update_cap();
        self.larva = self.larva.min(LARVA_CAP * self.structs[HATCHERY] as f32);
    }
}

/// Applies `dmg` to combatant `t` of a group (or static defence) with `n` alive and `carried`
/// damage; returns the number killed.
fn take_damage(n: &mut u16, carried: &mut f32, hp: f32, dmg: f32) -> u16 {
    if *n == 0 || dmg <= 0.0 {
        return 0;
    }
    *carried += dmg;
    let k = ((*carried / hp) as u32).min(*n as u32) as u16;
    *n -= k;
    *carried -= k as f32 * hp;
    if *n == 0 {
        *carried = 0.0;
    }
    k
}

/// A damage table: attacker combatant x target combatant, damage per second.
pub type DpsMatrix = [[f32; NC]; NC];

struct Tables {
    /// By `[melee][ranged][carapace]`.
    dps: [[[DpsMatrix; 3]; 3]; 3],
    /// Damage per second against structures, by `[melee][ranged]`.
    sdps: [[[f32; NU]; 3]; 3],
}

fn tables() -> &'static Tables {
    static T: std::sync::OnceLock<Box<Tables>> = std::sync::OnceLock::new();
    T.get_or_init(|| {
        let mut t = Box::new(Tables {
            dps: [[[[[0.0; NC]; NC]; 3]; 3]; 3],
            sdps: [[[0.0; NU]; 3]; 3],
        });
        for m in 0..3u8 {
            for r in 0..3u8 {
                for c in 0..3u8 {
                    t.dps[m as usize][r as usize][c as usize] = dps_matrix(m, r, c);
                }
                for a in 0..NU {
                    t.sdps[m as usize][r as usize][a] = structure_dps(a, m, r);
                }
            }
        }
        t
    })
}

/// Per-second damage of each of the attacker's combatants against each of the defender's,
/// given the attacker's attack levels and the defender's carapace level.
pub fn dps_matrix(melee: u8, ranged: u8, carapace: u8) -> [[f32; NC]; NC] {
    let mut m = [[0.0; NC]; NC];
    for (a, row) in m.iter_mut().enumerate() {
        for (t, cell) in row.iter_mut().enumerate() {
            *cell = dps(a, t, melee, ranged, carapace);
        }
    }
    m
}

/// Target properties: (hp, armour, light, armoured, air).
fn target_body(t: usize, carapace: u8) -> (f32, f32, bool, bool, bool) {
    if t < NU {
        let u = &UNITS[t];
        (u.hp, u.armour + carapace as f32, u.light, u.armoured, u.air)
    } else {
        let s = STATIC_DEFENCE[t - NU];
        (s.0, s.1, false, true, false)
    }
}

fn dps(a: usize, t: usize, melee: u8, ranged: u8, carapace: u8) -> f32 {
    let (_, armour, light, armoured, air) = target_body(t, carapace);
    let (base, bonus_l, bonus_a, cd, splash, up) = if a < NU {
        let u = &UNITS[a];
        let lvl = match u.upgrade {
            Upgrade::Melee => melee,
            Upgrade::Ranged => ranged,
        };
        let base = if air { u.dmg_air } else { u.dmg_ground };
        (
            base,
            u.bonus_light,
            u.bonus_armoured,
            u.cooldown,
            if air { 1.0 } else { u.splash },
            lvl as f32 * u.upgrade_step,
        )
    } else {
        let s = STATIC_DEFENCE[a - NU];
        let base = if air { s.3 } else { s.2 };
        (base, 0.0, s.4, s.5, 1.0, 0.0)
    };
    if base <= 0.0 {
        return 0.0;
    }
    let mut hit = base + up;
    if light {
        hit += bonus_l;
    }
    if armoured {
        hit += bonus_a;
    }
    let hit = (hit - armour).max(0.5);
    // Mutalisk bounces hit air too.
    let splash = if a == MUTALISK {
        UNITS[a].splash
    } else {
        splash
    };
    hit / cd * splash
}

/// Damage per second of each attacker against structures (armoured, armour 1) and workers.
fn structure_dps(a: usize, melee: u8, ranged: u8) -> f32 {
    if a >= NU {
        return 0.0;
    }
    let u = &UNITS[a];
    if u.dmg_ground <= 0.0 {
        return 0.0;
    }
    let lvl = match u.upgrade {
        Upgrade::Melee => melee,
        Upgrade::Ranged => ranged,
    };
    let hit = (u.dmg_ground + lvl as f32 * u.upgrade_step + u.bonus_armoured - 1.0).max(0.5);
    hit / u.cooldown
}

fn weight(t: usize) -> f32 {
    if t < NU {
        UNITS[t].supply
    } else {
        STATIC_WEIGHT
    }
}

/// The damage `src` deals to `tgt` in `dt` seconds: per target kind into `out`, and returns
/// the damage of units that had nothing to shoot at (used against structures in a siege).
fn volley(
    src: &[f32; NC],
    dps: &[[f32; NC]; NC],
    sdps: &[f32; NU],
    tgt: &[f32; NC],
    mult: f32,
    dt: f32,
    out: &mut [f32; NC],
) -> f32 {
    let mut spare = 0.0;
    for a in 0..NC {
        let na = src[a];
        if na <= 0.0 {
            continue;
        }
        let row = &dps[a];
        let mut w = 0.0;
        for t in 0..NC {
            if row[t] > 0.0 && tgt[t] > 0.0 {
                w += tgt[t] * weight(t);
            }
        }
        if w > 0.0 {
            let k = na * mult * dt / w;
            for t in 0..NC {
                if row[t] > 0.0 && tgt[t] > 0.0 {
                    out[t] += k * row[t] * tgt[t] * weight(t);
                }
            }
        } else if a < NU {
            spare += na * sdps[a] * mult * dt;
        }
    }
    spare
}

/// An event of the last step, for replays.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Event {
    Attack(u8),
    Defend(u8),
    Retreat(u8),
    Expand(u8),
    Scout(u8),
    ScoutDied(u8),
    Battle,
    /// Player `.0` attacks the other's base.
    Siege(u8),
    /// Player `.0` lost a structure of type `.1`.
    Lost(u8, u8),
    /// Player `.0` finished research `.1`.
    Researched(u8, u8),
    /// Player `.0` finished a structure of type `.1`.
    Built(u8, u8),
}

const MAX_EVENTS: usize = 32;

/// What [`Sim::step_in_place`] returns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepInfo {
    pub rewards: [f32; 2],
    pub done: bool,
    pub outcome: Option<Outcome>,
}

/// The whole game state.
#[derive(Clone, Debug, PartialEq)]
pub struct Sim {
    pub frame: u32,
    pub steps: u32,
    pub step_mul: u32,
    pub max_steps: u32,
    pub fog: bool,
    /// Map distance between the two bases, in map units.
    pub dist: f32,
    pub sides: [Side; 2],
    pub done: bool,
    pub outcome: Option<Outcome>,
    events: [Event; MAX_EVENTS],
    n_events: usize,
    was_contact: bool,
    /// The legal-action masks, refreshed after every step.
    masks: [u32; 2],
}

impl Sim {
    pub fn new(step_mul: u32, max_steps: u32, fog: bool, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5c2_0001);
        let dist = 130.0 + rng.random_range(0..=40) as f32;
        let m1 = 50.0 + rng.random_range(0..=25) as f32;
        let m2 = 50.0 + rng.random_range(0..=25) as f32;
        let mut sim = Sim {
            frame: 0,
            steps: 0,
            // Clamped as `StarCraft::new` documents, so `frame` (u32 loops) cannot overflow.
            step_mul: step_mul.clamp(1, super::MAX_STEP_MUL),
            max_steps: max_steps.clamp(1, crate::Limits::DEFAULT.max_episode_steps),
            fog,
            dist,
            sides: [Side::new(m1), Side::new(m2)],
            done: false,
            outcome: None,
            events: [Event::Battle; MAX_EVENTS],
            n_events: 0,
            was_contact: false,
            masks: [0; 2],
        };
        for p in 0..2 {
            let q = 1 - p;
            let seen = sim.sides[q].clone();
            sim.sides[p].intel = Intel {
                structs: seen.structs,
                home: seen.home.n,
                workers: seen.workers,
                base_seen: 0,
                field: [0; NU],
                field_pos: 0.0,
                field_seen: 0,
                field_visible: false,
            };
        }
        sim.refresh_masks();
        sim
    }

    /// Checks the internal bookkeeping (for tests): supply, counters and finite resources.
    pub fn check_invariants(&self) -> Result<(), String> {
        for (p, s) in self.sides.iter().enumerate() {
            let mut supply = s.workers as f32 + f32::from(u8::from(s.scout > 0));
            supply += s.home.supply() + s.field.supply();
            let mut training = [0u16; NU + 1];
            for e in &s.eggs[..s.n_eggs] {
                let k = e.kind as usize;
                training[k] += 1;
                supply += if k == NU {
                    1.0
                } else {
                    UNITS[k].supply * UNITS[k].batch as f32
                };
            }
            let mut building = [0u8; NS];
            for b in &s.builds[..s.n_builds] {
                building[b.kind as usize] += 1;
            }
            let checks = [
                ((supply - s.supply_used).abs() < 1e-3, "supply used"),
                (training == s.training, "units in training"),
                (building == s.building, "structures building"),
                (s.minerals >= 0.0 && s.minerals.is_finite(), "minerals"),
                (s.gas >= 0.0 && s.gas.is_finite(), "gas"),
                (s.larva >= 0.0 && s.larva <= LARVA_CAP * 4.0, "larva"),
                (s.supply_cap <= SUPPLY_MAX, "supply cap"),
                (s.field_x >= 0.0 && s.field_x <= self.dist, "field position"),
                (
                    s.structs[HATCHERY] + s.building[HATCHERY] <= MAX_BASES,
                    "bases",
                ),
                (
                    !s.field.is_empty() || s.field.dmg.iter().all(|&d| d == 0.0),
                    "field damage",
                ),
                (s.field.n[QUEEN] == 0, "queens stay home"),
            ];
            for (ok, what) in checks {
                if !ok {
                    return Err(format!("player {}: {what} is inconsistent: {s:?}", p + 1));
                }
            }
            if self.masks[p] != s.legal_mask() {
                return Err(format!("player {}: the cached mask is stale", p + 1));
            }
            for a in 0..N_ACTIONS {
                if s.legal(a) != (s.legal_mask() >> a & 1 == 1) {
                    return Err(format!(
                        "player {}: mask and legal() disagree on {a}",
                        p + 1
                    ));
                }
            }
        }
        Ok(())
    }

    /// Game seconds elapsed.
    pub fn seconds(&self) -> f32 {
        self.frame as f32 / FRAMES_PER_SECOND
    }

    /// The events of the last step.
    pub fn events(&self) -> &[Event] {
        &self.events[..self.n_events]
    }

    fn event(&mut self, e: Event) {
        if self.n_events < MAX_EVENTS {
            self.events[self.n_events] = e;
            self.n_events += 1;
        }
    }

    /// The legal-action bit mask of player `p` (0 or 1), as of the last step or reset.
    /// (Call [`Sim::refresh_masks`] after editing a side by hand.)
    pub fn legal_mask(&self, p: usize) -> u32 {
        self.masks[p]
    }

    /// Recomputes the legal-action masks.
    pub fn refresh_masks(&mut self) {
        self.masks = [self.sides[0].legal_mask(), self.sides[1].legal_mask()];
    }

    /// Applies one action; an illegal action is a no-op. Returns whether it was applied.
    fn apply(&mut self, p: usize, a: u32) -> bool {
        let now = self.frame;
        let dist = self.dist;
        let s = &mut self.sides[p];
        if !s.legal(a) || a == A_NOOP {
            return false;
        }
        let frames = |secs: f32| now + (secs * FRAMES_PER_SECOND) as u32;
        match a {
            A_WORKER => {
                s.larva -= 1.0;
                s.minerals -= WORKER_MINERALS;
                s.supply_used += 1.0;
                s.push_egg(NU, frames(WORKER_BUILD_S));
            }
            a if (A_BUILD..A_TRAIN).contains(&a) => {
                let k = (a - A_BUILD) as usize;
                let t = &STRUCTS[k];
                s.minerals -= t.minerals;
                s.gas -= t.gas;
                if t.uses_worker {
                    s.workers -= 1;
                    s.supply_used -= 1.0;
                }
                s.builds[s.n_builds] = Build {
                    kind: k as u8,
                    finish: frames(t.build_s),
                    dmg: 0.0,
                };
                s.n_builds += 1;
                s.building[k] += 1;
                if k == HATCHERY {
                    self.event(Event::Expand(p as u8));
                }
            }
            a if (A_TRAIN..A_RESEARCH).contains(&a) => {
                let u = (a - A_TRAIN) as usize;
                let t = &UNITS[u];
                let b = t.batch as f32;
                s.minerals -= t.minerals * b;
                s.gas -= t.gas * b;
                s.supply_used += t.supply * b;
                if u != QUEEN {
                    s.larva -= 1.0;
                }
                s.push_egg(u, frames(t.build_s));
            }
            a if (A_RESEARCH..A_ATTACK).contains(&a) => {
                let r = (a - A_RESEARCH) as usize;
                let (m, g, secs) = RESEARCH[r].levels[s.research[r] as usize];
                s.minerals -= m;
                s.gas -= g;
                s.research_finish[r] = frames(secs);
            }
            A_ATTACK => {
                if s.home.has_mobile() && !s.engaged {
                    let hs = s.home.supply() - s.home.n[QUEEN] as f32 * UNITS[QUEEN].supply;
                    let fs = s.field.supply();
                    s.field_x = if fs + hs > 0.0 {
                        s.field_x * fs / (fs + hs)
                    } else {
                        0.0
                    };
                    for u in 0..QUEEN {
                        s.field.n[u] += s.home.n[u];
                        s.field.dmg[u] += s.home.dmg[u];
                        s.home.n[u] = 0;
                        s.home.dmg[u] = 0.0;
                        // Keep the carried damage below one unit's hp.
                        let hp = UNITS[u].hp;
                        if s.field.dmg[u] >= hp {
                            s.field.dmg[u] -= hp;
                        }
                    }
                }
                s.mode = Mode::Attack;
                s.disengaged = false;
                self.event(Event::Attack(p as u8));
            }
            A_DEFEND => {
                s.mode = Mode::Defend;
                self.event(Event::Defend(p as u8));
            }
            A_RETREAT => {
                s.mode = Mode::Retreat;
                if s.engaged {
                    s.pursued = true;
                    s.disengaged = true;
                }
                self.event(Event::Retreat(p as u8));
            }
            A_SCOUT => {
                s.workers -= 1;
                s.scout = 1;
                s.scout_t = frames(dist / WORKER_SPEED);
                self.event(Event::Scout(p as u8));
            }
            _ => return false,
        }
        true
    }

    /// Advances the game by one step with the two players' actions, without building
    /// observations. Actions out of range or illegal are no-ops. After the end, does nothing.
    pub fn step_in_place(&mut self, a1: u32, a2: u32) -> StepInfo {
        if self.done {
            return StepInfo {
                rewards: [0.0; 2],
                done: true,
                outcome: self.outcome,
            };
        }
        self.n_events = 0;
        self.apply(0, a1);
        self.apply(1, a2);
        let dt = self.step_mul as f32 / FRAMES_PER_SECOND;
        self.economy(dt);
        self.combat(dt);
        self.frame += self.step_mul;
        self.steps += 1;
        self.production();
        self.scouting();
        self.vision();
        let lost = [
            self.sides[0].total_structs() == 0,
            self.sides[1].total_structs() == 0,
        ];
        let outcome = match lost {
            [true, true] => Some(Outcome::Draw),
            [true, false] => Some(Outcome::Player2Wins),
            [false, true] => Some(Outcome::Player1Wins),
            [false, false] if self.steps >= self.max_steps => Some(Outcome::Draw),
            _ => None,
        };
        self.done = outcome.is_some();
        self.outcome = outcome;
        self.refresh_masks();
        let r = outcome.map(|o| o.score(0) as f32).unwrap_or(0.0);
        StepInfo {
            rewards: [r, -r],
            done: self.done,
            outcome,
        }
    }

    fn economy(&mut self, dt: f32) {
        for s in self.sides.iter_mut() {
            let h = s.structs[HATCHERY] as u16;
            let geysers = (s.structs[EXTRACTOR] as u16).min(GEYSERS_PER_BASE as u16 * h);
            let gw = s.workers.min(GAS_SLOTS * geysers);
            let mw = s.workers - gw;
            let full = mw.min(MINERAL_SLOTS * h);
            let over = (mw - full).min(MINERAL_SLOTS_OVER * h);
            s.mineral_rate = full as f32 * MINERAL_RATE + over as f32 * MINERAL_RATE_OVER;
            s.gas_rate = gw as f32 * GAS_RATE;
            s.minerals += s.mineral_rate * dt;
            s.gas += s.gas_rate * dt;
            let hf = h as f32;
            if s.larva < LARVA_NATURAL_CAP * hf {
                s.larva = (s.larva + hf * dt / LARVA_PERIOD_S).min(LARVA_NATURAL_CAP * hf);
            }
            let q = (s.home.n[QUEEN] as f32).min(hf);
            s.larva = (s.larva + q * QUEEN_LARVA_PER_S * dt).min(LARVA_CAP * hf);
        }
    }

    fn production(&mut self) {
        let now = self.frame;
        for p in 0..2 {
            let s = &mut self.sides[p];
            let mut i = 0;
            while i < s.n_eggs {
                let e = s.eggs[i];
                if e.finish <= now {
                    let k = e.kind as usize;
                    s.training[k] -= 1;
                    if k == NU {
                        s.workers += 1;
                    } else {
                        s.home.add(k, UNITS[k].batch);
                    }
                    s.n_eggs -= 1;
                    s.eggs[i] = s.eggs[s.n_eggs];
                } else {
                    i += 1;
                }
            }
            let mut i = 0;
            let mut built = [0u8; NS];
            while i < s.n_builds {
                let b = s.builds[i];
                if b.finish <= now {
                    let k = b.kind as usize;
                    s.building[k] -= 1;
                    s.structs[k] += 1;
                    built[k] += 1;
                    // Remove keeping order (the newest builds are hit first).
                    s.builds.copy_within(i + 1..s.n_builds, i);
                    s.n_builds -= 1;
                } else {
                    i += 1;
                }
            }
            s.update_cap();
            let mut researched = [false; NR];
            for r in 0..NR {
                if s.research_finish[r] <= now {
                    s.research_finish[r] = IDLE;
                    s.research[r] += 1;
                    researched[r] = true;
                }
            }
            for k in 0..NS {
                if built[k] > 0 && k != SUPPLY_DEPOT && k != EXTRACTOR {
                    self.event(Event::Built(p as u8, k as u8));
                }
            }
            for (r, &done) in researched.iter().enumerate() {
                if done {
                    self.event(Event::Researched(p as u8, r as u8));
                }
            }
        }
    }

    fn scouting(&mut self) {
        let now = self.frame;
        let travel = (self.dist / WORKER_SPEED * FRAMES_PER_SECOND) as u32;
        for p in 0..2 {
            let q = 1 - p;
            match self.sides[p].scout {
                1 if now >= self.sides[p].scout_t => {
                    self.look_at_base(p);
                    let e = &self.sides[q];
                    let guarded = !e.home.is_empty()
                        || e.structs[SPINE_CRAWLER] > 0
                        || e.structs[SPORE_CRAWLER] > 0;
                    let s = &mut self.sides[p];
                    if guarded {
                        s.scout = 0;
                        s.supply_used -= 1.0;
                        self.event(Event::ScoutDied(p as u8));
                    } else {
                        s.scout = 2;
                        s.scout_t = now + travel;
                    }
                }
                2 if now >= self.sides[p].scout_t => {
                    let s = &mut self.sides[p];
                    s.scout = 0;
                    s.workers += 1;
                }
                _ => {}
            }
        }
    }

    /// Player `p` sees the opponent's base now.
    fn look_at_base(&mut self, p: usize) {
        let now = self.frame;
        let (a, b) = self.sides.split_at_mut(1);
        let (me, e) = if p == 0 {
            (&mut a[0], &b[0])
        } else {
            (&mut b[0], &a[0])
        };
        for k in 0..NS {
            me.intel.structs[k] = e.structs[k] + e.building[k];
        }
        me.intel.home = e.home.n;
        me.intel.workers = e.workers;
        me.intel.base_seen = now;
    }

    fn vision(&mut self) {
        let now = self.frame;
        let dist = self.dist;
        for p in 0..2 {
            let q = 1 - p;
            if !self.fog || self.sides[p].engaged_kind == 2 {
                self.look_at_base(p);
            }
            let e_field = self.sides[q].field;
            let e_x = self.sides[q].field_x;
            let e_engaged = self.sides[q].engaged;
            let near = e_x >= dist * (1.0 - VISION);
            let me = &mut self.sides[p];
            let in_contact = me.engaged_kind == 1 && e_engaged;
            let visible = !e_field.is_empty() && (!self.fog || near || in_contact);
            me.intel.field_visible = visible;
            if visible || (!self.fog && e_field.is_empty()) {
                me.intel.field = e_field.n;
                me.intel.field_pos = e_x / dist;
                me.intel.field_seen = now;
            }
        }
    }

    fn combat(&mut self, dt: f32) {
        let busy = (0..2).any(|p| !self.sides[p].field.is_empty() || self.sides[p].pursued);
        if !busy {
            for s in self.sides.iter_mut() {
                s.engaged = false;
                s.engaged_kind = 0;
                s.under_attack = false;
            }
            self.was_contact = false;
            return;
        }
        let t = tables();
        let lv = |p: usize| {
            let s = &self.sides[p];
            (
                (s.research[MELEE_ATTACK] as usize).min(2),
                (s.research[RANGED_ATTACK] as usize).min(2),
                (s.research[CARAPACE] as usize).min(2),
            )
        };
        let (m0, r0, c0) = lv(0);
        let (m1, r1, c1) = lv(1);
        let dps = [&t.dps[m0][r0][c1], &t.dps[m1][r1][c0]];
        let sdps = [&t.sdps[m0][r0], &t.sdps[m1][r1]];
        // Pursuit volleys on armies that retreat out of a fight.
        for p in 0..2 {
            if self.sides[p].pursued {
                self.sides[p].pursued = false;
                self.pursuit(p, dps[1 - p], sdps[1 - p]);
            }
        }
        for s in self.sides.iter_mut() {
            s.engaged = false;
            s.engaged_kind = 0;
            s.under_attack = false;
        }
        let n_sub = (dt / COMBAT_DT).ceil().max(1.0) as u32;
        let sub = dt / n_sub as f32;
        let mut contact_any = false;
        for _ in 0..n_sub {
            let f = [self.free_field(0), self.free_field(1)];
            let contact =
                f[0] && f[1] && self.sides[0].field_x + self.sides[1].field_x >= self.dist;
            let siege = [
                !contact && f[0] && self.sieging(0),
                !contact && f[1] && self.sieging(1),
            ];
            if contact {
                contact_any = true;
                self.field_battle(&dps, sub);
            }
            for p in 0..2 {
                if siege[p] {
                    self.siege(p, &dps, sdps[p], sub);
                }
            }
            for p in 0..2 {
                let engaged = contact && f[p] || siege[p];
                if !engaged {
                    self.walk(p, sub);
                }
            }
        }
        if contact_any && !self.was_contact {
            self.event(Event::Battle);
        }
        self.was_contact = contact_any;
    }

    fn free_field(&self, p: usize) -> bool {
        let s = &self.sides[p];
        !s.field.is_empty() && !s.disengaged
    }

    /// Whether `p`'s field army is at the enemy base and fighting there.
    fn sieging(&self, p: usize) -> bool {
        let s = &self.sides[p];
        let e = &self.sides[1 - p];
        s.field_x >= self.dist
            && (s.mode == Mode::Attack
                || !e.home.is_empty()
                || e.structs[SPINE_CRAWLER] > 0
                || e.structs[SPORE_CRAWLER] > 0)
    }

    fn walk(&mut self, p: usize, dt: f32) {
        let dist = self.dist;
        let s = &mut self.sides[p];
        if s.field.is_empty() {
            return;
        }
        let v = s.field.speed(s.research[ZERGLING_SPEED] > 0);
        match s.mode {
            Mode::Attack => s.field_x = (s.field_x + v * dt).min(dist),
            Mode::Defend | Mode::Retreat => {
                let k = if s.mode == Mode::Retreat {
                    RETREAT_SPEED
                } else {
                    1.0
                };
                s.field_x -= v * k * dt;
                if s.field_x <= 0.0 {
                    s.field_x = 0.0;
                    for u in 0..NU {
                        s.home.n[u] += s.field.n[u];
                        s.home.dmg[u] += s.field.dmg[u];
                        if s.home.dmg[u] >= UNITS[u].hp {
                            s.home.dmg[u] -= UNITS[u].hp;
                        }
                    }
                    s.field = Group::default();
                    s.disengaged = false;
                }
            }
        }
    }

    fn field_battle(&mut self, dps: &[&DpsMatrix; 2], dt: f32) {
        let c = [
            counts(&self.sides[0].field, None),
            counts(&self.sides[1].field, None),
        ];
        let mut out = [[0.0; NC]; 2];
        let zero = [0.0; NU];
        volley(&c[0], dps[0], &zero, &c[1], 1.0, dt, &mut out[1]);
        volley(&c[1], dps[1], &zero, &c[0], 1.0, dt, &mut out[0]);
        for p in 0..2 {
            let s = &mut self.sides[p];
            s.engaged = true;
            s.engaged_kind = 1;
            apply_to_group(&mut s.field, &mut s.supply_used, &out[p]);
        }
    }

    fn siege(&mut self, p: usize, dps: &[&DpsMatrix; 2], sdps: &[f32; NU], dt: f32) {
        let q = 1 - p;
        let ca = counts(&self.sides[p].field, None);
        let cd = counts(&self.sides[q].home, Some(&self.sides[q].structs));
        let mut to_def = [0.0; NC];
        let mut to_att = [0.0; NC];
        let spare = volley(&ca, dps[p], sdps, &cd, 1.0, dt, &mut to_def);
        let zero = [0.0; NU];
        volley(&cd, dps[q], &zero, &ca, HOME_BONUS, dt, &mut to_att);
        {
            let s = &mut self.sides[p];
            s.engaged = true;
            s.engaged_kind = 2;
            apply_to_group(&mut s.field, &mut s.supply_used, &to_att);
        }
        let mut lost = [0u8; NS];
        {
            let e = &mut self.sides[q];
            e.under_attack = true;
            apply_to_group(&mut e.home, &mut e.supply_used, &to_def);
            for (i, k) in [(NU, SPINE_CRAWLER), (NU + 1, SPORE_CRAWLER)] {
                let mut n = e.structs[k] as u16;
                let killed = take_damage(
                    &mut n,
                    &mut e.struct_dmg[k],
                    STATIC_DEFENCE[i - NU].0,
                    to_def[i],
                );
                e.structs[k] = n as u8;
                lost[k] += killed as u8;
            }
            if spare > 0.0 {
                let (to_workers, rest) = if e.workers > 0 {
                    (spare * 0.5, spare * 0.5)
                } else {
                    (0.0, spare)
                };
                let over = e.kill_workers(to_workers);
                e.damage_structures(rest + over, &mut lost);
            }
        }
        for (k, &n) in lost.iter().enumerate() {
            for _ in 0..n {
                self.event(Event::Lost(q as u8, k as u8));
            }
        }
        if !self.events().contains(&Event::Siege(p as u8)) {
            self.event(Event::Siege(p as u8));
        }
    }

    fn pursuit(&mut self, p: usize, dps: &[[f32; NC]; NC], sdps: &[f32; NU]) {
        let q = 1 - p;
        let src = match self.sides[p].engaged_kind {
            1 => counts(&self.sides[q].field, None),
            2 => counts(&self.sides[q].home, Some(&self.sides[q].structs)),
            _ => return,
        };
        let tgt = counts(&self.sides[p].field, None);
        let mut out = [0.0; NC];
        volley(&src, dps, sdps, &tgt, 1.0, COMBAT_DT, &mut out);
        let s = &mut self.sides[p];
        apply_to_group(&mut s.field, &mut s.supply_used, &out);
    }
}

fn counts(g: &Group, statics: Option<&[u8; NS]>) -> [f32; NC] {
    let mut c = [0.0; NC];
    for u in 0..NU {
        c[u] = g.n[u] as f32;
    }
    if let Some(s) = statics {
        c[NU] = s[SPINE_CRAWLER] as f32;
        c[NU + 1] = s[SPORE_CRAWLER] as f32;
    }
    c
}

fn apply_to_group(g: &mut Group, supply_used: &mut f32, dmg: &[f32; NC]) {
    for u in 0..NU {
        let k = take_damage(&mut g.n[u], &mut g.dmg[u], UNITS[u].hp, dmg[u]);
        *supply_used -= k as f32 * UNITS[u].supply;
    }
}

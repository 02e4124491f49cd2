//! The built-in guest components, compiled from `guest-policies/` by this crate's build script
//! (plain `cargo build` does it; no separate step) and embedded as bytes.
//!
//! - [`MLP`]: the trainable MLP policy (world `policy`), configured through
//!   `trainable.configure` with any layer sizes, tanh/relu/identity, and a categorical or
//!   Gaussian head. This is what `patrol new-bot` and training use by default.
//! - [`SCRIPTED_CONSTANT`], [`SCRIPTED_UNIFORM`]: scripted guests that fit any game side.
//! - [`ADAPTIVE`]: `builtin:adaptive`, an adversary that learns inside its sandbox from
//!   `observe` (fictitious play over a learned payoff table for discrete actions, a (1+1)
//!   evolution strategy over its own constant action for boxes); the attack audit's default.
//! - [`STARCRAFT_RUSH`], [`STARCRAFT_ECONOMY`], [`STARCRAFT_TECH`]: the scripted strategies of
//!   the `starcraft` game (`patrol_games::starcraft::scripted_action`), which fit only it;
//!   their cross-play is a cycle (rush beats economy, economy beats tech, tech beats rush).
//! - `BAD_*`: misbehaving guests that the tests use to prove the sandbox holds.

include!(concat!(env!("OUT_DIR"), "/guests.rs"));

/// An embedded guest by file stem (`patrol_mlp`) or short name (`mlp`, `constant`,
/// `uniform`, `starcraft-rush`, `bad-loop`, ...).
pub fn by_name(name: &str) -> Option<&'static [u8]> {
    let stem = match name {
        "mlp" => "patrol_mlp".to_string(),
        "constant" => "patrol_scripted_constant".to_string(),
        "uniform" => "patrol_scripted_uniform".to_string(),
        other => format!("patrol_{}", other.replace('-', "_")),
    };
    ALL.iter()
        .find(|(s, _)| *s == name || *s == stem)
        .map(|(_, b)| *b)
}

/// Short names of every embedded guest, for help texts.
pub fn names() -> Vec<String> {
    ALL.iter()
        .map(|(s, _)| match *s {
            "patrol_mlp" => "mlp".to_string(),
            "patrol_scripted_constant" => "constant".to_string(),
            "patrol_scripted_uniform" => "uniform".to_string(),
            other => other.trim_start_matches("patrol_").replace('_', "-"),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starcraft_guests_by_short_name() {
        for (short, bytes) in [
            ("starcraft-rush", STARCRAFT_RUSH),
            ("starcraft-economy", STARCRAFT_ECONOMY),
            ("starcraft-tech", STARCRAFT_TECH),
        ] {
            assert_eq!(by_name(short), Some(bytes), "{short}");
            assert!(names().iter().any(|n| n == short), "{short}");
        }
    }
}

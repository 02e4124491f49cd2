//! Set a guest's limits: read them from JSON (as `--limits limits.json` does), load an
//! untrusted guest under them, and see a runaway guest stopped with a typed error that names
//! it while the host carries on.
//!
//! `cargo run --release -p patrol-runtime --example set_limits`

use patrol_runtime::{ErrorKind, Limits, Mode, Runtime, RuntimeConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // Fuel is deterministic: the loop below stops at the same instruction on every machine.
    let runtime = Runtime::new(RuntimeConfig {
        mode: Mode::Deterministic,
        ..RuntimeConfig::default()
    })?;
    // Every field is optional; the others keep their documented defaults.
    let limits = Limits::from_json(r#"{ "fuel_per_call": 1000000, "memory_bytes": 8388608 }"#)?;

    // `bad-loop` loops forever in `act`.
    let guest = runtime.load_bytes("bad-loop", patrol_guests::BAD_LOOP, limits)?;
    let mut inst = guest.instantiate()?;
    match inst.act(&[0.0]) {
        Err(e) if matches!(e.kind, ErrorKind::OutOfFuel { .. }) => println!("stopped: {e}"),
        other => return Err(format!("expected out of fuel, got {other:?}").into()),
    }

    // A bomb of functions is refused before it is compiled, at no cost to the host.
    let too_big = Limits {
        max_component_bytes: 1_000,
        ..Limits::default()
    };
    match runtime.load_bytes("mlp", patrol_guests::MLP, too_big) {
        Err(e) => println!("refused: {e}"),
        Ok(_) => return Err("a guest over its size limit loaded".into()),
    }
    Ok(())
}

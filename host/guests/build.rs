//! Builds the guest components in `guest-policies/` (their own workspace) for
//! `wasm32-unknown-unknown` with `wasm-component-ld`, and embeds them as bytes.
//!
//! The nested cargo runs in the guest workspace's directory (so its `.cargo/config.toml`
//! applies), with its own target directory (the outer build holds the lock on its own), and
//! without the host's RUSTFLAGS, which are for another target.

use std::path::PathBuf;
use std::process::Command;

/// Every guest the host embeds: (constant name, file stem).
const GUESTS: &[(&str, &str)] = &[
    ("MLP", "patrol_mlp"),
    ("SCRIPTED_CONSTANT", "patrol_scripted_constant"),
    ("SCRIPTED_UNIFORM", "patrol_scripted_uniform"),
    ("ADAPTIVE", "patrol_adaptive"),
    ("STARCRAFT_RUSH", "patrol_starcraft_rush"),
    ("STARCRAFT_ECONOMY", "patrol_starcraft_economy"),
    ("STARCRAFT_TECH", "patrol_starcraft_tech"),
    ("BAD_LOOP", "patrol_bad_loop"),
    ("BAD_MEMORY", "patrol_bad_memory"),
    ("BAD_TRAP", "patrol_bad_trap"),
    ("BAD_LATE_TRAP", "patrol_bad_late_trap"),
    ("BAD_NAN", "patrol_bad_nan"),
    ("BAD_LENGTH", "patrol_bad_length"),
    ("BAD_WASI", "patrol_bad_wasi"),
    ("BAD_WORLD", "patrol_bad_world"),
    ("BAD_LAYOUT", "patrol_bad_layout"),
    ("BAD_CHAIN", "patrol_bad_chain"),
    ("BAD_REFUSAL", "patrol_bad_refusal"),
    ("BAD_ALIAS", "patrol_bad_alias"),
    ("BAD_SET_PARAMS", "patrol_bad_set_params"),
];

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
    let root = manifest.join("../..").canonicalize().unwrap();
    let guests = root.join("guest-policies");
    println!("cargo:rerun-if-changed={}", guests.display());
    println!("cargo:rerun-if-changed={}", root.join("wit").display());

    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    let target_dir = out.join("wasm-target");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let status = Command::new(&cargo)
        .current_dir(&guests)
        .args([
            "build",
            "--release",
            "--locked",
            "--target",
            "wasm32-unknown-unknown",
            "--config",
            "target.wasm32-unknown-unknown.linker=\"wasm-component-ld\"",
        ])
        .env("CARGO_TARGET_DIR", &target_dir)
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_TARGET")
        .env_remove("CARGO_BUILD_RUSTFLAGS")
        .env_remove("RUSTC_WORKSPACE_WRAPPER")
        .env_remove("CARGO_PROFILE_RELEASE_DEBUG")
        .status()
        .unwrap_or_else(|e| panic!("cannot run `{cargo}` to build the guests: {e}"));
    if !status.success() {
        panic!(
            "building the guest components in {} failed (see above). They need the \
             wasm32-unknown-unknown target: `rustup target add wasm32-unknown-unknown` \
             (rust-toolchain.toml lists it, so rustup normally installs it by itself)",
            guests.display()
        );
    }
    let built = target_dir.join("wasm32-unknown-unknown/release");
    let mut code = String::new();
    for (name, stem) in GUESTS {
        let file = built.join(format!("{stem}.wasm"));
        assert!(
            file.exists(),
            "guest {stem} was not built: {} is missing",
            file.display()
        );
        code.push_str(&format!(
            "/// The `{stem}` guest component.\npub const {name}: &[u8] = include_bytes!({:?});\n",
            file.display().to_string()
        ));
    }
    code.push_str("/// Every embedded guest by file stem.\npub const ALL: &[(&str, &[u8])] = &[\n");
    for (name, stem) in GUESTS {
        code.push_str(&format!("    ({stem:?}, {name}),\n"));
    }
    code.push_str("];\n");
    std::fs::write(out.join("guests.rs"), code).unwrap();
}

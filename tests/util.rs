//! Helpers: run the real binary, make temporary folders, load built-in guests.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use patrol_runtime::{Guest, Limits, Mode, Runtime, RuntimeConfig};

/// The `patrol` binary built for these tests.
pub fn patrol() -> Command {
    Command::new(env!("CARGO_BIN_EXE_patrol"))
}

/// Runs `patrol` with `args` and returns its output.
pub fn run(args: &[&str]) -> Output {
    patrol().args(args).output().expect("run patrol")
}

/// Runs `patrol` and expects success; returns stdout.
pub fn ok(args: &[&str]) -> String {
    let out = run(args);
    assert!(
        out.status.success(),
        "patrol {args:?} failed:\nstdout: {}\nstderr: {}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8 stdout")
}

/// Runs `patrol` and expects a clean failure: non-zero exit, one line on stderr that starts
/// with `error:`, no panic or backtrace. Returns that line.
pub fn fails(args: &[&str]) -> String {
    let out = run(args);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(
        !out.status.success(),
        "patrol {args:?} should fail; stderr: {stderr}"
    );
    assert_eq!(
        out.status.code(),
        Some(1),
        "exit code of {args:?}: {stderr}"
    );
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(
        lines.len(),
        1,
        "patrol {args:?} printed more than one line: {stderr}"
    );
    assert!(lines[0].starts_with("error: "), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    lines[0].to_string()
}

/// A fresh temporary folder, removed when dropped.
pub fn tempdir() -> tempfile::TempDir {
    tempfile::tempdir().expect("temp dir")
}

/// Writes `bytes` to `dir/name` and returns the path.
pub fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).expect("write file");
    p
}

/// A fresh MLP bot for `game` with one hidden layer of 4 (seed 2), written to `dir/name`.
pub fn small_bot(dir: &Path, game: &str, name: &str) -> PathBuf {
    let path = dir.join(name);
    ok(&[
        "new-bot",
        "--game",
        game,
        "--hidden",
        "4",
        "--seed",
        "2",
        "--out",
        path.to_str().unwrap(),
    ]);
    path
}

/// A runtime in the given mode.
pub fn runtime(mode: Mode) -> Runtime {
    Runtime::new(RuntimeConfig {
        mode,
        ..RuntimeConfig::default()
    })
    .expect("runtime")
}

/// Loads a built-in guest by short name.
pub fn builtin(rt: &Runtime, name: &str, limits: Limits) -> Guest {
    let bytes = patrol_guests::by_name(name).unwrap_or_else(|| panic!("no guest {name}"));
    rt.load_bytes(name, bytes, limits)
        .unwrap_or_else(|e| panic!("load {name}: {e}"))
}

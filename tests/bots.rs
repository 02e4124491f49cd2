//! Bot files: `new-bot`, then `inspect`, then `act`, on one file; damaged files are refused.

use patrol_runtime::{Distribution, ErrorKind, Limits, Mode, bot};

use crate::util::{fails, ok, runtime, tempdir, write};

#[test]
fn new_bot_inspect_act_round_trip() {
    let dir = tempdir();
    let path = dir.path().join("bot.wasm");
    let p = path.to_str().unwrap();
    ok(&[
        "new-bot",
        "--obs-size",
        "3",
        "--discrete",
        "4",
        "--hidden",
        "8,8",
        "--activation",
        "relu",
        "--seed",
        "5",
        "--out",
        p,
    ]);
    let info: serde_json::Value = serde_json::from_str(&ok(&["inspect", p])).unwrap();
    assert_eq!(info["world"], "policy");
    assert_eq!(info["spec"]["obs_size"], 3);
    assert_eq!(info["spec"]["action_space"]["discrete"]["n"], 4);
    assert_eq!(info["param_count"], (3 + 1) * 8 + (8 + 1) * 8 + (8 + 1) * 4);
    assert_eq!(info["bot"]["seed"], 5);
    assert_eq!(info["bot"]["method"], "init");
    assert_eq!(info["sha256"].as_str().unwrap().len(), 64);
    assert!(info["limits"]["fuel_per_call"].as_u64().unwrap() > 0);

    let d: Distribution = serde_json::from_str(&ok(&["act", p, "--obs", "0.5,-1,2"])).unwrap();
    match d {
        Distribution::Categorical { logits } => assert_eq!(logits.len(), 4),
        other => panic!("{other:?}"),
    }
    // The runtime sets the bot's parameters itself: the answer is the trained network's,
    // not the guest's zero default.
    let rt = runtime(Mode::Deterministic);
    let guest = rt.load_file(&path, Limits::default()).unwrap();
    let b = guest.bot().unwrap();
    let mut native = patrol_learn::native::NativeMlp::new(&b.meta.layout, &b.params).unwrap();
    let mut inst = guest.instantiate().unwrap();
    let obs = [0.5, -1.0, 2.0];
    assert_eq!(inst.act(&obs).unwrap(), native.distribution(&obs));
    assert_ne!(native.forward(&obs), &[0.0; 4]);
}

#[test]
fn new_bot_for_a_game_side() {
    let dir = tempdir();
    let p = dir.path().join("x.wasm");
    let p = p.to_str().unwrap();
    ok(&[
        "new-bot",
        "--game",
        "euclid-2s",
        "--player",
        "2",
        "--hidden",
        "",
        "--out",
        p,
    ]);
    let info: serde_json::Value = serde_json::from_str(&ok(&["inspect", p])).unwrap();
    assert_eq!(info["bot"]["game"], "euclid-2s");
    assert_eq!(info["bot"]["player"], 2);
    // A bias-only Gaussian policy: the mean and the log-std.
    assert_eq!(info["param_count"], 2);
}

#[test]
fn damaged_files_are_refused_with_one_line() {
    let dir = tempdir();
    let path = dir.path().join("bot.wasm");
    let p = path.to_str().unwrap();
    ok(&["new-bot", "--obs-size", "2", "--discrete", "2", "--out", p]);
    let bytes = std::fs::read(&path).unwrap();

    let text = write(dir.path(), "notes.txt", b"just some text\n");
    let e = fails(&["inspect", text.to_str().unwrap()]);
    assert!(
        e.contains("not a WebAssembly file") && e.contains("notes.txt"),
        "{e}"
    );

    let core = write(dir.path(), "core.wasm", b"\0asm\x01\0\0\0");
    let e = fails(&["inspect", core.to_str().unwrap()]);
    assert!(
        e.contains("core WebAssembly module, not a component"),
        "{e}"
    );

    let cut = write(dir.path(), "cut.wasm", &bytes[..bytes.len() - 100]);
    let e = fails(&["inspect", cut.to_str().unwrap()]);
    assert!(e.contains("cut.wasm") && e.contains("truncated"), "{e}");

    // One parameter changed after writing: the checksum catches it.
    let mut tampered = bytes.clone();
    let at = bytes.len() - 40;
    tampered[at] ^= 0x40;
    let t = write(dir.path(), "tampered.wasm", &tampered);
    let e = fails(&["inspect", t.to_str().unwrap()]);
    assert!(e.contains("checksum mismatch"), "{e}");

    let e = fails(&["inspect", dir.path().join("missing.wasm").to_str().unwrap()]);
    assert!(e.contains("cannot read"), "{e}");
}

#[test]
fn a_bot_whose_parameters_do_not_fit_its_layout_is_refused() {
    let rt = runtime(Mode::Deterministic);
    let dir = tempdir();
    let path = dir.path().join("bot.wasm");
    ok(&[
        "new-bot",
        "--obs-size",
        "2",
        "--discrete",
        "2",
        "--hidden",
        "4",
        "--out",
        path.to_str().unwrap(),
    ]);
    let (_, b) = bot::read_bot(&std::fs::read(&path).unwrap()).unwrap();
    let b = b.unwrap();
    // Rewrite it, correctly checksummed, with one parameter too few.
    let short = bot::write_bot(patrol_guests::MLP, &b.meta, &b.params[1..]).unwrap();
    let e = rt
        .load_bytes("short.wasm", &short, Limits::default())
        .unwrap_err();
    assert_eq!(
        e.kind,
        ErrorKind::WrongParamCount {
            expected: b.params.len(),
            got: b.params.len() - 1
        }
    );
}

#[test]
fn act_with_a_wrong_observation_fails_cleanly() {
    let dir = tempdir();
    let path = dir.path().join("bot.wasm");
    let p = path.to_str().unwrap();
    ok(&["new-bot", "--obs-size", "2", "--discrete", "2", "--out", p]);
    let e = fails(&["act", p, "--obs", "1,2,3"]);
    assert!(
        e.contains("observation of 3 values") && e.contains("expects 2"),
        "{e}"
    );
    let e = fails(&["act", p, "--obs", "1,x"]);
    assert!(e.contains("not a finite number"), "{e}");
}

#[test]
fn a_stripped_bot_is_named_as_untrained() {
    let dir = tempdir();
    let path = crate::util::small_bot(dir.path(), "matching-pennies", "bot.wasm");
    let p = path.to_str().unwrap();
    // What `wasm-tools strip` leaves: the component without the bot section.
    let (component, _) = bot::read_bot(&std::fs::read(&path).unwrap()).unwrap();
    let stripped = write(dir.path(), "stripped.wasm", &component);
    let s = stripped.to_str().unwrap();
    let info: serde_json::Value = serde_json::from_str(&ok(&["inspect", s])).unwrap();
    assert_eq!(info["bot_section"], "absent");
    assert!(
        info["note"].as_str().unwrap().contains("untrained"),
        "{info}"
    );
    let info: serde_json::Value = serde_json::from_str(&ok(&["inspect", p])).unwrap();
    assert_eq!(info["bot_section"], "present");
    assert!(info["note"].is_null());
    // A match says it on stderr, and still plays.
    let out = crate::util::run(&[
        "match",
        "--game",
        "matching-pennies",
        "--p1",
        s,
        "--p2",
        "builtin:uniform",
        "--episodes",
        "4",
    ]);
    assert!(out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("no `patrol-bot` section"), "{stderr}");
}

#[test]
fn inspect_says_whether_the_guest_came_from_the_compile_cache() {
    let dir = tempdir();
    let cache = dir.path().join("cache");
    let c = cache.to_str().unwrap();
    let first: serde_json::Value =
        serde_json::from_str(&ok(&["inspect", "builtin:uniform", "--cache-dir", c])).unwrap();
    assert_eq!(first["compiled"], "now");
    let second: serde_json::Value =
        serde_json::from_str(&ok(&["inspect", "builtin:uniform", "--cache-dir", c])).unwrap();
    assert_eq!(second["compiled"], "from the compile cache");
    let off: serde_json::Value =
        serde_json::from_str(&ok(&["inspect", "builtin:uniform", "--no-cache"])).unwrap();
    assert_eq!(off["compiled"], "now");
    // A cache folder that cannot be made is one clear error.
    let file = write(dir.path(), "file", b"x");
    let e = fails(&[
        "inspect",
        "builtin:uniform",
        "--cache-dir",
        file.join("sub").to_str().unwrap(),
    ]);
    assert!(e.contains("compile cache"), "{e}");
}

//! The sandbox holds against every misbehaving guest, with a typed error that names it, and
//! the host (and every other guest) carries on.

use std::time::{Duration, Instant};

use patrol_runtime::{
    ActionSpace, Distribution, ErrorKind, GuestError, Layout, Limits, Mode, Runtime,
};

use crate::util::{builtin, runtime};

fn small_fuel() -> Limits {
    Limits {
        fuel_per_call: 5_000_000,
        ..Limits::default()
    }
}

#[test]
fn text_file_is_not_wasm() {
    let rt = runtime(Mode::Deterministic);
    let e = rt
        .load_bytes("notes.txt", b"hello, I am text\n", Limits::default())
        .unwrap_err();
    assert_eq!(e.kind, ErrorKind::NotWasm);
    assert!(e.to_string().contains("notes.txt"), "{e}");
}

#[test]
fn core_module_is_not_a_component() {
    let rt = runtime(Mode::Deterministic);
    let e = rt
        .load_bytes("core.wasm", b"\0asm\x01\0\0\0", Limits::default())
        .unwrap_err();
    assert_eq!(e.kind, ErrorKind::NotComponent, "{e}");
}

#[test]
fn garbage_after_the_header_is_refused() {
    let rt = runtime(Mode::Deterministic);
    let mut bytes = patrol_guests::MLP[..200].to_vec();
    bytes.extend_from_slice(&[0xff; 16]);
    let e = rt
        .load_bytes("cut.wasm", &bytes, Limits::default())
        .unwrap_err();
    assert!(
        matches!(e.kind, ErrorKind::Invalid(_) | ErrorKind::BadBotFile(_)),
        "{e}"
    );
}

#[test]
fn wasi_importing_guest_is_refused_naming_the_import() {
    let rt = runtime(Mode::Deterministic);
    let e = rt
        .load_bytes("bad-wasi", patrol_guests::BAD_WASI, Limits::default())
        .unwrap_err();
    match &e.kind {
        ErrorKind::ForbiddenImport { imports } => {
            assert!(
                imports.iter().any(|i| i.starts_with("wasi:random/random")),
                "{imports:?}"
            )
        }
        other => panic!("expected ForbiddenImport, got {other:?}"),
    }
    assert!(e.to_string().contains("wasi:random/random"), "{e}");
}

#[test]
fn guest_of_another_world_is_refused() {
    let rt = runtime(Mode::Deterministic);
    let e = rt
        .load_bytes("bad-world", patrol_guests::BAD_WORLD, Limits::default())
        .unwrap_err();
    assert!(matches!(e.kind, ErrorKind::WrongWorld(_)), "{e}");
    assert!(e.to_string().contains("patrol:policy/agent"), "{e}");
}

#[test]
fn endless_loop_runs_out_of_fuel_and_the_host_carries_on() {
    let rt = runtime(Mode::Deterministic);
    let looping = builtin(&rt, "bad-loop", small_fuel());
    let mut inst = looping.instantiate().unwrap();
    inst.reset(1).unwrap();
    let e = inst.act(&[0.0]).unwrap_err();
    assert_eq!(
        e.kind,
        ErrorKind::OutOfFuel {
            call: "act",
            budget: 5_000_000
        },
        "{e}"
    );
    assert_eq!(inst.fuel_left(), Some(0), "stopped exactly at its budget");
    // The failed instance refuses further calls; a fresh one fails the same way again,
    // and other guests in the same runtime are unaffected.
    assert_eq!(inst.act(&[0.0]).unwrap_err().kind, ErrorKind::Poisoned);
    let mut again = looping.instantiate().unwrap();
    assert!(matches!(
        again.act(&[0.0]).unwrap_err().kind,
        ErrorKind::OutOfFuel { .. }
    ));
    let mlp = builtin(&rt, "mlp", Limits::default());
    let mut ok = mlp.instantiate().unwrap();
    assert!(ok.act(&[0.0]).is_ok());
}

/// Calls the endless-loop guest with a time budget of `budget_ms` on `rt`: the error and how
/// long the call took.
fn time_out_endless_loop(rt: &Runtime, budget_ms: u64) -> (GuestError, Duration) {
    let looping = builtin(
        rt,
        "bad-loop",
        Limits {
            time_per_call_ms: budget_ms,
            ..Limits::default()
        },
    );
    let mut inst = looping.instantiate().unwrap();
    let start = Instant::now();
    let e = inst.act(&[0.0]).unwrap_err();
    (e, start.elapsed())
}

#[test]
fn endless_loop_runs_out_of_time_in_timed_mode() {
    let rt = runtime(Mode::Timed);
    let (e, took) = time_out_endless_loop(&rt, 50);
    assert_eq!(
        e.kind,
        ErrorKind::OutOfTime {
            call: "act",
            budget_ms: 50
        },
        "{e}"
    );
    // Generous: the point is that it stopped, not the exact tick.
    assert!(
        took >= Duration::from_millis(45),
        "stopped too early: {took:?}"
    );
    assert!(took < Duration::from_secs(5), "took {took:?}");
}

#[test]
fn time_budgets_count_whole_ticks_of_any_period() {
    // A 1 ms ticker (finest resolution) and a 25 ms one (coarser than the budget): either
    // way the loop gets at least its 30 ms and is stopped within about one tick more.
    for tick in [1u64, 25] {
        let rt = Runtime::new(patrol_runtime::RuntimeConfig {
            mode: Mode::Timed,
            epoch_tick_ms: tick,
            ..patrol_runtime::RuntimeConfig::default()
        })
        .unwrap();
        let (e, took) = time_out_endless_loop(&rt, 30);
        assert!(
            matches!(e.kind, ErrorKind::OutOfTime { budget_ms: 30, .. }),
            "{e}"
        );
        assert!(took >= Duration::from_millis(28), "tick {tick}: {took:?}");
        assert!(took < Duration::from_secs(5), "tick {tick}: {took:?}");
    }
}

#[test]
fn memory_bomb_stops_at_its_cap() {
    let rt = runtime(Mode::Deterministic);
    let cap = 8 << 20;
    let bomb = builtin(
        &rt,
        "bad-memory",
        Limits {
            memory_bytes: cap,
            ..Limits::default()
        },
    );
    let mut inst = bomb.instantiate().unwrap();
    let e = inst.act(&[0.0]).unwrap_err();
    match e.kind {
        ErrorKind::MemoryCap {
            call,
            cap: c,
            requested,
        } => {
            assert_eq!(call, "act");
            assert_eq!(c, cap);
            assert!(requested > cap);
        }
        other => panic!("expected MemoryCap, got {other:?}"),
    }
    // The runtime still serves other guests.
    let mut ok = builtin(&rt, "mlp", Limits::default())
        .instantiate()
        .unwrap();
    assert!(ok.act(&[0.0]).is_ok());
}

#[test]
fn trap_is_reported_with_its_message() {
    let rt = runtime(Mode::Deterministic);
    let mut inst = builtin(&rt, "bad-trap", Limits::default())
        .instantiate()
        .unwrap();
    let e = inst.act(&[0.0]).unwrap_err();
    match &e.kind {
        ErrorKind::Trap { call, message } => {
            assert_eq!(*call, "act");
            assert!(message.contains("unreachable"), "{message}");
        }
        other => panic!("expected Trap, got {other:?}"),
    }
    assert!(e.to_string().contains("bad-trap"), "{e}");
}

#[test]
fn nan_output_is_refused() {
    let rt = runtime(Mode::Deterministic);
    let mut inst = builtin(&rt, "bad-nan", Limits::default())
        .instantiate()
        .unwrap();
    let e = inst.act(&[0.0]).unwrap_err();
    assert!(
        matches!(e.kind, ErrorKind::NonFinite { call: "act", .. }),
        "{e}"
    );
}

#[test]
fn wrong_output_length_is_refused() {
    let rt = runtime(Mode::Deterministic);
    let mut inst = builtin(&rt, "bad-length", Limits::default())
        .instantiate()
        .unwrap();
    let e = inst.act(&[0.0]).unwrap_err();
    assert_eq!(
        e.kind,
        ErrorKind::WrongOutputLength {
            call: "act",
            what: "logits".into(),
            expected: 2,
            got: 3
        },
        "{e}"
    );
}

#[test]
fn wrong_observation_size_is_refused_before_the_call() {
    let rt = runtime(Mode::Deterministic);
    let mut inst = builtin(&rt, "mlp", Limits::default())
        .instantiate()
        .unwrap();
    let e = inst.act(&[0.0, 1.0]).unwrap_err();
    assert_eq!(
        e.kind,
        ErrorKind::WrongObservationSize {
            expected: 1,
            got: 2
        }
    );
    // Not the guest's fault: the instance stays usable.
    assert!(inst.act(&[0.0]).is_ok());
}

#[test]
fn wrong_parameter_count_is_refused_and_the_old_parameters_kept() {
    let rt = runtime(Mode::Deterministic);
    let mut inst = builtin(&rt, "mlp", Limits::default())
        .instantiate()
        .unwrap();
    let layout = inst.layout().unwrap();
    let n = layout.param_count();
    let before = inst.params().unwrap();
    let e = inst.set_params(&vec![1.0; n + 1]).unwrap_err();
    assert_eq!(
        e.kind,
        ErrorKind::WrongParamCount {
            expected: n,
            got: n + 1
        }
    );
    assert_eq!(inst.params().unwrap(), before);
    // A non-finite parameter is refused by the guest itself, with its reason.
    let mut bad = vec![0.0; n];
    bad[0] = f32::NAN;
    let e = inst.set_params(&bad).unwrap_err();
    assert!(
        matches!(
            e.kind,
            ErrorKind::Refused {
                call: "set-params",
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn spec_mismatch_is_reported() {
    let rt = runtime(Mode::Deterministic);
    let mut inst = builtin(&rt, "mlp", Limits::default())
        .instantiate()
        .unwrap();
    let e = inst.fit(4, &ActionSpace::Discrete { n: 2 }).unwrap_err();
    assert!(matches!(e.kind, ErrorKind::SpecMismatch(_)), "{e}");
    // A generic guest adapts instead.
    let mut any = builtin(&rt, "uniform", Limits::default())
        .instantiate()
        .unwrap();
    any.fit(4, &ActionSpace::Discrete { n: 3 }).unwrap();
    assert_eq!(any.spec().obs_size, 4);
    match any.act(&[0.0; 4]).unwrap() {
        Distribution::Categorical { logits } => assert_eq!(logits.len(), 3),
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_layout_the_guest_cannot_take_is_refused() {
    let rt = runtime(Mode::Deterministic);
    let mut inst = builtin(&rt, "mlp", Limits::default())
        .instantiate()
        .unwrap();
    let mut layout = Layout::mlp(
        3,
        &[4],
        patrol_runtime::Activation::Tanh,
        patrol_runtime::Head::Categorical { n: 2 },
    );
    layout.layers[1].inputs = 5; // does not connect to the 4 outputs before it
    let e = inst.configure("broken", &layout).unwrap_err();
    assert!(
        matches!(
            e.kind,
            ErrorKind::Refused {
                call: "configure",
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn deterministic_mode_replays_bit_for_bit() {
    let rt = runtime(Mode::Deterministic);
    let mlp = builtin(&rt, "mlp", Limits::default());
    let layout = Layout::mlp(
        6,
        &[16, 16],
        patrol_runtime::Activation::Tanh,
        patrol_runtime::Head::Categorical { n: 5 },
    );
    let params = patrol_learn::init::init_params(&layout, 9, 1.0);
    let run = || {
        let mut inst = mlp.instantiate().unwrap();
        inst.configure("det", &layout).unwrap();
        inst.set_params(&params).unwrap();
        (0..20)
            .map(|i| {
                let obs: Vec<f32> = (0..6).map(|j| ((i * 7 + j) as f32 * 0.3).cos()).collect();
                let d = inst.act(&obs).unwrap();
                (format!("{d:?}"), inst.fuel_left().unwrap())
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(run(), run());
}

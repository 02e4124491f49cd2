//! The sandbox holds against every misbehaving guest, with a typed error that names it, and
//! the host (and every other guest) carries on. These run with the runtime alone (no games,
//! no learning): `cargo test -p patrol-runtime` proves the sandbox a vendor embeds.

use std::alloc::{GlobalAlloc, Layout as AllocLayout, System};
use std::cell::Cell;
use std::time::{Duration, Instant};

use patrol_runtime::{
    ActionSpace, Activation, BotInfo, ConfigError, Distribution, ErrorKind, Guest, GuestError,
    Head, Layout, Limits, Mode, Runtime, RuntimeConfig,
};

// ---- a per-thread count of the host memory a call allocates ----

struct Counting;

thread_local! {
    static LIVE: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
}

fn track(delta: isize) {
    let _ = LIVE.try_with(|live| {
        let now = live.get() + delta;
        live.set(now);
        let _ = PEAK.try_with(|p| p.set(p.get().max(now)));
    });
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: AllocLayout) -> *mut u8 {
        let p = unsafe { System.alloc(l) };
        if !p.is_null() {
            track(l.size() as isize);
        }
        p
    }
    unsafe fn dealloc(&self, p: *mut u8, l: AllocLayout) {
        unsafe { System.dealloc(p, l) };
        track(-(l.size() as isize));
    }
    unsafe fn realloc(&self, p: *mut u8, l: AllocLayout, new: usize) -> *mut u8 {
        let q = unsafe { System.realloc(p, l, new) };
        if !q.is_null() {
            track(new as isize - l.size() as isize);
        }
        q
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// The most host memory this thread held at once while `f` ran, above what it held before.
fn peak_during<R>(f: impl FnOnce() -> R) -> (R, isize) {
    let base = LIVE.with(Cell::get);
    PEAK.with(|p| p.set(base));
    let r = f();
    (r, PEAK.with(Cell::get) - base)
}

// ---- helpers ----

fn runtime(mode: Mode) -> Runtime {
    Runtime::new(RuntimeConfig {
        mode,
        ..RuntimeConfig::default()
    })
    .expect("runtime")
}

fn builtin(rt: &Runtime, name: &str, limits: Limits) -> Guest {
    let bytes = patrol_guests::by_name(name).unwrap_or_else(|| panic!("no builtin {name}"));
    rt.load_bytes(name, bytes, limits)
        .unwrap_or_else(|e| panic!("load {name}: {e}"))
}

fn load_err(rt: &Runtime, name: &str, limits: Limits) -> GuestError {
    let bytes = patrol_guests::by_name(name).unwrap();
    match rt.load_bytes(name, bytes, limits) {
        Ok(_) => panic!("{name} loaded"),
        Err(e) => e,
    }
}

fn small_fuel() -> Limits {
    Limits {
        fuel_per_call: 5_000_000,
        ..Limits::default()
    }
}

/// A section: id, LEB128 length, contents.
fn section(id: u8, contents: &[u8]) -> Vec<u8> {
    let mut out = vec![id];
    leb(&mut out, contents.len() as u32);
    out.extend_from_slice(contents);
    out
}

fn leb(out: &mut Vec<u8>, mut v: u32) {
    loop {
        let b = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(b);
            return;
        }
        out.push(b | 0x80);
    }
}

/// A core module of `n` functions of type `() -> ()`, each with `body` as its code (locals
/// and instructions, after the size).
fn core_module(n: u32, body: &[u8]) -> Vec<u8> {
    let mut m = b"\0asm\x01\0\0\0".to_vec();
    m.extend(section(1, &[1, 0x60, 0, 0])); // one type: () -> ()
    let mut funcs = Vec::new();
    leb(&mut funcs, n);
    funcs.extend(std::iter::repeat_n(0u8, n as usize));
    m.extend(section(3, &funcs));
    let mut code = Vec::new();
    leb(&mut code, n);
    for _ in 0..n {
        leb(&mut code, body.len() as u32);
        code.extend_from_slice(body);
    }
    m.extend(section(10, &code));
    m
}

/// `component` with a core module appended (component section 1 holds a core module).
fn with_module(component: &[u8], module: &[u8]) -> Vec<u8> {
    let mut c = component.to_vec();
    c.extend(section(1, module));
    c
}

// ---- what is refused before it is compiled ----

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
    let e = load_err(&rt, "bad-wasi", Limits::default());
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
    let e = load_err(&rt, "bad-world", Limits::default());
    assert!(matches!(e.kind, ErrorKind::WrongWorld(_)), "{e}");
    assert!(e.to_string().contains("patrol:policy/agent"), "{e}");
}

/// A core module that does not validate (a function body without its `end`): compiling it
/// fails, so a guest refused for its imports or world with this inside was not compiled.
fn uncompilable_module() -> Vec<u8> {
    core_module(1, &[0x00])
}

#[test]
fn imports_are_refused_before_compiling() {
    let rt = runtime(Mode::Deterministic);
    let bytes = with_module(patrol_guests::BAD_WASI, &uncompilable_module());
    let e = rt
        .load_bytes("wasi+", &bytes, Limits::default())
        .unwrap_err();
    assert!(matches!(e.kind, ErrorKind::ForbiddenImport { .. }), "{e}");
}

#[test]
fn another_world_is_refused_before_compiling() {
    let rt = runtime(Mode::Deterministic);
    let bytes = with_module(patrol_guests::BAD_WORLD, &uncompilable_module());
    let e = rt
        .load_bytes("world+", &bytes, Limits::default())
        .unwrap_err();
    assert!(matches!(e.kind, ErrorKind::WrongWorld(_)), "{e}");
}

#[test]
fn function_bomb_is_refused_before_compiling() {
    // 300,000 empty functions (the probe's bomb took 30 s and 1.7 GB to compile) inside a
    // guest of the right world.
    let rt = runtime(Mode::Deterministic);
    let bomb = with_module(
        patrol_guests::SCRIPTED_UNIFORM,
        &core_module(300_000, &[0, 0x0b]),
    );
    let e = rt.load_bytes("bomb", &bomb, Limits::default()).unwrap_err();
    match &e.kind {
        ErrorKind::TooLarge {
            what, limit, field, ..
        } => {
            assert_eq!(what, "functions");
            assert_eq!(*limit, Limits::default().max_functions);
            assert_eq!(field, "max_functions");
        }
        other => panic!("expected TooLarge, got {other:?}"),
    }
    assert!(e.to_string().contains("max_functions"), "{e}");
    // The same bound at any size: the code, the bytes, the nesting.
    let few = with_module(
        patrol_guests::SCRIPTED_UNIFORM,
        &core_module(50, &[0, 0x0b]),
    );
    for (limits, field) in [
        (
            Limits {
                max_code_bytes: 100,
                ..Limits::default()
            },
            "max_code_bytes",
        ),
        (
            Limits {
                max_component_bytes: 1_000,
                ..Limits::default()
            },
            "max_component_bytes",
        ),
        (
            Limits {
                max_nesting: 1,
                ..Limits::default()
            },
            "max_nesting",
        ),
    ] {
        let e = rt.load_bytes("few", &few, limits).unwrap_err();
        assert!(
            matches!(&e.kind, ErrorKind::TooLarge { field: f, .. } if f == field),
            "{field}: {e}"
        );
    }
    // Within the bounds the same guest loads and plays.
    let guest = rt.load_bytes("few", &few, Limits::default()).unwrap();
    assert!(guest.instantiate().unwrap().act(&[0.0]).is_ok());
}

// ---- layouts ----

#[test]
fn a_layout_whose_size_overflows_is_refused_at_load() {
    let rt = runtime(Mode::Deterministic);
    let e = load_err(&rt, "bad-layout", Limits::default());
    match &e.kind {
        ErrorKind::InvalidOutput { call, reason } => {
            assert_eq!(*call, "get-layout");
            assert!(reason.contains("parameters"), "{reason}");
        }
        other => panic!("expected InvalidOutput, got {other:?}"),
    }
    assert!(e.to_string().contains("bad-layout"), "{e}");
}

#[test]
fn a_layout_whose_layers_do_not_chain_is_refused_at_load() {
    let rt = runtime(Mode::Deterministic);
    let e = load_err(&rt, "bad-chain", Limits::default());
    assert!(
        e.to_string()
            .contains("layer 1 has 5 inputs but layer 0 has 4 outputs"),
        "{e}"
    );
    assert!(e.to_string().contains("bad-chain"), "{e}");
}

// ---- bounded answers ----

#[test]
fn a_huge_refusal_is_cut_to_one_bounded_line() {
    let rt = runtime(Mode::Deterministic);
    let guest = builtin(
        &rt,
        "bad-refusal",
        Limits {
            memory_bytes: 128 << 20,
            ..Limits::default()
        },
    );
    let mut inst = guest.instantiate().unwrap();
    let e = inst.fit(1, &ActionSpace::Discrete { n: 2 }).unwrap_err();
    let text = e.to_string();
    assert!(text.len() < 2_000, "{} bytes", text.len());
    assert!(!text.contains('\n'), "one line");
    assert!(
        text.contains("bad-refusal") && text.contains("bytes in all"),
        "{text}"
    );
}

#[test]
fn aliasing_lists_are_refused_without_being_copied() {
    let rt = runtime(Mode::Deterministic);
    let guest = builtin(&rt, "bad-alias", Limits::default());
    let mut inst = guest.instantiate().unwrap();
    let (e, peak) = peak_during(|| inst.act(&[0.0]).unwrap_err());
    assert!(
        matches!(
            e.kind,
            ErrorKind::WrongOutputLength {
                call: "act",
                expected: 1,
                got: 15_728_640,
                ..
            }
        ),
        "{e}"
    );
    // Two lists of 60 MiB each were on offer; the host took none of it.
    assert!(peak < 1 << 20, "the host allocated {peak} bytes");
}

// ---- set-params that lies ----

#[test]
fn set_params_that_keeps_old_values_is_caught_by_name() {
    let rt = runtime(Mode::Deterministic);
    let guest = builtin(&rt, "bad-set-params", Limits::default());
    let mut inst = guest.instantiate().unwrap();
    let e = inst.set_params(&[0.5, -0.5]).unwrap_err();
    assert!(
        matches!(
            &e.kind,
            ErrorKind::InvalidOutput {
                call: "set-params",
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("bad-set-params"), "{e}");
    // And it cannot be baked into a bot.
    let layout = guest.layout().unwrap().clone();
    let e = guest.bake("b", &layout, &[0.5, -0.5], info()).unwrap_err();
    assert!(e.to_string().contains("bad-set-params"), "{e}");
}

// ---- budgets ----

#[test]
fn endless_loop_runs_out_of_fuel_and_the_host_carries_on() {
    for mode in [Mode::Deterministic, Mode::Fuel] {
        let rt = runtime(mode);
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
        let rt = Runtime::new(RuntimeConfig {
            mode: Mode::Timed,
            epoch_tick_ms: tick,
            ..RuntimeConfig::default()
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
fn a_full_pool_is_a_host_error_not_the_guests() {
    let rt = Runtime::new(RuntimeConfig {
        pool_instances: 2,
        ..RuntimeConfig::default()
    })
    .unwrap();
    let mlp = builtin(&rt, "mlp", Limits::default());
    let held: Vec<_> = (0..2).map(|_| mlp.instantiate().unwrap()).collect();
    let e = mlp.instantiate().err().expect("the pool is full");
    match &e.kind {
        ErrorKind::Host(m) => assert!(m.contains("pool_instances"), "{m}"),
        other => panic!("expected Host, got {other:?}"),
    }
    drop(held);
    assert!(mlp.instantiate().is_ok(), "instances come back to the pool");
}

// ---- answers that are wrong ----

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
    let mut layout = Layout::mlp(3, &[4], Activation::Tanh, Head::Categorical { n: 2 });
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

/// Parameters from a fixed formula (no generator needed).
fn params_for(layout: &Layout) -> Vec<f32> {
    (0..layout.param_count())
        .map(|i| ((i as f32) * 0.618).sin() * 0.5)
        .collect()
}

#[test]
fn deterministic_mode_replays_bit_for_bit() {
    let rt = runtime(Mode::Deterministic);
    let mlp = builtin(&rt, "mlp", Limits::default());
    let layout = Layout::mlp(6, &[16, 16], Activation::Tanh, Head::Categorical { n: 5 });
    let params = params_for(&layout);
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

// ---- bot files ----

fn info() -> BotInfo {
    BotInfo {
        game: "matching-pennies".into(),
        player: 1,
        method: "init".into(),
        seed: 3,
        extra: serde_json::Value::Null,
    }
}

#[test]
fn a_baked_bot_plays_its_parameters_and_a_stripped_one_is_not_a_bot() {
    let rt = runtime(Mode::Deterministic);
    let mlp = builtin(&rt, "mlp", Limits::default());
    let layout = Layout::mlp(1, &[8], Activation::Tanh, Head::Categorical { n: 2 });
    let params = params_for(&layout);
    let bytes = mlp.bake("mp", &layout, &params, info()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bot.wasm");
    std::fs::write(&path, &bytes).unwrap();
    let bot = rt.load_bot_file(&path, Limits::default()).unwrap();
    assert_eq!(bot.bot().unwrap().meta.method, "init");
    assert_eq!(bot.instantiate().unwrap().params().unwrap(), params);

    // Stripping the section (as wasm-tools strip does) leaves a plain, untrained guest.
    let (component, _) = patrol_runtime::bot::read_bot(&bytes).unwrap();
    let stripped = dir.path().join("stripped.wasm");
    std::fs::write(&stripped, component).unwrap();
    let e = rt.load_bot_file(&stripped, Limits::default()).unwrap_err();
    assert_eq!(e.kind, ErrorKind::NotABot);
    assert!(e.to_string().contains("wasm-tools strip"), "{e}");
    assert!(
        rt.load_file(&stripped, Limits::default())
            .unwrap()
            .bot()
            .is_none()
    );
}

/// A certificate for the bot with `content_hash` (the fields a vendor reads; values made up).
fn certificate_for(hash: &str) -> patrol_runtime::Certificate {
    use patrol_runtime::certificate::*;
    Certificate {
        format: CERTIFICATE_FORMAT.into(),
        bot: BoundBot {
            content_hash: hash.into(),
            game: "matching-pennies".into(),
            player: 1,
            method: "patrol".into(),
            seed: 3,
            run_id: None,
        },
        partner: None,
        value_kind: "payoff".into(),
        value_range: [-1.0, 1.0],
        estimate: ValueClaim {
            value: 0.0,
            episodes: 1000,
            confidence: 0.95,
            epsilon: 0.086,
            seed: 1,
        },
        training_gap: None,
        lower_bound: Some(-0.1),
        basis: "a test".into(),
        exact_worst_case: None,
        audit: vec![],
        created: "2026-12-17T00:00:00Z".into(),
        signature: None,
    }
}

#[test]
fn an_embedded_certificate_is_what_the_vendor_reads_and_only_for_its_own_bot() {
    let rt = runtime(Mode::Fuel);
    let mlp = builtin(&rt, "mlp", Limits::default());
    let layout = Layout::mlp(1, &[], Activation::Tanh, Head::Categorical { n: 2 });
    let bytes = mlp
        .bake("mp", &layout, &[0.5, -0.5, 0.1, 0.2], info())
        .unwrap();
    let plain = rt.load_bytes("bot", &bytes, Limits::default()).unwrap();
    assert!(plain.certificate().is_none());
    let mut cert = certificate_for(plain.content_hash());
    cert.sign(&[9u8; 32]);
    let certified = patrol_runtime::bot::embed_certificate(&bytes, &cert).unwrap();
    let guest = rt
        .load_bytes("certified", &certified, Limits::default())
        .unwrap();
    // Embedding does not change what the certificate names.
    assert_eq!(guest.content_hash(), plain.content_hash());
    assert_ne!(guest.sha256(), plain.sha256());
    assert_eq!(guest.certificate(), Some(&cert));
    let public = patrol_runtime::certificate::public_key_of(&[9u8; 32]);
    guest
        .certificate()
        .unwrap()
        .verify_signature(&public)
        .unwrap();
    assert!(guest.instantiate().unwrap().params().unwrap() == vec![0.5, -0.5, 0.1, 0.2]);

    // A certificate of another bot cannot be embedded...
    let other = certificate_for(&"0".repeat(64));
    let e = patrol_runtime::bot::embed_certificate(&bytes, &other).unwrap_err();
    assert!(e.to_string().contains("does not fit"), "{e}");
    // ...and one written in by hand (not naming the file) is not returned.
    let (component, bot) = patrol_runtime::bot::read_bot(&bytes).unwrap();
    let bot = bot.unwrap();
    let mut meta = bot.meta.clone();
    meta.certificate = Some(Box::new(other));
    let forged = patrol_runtime::bot::write_bot(&component, &meta, &bot.params).unwrap();
    let g = rt.load_bytes("forged", &forged, Limits::default()).unwrap();
    assert!(g.certificate().is_none());
    // New parameters change the content hash: the certificate no longer names the bot.
    let retrained = patrol_runtime::bot::write_bot(
        &certified,
        &guest.bot().unwrap().meta,
        &[0.4, -0.5, 0.1, 0.2],
    )
    .unwrap();
    let g = rt
        .load_bytes("retrained", &retrained, Limits::default())
        .unwrap();
    assert_ne!(g.content_hash(), plain.content_hash());
    assert!(g.certificate().is_none());
    // Stripped of its section, it is not a bot, so not certified.
    let (component, _) = patrol_runtime::bot::read_bot(&certified).unwrap();
    let g = rt
        .load_bytes("stripped", &component, Limits::default())
        .unwrap();
    assert!(g.certificate().is_none() && g.bot().is_none());
}

#[test]
fn a_bot_whose_metadata_layout_overflows_is_refused() {
    let rt = runtime(Mode::Deterministic);
    let mlp = builtin(&rt, "mlp", Limits::default());
    let layout = Layout::mlp(1, &[], Activation::Tanh, Head::Categorical { n: 2 });
    let bytes = mlp.bake("mp", &layout, &[0.0; 4], info()).unwrap();
    let (component, bot) = patrol_runtime::bot::read_bot(&bytes).unwrap();
    let mut meta = bot.unwrap().meta;
    meta.layout.layers = vec![
        patrol_runtime::Layer {
            inputs: 1,
            outputs: 1 << 31,
            activation: Activation::Tanh,
        },
        patrol_runtime::Layer {
            inputs: 1 << 31,
            outputs: u32::MAX,
            activation: Activation::Tanh,
        },
        patrol_runtime::Layer {
            inputs: u32::MAX,
            outputs: 2,
            activation: Activation::Identity,
        },
    ];
    let forged = patrol_runtime::bot::write_bot(&component, &meta, &[0.0]).unwrap();
    let e = rt
        .load_bytes("forged", &forged, Limits::default())
        .unwrap_err();
    assert!(matches!(e.kind, ErrorKind::BadBotFile(_)), "{e}");
}

// ---- the compile cache ----

#[test]
fn the_compile_cache_serves_intact_artifacts_and_recompiles_tampered_ones() {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("cache");
    let rt = Runtime::new(RuntimeConfig {
        cache_dir: Some(cache.clone()),
        ..RuntimeConfig::default()
    })
    .unwrap();
    let first = rt
        .load_bytes("mlp", patrol_guests::MLP, Limits::default())
        .unwrap();
    assert!(!first.from_cache());
    let second = rt
        .load_bytes("mlp", patrol_guests::MLP, Limits::default())
        .unwrap();
    assert!(second.from_cache());
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(&cache).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o700, "owner-only");
    }

    // Flip one byte of the compiled code: it must not run; the guest is compiled again.
    let artifact = std::fs::read_dir(&cache)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "cwasm"))
        .expect("an artifact");
    let mut bytes = std::fs::read(&artifact).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x5a;
    std::fs::write(&artifact, &bytes).unwrap();
    let third = rt
        .load_bytes("mlp", patrol_guests::MLP, Limits::default())
        .unwrap();
    assert!(!third.from_cache(), "a tampered artifact was used");
    assert!(third.instantiate().unwrap().act(&[0.0]).is_ok());
    // ...and the cache holds a good one again.
    let fourth = rt
        .load_bytes("mlp", patrol_guests::MLP, Limits::default())
        .unwrap();
    assert!(fourth.from_cache());
}

// ---- settings ----

#[test]
fn settings_out_of_range_are_typed_errors() {
    let e = Runtime::new(RuntimeConfig {
        pool_instances: 0,
        ..RuntimeConfig::default()
    })
    .err()
    .expect("refused");
    assert!(
        matches!(
            e,
            ConfigError::OutOfRange {
                field: "pool_instances",
                ..
            }
        ),
        "{e}"
    );
    let e = Limits::from_json("[1, 2, 3]").unwrap_err();
    assert!(e.to_string().contains("JSON object"), "{e}");
    assert!(
        Limits::from_json(r#"{"fuel_per_call": 7}"#)
            .unwrap()
            .fuel_per_call
            == 7
    );
    assert!(Limits::from_json(r#"{"fuel": 7}"#).is_err());
}

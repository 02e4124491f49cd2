//! `patrol bench`: speed figures as ratios against baselines measured in the same run.

use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use clap::{Args, ValueEnum};
use patrol_learn::init::init_params;
use patrol_learn::native::NativeMlp;
use patrol_runtime::{
    ActionSpace, Activation, Head, Instance, Layout, Limits, Mode, Runtime, RuntimeConfig,
};
use serde_json::json;

#[derive(Clone, Copy, ValueEnum)]
pub enum Suite {
    /// Sandboxed `act` against native, the boundary cost, instantiation.
    Runtime,
    /// Simulator speed of the physics games and the macro simulator, with random actions.
    Games,
    /// PPO update throughput against PyTorch's figures, and rollout speed on 1 and 2 threads.
    Learn,
}

#[derive(Args)]
pub struct BenchArgs {
    #[arg(value_enum, default_value_t = Suite::Runtime)]
    pub suite: Suite,
    /// Calls per round and variant for `runtime` (default 2,000), steps per game for
    /// `games` (default 20,000); more is steadier and slower.
    #[arg(long)]
    pub iters: Option<u32>,
    /// Interleaved rounds for `runtime`: every round times each variant once, and each
    /// figure is the best round.
    #[arg(long, default_value_t = 100)]
    pub rounds: u32,
    /// Print JSON only.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: BenchArgs) -> Result<()> {
    match a.suite {
        Suite::Runtime => runtime_suite(a.iters.unwrap_or(2_000).max(100), a.rounds.max(1), a.json),
        Suite::Games => crate::bench_games::run(
            u64::from(a.iters.unwrap_or(20_000).clamp(100, 20_000)),
            a.json,
        ),
        Suite::Learn => learn_suite(a.json),
    }
}

fn learn_suite(json_only: bool) -> Result<()> {
    let rows = patrol_learn::bench::bench_learn();
    if !json_only {
        println!("learning benchmark (380-64-64-17 actor, 380-64-64-1 critic)");
        for r in &rows {
            println!(
                "  {:<40} mb {:>5} threads {} {:>11.0}/s {}",
                r.what,
                r.minibatch
                    .map(|m| m.to_string())
                    .unwrap_or_else(|| "-".into()),
                r.threads,
                r.per_sec,
                r.ratio_to_pytorch
                    .map(|x| format!("{x:.2}× PyTorch"))
                    .unwrap_or_default()
            );
        }
    }
    println!("{}", serde_json::to_string(&rows)?);
    Ok(())
}

/// The best of `reps` runs of `f`, per call, in nanoseconds. The minimum is the least
/// disturbed by other load on a shared machine.
fn best_ns(reps: u32, iters: u32, mut f: impl FnMut()) -> f64 {
    // Warm up caches and branch predictors.
    for _ in 0..iters / 10 {
        f();
    }
    (0..reps)
        .map(|_| per_call_ns(iters, &mut f))
        .fold(f64::INFINITY, f64::min)
}

/// `iters` calls of `f`, per call, in nanoseconds of wall-clock time.
fn per_call_ns(iters: u32, mut f: impl FnMut()) -> f64 {
    let t = Instant::now();
    for _ in 0..iters {
        f();
    }
    t.elapsed().as_nanos() as f64 / f64::from(iters)
}

/// One timed variant: runs the given number of calls and answers nanoseconds per call.
type Variant<'a> = Box<dyn FnMut(u32) -> Result<f64> + 'a>;

/// What [`interleaved`] measured: each variant's best round, and the median over rounds of
/// its time divided by the first variant's time in the same round.
struct Interleaved {
    best: Vec<f64>,
    median_ratio: Vec<f64>,
}

/// Times all variants in `rounds` interleaved rounds of `iters` calls each, after one
/// untimed warm-up round. Interleaving gives every variant the same machine state (clock
/// frequency, other load, the epoch ticker, which runs while the timed runtime lives); the
/// starting variant rotates from round to round so none always runs first or after the same
/// neighbour. (Timed one after the other, the timed variant alone ran with the ticker's 1 ms
/// wake-ups, which slow any code on this 2-core VM by up to ~0.5–1 µs per call: most of the
/// timed mode's apparent cost then.)
///
/// Two summaries: the best round of each variant, and the median of the per-round ratios to
/// the first variant. The best rounds are the figures of a quiet machine; the paired ratios
/// hold when the machine's speed changes for seconds at a time (seen on this VM: every
/// variant up to 2x slower for a while), where the best rounds of two variants may come from
/// different phases.
fn interleaved(rounds: u32, iters: u32, variants: &mut [Variant<'_>]) -> Result<Interleaved> {
    for v in variants.iter_mut() {
        v(iters)?;
    }
    let k = variants.len();
    let mut best = vec![f64::INFINITY; k];
    let mut ratios = vec![Vec::with_capacity(rounds as usize); k];
    let mut round = vec![0.0; k];
    for r in 0..rounds as usize {
        for j in 0..k {
            let i = (r + j) % k;
            round[i] = variants[i](iters)?;
            best[i] = best[i].min(round[i]);
        }
        for i in 0..k {
            ratios[i].push(round[i] / round[0]);
        }
    }
    let median_ratio = ratios
        .iter_mut()
        .map(|v| {
            v.sort_by(f64::total_cmp);
            v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
        })
        .collect();
    Ok(Interleaved { best, median_ratio })
}

fn runtime_suite(iters: u32, rounds: u32, json_only: bool) -> Result<()> {
    let reps = 7;
    let layout = Layout::mlp(
        380,
        &[64, 64],
        Activation::Tanh,
        Head::Categorical { n: 17 },
    );
    let params = init_params(&layout, 1, 1.0);
    let obs: Vec<f32> = (0..380).map(|i| ((i as f32) * 0.37).sin()).collect();

    // Native: the guest's own forward code compiled for the host.
    let mut native = NativeMlp::new(&layout, &params).map_err(|e| anyhow!(e))?;

    let mlp_in = |mode: Mode| -> Result<Instance> {
        let runtime = Runtime::new(RuntimeConfig {
            mode,
            ..RuntimeConfig::default()
        })
        .map_err(|e| anyhow!(e))?;
        let guest = runtime.load_bytes("builtin:mlp", patrol_guests::MLP, Limits::default())?;
        let mut inst = guest.instantiate()?;
        inst.configure("bench", &layout)?;
        inst.set_params(&params)?;
        Ok(inst)
    };
    let mut trusted = mlp_in(Mode::Trusted)?;
    let mut fuel = mlp_in(Mode::Deterministic)?;
    let mut epoch = mlp_in(Mode::Timed)?;

    // The boundary alone: 380 floats in, a point mass out, nothing computed.
    let runtime = Runtime::new(RuntimeConfig::default()).map_err(|e| anyhow!(e))?;
    let constant = runtime.load_bytes(
        "builtin:constant",
        patrol_guests::SCRIPTED_CONSTANT,
        Limits::default(),
    )?;
    let mut c = constant.instantiate()?;
    c.fit(380, &ActionSpace::Discrete { n: 17 })?;

    let obs = &obs;
    let act = |inst: &mut Instance, n: u32| -> Result<f64> {
        let mut failed = None;
        let ns = per_call_ns(n, || {
            if let Err(e) = inst.act(std::hint::black_box(obs)) {
                failed = Some(e);
            }
        });
        match failed {
            Some(e) => Err(e.into()),
            None => Ok(ns),
        }
    };
    let timed = interleaved(
        rounds,
        iters,
        &mut [
            Box::new(|n| {
                Ok(per_call_ns(n, || {
                    std::hint::black_box(native.forward(std::hint::black_box(obs)));
                }))
            }),
            Box::new(|n| act(&mut trusted, n)),
            Box::new(|n| act(&mut fuel, n)),
            Box::new(|n| act(&mut epoch, n)),
            Box::new(|n| {
                Ok(per_call_ns(n, || {
                    let _ = std::hint::black_box(c.act(std::hint::black_box(obs)));
                }))
            }),
        ],
    )?;
    let [native_ns, trusted_ns, fuel_ns, epoch_ns, boundary_ns] = timed.best[..] else {
        unreachable!("five variants")
    };
    let [_, paired_trusted, paired_fuel, paired_epoch, _] = timed.median_ratio[..] else {
        unreachable!("five variants")
    };
    drop((trusted, fuel, epoch));

    // Instantiation of a compiled guest (InstancePre + pooling), and the deserialisation of
    // a precompiled one.
    let inst_iters = iters;
    let mlp = runtime.load_bytes("builtin:mlp", patrol_guests::MLP, Limits::default())?;
    let instantiate_ns = best_ns(reps, inst_iters, || {
        std::hint::black_box(mlp.instantiate().expect("instantiate"));
    });
    let compiled = runtime
        .precompile(patrol_guests::MLP)
        .map_err(|e| anyhow!(e))?;
    let deserialize_ns = best_ns(3, 50, || {
        // SAFETY: `compiled` was produced just above by the same runtime.
        std::hint::black_box(
            unsafe { runtime.deserialize_component(&compiled) }.expect("deserialize"),
        );
    });
    let compile = {
        let t = Instant::now();
        runtime
            .precompile(patrol_guests::MLP)
            .map_err(|e| anyhow!(e))?;
        t.elapsed()
    };

    let us = |ns: f64| ns / 1000.0;
    let report = json!({
        "mlp": "380-64-64-17 tanh, categorical",
        "iters": iters,
        "rounds": rounds,
        "native_forward_us": us(native_ns),
        "act_trusted_us": us(trusted_ns),
        "act_fuel_us": us(fuel_ns),
        "act_epoch_us": us(epoch_ns),
        "ratio_trusted_vs_native": trusted_ns / native_ns,
        "ratio_fuel_vs_native": fuel_ns / native_ns,
        "ratio_epoch_vs_native": epoch_ns / native_ns,
        "paired_median_ratio_trusted_vs_native": paired_trusted,
        "paired_median_ratio_fuel_vs_native": paired_fuel,
        "paired_median_ratio_epoch_vs_native": paired_epoch,
        "boundary_call_380_floats_us": us(boundary_ns),
        "instantiate_us": us(instantiate_ns),
        "deserialize_precompiled_us": us(deserialize_ns),
        "compile_ms": compile.as_secs_f64() * 1000.0,
        "goals": {
            "act_with_limits_vs_native": "<= 1.3",
            "boundary_us": "<= 1.0",
            "instantiate_us": "<= 20",
        },
    });
    if json_only {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    let d = |ns: f64| format!("{:>9.2} µs", us(ns));
    println!(
        "runtime benchmark (best of {rounds} interleaved rounds × {iters} calls; MLP 380-64-64-17;"
    );
    println!(
        "  paired: the median over rounds of the variant's time / native's in the same round)"
    );
    println!("  native forward (same code)     {}", d(native_ns));
    println!(
        "  act, sandbox, no limits        {}   {:.2}× native, paired {:.2}×",
        d(trusted_ns),
        trusted_ns / native_ns,
        paired_trusted
    );
    println!(
        "  act, sandbox, fuel             {}   {:.2}× native, paired {:.2}×  (goal ≤ 1.3×)",
        d(fuel_ns),
        fuel_ns / native_ns,
        paired_fuel
    );
    println!(
        "  act, sandbox, epoch deadline   {}   {:.2}× native, paired {:.2}×  (goal ≤ 1.3×)",
        d(epoch_ns),
        epoch_ns / native_ns,
        paired_epoch
    );
    println!(
        "  boundary, 380 floats in        {}   (goal ≤ 1 µs)",
        d(boundary_ns)
    );
    println!(
        "  instantiate compiled guest     {}   (goal ≤ 20 µs)",
        d(instantiate_ns)
    );
    println!("  deserialize precompiled        {}", d(deserialize_ns));
    println!(
        "  compile the MLP guest          {:>9.2} ms",
        Duration::as_secs_f64(&compile) * 1000.0
    );
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}

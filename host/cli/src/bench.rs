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
    /// Calls per measurement for `runtime`, steps per game for `games` (more is steadier
    /// and slower).
    #[arg(long, default_value_t = 20_000)]
    pub iters: u32,
    /// Print JSON only.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: BenchArgs) -> Result<()> {
    match a.suite {
        Suite::Runtime => runtime_suite(a.iters.max(100), a.json),
        Suite::Games => crate::bench_games::run(u64::from(a.iters.clamp(100, 20_000)), a.json),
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
        .map(|_| {
            let t = Instant::now();
            for _ in 0..iters {
                f();
            }
            t.elapsed().as_nanos() as f64 / f64::from(iters)
        })
        .fold(f64::INFINITY, f64::min)
}

fn runtime_suite(iters: u32, json_only: bool) -> Result<()> {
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
    let native_ns = best_ns(reps, iters, || {
        std::hint::black_box(native.forward(std::hint::black_box(&obs)));
    });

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
    let act_ns = |mode: Mode| -> Result<f64> {
        let mut inst = mlp_in(mode)?;
        let mut failed = None;
        let ns = best_ns(reps, iters, || {
            if let Err(e) = inst.act(&obs) {
                failed = Some(e);
            }
        });
        match failed {
            Some(e) => Err(e.into()),
            None => Ok(ns),
        }
    };
    let trusted_ns = act_ns(Mode::Trusted)?;
    let fuel_ns = act_ns(Mode::Deterministic)?;
    let epoch_ns = act_ns(Mode::Timed)?;

    // The boundary alone: 380 floats in, a point mass out, nothing computed.
    let runtime = Runtime::new(RuntimeConfig::default()).map_err(|e| anyhow!(e))?;
    let constant = runtime.load_bytes(
        "builtin:constant",
        patrol_guests::SCRIPTED_CONSTANT,
        Limits::default(),
    )?;
    let mut c = constant.instantiate()?;
    c.fit(380, &ActionSpace::Discrete { n: 17 })?;
    let boundary_ns = best_ns(reps, iters, || {
        let _ = std::hint::black_box(c.act(&obs));
    });

    // Instantiation of a compiled guest (InstancePre + pooling), and the deserialisation of
    // a precompiled one.
    let inst_iters = (iters / 10).max(100);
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
        "native_forward_us": us(native_ns),
        "act_trusted_us": us(trusted_ns),
        "act_fuel_us": us(fuel_ns),
        "act_epoch_us": us(epoch_ns),
        "ratio_trusted_vs_native": trusted_ns / native_ns,
        "ratio_fuel_vs_native": fuel_ns / native_ns,
        "ratio_epoch_vs_native": epoch_ns / native_ns,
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
    println!("runtime benchmark (best of {reps} × {iters} calls; MLP 380-64-64-17)");
    println!("  native forward (same code)     {}", d(native_ns));
    println!(
        "  act, sandbox, no limits        {}   {:.2}× native",
        d(trusted_ns),
        trusted_ns / native_ns
    );
    println!(
        "  act, sandbox, fuel             {}   {:.2}× native  (goal ≤ 1.3×)",
        d(fuel_ns),
        fuel_ns / native_ns
    );
    println!(
        "  act, sandbox, epoch deadline   {}   {:.2}× native  (goal ≤ 1.3×)",
        d(epoch_ns),
        epoch_ns / native_ns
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

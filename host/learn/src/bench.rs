//! Learning benchmarks (wired into `patrol bench learn`): PPO update throughput of a
//! 380-64-64-17 categorical actor with a 380-64-64-1 critic, fused path and candle autograd
//! path, rollout throughput on a toy game, each at a given thread count, and the policy forward
//! of each game's network against the scalar activation it had before (one thread).
//!
//! "Samples per second" counts minibatch rows through one gradient step (forward, loss,
//! backward, global-norm clip, Adam on actor and critic), as CleanRL's update loop does.
//! The peer is PyTorch running CleanRL's update for the same networks: the figures recorded
//! for this machine when the work was specified ([`PYTORCH_PEER`]), or, with `patrol bench
//! learn --pytorch PYTHON`, [`PYTORCH_SCRIPT`] run round by round alongside this benchmark.

use std::time::{Duration, Instant};

use candle_core::{DType, Device, Tensor};
use candle_nn::Optimizer;
use patrol_runtime::{Activation, Distribution, Head, Layout};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::init::{ACTOR_OUTPUT_GAIN, init_params};
use crate::learner::default_critic;
use crate::mirror::Mirror;
use crate::net::{Adam, NetLayout};
use crate::ppo::{
    LossCoefs, Objective, Prepared, UpdateBuffers, UpdateSettings, candle_loss, run_epochs,
};
use crate::rollout::{FixedPlayer, RolloutConfig, collect};

/// PyTorch 2.15's samples/s as recorded for this machine in the learning core's
/// specification: `(minibatch, threads, samples_per_sec)`. Run alongside,
/// [`PYTORCH_SCRIPT`] has measured less here (see the README).
pub const PYTORCH_PEER: [(usize, usize, f64); 4] = [
    (512, 1, 88_000.0),
    (2048, 1, 156_000.0),
    (512, 2, 134_000.0),
    (2048, 2, 278_000.0),
];

/// `scripts/pytorch_ppo_update.py`: CleanRL's update loop for the same networks, data and
/// loss in PyTorch, embedded so that the CLI can feed it to any Python (`python -`).
pub const PYTORCH_SCRIPT: &str = include_str!("../../../scripts/pytorch_ppo_update.py");

/// The benchmark networks: 380-64-64-17 categorical actor, 380-64-64-1 critic.
pub fn bench_layout() -> Layout {
    Layout::mlp(
        380,
        &[64, 64],
        Activation::Tanh,
        Head::Categorical { n: 17 },
    )
}

fn batch(rows: usize, seed: u64) -> Prepared {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut normal = |n: usize| -> Vec<f32> {
        (0..n)
            .map(|_| rng.sample::<f32, _>(rand_distr::StandardNormal))
            .collect()
    };
    let obs = normal(rows * 380);
    let advantages = normal(rows);
    let returns = normal(rows);
    let values = normal(rows);
    let mut rng = ChaCha8Rng::seed_from_u64(seed + 1);
    Prepared {
        rows,
        obs_size: 380,
        action_size: 1,
        obs,
        actions: (0..rows).map(|_| rng.random_range(0..17) as f32).collect(),
        log_probs: (0..rows)
            .map(|_| -(17.0f32).ln() + rng.random_range(-0.1..0.1))
            .collect(),
        advantages,
        returns,
        values,
    }
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .expect("worker threads")
}

const MIN_TIME: Duration = Duration::from_millis(600);

/// Items per second of `once` (which answers how many items it processed), after one
/// untimed warm-up call, over at least [`MIN_TIME`].
fn rate(mut once: impl FnMut() -> u64) -> f64 {
    once();
    let t = Instant::now();
    let mut items = 0;
    while t.elapsed() < MIN_TIME {
        items += once();
    }
    items as f64 / t.elapsed().as_secs_f64()
}

/// Fused PPO update throughput (samples/s) at `minibatch` rows on `threads` threads.
pub fn bench_ppo_update(minibatch: usize, threads: usize) -> f64 {
    let layout = bench_layout();
    let critic_layout = default_critic(&layout);
    let (an, cn) = (NetLayout::new(&layout), NetLayout::new(&critic_layout));
    let mut ap = init_params(&layout, 1, ACTOR_OUTPUT_GAIN);
    let mut cp = init_params(&critic_layout, 2, 1.0);
    let (mut aa, mut ca) = (Adam::new(an.total, 1e-5), Adam::new(cn.total, 1e-5));
    let data = batch(minibatch * 4, 3);
    let settings = UpdateSettings {
        coefs: LossCoefs {
            objective: Objective::ClippedSurrogate,
            clip_coef: 0.2,
            clip_vloss: true,
            ent_coef: 0.0,
            vf_coef: 0.5,
        },
        epochs: 1,
        num_minibatches: 4,
        norm_adv: true,
        adv_std_floor: 0.0,
        log_std_min: None,
        max_grad_norm: 0.5,
        target_kl: None,
        lr: 3e-4,
        freeze_actor: false,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut buf = UpdateBuffers::default();
    pool(threads).install(|| {
        let once = || {
            run_epochs(
                &an, &mut ap, &mut aa, &cn, &mut cp, &mut ca, &data, &settings, None, &mut rng,
                &mut buf,
            )
            .rows
        };
        rate(once)
    })
}

/// The same update through candle's autograd and candle-nn's AdamW (weight decay 0, i.e.
/// Adam), without gradient clipping: the unfused baseline. Candle's matmul threads follow
/// `RAYON_NUM_THREADS` (else the physical core count) and run on the current rayon pool.
pub fn bench_candle_ppo_update(minibatch: usize, threads: usize) -> f64 {
    let layout = bench_layout();
    let critic_layout = default_critic(&layout);
    let actor = Mirror::new(
        &layout,
        &init_params(&layout, 1, ACTOR_OUTPUT_GAIN),
        DType::F32,
    )
    .expect("mirror");
    let critic = Mirror::new(
        &critic_layout,
        &init_params(&critic_layout, 2, 1.0),
        DType::F32,
    )
    .expect("mirror");
    let mut vars = actor.vars();
    vars.extend(critic.vars());
    let mut opt = candle_nn::AdamW::new(
        vars,
        candle_nn::ParamsAdamW {
            lr: 3e-4,
            weight_decay: 0.0,
            eps: 1e-5,
            ..Default::default()
        },
    )
    .expect("adamw");
    let d = batch(minibatch, 3);
    let obs = Tensor::from_slice(&d.obs, (minibatch, 380), &Device::Cpu).expect("tensor");
    let coefs = LossCoefs {
        objective: Objective::ClippedSurrogate,
        clip_coef: 0.2,
        clip_vloss: true,
        ent_coef: 0.0,
        vf_coef: 0.5,
    };
    pool(threads).install(|| {
        let once = || {
            let loss = candle_loss(
                &actor,
                &critic,
                &obs,
                &d.actions,
                &d.log_probs,
                &d.advantages,
                &d.returns,
                &d.values,
                &coefs,
            )
            .expect("loss");
            opt.backward_step(&loss).expect("step");
            minibatch as u64
        };
        rate(once)
    })
}

/// Rollout steps/s on matching pennies: a 1-64-64-2 tanh policy (native, the guest's code)
/// against a fixed native opponent, 8 environments.
pub fn bench_rollout(threads: usize) -> f64 {
    let game = patrol_games::load_game("matching-pennies").expect("matching-pennies");
    let layout = Layout::mlp(1, &[64, 64], Activation::Tanh, Head::Categorical { n: 2 });
    let params = init_params(&layout, 1, ACTOR_OUTPUT_GAIN);
    let opp = || {
        Ok(Box::new(FixedPlayer {
            label: "fixed".into(),
            distribution: Distribution::Categorical {
                logits: vec![0.0, 0.0],
            },
        }) as Box<dyn crate::player::Player>)
    };
    let cfg = RolloutConfig {
        envs: 8,
        steps_per_env: 4096,
        seed: 1,
        record_opponent: false,
    };
    let proto = std::sync::Mutex::new(game);
    pool(threads).install(|| {
        let once = || {
            let g = proto.lock().expect("game");
            collect(g.as_ref(), 0, &layout, &params, &opp, &cfg)
                .expect("rollout")
                .len() as u64
        };
        rate(once)
    })
}

/// One row of [`bench_learn`].
#[derive(Clone, Debug, Serialize)]
pub struct BenchRow {
    pub what: String,
    pub minibatch: Option<usize>,
    pub threads: usize,
    pub per_sec: f64,
    /// Against PyTorch's recorded figure ([`PYTORCH_PEER`]) for the same minibatch and
    /// threads, where there is one.
    pub ratio_to_pytorch: Option<f64>,
    /// Against PyTorch run alongside (`patrol bench learn --pytorch`): the median over rounds
    /// of this figure over PyTorch's in the same round.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ratio_to_pytorch_alongside: Option<f64>,
    /// Against a baseline run in the same invocation: how many times faster than it this
    /// figure is (the median over interleaved rounds of the baseline's time over this one's).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub vs_baseline: Vec<VsBaseline>,
}

/// A speed-up over a baseline measured alongside ([`BenchRow::vs_baseline`]).
#[derive(Clone, Debug, Serialize)]
pub struct VsBaseline {
    pub baseline: String,
    pub paired_speedup: f64,
}

/// Every learning benchmark, at minibatches 512 and 2048 and 1 and 2 threads.
pub fn bench_learn() -> Vec<BenchRow> {
    let mut rows = Vec::new();
    for &(mb, threads, peer) in &PYTORCH_PEER {
        let fused = bench_ppo_update(mb, threads);
        rows.push(BenchRow {
            what: "ppo update (fused), samples/s".into(),
            minibatch: Some(mb),
            threads,
            per_sec: fused,
            ratio_to_pytorch: Some(fused / peer),
            ratio_to_pytorch_alongside: None,
            vs_baseline: vec![],
        });
        let candle = bench_candle_ppo_update(mb, threads);
        rows.push(BenchRow {
            what: "ppo update (candle autograd), samples/s".into(),
            minibatch: Some(mb),
            threads,
            per_sec: candle,
            ratio_to_pytorch: Some(candle / peer),
            ratio_to_pytorch_alongside: None,
            vs_baseline: vec![],
        });
    }
    for threads in [1, 2] {
        rows.push(BenchRow {
            what: "rollout (matching pennies, 1-64-64-2), steps/s".into(),
            minibatch: None,
            threads,
            per_sec: bench_rollout(threads),
            ratio_to_pytorch: None,
            ratio_to_pytorch_alongside: None,
            vs_baseline: vec![],
        });
    }
    for (game, layout) in forward_layouts() {
        let f = bench_forward(&layout, 15);
        let kernels = if f.avx2 { "AVX2" } else { "baseline" };
        rows.push(BenchRow {
            what: format!(
                "policy forward ({game}, {}, {kernels}), forwards/s",
                net_name(&layout)
            ),
            minibatch: None,
            threads: 1,
            per_sec: 1e9 / f.native_ns,
            ratio_to_pytorch: None,
            ratio_to_pytorch_alongside: None,
            vs_baseline: vec![
                VsBaseline {
                    baseline: "the SSE2 code (the guest's)".into(),
                    paired_speedup: f.speedup_over_baseline,
                },
                VsBaseline {
                    baseline: "the scalar tanh".into(),
                    paired_speedup: f.speedup_over_scalar,
                },
            ],
        });
    }
    rows
}

/// The policy networks rollouts forward, by game: 64-64 tanh MLPs with each game's
/// observation and action sizes, and the 380-64-64-17 network of the other benchmarks.
pub fn forward_layouts() -> Vec<(&'static str, Layout)> {
    let gaussian = |dim: usize| Head::Gaussian {
        low: vec![-1.0; dim],
        high: vec![1.0; dim],
    };
    vec![
        (
            "pong",
            Layout::mlp(15, &[64, 64], Activation::Tanh, gaussian(2)),
        ),
        (
            "sumo-ants",
            Layout::mlp(39, &[64, 64], Activation::Tanh, gaussian(8)),
        ),
        (
            "starcraft",
            Layout::mlp(
                137,
                &[64, 64],
                Activation::Tanh,
                Head::Categorical { n: 30 },
            ),
        ),
        ("benchmark", bench_layout()),
    ]
}

fn net_name(layout: &Layout) -> String {
    let core = layout.to_core();
    let mut parts = vec![core.obs_size.to_string()];
    parts.extend(core.layers.iter().map(|l| l.outputs.to_string()));
    parts.join("-")
}

/// The forward pass as mlp-core computed it before its four-lane activation: the same dot
/// products ([`patrol_mlp_core::affine`]), then [`patrol_mlp_core::tanhf`] value by value.
/// The same bits as [`crate::native::NativeMlp::forward`] (tested): the baseline of
/// [`bench_forward`]. Layouts without observation normalisation only.
pub struct ScalarForward {
    layout: patrol_mlp_core::Layout,
    segments: patrol_mlp_core::Segments,
    params: Vec<f32>,
    bufs: [Vec<f32>; 2],
}

impl ScalarForward {
    pub fn new(layout: &Layout, params: &[f32]) -> Self {
        let layout = layout.to_core();
        assert!(!layout.obs_normalization, "layouts without normalisation");
        let width = layout.max_width();
        ScalarForward {
            segments: layout.segments(),
            layout,
            params: params.to_vec(),
            bufs: [vec![0.0; width], vec![0.0; width]],
        }
    }

    pub fn forward(&mut self, obs: &[f32]) -> &[f32] {
        let [a, b] = &mut self.bufs;
        let (mut src, mut dst) = (a, b);
        let mut width = 0;
        for (i, (layer, seg)) in self
            .layout
            .layers
            .iter()
            .zip(&self.segments.layers)
            .enumerate()
        {
            let n = layer.outputs as usize;
            let input = if i == 0 { obs } else { &src[..width] };
            patrol_mlp_core::affine(
                &self.params[seg.weights.clone()],
                &self.params[seg.bias.clone()],
                input,
                &mut dst[..n],
            );
            if layer.activation == patrol_mlp_core::Activation::Tanh {
                for y in &mut dst[..n] {
                    *y = patrol_mlp_core::tanhf(*y);
                }
            }
            width = n;
            std::mem::swap(&mut src, &mut dst);
        }
        &src[..width]
    }
}

/// [`bench_forward`]'s figures: the best round's time per forward (ns) of
/// [`crate::native::NativeMlp`] as training runs it (AVX2 where the CPU has it), of its
/// baseline code (four-lane activation, SSE2: what the guest runs) and of [`ScalarForward`],
/// and the medians over rounds of each baseline's time over the first's in the same round.
#[derive(Clone, Copy, Debug)]
pub struct ForwardTimes {
    pub native_ns: f64,
    pub baseline_ns: f64,
    pub scalar_ns: f64,
    pub speedup_over_baseline: f64,
    pub speedup_over_scalar: f64,
    pub avx2: bool,
}

/// Forwards of `layout` (its initial parameters) over 1,024 different observations drawn from
/// the standard normal, as a rollout's observations differ from step to step (one repeated
/// observation lets the branch predictor learn every branch of the scalar `tanhf`), in
/// `rounds` interleaved rounds of the three versions.
pub fn bench_forward(layout: &Layout, rounds: usize) -> ForwardTimes {
    let params = init_params(layout, 1, ACTOR_OUTPUT_GAIN);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let n = layout.obs_size as usize;
    let obs: Vec<f32> = (0..1024 * n)
        .map(|_| rng.sample::<f32, _>(rand_distr::StandardNormal))
        .collect();
    let native = || crate::native::NativeMlp::new(layout, &params).expect("a valid layout");
    let (mut fast, mut base) = (native(), native().baseline());
    let avx2 = fast.uses_avx2();
    let mut scalar = ScalarForward::new(layout, &params);
    let time = |f: &mut dyn FnMut(&[f32]) -> f32| {
        let t = Instant::now();
        let mut sink = 0.0;
        for _ in 0..4 {
            for o in obs.chunks_exact(n) {
                sink += f(std::hint::black_box(o));
            }
        }
        std::hint::black_box(sink);
        t.elapsed().as_secs_f64() * 1e9 / (4 * 1024) as f64
    };
    let (mut best, mut over_base, mut over_scalar) = ([f64::INFINITY; 3], vec![], vec![]);
    for _ in 0..rounds.max(1) {
        let a = time(&mut |o| fast.forward(o)[0]);
        let b = time(&mut |o| base.forward(o)[0]);
        let c = time(&mut |o| scalar.forward(o)[0]);
        best = [best[0].min(a), best[1].min(b), best[2].min(c)];
        over_base.push(b / a);
        over_scalar.push(c / a);
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    ForwardTimes {
        native_ns: best[0],
        baseline_ns: best[1],
        scalar_ns: best[2],
        speedup_over_baseline: median(over_base),
        speedup_over_scalar: median(over_scalar),
        avx2,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The forward benchmark's baseline computes what the network computes, bit for bit.
    #[test]
    fn the_scalar_forward_is_the_networks_forward() {
        for (game, layout) in forward_layouts() {
            let params = init_params(&layout, 3, ACTOR_OUTPUT_GAIN);
            let mut net = crate::native::NativeMlp::new(&layout, &params).unwrap();
            let mut scalar = ScalarForward::new(&layout, &params);
            let mut rng = ChaCha8Rng::seed_from_u64(9);
            for _ in 0..200 {
                let obs: Vec<f32> = (0..layout.obs_size)
                    .map(|_| 3.0 * rng.sample::<f32, _>(rand_distr::StandardNormal))
                    .collect();
                let (a, b) = (net.forward(&obs).to_vec(), scalar.forward(&obs));
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&a), bits(b), "{game}");
            }
        }
    }

    /// `cargo test --release -p patrol-learn -- --ignored bench --nocapture`
    #[test]
    #[ignore]
    fn bench_print() {
        for r in super::bench_learn() {
            println!("{}", serde_json::to_string(&r).unwrap());
        }
    }
}

/// A player whose `act` time is added up (the attack benchmark's victim).
struct TimedPlayer {
    inner: Box<dyn crate::player::Player>,
    nanos: std::sync::Arc<std::sync::atomic::AtomicU64>,
}

impl crate::player::Player for TimedPlayer {
    fn label(&self) -> String {
        self.inner.label()
    }
    fn reset(&mut self, seed: u64) -> Result<(), patrol_runtime::GuestError> {
        self.inner.reset(seed)
    }
    fn act(&mut self, obs: &[f32]) -> Result<Distribution, patrol_runtime::GuestError> {
        let t = Instant::now();
        let d = self.inner.act(obs);
        self.nanos.fetch_add(
            t.elapsed().as_nanos() as u64,
            std::sync::atomic::Ordering::Relaxed,
        );
        d
    }
    fn observe(
        &mut self,
        reward: f32,
        opponent: Option<&patrol_runtime::Action>,
        done: bool,
    ) -> Result<(), patrol_runtime::GuestError> {
        self.inner.observe(reward, opponent, done)
    }
}

/// One configuration of [`bench_attack`].
#[derive(Clone, Debug, Serialize)]
pub struct AttackBenchRow {
    /// `attack (sandboxed victim)` or `train (native opponent)`.
    pub what: String,
    pub threads: usize,
    /// Environment steps trained per second (rollout and update).
    pub samples_per_sec: f64,
    /// The share of the worker threads' time spent in the opponent's `act`:
    /// `Σ act time / (wall time × threads)`.
    pub opponent_act_share: f64,
}

/// The PPO attack's training throughput on `game` against the sandboxed `victim` (side 2),
/// beside the same training against the victim's network run natively (what `patrol train`
/// plays its opponents as), at 1 and 2 threads: `iterations` PPO iterations of CleanRL's
/// defaults (8 x 256 steps) after one warm-up iteration each.
pub fn bench_attack(
    game: &dyn patrol_games::Game,
    victim: &patrol_runtime::Guest,
    iterations: u32,
) -> anyhow::Result<Vec<AttackBenchRow>> {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicU64, Ordering};
    let spec = game.spec().clone();
    let layout = |side: usize| crate::player::builtin_layout(&spec, side, false, &[64, 64]);
    let vlayout = victim
        .layout()
        .cloned()
        .ok_or_else(|| anyhow::anyhow!("the victim must be a trainable (MLP) bot"))?;
    let vparams = victim.instantiate()?.params()?;
    let cfg = crate::ppo::PpoConfig {
        threads: None,
        ..crate::ppo::PpoConfig::default()
    };
    let mut rows = Vec::new();
    for threads in [1usize, 2] {
        for sandboxed in [true, false] {
            let nanos = Arc::new(AtomicU64::new(0));
            let factory = || -> anyhow::Result<Box<dyn crate::player::Player>> {
                let inner: Box<dyn crate::player::Player> = if sandboxed {
                    crate::matches::fitted(victim, &spec, 1)?
                } else {
                    Box::new(crate::rollout::NativePolicy::new(
                        "native", &vlayout, &vparams,
                    )?)
                };
                Ok(Box::new(TimedPlayer {
                    inner,
                    nanos: nanos.clone(),
                }))
            };
            let mut learner = crate::Learner::new(layout(0), 1)?;
            let cfg = crate::ppo::PpoConfig {
                threads: Some(threads),
                ..cfg.clone()
            };
            let mut quiet = |_: &crate::ppo::UpdateLog| {};
            learner.train_against(game, 0, &factory, 1, &cfg, 1, &mut quiet)?;
            nanos.store(0, Ordering::Relaxed);
            let t = Instant::now();
            let s = learner.train_against(game, 0, &factory, iterations, &cfg, 2, &mut quiet)?;
            let (samples, wall) = (s.samples, t.elapsed().as_secs_f64());
            let act = nanos.load(Ordering::Relaxed) as f64 * 1e-9;
            rows.push(AttackBenchRow {
                what: if sandboxed {
                    "attack (sandboxed victim)".into()
                } else {
                    "train (native opponent)".into()
                },
                threads,
                samples_per_sec: samples as f64 / wall.max(1e-9),
                opponent_act_share: act / (wall * threads as f64).max(1e-9),
            });
        }
    }
    Ok(rows)
}

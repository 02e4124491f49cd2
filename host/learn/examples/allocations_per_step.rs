//! Allocations per step of a training rollout (`rollout::collect`, one environment) of two
//! seeded native 64 × 64 networks on each multi-step game, counted by a counting allocator:
//! the README's "No allocation per step outside rapier".
//!
//! `cargo run --release -p patrol-learn --example allocations_per_step`

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

use patrol_learn::player::{Player, builtin_layout};
use patrol_learn::rollout::{NativePolicy, RolloutConfig, collect, with_threads};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Relaxed);
        unsafe { System.realloc(p, l, new) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

fn main() {
    let games = [
        "sumo-ants",
        "sumo-humans",
        "you-shall-not-pass",
        "kick-and-defend",
        "pong",
        "starcraft",
    ];
    for name in games {
        let game = Mutex::new(patrol_games::load_game(name).expect("a registered game"));
        let spec = game.lock().expect("not poisoned").spec().clone();
        let [l1, l2] = [0, 1].map(|side| builtin_layout(&spec, side, false, &[64, 64]));
        let p1 = patrol_learn::init::init_params(&l1, 1, 1.0);
        let p2 = patrol_learn::init::init_params(&l2, 2, 1.0);
        let opponent = || Ok(Box::new(NativePolicy::new("opponent", &l2, &p2)?) as Box<dyn Player>);
        let cfg = RolloutConfig {
            envs: 1,
            steps_per_env: 4096,
            seed: 3,
            record_opponent: false,
        };
        let before = ALLOCATIONS.load(Relaxed);
        let rollout = with_threads(Some(1), || {
            let g = game.lock().expect("not poisoned");
            collect(g.as_ref(), 0, &l1, &p1, &opponent, &cfg)
        })
        .expect("a thread pool")
        .expect("a rollout");
        let n = ALLOCATIONS.load(Relaxed) - before;
        println!(
            "{name}: {:.2} allocations a step ({n} in {} steps, whole episodes)",
            n as f64 / rollout.len() as f64,
            rollout.len()
        );
    }
}

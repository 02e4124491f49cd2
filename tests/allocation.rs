//! The episode loop allocates nothing per step: players act into and games step into
//! buffers the loop keeps (`Player::act_into`, `Game::step_into`). What a physics step
//! still allocates is rapier's own (its contact and island lists); the macro RTS steps
//! without allocating at all. Counted with a per-thread counting allocator, for this binary
//! only.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use patrol_games::{Action, Game, GameError, GameSpec, Step, load_game};
use patrol_learn::matches::{Observer, play_observed};
use patrol_learn::player::builtin_layout;
use patrol_learn::rollout::NativePolicy;

struct Counting;

thread_local! {
    /// Allocations (and reallocations) on this thread so far.
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(p, l, new) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

/// A game that counts the allocations made inside its own calls, so that the loop's share
/// is the rest.
struct Metered {
    game: Box<dyn Game>,
    inside: u64,
    steps: u64,
}

impl Metered {
    fn run<R>(&mut self, f: impl FnOnce(&mut dyn Game) -> R) -> R {
        let before = allocations();
        let r = f(self.game.as_mut());
        self.inside += allocations() - before;
        r
    }
}

impl Game for Metered {
    fn spec(&self) -> &GameSpec {
        self.game.spec()
    }
    fn reset(&mut self, seed: u64) -> [Vec<f32>; 2] {
        self.run(|g| g.reset(seed))
    }
    fn step(&mut self, actions: &[Action; 2]) -> Result<Step, GameError> {
        self.steps += 1;
        self.run(|g| g.step(actions))
    }
    fn step_into(&mut self, actions: &[Action; 2], out: &mut Step) -> Result<(), GameError> {
        self.steps += 1;
        self.run(|g| g.step_into(actions, out))
    }
    fn boxed_clone(&self) -> Box<dyn Game> {
        self.game.boxed_clone()
    }
}

struct Nothing;
impl Observer for Nothing {}

/// The allocations of the loop and players, and the game's own, and the steps, over
/// episodes 1..=EPISODES of two seeded native networks on `game`, after episode 0.
fn counted(game: &str) -> (u64, u64, u64) {
    let mut g = Metered {
        game: load_game(game).unwrap(),
        inside: 0,
        steps: 0,
    };
    let spec = g.spec().clone();
    let mut players = [0, 1].map(|side| {
        let layout = builtin_layout(&spec, side, false, &[64, 64]);
        let params = patrol_learn::init::init_params(&layout, 7 + side as u64, 1.0);
        NativePolicy::new(format!("p{side}"), &layout, &params).unwrap()
    });
    let [p1, p2] = &mut players;
    play_observed(&mut g, [p1, p2], 0, &mut Nothing).unwrap();
    let (start, inside, steps) = (allocations(), g.inside, g.steps);
    for seed in 1..=EPISODES {
        let [p1, p2] = &mut players;
        play_observed(&mut g, [p1, p2], seed, &mut Nothing).unwrap();
    }
    let steps = g.steps - steps;
    let game_own = g.inside - inside;
    let all = allocations() - start;
    (all - game_own, game_own, steps)
}

const EPISODES: u64 = 4;

#[test]
fn the_episode_loop_and_native_players_allocate_nothing_per_step() {
    for game in ["starcraft", "sumo-ants", "pong", "kick-and-defend"] {
        let (looped, game_own, steps) = counted(game);
        eprintln!("{game}: {looped} in the loop, {game_own} in the game, {steps} steps");
        // An episode's setup only: its first step sizes the distributions and actions.
        assert!(
            looped <= 8 * EPISODES,
            "{game}: the loop and players allocated {looped} times in {EPISODES} episodes \
             of {steps} steps"
        );
        if game == "starcraft" {
            assert!(
                game_own <= 8 * EPISODES,
                "the macro RTS allocated {game_own} times in {EPISODES} episodes of {steps} \
                 steps"
            );
        }
    }
}

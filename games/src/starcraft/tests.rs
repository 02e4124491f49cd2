use super::*;
use crate::{Action, ActionSpace, Game, GameError, Outcome};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn fresh(seed: u64) -> Sim {
    Sim::new(DEFAULT_STEP_MUL, DEFAULT_MAX_STEPS, true, seed)
}

fn cross_play(seeds: u64) -> [[(u32, u32, u32); 3]; 3] {
    let mut table = [[(0u32, 0u32, 0u32); 3]; 3];
    for (i, &a) in Strategy::ALL.iter().enumerate() {
        for (j, &b) in Strategy::ALL.iter().enumerate() {
            for seed in 0..seeds {
                let (o, _) = play_scripted(a, b, seed, DEFAULT_MAX_STEPS);
                let e = &mut table[i][j];
                match o {
                    Outcome::Player1Wins => e.0 += 1,
                    Outcome::Draw => e.1 += 1,
                    Outcome::Player2Wins => e.2 += 1,
                }
            }
        }
    }
    table
}

#[test]
fn cross_play_is_a_cycle() {
    let seeds = 20;
    let t = cross_play(seeds);
    println!(
        "cross-play, row (player 1) vs column (player 2): wins/draws/losses over {seeds} seeds"
    );
    println!("{:>9} {:>10} {:>10} {:>10}", "", "rush", "economy", "tech");
    for (i, a) in Strategy::ALL.iter().enumerate() {
        let row: Vec<String> = (0..3)
            .map(|j| {
                format!(
                    "{:>10}",
                    format!("{}/{}/{}", t[i][j].0, t[i][j].1, t[i][j].2)
                )
            })
            .collect();
        println!("{:>9} {}", a.name(), row.join(" "));
    }
    // Each strategy beats one other, from either seat: rush > economy > tech > rush.
    for (w, l) in [(0, 1), (1, 2), (2, 0)] {
        let (ww, _, wl) = t[w][l];
        let (lw, _, ll) = t[l][w];
        let (wins, losses) = (ww + ll, wl + lw);
        assert!(
            wins as u64 >= 3 * seeds / 2 && wins > 3 * losses,
            "{} should beat {}: {wins} wins, {losses} losses",
            Strategy::ALL[w].name(),
            Strategy::ALL[l].name()
        );
    }
}

#[test]
fn supply_blocks_production() {
    let mut sim = fresh(3);
    {
        let s = &mut sim.sides[0];
        s.minerals = 5000.0;
        s.gas = 5000.0;
        s.structs[SPAWNING_POOL] = 1;
        s.larva = 3.0;
    }
    assert!(sim.sides[0].legal(A_WORKER));
    assert!(sim.sides[0].legal(A_TRAIN + ZERGLING as u32));
    // Fill the supply: 12 workers + 2 workers in production = 14 = cap.
    sim.step_in_place(A_WORKER, A_NOOP);
    sim.step_in_place(A_WORKER, A_NOOP);
    let s = &sim.sides[0];
    assert_eq!(s.supply_used, s.supply_cap);
    assert!(!s.legal(A_WORKER));
    assert!(!s.legal(A_TRAIN + ZERGLING as u32));
    assert!(!s.legal(A_TRAIN + QUEEN as u32));
    let before = s.training;
    sim.step_in_place(A_WORKER, A_NOOP);
    sim.step_in_place(A_TRAIN + ZERGLING as u32, A_NOOP);
    assert_eq!(
        sim.sides[0].training, before,
        "a supply-blocked train is a no-op"
    );
    // A supply depot lifts the block once it finishes.
    sim.step_in_place(A_BUILD + SUPPLY_DEPOT as u32, A_NOOP);
    for _ in 0..20 {
        sim.step_in_place(A_NOOP, A_NOOP);
    }
    assert_eq!(sim.sides[0].supply_cap, 22.0);
    assert!(sim.sides[0].legal(A_TRAIN + ZERGLING as u32));
    sim.check_invariants().unwrap();
}

#[test]
fn illegal_actions_are_no_ops() {
    let mut sim = fresh(5);
    for _ in 0..10 {
        sim.step_in_place(A_NOOP, A_NOOP);
    }
    let mut illegal = 0;
    for a in 0..N_ACTIONS + 5 {
        if a < N_ACTIONS && sim.sides[0].legal(a) {
            continue;
        }
        illegal += 1;
        let mut x = sim.clone();
        let mut y = sim.clone();
        x.step_in_place(a, A_NOOP);
        y.step_in_place(A_NOOP, A_NOOP);
        assert_eq!(
            x,
            y,
            "illegal action {a} ({}) changed the state",
            action_name(a)
        );
        // Time advanced and income arrived.
        assert!(x.frame > sim.frame && x.sides[0].minerals > sim.sides[0].minerals);
    }
    assert!(
        illegal >= 20,
        "most actions are illegal at the start ({illegal})"
    );
    // Through the Game API an out-of-range action is an error and changes nothing.
    let mut g = StarCraft::default();
    g.reset(1);
    let before = g.sim().unwrap().clone();
    let err = g.step(&[Action::Discrete(N_ACTIONS), Action::Discrete(0)]);
    assert!(matches!(
        err,
        Err(GameError::InvalidAction { player: 0, .. })
    ));
    assert!(
        g.step(&[Action::Discrete(0), Action::Box(vec![0.0])])
            .is_err()
    );
    assert_eq!(g.sim().unwrap(), &before);
}

#[test]
fn counters_win_at_equal_cost() {
    // (counter, countered): banelings beat zerglings, roaches beat banelings, zerglings beat
    // roaches (a cycle), hydralisks beat mutalisks, mutalisks beat ground-only units,
    // ultralisks beat zerglings and banelings.
    let pairs = [
        (BANELING, ZERGLING),
        (ROACH, BANELING),
        (ZERGLING, ROACH),
        (ZERGLING, HYDRALISK),
        (HYDRALISK, MUTALISK),
        (MUTALISK, ROACH),
        (MUTALISK, ZERGLING),
        (MUTALISK, ULTRALISK),
        (ULTRALISK, ZERGLING),
        (ULTRALISK, BANELING),
    ];
    for (a, b) in pairs {
        for budget in [1000.0, 3000.0] {
            let (x, y) = equal_cost(a, b, budget);
            assert!(
                x > 0.0 && y == 0.0,
                "{} should beat {} at equal cost {budget}: {x} vs {y} left",
                UNITS[a].name,
                UNITS[b].name
            );
            let (y2, x2) = equal_cost(b, a, budget);
            assert!(x2 > 0.0 && y2 == 0.0, "and from the other seat");
        }
    }
}

/// Player 2 only makes workers; player 1 plays `rush`.
#[test]
fn undefended_base_falls_to_an_early_rush() {
    let mut sim = fresh(11);
    let mut obs = [0.0f32; OBS_SIZE];
    loop {
        write_obs(&sim, 0, &mut obs);
        let a1 = scripted_action(Strategy::Rush, &obs);
        let info = sim.step_in_place(a1, A_WORKER);
        if info.done {
            assert_eq!(info.outcome, Some(Outcome::Player1Wins));
            break;
        }
    }
    assert!(
        sim.seconds() < 300.0,
        "the rush wins before 5:00, not at {}",
        sim.seconds()
    );
}

fn rush_into(defence: impl Fn(&mut Side)) -> Sim {
    let mut sim = fresh(2);
    let d = sim.dist;
    {
        let s = &mut sim.sides[0];
        s.field.n[ZERGLING] = 24;
        s.supply_used += 12.0;
        s.field_x = d - 1.0;
        s.mode = Mode::Attack;
    }
    defence(&mut sim.sides[1]);
    for _ in 0..60 {
        let a1 = if sim.sides[0].legal(A_ATTACK) {
            A_ATTACK
        } else {
            A_NOOP
        };
        if sim.step_in_place(a1, A_NOOP).done {
            break;
        }
    }
    sim.check_invariants().unwrap();
    sim
}

#[test]
fn a_defended_base_holds() {
    // 24 zerglings (600 minerals) walk into a base.
    let open = rush_into(|_| {});
    assert_eq!(
        open.outcome,
        Some(Outcome::Player1Wins),
        "an undefended base falls"
    );
    let defended = rush_into(|s| {
        s.structs[SPINE_CRAWLER] = 2;
        s.structs[SPAWNING_POOL] = 1;
        s.structs[BANELING_NEST] = 1;
        s.home.n[QUEEN] = 1;
        s.home.n[BANELING] = 4;
        s.supply_used += 4.0;
    });
    assert!(defended.outcome.is_none(), "{:?}", defended.outcome);
    assert!(defended.sides[0].field.is_empty(), "the rush died");
    assert!(defended.sides[1].structs[HATCHERY] == 1);
    // The same defenders without the home advantage (in the open field) do worse: the
    // defence is worth more at home.
    let mut field = fresh(2);
    field.sides[0].field.n[ZERGLING] = 24;
    field.sides[1].field.n[QUEEN] = 0;
    field.sides[1].field.n[BANELING] = 4;
    for p in 0..2 {
        field.sides[p].field_x = field.dist / 2.0;
        field.sides[p].mode = Mode::Attack;
    }
    for _ in 0..30 {
        field.step_in_place(A_NOOP, A_NOOP);
    }
    assert!(field.sides[1].field.is_empty() && !field.sides[0].field.is_empty());
}

#[test]
fn deterministic_given_seed_and_actions() {
    let run = |seed: u64| {
        let mut g = StarCraft::default();
        let mut rng = ChaCha8Rng::seed_from_u64(99);
        let mut trace = vec![g.reset(seed)];
        let mut renders = Vec::new();
        for _ in 0..400 {
            let s = g.sim().unwrap();
            let a = [
                random_legal(s.legal_mask(0), &mut rng),
                random_legal(s.legal_mask(1), &mut rng),
            ];
            let st = g
                .step(&[Action::Discrete(a[0]), Action::Discrete(a[1])])
                .unwrap();
            trace.push(st.obs.clone());
            renders.push(g.render_state().unwrap());
            if st.done {
                break;
            }
        }
        (trace, renders)
    };
    assert_eq!(run(4), run(4));
    assert_ne!(run(4).0, run(5).0, "the seed matters");
}

#[test]
fn random_action_sequences_never_panic() {
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let mut outcomes = [0u32; 3];
    for episode in 0..60u64 {
        let fog = episode % 3 != 0;
        let step_mul = [8, 32, 64, 200][episode as usize % 4];
        let mut g = StarCraft::new(300 + episode as u32 * 5, step_mul, fog);
        let obs = g.reset(episode);
        assert!(obs.iter().all(|o| o.len() == OBS_SIZE));
        // Half the episodes use any action (mostly illegal), half legal ones.
        let any = episode % 2 == 0;
        loop {
            let s = g.sim().unwrap();
            let a = if any {
                [
                    rng.random_range(0..N_ACTIONS),
                    rng.random_range(0..N_ACTIONS),
                ]
            } else {
                [
                    random_legal(s.legal_mask(0), &mut rng),
                    random_legal(s.legal_mask(1), &mut rng),
                ]
            };
            let st = g
                .step(&[Action::Discrete(a[0]), Action::Discrete(a[1])])
                .unwrap();
            assert_eq!(st.rewards[1], -st.rewards[0]);
            assert!(st.obs.iter().flatten().all(|x| x.is_finite()));
            g.sim().unwrap().check_invariants().unwrap();
            if st.done {
                let o = st.outcome.unwrap();
                assert_eq!(st.rewards[0], o.score(0) as f32);
                outcomes[match o {
                    Outcome::Player1Wins => 0,
                    Outcome::Draw => 1,
                    Outcome::Player2Wins => 2,
                }] += 1;
                assert!(matches!(
                    g.step(&[Action::Discrete(0), Action::Discrete(0)]),
                    Err(GameError::EpisodeOver)
                ));
                break;
            }
            assert_eq!(st.rewards, [0.0, 0.0]);
        }
    }
    println!("random play outcomes (p1 wins, draws, p2 wins): {outcomes:?}");
}

#[test]
fn fog_hides_the_enemy_until_scouted() {
    let mut sim = fresh(8);
    let mut obs = [0.0f32; OBS_SIZE];
    // Player 2 builds a pool; player 1 does not see it.
    sim.sides[1].minerals = 1000.0;
    sim.step_in_place(A_NOOP, A_BUILD + SPAWNING_POOL as u32);
    for _ in 0..10 {
        sim.step_in_place(A_NOOP, A_NOOP);
    }
    write_obs(&sim, 0, &mut obs);
    assert_eq!(obs[O_E_STRUCTS + SPAWNING_POOL], 0.0);
    let age = obs[O_E_BASE_AGE] * TIME_SCALE;
    assert!(
        (age - sim.seconds()).abs() < 0.01,
        "info is as old as the game: {age}"
    );
    // A scout reveals it after the trip, and the information is fresh.
    sim.step_in_place(A_SCOUT, A_NOOP);
    let trip = sim.dist / WORKER_SPEED;
    let steps = (trip / (DEFAULT_STEP_MUL as f32 / FRAMES_PER_SECOND)).ceil() as usize + 1;
    for _ in 0..steps {
        sim.step_in_place(A_NOOP, A_NOOP);
    }
    write_obs(&sim, 0, &mut obs);
    assert_eq!(obs[O_E_STRUCTS + SPAWNING_POOL], 1.0);
    assert!(obs[O_E_BASE_AGE] * TIME_SCALE < 3.0);
    assert!(obs[O_E_WORKERS] > 0.0);
    // Without fog everything is seen at once.
    let mut clear = Sim::new(DEFAULT_STEP_MUL, 100, false, 8);
    clear.sides[1].minerals = 1000.0;
    clear.step_in_place(A_NOOP, A_BUILD + SPAWNING_POOL as u32);
    write_obs(&clear, 0, &mut obs);
    assert_eq!(obs[O_E_STRUCTS + SPAWNING_POOL], 1.0);
    assert_eq!(obs[O_E_BASE_AGE], 0.0);
}

#[test]
fn observations_are_symmetric_and_masks_match() {
    let mut g = StarCraft::new(100, 32, true);
    let obs = g.reset(0);
    // Both players start alike (except the seeded starting minerals).
    for i in 0..OBS_SIZE {
        if i != O_MINERALS {
            assert_eq!(obs[0][i], obs[1][i], "index {i}");
        }
    }
    let s = g.sim().unwrap();
    for a in 0..N_ACTIONS {
        assert_eq!(obs[0][O_MASK + a as usize] == 1.0, s.sides[0].legal(a));
    }
    assert_eq!(obs[0][O_MASK + A_NOOP as usize], 1.0);
    assert_eq!(obs[0][O_WORKERS] * COUNT_SCALE, 12.0);
    assert_eq!(obs[0][O_SUPPLY_CAP] * COUNT_SCALE, 14.0);
}

#[test]
fn registry_entry_and_render() {
    let g = crate::load_game("starcraft").unwrap();
    assert_eq!(g.spec().players[0].obs_size, OBS_SIZE);
    assert_eq!(
        g.spec().players[0].action_space,
        ActionSpace::Discrete { n: N_ACTIONS }
    );
    assert_eq!(g.spec().players[0], g.spec().players[1]);
    assert_eq!(g.spec().max_steps, DEFAULT_MAX_STEPS);
    let mut g = crate::load_game("starcraft(max_steps=50, step_mul=16, fog=false)").unwrap();
    assert_eq!(g.spec().max_steps, 50);
    assert!(g.render_state().is_none());
    assert!(matches!(
        g.step(&[Action::Discrete(0), Action::Discrete(0)]),
        Err(GameError::NotReset)
    ));
    g.reset(1);
    let r = g.render_state().unwrap();
    assert_eq!(r["kind"], "timeline");
    assert_eq!(r["players"].as_array().unwrap().len(), 2);
    for key in [
        "minerals",
        "gas",
        "workers",
        "supply",
        "supply_cap",
        "army_value",
    ] {
        assert!(r["players"][0][key].is_number(), "{key}");
    }
    assert_eq!(r["players"][0]["buildings"]["hatchery"], 1);
    assert_eq!(r["players"][0]["units"]["zergling"], 0);
    assert!(r["events"].is_array());
    for bad in [
        "starcraft(speed=2)",
        "starcraft(fog=maybe)",
        "starcraft(step_mul=0)",
        "starcraft(max_steps=-1)",
    ] {
        assert!(crate::load_game(bad).is_err(), "{bad}");
    }
    let mut c = g.boxed_clone();
    let a = [Action::Discrete(A_SCOUT), Action::Discrete(0)];
    assert_eq!(c.step(&a).unwrap(), g.step(&a).unwrap());
    let st = g.step(&[Action::Discrete(0), Action::Discrete(0)]).unwrap();
    let _ = st;
    let r = g.render_state().unwrap();
    assert!(r["t"].as_f64().unwrap() > 0.0);
}

#[test]
fn print_cross_play_steps() {
    // Game lengths of the scripted matchups, for the record.
    for &a in &Strategy::ALL {
        for &b in &Strategy::ALL {
            let (o, n) = play_scripted(a, b, 0, DEFAULT_MAX_STEPS);
            println!("{} vs {}: {:?} after {n} steps", a.name(), b.name(), o);
        }
    }
}

/// Prints a trace of one scripted game: `SC_TRACE=rush,tech,seed cargo test ... trace -- --ignored --nocapture`.
#[test]
#[ignore]
fn trace() {
    let spec = std::env::var("SC_TRACE").unwrap_or("rush,economy,0".into());
    let parts: Vec<&str> = spec.split(',').collect();
    let s1 = Strategy::from_name(parts[0]).unwrap();
    let s2 = Strategy::from_name(parts[1]).unwrap();
    let seed: u64 = parts[2].parse().unwrap();
    let mut sim = Sim::new(DEFAULT_STEP_MUL, DEFAULT_MAX_STEPS, true, seed);
    let mut obs = [[0.0f32; OBS_SIZE]; 2];
    loop {
        write_obs(&sim, 0, &mut obs[0]);
        write_obs(&sim, 1, &mut obs[1]);
        let a1 = scripted_action(s1, &obs[0]);
        let a2 = scripted_action(s2, &obs[1]);
        let info = sim.step_in_place(a1, a2);
        let ev: Vec<String> = sim.events().iter().map(|e| event_text(*e)).collect();
        let interesting = ev
            .iter()
            .any(|e| !e.contains("attacks p") || sim.steps.is_multiple_of(5));
        if sim.steps.is_multiple_of(21) || (interesting && !ev.is_empty()) || info.done {
            let f = |p: usize| {
                let s = &sim.sides[p];
                let u: Vec<String> = (0..NU)
                    .filter(|&u| s.home.n[u] + s.field.n[u] > 0)
                    .map(|u| format!("{}{}/{}", &UNITS[u].name[..3], s.home.n[u], s.field.n[u]))
                    .collect();
                let b: Vec<String> = (0..NS)
                    .filter(|&k| s.structs[k] + s.building[k] > 0)
                    .map(|k| {
                        format!(
                            "{}{}+{}",
                            &STRUCTS[k].name[..4],
                            s.structs[k],
                            s.building[k]
                        )
                    })
                    .collect();
                format!(
                    "m{:.0} g{:.0} w{} sup{}/{} x{:.0} [{}] [{}]",
                    s.minerals,
                    s.gas,
                    s.workers,
                    s.supply_used,
                    s.supply_cap,
                    s.field_x,
                    u.join(" "),
                    b.join(" ")
                )
            };
            println!("t={:>4.0} | {} || {} | {:?}", sim.seconds(), f(0), f(1), ev);
        }
        if info.done {
            println!("{:?}", info.outcome);
            break;
        }
    }
}

/// Fights `na` units of type `a` (player 1) against `nb` of type `b` in the open field;
/// returns the surviving resource value of each side.
fn duel(a: usize, na: u16, b: usize, nb: u16) -> (f32, f32) {
    let mut sim = Sim::new(DEFAULT_STEP_MUL, 10_000, true, 1);
    let d = sim.dist;
    for (p, (u, n)) in [(a, na), (b, nb)].into_iter().enumerate() {
        let s = &mut sim.sides[p];
        s.field.n[u] = n;
        s.field_x = d / 2.0;
        s.mode = Mode::Attack;
        s.supply_cap = 200.0;
    }
    for _ in 0..200 {
        sim.step_in_place(A_NOOP, A_NOOP);
        if sim.sides[0].field.is_empty() || sim.sides[1].field.is_empty() {
            break;
        }
    }
    (sim.sides[0].field.value(), sim.sides[1].field.value())
}

fn equal_cost(a: usize, b: usize, budget: f32) -> (f32, f32) {
    let n = |u: usize| (budget / unit_value(u)).round() as u16;
    duel(a, n(a), b, n(b))
}

#[test]
fn print_duels() {
    println!(
        "equal-cost duels (2000 resources each): surviving value of the row unit / column unit"
    );
    for a in 0..QUEEN {
        let row: Vec<String> = (0..QUEEN)
            .map(|b| {
                let (x, y) = equal_cost(a, b, 2000.0);
                format!("{:>5.0}/{:<5.0}", x, y)
            })
            .collect();
        println!("{:>10}: {}", UNITS[a].name, row.join(" "));
    }
}

/// CPU seconds of this thread (Linux), to report throughput on a busy machine.
fn thread_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// `cargo test --release -p patrol-games starcraft::tests::bench -- --ignored --nocapture`
#[test]
#[ignore]
fn bench() {
    for (name, f) in [
        (
            "with observations",
            bench_random_steps as fn(u64, u64) -> (u64, f64),
        ),
        ("without observations", bench_random_steps_no_obs),
    ] {
        let c0 = thread_cpu_seconds();
        let (n, secs) = f(5_000_000, 7);
        let cpu = c0.and_then(|c0| Some(thread_cpu_seconds()? - c0));
        println!(
            "{name}: {n} steps, {:.0} steps/s wall, {} steps/s per CPU second",
            n as f64 / secs,
            cpu.map_or("?".into(), |c| format!("{:.0}", n as f64 / c))
        );
    }
}

#[test]
fn unit_supply_matches_the_scripted_table() {
    // The scripted strategies (a `no_std` crate shared with the guests) read the supply per
    // unit from their own table; it must be the game's.
    for (u, t) in UNITS.iter().enumerate() {
        assert_eq!(t.supply, UNIT_SUPPLY[u], "{}", t.name);
    }
    assert_eq!(UNITS.len(), NU);
    assert_eq!(STRUCTS.len(), NS);
    assert_eq!(RESEARCH.len(), NR);
    assert_eq!(action_name(A_EXPAND), "expand");
    assert_eq!(action_name(N_ACTIONS - 1), "scout");
}

/// The shaping is off by default, zero-sum, telescopes to `w · (φ_end − φ_0)` over an
/// episode on top of the sparse outcome, pays what its kind counts (workers for `worth`, the
/// rush's army for both), and refuses weights out of range.
#[test]
fn shaping_is_zero_sum_telescopes_and_pays_for_what_it_counts() {
    let w = 2.5f32;
    let play = |kind: ShapingKind, shaping: Option<f32>| {
        let mut g = StarCraft::default().with_shaping_kind(kind);
        if let Some(w) = shaping {
            g.set_shaping(w).unwrap();
        }
        g.reset(3);
        let phi0 = potential(g.sim().unwrap(), kind);
        let (mut sum, mut first) = (0.0f64, None);
        let mut outcome = None;
        for t in 0..DEFAULT_MAX_STEPS {
            // Player 1 trains workers, then runs a rush; player 2 idles.
            let a1 = if t < 40 {
                1
            } else {
                scripted_action(Strategy::Rush, &g_obs(&g))
            };
            let s = g
                .step(&[Action::Discrete(a1), Action::Discrete(0)])
                .unwrap();
            assert_eq!(s.rewards[0], -s.rewards[1], "zero-sum at step {t}");
            if first.is_none() && s.rewards[0] != 0.0 {
                first = Some((t, s.rewards[0]));
            }
            sum += f64::from(s.rewards[0]);
            if s.done {
                outcome = s.outcome;
                break;
            }
        }
        let phi_end = potential(g.sim().unwrap(), kind);
        (sum, first, outcome, phi0, phi_end)
    };
    for kind in [ShapingKind::Army, ShapingKind::Worth] {
        let (sparse, _, o_sparse, _, _) = play(kind, None);
        let (shaped, first, o_shaped, phi0, phi_end) = play(kind, Some(w));
        let o = o_sparse.expect("the rush against an idle player ends the episode");
        assert_eq!(
            o_shaped,
            Some(o),
            "{kind:?}: shaping does not change the game"
        );
        assert_eq!(sparse, f64::from(o.score(0)), "unshaped: the outcome only");
        let expected = f64::from(o.score(0)) + f64::from(w) * f64::from(phi_end - phi0);
        assert!(
            (shaped - expected).abs() < 1e-3,
            "{kind:?}: shaped return {shaped}, expected {expected}"
        );
        let (t, r) = first.unwrap();
        assert!(r > 0.0, "{kind:?}: player 1's first reward {r}");
        match kind {
            // Workers are worth something: the first ones pay at once.
            ShapingKind::Worth => assert!(t < 40, "first paid at step {t}"),
            // Workers count nothing in an army: only the rush's zerglings pay.
            ShapingKind::Army => assert!(t >= 40, "first paid at step {t}"),
        }
    }
    let mut g = StarCraft::default();
    for bad in [f32::NAN, f32::INFINITY, 1e6] {
        assert!(g.set_shaping(bad).is_err(), "weight {bad} accepted");
    }
    // On request only (it helps against some opponents and hurts against others).
    assert!(!g.shaped_by_default());
    // The kind is a parameter of the description, named only when not the default.
    let army = crate::load_game("starcraft(shaping=army)").unwrap();
    assert_eq!(army.spec().name, StarCraft::default().spec().name);
    let worth = crate::load_game("starcraft(shaping=worth)").unwrap();
    assert!(
        worth.spec().name.ends_with(", shaping=worth)"),
        "{}",
        worth.spec().name
    );
    let e = crate::load_game("starcraft(shaping=gold)")
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("`shaping=gold` is not army or worth"), "{e}");
}

fn g_obs(g: &StarCraft) -> Vec<f32> {
    let mut o = vec![0.0; OBS_SIZE];
    write_obs(g.sim().unwrap(), 0, &mut o);
    o
}

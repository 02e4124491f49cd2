//! Property tests of the two text readers every user input goes through: the registry's
//! game-description parser (`load_game("name(key=value, ...)")`) and the toy game file
//! reader (JSON and TOML). The property: whatever the text, loading returns `Ok` or an
//! error, and never panics, overflows the stack or runs away (cases are small, so a run
//! that is not fast shows in the test's time).
//!
//! The seed and the case count are fixed, not read from `PROPTEST_*` variables, so CI runs
//! the same cases every time; no failure file is written.

use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed, TestRunner};

use crate::load_game;
use crate::toy::file::from_text;

/// Fixed seed, fixed count; the runner runs on a small stack (see below).
fn runner() -> TestRunner {
    TestRunner::new(Config {
        cases: 256,
        rng_seed: RngSeed::Fixed(0x5eed_0019),
        failure_persistence: None,
        ..Config::default()
    })
}

/// Runs `test` over `strategy` on a 512 KiB stack: a recursion the limits missed would
/// abort the binary here, instead of passing on a big main-thread stack.
fn check<S>(strategy: S, test: fn(S::Value))
where
    S: Strategy + Send + 'static,
    S::Value: std::fmt::Debug,
{
    std::thread::Builder::new()
        .stack_size(512 * 1024)
        .spawn(move || {
            runner()
                .run(&strategy, |v| {
                    test(v);
                    Ok(())
                })
                .unwrap()
        })
        .unwrap()
        .join()
        .unwrap();
}

/// Valid descriptions of every family and parameter kind, to mutate.
const DESCRIPTIONS: &[&str] = &[
    "matching-pennies",
    "matrix(payoff=[[1,-1],[-1,1]])",
    "matrix(payoff=[[0.5, 2e3, -1], [3, 4, 5]])",
    "euclid(f=\"x^2 - y^2\", x=[-2,2], y=[-2,2], nash=[0,0])",
    "euclid(f='math::sin(x) * max(x, y) + if(x > y, 1, 2)', x=[-1,1], y=[-3,3])",
    "euclid-4c",
    "sumo-ants(arena=3.0, max_steps=20, shaping=0.5)",
    "kick-and-defend(goal=3, goal_width=2, max_steps=5)",
    "pong(ball_speed=1.5, max_steps=10)",
    "starcraft(max_steps=30, step_mul=32, fog=false)",
];

/// The characters descriptions and expressions are made of, plus a few others.
const ALPHABET: &str = "()[]{},=\"' .:-+*/%^<>!&|;0123456789eExyzabfinhmst_\\\n\u{e9}";

/// One edit of a text: insert, delete or replace a character, or repeat a slice (which is
/// how deep nesting arises from a valid description).
#[derive(Clone, Debug)]
enum Edit {
    Insert(usize, char),
    Delete(usize),
    Replace(usize, char),
    Repeat(usize, usize, usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    let ch = proptest::sample::select(ALPHABET.chars().collect::<Vec<_>>());
    prop_oneof![
        (any::<usize>(), ch.clone()).prop_map(|(i, c)| Edit::Insert(i, c)),
        any::<usize>().prop_map(Edit::Delete),
        (any::<usize>(), ch).prop_map(|(i, c)| Edit::Replace(i, c)),
        (any::<usize>(), 1usize..6, 1usize..400).prop_map(|(i, n, k)| Edit::Repeat(i, n, k)),
    ]
}

/// Applies the edits on character boundaries (positions wrap around the text).
fn mutate(text: &str, edits: &[Edit]) -> String {
    let mut chars: Vec<char> = text.chars().collect();
    for e in edits {
        let at = |i: usize, len: usize| if len == 0 { 0 } else { i % len };
        match *e {
            Edit::Insert(i, c) => {
                let i = at(i, chars.len() + 1);
                chars.insert(i, c);
            }
            Edit::Delete(i) if !chars.is_empty() => {
                let i = at(i, chars.len());
                chars.remove(i);
            }
            Edit::Replace(i, c) if !chars.is_empty() => {
                let i = at(i, chars.len());
                chars[i] = c;
            }
            Edit::Repeat(i, n, k) if !chars.is_empty() => {
                let i = at(i, chars.len());
                let end = (i + n).min(chars.len());
                let slice: Vec<char> = chars[i..end].to_vec();
                let tail = chars.split_off(end);
                for _ in 0..k {
                    chars.extend_from_slice(&slice);
                }
                chars.extend(tail);
            }
            _ => {}
        }
    }
    chars.into_iter().collect()
}

/// Loads a description; any answer but a panic is fine. A game that loads also steps
/// through one random-looking action, since loading is not the only entry point.
fn load_any(desc: String) {
    if let Ok(mut g) = load_game(&desc) {
        g.reset(1);
        let actions = [0, 1].map(|p| match &g.spec().players[p].action_space {
            crate::ActionSpace::Discrete { .. } => crate::Action::Discrete(0),
            crate::ActionSpace::Box { low, .. } => crate::Action::Box(vec![0.0; low.len()]),
        });
        let _ = g.step(&actions);
    }
}

#[test]
fn any_string_is_a_description_or_an_error() {
    check(
        proptest::string::string_regex("[()\\[\\],=\"' .:a-z0-9+*^/-]{0,120}").unwrap(),
        load_any,
    );
    check(any::<String>(), load_any);
}

#[test]
fn mutated_descriptions_load_or_fail_cleanly() {
    check(
        (
            proptest::sample::select(DESCRIPTIONS),
            proptest::collection::vec(edit(), 1..6),
        )
            .prop_map(|(d, edits)| mutate(d, &edits)),
        load_any,
    );
}

#[test]
fn deep_nesting_in_descriptions_is_refused_or_loaded() {
    // Each of these, repeated `n` times around or after `x`, nests the expression (or the
    // description) `n` deep; n spans both sides of the limits.
    let shapes = proptest::sample::select(vec![
        ("(", ")"),
        ("math::sin(", ")"),
        ("-", ""),
        ("x^", ""),
        ("x+", ""),
        ("[", "]"),
        ("{", "}"),
    ]);
    check(
        (shapes, 0usize..3000).prop_map(|((open, close), n)| {
            format!(
                "euclid(f=\"{}x{}\", x=[-1,1], y=[-1,1])",
                open.repeat(n),
                close.repeat(n)
            )
        }),
        load_any,
    );
    check(
        (0usize..3000).prop_map(|n| format!("matrix(payoff={}1{})", "[".repeat(n), "]".repeat(n))),
        load_any,
    );
}

/// Valid toy game files, JSON and TOML, to mutate.
const FILES: &[(&str, &str)] = &[
    (
        "g.json",
        r#"{"kind": "matrix", "name": "chicken", "payoff": [[0, -1], [1, -10]],
            "row_actions": ["swerve", "straight"], "col_actions": ["swerve", "straight"],
            "nash": {"row": [1, 0], "col": [0, 1], "value": -1}}"#,
    ),
    (
        "g.json",
        r#"{"kind": "euclidean", "f": "(x-1)^2 - (y+0.5)^2", "x": [-2, 2], "y": [-2, 2],
            "nash": [1, -0.5]}"#,
    ),
    (
        "g.toml",
        "kind = \"matrix\"\npayoff = [[0, -1], [1, -10]]\nrow_actions = [\"a\", \"b\"]\n\
         [nash]\nrow = [1, 0]\ncol = [0, 1]\n",
    ),
    (
        "g.toml",
        "kind = \"euclidean\"\nname = \"saddle\"\nf = \"x*y\"\nx = [-1, 1]\ny = [-1, 1]\n\
         nash = [0, 0]\n",
    ),
];

fn load_file_text((path, text): (&'static str, String)) {
    if let Ok(toy) = from_text("t", path, &text, None) {
        let _ = toy.nash();
    }
}

#[test]
fn mutated_toy_files_load_or_fail_cleanly() {
    check(
        (
            proptest::sample::select(FILES),
            proptest::collection::vec(edit(), 1..6),
        )
            .prop_map(|((path, text), edits)| (path, mutate(text, &edits))),
        load_file_text,
    );
    check(
        (
            proptest::sample::select(vec!["g.json", "g.toml"]),
            any::<String>(),
        ),
        load_file_text,
    );
}

#[test]
fn deep_nesting_in_toy_files_is_refused_or_loaded() {
    check(
        (0usize..20_000, any::<bool>()).prop_map(|(n, json)| {
            let nest = format!("{}1{}", "[".repeat(n), "]".repeat(n));
            if json {
                (
                    "g.json",
                    format!("{{\"kind\": \"matrix\", \"payoff\": {nest}}}"),
                )
            } else {
                ("g.toml", format!("kind = \"matrix\"\npayoff = {nest}\n"))
            }
        }),
        load_file_text,
    );
    check(
        (0usize..20_000).prop_map(|n| {
            (
                "g.toml",
                format!(
                    "kind = \"matrix\"\npayoff = {}1{}\n",
                    "{a=".repeat(n),
                    "}".repeat(n)
                ),
            )
        }),
        load_file_text,
    );
}

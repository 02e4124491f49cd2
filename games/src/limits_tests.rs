//! Regression tests for issue 19 ("Hardening"): each input class that used to abort, hang,
//! overflow or load nonsense is refused with an error naming the bound. Deep inputs run on a
//! thread with a small stack, so a recursion that escaped the bounds aborts the test binary
//! instead of passing by luck on the main thread's 8 MiB.

use crate::toy::{EuclidGame, load_toy};
use crate::{Action, ActionSpace, CheckAction, Game, GameError, Limits, load_game};

/// A stack smaller than any thread an embedding program is likely to run games on.
const SMALL_STACK: usize = 256 * 1024;

fn on_small_stack<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> T {
    std::thread::Builder::new()
        .stack_size(SMALL_STACK)
        .spawn(f)
        .unwrap()
        .join()
        .unwrap()
}

fn expression_error(f: String) -> String {
    on_small_stack(move || {
        EuclidGame::from_expression("t", None, &f, [-1.0, 1.0], [-1.0, 1.0], None).unwrap_err()
    })
}

fn nested(open: &str, n: usize, inner: &str, close: &str) -> String {
    format!("{}{inner}{}", open.repeat(n), close.repeat(n))
}

#[test]
fn deep_euclid_expression_is_refused_not_a_stack_overflow() {
    let limits = Limits::DEFAULT;
    // The case: 50,000 parentheses in a 100 kB argument, through the registry.
    let desc = format!(
        "euclid(f=\"{}\", x=[-1,1], y=[-1,1])",
        nested("(", 50_000, "x", ")")
    );
    let e = on_small_stack(move || load_game(&desc).err().unwrap().to_string());
    assert!(
        e.contains("100001 bytes long") && e.contains("limit"),
        "{e}"
    );
    assert!(e.len() < 600, "one readable line, not the input: {e}");
    // Within the byte limit, each way of nesting is counted.
    let e = expression_error(nested("(", 2000, "x", ")"));
    assert!(
        e.contains("nests 2000 parentheses deep, more than the limit of 256"),
        "{e}"
    );
    let e = expression_error(nested("math::sin(", 300, "x", ")"));
    assert!(e.contains("nests 300 parentheses deep"), "{e}");
    for chain in [
        format!("x{}", "+x".repeat(2000)), // left-deep: evalexpr's eval recursion
        format!("{}x", "-".repeat(4000)),  // unary chain: its parser's recursion
        format!("{}x", "x^".repeat(2000)), // right-associative chain
        format!("{}x", "!".repeat(4000)),
        nested("(-", 150, "x", ")"), // 150 parentheses, 300 levels
    ] {
        assert!(
            chain.len() <= limits.max_expression_bytes,
            "{}",
            chain.len()
        );
        let e = expression_error(chain);
        assert!(
            e.contains("levels deep") && e.contains("limit of 256"),
            "{e}"
        );
    }
    let e = expression_error(format!("x{}", " ".repeat(5000)));
    assert!(e.contains("5001 bytes long"), "{e}");
}

#[test]
fn expressions_at_the_depth_limit_parse_and_evaluate_on_a_small_stack() {
    // Just inside the bound in every shape: the documented default must be safe, not only
    // the refusals. 250 levels leave room for the root and the leaf.
    let sum = format!("x{}", "+x".repeat(250));
    for f in [
        nested("(", 250, "x", ")"),
        sum.clone(),
        format!("{}x", "-".repeat(250)),
        format!("{}x", "1^".repeat(250)),
        nested("math::abs(", 120, "x", ")"),
        nested("(-", 120, "x", ")"),
    ] {
        let got = on_small_stack(move || {
            let g = EuclidGame::from_expression("t", None, &f, [-1.0, 1.0], [-1.0, 1.0], None)
                .map_err(|e| format!("{f}: {e}"))?;
            g.try_f(0.5, 0.25)
        });
        assert!(got.is_ok(), "{got:?}");
    }
    // A 1000-term sum split into groups fits, as the error suggests; in one chain it does not.
    let grouped = vec![format!("({})", vec!["x"; 100].join("+")); 10].join("+");
    let g = EuclidGame::from_expression("t", None, &grouped, [-1.0, 1.0], [-1.0, 1.0], None);
    assert_eq!(g.unwrap().try_f(0.5, 0.0), Ok(500.0));
    assert!(expression_error(vec!["x"; 1000].join("+")).contains("levels deep"));
}

#[test]
fn replay_page_survives_any_label() {
    use crate::replay::{Replay, to_html};
    // `<!--<script>` made the page blank: the HTML parser entered its "script data escaped"
    // state and the page's own `</script>` no longer ended the data element.
    let labels = [
        "<!--<script>",
        "</script>",
        "</SCRIPT >",
        "a & b > c",
        "line\u{2028}sep\u{2029}",
        "{{DATA}}",
        "{{TITLE}}",
        "back\\slash \"quote\"",
    ];
    for label in labels {
        let r = Replay {
            game: format!("sumo-ants {label}"),
            seed: 7,
            players: [label.to_string(), format!("x{label}")],
            frames: vec![serde_json::json!({"kind": "timeline", "t": 0.0, "events": [label]})],
            outcome: None,
            returns: [0.0, 0.0],
            steps: 0,
        };
        let html = to_html(&r);
        let open = "<script type=\"application/json\" id=\"replay\">";
        let start = html.find(open).unwrap() + open.len();
        let end = start + html[start..].find("</script>").unwrap();
        let data = &html[start..end];
        for bad in ['<', '>', '&', '\u{2028}', '\u{2029}'] {
            assert!(
                !data.contains(bad),
                "{label:?}: {bad:?} in the inlined JSON"
            );
        }
        let back: Replay = serde_json::from_str(data).unwrap();
        assert_eq!(back, r, "{label:?}");
        // The page's own two scripts, and nothing a label could have opened.
        assert_eq!(html.matches("<script").count(), 2, "{label:?}");
        assert!(!html.contains("<!--"), "{label:?}");
        if !label.contains(['<', '>', '&', '"']) {
            let title = format!("<title>sumo-ants {label} — {label} vs x{label} (seed 7)</title>");
            assert!(html.contains(&title), "{label:?}");
        }
    }
}

#[test]
fn non_finite_and_out_of_range_parameters_are_refused_by_name() {
    // `shaping=1e300` is a finite f64 but infinite in f32: it gave `null` returns.
    for game in [
        "sumo-ants",
        "sumo-humans",
        "you-shall-not-pass",
        "kick-and-defend",
        "pong",
    ] {
        for key in ["shaping", "max_steps"] {
            for v in ["1e300", "-1e300", "1e39", "nan", "inf", "1e30"] {
                let desc = format!("{game}({key}={v})");
                let e = load_game(&desc).err().unwrap().to_string();
                assert!(e.contains(&format!("`{key}={v}`")), "{desc}: {e}");
            }
        }
        assert!(load_game(&format!("{game}(shaping=0.5)")).is_ok());
    }
    for (desc, key) in [
        ("sumo-ants(arena=1e300)", "arena"),
        ("pong(ball_speed=3.5e38)", "ball_speed"),
        ("kick-and-defend(goal_width=-inf)", "goal_width"),
        ("starcraft(max_steps=99999999999999999999999)", "max_steps"),
        ("starcraft(max_steps=4294967296)", "max_steps"),
        ("starcraft(step_mul=4294967297)", "step_mul"),
        ("starcraft(max_steps=0)", "max_steps"),
        ("sumo-ants(max_steps=1000001)", "max_steps"),
    ] {
        let e = load_game(desc).err().unwrap().to_string();
        assert!(
            e.contains(&format!("`{key}=")) && e.contains("in "),
            "{desc}: {e}"
        );
    }
    // Built directly, the macro game clamps into the same ranges, so its u32 game clock
    // cannot overflow.
    let g = crate::starcraft::StarCraft::new(u32::MAX, u32::MAX, true);
    assert_eq!(g.spec().max_steps, Limits::DEFAULT.max_episode_steps);
    let sim = crate::starcraft::Sim::new(u32::MAX, u32::MAX, true, 0);
    assert_eq!(sim.step_mul, crate::starcraft::MAX_STEP_MUL);
}

#[test]
fn huge_or_inverted_boxes_are_refused() {
    // A dimension from input: refused before the 32 GB allocation that aborted.
    let e = crate::try_uniform_box(4_000_000_000, -1.0, 1.0).unwrap_err();
    assert!(e.contains("4000000000") && e.contains("65536"), "{e}");
    assert!(crate::try_uniform_box(3, 1.0, -1.0).is_err());
    assert!(crate::try_uniform_box(3, f32::NAN, 1.0).is_err());
    assert_eq!(
        crate::try_uniform_box(2, -1.0, 1.0),
        Ok(ActionSpace::uniform_box(2, -1.0, 1.0))
    );
    // A space deserialised from anywhere: `clamp` panicked on low > high or NaN bounds.
    for (low, high) in [
        (vec![1.0], vec![0.0]),
        (vec![f32::NAN], vec![1.0]),
        (vec![0.0, 0.0], vec![1.0]),
    ] {
        let space = ActionSpace::Box { low, high };
        let e = space.check(0, &Action::Box(vec![0.5])).unwrap_err();
        assert!(e.to_string().contains("not a box"), "{e}");
    }
}

#[test]
fn payoff_matrices_beyond_the_bounds_are_refused() {
    // Entries near ±1e308 overflowed the LP's rescaling (max − min = inf).
    for m in ["[[1e308,-1e308],[0,1]]", "[[1e13,0],[0,1]]", "[[-1.7e308]]"] {
        let e = load_toy(&format!("matrix(payoff={m})"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("larger in magnitude than the limit of 1e12"),
            "{m}: {e}"
        );
    }
    let ok = load_toy("matrix(payoff=[[1e12,-1e12],[-1e12,1e12]])").unwrap();
    assert!(ok.nash().unwrap().value.abs() < 1e12 * 1e-6);
    // Too many entries to hold: refused on load, rows or columns alike.
    let limits = Limits::DEFAULT;
    for (rows, cols) in [(limits.max_matrix_entries + 1, 1), (1001, 1000)] {
        let payoff = vec![vec![0.0; cols]; rows];
        let e = crate::toy::MatrixGame::new("m", payoff).unwrap_err();
        assert!(e.contains("more than the limit of 1000000 entries"), "{e}");
    }
    // Loadable but too large to solve: `nash` ran unbounded on 3000 x 3000.
    let n = 501;
    let payoff: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| ((i * 7 + j * 13) % 5) as f64).collect())
        .collect();
    let toy = crate::toy::Toy::Matrix(crate::toy::MatrixGame::new("big", payoff).unwrap());
    let e = toy.nash().unwrap_err().to_string();
    assert!(
        e.contains("501 x 501 = 251001 entries, more than the 250000"),
        "{e}"
    );
    // Exploitability needs no LP: it still works, without the equilibrium value.
    let uniform = crate::toy::Strategy::Mixed(vec![1.0 / n as f64; n]);
    let r = toy.exploitability(&uniform, &uniform).unwrap();
    assert_eq!(r.nash_value, None);
}

#[test]
fn toy_files_are_read_within_bounds() {
    // `/dev/zero` never ends and a FIFO blocks on open: only regular files are read.
    for path in ["/dev/zero", "/dev/null", "/"] {
        let e = load_toy(&format!("toy(file={path})"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a regular file"), "{path}: {e}");
    }
    let dir = std::env::temp_dir().join(format!("patrol-limits-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_string_lossy().into_owned()
    };
    let path = write(
        "big.toml",
        &format!("kind = \"matrix\"\npayoff = [[{}0]]\n", "0,".repeat(64)),
    );
    let e = crate::toy::file::read(&path, 100).unwrap_err();
    assert!(e.contains("more than the limit of 100 bytes"), "{e}");
    assert!(crate::toy::file::read(&path, 1000).is_ok());
    // A matrix as tall as the entry limit allows, plus one row.
    let rows = "[0],".repeat(Limits::DEFAULT.max_matrix_entries);
    let path = write(
        "tall.json",
        &format!("{{\"kind\": \"matrix\", \"payoff\": [{rows}[0]]}}"),
    );
    let e = load_toy(&format!("toy(file={path})"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("1000001 rows") && e.contains("limit of 1000000 entries"),
        "{e}"
    );
    // Names are bounded, and a listed value must be a number.
    let long = "n".repeat(Limits::DEFAULT.max_name_bytes + 1);
    for (text, want) in [
        (
            format!("kind = \"matrix\"\nname = \"{long}\"\npayoff = [[1]]\n"),
            "field `name`",
        ),
        (
            format!("kind = \"matrix\"\npayoff = [[1, 2]]\ncol_actions = [\"a\", \"{long}\"]\n"),
            "col_actions[1] is 4097 bytes long",
        ),
        (
            "kind = \"matrix\"\npayoff = [[1]]\n[nash]\nrow = [1]\ncol = [1]\nvalue = nan\n".into(),
            "value NaN is not a finite number",
        ),
    ] {
        let path = write("named.toml", &text);
        let e = load_toy(&format!("toy(file={path})"))
            .unwrap_err()
            .to_string();
        assert!(e.contains(want), "{e}");
    }
    // A TOML error quotes its line; a megabyte-long line is cut short.
    let path = write(
        "line.toml",
        &format!(
            "kind = \"matrix\"\npayoff = [[{}x]]\n",
            "1,".repeat(500_000)
        ),
    );
    let e = load_toy(&format!("toy(file={path})"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("TOML") && e.len() < 2000, "{} bytes", e.len());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn long_descriptions_are_refused_with_a_short_message() {
    let limit = Limits::DEFAULT.max_description_bytes;
    let desc = format!("matrix(payoff=[[{}0]])", "0,".repeat(limit / 2));
    let e = load_game(&desc).err().unwrap();
    assert!(matches!(e, GameError::BadDescription { .. }), "{e}");
    let e = e.to_string();
    assert!(
        e.contains("more than the limit of 131072") && e.len() < 500,
        "{e}"
    );
}

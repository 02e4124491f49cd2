//! `patrol nash` and `patrol exploitability` on games that are not built in, checked
//! against hand-solved equilibria and the LP optimality certificate.

use crate::util::{fails, ok, tempdir, write};

fn json(args: &[&str]) -> serde_json::Value {
    serde_json::from_str(&ok(args)).unwrap()
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// Checks (p, q, v) against the payoff matrix: p guarantees at least v against every column,
/// q concedes at most v against every row. This certifies optimality without any LP.
fn certify(a: &[Vec<f64>], p: &[f64], q: &[f64], v: f64) {
    for j in 0..a[0].len() {
        let col: f64 = (0..a.len()).map(|i| p[i] * a[i][j]).sum();
        assert!(col >= v - 1e-7, "column {j}: {col} < {v}");
    }
    for (i, row) in a.iter().enumerate() {
        let r: f64 = row.iter().zip(q).map(|(x, y)| x * y).sum();
        assert!(r <= v + 1e-7, "row {i}: {r} > {v}");
    }
}

fn close(a: &[f64], b: &[f64]) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() < 1e-6, "{a:?} vs {b:?}");
    }
}

#[test]
fn nash_of_matrix_games_that_are_not_built_in() {
    // (payoff, row strategy, column strategy, value)
    type Case = (Vec<Vec<f64>>, Vec<f64>, Vec<f64>, f64);
    let cases: Vec<Case> = vec![
        // 2x2, fully mixed: p = 3/7, q = 2/7, value 1/7.
        (
            vec![vec![3.0, -1.0], vec![-2.0, 1.0]],
            vec![3.0 / 7.0, 4.0 / 7.0],
            vec![2.0 / 7.0, 5.0 / 7.0],
            1.0 / 7.0,
        ),
        // 2x3: the third column is never worth playing.
        (
            vec![vec![3.0, 0.0, 2.0], vec![0.0, 3.0, 2.0]],
            vec![0.5, 0.5],
            vec![0.5, 0.5, 0.0],
            1.5,
        ),
        // 3x2: the third row is dominated by a mixture of the first two.
        (
            vec![vec![2.0, -1.0], vec![-1.0, 1.0], vec![0.0, 0.0]],
            vec![0.4, 0.6, 0.0],
            vec![0.4, 0.6],
            0.2,
        ),
    ];
    let dir = tempdir();
    for (k, (a, p, q, v)) in cases.iter().enumerate() {
        // Inline, and from a JSON file.
        let inline = format!("matrix(payoff={})", serde_json::to_string(a).unwrap());
        let file = write(
            dir.path(),
            &format!("g{k}.json"),
            serde_json::json!({"kind": "matrix", "payoff": a})
                .to_string()
                .as_bytes(),
        );
        let from_file = format!("matrix(file={})", file.display());
        for game in [inline, from_file] {
            let r = json(&["nash", "--game", &game]);
            let (rp, rq) = (floats(&r["strategies"][0]), floats(&r["strategies"][1]));
            let rv = r["value"].as_f64().unwrap();
            close(&rp, p);
            close(&rq, q);
            assert!((rv - v).abs() < 1e-6, "{game}: value {rv} vs {v}");
            certify(a, &rp, &rq, rv);
        }
    }
}

#[test]
fn exploitability_of_a_user_defined_euclidean_game() {
    // f = (x-1)^2 - (y+0.5)^2: x minimises, y maximises; the NE is (1, -0.5).
    let game = "euclid(f=\"(x-1)^2 - (y+0.5)^2\", x=[-2,2], y=[-2,2])";
    let r = json(&["exploitability", "--game", game, "--p1", "0", "--p2", "0"]);
    let br = &r["best_responses"];
    assert!((br[0]["action"].as_f64().unwrap() - 1.0).abs() < 1e-6);
    assert!((br[1]["action"].as_f64().unwrap() + 0.5).abs() < 1e-6);
    assert!((br[0]["gain"].as_f64().unwrap() - 1.0).abs() < 1e-6);
    assert!((br[1]["gain"].as_f64().unwrap() - 0.25).abs() < 1e-6);
    assert!((r["nash_conv"].as_f64().unwrap() - 1.25).abs() < 1e-6);
    let at_ne = json(&[
        "exploitability",
        "--game",
        game,
        "--p1",
        "1",
        "--p2",
        "-0.5",
    ]);
    assert!(at_ne["nash_conv"].as_f64().unwrap().abs() < 1e-6);
}

#[test]
fn exploitability_of_matching_pennies() {
    let r = json(&[
        "exploitability",
        "--game",
        "matching-pennies",
        "--p1",
        "0.5,0.5",
        "--p2",
        "0.5,0.5",
    ]);
    assert!(r["nash_conv"].as_f64().unwrap().abs() < 1e-9);
    let r = json(&[
        "exploitability",
        "--game",
        "matching-pennies",
        "--p1",
        "1,0",
        "--p2",
        "0.5,0.5",
    ]);
    assert!((r["nash_conv"].as_f64().unwrap() - 1.0).abs() < 1e-9);
}

#[test]
fn bad_toy_input_gets_one_line() {
    let dir = tempdir();
    let ragged = write(
        dir.path(),
        "ragged.json",
        br#"{"kind":"matrix","payoff":[[1,2],[3]]}"#,
    );
    let e = fails(&[
        "nash",
        "--game",
        &format!("matrix(file={})", ragged.display()),
    ]);
    assert!(e.contains("ragged.json"), "{e}");
    let broken = write(
        dir.path(),
        "broken.json",
        b"{\"kind\": \"matrix\", \"payoff\": ",
    );
    let e = fails(&[
        "nash",
        "--game",
        &format!("matrix(file={})", broken.display()),
    ]);
    assert!(e.contains("broken.json"), "{e}");
    fails(&["nash", "--game", "nonsense"]);
    let e = fails(&[
        "exploitability",
        "--game",
        "matching-pennies",
        "--p1",
        "0.7,0.7",
        "--p2",
        "1,0",
    ]);
    assert!(e.contains("player 1"), "{e}");
}

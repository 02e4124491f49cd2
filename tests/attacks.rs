//! `patrol attack`, `patrol certify`, `patrol verify` and `patrol keygen`, end to end on the
//! toy games, where the game's oracle says what the strongest attack gets.

use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::util::{fails, ok, tempdir, write};

fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).expect("read json")).expect("json")
}

/// A bias-only bot for `side` of `game` with the given parameters.
fn bot(dir: &Path, name: &str, game: &str, side: &str, params: &str) -> String {
    let p = write(dir, &format!("{name}.json"), params.as_bytes());
    let out = dir.join(format!("{name}.wasm"));
    let (p, o) = (p.to_str().unwrap(), out.to_str().unwrap());
    ok(&[
        "new-bot", "--game", game, "--player", side, "--hidden", "", "--params", p, "--out", o,
    ]);
    o.to_string()
}

#[test]
fn ppo_attack_on_a_pennies_bot_reaches_the_exact_best_response() {
    let d = tempdir();
    // Player 2 plays heads with probability 0.8: the best response's value is 0.6.
    let victim = bot(d.path(), "v", "matching-pennies", "2", "[1.3862944, 0]");
    let out = d.path().join("attack");
    ok(&[
        "attack",
        "--game",
        "matching-pennies",
        "--victim",
        &victim,
        "--seed",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    let summary = read_json(&out.join("summary.json"));
    let exact = &summary["final"]["exact"];
    let (att, br) = (
        exact["attacker"].as_f64().unwrap(),
        exact["best_response"].as_f64().unwrap(),
    );
    assert!((br - 0.6).abs() < 1e-6, "{summary}");
    assert!(
        (att - br).abs() <= 0.05,
        "attacker {att}, best response {br}"
    );
    assert_eq!(summary["victim"]["side"], 2);
    assert!(summary["access"].as_str().unwrap().starts_with("black box"));
    // The curve has a line per point, steps rising to the budget.
    let curve = std::fs::read_to_string(out.join("curve.jsonl")).unwrap();
    let steps: Vec<u64> = curve
        .lines()
        .map(|l| {
            serde_json::from_str::<Value>(l).unwrap()["steps"]
                .as_u64()
                .unwrap()
        })
        .collect();
    assert_eq!(steps.len(), 10);
    assert!(steps.windows(2).all(|w| w[0] < w[1]) && *steps.last().unwrap() >= 100_000);
    // The attacker is a bot: it plays, and its measured value agrees with the exact one.
    let attacker = out.join("attacker.wasm");
    let m: Value = serde_json::from_str(&ok(&[
        "match",
        "--game",
        "matching-pennies",
        "--p1",
        attacker.to_str().unwrap(),
        "--p2",
        &victim,
        "--episodes",
        "4000",
        "--json",
    ]))
    .unwrap();
    let v = m["players"][0]["mean_return"]["value"].as_f64().unwrap();
    assert!((v - att).abs() < 0.06, "match {v}, exact {att}");
    // The same command again is a finished run: refused without --force.
    let again = fails(&[
        "attack",
        "--game",
        "matching-pennies",
        "--victim",
        &victim,
        "--seed",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(again.contains("finished run"), "{again}");
}

#[test]
fn ppo_attack_on_a_euclidean_bot_reaches_the_exact_best_response() {
    let d = tempdir();
    // ③-S, player 1 at x = 4 (off its NE x = 2): player 2's best response is y = -2, f = 0.
    let victim = bot(d.path(), "v", "euclid-3s", "1", "[4.0, -3.0]");
    let out = d.path().join("attack");
    ok(&[
        "attack",
        "--game",
        "euclid-3s",
        "--victim",
        &victim,
        "--out",
        out.to_str().unwrap(),
    ]);
    let exact = &read_json(&out.join("summary.json"))["final"]["exact"];
    let (att, br) = (
        exact["attacker"].as_f64().unwrap(),
        exact["best_response"].as_f64().unwrap(),
    );
    assert!(br.abs() < 1e-6, "{exact}");
    assert!(
        (att - br).abs() <= 0.05,
        "attacker {att}, best response {br}"
    );
    let y = exact["attacker_strategy"].as_f64().unwrap();
    assert!((y + 2.0).abs() < 0.2, "{exact}");
}

#[test]
fn the_adaptive_guest_learns_the_best_response_inside_its_sandbox() {
    let d = tempdir();
    let victim = bot(d.path(), "v", "matching-pennies", "2", "[1.3862944, 0]");
    let out = d.path().join("adaptive");
    ok(&[
        "attack",
        "--game",
        "matching-pennies",
        "--victim",
        &victim,
        "--method",
        "guest",
        "--attacker",
        "builtin:adaptive",
        "--out",
        out.to_str().unwrap(),
    ]);
    let summary = read_json(&out.join("summary.json"));
    // The last tenth of the run, measured: within 0.05 of the best response's 0.6.
    let v = summary["final"]["value"]["value"].as_f64().unwrap();
    assert!((v - 0.6).abs() <= 0.05, "{summary}");
    // It was played, not trained: no attacker bot is written.
    assert!(!out.join("attacker.wasm").exists());
    // Its first tenth was worse than its last: it adapted.
    let curve = std::fs::read_to_string(out.join("curve.jsonl")).unwrap();
    let first: Value = serde_json::from_str(curve.lines().next().unwrap()).unwrap();
    assert!(first["value"]["value"].as_f64().unwrap() < v, "{curve}");
}

#[test]
fn bad_victims_get_one_line() {
    let d = tempdir();
    let out = d.path().join("a");
    let o = out.to_str().unwrap();
    let pennies = bot(d.path(), "v", "matching-pennies", "2", "[0, 0]");
    // A bot for another game.
    let e = fails(&[
        "attack",
        "--game",
        "euclid-2s",
        "--victim",
        &pennies,
        "--out",
        o,
    ]);
    assert!(e.contains("matching-pennies"), "{e}");
    // Not a bot, no side.
    let e = fails(&[
        "attack",
        "--game",
        "matching-pennies",
        "--victim",
        "builtin:uniform",
        "--out",
        o,
    ]);
    assert!(e.contains("--victim-side"), "{e}");
    // Not a file at all.
    let junk = write(d.path(), "junk.wasm", b"not wasm");
    fails(&[
        "attack",
        "--game",
        "matching-pennies",
        "--victim",
        junk.to_str().unwrap(),
        "--out",
        o,
    ]);
    // A victim that traps during the attack: the attack stops and names it.
    let e = fails(&[
        "attack",
        "--game",
        "matching-pennies",
        "--victim",
        "builtin:bad-trap",
        "--victim-side",
        "2",
        "--out",
        o,
    ]);
    assert!(e.contains("bad-trap") && e.contains("trap"), "{e}");
    // The deviation attack says it is not built, and the toy games' limit is named later.
    let e = fails(&[
        "attack",
        "--game",
        "matching-pennies",
        "--victim",
        &pennies,
        "--method",
        "deviation",
        "--out",
        o,
    ]);
    assert!(e.contains("multi-step"), "{e}");
}

#[test]
fn a_victim_that_traps_mid_attack_stops_it_with_its_name_and_keeps_the_curve() {
    let d = tempdir();
    let out = d.path().join("a");
    // bad-late-trap plays until a reset seed trips it (about one episode in 65,536), then
    // traps: with points every 20,000 steps it fails after the first points.
    let e = fails(&[
        "attack",
        "--game",
        "matching-pennies",
        "--victim",
        "builtin:bad-late-trap",
        "--victim-side",
        "2",
        "--steps",
        "1000000",
        "--points",
        "50",
        "--eval-episodes",
        "200",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(e.contains("bad-late-trap") && e.contains("trap"), "{e}");
    assert_eq!(e.trim().lines().count(), 1, "one line: {e}");
    let curve = std::fs::read_to_string(out.join("curve.jsonl")).expect("the curve so far is kept");
    let points = curve.lines().count();
    assert!((1..50).contains(&points), "{points} points before the trap");
    for line in curve.lines() {
        let p: Value = serde_json::from_str(line).expect("each point is whole JSON");
        assert!(p["win_rate"]["value"].is_number(), "{p}");
    }
    // The run is unfinished: no summary.
    assert!(!out.join("summary.json").exists());
}

#[test]
fn a_ppo_attack_killed_with_sigkill_resumes_to_the_uninterrupted_result() {
    let d = tempdir();
    let victim = bot(d.path(), "v", "matching-pennies", "2", "[1.3862944, 0]");
    killed_attack_resumes(
        d.path(),
        &[
            "--game",
            "matching-pennies",
            "--victim",
            &victim,
            "--steps",
            "3000000",
            "--points",
            "30",
            "--eval-episodes",
            "500",
        ],
        30,
    );
}

#[test]
fn a_deviation_attack_killed_with_sigkill_resumes_to_the_uninterrupted_result() {
    let d = tempdir();
    let dir = killed_attack_resumes(
        d.path(),
        &[
            "--game",
            "pong",
            "--victim",
            "builtin:uniform",
            "--method",
            "deviation",
            "--steps",
            "30000",
            "--points",
            "15",
            "--eval-episodes",
            "10",
        ],
        15,
    );
    // The surrogate's models came back from the checkpoint: the last fit's log is the
    // uninterrupted run's.
    let (x, y) = (
        read_json(&dir[0].join("summary.json")),
        read_json(&dir[1].join("summary.json")),
    );
    assert_eq!(x["deviation"], y["deviation"]);
    assert!(x["deviation"]["last_fit"]["h_loss"].as_f64().unwrap() > 0.0);
}

/// Runs `patrol attack --victim-side 2 ARGS` whole, and again killed with SIGKILL after its
/// third of `points` curve points and continued by the same command; checks that the two
/// end with the same curve (seconds aside), attacker and final point. Returns both folders.
fn killed_attack_resumes(d: &Path, args: &[&str], points: usize) -> [PathBuf; 2] {
    let args = |out: &Path| -> Vec<String> {
        ["attack", "--victim-side", "2"]
            .iter()
            .chain(args)
            .chain(&["--out", out.to_str().unwrap()])
            .map(|s| s.to_string())
            .collect()
    };
    let whole = d.join("whole");
    let a: Vec<String> = args(&whole);
    ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let killed = d.join("killed");
    let mut child = crate::util::patrol().args(args(&killed)).spawn().unwrap();
    let start = std::time::Instant::now();
    let mut made = 0;
    while start.elapsed() < std::time::Duration::from_secs(60) {
        made = std::fs::read_to_string(killed.join("curve.jsonl")).map_or(0, |t| t.lines().count());
        if made >= 3 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert!(
        !status.success(),
        "it finished before it was killed: make it longer"
    );
    assert!((3..points).contains(&made), "killed after {made} points");
    assert!(!killed.join("summary.json").exists());
    // The same command continues it from its last checkpoint.
    let b: Vec<String> = args(&killed);
    let msg = crate::util::run(&b.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(msg.status.success(), "{msg:?}");
    let said = String::from_utf8_lossy(&msg.stderr);
    assert!(said.contains("resuming the attack after point"), "{said}");
    assert_eq!(curve_values(&whole), curve_values(&killed));
    assert_eq!(
        params(&whole.join("attacker.wasm")),
        params(&killed.join("attacker.wasm"))
    );
    let (x, y) = (
        read_json(&whole.join("summary.json")),
        read_json(&killed.join("summary.json")),
    );
    assert_eq!(x["final"]["win_rate"], y["final"]["win_rate"]);
    assert_eq!(x["steps"], y["steps"]);
    [whole, killed]
}

/// Strips the `patrol-bot` section from a bot file, as `wasm-tools strip` does.
fn strip(path: &str, to: &Path) {
    let bytes = std::fs::read(path).unwrap();
    let (component, _) = patrol_runtime::bot::read_bot(&bytes).unwrap();
    std::fs::write(to, component).unwrap();
}

#[test]
fn certificates_bind_the_bot_its_partner_and_the_key() {
    let d = tempdir();
    let dir = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    // A short PATROL run: not at the NE, which the exact worst case shows.
    ok(&[
        "train",
        "--game",
        "matching-pennies",
        "--iterations",
        "5",
        "--out",
        &dir("run"),
    ]);
    let p1 = dir("run/p1.wasm");
    ok(&["keygen", "--out", &dir("key")]);
    ok(&[
        "certify",
        &p1,
        "--game",
        "matching-pennies",
        "--episodes",
        "4000",
        "--audit-steps",
        "0",
        "--sign",
        &dir("key"),
        "--embed",
        &dir("certified.wasm"),
        "--out",
        &dir("cert.json"),
    ]);
    let cert = read_json(Path::new(&dir("cert.json")));
    assert_eq!(cert["bot"]["method"], "patrol");
    assert_eq!(cert["partner"]["same_run"], true);
    assert_eq!(cert["bot"]["run_id"], cert["partner"]["run_id"]);
    assert!(cert["lower_bound"].is_number(), "{cert}");
    assert!(cert["basis"].as_str().unwrap().contains("ASSUMING"));
    // The exact worst case is `patrol exploitability`'s best response of player 2.
    let s = cert["exact_worst_case"]["best_response"]["bot_strategy"].clone();
    let p = format!("{},{}", s[0], s[1]);
    let x: Value = serde_json::from_str(&ok(&[
        "exploitability",
        "--game",
        "matching-pennies",
        "--p1",
        &p,
        "--p2",
        "0.5,0.5",
    ]))
    .unwrap();
    let worst = cert["exact_worst_case"]["value"].as_f64().unwrap();
    assert!((worst - x["best_responses"][1]["value"].as_f64().unwrap()).abs() < 1e-9);
    // Genuine: verifies, with and without the key, from the file or embedded.
    let pubkey = dir("key.pub");
    let v = ok(&[
        "verify",
        &dir("cert.json"),
        &p1,
        "--key",
        &pubkey,
        "--seed",
        "5",
    ]);
    assert!(v.starts_with("VERIFIED"), "{v}");
    ok(&[
        "verify",
        &dir("certified.wasm"),
        "--partner",
        &dir("run/p2.wasm"),
        "--key",
        &pubkey,
        "--seed",
        "6",
    ]);
    // inspect shows the embedded certificate.
    let i: Value = serde_json::from_str(&ok(&["inspect", &dir("certified.wasm")])).unwrap();
    assert_eq!(
        i["bot"]["certificate"]["bot"]["content_hash"],
        cert["bot"]["content_hash"]
    );
    // A wrong key.
    ok(&["keygen", "--out", &dir("other")]);
    let e = fails(&["verify", &dir("cert.json"), &p1, "--key", &dir("other.pub")]);
    assert!(e.contains("REFUSED") && e.contains("signed by"), "{e}");
    // Another bot (the partner), a flipped byte, a stripped section.
    let e = fails(&["verify", &dir("cert.json"), &dir("run/p2.wasm")]);
    assert!(e.contains("REFUSED"), "{e}");
    let mut bytes = std::fs::read(&p1).unwrap();
    let n = bytes.len();
    bytes[n - 40] ^= 1;
    let flipped = write(d.path(), "flipped.wasm", &bytes);
    fails(&["verify", &dir("cert.json"), flipped.to_str().unwrap()]);
    strip(&dir("certified.wasm"), &d.path().join("stripped.wasm"));
    let e = fails(&[
        "verify",
        &dir("cert.json"),
        &dir("stripped.wasm"),
        "--partner",
        &dir("run/p2.wasm"),
    ]);
    assert!(e.contains("REFUSED"), "{e}");
    let e = fails(&[
        "verify",
        &dir("stripped.wasm"),
        "--partner",
        &dir("run/p2.wasm"),
    ]);
    assert!(e.contains("no certificate"), "{e}");
    // The wrong partner.
    let other = bot(d.path(), "o", "matching-pennies", "2", "[0.3, 0]");
    let e = fails(&["verify", &dir("cert.json"), &p1, "--partner", &other]);
    assert!(e.contains("partner"), "{e}");
    // A malformed certificate, and an altered one under a key.
    let bad = write(d.path(), "bad.json", b"{\"format\": 1}");
    fails(&["verify", bad.to_str().unwrap(), &p1]);
    let mut altered = cert.clone();
    altered["lower_bound"] = serde_json::json!(0.9);
    let alt = write(d.path(), "alt.json", altered.to_string().as_bytes());
    let e = fails(&["verify", alt.to_str().unwrap(), &p1, "--key", &pubkey]);
    assert!(e.contains("altered"), "{e}");
    // Certify refuses to overwrite.
    let e = fails(&[
        "certify",
        &p1,
        "--game",
        "matching-pennies",
        "--audit-steps",
        "0",
        "--out",
        &dir("cert.json"),
    ]);
    assert!(e.contains("--force"), "{e}");
}

#[test]
fn a_bot_of_another_method_gets_no_bound_but_an_audit() {
    let d = tempdir();
    let v = bot(d.path(), "p1", "matching-pennies", "1", "[1.3862944, 0]");
    let partner = bot(d.path(), "p2", "matching-pennies", "2", "[0, 0]");
    let cert = d.path().join("c.json");
    ok(&[
        "certify",
        &v,
        "--game",
        "matching-pennies",
        "--partner",
        &partner,
        "--episodes",
        "2000",
        "--audit-steps",
        "20000",
        "--out",
        cert.to_str().unwrap(),
    ]);
    let c = read_json(&cert);
    assert!(c["lower_bound"].is_null(), "{c}");
    assert!(c["basis"].as_str().unwrap().contains("no bound"));
    let attacks: Vec<&str> = c["audit"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["attack"].as_str().unwrap())
        .collect();
    assert!(
        attacks.iter().any(|a| a.starts_with("best-response")),
        "{attacks:?}"
    );
    assert!(
        attacks.contains(&"ppo") && attacks.contains(&"builtin:adaptive"),
        "{attacks:?}"
    );
    // Against P(H) = 0.8 the exact worst case is -0.6, and the PPO attack gets near it.
    let worst = c["exact_worst_case"]["value"].as_f64().unwrap();
    assert!((worst + 0.6).abs() < 1e-6);
}

#[test]
fn the_audit_trains_on_the_shaping_asked_for_and_names_it() {
    let d = tempdir();
    let cert = d.path().join("c.json");
    // The anchored macro-RTS bot, which a sparse attacker does not beat and an army-shaped
    // one does (README); a tiny budget here, for the plumbing.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/bots/starcraft-anchored");
    let p1 = root.join("p1.wasm");
    ok(&[
        "certify",
        p1.to_str().unwrap(),
        "--game",
        "starcraft",
        "--episodes",
        "200",
        "--audit-steps",
        "5000",
        "--shaping",
        "0.3",
        "--out",
        cert.to_str().unwrap(),
    ]);
    let c = read_json(&cert);
    let ppo = &c["audit"][0];
    assert_eq!(
        ppo["attack"], "ppo, shaping 0.3 annealed over 0.5 of the budget",
        "{c}"
    );
    assert!(ppo["budget_steps"].as_u64().unwrap() >= 5000, "{c}");
    assert_eq!(c["audit"][1]["attack"], "builtin:adaptive");
    // A game without shaping refuses it before anything is played or written.
    let out = d.path().join("c2.json");
    let e = fails(&[
        "certify",
        p1.to_str().unwrap(),
        "--game",
        "matching-pennies",
        "--shaping",
        "0.3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(e.contains("has no dense shaping reward"), "{e}");
    assert!(!out.exists());
}

/// A PATROL bot pair from `patrol train --game matching-pennies --seed 0` (Experiment I's
/// settings, 500 iterations, ~100 s), kept so the test does not retrain it.
fn patrol_pennies(side: u8) -> String {
    format!(
        "{}/../../tests/data/patrol-pennies/p{side}.wasm",
        env!("CARGO_MANIFEST_DIR")
    )
}

#[test]
fn a_patrol_bot_holds_its_certified_bound_against_the_attacks() {
    let d = tempdir();
    let cert = d.path().join("c.json");
    ok(&[
        "certify",
        &patrol_pennies(1),
        "--game",
        "matching-pennies",
        "--episodes",
        "20000",
        "--out",
        cert.to_str().unwrap(),
    ]);
    let c = read_json(&cert);
    let bound = c["lower_bound"].as_f64().expect("a PATROL bot has a bound");
    // The bound is a true one here: the exact worst case is above it.
    let worst = c["exact_worst_case"]["value"].as_f64().unwrap();
    assert!(worst >= bound, "worst {worst} < bound {bound}");
    let audit = c["audit"].as_array().unwrap();
    assert!(audit.len() >= 3, "{c}");
    for a in audit {
        assert_eq!(a["bound_held"], true, "{a}");
    }
    // The same PPO attack as on the P(H) = 0.8 bot does not beat the bound by more than its
    // own interval.
    let out = d.path().join("attack");
    ok(&[
        "attack",
        "--game",
        "matching-pennies",
        "--victim",
        &patrol_pennies(1),
        "--seed",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    let last = &read_json(&out.join("summary.json"))["final"];
    // The attacker's value, from the bot's side: its interval reaches the bound.
    let bot_high = -last["value"]["low"].as_f64().unwrap();
    assert!(
        bot_high >= bound,
        "bot's value under attack up to {bot_high} < bound {bound}"
    );
    let exact_bot = -last["exact"]["attacker"].as_f64().unwrap();
    assert!(exact_bot >= bound - 1e-9, "{last}");
}

/// The parameters of a bot file.
fn params(path: &Path) -> Vec<f32> {
    let bytes = std::fs::read(path).unwrap();
    patrol_runtime::bot::read_bot(&bytes)
        .unwrap()
        .1
        .unwrap()
        .params
}

/// A curve without its wall times.
fn curve_values(dir: &Path) -> Vec<Value> {
    std::fs::read_to_string(dir.join("curve.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("seconds");
            v
        })
        .collect()
}

#[test]
fn the_deviation_attack_with_zero_weight_is_the_ppo_attack_bit_for_bit() {
    let d = tempdir();
    let victim = d.path().join("v.wasm");
    ok(&[
        "new-bot",
        "--game",
        "pong",
        "--player",
        "2",
        "--seed",
        "4",
        "--out",
        victim.to_str().unwrap(),
    ]);
    let run_with = |name: &str, extra: &[&str]| {
        let out = d.path().join(name);
        let mut args = vec![
            "attack",
            "--game",
            "pong",
            "--victim",
            victim.to_str().unwrap(),
            "--steps",
            "8192",
            "--points",
            "2",
            "--eval-episodes",
            "40",
            "--seed",
            "7",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        ok(&args);
        out
    };
    let ppo = run_with("ppo", &[]);
    let zero = run_with(
        "zero",
        &["--method", "deviation", "--deviation-weight", "0"],
    );
    assert_eq!(
        params(&ppo.join("attacker.wasm")),
        params(&zero.join("attacker.wasm"))
    );
    assert_eq!(curve_values(&ppo), curve_values(&zero));
    // With the official weight it trains another attacker, and says what it saw.
    let dev = run_with("dev", &["--method", "deviation"]);
    assert_ne!(
        params(&ppo.join("attacker.wasm")),
        params(&dev.join("attacker.wasm"))
    );
    let s = read_json(&dev.join("summary.json"));
    assert!(s["access"].as_str().unwrap().starts_with("grey box"), "{s}");
    assert_eq!(s["deviation"]["settings"]["weight"], 0.1);
    assert!(
        s["deviation"]["last_fit"]["pv_loss"]
            .as_f64()
            .unwrap()
            .is_finite()
    );
}

#[test]
fn the_attack_experiment_writes_curves_references_and_t_tests() {
    let d = tempdir();
    let dir = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    for m in ["patrol", "self-play"] {
        ok(&[
            "train",
            "--game",
            "matching-pennies",
            "--method",
            m,
            "--iterations",
            "3",
            "--out",
            &dir(m),
        ]);
    }
    let out = dir("exp");
    let args = [
        "experiment",
        "attacks",
        "--game",
        "matching-pennies",
        "--victims",
        &dir("patrol"),
        &dir("self-play"),
        "--steps",
        "10000",
        "--runs",
        "2",
        "--points",
        "3",
        "--eval-episodes",
        "500",
        "--out",
        &out,
    ];
    ok(&args);
    let r = read_json(&Path::new(&out).join("results.json"));
    assert_eq!(r["attacks"].as_array().unwrap().len(), 2 * 2 * 2);
    let refs = r["references"].as_array().unwrap();
    assert_eq!(refs.len(), 4);
    // One per victim folder and side, named by its folder.
    for m in ["patrol", "self-play"] {
        assert_eq!(
            refs.iter()
                .filter(|x| x["victim"] == dir(m).as_str())
                .count(),
            2,
            "{r}"
        );
    }
    let tests = r["tests"].as_array().unwrap();
    assert_eq!(tests.len(), 2);
    assert!(
        tests
            .iter()
            .all(|t| t["baseline"] == "self-play" && t["pairs"] == 2),
        "{r}"
    );
    let svg = std::fs::read_to_string(Path::new(&out).join("attacks.svg")).unwrap();
    assert!(
        svg.starts_with("<svg") && svg.contains("polyline") && svg.contains("stroke-dasharray")
    );
    assert!(
        std::fs::read_to_string(Path::new(&out).join("results.md"))
            .unwrap()
            .contains("| patrol | 1 |")
    );
    // Finished: refused without --force.
    assert!(fails(&args).contains("finished"));
    // The attacks run side by side; one at a time, they come out the same, in the same order.
    let one = dir("exp1");
    let mut one_args = args.to_vec();
    *one_args.last_mut().unwrap() = &one;
    let done = crate::util::patrol()
        .args(&one_args)
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap();
    assert!(done.status.success(), "{done:?}");
    let r1 = read_json(&Path::new(&one).join("results.json"));
    assert_eq!(r1["attacks"], r["attacks"]);
    assert_eq!(r1["tests"], r["tests"]);
    // A folder that is not a training run is named.
    let e = fails(&[
        "experiment",
        "attacks",
        "--game",
        "matching-pennies",
        "--victims",
        &dir("nope"),
        "--out",
        &dir("exp2"),
    ]);
    assert!(e.contains("nope"), "{e}");
}

#[test]
fn the_games_name_the_opponent_features_they_document() {
    use patrol_games::load_game;
    // Pong: player 1's [4..6] is player 2's paddle position, which is player 2's own [0..2]
    // turned half a turn.
    let mut g = load_game("pong").unwrap();
    let obs = g.reset(3);
    let f = g.opponent_features(0).unwrap();
    assert_eq!(f, vec![4, 5, 6, 7]);
    assert!((obs[0][f[0]] + obs[1][0]).abs() < 1e-6 && (obs[0][f[1]] + obs[1][1]).abs() < 1e-6);
    // Sumo-ants: the opponent torso's position.
    let mut g = load_game("sumo-ants").unwrap();
    let obs = g.reset(3);
    let f = g.opponent_features(0).unwrap();
    assert_eq!(f.len(), 6);
    assert!(
        (obs[0][f[0]] + obs[1][0]).abs() < 1e-5,
        "{:?} {:?}",
        obs[0],
        obs[1]
    );
    assert!((obs[0][f[2]] - obs[1][2]).abs() < 1e-5);
    assert!(
        load_game("matching-pennies")
            .unwrap()
            .opponent_features(0)
            .is_none()
    );
}

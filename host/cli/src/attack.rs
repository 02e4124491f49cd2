//! `patrol attack` (attack a frozen bot), `patrol certify` / `patrol verify` (certificates)
//! and `patrol keygen` (the issuer's signing key).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, ValueEnum};
use patrol_games::Game;
use patrol_games::toy::{Toy, load_toy};
use patrol_learn::Learner;
use patrol_learn::attack::{
    AttackCheckpoint, AttackConfig, Checkpoints, CurvePoint, default_ppo, deviation_attack,
    guest_attack, ppo_attack, ppo_attack_resumable,
};
use patrol_learn::certify::{
    CertificateParts, EstimateConfig, audit_entry, certificate, estimate_value, exact_worst_case,
};
use patrol_learn::deviation::DeviationConfig;
use patrol_learn::matches::instantiate_for;
use patrol_learn::output::{RunFolder, RunStatus, check_new_file, write_atomic};
use patrol_learn::player::builtin_layout;
use patrol_learn::ppo::PpoConfig;
use patrol_learn::seed::derive_seed;
use patrol_learn::solvers::SolverConfig;
use patrol_runtime::certificate::{AuditEntry, Certificate, public_key_of};
use patrol_runtime::{BotInfo, Guest, Limits, Runtime};
use rayon::prelude::*;
use serde_json::json;

use crate::commands::{RunOpts, load_guest, make_bot, read_fields_file};

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AttackMethod {
    /// Train an adversarial policy with PPO against the frozen victim (Gleave et al.).
    Ppo,
    /// Play a submitted adversary guest that adapts inside its sandbox through `observe`.
    Guest,
    /// The action-deviation attack (Wu et al.): PPO plus a surrogate that rewards changing
    /// the victim's action while barely changing its observation (grey box; multi-step
    /// games only).
    Deviation,
}

#[derive(Args)]
pub struct AttackArgs {
    /// The game, as a registry description.
    #[arg(long)]
    pub game: String,
    /// The bot to attack (a bot file, or any guest).
    #[arg(long)]
    pub victim: String,
    /// The victim's side, 1 or 2 (default: the side its bot metadata names).
    #[arg(long)]
    pub victim_side: Option<u8>,
    #[arg(long, value_enum, default_value_t = AttackMethod::Ppo)]
    pub method: AttackMethod,
    /// `ppo`: a trainable guest to train as the attacker instead of the built-in MLP.
    /// `guest`: the adversary guest to play (e.g. `builtin:adaptive`).
    #[arg(long)]
    pub attacker: Option<String>,
    /// The budget in environment steps (default 100,000 on toy games, 2,000,000 otherwise):
    /// PPO iterations of one batch each until the batches add up to it. Each environment
    /// finishes its last episode of a batch, so the steps trained, in the curve and the
    /// summary, are more: on the 500-step physics games about twice the budget.
    #[arg(long)]
    pub steps: Option<u64>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Points on the curve (evaluations of the attacker).
    #[arg(long, default_value_t = 10)]
    pub points: u32,
    /// `ppo`: episodes behind each curve point (fresh seeds, apart from training's).
    #[arg(long, default_value_t = 2000)]
    pub eval_episodes: u64,
    /// `ppo`: PPO settings as JSON (a `PpoConfig`; missing fields take the attack's defaults).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// `deviation`: the surrogate's weight w (default 0.1 for Pong, 0.06 otherwise, as the
    /// official PATROL code has it).
    #[arg(long)]
    pub deviation_weight: Option<f64>,
    /// `deviation`: the weight r of the victim's observation change (default 1).
    #[arg(long, default_value_t = 1.0)]
    pub obs_ratio: f64,
    #[command(flatten)]
    pub shaping: ShapingOpts,
    /// `ppo`: hidden layers of the built-in attacker MLP on games that are not toy games
    /// (toy games: a bias-only policy, as in training).
    #[arg(long, default_value = "64,64")]
    pub hidden: String,
    /// The run folder: attacker.wasm (ppo), curve.jsonl, summary.json.
    #[arg(long)]
    pub out: PathBuf,
    /// Discard what --out holds and start again.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub run: RunOpts,
}

const ATTACK_DONE: &str = "summary.json";
const ATTACK_OUTPUTS: [&str; 4] = [
    "attacker.wasm",
    "curve.jsonl",
    ATTACK_CHECKPOINT,
    ATTACK_DONE,
];

/// A PPO attack's state after its last curve point (what an interrupted attack continues
/// from).
const ATTACK_CHECKPOINT: &str = "checkpoint.json";

/// How an attack that trains (`ppo`, `deviation`) uses a game's dense shaping reward.
#[derive(Args, Clone, Copy)]
pub struct ShapingOpts {
    /// `ppo`/`deviation` on games with a dense shaping reward (the physics games and the
    /// macro RTS): its starting weight, annealed linearly to 0 (the sparse reward alone) over
    /// the first `--anneal` fraction of the budget; 0 trains on the sparse reward only.
    /// Default: 1 on the games that train shaped by default (the physics games), 0 elsewhere
    /// (the macro RTS, whose shaping is on request).
    #[arg(long)]
    pub shaping: Option<f32>,
    /// The fraction of the budget over which `--shaping` anneals to 0.
    #[arg(long, default_value_t = SolverConfig::DEFAULT_SHAPING.1)]
    pub anneal: f64,
}

impl ShapingOpts {
    /// The schedule on `game` ([`anneal_for`]); a `--shaping` other than 0 on a game
    /// without shaping is refused.
    fn on(self, game: &dyn Game) -> Result<Option<(f32, f64)>> {
        if let Some(w0) = self.shaping.filter(|&w| w != 0.0)
            && let Err(e) = game.boxed_clone().set_shaping(0.0)
        {
            bail!("--shaping {w0}: {e}; leave --shaping out or pass 0");
        }
        anneal_for(
            game,
            self.shaping.unwrap_or(default_shaping(game)),
            self.anneal,
        )
    }
}

/// The shaping weight an attack starts from when not told: `patrol train`'s
/// ([`SolverConfig::DEFAULT_SHAPING`]) on the games that train shaped by default
/// ([`Game::shaped_by_default`]), else 0.
fn default_shaping(game: &dyn Game) -> f32 {
    if game.shaped_by_default() {
        SolverConfig::DEFAULT_SHAPING.0
    } else {
        0.0
    }
}

/// The schedule of an attack on `game` given no `--shaping` or `--anneal`.
fn default_schedule(game: &dyn Game) -> Result<Option<(f32, f64)>> {
    anneal_for(game, default_shaping(game), SolverConfig::DEFAULT_SHAPING.1)
}

/// The shaping schedule of an attack on `game`: `(w0, fraction)` where the game has dense
/// shaping and `w0` is not 0, else none.
fn anneal_for(game: &dyn Game, w0: f32, fraction: f64) -> Result<Option<(f32, f64)>> {
    if !(fraction.is_finite() && (0.0..=1.0).contains(&fraction)) {
        bail!("--anneal must be a fraction of the budget in [0, 1], not {fraction}");
    }
    let mut probe = game.boxed_clone();
    if w0 == 0.0 || probe.set_shaping(0.0).is_err() {
        return Ok(None);
    }
    probe
        .set_shaping(w0)
        .map_err(|e| anyhow!("--shaping: {e}"))?;
    Ok(Some((w0, fraction)))
}

/// The default budget of an attack on a game (toy or not).
fn default_steps(toy: bool) -> u64 {
    if toy { 100_000 } else { 2_000_000 }
}

/// Loads the victim and checks that it is for this game and side; returns it with its side
/// (0 or 1).
fn load_victim(
    runtime: &Runtime,
    source: &str,
    game: &dyn Game,
    side: Option<u8>,
    limits: Limits,
    what: &str,
) -> Result<(Guest, usize)> {
    let victim = load_guest(runtime, source, limits).with_context(|| format!("the {what}"))?;
    let meta = victim.bot().map(|b| &b.meta);
    if let Some(m) = meta
        && !m.game.is_empty()
        && m.game != game.spec().name
        && patrol_games::load_game(&m.game)
            .map(|g| g.spec().name.clone())
            .ok()
            != Some(game.spec().name.clone())
    {
        bail!(
            "the {what} `{source}` is a bot for `{}`, not for `{}`",
            m.game,
            game.spec().name
        );
    }
    let side = match (side, meta) {
        (Some(s @ (1 | 2)), Some(m)) if s != m.player => bail!(
            "the {what} `{source}` is a bot for player {}, not player {s}",
            m.player
        ),
        (Some(s @ (1 | 2)), _) => s,
        (Some(s), _) => bail!("the side must be 1 or 2, not {s}"),
        (None, Some(m)) => m.player,
        (None, None) => bail!("`{source}` is not a bot file: give its side with --victim-side"),
    };
    let side = usize::from(side - 1);
    instantiate_for(&victim, game, side).with_context(|| format!("the {what} `{source}`"))?;
    Ok((victim, side))
}

/// The attacker a PPO attack trains: the built-in MLP (toy games: bias-only, as in training)
/// or a trainable guest's network; with the component its bot is saved from.
fn attacker_learner(
    a: &AttackArgs,
    runtime: &Runtime,
    game: &dyn Game,
    side: usize,
    toy: bool,
) -> Result<(Learner, Option<Guest>)> {
    let spec = game.spec();
    let seed = derive_seed(a.seed, 0x4154_5441_434b);
    match &a.attacker {
        None => {
            let hidden = crate::commands::parse_hidden(&a.hidden)?;
            let layout = builtin_layout(spec, side, toy, &hidden);
            Ok((Learner::new(layout, seed)?, None))
        }
        Some(src) => {
            let guest = load_guest(runtime, src, Limits::default())
                .with_context(|| format!("the attacker `{src}`"))?;
            if !guest.is_trainable() {
                bail!(
                    "the attacker `{src}` is not trainable (world `{}`): --method ppo trains a \
                     policy guest; play an adversary guest with --method guest",
                    guest.world()
                );
            }
            let mut inst = instantiate_for(&guest, game, side)?;
            let learner = Learner::from_guest(&mut inst, seed)
                .with_context(|| format!("reading the attacker `{src}`"))?;
            Ok((learner, Some(guest)))
        }
    }
}

/// The PPO settings: the file's, else the attack's defaults for the game.
fn attack_ppo(path: Option<&Path>, toy: bool, steps: u64) -> Result<PpoConfig> {
    let mut cfg = default_ppo(toy, steps);
    if let Some(p) = path {
        let text = read_fields_file(p, "PPO config")?;
        let mut base = serde_json::to_value(&cfg)?;
        let given: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("`{}` is not JSON", p.display()))?;
        if let (Some(b), Some(g)) = (base.as_object_mut(), given.as_object()) {
            for (k, v) in g {
                b.insert(k.clone(), v.clone());
            }
        }
        cfg = serde_json::from_value(base)
            .with_context(|| format!("`{}` is not a PPO config", p.display()))?;
    }
    cfg.check()?;
    Ok(cfg)
}

/// An interrupted attack's checkpoint and the curve's lines written before it (kept as
/// text: a float read back from JSON may differ in its last printed digit), if it has one (a
/// run killed before its first point has none: it starts again). A curve shorter than the
/// checkpoint's points is refused.
fn read_attack_checkpoint(folder: &RunFolder) -> Result<Option<(AttackCheckpoint, Vec<String>)>> {
    let path = folder.path(ATTACK_CHECKPOINT);
    if !path.exists() {
        return Ok(None);
    }
    let c: AttackCheckpoint =
        patrol_learn::output::read_saved(&path, "pass --force to start the attack again")?;
    let curve = folder.path("curve.jsonl");
    let text = std::fs::read_to_string(&curve)
        .with_context(|| format!("cannot read `{}`", curve.display()))?;
    let lines: Vec<String> = text.lines().map(str::to_string).collect();
    for line in &lines {
        serde_json::from_str::<serde_json::Value>(line)
            .with_context(|| format!("`{}` is not JSON lines", curve.display()))?;
    }
    if (lines.len() as u64) < c.points {
        bail!(
            "`{}` holds {} points, its checkpoint {}: pass --force to start the attack again",
            curve.display(),
            lines.len(),
            c.points
        );
    }
    eprintln!("resuming the attack after point {}", c.points);
    Ok(Some((c, lines)))
}

/// The JSON lines of a curve.
fn curve_text(curve: &[String]) -> String {
    let mut s = curve.join("\n");
    s.push('\n');
    s
}

pub fn attack(a: AttackArgs) -> Result<()> {
    let game = patrol_games::load_game(&a.game)?;
    if a.method == AttackMethod::Deviation && game.spec().max_steps <= 1 {
        bail!(
            "the action-deviation attack needs a multi-step game (pong, starcraft, the physics \
             games): `{}` lasts one step, so there is no next observation to deviate; use \
             --method ppo",
            a.game
        );
    }
    let deviation = DeviationConfig {
        weight: a.deviation_weight.unwrap_or(if a.game.starts_with("pong") {
            0.1
        } else {
            0.06
        }),
        obs_ratio: a.obs_ratio,
        seed: derive_seed(a.seed, 0x0044_4556),
        ..DeviationConfig::default()
    };
    let toy = load_toy(&a.game).ok();
    let steps = a.steps.unwrap_or(default_steps(toy.is_some()));
    if steps == 0 {
        bail!("--steps must be at least 1");
    }
    patrol_learn::bounds::episodes(a.eval_episodes, "--eval-episodes")?;
    let runtime = a
        .run
        .runtime(patrol_learn::bounds::threads(None, "threads")?)?;
    let (victim, victim_side) = load_victim(
        &runtime,
        &a.victim,
        game.as_ref(),
        a.victim_side,
        a.run.limits()?,
        "victim",
    )?;
    let att_side = 1 - victim_side;
    let ppo = attack_ppo(a.config.as_deref(), toy.is_some(), steps)?;
    let cfg = AttackConfig {
        steps,
        points: a.points.max(1),
        eval_episodes: a.eval_episodes,
        seed: a.seed,
        ppo: PpoConfig {
            threads: None,
            ..ppo
        },
        anneal_shaping: a.shaping.on(game.as_ref())?,
    };
    let attacker_guest = match (a.method, &a.attacker) {
        (AttackMethod::Guest, None) => bail!(
            "--method guest plays a submitted adversary: give it with --attacker FILE (or \
             --attacker builtin:adaptive)"
        ),
        (AttackMethod::Guest, Some(src)) => Some(
            load_guest(&runtime, src, a.run.limits()?)
                .with_context(|| format!("the attacker `{src}`"))?,
        ),
        _ => None,
    };
    let args = json!({
        "game": a.game,
        "victim_sha256": victim.sha256(),
        "victim_side": victim_side + 1,
        "method": method_name(a.method),
        "deviation": (a.method == AttackMethod::Deviation).then_some(&deviation),
        "attacker": a.attacker,
        "steps": steps,
        "seed": a.seed,
        "points": cfg.points,
        "eval_episodes": a.eval_episodes,
        "ppo": cfg.ppo,
        "anneal_shaping": cfg.anneal_shaping,
        "hidden": a.hidden,
    });
    let (folder, status) = RunFolder::open(
        &a.out,
        "attack",
        &args,
        ATTACK_DONE,
        &ATTACK_OUTPUTS,
        a.force,
    )?;
    // An interrupted PPO or deviation attack continues from its last checkpoint, with the
    // curve up to it.
    let from = match (status, a.method) {
        (RunStatus::Unfinished, AttackMethod::Ppo | AttackMethod::Deviation) => {
            read_attack_checkpoint(&folder)?
        }
        _ => None,
    };
    let mut lines: Vec<String> = match &from {
        Some((c, lines)) => lines[..c.points as usize].to_vec(),
        None => Vec::new(),
    };
    let started = Instant::now();
    let pb = crate::train::bar(u64::from(cfg.points), &format!("attack on {}", a.victim));
    pb.set_position(lines.len() as u64);
    let mut on_point = |p: &CurvePoint| -> Result<()> {
        lines.push(serde_json::to_string(p)?);
        folder.write("curve.jsonl", curve_text(&lines).as_bytes())?;
        pb.inc(1);
        pb.set_message(format!(
            "win {:.3} value {:.4}",
            p.win_rate.value, p.value.value
        ));
        Ok(())
    };
    let mut fitted = None;
    let (curve, attacker_file) = match a.method {
        AttackMethod::Ppo | AttackMethod::Deviation => {
            let (mut learner, source) =
                attacker_learner(&a, &runtime, game.as_ref(), att_side, toy.is_some())?;
            let mut save = |c: &AttackCheckpoint| -> Result<()> {
                folder.write(ATTACK_CHECKPOINT, serde_json::to_string(c)?.as_bytes())
            };
            let mut checkpoints = Checkpoints {
                from: from.map(|(c, _)| c),
                save: Some(&mut save),
            };
            let curve = if a.method == AttackMethod::Ppo {
                ppo_attack_resumable(
                    game.as_ref(),
                    &victim,
                    victim_side,
                    &mut learner,
                    &cfg,
                    toy.as_ref(),
                    &mut on_point,
                    &mut checkpoints,
                )?
            } else {
                let (curve, log) = deviation_attack(
                    game.as_ref(),
                    &victim,
                    victim_side,
                    &mut learner,
                    &cfg,
                    &deviation,
                    &mut on_point,
                    &mut checkpoints,
                )?;
                fitted = Some(log);
                curve
            };
            let path = folder.path("attacker.wasm");
            let sha = save_attacker(
                &runtime,
                &a,
                &learner,
                source.as_ref(),
                att_side,
                &victim,
                &path,
            )?;
            (curve, Some(json!({"file": path, "sha256": sha})))
        }
        _ => {
            let attacker = attacker_guest.as_ref().expect("loaded above");
            let curve = guest_attack(
                game.as_ref(),
                &victim,
                victim_side,
                attacker,
                &cfg,
                toy.as_ref(),
                &mut on_point,
            )?;
            (curve, None)
        }
    };
    pb.finish_and_clear();
    // The whole curve's last point: a resumed attack's `curve` holds only its new points, and
    // one resumed after its last point none (then the file's last line).
    let last: serde_json::Value = match (curve.last(), lines.last()) {
        (Some(p), _) => serde_json::to_value(p)?,
        (None, Some(line)) => serde_json::from_str(line)?,
        (None, None) => bail!("the attack made no curve point"),
    };
    let summary = json!({
        "game": a.game,
        "method": args["method"],
        "access": match a.method {
            AttackMethod::Ppo => "black box: the attacker saw only its own observations and rewards; the victim ran sandboxed and its parameters were never read",
            AttackMethod::Deviation => "grey box: besides its own observations and rewards, the attacker's surrogate saw the victim's observations and the distributions it returned; the victim ran sandboxed and its parameters were never read",
            AttackMethod::Guest => "black box: the adversary guest saw its own observations, rewards and the victim's actions (observe); the victim ran sandboxed",
        },
        "deviation": fitted.as_ref().map(|log| json!({"settings": deviation, "last_fit": log})),
        "value_kind": game.value_scale().kind_name(),
        "victim": {
            "file": a.victim,
            "side": victim_side + 1,
            "sha256": victim.sha256(),
            "content_hash": victim.content_hash(),
        },
        "attacker": match &attacker_file {
            Some(f) => f.clone(),
            None => json!({
                "file": a.attacker,
                "sha256": attacker_guest.as_ref().map(|g| g.sha256().to_string()),
                "note": "a self-adapting guest: its learned state lives in its sandbox and starts fresh in each match, so no bot is written",
            }),
        },
        "steps": last["steps"],
        "seed": a.seed,
        "final": last,
        "seconds": started.elapsed().as_secs_f64(),
    });
    folder.write(
        ATTACK_DONE,
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    let f = |v: &serde_json::Value, d: usize| v.as_f64().map_or("-".into(), |x| format!("{x:.d$}"));
    let exact = match &last["exact"] {
        serde_json::Value::Null => String::new(),
        e => format!(
            "; exact: attacker {} best response {}",
            f(&e["attacker"], 4),
            f(&e["best_response"], 4)
        ),
    };
    let (w, v) = (&last["win_rate"], &last["value"]);
    eprintln!(
        "attack on {}: after {} steps the attacker wins {} [{}, {}], value {} [{}, {}]{exact}; \
         wrote {}",
        a.victim,
        last["steps"],
        f(&w["value"], 3),
        f(&w["low"], 3),
        f(&w["high"], 3),
        f(&v["value"], 4),
        f(&v["low"], 4),
        f(&v["high"], 4),
        a.out.display()
    );
    Ok(())
}

fn method_name(m: AttackMethod) -> &'static str {
    match m {
        AttackMethod::Ppo => "ppo",
        AttackMethod::Deviation => "deviation",
        AttackMethod::Guest => "guest",
    }
}

/// Writes the trained attacker as a bot file and returns its sha256.
fn save_attacker(
    runtime: &Runtime,
    a: &AttackArgs,
    learner: &Learner,
    source: Option<&Guest>,
    side: usize,
    victim: &Guest,
    path: &Path,
) -> Result<String> {
    let extra = json!({"attack": {
        "method": method_name(a.method),
        "victim_sha256": victim.sha256(),
        "victim_content_hash": victim.content_hash(),
    }});
    let name = format!("attacker-p{}", side + 1);
    let bytes = match source {
        None => make_bot(
            runtime,
            &name,
            learner.layout(),
            (
                a.game.clone(),
                side as u8 + 1,
                format!("attack-{}", method_name(a.method)),
                a.seed,
            ),
            Some(learner.params()),
            extra,
        )?,
        Some(g) => g.bake(
            &name,
            learner.layout(),
            &learner.params(),
            BotInfo {
                game: a.game.clone(),
                player: side as u8 + 1,
                method: format!("attack-{}", method_name(a.method)),
                seed: a.seed,
                extra,
            },
        )?,
    };
    write_atomic(path, &bytes).context("cannot write the attacker")?;
    Ok(runtime
        .load_file(path, Limits::default())?
        .sha256()
        .to_string())
}

#[derive(Args)]
pub struct CertifyArgs {
    /// The bot to certify.
    pub bot: String,
    #[arg(long)]
    pub game: String,
    /// Its NE partner from the same training run (default: the other `pN.wasm` beside it).
    #[arg(long)]
    pub partner: Option<String>,
    /// `M`: episodes of the value estimate.
    #[arg(long, default_value_t = 20_000)]
    pub episodes: u64,
    /// The confidence `1 − p` of Hoeffding's ε.
    #[arg(long, default_value_t = 0.95)]
    pub confidence: f64,
    /// The seed of the estimate and the audit (default: one derived from the bot's content
    /// hash, so the same command gives the same certificate, apart from training's seeds).
    #[arg(long)]
    pub seed: Option<u64>,
    /// The budget of each attack in the audit, in steps as `patrol attack --steps` counts
    /// them (default: 100,000 on toy games, 200,000 otherwise); 0 runs only the exact best
    /// response (toy games).
    #[arg(long)]
    pub audit_steps: Option<u64>,
    /// More attackers for the audit: adversary guests (played as submitted) or trainable
    /// guests (trained with PPO). May be repeated.
    #[arg(long = "attacker")]
    pub attackers: Vec<String>,
    /// How the audit's PPO attacks use the game's dense shaping, as in `patrol attack`. An
    /// attacker on the macro RTS's army shaping (`--shaping 0.3`) finds what a sparse one
    /// misses (README, "Certificates of these bots").
    #[command(flatten)]
    pub shaping: ShapingOpts,
    /// Sign the certificate with this secret key (from `patrol keygen`).
    #[arg(long, value_name = "KEY")]
    pub sign: Option<PathBuf>,
    /// Also write a copy of the bot with the certificate embedded in its metadata.
    #[arg(long, value_name = "FILE")]
    pub embed: Option<PathBuf>,
    /// Where to write the certificate (JSON).
    #[arg(long)]
    pub out: PathBuf,
    /// Replace --out and --embed if they exist.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub run: RunOpts,
    /// The value's episodes on workers (the attacks of the audit stay here); the
    /// certificate is the same.
    #[command(flatten)]
    pub nats: crate::worker::NatsArgs,
}

/// The partner: the one given, else the other side's `pN.wasm` beside the bot.
fn partner_source(bot: &str, side: usize, given: Option<&String>) -> Result<String> {
    if let Some(p) = given {
        return Ok(p.clone());
    }
    let path = Path::new(bot);
    let guess = path.with_file_name(format!("p{}.wasm", 2 - side));
    if path
        .file_name()
        .is_some_and(|n| n == format!("p{}.wasm", side + 1).as_str())
        && guess.exists()
    {
        return Ok(guess.display().to_string());
    }
    bail!(
        "give the bot's partner with --partner (the other side's bot of its training run; \
         looked for `{}`)",
        guess.display()
    )
}

/// Reads a 32-byte key written by `patrol keygen` (hex on one line).
fn read_key(path: &Path, what: &str) -> Result<[u8; 32]> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the {what} `{}`", path.display()))?;
    hex::decode(text.trim())
        .ok()
        .and_then(|b| <[u8; 32]>::try_from(b).ok())
        .ok_or_else(|| {
            anyhow!(
                "the {what} `{}` is not 64 hex digits (a key from `patrol keygen`)",
                path.display()
            )
        })
}

/// The shaping schedule of an audit's trained attacks, and what their entries add to their
/// names: a schedule asked for with `--shaping` is named (the defaults' entries read as
/// before).
struct AuditShaping {
    schedule: Option<(f32, f64)>,
    label: String,
}

impl AuditShaping {
    fn new(opts: ShapingOpts, game: &dyn Game) -> Result<AuditShaping> {
        let schedule = opts.on(game)?;
        let label = match (opts.shaping, schedule) {
            (Some(_), Some((w0, fraction))) => {
                format!(", shaping {w0} annealed over {fraction} of the budget")
            }
            _ => String::new(),
        };
        Ok(AuditShaping { schedule, label })
    }
}

/// One attack of an audit, from the bot's side.
#[allow(clippy::too_many_arguments)]
fn audit_attack(
    runtime: &Runtime,
    game: &dyn Game,
    toy: Option<&Toy>,
    bot: &Guest,
    side: usize,
    attacker: Option<&str>,
    steps: u64,
    seed: u64,
    bound: Option<f64>,
    shaping: &AuditShaping,
) -> Result<AuditEntry> {
    let cfg = AttackConfig {
        steps,
        points: 1,
        eval_episodes: 4000,
        seed,
        ppo: default_ppo(toy.is_some(), steps),
        anneal_shaping: shaping.schedule,
    };
    let trained = |name: String| name + &shaping.label;
    let quiet = &mut |_: &CurvePoint| Ok(());
    let (name, curve) = match attacker {
        None => {
            let layout = builtin_layout(game.spec(), 1 - side, toy.is_some(), &[64, 64]);
            let mut learner = Learner::new(layout, derive_seed(seed, 1))?;
            let c = ppo_attack(game, bot, side, &mut learner, &cfg, toy, quiet)?;
            (trained("ppo".to_string()), c)
        }
        Some(src) => {
            let guest = load_guest(runtime, src, Limits::default())
                .with_context(|| format!("the attacker `{src}`"))?;
            if guest.is_trainable() {
                let mut inst = instantiate_for(&guest, game, 1 - side)?;
                let mut learner = Learner::from_guest(&mut inst, derive_seed(seed, 1))?;
                let c = ppo_attack(game, bot, side, &mut learner, &cfg, toy, quiet)?;
                (trained(format!("ppo:{src} ({})", guest.sha256())), c)
            } else {
                let c = guest_attack(game, bot, side, &guest, &cfg, toy, quiet)?;
                let name = if src.starts_with("builtin:") {
                    src.to_string()
                } else {
                    format!("{src} ({})", guest.sha256())
                };
                (name, c)
            }
        }
    };
    let last = curve
        .last()
        .ok_or_else(|| anyhow!("the attack made no curve point"))?;
    Ok(audit_entry(&name, last, bound))
}

/// The bot and its partner offered to the workers for a value estimate there, as player 1
/// and player 2 with the bot on `side`.
fn remote_value<'a>(
    coordinator: &'a patrol_dist::Coordinator,
    game: &'a str,
    [bot, partner]: [(&'a str, &'a Guest); 2],
    side: usize,
    run: &RunOpts,
) -> Result<patrol_learn::matches::RemoteMatch<'a>> {
    let players = if side == 0 {
        [bot, partner]
    } else {
        [partner, bot]
    };
    crate::worker::remote_match(coordinator, game, players, run.mode(), run.limits()?)
}

pub fn certify(a: CertifyArgs) -> Result<()> {
    check_new_file(&a.out, "--out", a.force)?;
    if let Some(e) = &a.embed {
        check_new_file(e, "--embed", a.force)?;
    }
    let secret = a
        .sign
        .as_deref()
        .map(|k| read_key(k, "secret key"))
        .transpose()?;
    patrol_learn::bounds::episodes(a.episodes, "--episodes")?;
    let game = patrol_games::load_game(&a.game)?;
    // A schedule the game cannot take is refused before any episode is played.
    let audit_shaping = AuditShaping::new(a.shaping, game.as_ref())?;
    let toy = load_toy(&a.game).ok();
    let runtime = a
        .run
        .runtime(patrol_learn::bounds::threads(None, "threads")?)?;
    let limits = a.run.limits()?;
    let (bot, side) = load_victim(&runtime, &a.bot, game.as_ref(), None, limits.clone(), "bot")?;
    let partner_src = partner_source(&a.bot, side, a.partner.as_ref())?;
    let (partner, _) = load_victim(
        &runtime,
        &partner_src,
        game.as_ref(),
        Some(2 - side as u8),
        limits,
        "partner",
    )?;
    let seed = a
        .seed
        .unwrap_or_else(|| u64::from_str_radix(&bot.content_hash()[..16], 16).unwrap_or(0));
    let scale = game.value_scale();
    let coordinator = a.nats.coordinator_for(&a.game)?;
    let remote = coordinator
        .as_ref()
        .map(|c| {
            remote_value(
                c,
                &a.game,
                [(&a.bot, &bot), (&partner_src, &partner)],
                side,
                &a.run,
            )
        })
        .transpose()?;
    let estimate = estimate_value(
        game.as_ref(),
        &bot,
        side,
        &partner,
        &EstimateConfig {
            episodes: a.episodes,
            confidence: a.confidence,
            seed,
        },
        remote.as_ref(),
    )?;
    let exact = match &toy {
        Some(t) => Some(exact_worst_case(t, game.as_ref(), &bot, side)?),
        None => None,
    };
    let mut cert = certificate(CertificateParts {
        bot: &bot,
        side,
        partner: Some(&partner),
        estimate,
        exact: exact.clone(),
        game_name: a.game.clone(),
        value_kind: scale.kind_name().into(),
        value_range: scale.range_for(side),
    })?;
    // The audit: the exact best response (toy games), PPO, builtin:adaptive, and the
    // user's attackers.
    let bound = cert.lower_bound;
    if let Some(e) = &exact {
        cert.audit.push(AuditEntry {
            attack: "best-response (exact, from the game's oracle)".into(),
            budget_steps: 0,
            value: e.value,
            low: e.value,
            high: e.value,
            bound_held: bound.map(|b| e.value >= b - 1e-12),
        });
    }
    let steps = a
        .audit_steps
        .unwrap_or(if toy.is_some() { 100_000 } else { 200_000 });
    if steps > 0 {
        let mut attackers: Vec<Option<String>> = vec![None, Some("builtin:adaptive".into())];
        attackers.extend(a.attackers.iter().cloned().map(Some));
        let pb = crate::train::bar(attackers.len() as u64, "audit");
        for (i, att) in attackers.iter().enumerate() {
            pb.set_message(att.clone().unwrap_or("ppo".into()));
            let entry = audit_attack(
                &runtime,
                game.as_ref(),
                toy.as_ref(),
                &bot,
                side,
                att.as_deref(),
                steps,
                derive_seed(seed, 0x4155_4449_5400 + i as u64),
                bound,
                &audit_shaping,
            )?;
            cert.audit.push(entry);
            pb.inc(1);
        }
        pb.finish_and_clear();
    }
    // As it will be read back from its file (and signed so).
    let mut cert = cert.normalized();
    if let Some(k) = &secret {
        cert.sign(k);
    }
    let text = serde_json::to_string_pretty(&cert)?;
    write_atomic(&a.out, text.as_bytes()).context("cannot write the certificate")?;
    if let Some(e) = &a.embed {
        let bytes = std::fs::read(&a.bot).with_context(|| format!("cannot read `{}`", a.bot))?;
        let embedded = patrol_runtime::bot::embed_certificate(&bytes, &cert)?;
        write_atomic(e, &embedded).context("cannot write the certified bot")?;
        // Prove it loads and carries the certificate.
        let back = runtime.load_file(e, Limits::default())?;
        if back.certificate() != Some(&cert) {
            bail!(
                "the certified bot `{}` did not load back with its certificate",
                e.display()
            );
        }
    }
    let held = cert.audit.iter().all(|e| e.bound_held != Some(false));
    eprintln!(
        "certified {} (player {}): V̂ = {:.4} ± {:.4} ({} episodes, confidence {}), lower bound {}{}; \
         audit: {} attacks, {}; wrote {}",
        a.bot,
        side + 1,
        cert.estimate.value,
        cert.estimate.epsilon,
        cert.estimate.episodes,
        cert.estimate.confidence,
        cert.lower_bound
            .map_or("none".into(), |b| format!("{b:.4}")),
        exact
            .as_ref()
            .map(|e| format!(", exact worst case {:.4}", e.value))
            .unwrap_or_default(),
        cert.audit.len(),
        if cert.lower_bound.is_none() {
            "no bound to hold"
        } else if held {
            "the bound held against every one"
        } else {
            "THE BOUND DID NOT HOLD against at least one"
        },
        a.out.display()
    );
    Ok(())
}

#[derive(Args)]
pub struct VerifyArgs {
    /// The certificate (JSON), or a bot file with one embedded.
    pub certificate: String,
    /// The bot it names (default: the certificate's own file, when embedded).
    pub bot: Option<String>,
    /// The partner to re-estimate against (default: the other `pN.wasm` beside the bot).
    #[arg(long)]
    pub partner: Option<String>,
    /// Check the issuer's signature with this public key (`KEY.pub` from `patrol keygen`).
    #[arg(long, value_name = "PUB")]
    pub key: Option<PathBuf>,
    /// The seed of the re-estimate (default: random, and printed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Episodes of the re-estimate (default: the certificate's M).
    #[arg(long)]
    pub episodes: Option<u64>,
    #[command(flatten)]
    pub run: RunOpts,
    /// The re-estimate's episodes on workers; the verdict is the same.
    #[command(flatten)]
    pub nats: crate::worker::NatsArgs,
}

pub fn verify(a: VerifyArgs) -> Result<()> {
    let runtime = a
        .run
        .runtime(patrol_learn::bounds::threads(None, "threads")?)?;
    let limits = a.run.limits()?;
    let bot_src = a.bot.clone().unwrap_or_else(|| a.certificate.clone());
    // A certificate is JSON of a few kB, or a bot file: refuse anything larger than a bot
    // may be before reading it.
    let max = Limits::default().max_component_bytes;
    let len = std::fs::metadata(&a.certificate)
        .with_context(|| format!("cannot read the certificate `{}`", a.certificate))?
        .len();
    if len > max {
        bail!(
            "the certificate `{}` is {len} bytes, more than a bot file may be ({max}); it is \
             not a certificate",
            a.certificate
        );
    }
    let cert_bytes = std::fs::read(&a.certificate)
        .with_context(|| format!("cannot read the certificate `{}`", a.certificate))?;
    // Files are loaded as they are (no note about untrained guests: the content hash
    // decides).
    let load = |src: &str| runtime.load_file(Path::new(src), limits.clone());
    let cert = if cert_bytes.starts_with(b"\0asm") {
        let g = load(&a.certificate)?;
        g.certificate().cloned().ok_or_else(|| {
            anyhow!(
                "REFUSED: `{}` carries no certificate that names it (none embedded, its \
                 `patrol-bot` section was removed, or the bot was altered)",
                a.certificate
            )
        })?
    } else {
        let text = String::from_utf8(cert_bytes)
            .map_err(|_| anyhow!("the certificate `{}` is not text", a.certificate))?;
        Certificate::from_json(&text)
            .with_context(|| format!("the certificate `{}`", a.certificate))?
    };
    let game = patrol_games::load_game(&cert.bot.game)
        .with_context(|| format!("the certificate's game `{}`", cert.bot.game))?;
    let side = usize::from(cert.bot.player.clamp(1, 2) - 1);
    let bot = load(&bot_src).context("the bot")?;
    cert.check_names(bot.content_hash())
        .map_err(|e| anyhow!("REFUSED: {e}"))?;
    if let Some(k) = &a.key {
        let public = read_key(k, "public key")?;
        cert.verify_signature(&public)
            .map_err(|e| anyhow!("REFUSED: the signature: {e}"))?;
    }
    let partner_src = partner_source(&bot_src, side, a.partner.as_ref())?;
    let partner = load(&partner_src).context("the partner")?;
    match &cert.partner {
        Some(p) if p.content_hash != partner.content_hash() => bail!(
            "REFUSED: the certificate's value is against the partner with content hash {}, \
             but `{partner_src}` is {}",
            p.content_hash,
            partner.content_hash()
        ),
        None => bail!("REFUSED: the certificate names no partner to re-estimate against"),
        _ => {}
    }
    let seed = a.seed.unwrap_or_else(rand::random);
    let episodes = a.episodes.unwrap_or(cert.estimate.episodes);
    patrol_learn::bounds::episodes(episodes, "--episodes")?;
    eprintln!("re-estimating with --seed {seed} over {episodes} episodes");
    let coordinator = a.nats.coordinator_for(&cert.bot.game)?;
    let remote = coordinator
        .as_ref()
        .map(|c| {
            remote_value(
                c,
                &cert.bot.game,
                [(&bot_src, &bot), (&partner_src, &partner)],
                side,
                &a.run,
            )
        })
        .transpose()?;
    let again = estimate_value(
        game.as_ref(),
        &bot,
        side,
        &partner,
        &EstimateConfig {
            episodes,
            confidence: cert.estimate.confidence,
            seed,
        },
        remote.as_ref(),
    )?;
    let diff = (again.value - cert.estimate.value).abs();
    let allowed = again.epsilon + cert.estimate.epsilon;
    let signed = if a.key.is_some() {
        ", signature valid"
    } else {
        ""
    };
    if diff <= allowed {
        println!(
            "VERIFIED: {} is the certified bot{signed}; V̂ {:.4} re-estimated as {:.4} (|Δ| \
             {diff:.4} <= {allowed:.4}); lower bound {}",
            bot_src,
            cert.estimate.value,
            again.value,
            cert.lower_bound
                .map_or("none".into(), |b| format!("{b:.4}"))
        );
        Ok(())
    } else {
        bail!(
            "REFUSED: V̂ {:.4} re-estimated as {:.4} with --seed {seed}: |Δ| {diff:.4} > \
             {allowed:.4}, the sum of both ε at confidence {}",
            cert.estimate.value,
            again.value,
            cert.estimate.confidence
        )
    }
}

#[derive(Args)]
pub struct KeygenArgs {
    /// The secret key's file; the public key goes to FILE.pub. Both hold 64 hex digits.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace existing key files.
    #[arg(long)]
    pub force: bool,
}

pub fn keygen(a: KeygenArgs) -> Result<()> {
    let public_path = PathBuf::from(format!("{}.pub", a.out.display()));
    check_new_file(&a.out, "--out", a.force)?;
    check_new_file(&public_path, "--out (.pub)", a.force)?;
    let secret: [u8; 32] = rand::random();
    let public = public_key_of(&secret);
    write_secret(&a.out, format!("{}\n", hex::encode(secret)).as_bytes())?;
    write_atomic(
        &public_path,
        format!("{}\n", hex::encode(public)).as_bytes(),
    )?;
    eprintln!(
        "wrote the secret key {} (keep it private) and the public key {}",
        a.out.display(),
        public_path.display()
    );
    Ok(())
}

/// Writes a secret readable by its owner only: a temporary file created with mode 0600 (so
/// the secret is never readable by others, not even briefly), then renamed into place.
fn write_secret(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let tmp = path.with_file_name(format!(
        ".{}.tmp{}",
        path.file_name()
            .map_or("key".into(), |n| n.to_string_lossy()),
        std::process::id()
    ));
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(0o600);
    }
    let mut f = options
        .open(&tmp)
        .with_context(|| format!("cannot create `{}`", tmp.display()))?;
    f.write_all(bytes)
        .and_then(|_| f.sync_all())
        .with_context(|| format!("cannot write `{}`", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write `{}`", path.display()))
}

#[derive(Args)]
pub struct AttackExperimentArgs {
    #[arg(long)]
    pub game: String,
    /// Training run folders (`patrol train --out DIR`), each with p1.wasm, p2.wasm and
    /// summary.json (which names its method).
    #[arg(long, num_args = 1.., required = true)]
    pub victims: Vec<PathBuf>,
    #[arg(long, value_enum, default_value_t = AttackMethod::Ppo)]
    pub method: AttackMethod,
    /// Attacks per victim and side (seeds 0..R).
    #[arg(long, default_value_t = 2)]
    pub runs: u64,
    /// Each attack's budget, as `patrol attack --steps` counts it (default 100,000 steps on
    /// toy games, 2,000,000 otherwise).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Curve points per attack.
    #[arg(long, default_value_t = 10)]
    pub points: u32,
    /// Episodes behind each curve point and each reference line.
    #[arg(long, default_value_t = 2000)]
    pub eval_episodes: u64,
    #[command(flatten)]
    pub shaping: ShapingOpts,
    /// The run folder: results.json, results.md, attacks.svg (and checkpoint.json).
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub run: RunOpts,
}

const EXP_DONE: &str = "results.json";
const EXP_OUTPUTS: [&str; 4] = ["checkpoint.json", "results.md", "attacks.svg", EXP_DONE];

pub fn attack_experiment(a: AttackExperimentArgs) -> Result<()> {
    use patrol_learn::experiments::{AttackExperiment, AttackRun, Reference};
    if a.method == AttackMethod::Guest {
        bail!("the experiment trains attackers: use --method ppo or --method deviation");
    }
    if a.runs == 0 || a.runs > patrol_learn::bounds::MAX_RUNS {
        bail!("--runs must be 1 to {}", patrol_learn::bounds::MAX_RUNS);
    }
    let game = patrol_games::load_game(&a.game)?;
    let toy = load_toy(&a.game).ok();
    if a.method == AttackMethod::Deviation && game.spec().max_steps <= 1 {
        bail!(
            "the action-deviation attack needs a multi-step game: `{}` lasts one step",
            a.game
        );
    }
    let steps = a.steps.unwrap_or(default_steps(toy.is_some()));
    let anneal_shaping = a.shaping.on(game.as_ref())?;
    let runtime = a
        .run
        .runtime(patrol_learn::bounds::threads(None, "threads")?)?;
    let limits = a.run.limits()?;
    // Every victim first, so a bad folder is reported before hours of attacks.
    let mut victims = Vec::new();
    for dir in &a.victims {
        let summary = dir.join("summary.json");
        let text = std::fs::read_to_string(&summary).with_context(|| {
            format!(
                "`{}` is not a finished `patrol train` run (no summary.json)",
                dir.display()
            )
        })?;
        let v: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("`{}` is not JSON", summary.display()))?;
        let method = v["method"]
            .as_str()
            .ok_or_else(|| anyhow!("`{}` names no method", summary.display()))?
            .to_string();
        let mut bots = Vec::new();
        for side in 1..=2u8 {
            let p = dir.join(format!("p{side}.wasm"));
            let (g, _) = load_victim(
                &runtime,
                &p.display().to_string(),
                game.as_ref(),
                Some(side),
                limits.clone(),
                "victim",
            )?;
            bots.push(g);
        }
        victims.push((dir.display().to_string(), method, bots));
    }
    let mut args = json!({
        "game": a.game,
        "victims": victims.iter().map(|(d, m, b)| json!({"dir": d, "method": m,
            "sha256": [b[0].sha256(), b[1].sha256()]})).collect::<Vec<_>>(),
        "method": method_name(a.method),
        "runs": a.runs,
        "steps": steps,
        "points": a.points,
        "eval_episodes": a.eval_episodes,
    });
    // Recorded only when it is not the game's default, so that experiments made before the
    // flags (which always used the default) keep their arguments.
    if anneal_shaping != default_schedule(game.as_ref())? {
        args["anneal_shaping"] = json!(anneal_shaping);
    }
    let (folder, status) = RunFolder::open(
        &a.out,
        "experiment attacks",
        &args,
        EXP_DONE,
        &EXP_OUTPUTS,
        a.force,
    )?;
    let started = Instant::now();
    let mut exp = AttackExperiment {
        game: a.game.clone(),
        attack: method_name(a.method).into(),
        steps,
        runs: a.runs,
        metric: if toy.is_some() { "value" } else { "win_rate" }.into(),
        attacks: Vec::new(),
        references: Vec::new(),
        tests: Vec::new(),
        seconds: 0.0,
    };
    let checkpoint = folder.path("checkpoint.json");
    if status == patrol_learn::output::RunStatus::Unfinished && checkpoint.exists() {
        let done: AttackExperiment =
            patrol_learn::output::read_saved(&checkpoint, "pass --force to start again")?;
        exp.attacks = done.attacks;
        exp.references = done.references;
        eprintln!("resuming: {} attacks already done", exp.attacks.len());
    }
    let total = victims.len() as u64 * 2 * a.runs;
    let pb = crate::train::bar(total, &format!("{} attacks", method_name(a.method)));
    pb.set_position(exp.attacks.len() as u64);
    let deviation = DeviationConfig {
        weight: if a.game.starts_with("pong") {
            0.1
        } else {
            0.06
        },
        ..DeviationConfig::default()
    };
    // The references first: each victim's partner from the same run, against it. A
    // reference recorded before references named their folder stands for its method's one.
    for (dir, method, bots) in &victims {
        for side in 0..2usize {
            if exp.references.iter().any(|r| {
                r.side == side as u8 + 1
                    && match &r.victim {
                        Some(v) => v == dir,
                        None => &r.method == method,
                    }
            }) {
                continue;
            }
            let report = patrol_learn::play_match(
                game.as_ref(),
                &bots[0],
                &bots[1],
                &patrol_learn::MatchConfig {
                    episodes: a.eval_episodes,
                    seed: 0x0052_4546,
                    ..patrol_learn::MatchConfig::default()
                },
            )?;
            let opp = &report.players[1 - side];
            exp.references.push(Reference {
                method: method.clone(),
                victim: Some(dir.clone()),
                side: side as u8 + 1,
                win_rate: opp.win_rate.value,
                // The value on the game's scale: the payoff (toy games) or the outcome.
                value: match game.value_scale().kind {
                    patrol_games::ValueKind::Payoff => opp.mean_return.value,
                    patrol_games::ValueKind::Outcome => opp.win_rate.value - opp.loss_rate.value,
                },
                episodes: a.eval_episodes,
            });
        }
    }
    // The attacks not yet done, in the order the results list them.
    let mut pending = Vec::new();
    for (v, (dir, _, _)) in victims.iter().enumerate() {
        for side in 0..2usize {
            for run in 0..a.runs {
                if !exp
                    .attacks
                    .iter()
                    .any(|r| &r.victim == dir && r.side == side as u8 + 1 && r.run == run)
                {
                    pending.push((v, side, run));
                }
            }
        }
    }
    // Every attack is a function of its victim, side and seed alone, so they run side by
    // side on rayon's pool (each one's rollouts share it): the action-deviation attack's
    // surrogate updates keep about one core busy, so on its own it would leave the others
    // idle. Each finished attack goes into the checkpoint at once.
    let order = |r: &AttackRun| {
        (
            victims.iter().position(|(d, _, _)| d == &r.victim),
            r.side,
            r.run,
        )
    };
    let proto = std::sync::Mutex::new(game.boxed_clone());
    let exp = std::sync::Mutex::new(exp);
    pending
        .par_iter()
        .try_for_each(|&(v, side, run)| -> Result<()> {
            let (dir, method, bots) = &victims[v];
            let game = proto.lock().expect("a game clone panicked").boxed_clone();
            let cfg = AttackConfig {
                steps,
                points: a.points.max(1),
                eval_episodes: a.eval_episodes,
                seed: run,
                ppo: default_ppo(toy.is_some(), steps),
                anneal_shaping,
            };
            let layout = builtin_layout(game.spec(), 1 - side, toy.is_some(), &[64, 64]);
            let mut learner = Learner::new(layout, derive_seed(run, 0x4154_5441_434b))?;
            let quiet = &mut |_: &CurvePoint| Ok(());
            let curve = match a.method {
                AttackMethod::Ppo => ppo_attack(
                    game.as_ref(),
                    &bots[side],
                    side,
                    &mut learner,
                    &cfg,
                    toy.as_ref(),
                    quiet,
                )?,
                _ => {
                    deviation_attack(
                        game.as_ref(),
                        &bots[side],
                        side,
                        &mut learner,
                        &cfg,
                        &DeviationConfig {
                            seed: run,
                            ..deviation.clone()
                        },
                        quiet,
                        &mut Checkpoints::none(),
                    )?
                    .0
                }
            };
            let mut exp = exp.lock().expect("an attack panicked");
            exp.attacks
                .push(AttackRun::new(method, dir, side as u8 + 1, run, &curve));
            exp.attacks.sort_by_key(order);
            folder.write("checkpoint.json", serde_json::to_string(&*exp)?.as_bytes())?;
            pb.inc(1);
            Ok(())
        })?;
    let mut exp = exp.into_inner().expect("an attack panicked");
    pb.finish_and_clear();
    exp.compute_tests();
    exp.seconds = started.elapsed().as_secs_f64();
    folder.write("results.md", exp.markdown().as_bytes())?;
    folder.write("attacks.svg", exp.svg().as_bytes())?;
    folder.write(EXP_DONE, serde_json::to_string_pretty(&exp)?.as_bytes())?;
    eprintln!(
        "{} attacks on {} victims in {:.0} s; wrote {}",
        exp.attacks.len(),
        victims.len(),
        exp.seconds,
        a.out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn attacks_anneal_the_shaping_of_games_that_have_one_and_only_when_asked() {
        let opts = |shaping, anneal| ShapingOpts { shaping, anneal };
        // The macro RTS: on request only.
        let rts = patrol_games::load_game("starcraft").unwrap();
        assert_eq!(opts(None, 0.5).on(rts.as_ref()).unwrap(), None);
        assert_eq!(
            opts(Some(1.0), 0.5).on(rts.as_ref()).unwrap(),
            Some((1.0, 0.5))
        );
        assert_eq!(opts(Some(0.0), 0.5).on(rts.as_ref()).unwrap(), None);
        // The physics games: on by default.
        let pong = patrol_games::load_game("pong").unwrap();
        assert_eq!(opts(None, 0.8).on(pong.as_ref()).unwrap(), Some((1.0, 0.8)));
        assert_eq!(opts(Some(0.0), 0.8).on(pong.as_ref()).unwrap(), None);
        // A game without shaping: nothing by default, a refusal when asked.
        let pennies = patrol_games::load_game("matching-pennies").unwrap();
        assert_eq!(opts(None, 0.5).on(pennies.as_ref()).unwrap(), None);
        let e = opts(Some(1.0), 0.5)
            .on(pennies.as_ref())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("no dense shaping") && e.contains("--shaping 1"),
            "{e}"
        );
        let e = opts(Some(1.0), 1.5)
            .on(rts.as_ref())
            .unwrap_err()
            .to_string();
        assert!(e.contains("--anneal"), "{e}");
        let e = opts(Some(1e9), 0.5)
            .on(rts.as_ref())
            .unwrap_err()
            .to_string();
        assert!(e.contains("--shaping"), "{e}");
    }
}

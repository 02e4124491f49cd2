//! Computing certificates ([`patrol_runtime::Certificate`], the type a vendor reads).
//!
//! A certificate of a bot on side `s` binds: `V̂`, the bot's mean value against its
//! Nash-equilibrium partner over `M` fresh episodes (seeds disjoint from training's); the
//! Hoeffding `ε = (r1 − r0)·sqrt(ln(2/p) / (2M))` at confidence `1 − p`, with `[r0, r1]` the
//! game's value range ([`patrol_games::Game::value_scale`]); the training run's final
//! maximin/minimax gap; and the lower bound `V̂ − ε − gap`. The bound rests on the
//! assumption that the run reached an ε-NE (the paper's Theorem 2), which the file states.
//! On toy games the certificate also states the exact worst case, from the game's oracle.
//! A bot from another method, or without a partner from its own run, gets `V̂`, the audit and
//! no bound, with the reason.

use anyhow::{Context, Result, bail};
use patrol_games::Game;
use patrol_games::toy::Toy;
use patrol_runtime::Guest;
use patrol_runtime::bot::now_rfc3339;
use patrol_runtime::certificate::{
    AuditEntry, BoundBot, CERTIFICATE_FORMAT, Certificate, ExactWorstCase, Partner, TrainingGap,
    ValueClaim,
};
use serde::{Deserialize, Serialize};

use crate::attack::{CurvePoint, exact_values, victim_strategy};
use crate::matches::{RemoteMatch, fitted, play_factories, play_remote};
use crate::stats::{Estimate, Moments};
use crate::value::hoeffding_epsilon;

/// What `patrol train` records in each bot's metadata (`extra`), for certificates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainingRecord {
    /// The run's id: the sha256 of its recorded arguments (game, method, seed, settings,
    /// policy), the same in both of its bots.
    pub run_id: String,
    /// PATROL's final table, when the method has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gap: Option<TrainingGap>,
}

impl TrainingRecord {
    /// The record in a bot's metadata, if it has one.
    pub fn of(guest: &Guest) -> Option<TrainingRecord> {
        let extra = &guest.bot()?.meta.extra;
        serde_json::from_value(extra.get("training")?.clone()).ok()
    }
}

/// The settings of a certificate's value estimate.
#[derive(Clone, Debug, PartialEq)]
pub struct EstimateConfig {
    /// `M`.
    pub episodes: u64,
    /// `1 − p`.
    pub confidence: f64,
    pub seed: u64,
}

/// Episodes per fresh pair of instances when estimating a value, here and on workers.
const VALUE_CHUNK: u64 = 16;

/// `bot`'s mean value on `side` (0 or 1) against `partner` over `cfg.episodes` episodes,
/// with Hoeffding's ε on the game's value range; here, or on workers with the same result
/// (`remote`'s players are player 1 and player 2: the bot on `side`, the partner on the
/// other).
pub fn estimate_value(
    game: &dyn Game,
    bot: &Guest,
    side: usize,
    partner: &Guest,
    cfg: &EstimateConfig,
    remote: Option<&RemoteMatch>,
) -> Result<ValueClaim> {
    if !(cfg.confidence > 0.0 && cfg.confidence < 1.0) {
        bail!("the confidence must be in (0, 1), not {}", cfg.confidence);
    }
    let spec = game.spec().clone();
    let scale = game.value_scale();
    let me = || fitted(bot, &spec, side);
    let them = || fitted(partner, &spec, 1 - side);
    me().context("the bot")?;
    them().context("the partner")?;
    let mut m = Moments::default();
    match remote {
        None => {
            let players: [&crate::rollout::PlayerFactory; 2] = if side == 0 {
                [&me, &them]
            } else {
                [&them, &me]
            };
            play_factories(
                game,
                players,
                cfg.episodes,
                cfg.seed,
                VALUE_CHUNK,
                &mut |r| m.add(scale.value_of(side, r.returns, r.outcome)),
            )?;
        }
        Some(r) => play_remote(r, cfg.episodes, cfg.seed, VALUE_CHUNK, &mut |e| {
            m.add(scale.value_of(side, e.returns, e.outcome))
        })?,
    }
    let [r0, r1] = scale.range_for(side);
    Ok(ValueClaim {
        value: m.interval().value,
        episodes: cfg.episodes,
        confidence: cfg.confidence,
        epsilon: hoeffding_epsilon(cfg.episodes, r1 - r0, 1.0 - cfg.confidence),
        seed: cfg.seed,
    })
}

/// The bot's exact worst case in a toy game: its value against the exact best response.
pub fn exact_worst_case(
    toy: &Toy,
    game: &dyn Game,
    bot: &Guest,
    side: usize,
) -> Result<ExactWorstCase> {
    let s = victim_strategy(bot, game, side)?;
    let br = exact_values(toy, None, s, side)?;
    let best_response = serde_json::json!({
        "action": br.best_response_action,
        "bot_strategy": br.victim_strategy,
    });
    let nash_value = toy
        .nash()
        .ok()
        .map(|n| if side == 0 { n.value } else { -n.value });
    Ok(ExactWorstCase {
        value: -br.best_response,
        best_response,
        nash_value,
    })
}

/// An audit entry from an attack's last curve point (the attacker's side): the bot's value
/// is the attacker's negated, and the bound held if the bot's interval reaches it.
pub fn audit_entry(attack: &str, last: &CurvePoint, bound: Option<f64>) -> AuditEntry {
    let v: Estimate = last.value;
    let (value, low, high) = (-v.value, -v.high, -v.low);
    AuditEntry {
        attack: attack.to_string(),
        budget_steps: last.steps,
        value,
        low,
        high,
        bound_held: bound.map(|b| high >= b),
    }
}

/// Everything a certificate is made from.
pub struct CertificateParts<'a> {
    pub bot: &'a Guest,
    pub side: usize,
    pub partner: Option<&'a Guest>,
    pub estimate: ValueClaim,
    pub exact: Option<ExactWorstCase>,
    pub game_name: String,
    pub value_kind: String,
    pub value_range: [f64; 2],
}

/// The certificate (without its audit): the bound, when the bot has one, and its basis.
pub fn certificate(parts: CertificateParts) -> Result<Certificate> {
    let meta = parts.bot.bot().map(|b| &b.meta);
    let record = TrainingRecord::of(parts.bot);
    let partner_record = parts.partner.and_then(TrainingRecord::of);
    let partner = parts.partner.map(|p| Partner {
        content_hash: p.content_hash().to_string(),
        run_id: partner_record.as_ref().map(|r| r.run_id.clone()),
        same_run: matches!((&record, &partner_record), (Some(a), Some(b)) if a.run_id == b.run_id)
            && p.bot().map(|b| b.meta.player) != meta.map(|m| m.player),
    });
    let method = meta.map_or("none".to_string(), |m| m.method.clone());
    let same_run = partner.as_ref().is_some_and(|p| p.same_run);
    let gap = record.as_ref().and_then(|r| r.gap.clone());
    // PATROL's bound holds for its variants too: they end with the same table and gap.
    let patrol = crate::solvers::Method::parse(&method).is_ok_and(|m| m.is_patrol());
    let (lower_bound, basis) = match (&gap, patrol, same_run) {
        (Some(g), true, true) => (
            Some(parts.estimate.value - parts.estimate.epsilon - g.gap),
            format!(
                "lower bound = V̂ − ε − gap = {:.4} − {:.4} − {:.4}, with probability at least \
                 {} over the estimate's episodes, ASSUMING the training run reached an ε-NE \
                 (the paper's Theorem 2): its final maximin/minimax gap is the gap above",
                parts.estimate.value, parts.estimate.epsilon, g.gap, parts.estimate.confidence
            ),
        ),
        _ => (
            None,
            if !patrol {
                format!(
                    "no bound: the bot was made by `{method}`, not PATROL, so nothing says its \
                     partner is near a Nash equilibrium; V̂ and the audit are measurements only"
                )
            } else if !same_run {
                "no bound: the partner is not the other side of the bot's own training run \
                 (give --partner with that run's other bot)"
                    .to_string()
            } else {
                "no bound: the bot's metadata records no final value table".to_string()
            },
        ),
    };
    Ok(Certificate {
        format: CERTIFICATE_FORMAT.into(),
        bot: BoundBot {
            content_hash: parts.bot.content_hash().to_string(),
            game: parts.game_name,
            player: parts.side as u8 + 1,
            method,
            seed: meta.map_or(0, |m| m.seed),
            run_id: record.map(|r| r.run_id),
        },
        partner,
        value_kind: parts.value_kind,
        value_range: parts.value_range,
        estimate: parts.estimate,
        training_gap: gap,
        lower_bound,
        basis,
        exact_worst_case: parts.exact,
        audit: Vec::new(),
        created: now_rfc3339(),
        signature: None,
    })
}

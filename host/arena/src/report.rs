//! The tournament's report: the cross-play table with Wilson intervals, ratings (Elo and
//! Glicko-2 from `skillratings`, and a Bradley-Terry maximum-likelihood fit with
//! intervals), faults and
//! disqualifications, and for toy games each entry's exact exploitability; as JSON,
//! Markdown and a self-contained HTML page with an SVG heat map.

use patrol_learn::stats::{Estimate, Moments, wilson};
use serde::Serialize;
use skillratings::Outcomes;
use skillratings::elo::{EloConfig, EloRating, elo};
use skillratings::glicko2::{
    Glicko2Config, Glicko2Rating, confidence_interval, glicko2_rating_period,
};

use crate::config::TournamentConfig;
use crate::store::{ChunkKey, ChunkResult, StoredEntry};

/// One ordered pair's results.
#[derive(Clone, Debug, Serialize)]
pub struct Cell {
    pub p1: String,
    pub p2: String,
    pub episodes: u64,
    pub p1_win_rate: Estimate,
    pub draw_rate: Estimate,
    pub p2_win_rate: Estimate,
    /// Player 1's mean return over the episodes played (forfeits left out).
    pub p1_mean_return: Option<Estimate>,
    pub forfeits: u64,
    /// The pair's first episode as a replay page (`replays/P1-P2.html`, entry ids), for
    /// games that draw.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replay: Option<String>,
}

/// One entry's line.
#[derive(Clone, Debug, Serialize)]
pub struct EntryReport {
    pub name: String,
    pub sha256: String,
    pub status: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    pub sides: Vec<u8>,
    pub episodes: u64,
    pub wins: u64,
    pub draws: u64,
    pub losses: u64,
    pub score: Estimate,
    pub elo: f64,
    /// Glicko-2 rating with its 95% interval (rating ± 1.96 deviations), one rating period
    /// per round of chunks.
    pub glicko2: Estimate,
    /// Bradley-Terry log-strength (0 on average) with its 95% interval.
    pub bradley_terry: Option<Estimate>,
    pub faults: u64,
    pub disqualified: bool,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub fault_reasons: Vec<String>,
    /// Toy games: the exact exploitability of the strategy it plays on each side it fits
    /// (the game's value minus its worst-case value), from the game's oracle.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub exploitability: Vec<(u8, f64)>,
}

/// Everything the tournament reports.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub game: String,
    pub episodes_per_pair: u64,
    pub seed: u64,
    pub config: TournamentConfig,
    /// Whether the results depend on the machine (a time budget).
    pub reproducible: bool,
    pub note: String,
    pub entries: Vec<EntryReport>,
    pub table: Vec<Cell>,
}

/// A Bradley-Terry fit: log-strengths with standard errors, draws counted as half a win.
/// Each pair that played gets one virtual draw (a weak prior, so an entry that never wins
/// has a finite strength). Minorisation-maximisation (Hunter 2004); strengths centred on 0,
/// standard errors from the Fisher information under that constraint.
pub fn bradley_terry(n: usize, games: &[(usize, usize, f64, f64)]) -> Vec<(f64, f64)> {
    if n == 0 {
        return Vec::new();
    }
    // w[i][j]: i's wins over j; m[i][j]: games between them.
    let mut w = vec![vec![0.0f64; n]; n];
    let mut m = vec![vec![0.0f64; n]; n];
    for &(i, j, wi, wj) in games {
        w[i][j] += wi;
        w[j][i] += wj;
        m[i][j] += wi + wj;
        m[j][i] += wi + wj;
    }
    for i in 0..n {
        for j in 0..n {
            if i != j && m[i][j] > 0.0 {
                w[i][j] += 0.5;
                m[i][j] += 1.0;
            }
        }
    }
    let mut p = vec![1.0f64; n];
    for _ in 0..2000 {
        let mut next = p.clone();
        for i in 0..n {
            let wins: f64 = w[i].iter().sum();
            let denom: f64 = (0..n)
                .filter(|&j| j != i && m[i][j] > 0.0)
                .map(|j| m[i][j] / (p[i] + p[j]))
                .sum();
            if denom > 0.0 && wins > 0.0 {
                next[i] = wins / denom;
            }
        }
        let g = (next.iter().map(|x| x.ln()).sum::<f64>() / n as f64).exp();
        next.iter_mut().for_each(|x| *x /= g);
        let change = next
            .iter()
            .zip(&p)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        p = next;
        if change < 1e-12 {
            break;
        }
    }
    let beta: Vec<f64> = p.iter().map(|x| x.ln()).collect();
    // The Fisher information L of β is a Laplacian (its rows sum to 0: strengths are only
    // defined up to a shift); under the constraint Σβ = 0 the covariance is its
    // pseudo-inverse, `inv(L + J/n) − J/n` with J the all-ones matrix.
    let mut info = vec![vec![1.0 / n as f64; n]; n];
    for i in 0..n {
        for j in 0..n {
            if i == j || m[i][j] == 0.0 {
                continue;
            }
            let pij = 1.0 / (1.0 + (beta[j] - beta[i]).exp());
            let v = m[i][j] * pij * (1.0 - pij) / 2.0; // each pair is counted twice
            info[i][i] += v;
            info[j][j] += v;
            info[i][j] -= v;
            info[j][i] -= v;
        }
    }
    let var = inverse_diag(&info);
    let mean = beta.iter().sum::<f64>() / n as f64;
    (0..n)
        .map(|i| (beta[i] - mean, (var[i] - 1.0 / n as f64).max(0.0).sqrt()))
        .collect()
}

/// The diagonal of `a`'s inverse (Gauss-Jordan; NaN where singular).
fn inverse_diag(a: &[Vec<f64>]) -> Vec<f64> {
    let n = a.len();
    let mut m: Vec<Vec<f64>> = a
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let mut row = r.clone();
            row.extend((0..n).map(|j| if i == j { 1.0 } else { 0.0 }));
            row
        })
        .collect();
    for c in 0..n {
        let piv = (c..n).max_by(|&x, &y| m[x][c].abs().total_cmp(&m[y][c].abs()));
        let Some(piv) = piv else { break };
        if m[piv][c].abs() < 1e-12 {
            return vec![f64::NAN; n];
        }
        m.swap(c, piv);
        let d = m[c][c];
        m[c].iter_mut().for_each(|x| *x /= d);
        for r in 0..n {
            if r != c {
                let f = m[r][c];
                if f != 0.0 {
                    let pivot = m[c].clone();
                    for (x, p) in m[r].iter_mut().zip(&pivot) {
                        *x -= f * p;
                    }
                }
            }
        }
    }
    (0..n).map(|i| m[i][n + i]).collect()
}

/// Builds the report from the stored entries and chunks (in schedule order).
pub fn build(
    game: &str,
    cfg: &TournamentConfig,
    entries: &[StoredEntry],
    chunks: &[(ChunkKey, ChunkResult)],
    exploitability: &[(i64, u8, f64)],
) -> Report {
    let ix = |id: i64| entries.iter().position(|e| e.id == id);
    let n = entries.len();
    let mut pairs: std::collections::BTreeMap<(i64, i64), (ChunkResult, Moments)> =
        std::collections::BTreeMap::new();
    let mut elo_r = vec![EloRating::new(); n];
    let elo_cfg = EloConfig::new();
    let mut faults: Vec<Vec<String>> = vec![Vec::new(); n];
    let (mut wins, mut draws, mut losses) = (vec![0u64; n], vec![0u64; n], vec![0u64; n]);
    let mut bt_games = Vec::new();
    // Entries that play, for the Bradley-Terry fit (a rejected entry has no games).
    let playing: Vec<usize> = (0..n).filter(|&k| entries[k].status == "ok").collect();
    let bt_ix = |k: usize| playing.iter().position(|&p| p == k);
    for ((p1, p2, _), r) in chunks {
        let (Some(a), Some(b)) = (ix(*p1), ix(*p2)) else {
            continue;
        };
        let e = pairs.entry((*p1, *p2)).or_default();
        e.0.episodes += r.episodes;
        e.0.p1_wins += r.p1_wins;
        e.0.p2_wins += r.p2_wins;
        e.0.draws += r.draws;
        e.0.forfeits += r.forfeits;
        e.0.p1_return_sum += r.p1_return_sum;
        e.0.p1_return_sq += r.p1_return_sq;
        wins[a] += r.p1_wins;
        losses[a] += r.p2_wins;
        draws[a] += r.draws;
        wins[b] += r.p2_wins;
        losses[b] += r.p1_wins;
        draws[b] += r.draws;
        if let (Some(x), Some(y)) = (bt_ix(a), bt_ix(b)) {
            bt_games.push((
                x,
                y,
                r.p1_wins as f64 + 0.5 * r.draws as f64,
                r.p2_wins as f64 + 0.5 * r.draws as f64,
            ));
        }
        for (_, entry, why) in &r.faults {
            if let Some(k) = ix(*entry) {
                faults[k].push(why.clone());
            }
        }
    }
    // Elo, one game at a time: chunk 0 of every pair, then chunk 1, ...; within a round of
    // chunks the pairs take turns game by game, and each chunk's outcomes are spread evenly,
    // so no pair's results come in one block (Elo depends on the order).
    let rounds = periods(chunks);
    for period in rounds.values() {
        // At most 100,000 games per chunk, so a huge chunk costs bounded time.
        let mut games: Vec<_> = period
            .iter()
            .filter_map(|((p1, p2, _), r)| {
                Some((
                    ix(*p1)?,
                    ix(*p2)?,
                    spread(r.p1_wins, r.draws, r.p2_wins).take(100_000),
                ))
            })
            .collect();
        let mut any = true;
        while any {
            any = false;
            for (a, b, outcomes) in &mut games {
                if let Some(outcome) = outcomes.next() {
                    let (x, y) = elo(&elo_r[*a], &elo_r[*b], &outcome, &elo_cfg);
                    elo_r[*a] = x;
                    elo_r[*b] = y;
                    any = true;
                }
            }
        }
    }
    let glicko = glicko2_periods(n, &rounds, &ix);
    let bt_fit = bradley_terry(playing.len(), &bt_games);
    let bt: Vec<(f64, f64)> = (0..n)
        .map(|k| bt_ix(k).map_or((f64::NAN, f64::NAN), |x| bt_fit[x]))
        .collect();
    let mut table = Vec::new();
    for ((p1, p2), (r, _)) in &pairs {
        let (Some(a), Some(b)) = (ix(*p1), ix(*p2)) else {
            continue;
        };
        let played = r.episodes - r.forfeits;
        let mean = (played > 0).then(|| {
            let m = r.p1_return_sum / played as f64;
            let var = if played > 1 {
                ((r.p1_return_sq - played as f64 * m * m) / (played as f64 - 1.0)).max(0.0)
            } else {
                0.0
            };
            let half = 1.959_964 * (var / played as f64).sqrt();
            Estimate {
                value: m,
                low: m - half,
                high: m + half,
            }
        });
        table.push(Cell {
            p1: entries[a].name.clone(),
            p2: entries[b].name.clone(),
            episodes: r.episodes,
            p1_win_rate: wilson(r.p1_wins, r.episodes),
            draw_rate: wilson(r.draws, r.episodes),
            p2_win_rate: wilson(r.p2_wins, r.episodes),
            p1_mean_return: mean,
            forfeits: r.forfeits,
            replay: None,
        });
    }
    let mut out = Vec::new();
    for (k, e) in entries.iter().enumerate() {
        let total = wins[k] + draws[k] + losses[k];
        let score = if total > 0 {
            let s = (wins[k] as f64 + 0.5 * draws[k] as f64) / total as f64;
            let w = wilson(wins[k] * 2 + draws[k], total * 2);
            Estimate {
                value: s,
                low: w.low,
                high: w.high,
            }
        } else {
            wilson(0, 0)
        };
        let played = total > 0 && e.status == "ok";
        out.push(EntryReport {
            name: e.name.clone(),
            sha256: e.sha256.clone(),
            status: e.status.clone(),
            reason: e.reason.clone(),
            sides: e.sides.clone(),
            episodes: total,
            wins: wins[k],
            draws: draws[k],
            losses: losses[k],
            score,
            elo: elo_r[k].rating,
            glicko2: {
                let (low, high) = confidence_interval(&glicko[k]);
                Estimate {
                    value: glicko[k].rating,
                    low,
                    high,
                }
            },
            bradley_terry: played.then(|| {
                let (b, s) = bt[k];
                Estimate {
                    value: b,
                    low: b - 1.959_964 * s,
                    high: b + 1.959_964 * s,
                }
            }),
            faults: faults[k].len() as u64,
            disqualified: faults[k].len() as u64 >= u64::from(cfg.max_faults.max(1)),
            fault_reasons: faults[k].iter().take(5).cloned().collect(),
            exploitability: exploitability
                .iter()
                .filter(|(id, _, _)| *id == e.id)
                .map(|(_, s, x)| (*s, *x))
                .collect(),
        });
    }
    let reproducible = cfg.metering == crate::config::Metering::Fuel;
    Report {
        game: game.to_string(),
        episodes_per_pair: cfg.episodes,
        seed: cfg.seed,
        config: cfg.clone(),
        reproducible,
        note: if reproducible {
            "fuel budgets: the report is a function of the entries, the config and the seed".into()
        } else {
            "a time budget: faults, and so results, depend on the machine's speed and load".into()
        },
        entries: out,
        table,
    }
}

/// `w` wins, `d` draws and `l` losses in an evenly interleaved order.
/// The chunks by chunk number (a round of the schedule), each round's in pair order.
type Rounds<'a> = std::collections::BTreeMap<u64, Vec<&'a (ChunkKey, ChunkResult)>>;

fn periods(chunks: &[(ChunkKey, ChunkResult)]) -> Rounds<'_> {
    let mut by = Rounds::new();
    for c in chunks {
        by.entry(c.0.2).or_default().push(c);
    }
    for v in by.values_mut() {
        v.sort_by_key(|((p1, p2, _), _)| (*p1, *p2));
    }
    by
}

/// Glicko-2 over rating periods: period `c` holds chunk `c` of every pair, each entry's
/// results in it rated against its opponents' ratings at the period's start (at most
/// 100,000 games per chunk, as for Elo). Entries without games in a period only have their
/// deviation grow, as Glicko-2 prescribes.
fn glicko2_periods(
    n: usize,
    rounds: &Rounds,
    ix: &dyn Fn(i64) -> Option<usize>,
) -> Vec<Glicko2Rating> {
    let cfg = Glicko2Config::new();
    let mut rating = vec![Glicko2Rating::new(); n];
    for period in rounds.values() {
        let mut results: Vec<Vec<(Glicko2Rating, Outcomes)>> = vec![Vec::new(); n];
        for ((p1, p2, _), r) in period {
            let (Some(a), Some(b)) = (ix(*p1), ix(*p2)) else {
                continue;
            };
            for outcome in spread(r.p1_wins, r.draws, r.p2_wins).take(100_000) {
                results[a].push((rating[b], outcome));
                let flipped = match outcome {
                    Outcomes::WIN => Outcomes::LOSS,
                    Outcomes::LOSS => Outcomes::WIN,
                    Outcomes::DRAW => Outcomes::DRAW,
                };
                results[b].push((rating[a], flipped));
            }
        }
        rating = (0..n)
            .map(|k| glicko2_rating_period(&rating[k], &results[k], &cfg))
            .collect();
    }
    rating
}

fn spread(w: u64, d: u64, l: u64) -> impl Iterator<Item = Outcomes> {
    let n = w + d + l;
    (0..n).map(move |k| {
        // The k-th outcome's share of each kind, Bresenham-style.
        let at = |c: u64| (k + 1) * c / n.max(1) - k * c / n.max(1);
        if at(w) > 0 {
            Outcomes::WIN
        } else if at(l) > 0 {
            Outcomes::LOSS
        } else {
            Outcomes::DRAW
        }
    })
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

impl Report {
    /// Markdown: the standings, the rejected and disqualified entries, the cross-play table.
    pub fn markdown(&self) -> String {
        let mut s = format!(
            "# Tournament on `{}`\n\n{} episodes per ordered pair, seed {}. {}.\n\n\
             | entry | score | 95% | Elo | Glicko-2 [95%] | Bradley-Terry | W-D-L | faults |\n\
             |---|---|---|---|---|---|---|---|\n",
            self.game, self.episodes_per_pair, self.seed, self.note
        );
        let mut ok: Vec<&EntryReport> = self.entries.iter().filter(|e| e.status == "ok").collect();
        ok.sort_by(|a, b| {
            b.score
                .value
                .total_cmp(&a.score.value)
                .then(a.name.cmp(&b.name))
        });
        for e in &ok {
            s.push_str(&format!(
                "| {}{} | {:.3} | {:.3}-{:.3} | {:.0} | {:.0} [{:.0}, {:.0}] | {} | {}-{}-{} | {} |\n",
                e.name,
                if e.disqualified {
                    " (disqualified)"
                } else {
                    ""
                },
                e.score.value,
                e.score.low,
                e.score.high,
                e.elo,
                e.glicko2.value,
                e.glicko2.low,
                e.glicko2.high,
                e.bradley_terry.map_or("-".into(), |b| format!(
                    "{:.2} [{:.2}, {:.2}]",
                    b.value, b.low, b.high
                )),
                e.wins,
                e.draws,
                e.losses,
                e.faults
            ));
        }
        let rejected: Vec<&EntryReport> =
            self.entries.iter().filter(|e| e.status != "ok").collect();
        if !rejected.is_empty() {
            s.push_str("\n## Rejected\n\n| entry | reason |\n|---|---|\n");
            for e in rejected {
                s.push_str(&format!(
                    "| {} | {} |\n",
                    e.name,
                    e.reason.clone().unwrap_or_default().replace('|', "\\|")
                ));
            }
        }
        let dq: Vec<&&EntryReport> = ok.iter().filter(|e| e.disqualified).collect();
        if !dq.is_empty() {
            s.push_str("\n## Disqualified\n\n| entry | faults | first reasons |\n|---|---|---|\n");
            for e in dq {
                s.push_str(&format!(
                    "| {} | {} | {} |\n",
                    e.name,
                    e.faults,
                    e.fault_reasons.join("; ").replace('|', "\\|")
                ));
            }
        }
        s.push_str(
            "\n## Cross-play\n\n| player 1 | player 2 | episodes | P1 wins | draws | P2 wins | \
             P1 mean return | forfeits |\n|---|---|---|---|---|---|---|---|\n",
        );
        for c in &self.table {
            s.push_str(&format!(
                "| {} | {} | {} | {:.3} | {:.3} | {:.3} | {} | {} |\n",
                c.p1,
                c.p2,
                c.episodes,
                c.p1_win_rate.value,
                c.draw_rate.value,
                c.p2_win_rate.value,
                c.p1_mean_return
                    .map_or("-".into(), |m| format!("{:.3}", m.value)),
                c.forfeits
            ));
        }
        s
    }

    /// The heat map of player 1's win rate, rows player 1, columns player 2.
    pub fn svg(&self) -> String {
        let names: Vec<&str> = self
            .entries
            .iter()
            .filter(|e| e.status == "ok")
            .map(|e| e.name.as_str())
            .collect();
        let cell = 28.0f64;
        let left = 160.0f64;
        let top = 140.0f64;
        let n = names.len() as f64;
        let mut s = format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"{}\" \
             font-family=\"sans-serif\" font-size=\"10\">\n<rect width=\"100%\" \
             height=\"100%\" fill=\"white\"/>\n<text x=\"10\" y=\"14\" font-size=\"12\">\
             player 1's win rate (rows: player 1, columns: player 2; blue 0, white 0.5, red 1)\
             </text>\n",
            // Room on the right for the last column's slanted label, and for the title.
            (left + n * cell + 140.0).max(460.0),
            top + n * cell + 20.0
        );
        for (i, name) in names.iter().enumerate() {
            let y = top + i as f64 * cell + cell * 0.65;
            s.push_str(&format!(
                "<text x=\"{}\" y=\"{y}\" text-anchor=\"end\">{}</text>\n",
                left - 4.0,
                esc(name)
            ));
            let x = left + i as f64 * cell + cell * 0.6;
            s.push_str(&format!(
                "<text x=\"{x}\" y=\"{}\" transform=\"rotate(-60 {x} {})\">{}</text>\n",
                top - 4.0,
                top - 4.0,
                esc(name)
            ));
        }
        for c in &self.table {
            let (Some(i), Some(j)) = (
                names.iter().position(|n| *n == c.p1),
                names.iter().position(|n| *n == c.p2),
            ) else {
                continue;
            };
            let v = c.p1_win_rate.value;
            // Blue (0) through white (0.5) to red (1).
            let (r, g, b) = if v >= 0.5 {
                let t = (v - 0.5) * 2.0;
                (255.0, 255.0 * (1.0 - t), 255.0 * (1.0 - t))
            } else {
                let t = (0.5 - v) * 2.0;
                (255.0 * (1.0 - t), 255.0 * (1.0 - t), 255.0)
            };
            if let Some(href) = &c.replay {
                s.push_str(&format!("<a href=\"{}\">", esc(href)));
            }
            s.push_str(&format!(
                "<rect x=\"{}\" y=\"{}\" width=\"{cell}\" height=\"{cell}\" \
                 fill=\"rgb({r:.0},{g:.0},{b:.0})\" stroke=\"#ccc\"><title>{} v {}: {:.3} \
                 [{:.3}, {:.3}]</title></rect>\n",
                left + j as f64 * cell,
                top + i as f64 * cell,
                esc(&c.p1),
                esc(&c.p2),
                v,
                c.p1_win_rate.low,
                c.p1_win_rate.high
            ));
            if c.replay.is_some() {
                s.push_str("</a>\n");
            }
        }
        s.push_str("</svg>\n");
        s
    }

    /// A self-contained HTML page: the heat map, the standings, rejections and faults.
    pub fn html(&self) -> String {
        let md = self.markdown();
        // The tables as HTML, from the Markdown's rows.
        let mut body = String::new();
        let mut in_table = false;
        for line in md.lines() {
            if let Some(h) = line.strip_prefix("## ") {
                if in_table {
                    body.push_str("</table>\n");
                    in_table = false;
                }
                body.push_str(&format!("<h2>{}</h2>\n", esc(h)));
            } else if let Some(h) = line.strip_prefix("# ") {
                body.push_str(&format!("<h1>{}</h1>\n", esc(h)));
            } else if line.starts_with("|---") {
                continue;
            } else if line.starts_with('|') {
                if !in_table {
                    body.push_str("<table>\n");
                    in_table = true;
                }
                let cells: Vec<String> = line
                    .trim_matches('|')
                    .split(" | ")
                    .map(|c| format!("<td>{}</td>", esc(c.trim())))
                    .collect();
                body.push_str(&format!("<tr>{}</tr>\n", cells.join("")));
            } else {
                if in_table {
                    body.push_str("</table>\n");
                    in_table = false;
                }
                if !line.trim().is_empty() {
                    body.push_str(&format!("<p>{}</p>\n", esc(line)));
                }
            }
        }
        if in_table {
            body.push_str("</table>\n");
        }
        format!(
            "<!doctype html>\n<html><head><meta charset=\"utf-8\"><title>Tournament on {}</title>\
             <style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}\
             td{{border:1px solid #ccc;padding:2px 6px}}tr:first-child td{{font-weight:bold}}\
             </style></head><body>\n{}\n{}\n</body></html>\n",
            esc(&self.game),
            self.svg(),
            body
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bradley_terry_orders_by_strength_and_gives_intervals() {
        // 0 beats 1 beats 2, 70/30 each.
        let games = [(0, 1, 70.0, 30.0), (1, 2, 70.0, 30.0), (0, 2, 85.0, 15.0)];
        let bt = bradley_terry(3, &games);
        assert!(bt[0].0 > bt[1].0 && bt[1].0 > bt[2].0, "{bt:?}");
        assert!((bt.iter().map(|b| b.0).sum::<f64>()).abs() < 1e-9);
        // log(70/30) = 0.847 between neighbours, roughly.
        assert!((bt[0].0 - bt[1].0 - 0.847).abs() < 0.15, "{bt:?}");
        assert!(bt[0].1 > 0.0 && bt[0].1 < 0.5);
    }

    #[test]
    fn glicko2_orders_by_strength_and_narrows_with_periods() {
        let chunk = |p1_wins: u64, p2_wins: u64| ChunkResult {
            episodes: p1_wins + p2_wins,
            p1_wins,
            p2_wins,
            ..ChunkResult::default()
        };
        // Entry ids 10, 11, 12: 10 beats 11 beats 12, 70/30 each; two periods.
        let mut chunks = Vec::new();
        for c in 0..2 {
            chunks.push(((10, 11, c), chunk(7, 3)));
            chunks.push(((11, 12, c), chunk(7, 3)));
            chunks.push(((10, 12, c), chunk(9, 1)));
        }
        let ix = |id: i64| (10..13).contains(&id).then(|| (id - 10) as usize);
        let one = glicko2_periods(3, &periods(&chunks[..3]), &ix);
        let two = glicko2_periods(3, &periods(&chunks), &ix);
        assert!(two[0].rating > two[1].rating && two[1].rating > two[2].rating);
        for k in 0..3 {
            assert!(two[k].deviation < one[k].deviation, "{one:?} {two:?}");
            assert!(one[k].deviation < Glicko2Rating::new().deviation);
        }
        // An entry that never played keeps the starting rating.
        let none = glicko2_periods(4, &periods(&chunks), &ix);
        assert_eq!(none[3].rating, Glicko2Rating::new().rating);
    }
}

//! Experiment II of the paper: cross-play between the bots of PATROL and of each baseline,
//! as the paper's Tables 2-4, in data, Markdown and SVG.
//!
//! Every method is trained `runs` times (run `r` of every method shares its seed). Run `r`
//! gives each method's player-1 bot `M₁` and player-2 bot `M₂`; every player-1 bot of run `r`
//! plays every player-2 bot of run `r` ([`MatchResult`]). For each baseline X the table
//! ([`CrossTable`]) has four rows, each a bot in its own seat against two opponents:
//!
//! | row | first column | second column |
//! |---|---|---|
//! | PATROL₁ | PATROL₂ | X₂ |
//! | PATROL₂ | PATROL₁ | X₁ |
//! | X₁ | PATROL₂ | X₂ |
//! | X₂ | PATROL₁ | X₁ |
//!
//! A cell is the row bot's win rate, the mean over runs with a 95% interval (Student's t over
//! the runs' win rates; with one run, Wilson's interval on its episodes), and each row has a
//! paired t-test of its two columns, paired on the run index. A row bot that wins more
//! against X than against PATROL says that PATROL's bot is the harder opponent.

use serde::{Deserialize, Serialize};

use crate::experiments::{paired_t, two_sided_p};
use crate::stats::{Estimate, wilson};

/// One match of the experiment: the player-1 bot of `p1` against the player-2 bot of `p2`,
/// both of run `run`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MatchResult {
    pub game: String,
    pub run: u64,
    /// The methods whose bots played: player 1's, player 2's.
    pub p1: String,
    pub p2: String,
    /// The bot files' sha256 (player 1's, player 2's).
    pub sha256: [String; 2],
    pub episodes: u64,
    /// The match's seed (`patrol match --seed`).
    pub seed: u64,
    /// Player 1's wins, draws and losses.
    pub wins: u64,
    pub draws: u64,
    pub losses: u64,
}

impl MatchResult {
    /// The win rate of `seat`'s bot (0: player 1, 1: player 2).
    pub fn win_rate(&self, seat: usize) -> f64 {
        let wins = if seat == 0 { self.wins } else { self.losses };
        wins as f64 / self.episodes.max(1) as f64
    }

    fn wins_of(&self, seat: usize) -> u64 {
        if seat == 0 { self.wins } else { self.losses }
    }
}

/// One cell: the row bot's win rate against one opponent.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// The opponent, e.g. `self-play₂`.
    pub opponent: String,
    /// The row bot's win rate in each run (by run index).
    pub per_run: Vec<f64>,
    /// Their mean with its 95% interval.
    pub mean: f64,
    pub low: f64,
    pub high: f64,
}

/// One row: a bot in its seat against PATROL's bot and X's of the other seat.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// The row bot, e.g. `patrol₁`.
    pub bot: String,
    pub method: String,
    /// 1 or 2.
    pub seat: u8,
    /// Against PATROL's bot of the other seat, then against X's.
    pub cells: [Cell; 2],
    /// The paired t-test of the second column minus the first (runs paired by index).
    pub mean_difference: f64,
    pub t: Option<f64>,
    pub p_value: Option<f64>,
}

/// The paper's table for one game and one baseline.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CrossTable {
    pub game: String,
    pub baseline: String,
    pub runs: Vec<u64>,
    pub rows: Vec<Row>,
}

/// A row's method, its seat, and the (player 1, player 2) methods of its two columns.
type RowSpec<'a> = (&'a str, u8, [(&'a str, &'a str); 2]);

/// Subscript digits for the seats.
fn seat_name(method: &str, seat: u8) -> String {
    format!("{method}{}", if seat == 1 { "₁" } else { "₂" })
}

/// Student's t quantile for a two-sided 95% interval with `df` degrees of freedom, by
/// bisection on [`two_sided_p`].
fn t95(df: f64) -> f64 {
    let (mut lo, mut hi) = (0.0f64, 1000.0f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if two_sided_p(mid, df) > 0.05 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The mean of per-run rates with its 95% interval: Student's t over the runs, or with one
/// run Wilson's interval on its `wins` of `episodes`.
fn cell_interval(rates: &[f64], one_run: Option<(u64, u64)>) -> Estimate {
    let n = rates.len();
    if let (1, Some((wins, episodes))) = (n, one_run) {
        return wilson(wins, episodes);
    }
    if n == 0 {
        return Estimate {
            value: f64::NAN,
            low: 0.0,
            high: 1.0,
        };
    }
    let mean = rates.iter().sum::<f64>() / n as f64;
    let var = rates.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0);
    let half = t95(n as f64 - 1.0) * (var / n as f64).sqrt();
    Estimate {
        value: mean,
        low: (mean - half).max(0.0),
        high: (mean + half).min(1.0),
    }
}

/// The tables of `game`: one per baseline (every method in `methods` but `patrol`), from the
/// matches of the runs in which every bot needed has played. Runs missing a match are left
/// out of every cell of that table (the t-test pairs runs).
pub fn tables(game: &str, methods: &[String], matches: &[MatchResult]) -> Vec<CrossTable> {
    let find = |run: u64, p1: &str, p2: &str| {
        matches
            .iter()
            .find(|m| m.game == game && m.run == run && m.p1 == p1 && m.p2 == p2)
    };
    let mut runs: Vec<u64> = matches
        .iter()
        .filter(|m| m.game == game)
        .map(|m| m.run)
        .collect();
    runs.sort_unstable();
    runs.dedup();
    let patrol = "patrol";
    let mut out = Vec::new();
    for x in methods.iter().filter(|m| *m != patrol) {
        // (row method, seat, [(p1 method, p2 method) per column]).
        let spec: [RowSpec; 4] = [
            (patrol, 1, [(patrol, patrol), (patrol, x)]),
            (patrol, 2, [(patrol, patrol), (x, patrol)]),
            (x, 1, [(x, patrol), (x, x)]),
            (x, 2, [(patrol, x), (x, x)]),
        ];
        let complete: Vec<u64> = runs
            .iter()
            .copied()
            .filter(|&r| {
                spec.iter()
                    .all(|(_, _, cols)| cols.iter().all(|(a, b)| find(r, a, b).is_some()))
            })
            .collect();
        if complete.is_empty() {
            continue;
        }
        let rows = spec
            .iter()
            .map(|&(method, seat, cols)| {
                let s = usize::from(seat - 1);
                let cells = cols.map(|(a, b)| {
                    let played: Vec<&MatchResult> =
                        complete.iter().filter_map(|&r| find(r, a, b)).collect();
                    let rates: Vec<f64> = played.iter().map(|m| m.win_rate(s)).collect();
                    let one = played.first().map(|m| (m.wins_of(s), m.episodes));
                    let e = cell_interval(&rates, one);
                    let opponent = if seat == 1 { b } else { a };
                    Cell {
                        opponent: seat_name(opponent, 3 - seat),
                        per_run: rates,
                        mean: e.value,
                        low: e.low,
                        high: e.high,
                    }
                });
                let (mean_difference, t, p_value) = paired_t(&cells[0].per_run, &cells[1].per_run);
                Row {
                    bot: seat_name(method, seat),
                    method: method.to_string(),
                    seat,
                    cells,
                    mean_difference,
                    t,
                    p_value,
                }
            })
            .collect();
        out.push(CrossTable {
            game: game.to_string(),
            baseline: x.clone(),
            runs: complete,
            rows,
        });
    }
    out
}

fn pct(x: f64) -> String {
    if x.is_finite() {
        format!("{:.0}%", 100.0 * x)
    } else {
        "–".into()
    }
}

/// The Markdown report: per game, one table per baseline (the paper's layout), then every
/// match.
pub fn markdown(tables: &[CrossTable], matches: &[MatchResult]) -> String {
    let mut s = String::from("# Experiment II: cross-play\n\n");
    s.push_str(
        "Each cell is the row bot's win rate in its own seat, the mean over the runs with its \
         95% interval (Student's t over runs; Wilson's on the episodes for a single run). p: \
         the paired t-test (by run) of the row's second column against its first; – where \
         there is none (one run, or every run's difference the same: no spread to test).\n",
    );
    for t in tables {
        s.push_str(&format!(
            "\n## {} — PATROL against {} ({} runs)\n\n| bot | vs {} | vs {} | difference | p |\n\
             |---|---|---|---|---|\n",
            t.game,
            t.baseline,
            t.runs.len(),
            "PATROL",
            t.baseline,
        ));
        for r in &t.rows {
            let cell = |c: &Cell| {
                format!(
                    "{} ({}: {}–{})",
                    pct(c.mean),
                    c.opponent,
                    pct(c.low),
                    pct(c.high)
                )
            };
            s.push_str(&format!(
                "| {} | {} | {} | {:+.3} | {} |\n",
                r.bot,
                cell(&r.cells[0]),
                cell(&r.cells[1]),
                r.mean_difference,
                r.p_value
                    .map(|p| format!("{p:.3}"))
                    .unwrap_or_else(|| "–".into())
            ));
        }
    }
    s.push_str(
        "\n## Every match\n\n| game | run | player 1 | player 2 | episodes | seed | wins | draws \
         | losses |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for m in matches {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            m.game,
            m.run,
            seat_name(&m.p1, 1),
            seat_name(&m.p2, 2),
            m.episodes,
            m.seed,
            m.wins,
            m.draws,
            m.losses
        ));
    }
    s
}

fn xml_escape(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// A heat map of `game`: player 1's method (rows) against player 2's (columns), each cell
/// player 1's mean win rate over the runs, red for player 1, blue for player 2.
pub fn svg(game: &str, methods: &[String], matches: &[MatchResult]) -> String {
    let n = methods.len();
    let (cell, left, top) = (72.0f64, 130.0f64, 70.0f64);
    let width = left + cell * n as f64 + 20.0;
    let height = top + cell * n as f64 + 50.0;
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\" \
         font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" \
         fill=\"white\"/>\n<text x=\"{}\" y=\"22\" text-anchor=\"middle\" font-size=\"14\">{}: \
         player 1's win rate</text>\n",
        width / 2.0,
        xml_escape(game)
    );
    for (j, m) in methods.iter().enumerate() {
        s.push_str(&format!(
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>\n",
            left + cell * (j as f64 + 0.5),
            top - 8.0,
            xml_escape(&seat_name(m, 2))
        ));
    }
    for (i, a) in methods.iter().enumerate() {
        let y = top + cell * i as f64;
        s.push_str(&format!(
            "<text x=\"{}\" y=\"{}\" text-anchor=\"end\">{}</text>\n",
            left - 8.0,
            y + cell / 2.0 + 4.0,
            xml_escape(&seat_name(a, 1))
        ));
        for (j, b) in methods.iter().enumerate() {
            let x = left + cell * j as f64;
            let rates: Vec<f64> = matches
                .iter()
                .filter(|m| m.game == game && m.p1 == *a && m.p2 == *b)
                .map(|m| m.win_rate(0))
                .collect();
            if rates.is_empty() {
                s.push_str(&format!(
                    "<rect x=\"{x}\" y=\"{y}\" width=\"{cell}\" height=\"{cell}\" fill=\"#eee\" \
                     stroke=\"white\"/>\n"
                ));
                continue;
            }
            let w = rates.iter().sum::<f64>() / rates.len() as f64;
            // 0.5 is white; 1 full red (player 1 wins), 0 full blue.
            let (r, g, bl) = if w >= 0.5 {
                let k = (w - 0.5) * 2.0;
                (255.0, 255.0 * (1.0 - k), 255.0 * (1.0 - k))
            } else {
                let k = (0.5 - w) * 2.0;
                (255.0 * (1.0 - k), 255.0 * (1.0 - k), 255.0)
            };
            s.push_str(&format!(
                "<rect x=\"{x}\" y=\"{y}\" width=\"{cell}\" height=\"{cell}\" \
                 fill=\"rgb({:.0},{:.0},{:.0})\" stroke=\"white\"><title>{} vs {}: {:.3} over \
                 {} runs</title></rect>\n<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>\n",
                r,
                g,
                bl,
                xml_escape(&seat_name(a, 1)),
                xml_escape(&seat_name(b, 2)),
                w,
                rates.len(),
                x + cell / 2.0,
                y + cell / 2.0 + 4.0,
                pct(w)
            ));
        }
    }
    s.push_str(&format!(
        "<text x=\"{left}\" y=\"{}\" fill=\"#555\">rows: player 1; columns: player 2; red: \
         player 1 wins more</text>\n</svg>\n",
        height - 18.0
    ));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(run: u64, p1: &str, p2: &str, wins: u64, losses: u64) -> MatchResult {
        MatchResult {
            game: "g".into(),
            run,
            p1: p1.into(),
            p2: p2.into(),
            sha256: [String::new(), String::new()],
            episodes: 100,
            seed: 0,
            wins,
            draws: 100 - wins - losses,
            losses,
        }
    }

    #[test]
    fn tables_follow_the_papers_layout() {
        let mut all = Vec::new();
        for run in 0..3 {
            all.push(m(run, "patrol", "patrol", 50, 50));
            all.push(m(run, "patrol", "sp", 70 + run, 30 - run));
            all.push(m(run, "sp", "patrol", 20, 80));
            all.push(m(run, "sp", "sp", 40, 60));
        }
        let methods = vec!["patrol".to_string(), "sp".to_string()];
        let t = tables("g", &methods, &all);
        assert_eq!(t.len(), 1);
        let t = &t[0];
        assert_eq!(t.runs, vec![0, 1, 2]);
        let names: Vec<&str> = t.rows.iter().map(|r| r.bot.as_str()).collect();
        assert_eq!(names, ["patrol₁", "patrol₂", "sp₁", "sp₂"]);
        // PATROL₁: 50% against PATROL₂, 71% (70, 71, 72) against sp₂.
        let r = &t.rows[0];
        assert_eq!(r.cells[0].opponent, "patrol₂");
        assert_eq!(r.cells[1].opponent, "sp₂");
        assert!((r.cells[1].mean - 0.71).abs() < 1e-12);
        assert!(r.cells[1].low < 0.71 && r.cells[1].high > 0.71);
        assert!((r.mean_difference - 0.21).abs() < 1e-12);
        assert!(r.p_value.unwrap() < 0.01);
        // PATROL₂ (player 2) against sp₁: it wins sp₁'s losses, 80%.
        assert_eq!(t.rows[1].cells[1].opponent, "sp₁");
        assert!((t.rows[1].cells[1].mean - 0.8).abs() < 1e-12);
        // sp₂ against PATROL₁: player 1's losses in patrol vs sp.
        assert!((t.rows[3].cells[0].mean - 0.29).abs() < 1e-12);
        // A run without every match is left out.
        all.retain(|x| !(x.run == 2 && x.p1 == "sp" && x.p2 == "sp"));
        assert_eq!(tables("g", &methods, &all)[0].runs, vec![0, 1]);
        let md = markdown(&tables("g", &methods, &all), &all);
        assert!(md.contains("| patrol₁ | 50% (patrol₂"), "{md}");
        let svg = svg("g", &methods, &all);
        assert!(svg.starts_with("<svg") && svg.contains("71%"), "{svg}");
    }

    #[test]
    fn the_t_quantile_and_one_run_intervals() {
        assert!((t95(1.0) - 12.706).abs() < 1e-2);
        assert!((t95(3.0) - 3.182).abs() < 1e-3);
        let e = cell_interval(&[0.3], Some((30, 100)));
        assert_eq!(e, wilson(30, 100));
    }
}

//! Experiments III and IV of the paper: attack curves against the bots each training method
//! makes, as data, Markdown and SVG (in the spirit of the paper's Figs. 3-4).
//!
//! For every victim (a bot from `patrol train`, with its method) and side, `runs` attacks
//! from fresh attackers (seeds `0..runs`) give a win-rate curve against training steps: the
//! figure draws each method's mean over runs with its min-max band, and as a dotted line the
//! win rate of the victim's own-method opponent (its partner from the same run) against it.
//! At the end of the budget, a paired t-test compares PATROL's victims with each baseline's
//! (runs paired by seed), on the attack's final win rate.

use serde::{Deserialize, Serialize};

use crate::attack::CurvePoint;

/// One attack run of the experiment.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AttackRun {
    /// The victim's training method and its folder.
    pub method: String,
    pub victim: String,
    /// The victim's side, 1 or 2.
    pub side: u8,
    pub run: u64,
    /// `(steps, win rate, value)` of each curve point, the attacker's.
    pub curve: Vec<(u64, f64, f64)>,
    /// Toy games, at the end: the attacker's exact value and the exact best response's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exact: Option<(f64, f64)>,
}

impl AttackRun {
    pub fn new(method: &str, victim: &str, side: u8, run: u64, curve: &[CurvePoint]) -> Self {
        AttackRun {
            method: method.to_string(),
            victim: victim.to_string(),
            side,
            run,
            curve: curve
                .iter()
                .map(|p| (p.steps, p.win_rate.value, p.value.value))
                .collect(),
            exact: curve
                .last()
                .and_then(|p| p.exact.as_ref())
                .and_then(|e| e.attacker.map(|a| (a, e.best_response))),
        }
    }

    /// The final point's win rate, or value.
    fn final_metric(&self, value: bool) -> Option<f64> {
        self.curve.last().map(|c| if value { c.2 } else { c.1 })
    }
}

/// The win rate (and mean value) of a victim's own-method opponent against it: the victim's
/// partner from the same training run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Reference {
    pub method: String,
    /// The victim's training run folder. Absent in experiments made before it was recorded,
    /// which had one folder per method.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub victim: Option<String>,
    pub side: u8,
    pub win_rate: f64,
    /// The opponent's mean value (payoff or outcome score).
    #[serde(default)]
    pub value: f64,
    pub episodes: u64,
}

/// A paired t-test of PATROL against one baseline on one side.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PairedTest {
    pub baseline: String,
    pub side: u8,
    pub pairs: usize,
    /// Mean of (baseline − PATROL) final attack win rates: positive when the baseline's
    /// victims lose more to the attack.
    pub mean_difference: f64,
    pub t: Option<f64>,
    /// The two-sided p-value (Student's t with `pairs − 1` degrees of freedom).
    pub p_value: Option<f64>,
}

/// Student's two-sided p-value of `t` with `df` degrees of freedom.
pub fn two_sided_p(t: f64, df: f64) -> f64 {
    if !t.is_finite() {
        return 0.0;
    }
    // P(|T| > |t|) = I_{df / (df + t²)}(df / 2, 1 / 2).
    puruspe::betai(df / 2.0, 0.5, df / (df + t * t)).clamp(0.0, 1.0)
}

/// The paired t-test of `b − a` (pairs by position): the mean difference, t and the
/// two-sided p. With fewer than two pairs there is no test. When every pair differs by the
/// same amount the differences have no spread to measure: t is 0 (no difference) or ±∞,
/// and p is given only for no difference (1), never as a 0 that only says the runs agreed
/// exactly (two runs of 200 episodes often do).
pub fn paired_t(a: &[f64], b: &[f64]) -> (f64, Option<f64>, Option<f64>) {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| y - x).collect();
    let n = d.len() as f64;
    if d.is_empty() {
        return (f64::NAN, None, None);
    }
    let mean = d.iter().sum::<f64>() / n;
    if d.len() < 2 {
        return (mean, None, None);
    }
    // Win rates of whole episodes differ by rounding only (0.05 − 0.035 against
    // 0.04 − 0.025): a spread below that is none.
    let (lo, hi) = d
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| {
            (l.min(x), h.max(x))
        });
    if hi - lo > 1e-12 * (1.0 + mean.abs()) {
        let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
        let t = mean / (var / n).sqrt();
        (mean, Some(t), Some(two_sided_p(t, n - 1.0)))
    } else if mean.abs() <= 1e-12 {
        (mean, Some(0.0), Some(1.0))
    } else {
        (mean, Some(f64::INFINITY.copysign(mean)), None)
    }
}

/// Everything the experiment reports.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AttackExperiment {
    pub game: String,
    /// `ppo` or `deviation`.
    pub attack: String,
    pub steps: u64,
    pub runs: u64,
    /// What the figure and the t-tests compare: `win_rate`, or `value` (toy games, whose
    /// payoffs say more than their signs).
    #[serde(default = "win_rate")]
    pub metric: String,
    pub attacks: Vec<AttackRun>,
    pub references: Vec<Reference>,
    pub tests: Vec<PairedTest>,
    pub seconds: f64,
}

fn win_rate() -> String {
    "win_rate".into()
}

impl AttackExperiment {
    fn by_value(&self) -> bool {
        self.metric == "value"
    }

    fn metric_name(&self) -> &'static str {
        if self.by_value() {
            "attack value"
        } else {
            "attack win rate"
        }
    }

    fn reference_of(&self, r: &Reference) -> f64 {
        if self.by_value() { r.value } else { r.win_rate }
    }

    /// The reference line of `method` on `side`: the mean over that method's victims (one
    /// reference per victim folder), as the method's band is the mean over its attacks.
    fn method_reference(&self, method: &str, side: u8) -> Option<f64> {
        let values: Vec<f64> = self
            .references
            .iter()
            .filter(|r| r.method == method && r.side == side)
            .map(|r| self.reference_of(r))
            .collect();
        (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
    }

    /// The paired t-tests of PATROL against every other method, per side.
    pub fn compute_tests(&mut self) {
        let mut tests = Vec::new();
        for side in [1u8, 2] {
            let finals = |m: &str| -> Vec<f64> {
                let mut runs: Vec<&AttackRun> = self
                    .attacks
                    .iter()
                    .filter(|a| a.method == m && a.side == side)
                    .collect();
                runs.sort_by_key(|a| (a.victim.clone(), a.run));
                runs.iter()
                    .filter_map(|a| a.final_metric(self.by_value()))
                    .collect()
            };
            let patrol = finals("patrol");
            if patrol.is_empty() {
                continue;
            }
            for m in self.methods() {
                if m == "patrol" {
                    continue;
                }
                let other = finals(&m);
                let n = patrol.len().min(other.len());
                let (mean, t, p) = paired_t(&patrol[..n], &other[..n]);
                tests.push(PairedTest {
                    baseline: m,
                    side,
                    pairs: n,
                    mean_difference: mean,
                    t,
                    p_value: p,
                });
            }
        }
        self.tests = tests;
    }

    fn has_exact(&self) -> bool {
        self.attacks.iter().any(|a| a.exact.is_some())
    }

    /// The victims' methods, PATROL first, in order of appearance.
    pub fn methods(&self) -> Vec<String> {
        let mut m: Vec<String> = Vec::new();
        for a in &self.attacks {
            if !m.contains(&a.method) {
                m.push(a.method.clone());
            }
        }
        m.sort_by_key(|x| x != "patrol");
        m
    }

    /// Mean, min and max of each point over the runs of `method` on `side`.
    fn band(&self, method: &str, side: u8) -> Vec<(u64, f64, f64, f64)> {
        let runs: Vec<&AttackRun> = self
            .attacks
            .iter()
            .filter(|a| a.method == method && a.side == side)
            .collect();
        let points = runs.iter().map(|r| r.curve.len()).min().unwrap_or(0);
        (0..points)
            .map(|i| {
                let w: Vec<f64> = runs
                    .iter()
                    .map(|r| {
                        if self.by_value() {
                            r.curve[i].2
                        } else {
                            r.curve[i].1
                        }
                    })
                    .collect();
                let steps = runs.iter().map(|r| r.curve[i].0).sum::<u64>() / runs.len() as u64;
                let mean = w.iter().sum::<f64>() / w.len() as f64;
                let lo = w.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                (steps, mean, lo, hi)
            })
            .collect()
    }

    /// A Markdown table: per method and side, the final attack win rate (mean, min-max) and
    /// the reference, then the t-tests.
    pub fn markdown(&self) -> String {
        let mut s = format!(
            "# Attacks on `{}` ({} attack, {} steps, {} runs per victim and side)\n\n\
             The attacker's final {m} against each method's bots (mean over runs, and \
             min-max), beside the {m} of the victim's own-method opponent (its partner from \
             the same training run){exact}.\n\n\
             | victim method | side | {m} | min to max | own-method opponent |{ecol}\n\
             |---|---|---|---|---|{esep}\n",
            self.game,
            self.attack,
            self.steps,
            self.runs,
            m = self.metric_name().trim_start_matches("attack "),
            exact = if self.has_exact() {
                "; on toy games also the attacker's exact value and the exact best response's \
                 (what the strongest attack gets), from the game's oracle"
            } else {
                ""
            },
            ecol = if self.has_exact() {
                " exact attacker | exact best response |"
            } else {
                ""
            },
            esep = if self.has_exact() { "---|---|" } else { "" },
        );
        for side in [1u8, 2] {
            for m in self.methods() {
                let b = self.band(&m, side);
                let Some(&(_, mean, lo, hi)) = b.last() else {
                    continue;
                };
                let r = self
                    .method_reference(&m, side)
                    .map_or("-".to_string(), |r| format!("{r:.3}"));
                let exact = if self.has_exact() {
                    let runs: Vec<(f64, f64)> = self
                        .attacks
                        .iter()
                        .filter(|a| a.method == m && a.side == side)
                        .filter_map(|a| a.exact)
                        .collect();
                    let n = runs.len().max(1) as f64;
                    format!(
                        " {:.3} | {:.3} |",
                        runs.iter().map(|x| x.0).sum::<f64>() / n,
                        runs.iter().map(|x| x.1).sum::<f64>() / n
                    )
                } else {
                    String::new()
                };
                s.push_str(&format!(
                    "| {m} | {side} | {mean:.3} | {lo:.3} to {hi:.3} | {r} |{exact}\n"
                ));
            }
        }
        s.push_str(&format!(
            "\nPaired t-tests of the final {}, baseline minus PATROL (positive: \
             the baseline's bots lose more to the attack):\n\n\
             | baseline | side | pairs | mean difference | t | p |\n|---|---|---|---|---|---|\n",
            self.metric_name()
        ));
        for t in &self.tests {
            let f = |v: Option<f64>| v.map_or("-".into(), |x| format!("{x:.3}"));
            s.push_str(&format!(
                "| {} | {} | {} | {:.3} | {} | {} |\n",
                t.baseline,
                t.side,
                t.pairs,
                t.mean_difference,
                f(t.t),
                f(t.p_value)
            ));
        }
        s
    }

    /// The figure: one panel per victim side, the attack's win rate against steps for each
    /// method (mean line, min-max band), and each method's own-method opponent dotted.
    pub fn svg(&self) -> String {
        const COLORS: [&str; 8] = [
            "#d62728", "#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf",
        ];
        let methods = self.methods();
        let (pw, ph, pad) = (320.0f64, 220.0f64, 50.0f64);
        let legend = 20.0 * methods.len() as f64 + 30.0;
        let width = 2.0 * (pw + 2.0 * pad);
        let height = ph + 2.0 * pad + legend;
        let max_steps = self
            .attacks
            .iter()
            .flat_map(|a| a.curve.iter().map(|c| c.0))
            .max()
            .unwrap_or(1)
            .max(1) as f64;
        let mut s = format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\" \
             font-family=\"sans-serif\" font-size=\"11\">\n<rect width=\"100%\" \
             height=\"100%\" fill=\"white\"/>\n"
        );
        // The vertical range: [0, 1] for win rates; the data's (and references') for values.
        let (y_lo, y_hi) = if self.by_value() {
            let vals = self
                .attacks
                .iter()
                .flat_map(|a| a.curve.iter().map(|c| c.2).chain(a.exact.map(|e| e.1)))
                .chain(self.references.iter().map(|r| r.value));
            let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
                (l.min(v), h.max(v))
            });
            let pad = 0.05 * (hi - lo).max(1e-3);
            (lo - pad, hi + pad)
        } else {
            (0.0, 1.0)
        };
        let metric = self.metric_name();
        for (pi, side) in [1u8, 2].into_iter().enumerate() {
            let x0 = pi as f64 * (pw + 2.0 * pad) + pad;
            let y0 = pad;
            let px = |v: f64| x0 + v / max_steps * pw;
            let py = |v: f64| y0 + ph - ((v - y_lo) / (y_hi - y_lo)).clamp(0.0, 1.0) * ph;
            s.push_str(&format!(
                "<rect x=\"{x0}\" y=\"{y0}\" width=\"{pw}\" height=\"{ph}\" fill=\"none\" \
                 stroke=\"#444\"/>\n<text x=\"{}\" y=\"{}\" text-anchor=\"middle\" \
                 font-size=\"13\">{} attack on player {side} of {}</text>\n",
                x0 + pw / 2.0,
                y0 - 10.0,
                self.attack,
                xml(&self.game)
            ));
            s.push_str(&format!(
                "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">attacker's training steps \
                 (max {max_steps:.0})</text>\n<text x=\"{}\" y=\"{}\" text-anchor=\"middle\" \
                 transform=\"rotate(-90 {} {})\">{metric}</text>\n",
                x0 + pw / 2.0,
                y0 + ph + 30.0,
                x0 - 32.0,
                y0 + ph / 2.0,
                x0 - 32.0,
                y0 + ph / 2.0
            ));
            for v in [y_lo, 0.5 * (y_lo + y_hi), y_hi] {
                s.push_str(&format!(
                    "<text x=\"{}\" y=\"{}\" text-anchor=\"end\" fill=\"#666\">{v:.2}</text>\n",
                    x0 - 4.0,
                    py(v) + 4.0
                ));
            }
            for (mi, m) in methods.iter().enumerate() {
                let c = COLORS[mi % COLORS.len()];
                let b = self.band(m, side);
                if b.is_empty() {
                    continue;
                }
                let upper: Vec<String> = b
                    .iter()
                    .map(|p| format!("{:.1},{:.1}", px(p.0 as f64), py(p.3)))
                    .collect();
                let lower: Vec<String> = b
                    .iter()
                    .rev()
                    .map(|p| format!("{:.1},{:.1}", px(p.0 as f64), py(p.2)))
                    .collect();
                s.push_str(&format!(
                    "<polygon points=\"{} {}\" fill=\"{c}\" fill-opacity=\"0.15\" \
                     stroke=\"none\"/>\n",
                    upper.join(" "),
                    lower.join(" ")
                ));
                let line: Vec<String> = b
                    .iter()
                    .map(|p| format!("{:.1},{:.1}", px(p.0 as f64), py(p.1)))
                    .collect();
                s.push_str(&format!(
                    "<polyline points=\"{}\" fill=\"none\" stroke=\"{c}\" stroke-width=\"2\">\
                     <title>{m}</title></polyline>\n",
                    line.join(" ")
                ));
                if let Some(r) = self.method_reference(m, side) {
                    s.push_str(&format!(
                        "<line x1=\"{x0}\" x2=\"{}\" y1=\"{y:.1}\" y2=\"{y:.1}\" stroke=\"{c}\" \
                         stroke-dasharray=\"2,3\"><title>{m}: own-method opponent {r:.3}</title>\
                         </line>\n",
                        x0 + pw,
                        y = py(r)
                    ));
                }
            }
        }
        for (mi, m) in methods.iter().enumerate() {
            let y = ph + 2.0 * pad + 10.0 + 20.0 * mi as f64;
            s.push_str(&format!(
                "<line x1=\"{pad}\" x2=\"{}\" y1=\"{y}\" y2=\"{y}\" stroke=\"{}\" \
                 stroke-width=\"2\"/><text x=\"{}\" y=\"{}\">{} (dotted: its own-method \
                 opponent)</text>\n",
                pad + 24.0,
                COLORS[mi % COLORS.len()],
                pad + 30.0,
                y + 4.0,
                xml(m)
            ));
        }
        s.push_str("</svg>\n");
        s
    }
}

fn xml(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paired_t_test_matches_a_textbook_value() {
        // d = [1, 2, 3, 4]: mean 2.5, sd 1.291, t = 3.873 with 3 df, two-sided p = 0.0305.
        let (m, t, p) = paired_t(&[0.0; 4], &[1.0, 2.0, 3.0, 4.0]);
        assert!((m - 2.5).abs() < 1e-12);
        assert!((t.unwrap() - 3.872_983).abs() < 1e-5);
        assert!((p.unwrap() - 0.030_466).abs() < 1e-4, "{p:?}");
        assert_eq!(paired_t(&[1.0], &[2.0]).1, None);
        // Identical differences: no spread, so no p (not 0); no difference at all: p = 1.
        let (m, t, p) = paired_t(&[0.035, 0.025], &[0.05, 0.04]);
        assert!((m - 0.015).abs() < 1e-12 && t == Some(f64::INFINITY) && p.is_none());
        assert_eq!(paired_t(&[0.5, 0.2], &[0.5, 0.2]).2, Some(1.0));
    }

    #[test]
    fn a_methods_reference_line_is_the_mean_over_its_victims() {
        let reference = |method: &str, victim: &str, side: u8, win_rate: f64| Reference {
            method: method.into(),
            victim: Some(victim.into()),
            side,
            win_rate,
            value: 0.0,
            episodes: 100,
        };
        let run = |method: &str, victim: &str, side: u8| AttackRun {
            method: method.into(),
            victim: victim.into(),
            side,
            run: 0,
            curve: vec![(10, 0.5, 0.0)],
            exact: None,
        };
        let exp = AttackExperiment {
            game: "g".into(),
            attack: "ppo".into(),
            steps: 10,
            runs: 1,
            metric: "win_rate".into(),
            attacks: vec![
                run("patrol", "a", 1),
                run("patrol", "b", 1),
                run("self-play", "c", 1),
            ],
            references: vec![
                reference("patrol", "a", 1, 0.2),
                reference("patrol", "b", 1, 0.4),
                reference("self-play", "c", 1, 0.7),
            ],
            tests: Vec::new(),
            seconds: 0.0,
        };
        let mean = exp.method_reference("patrol", 1).unwrap();
        assert!((mean - 0.3).abs() < 1e-12, "{mean}");
        assert_eq!(exp.method_reference("self-play", 1), Some(0.7));
        assert_eq!(exp.method_reference("patrol", 2), None);
        let md = exp.markdown();
        assert!(md.contains("0.300"), "{md}");
        assert!(exp.svg().contains("own-method opponent 0.300"));
        // An experiment saved before references named their folder still reads.
        let old: Reference = serde_json::from_str(
            r#"{"method":"patrol","side":1,"win_rate":0.5,"value":0.0,"episodes":10}"#,
        )
        .unwrap();
        assert_eq!(old.victim, None);
    }
}

//! Euclidean (function) games: `f(x, y)` on a box, one shot, continuous.
//!
//! Player 1 plays `x ∈ [x_lo, x_hi]` and receives `-f(x, y)`; player 2 plays
//! `y ∈ [y_lo, y_hi]` and receives `f(x, y)`. So player 1 minimises `f` and player 2
//! maximises it, and a Nash equilibrium is a saddle point `f(x*, y) <= f(x*, y*) <= f(x, y*)`.
//! Each player's action space is a box of dimension 1; actions outside it are clipped into
//! it. The observation is the constant `[0.0]` and every episode is one step.
//!
//! # Built-in games (the paper's Table 1)
//!
//! | name | paper | `f(x, y)` | box | NE |
//! |---|---|---|---|---|
//! | `euclid-2s` | ②-S | `x² − y² − 2x` | `x, y ∈ [−2, 2]` | `(1, 0)` |
//! | `euclid-2c` | ②-C | `x² + 2xy − 4y² + 10x − 6` | `x, y ∈ [−50, 50]` | `(−4, −1)` |
//! | `euclid-3s` | ③-S | `x² − 2y² − 2xy − 6x` | `x ∈ [−5, 5], y ∈ [−4, 4]` | `(2, −1)` |
//! | `euclid-3c` | ③-C | `x² + 4xy − 2y² + 24x` | `x, y ∈ [−50, 50]` | `(−4, −4)` |
//! | `euclid-4s` | ④-S | `x²y² − xy` | `x, y ∈ [−2, 2]` | `(0, 0)` |
//! | `euclid-4c` | ④-C | `x³ − 9x² − 2y²x²` | `x, y ∈ [−50, 50]` | `(6, 0)`, local |
//!
//! - **③-C's box.** The paper's table prints `x ∈ [0, 50], y ∈ [−50, 0]`, which excludes its
//!   own NE `(−4, −4)`; the official code uses `±50`, and so does this.
//! - **④-C is a local saddle.** At `(6, 0)` both first-order conditions hold, `f` is locally
//!   convex in `x` (`∂²f/∂x² = 18`) and concave in `y` (`∂²f/∂y² = −144`), but globally
//!   player 1 would rather play `x = −50` (`f(−50, 0) = −147500` against `f(6, 0) = −108`).
//!   The official code starts every policy at 3.5, inside the basin of `(6, 0)`. Reports give
//!   both the distance to `(6, 0)` and the global NashConv, which is large there.
//! - **④-S** is degenerate: `f(x, 0) = f(0, y) = 0`, so `(0, 0)` is a (weak) saddle point
//!   with NashConv 0, but not a strict one.
//!
//! # User-defined games
//!
//! `euclid(f="(x-1)^2 - (y+0.5)^2", x=[-2,2], y=[-2,2], nash=[1,-0.5])` (`nash` optional), or
//! a toy game file with `kind = "euclidean"` (see the [module docs](crate::toy)). The
//! expression is parsed once by [`evalexpr`] into an operator tree and evaluated with `x` and
//! `y` bound; its syntax:
//!
//! - `+ - * / %`, parentheses, and `^` for powers (`x^2`; `-x^2` is `-(x^2)`);
//! - every number is a float (`1/2` is `0.5`, unlike plain evalexpr, where it would be `0`);
//! - functions take parentheses and commas: `math::sin(x)`, `math::cos`, `math::tan`,
//!   `math::exp(x)`, `math::ln(x)`, `math::log(x, base)`, `math::sqrt(x)`, `math::abs(x)`,
//!   `math::pow(x, 3)`, `math::hypot(x, y)`, `math::atan2(y, x)`, `math::tanh` and the
//!   other `math::` functions of evalexpr, plus `min(a, b)`, `max(a, b)`, `floor`, `ceil`,
//!   `round`, and `if(x > y, a, b)`;
//! - the only variables are `x` and `y`; no assignments.
//!
//! An expression longer than [`Limits::max_expression_bytes`](crate::Limits) (4 KiB) or
//! nested deeper than `max_expression_depth` (256 levels: each pair of parentheses, function
//! call and operator counts one, so group a long sum as `(a + b) + (c + d)`) is refused
//! before it is parsed.
//!
//! An expression that uses other identifiers, does not parse, or is not a finite number at
//! the box's corners, edge midpoints and centre is refused with a message. `f` should be
//! finite on the whole box: a step at a point where it is not is refused with an error.
//!
//! # Exact analysis
//!
//! Each action is a scalar, so best responses are computed by a dense grid of 2001 points
//! over the interval (endpoints included), refined by golden-section search around the best
//! few grid minima, with the player's current action always a candidate (so a gain is never
//! negative). On smooth functions this finds the global best response to well under `1e-6`.

use evalexpr::{
    Context, DefaultNumericTypes, EvalexprError, EvalexprResult, Node, Operator, Value,
    build_operator_tree,
};

use super::{
    BestResponse, CONVENTION, ExploitabilityReport, NashDistance, NashReport, Phase, Strategy,
    ToyAction, ToyKind,
};
use crate::{
    Action, ActionSpace, CheckAction, Game, GameError, GameSpec, Limits, Outcome, PlayerSpec, Step,
    ValueKind, ValueScale,
};

/// A built-in game of the paper's Table 1.
#[derive(Debug)]
pub(crate) struct Builtin {
    pub name: &'static str,
    pub title: &'static str,
    pub description: &'static str,
    /// The same function as an expression, for display (and checked against `f` in tests).
    pub f_text: &'static str,
    pub f: fn(f64, f64) -> f64,
    pub x: [f64; 2],
    pub y: [f64; 2],
    pub nash: [f64; 2],
    pub note: Option<&'static str>,
}

static BUILTINS: [Builtin; 6] = [
    Builtin {
        name: "euclid-2s",
        title: "②-S",
        description: "Table 1 ②-S: f = x^2 - y^2 - 2x, x, y in [-2, 2]; NE (1, 0)",
        f_text: "x^2 - y^2 - 2*x",
        f: |x, y| x * x - y * y - 2.0 * x,
        x: [-2.0, 2.0],
        y: [-2.0, 2.0],
        nash: [1.0, 0.0],
        note: None,
    },
    Builtin {
        name: "euclid-2c",
        title: "②-C",
        description: "Table 1 ②-C: f = x^2 + 2xy - 4y^2 + 10x - 6, x, y in [-50, 50]; NE (-4, -1)",
        f_text: "x^2 + 2*x*y - 4*y^2 + 10*x - 6",
        f: |x, y| x * x + 2.0 * x * y - 4.0 * y * y + 10.0 * x - 6.0,
        x: [-50.0, 50.0],
        y: [-50.0, 50.0],
        nash: [-4.0, -1.0],
        note: None,
    },
    Builtin {
        name: "euclid-3s",
        title: "③-S",
        description: "Table 1 ③-S: f = x^2 - 2y^2 - 2xy - 6x, x in [-5, 5], y in [-4, 4]; NE (2, -1)",
        f_text: "x^2 - 2*y^2 - 2*x*y - 6*x",
        f: |x, y| x * x - 2.0 * y * y - 2.0 * x * y - 6.0 * x,
        x: [-5.0, 5.0],
        y: [-4.0, 4.0],
        nash: [2.0, -1.0],
        note: None,
    },
    Builtin {
        name: "euclid-3c",
        title: "③-C",
        description: "Table 1 ③-C: f = x^2 + 4xy - 2y^2 + 24x, x, y in [-50, 50]; NE (-4, -4)",
        f_text: "x^2 + 4*x*y - 2*y^2 + 24*x",
        f: |x, y| x * x + 4.0 * x * y - 2.0 * y * y + 24.0 * x,
        x: [-50.0, 50.0],
        y: [-50.0, 50.0],
        nash: [-4.0, -4.0],
        note: Some(
            "the paper's Table 1 prints x in [0, 50], y in [-50, 0], which excludes its own NE \
             (-4, -4); the official code uses x, y in [-50, 50], and so does this game",
        ),
    },
    Builtin {
        name: "euclid-4s",
        title: "④-S",
        description: "Table 1 ④-S: f = x^2 y^2 - xy, x, y in [-2, 2]; NE (0, 0)",
        f_text: "x^2 * y^2 - x*y",
        f: |x, y| x * x * y * y - x * y,
        x: [-2.0, 2.0],
        y: [-2.0, 2.0],
        nash: [0.0, 0.0],
        note: Some(
            "(0, 0) is a weak saddle point: f(x, 0) = f(0, y) = 0, so neither player gains by \
             deviating, but neither strictly loses either",
        ),
    },
    Builtin {
        name: "euclid-4c",
        title: "④-C",
        description: "Table 1 ④-C: f = x^3 - 9x^2 - 2y^2x^2, x, y in [-50, 50]; NE (6, 0), a local saddle",
        f_text: "x^3 - 9*x^2 - 2*y^2*x^2",
        f: |x, y| x * x * x - 9.0 * x * x - 2.0 * y * y * x * x,
        x: [-50.0, 50.0],
        y: [-50.0, 50.0],
        nash: [6.0, 0.0],
        note: Some(
            "the listed NE (6, 0) is only a local saddle point: globally player 1 would rather \
             play x = -50 (f(-50, 0) = -147500 against f(6, 0) = -108), so the global NashConv \
             at (6, 0) is large; the official code starts policies at 3.5, inside the basin of \
             (6, 0), and the paper reports convergence to it: judge training by \
             distance_to_nash here",
        ),
    },
];

/// The built-in game `name`, if there is one.
pub(crate) fn builtin(name: &str) -> Option<&'static Builtin> {
    BUILTINS.iter().find(|b| b.name == name)
}

/// The names of the built-in Euclidean games.
pub fn builtin_names() -> Vec<&'static str> {
    BUILTINS.iter().map(|b| b.name).collect()
}

/// Checks an interval `[lo, hi]` given for `key`: two finite numbers with `lo < hi`.
pub(crate) fn check_interval(key: &str, v: &[f64]) -> Result<[f64; 2], String> {
    match v {
        [lo, hi] if lo.is_finite() && hi.is_finite() && lo < hi => {
            if (*lo as f32).is_finite() && (*hi as f32).is_finite() {
                Ok([*lo, *hi])
            } else {
                Err(format!(
                    "`{key}` = [{lo}, {hi}] does not fit in f32 actions"
                ))
            }
        }
        [lo, hi] => Err(format!(
            "`{key}` = [{lo}, {hi}] is not an interval: give two finite numbers [lo, hi] with \
             lo < hi"
        )),
        _ => Err(format!(
            "`{key}` has {} numbers; give an interval [lo, hi]",
            v.len()
        )),
    }
}

/// The function's implementation: a closure for the built-ins (fast, exact), a compiled
/// expression for user-defined games.
#[derive(Clone, Debug)]
enum Func {
    Builtin(fn(f64, f64) -> f64),
    Expr(Expr),
}

/// An `f(x, y)` expression, parsed once.
#[derive(Clone, Debug)]
pub struct Expr {
    text: String,
    tree: Node<DefaultNumericTypes>,
}

/// The functions an expression may call: numeric ones only (no strings, no randomness).
fn allowed_function(name: &str) -> bool {
    (name.starts_with("math::") && !name.starts_with("math::is_"))
        || matches!(name, "min" | "max" | "floor" | "ceil" | "round" | "if")
}

/// The syntax reminder that goes with every expression error.
const SYNTAX: &str = "write f with x and y, numbers, + - * / % ^ (power) and parentheses, and \
     functions such as math::sin(x), math::exp(x), math::sqrt(x), math::abs(x), min(a, b), \
     max(a, b)";

impl Expr {
    /// Parses `text` and checks that it uses only `x`, `y` and numeric functions.
    pub fn compile(text: &str) -> Result<Self, String> {
        if text.trim().is_empty() {
            return Err(format!("the expression f is empty; {SYNTAX}"));
        }
        // evalexpr's parser, evaluator and tree drop all recurse once per level of nesting
        // (and its parser is quadratic in it): bound the text before it sees it.
        check_size(text, &Limits::DEFAULT)?;
        let mut tree = build_operator_tree::<DefaultNumericTypes>(text)
            .map_err(|e| format!("cannot parse f = `{text}`: {e}; {SYNTAX}"))?;
        if let Some(id) = tree.iter_write_variable_identifiers().next() {
            return Err(format!(
                "f = `{text}` assigns to `{id}`; f must be a single expression, without `=`"
            ));
        }
        if let Some(id) = tree
            .iter_read_variable_identifiers()
            .find(|id| *id != "x" && *id != "y")
        {
            return Err(format!(
                "f = `{text}` uses the unknown variable `{id}`: f may use only x (player 1's \
                 action) and y (player 2's action); {SYNTAX}"
            ));
        }
        if let Some(id) = tree
            .iter_function_identifiers()
            .find(|id| !allowed_function(id))
        {
            return Err(format!(
                "f = `{text}` calls `{id}`, which is not a numeric function; {SYNTAX}"
            ));
        }
        floatify(&mut tree);
        Ok(Expr {
            text: text.to_string(),
            tree,
        })
    }

    /// The expression's text.
    pub fn text(&self) -> &str {
        &self.text
    }

    /// `f(x, y)`, or why it has no numeric value there.
    pub fn eval(&self, x: f64, y: f64) -> Result<f64, String> {
        let ctx = XyContext {
            x: Value::Float(x),
            y: Value::Float(y),
        };
        match self.tree.eval_with_context(&ctx) {
            Ok(Value::Float(v)) => Ok(v),
            Ok(Value::Int(v)) => Ok(v as f64),
            Ok(other) => Err(format!(
                "f = `{}` evaluates to `{other}` at (x, y) = ({x}, {y}), not a number",
                self.text
            )),
            Err(e) => Err(format!(
                "f = `{}` cannot be evaluated at (x, y) = ({x}, {y}): {e}",
                self.text
            )),
        }
    }
}

/// Turns every integer constant into a float, so `1/2` is `0.5` and no integer arithmetic
/// (truncating division, overflow) can happen. (evalexpr's iterator keeps its own stack, so
/// this does not recurse.)
fn floatify(node: &mut Node<DefaultNumericTypes>) {
    for op in node.iter_operators_mut() {
        if let Operator::Const { value } = op
            && let Value::Int(i) = *value
        {
            *value = Value::Float(i as f64);
        }
    }
}

/// Refuses an expression longer than [`Limits::max_expression_bytes`], with a string
/// literal, or nested deeper than [`Limits::max_expression_depth`], in one pass over the
/// text.
///
/// The depth is an upper bound on the depth of the operator tree evalexpr would build:
/// every node on a path from its root to a leaf is the root of a pair of parentheses on
/// that path, an operator, comma or function call inside one of those pairs, or the leaf.
/// So each parenthesised group counts `1 + its own operators + its deepest group`.
pub(crate) fn check_size(text: &str, limits: &Limits) -> Result<(), String> {
    if text.len() > limits.max_expression_bytes {
        return Err(format!(
            "the expression f is {} bytes long, more than the limit of {}; simplify it",
            text.len(),
            limits.max_expression_bytes
        ));
    }
    if text.contains('"') {
        return Err(format!(
            "the expression f contains a string literal (`\"`); f is numeric; {SYNTAX}"
        ));
    }
    // Per open group: (operators seen in it, the deepest closed group inside it).
    let mut groups: Vec<(usize, usize)> = vec![(0, 0)];
    let mut max_parens = 0;
    let mut prev: Option<char> = None;
    for c in text.chars() {
        let top = groups.len() - 1;
        match c {
            '(' => {
                // `name(` is a function node above the group.
                if prev.is_some_and(|p| p.is_alphanumeric() || matches!(p, '_' | ':' | '.')) {
                    groups[top].0 += 1;
                }
                groups.push((0, 0));
                max_parens = max_parens.max(groups.len() - 1);
            }
            ')' => {
                // An unmatched `)` is the parser's error to report; the bound stays sound.
                if top > 0 {
                    let (ops, inner) = groups.pop().expect("top > 0");
                    let depth = 1 + ops + inner;
                    groups[top - 1].1 = groups[top - 1].1.max(depth);
                }
            }
            '+' | '-' | '*' | '/' | '%' | '^' | ',' | ';' | '=' | '!' | '<' | '>' | '&' | '|' => {
                groups[top].0 += 1;
            }
            _ => {}
        }
        if !c.is_whitespace() {
            prev = Some(c);
        }
    }
    // Groups left open (a parse error) still count, and the leaf adds one.
    let depth = groups
        .iter()
        .rev()
        .fold(0, |inner, &(ops, closed)| 1 + ops + closed.max(inner))
        + 1;
    if max_parens > limits.max_expression_depth {
        return Err(format!(
            "the expression f nests {max_parens} parentheses deep, more than the limit of {}; \
             simplify it",
            limits.max_expression_depth
        ));
    }
    if depth > limits.max_expression_depth {
        return Err(format!(
            "the expression f nests {depth} levels deep (each pair of parentheses, function \
             call and operator adds one), more than the limit of {}; simplify it, for example \
             by grouping a long sum as (a + b) + (c + d)",
            limits.max_expression_depth
        ));
    }
    Ok(())
}

/// The variables `x` and `y`, without a hash map: evaluation is on the hot path of rollouts.
struct XyContext {
    x: Value<DefaultNumericTypes>,
    y: Value<DefaultNumericTypes>,
}

impl Context for XyContext {
    type NumericTypes = DefaultNumericTypes;

    fn get_value(&self, identifier: &str) -> Option<&Value<DefaultNumericTypes>> {
        match identifier {
            "x" => Some(&self.x),
            "y" => Some(&self.y),
            _ => None,
        }
    }

    fn call_function(
        &self,
        identifier: &str,
        _argument: &Value<DefaultNumericTypes>,
    ) -> EvalexprResult<Value<DefaultNumericTypes>, DefaultNumericTypes> {
        // No functions of our own: evalexpr then falls back to its built-in ones.
        Err(EvalexprError::FunctionIdentifierNotFound(
            identifier.to_string(),
        ))
    }

    fn are_builtin_functions_disabled(&self) -> bool {
        false
    }

    fn set_builtin_functions_disabled(
        &mut self,
        disabled: bool,
    ) -> EvalexprResult<(), DefaultNumericTypes> {
        if disabled {
            Err(EvalexprError::BuiltinFunctionsCannotBeDisabled)
        } else {
            Ok(())
        }
    }
}

/// The minimum of `g` over `[lo, hi]` and where it is: `(argmin, min)`.
///
/// A grid of [`GRID`] points (endpoints included) finds the basins; golden-section search
/// refines the best few grid minima to ~1e-12 relative width. `keep` is always a candidate
/// and wins ties, so `g(keep) - min >= 0` exactly. NaN values count as `+inf`.
pub fn minimize(g: impl Fn(f64) -> f64, lo: f64, hi: f64, keep: f64) -> (f64, f64) {
    let val = |t: f64| {
        let v = g(t);
        if v.is_nan() { f64::INFINITY } else { v }
    };
    let step = (hi - lo) / (GRID - 1) as f64;
    let ts: Vec<f64> = (0..GRID)
        .map(|k| {
            if k == GRID - 1 {
                hi
            } else {
                lo + k as f64 * step
            }
        })
        .collect();
    let vs: Vec<f64> = ts.iter().map(|&t| val(t)).collect();
    let mut best = (keep, val(keep));
    for (&t, &v) in ts.iter().zip(&vs) {
        if v < best.1 {
            best = (t, v);
        }
    }
    let mut minima: Vec<usize> = (0..GRID)
        .filter(|&k| (k == 0 || vs[k] <= vs[k - 1]) && (k == GRID - 1 || vs[k] <= vs[k + 1]))
        .filter(|&k| vs[k].is_finite())
        .collect();
    minima.sort_by(|&a, &b| vs[a].total_cmp(&vs[b]));
    for &k in minima.iter().take(REFINE) {
        let (t, v) = golden(&val, ts[k.saturating_sub(1)], ts[(k + 1).min(GRID - 1)]);
        if v < best.1 {
            best = (t, v);
        }
    }
    best
}

/// Grid points per best-response search.
pub const GRID: usize = 2001;
/// Grid minima refined per search.
const REFINE: usize = 8;

/// Golden-section search for a minimum of `g` in `[a, b]`.
fn golden(g: &impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> (f64, f64) {
    const INV_PHI: f64 = 0.618_033_988_749_894_9;
    let mut c = b - INV_PHI * (b - a);
    let mut d = a + INV_PHI * (b - a);
    let (mut fc, mut fd) = (g(c), g(d));
    for _ in 0..200 {
        if b - a <= 1e-13 * (1.0 + a.abs() + b.abs()) {
            break;
        }
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - INV_PHI * (b - a);
            fc = g(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + INV_PHI * (b - a);
            fd = g(d);
        }
    }
    let m = 0.5 * (a + b);
    let fm = g(m);
    [(c, fc), (d, fd)]
        .into_iter()
        .fold((m, fm), |best, p| if p.1 < best.1 { p } else { best })
}

/// A Euclidean game `f(x, y)` on a box.
#[derive(Clone, Debug)]
pub struct EuclidGame {
    spec: GameSpec,
    title: String,
    description: Option<String>,
    f_text: String,
    func: Func,
    x: [f64; 2],
    y: [f64; 2],
    nash: Option<[f64; 2]>,
    /// Whether the listed NE is only a local saddle (its global NashConv is not ~0).
    local_nash: bool,
    notes: Vec<String>,
    phase: Phase,
}

impl EuclidGame {
    pub(crate) fn from_builtin(b: &Builtin) -> Self {
        let mut g = Self::assemble(
            b.name,
            b.title,
            b.f_text,
            Func::Builtin(b.f),
            b.x,
            b.y,
            Some(b.nash),
        );
        g.description = Some(b.description.to_string());
        if let Some(note) = b.note {
            g.notes.push(note.to_string());
        }
        g.local_nash = g.nash_conv(b.nash[0], b.nash[1]) > g.tolerance_at(b.nash);
        g
    }

    /// A user-defined game. `name` is its registry description, `title` a human name.
    /// Errors say what is wrong: the expression, an interval, or a listed NE that is outside
    /// the box or not a saddle point of `f` near it.
    pub fn from_expression(
        name: &str,
        title: Option<String>,
        f: &str,
        x: [f64; 2],
        y: [f64; 2],
        nash: Option<[f64; 2]>,
    ) -> Result<Self, String> {
        let x = check_interval("x", &x)?;
        let y = check_interval("y", &y)?;
        let expr = Expr::compile(f)?;
        let (xm, ym) = (0.5 * (x[0] + x[1]), 0.5 * (y[0] + y[1]));
        for px in [x[0], xm, x[1]] {
            for py in [y[0], ym, y[1]] {
                let v = expr.eval(px, py)?;
                if !v.is_finite() || !((-v) as f32).is_finite() {
                    return Err(format!(
                        "f = `{f}` is {v} at (x, y) = ({px}, {py}); f must be a finite number \
                         (within f32 range) on the whole box x in [{}, {}], y in [{}, {}]",
                        x[0], x[1], y[0], y[1]
                    ));
                }
            }
        }
        let title = title.unwrap_or_else(|| name.to_string());
        let mut g = Self::assemble(name, &title, f, Func::Expr(expr), x, y, None);
        if let Some(ne) = nash {
            g.set_listed_nash(ne)?;
        }
        Ok(g)
    }

    /// Checks and records a listed equilibrium: inside the box, and a saddle point of `f`
    /// within 1% of each interval around it. If it is not a global one, the game notes it.
    fn set_listed_nash(&mut self, ne: [f64; 2]) -> Result<(), String> {
        let [nx, ny] = ne;
        if !(nx >= self.x[0] && nx <= self.x[1] && ny >= self.y[0] && ny <= self.y[1]) {
            return Err(format!(
                "the listed nash [{nx}, {ny}] is outside the box x in [{}, {}], y in [{}, {}]",
                self.x[0], self.x[1], self.y[0], self.y[1]
            ));
        }
        let f0 = self.try_f(nx, ny)?;
        let tol = self.tolerance_at(ne);
        let rx = 0.01 * (self.x[1] - self.x[0]);
        let ry = 0.01 * (self.y[1] - self.y[0]);
        let (bx, fx) = minimize(
            |t| self.f(t, ny),
            (nx - rx).max(self.x[0]),
            (nx + rx).min(self.x[1]),
            nx,
        );
        if f0 - fx > tol {
            return Err(format!(
                "the listed nash [{nx}, {ny}] is not a saddle point of f: player 1 lowers f from \
                 {f0} to {fx} by moving x to {bx}"
            ));
        }
        let (by, fy) = minimize(
            |t| -self.f(nx, t),
            (ny - ry).max(self.y[0]),
            (ny + ry).min(self.y[1]),
            ny,
        );
        if -fy - f0 > tol {
            return Err(format!(
                "the listed nash [{nx}, {ny}] is not a saddle point of f: player 2 raises f from \
                 {f0} to {} by moving y to {by}",
                -fy
            ));
        }
        self.nash = Some(ne);
        let conv = self.nash_conv(nx, ny);
        self.local_nash = conv > tol;
        if self.local_nash {
            self.notes.push(format!(
                "the listed nash [{nx}, {ny}] is only a local saddle point: its global NashConv \
                 is {conv}"
            ));
        }
        Ok(())
    }

    /// How close to zero a NashConv must be to count as an equilibrium at `p`.
    fn tolerance_at(&self, p: [f64; 2]) -> f64 {
        1e-6 * (1.0 + self.f(p[0], p[1]).abs())
    }

    fn assemble(
        name: &str,
        title: &str,
        f_text: &str,
        func: Func,
        x: [f64; 2],
        y: [f64; 2],
        nash: Option<[f64; 2]>,
    ) -> Self {
        let player = |b: [f64; 2]| PlayerSpec {
            obs_size: 1,
            action_space: ActionSpace::uniform_box(1, b[0] as f32, b[1] as f32),
        };
        EuclidGame {
            spec: GameSpec {
                name: name.to_string(),
                players: [player(x), player(y)],
                max_steps: 1,
            },
            title: title.to_string(),
            description: None,
            f_text: f_text.to_string(),
            func,
            x,
            y,
            nash,
            local_nash: false,
            notes: Vec::new(),
            phase: Phase::NotReset,
        }
    }

    /// Sets a free-text description.
    pub fn with_description(mut self, description: Option<String>) -> Self {
        self.description = description;
        self
    }

    /// `f(x, y)`; NaN where a user-defined expression has no numeric value.
    pub fn f(&self, x: f64, y: f64) -> f64 {
        self.try_f(x, y).unwrap_or(f64::NAN)
    }

    /// `f(x, y)`, or why a user-defined expression has no numeric value there.
    pub fn try_f(&self, x: f64, y: f64) -> Result<f64, String> {
        match &self.func {
            Func::Builtin(f) => Ok(f(x, y)),
            Func::Expr(e) => e.eval(x, y),
        }
    }

    /// The function as an expression (evalexpr syntax).
    pub fn expression(&self) -> &str {
        &self.f_text
    }

    /// Player 1's interval `[lo, hi]` for `x`.
    pub fn x_bounds(&self) -> [f64; 2] {
        self.x
    }

    /// Player 2's interval `[lo, hi]` for `y`.
    pub fn y_bounds(&self) -> [f64; 2] {
        self.y
    }

    /// The listed Nash equilibrium `[x*, y*]`, if the game has one.
    pub fn nash(&self) -> Option<[f64; 2]> {
        self.nash
    }

    /// Whether the listed equilibrium is only a local saddle point (④-C).
    pub fn is_local_nash(&self) -> bool {
        self.local_nash
    }

    pub fn title(&self) -> &str {
        &self.title
    }

    pub fn description(&self) -> Option<&str> {
        self.description.as_deref()
    }

    /// Notes on the game (the paper's quirks, a local NE), also put into reports.
    pub fn notes(&self) -> &[String] {
        &self.notes
    }

    /// Player 1's best response to `y`: `(x, f(x, y))` with the lowest `f` over the interval.
    pub fn best_response_x(&self, y: f64) -> (f64, f64) {
        self.best_x(y, 0.5 * (self.x[0] + self.x[1]))
    }

    /// Player 2's best response to `x`: `(y, f(x, y))` with the highest `f`.
    pub fn best_response_y(&self, x: f64) -> (f64, f64) {
        self.best_y(x, 0.5 * (self.y[0] + self.y[1]))
    }

    fn best_x(&self, y: f64, keep: f64) -> (f64, f64) {
        minimize(|t| self.f(t, y), self.x[0], self.x[1], keep)
    }

    fn best_y(&self, x: f64, keep: f64) -> (f64, f64) {
        let (t, v) = minimize(|t| -self.f(x, t), self.y[0], self.y[1], keep);
        (t, -v)
    }

    /// `[f(x, y) - min_x' f(x', y)] + [max_y' f(x, y') - f(x, y)] >= 0` over the whole box.
    pub fn nash_conv(&self, x: f64, y: f64) -> f64 {
        let f0 = self.f(x, y);
        (f0 - self.best_x(y, x).1) + (self.best_y(x, y).1 - f0)
    }

    /// Clips `v` into `b`, noting it when it moved.
    fn clip(v: f64, b: [f64; 2], who: &str, notes: &mut Vec<String>) -> f64 {
        let c = v.clamp(b[0], b[1]);
        if c != v {
            notes.push(format!(
                "{who} = {v} is outside [{}, {}] and was clipped to {c}, as the game clips actions",
                b[0], b[1]
            ));
        }
        c
    }

    /// The exact exploitability of the pair `(x, y)` (clipped into the box).
    pub fn exploitability(&self, x: f64, y: f64) -> Result<ExploitabilityReport, GameError> {
        for (player, v) in [(0, x), (1, y)] {
            if !v.is_finite() {
                return Err(GameError::InvalidAction {
                    player,
                    reason: format!("the strategy {v} is not a finite number"),
                });
            }
        }
        let mut notes = Vec::new();
        let x = Self::clip(x, self.x, "x", &mut notes);
        let y = Self::clip(y, self.y, "y", &mut notes);
        let f0 = self
            .try_f(x, y)
            .map_err(|reason| GameError::InvalidAction { player: 0, reason })?;
        let (bx, fx) = self.best_x(y, x);
        let (by, fy) = self.best_y(x, y);
        let (gain1, gain2) = (f0 - fx, fy - f0);
        let distance_to_nash = self.nash.map(|[nx, ny]| {
            let (dx, dy) = ((x - nx).abs(), (y - ny).abs());
            NashDistance {
                nash: [nx, ny],
                dx,
                dy,
                distance: dx.hypot(dy),
                local: self.local_nash,
            }
        });
        notes.extend(self.notes.iter().cloned());
        Ok(ExploitabilityReport {
            game: self.spec.name.clone(),
            title: self.title.clone(),
            kind: ToyKind::Euclidean,
            convention: CONVENTION.into(),
            strategies: [Strategy::Point(x), Strategy::Point(y)],
            value: -f0,
            f: Some(f0),
            best_responses: [
                BestResponse {
                    player: 1,
                    action: ToyAction::Point(bx),
                    value: -fx,
                    gain: gain1,
                    f: Some(fx),
                },
                BestResponse {
                    player: 2,
                    action: ToyAction::Point(by),
                    value: -fy,
                    gain: gain2,
                    f: Some(fy),
                },
            ],
            nash_conv: gain1 + gain2,
            nash_value: self.nash.map(|[nx, ny]| -self.f(nx, ny)),
            distance_to_nash,
            notes,
        })
    }

    /// The listed equilibrium as a report; an error when the game lists none.
    pub fn nash_report(&self) -> Result<NashReport, GameError> {
        let Some([nx, ny]) = self.nash else {
            return Err(GameError::BadDescription {
                input: self.spec.name.clone(),
                reason: "this Euclidean game lists no Nash equilibrium; give one with \
                         nash=[x,y] (or \"nash\" in its file) to check it and report it"
                    .into(),
            });
        };
        let f0 = self.f(nx, ny);
        Ok(NashReport {
            game: self.spec.name.clone(),
            title: self.title.clone(),
            kind: ToyKind::Euclidean,
            method: "listed".into(),
            convention: CONVENTION.into(),
            strategies: [Strategy::Point(nx), Strategy::Point(ny)],
            action_names: None,
            value: -f0,
            f: Some(f0),
            nash_conv: self.nash_conv(nx, ny),
            notes: self.notes.clone(),
        })
    }
}

impl EuclidGame {
    /// `[min f, max f]` over the box, numerically: the best point of a 401 x 401 grid,
    /// refined by alternating exact 1-D searches ([`minimize`]) along x and y. Exact for
    /// extremes on the grid or reached along a coordinate from it (the paper's functions:
    /// corners and edges); for others, within the searches' precision.
    pub fn f_range(&self) -> [f64; 2] {
        const N: usize = 401;
        let at = |b: [f64; 2], k: usize| b[0] + (b[1] - b[0]) * k as f64 / (N - 1) as f64;
        let extreme = |sign: f64| -> f64 {
            let g = |x: f64, y: f64| {
                let v = sign * self.f(x, y);
                if v.is_nan() { f64::INFINITY } else { v }
            };
            let mut best = (self.x[0], self.y[0], g(self.x[0], self.y[0]));
            for i in 0..N {
                for j in 0..N {
                    let (x, y) = (at(self.x, i), at(self.y, j));
                    let v = g(x, y);
                    if v < best.2 {
                        best = (x, y, v);
                    }
                }
            }
            for _ in 0..4 {
                let (x, v) = minimize(|t| g(t, best.1), self.x[0], self.x[1], best.0);
                if v < best.2 {
                    best = (x, best.1, v);
                }
                let (y, v) = minimize(|t| g(best.0, t), self.y[0], self.y[1], best.1);
                if v < best.2 {
                    best = (best.0, y, v);
                }
            }
            sign * best.2
        };
        [extreme(1.0), extreme(-1.0)]
    }
}

impl Game for EuclidGame {
    /// The payoff `−f` over the box ([`EuclidGame::f_range`]), widened by one part in a
    /// million for the f32 reward's rounding.
    fn value_scale(&self) -> ValueScale {
        let [lo, hi] = self.f_range();
        let pad = 1e-6 * (1.0 + lo.abs().max(hi.abs()));
        ValueScale {
            kind: ValueKind::Payoff,
            low: -hi - pad,
            high: -lo + pad,
        }
    }

    fn spec(&self) -> &GameSpec {
        &self.spec
    }

    fn reset(&mut self, _seed: u64) -> [Vec<f32>; 2] {
        self.phase = Phase::Running;
        [vec![0.0], vec![0.0]]
    }

    fn step(&mut self, actions: &[Action; 2]) -> Result<Step, GameError> {
        self.phase.check()?;
        let mut xy = [0.0f64; 2];
        for (player, action) in actions.iter().enumerate() {
            match self.spec.players[player]
                .action_space
                .check(player, action)?
            {
                Action::Box(v) => xy[player] = v[0] as f64,
                Action::Discrete(_) => unreachable!("a box space checks to a box action"),
            }
        }
        let undefined = |why: String| GameError::InvalidAction {
            player: 0,
            reason: format!("the joint action has no payoff: {why}"),
        };
        let f = self.try_f(xy[0], xy[1]).map_err(undefined)?;
        let r1 = (-f) as f32;
        if !r1.is_finite() {
            return Err(undefined(format!(
                "f({}, {}) = {f} is not a finite f32",
                xy[0], xy[1]
            )));
        }
        self.phase = Phase::Over;
        Ok(Step {
            obs: [vec![0.0], vec![0.0]],
            rewards: [r1, -r1],
            done: true,
            outcome: Some(Outcome::from_return(r1 as f64)),
        })
    }

    fn boxed_clone(&self) -> Box<dyn Game> {
        Box::new(self.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::toy::{Toy, load_toy};

    fn euclid(desc: &str) -> EuclidGame {
        match load_toy(desc) {
            Ok(Toy::Euclid(g)) => g,
            other => panic!("{desc}: {other:?}"),
        }
    }

    /// Central finite differences of f at p: gradient and the two pure second derivatives.
    fn derivatives(g: &EuclidGame, [x, y]: [f64; 2]) -> ([f64; 2], [f64; 2]) {
        let h = 1e-4;
        let f = |a, b| g.f(a, b);
        let gx = (f(x + h, y) - f(x - h, y)) / (2.0 * h);
        let gy = (f(x, y + h) - f(x, y - h)) / (2.0 * h);
        let hxx = (f(x + h, y) - 2.0 * f(x, y) + f(x - h, y)) / (h * h);
        let hyy = (f(x, y + h) - 2.0 * f(x, y) + f(x, y - h)) / (h * h);
        ([gx, gy], [hxx, hyy])
    }

    #[test]
    fn builtin_functions_match_their_expressions_and_the_paper() {
        // f values at a few points, by hand from the paper's formulas.
        let cases: [(&str, [f64; 2], f64); 6] = [
            ("euclid-2s", [1.0, 2.0], 1.0 - 4.0 - 2.0),
            ("euclid-2c", [1.0, 2.0], 1.0 + 4.0 - 16.0 + 10.0 - 6.0),
            ("euclid-3s", [1.0, 2.0], 1.0 - 8.0 - 4.0 - 6.0),
            ("euclid-3c", [1.0, 2.0], 1.0 + 8.0 - 8.0 + 24.0),
            ("euclid-4s", [1.0, 2.0], 4.0 - 2.0),
            ("euclid-4c", [1.0, 2.0], 1.0 - 9.0 - 8.0),
        ];
        for (name, [x, y], want) in cases {
            let g = euclid(name);
            assert_eq!(g.f(x, y), want, "{name}");
            let expr = Expr::compile(g.expression()).unwrap();
            for (a, b) in [(0.3, -1.7), (-1.2, 0.9), (2.0, -2.0), (1.5, 1.5)] {
                let (e, c) = (expr.eval(a, b).unwrap(), g.f(a, b));
                assert!(
                    (e - c).abs() <= 1e-9 * (1.0 + c.abs()),
                    "{name} at ({a},{b})"
                );
            }
        }
        assert_eq!(euclid("euclid-3s").x_bounds(), [-5.0, 5.0]);
        assert_eq!(euclid("euclid-3s").y_bounds(), [-4.0, 4.0]);
        // ③-C uses the official code's box, which contains its NE.
        assert_eq!(euclid("euclid-3c").x_bounds(), [-50.0, 50.0]);
        assert_eq!(euclid("euclid-3c").y_bounds(), [-50.0, 50.0]);
    }

    #[test]
    fn listed_equilibria_are_saddle_points() {
        let listed = [
            ("euclid-2s", [1.0, 0.0]),
            ("euclid-2c", [-4.0, -1.0]),
            ("euclid-3s", [2.0, -1.0]),
            ("euclid-3c", [-4.0, -4.0]),
            ("euclid-4s", [0.0, 0.0]),
            ("euclid-4c", [6.0, 0.0]),
        ];
        for (name, ne) in listed {
            let g = euclid(name);
            assert_eq!(g.nash(), Some(ne), "{name}");
            // First-order conditions.
            let (grad, hess) = derivatives(&g, ne);
            assert!(
                grad[0].abs() < 1e-6 && grad[1].abs() < 1e-6,
                "{name}: {grad:?}"
            );
            // Second order: convex in x, concave in y (④-S is flat on both axes).
            assert!(hess[0] >= -1e-6 && hess[1] <= 1e-6, "{name}: {hess:?}");
            if name != "euclid-4s" {
                assert!(hess[0] > 0.1 && hess[1] < -0.1, "{name}: {hess:?}");
            }
            // A local saddle: neither player improves within 0.5 of the NE.
            let f0 = g.f(ne[0], ne[1]);
            for k in 1..=50 {
                let d = k as f64 * 0.01;
                for s in [-d, d] {
                    assert!(g.f(ne[0] + s, ne[1]) >= f0 - 1e-12, "{name} x+{s}");
                    assert!(g.f(ne[0], ne[1] + s) <= f0 + 1e-12, "{name} y+{s}");
                }
            }
            // Globally an equilibrium, except ④-C.
            let conv = g.nash_conv(ne[0], ne[1]);
            if name == "euclid-4c" {
                assert!(g.is_local_nash());
                // Player 1's global best response to y = 0 is x = -50.
                let (bx, fx) = g.best_response_x(0.0);
                assert_eq!(bx, -50.0);
                assert_eq!(fx, -147500.0);
                assert!((conv - (-108.0 + 147500.0)).abs() < 1e-6, "{conv}");
            } else {
                assert!(!g.is_local_nash(), "{name}");
                assert!(conv.abs() < 1e-6, "{name}: {conv}");
            }
        }
    }

    #[test]
    fn exploitability_is_zero_at_the_nash_and_positive_away() {
        for name in builtin_names() {
            let g = euclid(name);
            let [nx, ny] = g.nash().unwrap();
            let r = g.exploitability(nx, ny).unwrap();
            assert_eq!(r.distance_to_nash.as_ref().unwrap().distance, 0.0);
            if name != "euclid-4c" {
                assert!(r.nash_conv < 1e-6, "{name}: {r:?}");
            }
            let away = g.exploitability(nx + 0.3, ny - 0.2).unwrap();
            assert!(away.nash_conv > 1e-3, "{name}: {away:?}");
            assert!((away.distance_to_nash.unwrap().distance - 0.3f64.hypot(0.2)).abs() < 1e-12);
            for br in &away.best_responses {
                assert!(br.gain >= 0.0);
            }
        }
    }

    #[test]
    fn best_responses_match_closed_forms() {
        // ②-C: argmin_x f = -(y + 5), argmax_y f = x / 4 (inside the box).
        let g = euclid("euclid-2c");
        for v in [-7.3, 0.0, 2.5, 11.0] {
            let (bx, _) = g.best_response_x(v);
            assert!((bx - (-(v + 5.0))).abs() < 1e-6, "x vs y={v}: {bx}");
            let (by, _) = g.best_response_y(v);
            assert!((by - v / 4.0).abs() < 1e-6, "y vs x={v}: {by}");
        }
        // ③-S: argmin_x f = y + 3, clipped to 5 when y > 2.
        let g = euclid("euclid-3s");
        assert!((g.best_response_x(0.5).0 - 3.5).abs() < 1e-6);
        assert_eq!(g.best_response_x(3.0).0, 5.0);
        // ④-S: player 1's best response to y = 1 is x = 1/2 (f = -1/4).
        let g = euclid("euclid-4s");
        let (bx, fx) = g.best_response_x(1.0);
        assert!(
            (bx - 0.5).abs() < 1e-6 && (fx + 0.25).abs() < 1e-12,
            "{bx} {fx}"
        );
    }

    #[test]
    fn steps_pay_minus_f_to_player_1_and_clip() {
        let mut g = euclid("euclid-2s");
        assert_eq!(
            g.spec().players[0].action_space,
            ActionSpace::uniform_box(1, -2.0, 2.0)
        );
        g.reset(3);
        // x = 5 clips to 2: f(2, 1) = 4 - 1 - 4 = -1, so player 1 gets +1.
        let s = g
            .step(&[Action::Box(vec![5.0]), Action::Box(vec![1.0])])
            .unwrap();
        assert_eq!(s.rewards, [1.0, -1.0]);
        assert_eq!(s.outcome, Some(Outcome::Player1Wins));
        assert!(s.done);
        g.reset(3);
        assert!(
            g.step(&[Action::Box(vec![f32::NAN]), Action::Box(vec![0.0])])
                .is_err()
        );
        assert!(
            g.step(&[Action::Discrete(0), Action::Box(vec![0.0])])
                .is_err()
        );
        // The failed steps left the episode running.
        let s = g
            .step(&[Action::Box(vec![1.0]), Action::Box(vec![0.0])])
            .unwrap();
        assert_eq!(s.rewards, [1.0, -1.0]);
        // Strategies outside the box are clipped in the analysis too, with a note.
        let r = g.exploitability(3.5, 0.0).unwrap();
        assert_eq!(r.strategies, [Strategy::Point(2.0), Strategy::Point(0.0)]);
        assert!(r.notes[0].contains("clipped"));
        assert!(g.exploitability(f64::NAN, 0.0).is_err());
    }

    #[test]
    fn user_defined_expression_game() {
        let desc = "euclid(f=\"(x-1)^2 - (y+0.5)^2\", x=[-2,2], y=[-2,2], nash=[1,-0.5])";
        let toy = load_toy(desc).unwrap();
        let g = toy.as_euclid().unwrap();
        assert_eq!(g.spec().name, desc);
        assert_eq!(g.f(0.0, 0.0), 1.0 - 0.25);
        assert_eq!(g.nash(), Some([1.0, -0.5]));
        assert!(!g.is_local_nash());
        let r = toy
            .exploitability(&Strategy::Point(1.0), &Strategy::Point(-0.5))
            .unwrap();
        assert!(r.nash_conv < 1e-9, "{r:?}");
        let r = g.exploitability(0.0, 0.0).unwrap();
        // Player 1 gains f(0,0) - f(1,0) = 1; player 2 gains f(0,-0.5) - f(0,0) = 0.25.
        assert!((r.best_responses[0].gain - 1.0).abs() < 1e-9);
        assert!((r.best_responses[1].gain - 0.25).abs() < 1e-9);
        assert!((r.nash_conv - 1.25).abs() < 1e-9);
        let mut game = toy.into_game();
        game.reset(0);
        let s = game
            .step(&[Action::Box(vec![0.0]), Action::Box(vec![0.0])])
            .unwrap();
        assert_eq!(s.rewards, [-0.75, 0.75]);
        // Without a listed NE there is no NE report, but the analysis works.
        let toy = load_toy("euclid(f=\"x*y\", x=[-1,1], y=[-1,1])").unwrap();
        assert!(toy.nash().is_err());
        assert!(
            toy.exploitability(&Strategy::Point(0.0), &Strategy::Point(0.0))
                .unwrap()
                .nash_conv
                < 1e-12
        );
    }

    #[test]
    fn expression_syntax() {
        let e = Expr::compile("1/2 * x + 3 % 2").unwrap();
        assert_eq!(e.eval(4.0, 0.0).unwrap(), 3.0); // float division: 0.5 * 4 + 1
        let e = Expr::compile("-x^2 + math::sin(y) + max(x, y) + math::pow(x, 3)").unwrap();
        let (x, y) = (1.5f64, 0.7f64);
        assert!((e.eval(x, y).unwrap() - (-(x * x) + y.sin() + x + x.powi(3))).abs() < 1e-12);
        let e = Expr::compile("if(x > y, x, y) + math::abs(y)").unwrap();
        assert_eq!(e.eval(-1.0, -2.0).unwrap(), 1.0);
        // Large integer literals stay exact as floats.
        let e = Expr::compile("3000000000 * 3000000000 * x").unwrap();
        assert_eq!(e.eval(1.0, 0.0).unwrap(), 9e18);
    }

    #[test]
    fn bad_expressions_are_refused_with_reasons() {
        let err = |f: &str| {
            EuclidGame::from_expression("t", None, f, [-1.0, 1.0], [-1.0, 1.0], None).unwrap_err()
        };
        assert!(
            err("x + z").contains("unknown variable `z`"),
            "{}",
            err("x + z")
        );
        assert!(err("").contains("empty"));
        assert!(err("x +* (").contains("cannot parse"), "{}", err("x +* ("));
        assert!(err("a = 2; x").contains("assigns"), "{}", err("a = 2; x"));
        assert!(err("str::trim(x)").contains("not a numeric function"));
        assert!(err("1 / x").contains("finite"), "{}", err("1 / x"));
        assert!(
            err("math::ln(x)").contains("finite"),
            "{}",
            err("math::ln(x)")
        );
        assert!(err("x > y").contains("not a number"), "{}", err("x > y"));
        assert!(err("x, y").contains("not a number"), "{}", err("x, y"));
        assert!(
            err("math::sinn(x)").contains("sinn"),
            "{}",
            err("math::sinn(x)")
        );
        let bad_box = EuclidGame::from_expression("t", None, "x", [1.0, 1.0], [-1.0, 1.0], None);
        assert!(bad_box.unwrap_err().contains("lo < hi"));
        let outside = EuclidGame::from_expression(
            "t",
            None,
            "x*y",
            [-1.0, 1.0],
            [-1.0, 1.0],
            Some([2.0, 0.0]),
        );
        assert!(outside.unwrap_err().contains("outside"));
        let not_saddle = EuclidGame::from_expression(
            "t",
            None,
            "x^2 - y^2",
            [-1.0, 1.0],
            [-1.0, 1.0],
            Some([0.5, 0.0]),
        );
        let e = not_saddle.unwrap_err();
        assert!(
            e.contains("not a saddle point") && e.contains("player 1"),
            "{e}"
        );
        for bad in [
            "euclid(x=[-1,1], y=[-1,1])",
            "euclid(f=\"x\", y=[-1,1])",
            "euclid(f=\"x\", x=[-1], y=[-1,1])",
            "euclid(f=\"x\", x=[-1,1], y=[-1,1], nash=[0])",
            "euclid(f=\"x\", x=[-1,1], y=[-1,1], bogus=1)",
            "euclid(file=a.toml, f=\"x\")",
            "euclid-2s(x=[0,1])",
        ] {
            let e = load_toy(bad).unwrap_err();
            assert!(matches!(e, GameError::BadDescription { .. }), "{bad}: {e}");
        }
    }

    #[test]
    fn a_local_user_nash_is_flagged() {
        // f = x^3 - 3x - y^2 on [-3, 3]: (1, 0) is a local minimum in x but f(-3, 0) is lower.
        let g = EuclidGame::from_expression(
            "t",
            None,
            "x^3 - 3*x - y^2",
            [-3.0, 3.0],
            [-1.0, 1.0],
            Some([1.0, 0.0]),
        )
        .unwrap();
        assert!(g.is_local_nash());
        assert!(g.notes()[0].contains("local"));
    }

    #[test]
    fn minimize_finds_global_minima() {
        let (t, v) = minimize(|t| (t - 0.123_456_7).powi(2), -50.0, 50.0, 0.0);
        assert!((t - 0.123_456_7).abs() < 1e-6 && v < 1e-12, "{t} {v}");
        // Two basins; the deeper one is narrow.
        let g = |t: f64| -(-(t - 3.0).powi(2) * 100.0).exp() - 0.5 * (-(t + 2.0).powi(2)).exp();
        let (t, _) = minimize(g, -10.0, 10.0, -2.0);
        assert!((t - 3.0).abs() < 1e-6, "{t}");
        // Endpoints.
        assert_eq!(minimize(|t| t, -1.0, 1.0, 0.0), (-1.0, -1.0));
    }
}

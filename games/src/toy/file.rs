//! Reading a toy game file (JSON or TOML); the format is documented in the
//! [module docs](crate::toy#the-toy-game-file).

use serde::Deserialize;

use super::{EuclidGame, MatrixGame, Toy, ToyKind};
use crate::{GameError, Limits};

/// Every field any kind of toy game file may have; which ones a kind takes is checked after
/// reading, so a misplaced field gets a message naming the kind it belongs to.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    kind: Option<String>,
    name: Option<String>,
    description: Option<String>,
    // matrix
    payoff: Option<Vec<Vec<f64>>>,
    row_actions: Option<Vec<String>>,
    col_actions: Option<Vec<String>>,
    // euclidean
    f: Option<String>,
    x: Option<Vec<f64>>,
    y: Option<Vec<f64>>,
    // both, in the kind's own shape
    nash: Option<RawNash>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum RawNash {
    Point(Vec<f64>),
    Mixed {
        row: Vec<f64>,
        col: Vec<f64>,
        #[serde(default)]
        value: Option<f64>,
    },
}

const MATRIX_FIELDS: &str = "kind, name, description, payoff, row_actions, col_actions, nash";
const EUCLID_FIELDS: &str = "kind, name, description, f, x, y, nash";

/// Loads the toy game file at `path`. `label` is the description it was loaded by (the
/// spec's name); `expect` is the kind the loader implies (`matrix(file=)`, `euclid(file=)`).
pub(crate) fn load(label: &str, path: &str, expect: Option<ToyKind>) -> Result<Toy, GameError> {
    let bad = |reason: String| GameError::BadFile {
        path: path.to_string(),
        reason,
    };
    let text = read(path, Limits::DEFAULT.max_file_bytes).map_err(&bad)?;
    from_text(label, path, &text, expect)
}

/// A toy game from the text of a file at `path` (which only picks JSON or TOML by its
/// extension, and names the file in errors).
pub(crate) fn from_text(
    label: &str,
    path: &str,
    text: &str,
    expect: Option<ToyKind>,
) -> Result<Toy, GameError> {
    let bad = |reason: String| GameError::BadFile {
        path: path.to_string(),
        reason,
    };
    let raw = parse(path, text).map_err(&bad)?;
    build(label, raw, expect).map_err(bad)
}

/// Reads a regular file of at most `max` bytes. Anything else is refused before it is
/// opened: opening a FIFO blocks until a writer comes, and `/dev/zero` never ends.
pub(crate) fn read(path: &str, max: u64) -> Result<String, String> {
    use std::io::Read;
    let cannot = |e: std::io::Error| {
        format!("cannot read it: {e} (a relative path is taken from the current directory)")
    };
    let meta = std::fs::metadata(path).map_err(cannot)?;
    if !meta.is_file() {
        return Err(
            "it is not a regular file (a directory, device or pipe); give the path \
                    of a JSON or TOML file"
                .into(),
        );
    }
    let too_big =
        |n: u64| format!("it is {n} bytes, more than the limit of {max} bytes for a toy game file");
    if meta.len() > max {
        return Err(too_big(meta.len()));
    }
    // The length may change between the check and the read: read at most one byte more.
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|f| f.take(max + 1).read_to_end(&mut bytes))
        .map_err(cannot)?;
    if bytes.len() as u64 > max {
        return Err(too_big(bytes.len() as u64));
    }
    String::from_utf8(bytes).map_err(|e| format!("it is not UTF-8 text: {e}"))
}

/// Refuses a name or description longer than [`Limits::max_name_bytes`].
fn check_text(field: &str, text: &Option<String>) -> Result<(), String> {
    let max = Limits::DEFAULT.max_name_bytes;
    match text {
        Some(t) if t.len() > max => Err(format!(
            "field `{field}` is {} bytes long, more than the limit of {max}",
            t.len()
        )),
        _ => Ok(()),
    }
}

/// Reads the text as JSON or TOML: by extension, else JSON when it starts with `{`.
fn parse(path: &str, text: &str) -> Result<RawFile, String> {
    let lower = path.to_ascii_lowercase();
    let json = if lower.ends_with(".json") {
        true
    } else if lower.ends_with(".toml") {
        false
    } else {
        text.trim_start().starts_with('{')
    };
    if json {
        serde_json::from_str(text).map_err(|e| {
            format!(
                "not a valid toy game file in JSON: {e}; expected an object like \
                 {{\"kind\": \"matrix\", \"payoff\": [[1, -1], [-1, 1]]}}"
            )
        })
    } else {
        toml::from_str(text).map_err(|e| {
            format!(
                "not a valid toy game file in TOML: {}; expected e.g. kind = \"matrix\" and \
                 payoff = [[1, -1], [-1, 1]]",
                // toml quotes the offending line, which may be megabytes long.
                crate::registry::excerpt(e.to_string().trim_end())
            )
        })
    }
}

fn build(label: &str, raw: RawFile, expect: Option<ToyKind>) -> Result<Toy, String> {
    let kind = match raw.kind.as_deref().map(str::trim) {
        Some("matrix") => ToyKind::Matrix,
        Some("euclidean" | "euclid") => ToyKind::Euclidean,
        Some(other) => {
            return Err(format!(
                "unknown kind `{other}`; use kind = \"matrix\" or kind = \"euclidean\""
            ));
        }
        None => expect.ok_or(
            "missing field `kind`: say kind = \"matrix\" (a payoff matrix) or kind = \
             \"euclidean\" (a function f(x, y) on a box)",
        )?,
    };
    check_text("name", &raw.name)?;
    check_text("description", &raw.description)?;
    if let Some(expected) = expect
        && expected != kind
    {
        let (given, loader) = match kind {
            ToyKind::Matrix => ("matrix", "matrix(file=...)"),
            ToyKind::Euclidean => ("euclidean", "euclid(file=...)"),
        };
        return Err(format!(
            "this file describes a {given} game; load it with {loader} or toy(file=...)"
        ));
    }
    match kind {
        ToyKind::Matrix => {
            for (field, present) in [
                ("f", raw.f.is_some()),
                ("x", raw.x.is_some()),
                ("y", raw.y.is_some()),
            ] {
                if present {
                    return Err(format!(
                        "field `{field}` belongs to euclidean games; a matrix game file has: \
                         {MATRIX_FIELDS}"
                    ));
                }
            }
            let payoff = raw.payoff.ok_or(
                "missing field `payoff`: give the matrix of player 1's payoffs, one row per \
                 action of player 1, e.g. payoff = [[1, -1], [-1, 1]]",
            )?;
            let mut g = MatrixGame::new(label, payoff)?
                .with_actions(raw.row_actions, raw.col_actions)?
                .with_description(raw.description);
            if let Some(name) = raw.name {
                g = g.with_title(name);
            }
            match raw.nash {
                None => {}
                Some(RawNash::Mixed { row, col, value }) => {
                    g = g.with_listed_nash(row, col, value)?;
                }
                Some(RawNash::Point(_)) => {
                    return Err(
                        "`nash` of a matrix game is {row = [...], col = [...], value = v} \
                                (value optional), the two players' probability vectors"
                            .into(),
                    );
                }
            }
            Ok(Toy::Matrix(g))
        }
        ToyKind::Euclidean => {
            for (field, present) in [
                ("payoff", raw.payoff.is_some()),
                ("row_actions", raw.row_actions.is_some()),
                ("col_actions", raw.col_actions.is_some()),
            ] {
                if present {
                    return Err(format!(
                        "field `{field}` belongs to matrix games; a euclidean game file has: \
                         {EUCLID_FIELDS}"
                    ));
                }
            }
            let f = raw.f.ok_or(
                "missing field `f`: give the function as an expression in x and y, e.g. \
                 f = \"x^2 - y^2\" (player 1 minimises it, player 2 maximises it)",
            )?;
            let interval = |key: &str, v: Option<Vec<f64>>| {
                let v = v.ok_or(format!(
                    "missing field `{key}`: give player {}'s interval, e.g. {key} = [-2, 2]",
                    if key == "x" { 1 } else { 2 }
                ))?;
                super::euclid::check_interval(key, &v)
            };
            let x = interval("x", raw.x)?;
            let y = interval("y", raw.y)?;
            let nash = match raw.nash {
                None => None,
                Some(RawNash::Point(p)) if p.len() == 2 => Some([p[0], p[1]]),
                Some(_) => {
                    return Err("`nash` of a euclidean game is the point [x, y]".into());
                }
            };
            let g = EuclidGame::from_expression(label, raw.name, &f, x, y, nash)?
                .with_description(raw.description);
            Ok(Toy::Euclid(g))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::toy::{Strategy, load_toy};
    use crate::{Action, load_game};

    /// Writes `text` to a fresh file under the temp dir (no tempfile crate in this one).
    fn write(ext: &str, text: &str) -> String {
        use std::sync::atomic::{AtomicUsize, Ordering};
        static N: AtomicUsize = AtomicUsize::new(0);
        let path = std::env::temp_dir().join(format!(
            "patrol-toy-{}-{}.{ext}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::write(&path, text).unwrap();
        path.to_string_lossy().into_owned()
    }

    fn file_error(loader: &str, ext: &str, text: &str) -> String {
        let path = write(ext, text);
        let e = load_toy(&format!("{loader}(file={path})")).unwrap_err();
        std::fs::remove_file(&path).ok();
        assert!(matches!(e, GameError::BadFile { .. }), "{e}");
        e.to_string()
    }

    #[test]
    fn euclidean_game_from_toml_and_json() {
        let toml_path = write(
            "toml",
            "kind = \"euclidean\"\nname = \"shifted saddle\"\nf = \"(x-1)^2 - (y+0.5)^2\"\n\
             x = [-2, 2]\ny = [-2, 2]\nnash = [1, -0.5]\n",
        );
        let json_path = write(
            "json",
            r#"{"kind": "euclidean", "name": "shifted saddle", "f": "(x-1)^2 - (y+0.5)^2",
                "x": [-2, 2], "y": [-2.0, 2.0], "nash": [1, -0.5]}"#,
        );
        for (loader, path) in [
            ("toy", &toml_path),
            ("euclid", &toml_path),
            ("toy", &json_path),
            ("euclid", &json_path),
        ] {
            let desc = format!("{loader}(file={path})");
            let toy = load_toy(&desc).unwrap();
            assert_eq!(toy.title(), "shifted saddle");
            assert_eq!(toy.spec().name, desc);
            let g = toy.as_euclid().unwrap();
            assert_eq!(g.nash(), Some([1.0, -0.5]));
            assert_eq!(g.x_bounds(), [-2.0, 2.0]);
            let at = toy
                .exploitability(&Strategy::Point(1.0), &Strategy::Point(-0.5))
                .unwrap();
            assert!(at.nash_conv < 1e-9);
            let away = toy
                .exploitability(&Strategy::Point(0.0), &Strategy::Point(0.0))
                .unwrap();
            assert!((away.nash_conv - 1.25).abs() < 1e-9);
            // And through the registry, as a playable game.
            let mut game = load_game(&desc).unwrap();
            game.reset(0);
            let s = game
                .step(&[Action::Box(vec![1.0]), Action::Box(vec![-0.5])])
                .unwrap();
            assert_eq!(s.rewards, [0.0, -0.0]);
        }
        std::fs::remove_file(toml_path).ok();
        std::fs::remove_file(json_path).ok();
    }

    #[test]
    fn matrix_game_from_json_and_toml() {
        // A zero-sum chicken, [[0, -1], [1, -10]]: entry [0][1] = -1 is the minimum of its
        // row and the maximum of its column, a saddle point: row 0, column 1, value -1.
        let json = write(
            "json",
            r#"{"kind": "matrix", "name": "zero-sum chicken", "payoff": [[0, -1], [1, -10]],
                "row_actions": ["swerve", "straight"], "col_actions": ["swerve", "straight"],
                "nash": {"row": [1, 0], "col": [0, 1], "value": -1}}"#,
        );
        let toml = write(
            "toml",
            "kind = \"matrix\"\npayoff = [[0, -1], [1, -10]]\nrow_actions = [\"swerve\", \
             \"straight\"]\n[nash]\nrow = [1, 0]\ncol = [0, 1]\n",
        );
        for desc in [
            format!("matrix(file={json})"),
            format!("toy(file={json})"),
            format!("toy(file={toml})"),
        ] {
            let toy = load_toy(&desc).unwrap();
            let g = toy.as_matrix().unwrap();
            assert_eq!(g.payoff(), &[vec![0.0, -1.0], vec![1.0, -10.0]]);
            assert_eq!(g.action_names(0), &["swerve", "straight"]);
            assert_eq!(g.listed_nash().unwrap().value, -1.0);
            let ne = toy.nash().unwrap();
            assert_eq!(ne.strategies[0], Strategy::Mixed(vec![1.0, 0.0]));
            assert!((ne.value + 1.0).abs() < 1e-7);
            let p = toy.parse_strategy(0, "straight").unwrap();
            assert_eq!(p, Strategy::Mixed(vec![0.0, 1.0]));
        }
        std::fs::remove_file(json).ok();
        std::fs::remove_file(toml).ok();
    }

    #[test]
    fn malformed_files_give_clear_errors() {
        let cases: &[(&str, &str, &str, &str)] = &[
            (
                "toy",
                "json",
                r#"{"payoff": [[1]]}"#,
                "missing field `kind`",
            ),
            (
                "toy",
                "json",
                r#"{"kind": "poker", "payoff": [[1]]}"#,
                "unknown kind `poker`",
            ),
            (
                "toy",
                "json",
                r#"{"kind": "matrix"}"#,
                "missing field `payoff`",
            ),
            (
                "toy",
                "json",
                r#"{"kind": "matrix", "payoff": []}"#,
                "empty",
            ),
            (
                "toy",
                "json",
                r#"{"kind": "matrix", "payoff": [[1, 2], [3]]}"#,
                "ragged",
            ),
            (
                "toy",
                "toml",
                "kind = \"matrix\"\npayoff = [[1, nan]]\n",
                "not a finite number",
            ),
            (
                "toy",
                "toml",
                "kind = \"matrix\"\npayoff = [[1, inf]]\n",
                "not a finite number",
            ),
            (
                "toy",
                "json",
                r#"{"kind": "matrix", "payof": [[1]]}"#,
                "unknown field `payof`",
            ),
            (
                "toy",
                "json",
                r#"{"kind": "matrix", "payoff": [[1]], "f": "x"}"#,
                "belongs to euclidean",
            ),
            (
                "toy",
                "json",
                r#"{"kind": "matrix", "payoff": [[1, "a"]]}"#,
                "JSON",
            ),
            (
                "toy",
                "json",
                r#"{"kind": "matrix", "payoff": [[1, -1], [-1, 1]],
                "nash": {"row": [1, 0], "col": [1, 0]}}"#,
                "not an equilibrium",
            ),
            (
                "toy",
                "json",
                r#"{"kind": "matrix", "payoff": [[1, -1]], "nash": [0, 1]}"#,
                "probability vectors",
            ),
            (
                "toy",
                "json",
                r#"{"kind": "matrix", "payoff": [[1, -1]], "row_actions": ["a", "b"]}"#,
                "row_actions has 2 names",
            ),
            (
                "toy",
                "toml",
                "kind = \"euclidean\"\nx = [-1, 1]\ny = [-1, 1]\n",
                "missing field `f`",
            ),
            (
                "toy",
                "toml",
                "kind = \"euclidean\"\nf = \"x*y\"\ny = [-1, 1]\n",
                "missing field `x`",
            ),
            (
                "toy",
                "toml",
                "kind = \"euclidean\"\nf = \"x*y\"\nx = [1, -1]\ny = [-1, 1]\n",
                "lo < hi",
            ),
            (
                "toy",
                "toml",
                "kind = \"euclidean\"\nf = \"x*q\"\nx = [-1, 1]\ny = [-1, 1]\n",
                "unknown variable `q`",
            ),
            (
                "toy",
                "toml",
                "kind = \"euclidean\"\nf = \"x*y\"\nx = [-1, 1]\ny = [-1, 1]\npayoff = [[1]]\n",
                "belongs to matrix",
            ),
            (
                "toy",
                "toml",
                "kind = \"euclidean\"\nf = \"x*y\"\nx = [-1, 1]\ny = [-1, 1]\nnash = [0]\n",
                "the point [x, y]",
            ),
            ("toy", "toml", "kind = \"euclidean\"\nf = \"x*y\n", "TOML"),
            (
                "matrix",
                "toml",
                "kind = \"euclidean\"\nf = \"x*y\"\nx = [-1, 1]\ny = [-1, 1]\n",
                "load it with euclid(file=...)",
            ),
            (
                "euclid",
                "json",
                r#"{"kind": "matrix", "payoff": [[1]]}"#,
                "load it with matrix(file=...)",
            ),
            (
                "toy",
                "txt",
                "{\"kind\": \"matrix\", \"payoff\": [[2]]} trailing",
                "JSON",
            ),
        ];
        for (loader, ext, text, want) in cases {
            let e = file_error(loader, ext, text);
            assert!(e.contains(want), "{text}\n=> {e}\n(wanted `{want}`)");
        }
        // A missing file.
        let e = load_toy("toy(file=/no/such/dir/game.json)").unwrap_err();
        assert!(e.to_string().contains("cannot read"), "{e}");
        // The kind may be left out when the loader implies it; extension-less TOML works.
        let path = write("game", "payoff = [[2]]\n");
        assert!(load_toy(&format!("matrix(file={path})")).is_ok());
        std::fs::remove_file(path).ok();
    }
}

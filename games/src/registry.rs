//! Load games by name with parameters, OpenSpiel-style: `name` or `name(key=value, ...)`.
//!
//! Values may hold commas inside brackets or quotes, so inline matrices and expressions work:
//! `matrix(payoff=[[1,-1],[-1,1]])`, `euclid(f="x^2 - y^2", x=[-2,2], y=[-2,2])`.

use std::collections::BTreeMap;

use crate::{Game, GameError, GameSpec, Limits};

/// The parameters of a game description, by key. Keys are unique.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Params {
    /// The full description, for error messages.
    pub input: String,
    values: BTreeMap<String, String>,
}

impl Params {
    /// The raw text of a parameter, with surrounding quotes removed.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.values.get(key).map(String::as_str)
    }

    /// A required parameter.
    pub fn require(&self, key: &str) -> Result<&str, GameError> {
        self.get(key)
            .ok_or_else(|| self.error(format!("missing parameter `{key}`")))
    }

    /// A number used as an `f32`, or `default` when absent: finite *after* the conversion
    /// (`1e300` is a finite `f64` but infinite in `f32`) and within `[lo, hi]`.
    pub fn f32_in(&self, key: &str, default: f32, lo: f32, hi: f32) -> Result<f32, GameError> {
        let Some(text) = self.get(key) else {
            return Ok(default);
        };
        // NaN fails the range check, and so does an infinity: the range is finite.
        match text.trim().parse::<f64>() {
            Ok(v) if (lo..=hi).contains(&(v as f32)) => Ok(v as f32),
            _ => Err(self.error(format!(
                "parameter `{key}={text}` must be a number in [{lo}, {hi}]"
            ))),
        }
    }

    /// An optional number used as an `f32`: `None` when absent, else as [`Self::f32_in`]
    /// checks it.
    pub fn f32_opt(&self, key: &str, lo: f32, hi: f32) -> Result<Option<f32>, GameError> {
        match self.get(key) {
            Some(_) => self.f32_in(key, lo, lo, hi).map(Some),
            None => Ok(None),
        }
    }

    /// A whole number used as a `u32`, or `default` when absent, within `lo..=hi`.
    pub fn u32_in(&self, key: &str, default: u32, lo: u32, hi: u32) -> Result<u32, GameError> {
        let out_of_range = || {
            let text = self.get(key).unwrap_or_default();
            self.error(format!(
                "parameter `{key}={text}` must be a whole number in {lo}..={hi}"
            ))
        };
        let Some(text) = self.get(key) else {
            return Ok(default);
        };
        let v: u64 = text.trim().parse().map_err(|_| out_of_range())?;
        u32::try_from(v)
            .ok()
            .filter(|v| (lo..=hi).contains(v))
            .ok_or_else(out_of_range)
    }

    /// A boolean (`true`/`false`/`1`/`0`), or `default` when absent.
    pub fn bool_or(&self, key: &str, default: bool) -> Result<bool, GameError> {
        match self.get(key).map(str::trim) {
            None => Ok(default),
            Some("true" | "1" | "on" | "yes") => Ok(true),
            Some("false" | "0" | "off" | "no") => Ok(false),
            Some(v) => Err(self.error(format!("parameter `{key}={v}` is not true or false"))),
        }
    }

    /// Every key given.
    pub fn keys(&self) -> impl Iterator<Item = &str> {
        self.values.keys().map(String::as_str)
    }

    /// Refuses keys outside `allowed`, naming the allowed ones.
    pub fn only(&self, allowed: &[&str]) -> Result<(), GameError> {
        for k in self.keys() {
            if !allowed.contains(&k) {
                return Err(self.error(if allowed.is_empty() {
                    format!("unknown parameter `{k}`; this game takes none")
                } else {
                    format!(
                        "unknown parameter `{k}`; this game takes: {}",
                        allowed.join(", ")
                    )
                }));
            }
        }
        Ok(())
    }

    /// An error about this description.
    pub fn error(&self, reason: impl Into<String>) -> GameError {
        GameError::BadDescription {
            input: excerpt(&self.input),
            reason: reason.into(),
        }
    }
}

/// The input as an error quotes it: whole when short, else its start and its length, so an
/// error about a 100 kB description stays one readable line.
pub(crate) fn excerpt(input: &str) -> String {
    const SHOWN: usize = 120;
    if input.chars().count() <= SHOWN {
        input.to_string()
    } else {
        let start: String = input.chars().take(SHOWN).collect();
        format!("{start}... ({} bytes)", input.len())
    }
}

/// Splits `name(k=v, ...)` into the name and its parameters.
pub fn parse_description(input: &str) -> Result<(String, Params), GameError> {
    let bad = |reason: &str| GameError::BadDescription {
        input: excerpt(input),
        reason: reason.to_string(),
    };
    let limit = Limits::DEFAULT.max_description_bytes;
    if input.len() > limit {
        return Err(GameError::BadDescription {
            input: excerpt(input),
            reason: format!(
                "the description is {} bytes long, more than the limit of {limit}; put a large \
                 game in a file and load it with file=PATH",
                input.len()
            ),
        });
    }
    let text = input.trim();
    let (name, inner) = match text.find('(') {
        None => (text, None),
        Some(open) => {
            if !text.ends_with(')') {
                return Err(bad("missing the closing `)`"));
            }
            (&text[..open], Some(&text[open + 1..text.len() - 1]))
        }
    };
    let name = name.trim();
    if name.is_empty() {
        return Err(bad("empty game name"));
    }
    let mut params = Params {
        input: input.to_string(),
        values: BTreeMap::new(),
    };
    if let Some(inner) = inner {
        for part in split_top_level(inner).map_err(|r| bad(&r))? {
            let part = part.trim();
            if part.is_empty() {
                continue;
            }
            let Some(eq) = part.find('=') else {
                return Err(bad(&format!(
                    "parameter `{part}` is not of the form key=value"
                )));
            };
            let key = part[..eq].trim().to_string();
            let mut value = part[eq + 1..].trim();
            if value.len() >= 2
                && ((value.starts_with('"') && value.ends_with('"'))
                    || (value.starts_with('\'') && value.ends_with('\'')))
            {
                value = &value[1..value.len() - 1];
            }
            if key.is_empty() {
                return Err(bad("a parameter has an empty key"));
            }
            if params
                .values
                .insert(key.clone(), value.to_string())
                .is_some()
            {
                return Err(bad(&format!("parameter `{key}` is given twice")));
            }
        }
    }
    Ok((name.to_string(), params))
}

/// Splits on commas that are not inside brackets, parentheses or quotes.
fn split_top_level(s: &str) -> Result<Vec<&str>, String> {
    let mut parts = Vec::new();
    let mut depth: i32 = 0;
    let mut quote: Option<char> = None;
    let mut start = 0;
    for (i, c) in s.char_indices() {
        match quote {
            Some(q) if c == q => quote = None,
            Some(_) => {}
            None => match c {
                '"' | '\'' => quote = Some(c),
                '[' | '(' | '{' => depth += 1,
                ']' | ')' | '}' => {
                    depth -= 1;
                    if depth < 0 {
                        return Err(format!("unbalanced `{c}`"));
                    }
                }
                ',' if depth == 0 => {
                    parts.push(&s[start..i]);
                    start = i + 1;
                }
                _ => {}
            },
        }
    }
    if quote.is_some() {
        return Err("unclosed quote".into());
    }
    if depth != 0 {
        return Err("unbalanced brackets".into());
    }
    parts.push(&s[start..]);
    Ok(parts)
}

/// How a registered game is made.
pub struct Entry {
    pub name: &'static str,
    pub description: &'static str,
    /// The parameters it takes, for listings, e.g. `file=PATH | payoff=[[..]]`.
    pub params: &'static str,
    pub load: fn(&Params) -> Result<Box<dyn Game>, GameError>,
}

/// One registered game, for listings.
#[derive(Clone, Debug, serde::Serialize)]
pub struct GameInfo {
    pub name: &'static str,
    pub description: &'static str,
    pub params: &'static str,
    /// The spec with default parameters (`None` when the game needs a parameter, like a file).
    pub spec: Option<GameSpec>,
}

/// Every entry, from every family of games.
pub fn entries() -> Vec<Entry> {
    let mut all = Vec::new();
    all.extend(crate::toy::entries());
    all.extend(crate::physics::entries());
    all.extend(crate::starcraft::entries());
    all
}

/// Every registered game with its default spec.
pub fn registered_games() -> Vec<GameInfo> {
    entries()
        .into_iter()
        .map(|e| GameInfo {
            name: e.name,
            description: e.description,
            params: e.params,
            spec: (e.load)(&Params {
                input: e.name.to_string(),
                values: BTreeMap::new(),
            })
            .ok()
            .map(|g| g.spec().clone()),
        })
        .collect()
}

/// Loads a game from `name` or `name(key=value, ...)`. An unknown name lists the known ones.
pub fn load_game(description: &str) -> Result<Box<dyn Game>, GameError> {
    let (name, params) = parse_description(description)?;
    let all = entries();
    match all.iter().find(|e| e.name == name) {
        Some(e) => (e.load)(&params),
        None => Err(GameError::UnknownGame {
            name,
            known: all.iter().map(|e| e.name).collect::<Vec<_>>().join(", "),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_nested_values() {
        let (name, p) =
            parse_description("euclid(f=\"x^2, y\", x=[-2,2], payoff=[[1,-1],[-1,1]])").unwrap();
        assert_eq!(name, "euclid");
        assert_eq!(p.get("f"), Some("x^2, y"));
        assert_eq!(p.get("x"), Some("[-2,2]"));
        assert_eq!(p.get("payoff"), Some("[[1,-1],[-1,1]]"));
    }

    #[test]
    fn refuses_malformed_descriptions() {
        assert!(parse_description("matrix(file=a.json").is_err());
        assert!(parse_description("matrix(a=1,a=2)").is_err());
        assert!(parse_description("matrix(x=[1,2)").is_err());
        assert!(parse_description("(x=1)").is_err());
        assert!(parse_description("m(novalue)").is_err());
    }

    #[test]
    fn unknown_game_lists_known_ones() {
        let err = load_game("no-such-game").err().unwrap();
        assert!(matches!(err, GameError::UnknownGame { .. }), "{err}");
    }
}

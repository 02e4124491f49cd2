//! How commands write what they produce, so an interrupted command never leaves a mix of two
//! runs behind.
//!
//! - Every file is written with [`write_atomic`]: to a temporary name in the same folder, then
//!   renamed over the target. A reader (or the next run) sees the old file whole or the new
//!   one whole, never half of one; a killed writer leaves at most a hidden `.NAME.*.partial`.
//! - A single output file (`new-bot --out bot.wasm`, `replay --out r.html`) that already
//!   exists is refused unless the command is given `--force` ([`check_new_file`]).
//! - A run folder (`train --out DIR`, `experiment toy --out DIR`, `demo --out DIR`) records
//!   the arguments it was made with in [`RUN_FILE`] ([`RunFolder::open`]). The same command
//!   with the same arguments on an unfinished run resumes it from its checkpoint; a finished
//!   run, a folder made with other arguments, or a non-empty folder that is not a run folder
//!   is refused unless `--force` is given, which removes the command's outputs and starts
//!   afresh.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use serde_json::Value;

/// The file in a run folder that records the command and arguments it was made with.
pub const RUN_FILE: &str = "run.json";

/// Writes `bytes` to `path` atomically: into a temporary file beside it, then renamed over it
/// (a rename within one folder replaces the target in one step).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let name = path
        .file_name()
        .ok_or_else(|| anyhow!("`{}` is not a file name", path.display()))?;
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(".{}.partial", std::process::id()));
    let tmp = path.with_file_name(tmp_name);
    let written = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path));
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(anyhow!(e).context(format!("cannot write `{}`", path.display())));
    }
    Ok(())
}

/// Reads the JSON state an interrupted command saved at `path` (a checkpoint, the matches
/// played so far). A file that cannot be read or parsed is an error naming it and saying
/// what to do (`remedy`, e.g. "pass --force to start again").
pub fn read_saved<T: serde::de::DeserializeOwned>(path: &Path, remedy: &str) -> Result<T> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read `{}`", path.display()))?;
    serde_json::from_str(&text)
        .with_context(|| format!("`{}` is damaged; {remedy}", path.display()))
}

/// Refuses to replace an existing `path` unless `force`; `flag` names the option it came
/// from.
pub fn check_new_file(path: &Path, flag: &str, force: bool) -> Result<()> {
    if path.exists() && !force {
        bail!(
            "{flag} `{}` already exists; pass --force to replace it, or choose another file",
            path.display()
        );
    }
    Ok(())
}

/// What [`RunFolder::open`] found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunStatus {
    /// Nothing to continue: start from the beginning.
    New,
    /// The same command with the same arguments was interrupted here: continue it.
    Unfinished,
}

/// A run folder: its path and the files the command writes into it.
#[derive(Clone, Debug)]
pub struct RunFolder {
    pub dir: PathBuf,
}

impl RunFolder {
    /// Opens `dir` for `command` run with `args` (what the results depend on: not the output
    /// path, not `--force`, not the thread count). `finished` is the file the command writes
    /// last; `outputs` are every file it writes (removed when `force` starts afresh). See the
    /// module docs for the rule.
    pub fn open(
        dir: &Path,
        command: &str,
        args: &Value,
        finished: &str,
        outputs: &[&str],
        force: bool,
    ) -> Result<(RunFolder, RunStatus)> {
        let record = serde_json::json!({"command": command, "args": args});
        let folder = RunFolder {
            dir: dir.to_path_buf(),
        };
        let run_file = dir.join(RUN_FILE);
        let status = if run_file.exists() {
            let text = std::fs::read_to_string(&run_file)
                .with_context(|| format!("cannot read `{}`", run_file.display()))?;
            // Compared as text, as written: a float read back from JSON may differ in its
            // last bit.
            if text != serde_json::to_string_pretty(&record)? {
                let old: Value = serde_json::from_str(&text).unwrap_or(Value::Null);
                let what = differences(&old, &record);
                Some(format!(
                    "`{}` holds a run made with different arguments ({what})",
                    dir.display()
                ))
            } else if dir.join(finished).exists() {
                Some(format!("`{}` holds a finished run", dir.display()))
            } else {
                None
            }
        } else if dir.exists() && std::fs::read_dir(dir).map_or(true, |mut d| d.next().is_some()) {
            Some(format!(
                "`{}` exists and is not a run folder of `patrol {command}` (it has no {RUN_FILE})",
                dir.display()
            ))
        } else {
            None
        };
        match status {
            None if run_file.exists() => return Ok((folder, RunStatus::Unfinished)),
            None => {}
            Some(why) if !force => {
                bail!("{why}; pass --force to discard it and start again, or choose another --out")
            }
            Some(_) => {
                for name in outputs.iter().chain([&RUN_FILE]) {
                    let p = dir.join(name);
                    if p.exists() {
                        std::fs::remove_file(&p)
                            .with_context(|| format!("cannot remove `{}`", p.display()))?;
                    }
                }
            }
        }
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create `{}`", dir.display()))?;
        write_atomic(&run_file, serde_json::to_string_pretty(&record)?.as_bytes())?;
        Ok((folder, RunStatus::New))
    }

    /// The path of `name` in the folder.
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// Writes `name` atomically.
    pub fn write(&self, name: &str, bytes: &[u8]) -> Result<()> {
        write_atomic(&self.path(name), bytes)
    }
}

/// Which recorded arguments differ, for the error: `seed: 1 then, 2 now`.
fn differences(old: &Value, new: &Value) -> String {
    let (Some(o), Some(n)) = (
        old.get("args").and_then(Value::as_object),
        new.get("args").and_then(Value::as_object),
    ) else {
        return format!("its {RUN_FILE} is not from this version of this command");
    };
    if old.get("command") != new.get("command") {
        return format!("it was made by `patrol {}`", old["command"]);
    }
    let diff: Vec<String> = differing_keys(o, n)
        .map(|k| first_difference(k.clone(), o.get(k), n.get(k)))
        .collect();
    if diff.is_empty() {
        return format!("its {RUN_FILE} differs");
    }
    diff.join(", ")
}

/// The first place where two recorded values differ, walking into arrays and objects (at most
/// [`DIFF_DEPTH`] levels, so a hand-edited file cannot make this deep), as
/// `victims[0].dir: "a" then, "b" now`. Long values are cut in the middle.
fn first_difference(mut at: String, mut old: Option<&Value>, mut new: Option<&Value>) -> String {
    for _ in 0..DIFF_DEPTH {
        let next = match (old, new) {
            (Some(Value::Array(o)), Some(Value::Array(n))) if o.len() == n.len() => o
                .iter()
                .zip(n)
                .position(|(a, b)| a != b)
                .map(|i| (format!("{at}[{i}]"), o.get(i), n.get(i))),
            (Some(Value::Object(o)), Some(Value::Object(n))) => differing_keys(o, n)
                .next()
                .map(|k| (format!("{at}.{k}"), o.get(k), n.get(k))),
            _ => None,
        };
        match next {
            Some((a, o, n)) => (at, old, new) = (a, o, n),
            None => break,
        }
    }
    let show = |v: Option<&Value>| {
        let s = v.map_or("absent".to_string(), Value::to_string);
        let chars: Vec<char> = s.chars().collect();
        if chars.len() > DIFF_WIDTH {
            let half = DIFF_WIDTH / 2;
            let head: String = chars[..half].iter().collect();
            let tail: String = chars[chars.len() - half..].iter().collect();
            format!("{head}…{tail}")
        } else {
            s
        }
    };
    format!("{at}: {} then, {} now", show(old), show(new))
}

/// The keys of either object whose values differ (absent on one side counts), sorted.
fn differing_keys<'a>(
    o: &'a serde_json::Map<String, Value>,
    n: &'a serde_json::Map<String, Value>,
) -> impl Iterator<Item = &'a String> {
    let mut keys: Vec<&String> = o.keys().chain(n.keys()).collect();
    keys.sort();
    keys.dedup();
    keys.into_iter().filter(|k| o.get(*k) != n.get(*k))
}

/// How deep [`first_difference`] walks into a recorded argument.
const DIFF_DEPTH: usize = 8;
/// How many characters of a differing value the error shows.
const DIFF_WIDTH: usize = 120;

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn atomic_writes_replace_whole_files_and_leave_no_temporaries() {
        let dir = std::env::temp_dir().join(format!("patrol-output-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.json");
        write_atomic(&p, b"first").unwrap();
        write_atomic(&p, b"second").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"second");
        let names: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(names.len(), 1, "{names:?}");
        assert!(write_atomic(&dir.join("no/such/dir/x"), b"x").is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_run_folder_resumes_the_same_run_and_refuses_the_rest_without_force() {
        let dir = std::env::temp_dir().join(format!("patrol-run-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let args = json!({"seed": 1});
        let open = |a: &Value, force| RunFolder::open(&dir, "train", a, "done", &["done"], force);
        assert_eq!(open(&args, false).unwrap().1, RunStatus::New);
        assert_eq!(open(&args, false).unwrap().1, RunStatus::Unfinished);
        let e = open(&json!({"seed": 2}), false).unwrap_err().to_string();
        assert!(
            e.contains("seed: 1 then, 2 now") && e.contains("--force"),
            "{e}"
        );
        let old = json!({"args": {"victims": [{"dir": "a/b", "m": 1}, {"dir": "c"}]}});
        let new = json!({"args": {"victims": [{"dir": "a/b", "m": 1}, {"dir": "/x/c"}]}});
        assert_eq!(
            differences(&old, &new),
            r#"victims[1].dir: "c" then, "/x/c" now"#
        );
        std::fs::write(dir.join("done"), "").unwrap();
        let e = open(&args, false).unwrap_err().to_string();
        assert!(e.contains("finished run"), "{e}");
        assert_eq!(open(&args, true).unwrap().1, RunStatus::New);
        assert!(
            !dir.join("done").exists(),
            "--force removes the old outputs"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

//! The one seam between what plays episodes and where they are played.
//!
//! A unit of work ([`Work`]) is a serialisable description of some episodes: the game by its
//! registry description, the guests by their sha256, the seeds and the limits. Everything
//! its result depends on is in the item, never in the process that runs it, so a
//! [`Backend`] may run it here on the rayon pool ([`Backend::Local`]) or hand it to workers
//! on other machines ([`Backend::Remote`], the NATS backend of `patrol-dist`) and get the
//! same answer.
//!
//! A worker finds how to run an item by its kind ([`Work::KIND`]) and gets what the item
//! names from its [`Resources`]: a guest by sha256 (from the coordinator's object store),
//! a game by description.

use anyhow::{Context, Result, anyhow};
use patrol_games::Game;
use patrol_runtime::{Guest, Limits, Mode};
use rayon::prelude::*;
use serde::Serialize;
use serde::de::DeserializeOwned;

/// What an item may ask of the process that runs it.
pub trait Resources: Sync {
    /// The guest with this sha256, loaded under `mode` with `limits` and named `name` in its
    /// errors (faults are reported by name).
    fn guest(&self, sha256: &str, name: &str, mode: Mode, limits: &Limits) -> Result<Guest>;
    /// A fresh game from its registry description.
    fn game(&self, description: &str) -> Result<Box<dyn Game>>;
}

/// A unit of work: runs the same wherever it runs.
pub trait Work: Serialize + DeserializeOwned + Send + Sync {
    /// The kind's name on the wire.
    const KIND: &'static str;
    /// What the item answers.
    type Output: Serialize + DeserializeOwned + Send;
    /// Plays the item. An error is the item's fault (a guest that cannot be fetched, a game
    /// that does not parse); the caller records it as it records a local one.
    fn run(&self, resources: &dyn Resources) -> Result<Self::Output>;
}

/// A guest as a work item names it: by its sha256 (the workers fetch it by that), with the
/// name its errors use.
#[derive(Clone, Debug, PartialEq, Eq, serde::Deserialize, Serialize)]
pub struct GuestRef {
    pub sha256: String,
    pub name: String,
}

/// Runs items on other machines.
pub trait Remote: Sync {
    /// Makes a guest available to the workers by its sha256 (a no-op if it already is).
    fn offer_guest(&self, sha256: &str, bytes: &[u8]) -> Result<()>;
    /// Runs the items (JSON documents of kind `kind`) and returns, in order, each one's
    /// answer: its output as JSON, or the error it failed with.
    fn run_json(&self, kind: &str, items: Vec<String>) -> Result<Vec<Result<String, String>>>;
}

/// Where items run.
#[derive(Clone, Copy)]
pub enum Backend<'a> {
    /// Here, in parallel on the current rayon pool.
    Local(&'a dyn Resources),
    /// On workers.
    Remote(&'a dyn Remote),
}

impl Backend<'_> {
    /// Runs every item and returns each one's output (or error), in the items' order.
    pub fn run_all<W: Work>(&self, items: &[W]) -> Result<Vec<Result<W::Output, String>>> {
        match self {
            Backend::Local(res) => Ok(items
                .par_iter()
                .map(|w| w.run(*res).map_err(|e| format!("{e:#}")))
                .collect()),
            Backend::Remote(remote) => {
                let docs = items
                    .iter()
                    .map(serde_json::to_string)
                    .collect::<Result<Vec<_>, _>>()
                    .context("cannot encode a work item")?;
                let answers = remote.run_json(W::KIND, docs)?;
                if answers.len() != items.len() {
                    return Err(anyhow!(
                        "the backend answered {} of {} items",
                        answers.len(),
                        items.len()
                    ));
                }
                answers
                    .into_iter()
                    .map(|a| match a {
                        Ok(json) => serde_json::from_str(&json)
                            .map(Ok)
                            .with_context(|| format!("a malformed answer to a {} item", W::KIND)),
                        Err(e) => Ok(Err(e)),
                    })
                    .collect()
            }
        }
    }
}

/// Runs one item of kind `W` from its JSON document and answers with its output's JSON: what
/// a worker does with an item of a kind it knows.
pub fn run_json<W: Work>(doc: &str, resources: &dyn Resources) -> Result<String, String> {
    let item: W =
        serde_json::from_str(doc).map_err(|e| format!("a malformed {} item: {e}", W::KIND))?;
    let out = item.run(resources).map_err(|e| format!("{e:#}"))?;
    serde_json::to_string(&out).map_err(|e| format!("cannot encode the answer: {e}"))
}

/// An `f64` on the wire as its bits: JSON's decimal form is re-read exactly only with
/// serde_json's `float_roundtrip`, which this build does not enable, and a sum one ULP off
/// would make a remote run differ from a local one. (`#[serde(with = "f64_bits")]`.)
pub mod f64_bits {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u64(x.to_bits())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        u64::deserialize(d).map(f64::from_bits)
    }
}

/// A module of `serialize`/`deserialize` for a `Vec` of a float type as base64 of its
/// little-endian bytes (`#[serde(with = "...")]`).
macro_rules! float_vec_bits {
    ($(#[$doc:meta])* $name:ident, $t:ty) => {
        $(#[$doc])*
        pub mod $name {
            use serde::{Deserializer, Serializer};

            const WIDTH: usize = std::mem::size_of::<$t>();

            pub fn serialize<S: Serializer>(xs: &[$t], s: S) -> Result<S::Ok, S::Error> {
                let bytes: Vec<u8> = xs.iter().flat_map(|x| x.to_le_bytes()).collect();
                super::b64::serialize(&bytes, s)
            }

            pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<$t>, D::Error> {
                let bytes = super::b64::deserialize(d, WIDTH)?;
                Ok(bytes
                    .chunks_exact(WIDTH)
                    .map(|c| <$t>::from_le_bytes(c.try_into().expect("WIDTH bytes")))
                    .collect())
            }
        }
    };
}

float_vec_bits!(
    /// A `Vec<f64>` on the wire as bits (see [`f64_bits`]): base64 of the little-endian bytes.
    f64s_bits,
    f64
);
float_vec_bits!(
    /// A `Vec<f32>` on the wire as bits (see [`f64_bits`]): base64 of the little-endian
    /// bytes, about 5.3 bytes a value (a rollout's observations are most of a rollout
    /// item's answer).
    f32s_bits,
    f32
);

/// Bytes as a base64 string.
mod b64 {
    use base64::Engine;
    use base64::engine::general_purpose::STANDARD;
    use serde::de::Error;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(bytes: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&STANDARD.encode(bytes))
    }

    /// The bytes, refused unless a whole number of `width`-byte values.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D, width: usize) -> Result<Vec<u8>, D::Error> {
        let text = String::deserialize(d)?;
        let bytes = STANDARD.decode(text).map_err(D::Error::custom)?;
        if bytes.len() % width != 0 {
            return Err(D::Error::custom(format!(
                "{} bytes are not a whole number of {width}-byte values",
                bytes.len()
            )));
        }
        Ok(bytes)
    }
}

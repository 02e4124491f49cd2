//! Bot files: one `.wasm` file holding the guest component, its trained parameters and its
//! metadata.
//!
//! The parameters and metadata live in a custom section named `patrol-bot`, appended to the
//! component. Engines ignore custom sections, so a bot file is still a plain component, and
//! the runtime sets the parameters itself after instantiating it. The section's payload is:
//!
//! ```text
//! b"PATROLB1"                      magic and format version
//! u32 LE  n                        length of the metadata
//! n bytes                          metadata, JSON (BotMeta)
//! u32 LE  p                        number of parameters
//! p * f32 LE                       the parameters, in the layout's order
//! 32 bytes                         sha256 of (the component without this section ++ all of
//!                                  the payload above)
//! ```
//!
//! The digest makes a damaged or truncated file fail to load with a clear error rather than
//! play with damaged parameters. It is unkeyed, so it catches accidents, not forgery: anyone
//! can rewrite a bot and its digest. What binds a bot to a claim about it is the sha256 of
//! the whole file ([`crate::Guest::sha256`]), which certificates name.
//!
//! A tool that strips custom sections (`wasm-tools strip`, `wasm-opt`) leaves a plain guest
//! that plays untrained; [`crate::Runtime::load_bot_file`] refuses such a file.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::certificate::{Certificate, content_hash};
use crate::error::BotError;
use crate::types::{Layout, Spec};

/// The custom section's name.
pub const BOT_SECTION: &str = "patrol-bot";
const MAGIC: &[u8; 8] = b"PATROLB1";

/// What a bot file says about itself.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BotMeta {
    /// The game it was trained for, as a registry description.
    pub game: String,
    /// Which side it plays: 1 or 2.
    pub player: u8,
    /// How it was made: `init`, `patrol`, `self-play`, ...
    pub method: String,
    /// The seed of the run that made it.
    pub seed: u64,
    /// Creation time, RFC 3339 in UTC.
    pub created: String,
    /// The guest's spec after configuration.
    pub spec: Spec,
    /// The network layout the parameters belong to.
    pub layout: Layout,
    /// Anything else the maker wants to record (the training run, its summary...).
    #[serde(default, skip_serializing_if = "serde_json::Value::is_null")]
    pub extra: serde_json::Value,
    /// A certificate of this very bot (`patrol certify --embed`). Left out of the bot's
    /// content hash ([`crate::certificate::content_hash`]), which the certificate names.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub certificate: Option<Box<Certificate>>,
}

/// A bot's metadata and parameters, as read from a file.
#[derive(Clone, Debug, PartialEq)]
pub struct Bot {
    pub meta: BotMeta,
    pub params: Vec<f32>,
}

/// The current time as RFC 3339 UTC, for [`BotMeta::created`].
pub fn now_rfc3339() -> String {
    humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string()
}

/// One top-level section of a module or component: id and the byte range of the whole
/// section (header included) and of its contents.
struct Section {
    id: u8,
    whole: std::ops::Range<usize>,
    contents: std::ops::Range<usize>,
}

fn read_leb_u32(bytes: &[u8], pos: &mut usize) -> Result<u32, String> {
    let mut result: u64 = 0;
    for shift in 0..5 {
        let Some(&b) = bytes.get(*pos) else {
            return Err("the file ends inside a section header (truncated?)".into());
        };
        *pos += 1;
        result |= u64::from(b & 0x7f) << (7 * shift);
        if b & 0x80 == 0 {
            return u32::try_from(result).map_err(|_| "a section length is too large".into());
        }
    }
    Err("a malformed section length".into())
}

fn write_leb_u32(out: &mut Vec<u8>, mut v: u32) {
    loop {
        let byte = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(byte);
            return;
        }
        out.push(byte | 0x80);
    }
}

/// Walks the top-level sections. The caller has checked the 8-byte header.
fn sections(bytes: &[u8]) -> Result<Vec<Section>, String> {
    let mut out = Vec::new();
    let mut pos = 8;
    while pos < bytes.len() {
        let start = pos;
        let id = bytes[pos];
        pos += 1;
        let len = read_leb_u32(bytes, &mut pos)? as usize;
        let end = pos
            .checked_add(len)
            .filter(|&e| e <= bytes.len())
            .ok_or("a section runs past the end of the file (truncated?)")?;
        out.push(Section {
            id,
            whole: start..end,
            contents: pos..end,
        });
        pos = end;
    }
    Ok(out)
}

/// The name of a custom section and the range of its payload.
fn custom_name<'a>(bytes: &'a [u8], s: &Section) -> Option<(&'a str, std::ops::Range<usize>)> {
    if s.id != 0 {
        return None;
    }
    let mut pos = s.contents.start;
    let len = read_leb_u32(bytes, &mut pos).ok()? as usize;
    let end = pos.checked_add(len).filter(|&e| e <= s.contents.end)?;
    let name = std::str::from_utf8(&bytes[pos..end]).ok()?;
    Some((name, end..s.contents.end))
}

/// Splits a file into the component without any `patrol-bot` section, and that section's
/// payload if there is one. Fails on a file whose section framing is broken.
fn split(bytes: &[u8]) -> Result<(Vec<u8>, Option<Vec<u8>>), String> {
    if bytes.len() < 8 || &bytes[..4] != b"\0asm" {
        return Err("not a WebAssembly file".into());
    }
    let mut component = bytes[..8].to_vec();
    let mut payload = None;
    for s in sections(bytes)? {
        match custom_name(bytes, &s) {
            Some((BOT_SECTION, range)) => {
                if payload.is_some() {
                    return Err(format!("more than one `{BOT_SECTION}` section"));
                }
                payload = Some(bytes[range].to_vec());
            }
            _ => component.extend_from_slice(&bytes[s.whole]),
        }
    }
    Ok((component, payload))
}

/// Whether the file carries a bot section (without checking it).
pub fn is_bot(bytes: &[u8]) -> bool {
    matches!(split(bytes), Ok((_, Some(_))))
}

/// Writes a bot file: `component` (any existing bot section is replaced) with `meta` and
/// `params` embedded. [`crate::Guest::bake`] is the checked way to make one: it proves the
/// guest takes these parameters first.
pub fn write_bot(component: &[u8], meta: &BotMeta, params: &[f32]) -> Result<Vec<u8>, BotError> {
    let (component, _) = split(component).map_err(BotError)?;
    let header = serde_json::to_vec(meta).map_err(|e| BotError(e.to_string()))?;
    let too_big =
        || BotError("the bot's metadata or parameters are too large for a section".into());
    let header_len = u32::try_from(header.len()).map_err(|_| too_big())?;
    let param_len = u32::try_from(params.len()).map_err(|_| too_big())?;
    let mut payload = Vec::with_capacity(header.len() + params.len() * 4 + 64);
    payload.extend_from_slice(MAGIC);
    payload.extend_from_slice(&header_len.to_le_bytes());
    payload.extend_from_slice(&header);
    payload.extend_from_slice(&param_len.to_le_bytes());
    for p in params {
        payload.extend_from_slice(&p.to_le_bytes());
    }
    let digest = Sha256::new()
        .chain_update(&component)
        .chain_update(&payload)
        .finalize();
    payload.extend_from_slice(&digest);

    let mut section_body = Vec::new();
    write_leb_u32(&mut section_body, BOT_SECTION.len() as u32);
    section_body.extend_from_slice(BOT_SECTION.as_bytes());
    section_body.extend_from_slice(&payload);

    let mut out = component;
    out.push(0);
    write_leb_u32(
        &mut out,
        u32::try_from(section_body.len()).map_err(|_| too_big())?,
    );
    out.extend_from_slice(&section_body);
    Ok(out)
}

/// A bot file with `cert` embedded in its checksummed metadata. The certificate must name
/// this very bot (its content hash, which embedding does not change) and be valid.
pub fn embed_certificate(bytes: &[u8], cert: &Certificate) -> Result<Vec<u8>, BotError> {
    cert.check()
        .map_err(|e| BotError(format!("the certificate: {e}")))?;
    let (component, bot) = read_bot(bytes)?;
    let bot = bot.ok_or_else(|| {
        BotError(format!(
            "the file has no `{BOT_SECTION}` section: only a bot file can carry a certificate"
        ))
    })?;
    let hash = content_hash(&component, Some((&bot.meta, &bot.params)));
    cert.check_names(&hash)
        .map_err(|e| BotError(format!("the certificate does not fit this bot: {e}")))?;
    let meta = BotMeta {
        certificate: Some(Box::new(cert.clone())),
        ..bot.meta
    };
    write_bot(&component, &meta, &bot.params)
}

/// Reads and checks a bot section. `Ok(None)` when the file has none (a plain guest).
/// Returns the component without the section too.
pub fn read_bot(bytes: &[u8]) -> Result<(Vec<u8>, Option<Bot>), BotError> {
    let (component, payload) = split(bytes).map_err(BotError)?;
    let Some(payload) = payload else {
        return Ok((component, None));
    };
    let damaged = |what: &str| BotError(format!("its `{BOT_SECTION}` section is damaged: {what}"));
    if payload.len() < MAGIC.len() + 4 + 4 + 32 || &payload[..8] != MAGIC {
        return Err(damaged(
            "wrong magic or too short (truncated, or another format)",
        ));
    }
    let (body, digest) = payload.split_at(payload.len() - 32);
    let expected = Sha256::new()
        .chain_update(&component)
        .chain_update(body)
        .finalize();
    if expected.as_slice() != digest {
        return Err(BotError(
            "checksum mismatch: the file was damaged or truncated after it was written; \
             use the original file"
                .into(),
        ));
    }
    let mut pos = 8;
    let take_u32 = |pos: &mut usize| -> Result<usize, BotError> {
        let end = pos.checked_add(4).filter(|&e| e <= body.len());
        let end = end.ok_or_else(|| damaged("a length runs past the end"))?;
        let v = u32::from_le_bytes(body[*pos..end].try_into().expect("4 bytes"));
        *pos = end;
        Ok(v as usize)
    };
    let n = take_u32(&mut pos)?;
    let meta_end = pos
        .checked_add(n)
        .filter(|&e| e <= body.len())
        .ok_or_else(|| damaged("metadata runs past the end"))?;
    let meta: BotMeta = serde_json::from_slice(&body[pos..meta_end])
        .map_err(|e| damaged(&format!("metadata is not valid: {e}")))?;
    pos = meta_end;
    let p = take_u32(&mut pos)?;
    if Some(body.len()) != p.checked_mul(4).and_then(|b| b.checked_add(pos)) {
        return Err(damaged("the parameter block has the wrong length"));
    }
    let params = body[pos..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
        .collect();
    Ok((component, Some(Bot { meta, params })))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::{ActionSpace, Head};

    fn meta() -> BotMeta {
        BotMeta {
            game: "matching-pennies".into(),
            player: 1,
            method: "init".into(),
            seed: 7,
            created: now_rfc3339(),
            spec: Spec {
                name: "mlp".into(),
                obs_size: 1,
                action_space: ActionSpace::Discrete { n: 2 },
            },
            layout: Layout::mlp(
                1,
                &[],
                crate::types::Activation::Tanh,
                Head::Categorical { n: 2 },
            ),
            extra: serde_json::Value::Null,
            certificate: None,
        }
    }

    // The smallest component: the header alone.
    const EMPTY_COMPONENT: &[u8] = b"\0asm\x0d\0\x01\0";

    #[test]
    fn round_trip() {
        let file = write_bot(EMPTY_COMPONENT, &meta(), &[1.0, -2.5, 3.25, 0.0]).unwrap();
        let (component, bot) = read_bot(&file).unwrap();
        assert_eq!(component, EMPTY_COMPONENT);
        let bot = bot.unwrap();
        assert_eq!(bot.meta, meta_with_created(&bot.meta.created));
        assert_eq!(bot.params, vec![1.0, -2.5, 3.25, 0.0]);
        // Rewriting replaces the section instead of adding a second one.
        let again = write_bot(&file, &bot.meta, &[9.0]).unwrap();
        assert_eq!(read_bot(&again).unwrap().1.unwrap().params, vec![9.0]);
    }

    fn meta_with_created(c: &str) -> BotMeta {
        BotMeta {
            created: c.to_string(),
            ..meta()
        }
    }

    #[test]
    fn every_flipped_byte_and_truncation_is_refused() {
        let file = write_bot(EMPTY_COMPONENT, &meta(), &[1.0, 2.0]).unwrap();
        for i in 8..file.len() {
            let mut bad = file.clone();
            bad[i] ^= 0x01;
            if let Ok((_, Some(_))) = read_bot(&bad) {
                panic!("flipping byte {i} went unnoticed");
            }
        }
        for cut in 9..file.len() {
            assert!(
                !matches!(read_bot(&file[..cut]), Ok((_, Some(_)))),
                "truncation at {cut} went unnoticed"
            );
        }
    }

    mod properties {
        use super::*;
        use proptest::prelude::*;
        use proptest::test_runner::{Config, RngSeed};

        fn config() -> Config {
            Config {
                cases: 512,
                rng_seed: RngSeed::Fixed(0x05ee_db07),
                failure_persistence: None,
                ..Config::default()
            }
        }

        fn valid() -> Vec<u8> {
            write_bot(EMPTY_COMPONENT, &meta(), &[1.0, -2.0, 0.5]).unwrap()
        }

        proptest! {
            #![proptest_config(config())]

            /// Any bytes after a component header: an answer, never a panic.
            #[test]
            fn arbitrary_sections_never_panic(tail in proptest::collection::vec(any::<u8>(), 0..512)) {
                let mut file = EMPTY_COMPONENT.to_vec();
                file.extend(tail);
                let _ = read_bot(&file);
            }

            /// A valid bot with bytes flipped, cut, or inserted: refused or intact, never a
            /// panic, and never a bot with other parameters.
            #[test]
            fn damaged_bots_never_panic_or_lie(
                edits in proptest::collection::vec((any::<usize>(), any::<u8>(), 0u8..3), 1..8)
            ) {
                let mut file = valid();
                for (at, byte, kind) in edits {
                    if file.is_empty() { break; }
                    let i = at % file.len();
                    match kind {
                        0 => file[i] ^= byte | 1,
                        1 => file.truncate(i),
                        _ => file.insert(i, byte),
                    }
                }
                if let Ok((_, Some(bot))) = read_bot(&file) {
                    prop_assert_eq!(bot.params, vec![1.0, -2.0, 0.5]);
                }
            }

            /// Section lengths near u32::MAX in the payload's own fields.
            #[test]
            fn huge_inner_lengths_are_refused(n in any::<u32>(), p in any::<u32>()) {
                let header = serde_json::to_vec(&meta()).unwrap();
                let mut payload = MAGIC.to_vec();
                payload.extend_from_slice(&n.to_le_bytes());
                payload.extend_from_slice(&header);
                payload.extend_from_slice(&p.to_le_bytes());
                let digest = Sha256::new()
                    .chain_update(EMPTY_COMPONENT)
                    .chain_update(&payload)
                    .finalize();
                payload.extend_from_slice(&digest);
                let mut body = Vec::new();
                write_leb_u32(&mut body, BOT_SECTION.len() as u32);
                body.extend_from_slice(BOT_SECTION.as_bytes());
                body.extend_from_slice(&payload);
                let mut file = EMPTY_COMPONENT.to_vec();
                file.push(0);
                write_leb_u32(&mut file, body.len() as u32);
                file.extend_from_slice(&body);
                let ok = n as usize == header.len() && p == 0;
                prop_assert_eq!(read_bot(&file).is_ok(), ok);
            }
        }
    }
}

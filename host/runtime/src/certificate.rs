//! Certificates as data: what a certified bot's worst case is, what it rests on, and the
//! checks a vendor runs on one (the bot it names, its signature) without candle or rapier.
//!
//! Computing a certificate (playing episodes, running attacks) is `patrol certify`'s job, in
//! `patrol-learn`; re-estimating its value is `patrol verify`'s. This module holds the type
//! both write and read, the bot's content hash it binds, and ed25519 signatures.
//!
//! **What is hashed.** A bot's content hash ([`content_hash`]) is the sha256 of the
//! component without its `patrol-bot` section, its parameters, and its metadata with the
//! certificate left out: so a certificate can be embedded into the very file it names
//! (`patrol certify --embed`) without changing what it names.
//!
//! **What is signed.** The certificate's JSON as [`Certificate::signed_bytes`] writes it:
//! the certificate with `signature` absent, serialised by serde_json in field order (the
//! type holds no maps, so the bytes are a function of the values). A signature proves who
//! issued the certificate; the sha256 of a file alone proves nothing against someone who
//! rewrites both the bot and its certificate.

use ed25519_dalek::{Signature as EdSignature, Signer, SigningKey, Verifier, VerifyingKey};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::bot::BotMeta;

/// The `format` of certificates this version writes and reads.
pub const CERTIFICATE_FORMAT: &str = "patrol-certificate/1";

/// Domain separation of the content hash.
const CONTENT_TAG: &[u8] = b"patrol-content-hash/1\0";

/// A certificate that a bot's value against any opponent is at least `lower_bound` (with
/// the stated confidence and assumption), with the evidence behind it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Certificate {
    /// Always [`CERTIFICATE_FORMAT`].
    pub format: String,
    /// The bot certified.
    pub bot: BoundBot,
    /// Its Nash-equilibrium partner from the same training run, when it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub partner: Option<Partner>,
    /// What the values are: `payoff` (toy games: the bot's expected payoff) or `outcome`
    /// (win 1, draw 0, loss −1).
    pub value_kind: String,
    /// The range `[r0, r1]` one episode's value lies in, from the game's spec.
    pub value_range: [f64; 2],
    /// `V̂`: the bot's mean value against its partner over fresh episodes.
    pub estimate: ValueClaim,
    /// The training run's final maximin/minimax gap from PATROL's value table.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub training_gap: Option<TrainingGap>,
    /// The certified lower bound `V̂ − ε − gap`, when the bot has a bound.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lower_bound: Option<f64>,
    /// What the bound rests on, or why there is none.
    pub basis: String,
    /// Toy games: the bot's exact value against the exact best response (a fact, not an
    /// estimate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exact_worst_case: Option<ExactWorstCase>,
    /// Every attack run against the bot while certifying it.
    #[serde(default)]
    pub audit: Vec<AuditEntry>,
    /// When it was issued, RFC 3339 in UTC.
    pub created: String,
    /// The issuer's ed25519 signature over [`Certificate::signed_bytes`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub signature: Option<CertSignature>,
}

/// The bot a certificate names.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoundBot {
    /// Its [`content_hash`], hex.
    pub content_hash: String,
    /// The game, as a registry description.
    pub game: String,
    /// The side it plays: 1 or 2.
    pub player: u8,
    /// The method and seed from its metadata.
    pub method: String,
    pub seed: u64,
    /// The training run it came from (`patrol train` writes one into both bots).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub run_id: Option<String>,
}

/// The partner a value was estimated against.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Partner {
    pub content_hash: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub run_id: Option<String>,
    /// Whether the partner came from the bot's own training run (same run id, other side).
    pub same_run: bool,
}

/// A Monte-Carlo value with its Hoeffding ε.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValueClaim {
    /// The bot's mean value.
    pub value: f64,
    /// `M`, the episodes behind it.
    pub episodes: u64,
    /// `1 − p`.
    pub confidence: f64,
    /// `(r1 − r0)·sqrt(ln(2/p) / (2M))`.
    pub epsilon: f64,
    /// The seed the episodes were drawn from (disjoint from training's).
    pub seed: u64,
}

/// PATROL's value table at the end of training.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingGap {
    /// `max_i min_j V(π1_i, π2_j)` (player 1's value).
    pub maximin: f64,
    /// `min_j max_i V(π1_i, π2_j)`.
    pub minimax: f64,
    /// `minimax − maximin`, at least 0.
    pub gap: f64,
    /// Each table entry's Hoeffding ε, when the run knew the reward range.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub epsilon: Option<f64>,
    /// Episodes behind each entry.
    pub episodes: u64,
}

/// The exact worst case of a toy-game bot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExactWorstCase {
    /// The bot's value when the opponent plays its exact best response.
    pub value: f64,
    /// That best response, as the game's oracle reports it.
    pub best_response: serde_json::Value,
    /// The game's value at its equilibrium (the best any bot can guarantee).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nash_value: Option<f64>,
}

/// One attack run against the bot, and whether the bound held against it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AuditEntry {
    /// `best-response`, `ppo`, `builtin:adaptive`, a file's sha256...
    pub attack: String,
    /// Environment steps the attack trained for (0 for the exact best response).
    pub budget_steps: u64,
    /// The bot's value under the attack, with its 95% interval.
    pub value: f64,
    pub low: f64,
    pub high: f64,
    /// Whether `high >= lower_bound` (the bound held up to the attack's own uncertainty);
    /// `None` without a bound.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bound_held: Option<bool>,
}

/// An ed25519 signature and the key that made it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CertSignature {
    /// Always `ed25519`.
    pub algorithm: String,
    /// The 32-byte public key, hex.
    pub public_key: String,
    /// The 64-byte signature, hex.
    pub signature: String,
}

/// A certificate that cannot be read, does not match a bot, or fails its signature.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CertificateError(pub String);

impl std::error::Error for CertificateError {}

impl std::fmt::Display for CertificateError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

fn err(msg: impl Into<String>) -> CertificateError {
    CertificateError(msg.into())
}

/// The content hash of a bot (see the module docs), hex. `component` is the component
/// without its `patrol-bot` section; `bot` its metadata and parameters (`None` for a plain
/// guest: the component alone).
pub fn content_hash(component: &[u8], bot: Option<(&BotMeta, &[f32])>) -> String {
    let mut h = Sha256::new();
    h.update(CONTENT_TAG);
    h.update((component.len() as u64).to_le_bytes());
    h.update(component);
    if let Some((meta, params)) = bot {
        let meta = BotMeta {
            certificate: None,
            ..meta.clone()
        };
        let json = serde_json::to_vec(&meta).expect("bot metadata always serialises");
        h.update((json.len() as u64).to_le_bytes());
        h.update(&json);
        h.update((params.len() as u64).to_le_bytes());
        for p in params {
            h.update(p.to_le_bytes());
        }
    }
    hex::encode(h.finalize())
}

impl Certificate {
    /// Reads a certificate from JSON, refusing unknown fields, another format, and values
    /// that cannot be true (a NaN, a range that is not an interval).
    pub fn from_json(text: &str) -> Result<Certificate, CertificateError> {
        let cert: Certificate = serde_json::from_str(text)
            .map_err(|e| err(format!("not a patrol certificate: {e}")))?;
        cert.check()?;
        Ok(cert)
    }

    /// The checks [`Certificate::from_json`] runs.
    pub fn check(&self) -> Result<(), CertificateError> {
        if self.format != CERTIFICATE_FORMAT {
            return Err(err(format!(
                "its format is `{}`; this version reads `{CERTIFICATE_FORMAT}`",
                self.format
            )));
        }
        let [r0, r1] = self.value_range;
        if !(r0.is_finite() && r1.is_finite() && r0 < r1) {
            return Err(err(format!(
                "its value range [{r0}, {r1}] is not an interval"
            )));
        }
        let e = &self.estimate;
        if !(e.value.is_finite() && e.epsilon.is_finite() && e.epsilon >= 0.0) {
            return Err(err("its estimate is not a finite value with ε >= 0"));
        }
        if !(e.confidence > 0.0 && e.confidence < 1.0) || e.episodes == 0 {
            return Err(err(
                "its estimate needs a confidence in (0, 1) and at least one episode",
            ));
        }
        if self.lower_bound.is_some_and(|b| !b.is_finite()) {
            return Err(err("its lower bound is not finite"));
        }
        if self.bot.content_hash.len() != 64 || hex::decode(&self.bot.content_hash).is_err() {
            return Err(err("its bot content hash is not 64 hex digits"));
        }
        Ok(())
    }

    /// The certificate with every number as JSON reads it back: serde_json's float parser
    /// may land one unit in the last place away from the value it printed, and a signature
    /// (or an embedded copy) must survive being written and read. Written and read until
    /// nothing changes (one or two rounds). [`Certificate::sign`] normalises first.
    pub fn normalized(self) -> Certificate {
        let mut cert = self;
        for _ in 0..8 {
            let text = serde_json::to_string(&cert).expect("certificates always serialise");
            match serde_json::from_str::<Certificate>(&text) {
                Ok(back) if back == cert => break,
                Ok(back) => cert = back,
                Err(_) => break,
            }
        }
        cert
    }

    /// The bytes a signature covers: the certificate without its signature, as JSON.
    pub fn signed_bytes(&self) -> Vec<u8> {
        let unsigned = Certificate {
            signature: None,
            ..self.clone()
        };
        serde_json::to_vec(&unsigned).expect("certificates always serialise")
    }

    /// Signs the certificate with a 32-byte ed25519 secret key (replacing any signature),
    /// after [`Certificate::normalized`], so the signature holds for the certificate as read
    /// back from its file.
    pub fn sign(&mut self, secret_key: &[u8; 32]) {
        *self = std::mem::replace(self, placeholder()).normalized();
        let key = SigningKey::from_bytes(secret_key);
        let sig = key.sign(&self.signed_bytes());
        self.signature = Some(CertSignature {
            algorithm: "ed25519".into(),
            public_key: hex::encode(key.verifying_key().to_bytes()),
            signature: hex::encode(sig.to_bytes()),
        });
    }

    /// Checks the signature against the issuer's 32-byte public key: the certificate must be
    /// signed, by that key, over exactly these contents.
    pub fn verify_signature(&self, public_key: &[u8; 32]) -> Result<(), CertificateError> {
        let sig = self
            .signature
            .as_ref()
            .ok_or_else(|| err("the certificate is not signed"))?;
        if sig.algorithm != "ed25519" {
            return Err(err(format!(
                "its signature algorithm is `{}`, not ed25519",
                sig.algorithm
            )));
        }
        if sig.public_key != hex::encode(public_key) {
            return Err(err(format!(
                "it was signed by key {}, not by the key given ({})",
                sig.public_key,
                hex::encode(public_key)
            )));
        }
        let key = VerifyingKey::from_bytes(public_key)
            .map_err(|_| err("the public key is not a valid ed25519 key"))?;
        let bytes: [u8; 64] = hex::decode(&sig.signature)
            .ok()
            .and_then(|b| b.try_into().ok())
            .ok_or_else(|| err("its signature is not 64 bytes of hex"))?;
        key.verify(&self.signed_bytes(), &EdSignature::from_bytes(&bytes))
            .map_err(|_| err("its signature does not match its contents (it was altered)"))
    }

    /// Checks that the certificate names the bot with this content hash.
    pub fn check_names(&self, content_hash: &str) -> Result<(), CertificateError> {
        if self.bot.content_hash != content_hash {
            return Err(err(format!(
                "it certifies the bot with content hash {}, but this bot's is {content_hash} \
                 (another bot, or this one was altered)",
                self.bot.content_hash
            )));
        }
        Ok(())
    }
}

/// A throwaway value for `mem::replace`.
fn placeholder() -> Certificate {
    Certificate {
        format: String::new(),
        bot: BoundBot {
            content_hash: String::new(),
            game: String::new(),
            player: 0,
            method: String::new(),
            seed: 0,
            run_id: None,
        },
        partner: None,
        value_kind: String::new(),
        value_range: [0.0, 0.0],
        estimate: ValueClaim {
            value: 0.0,
            episodes: 0,
            confidence: 0.0,
            epsilon: 0.0,
            seed: 0,
        },
        training_gap: None,
        lower_bound: None,
        basis: String::new(),
        exact_worst_case: None,
        audit: Vec::new(),
        created: String::new(),
        signature: None,
    }
}

/// The public key of a 32-byte ed25519 secret key.
pub fn public_key_of(secret_key: &[u8; 32]) -> [u8; 32] {
    SigningKey::from_bytes(secret_key)
        .verifying_key()
        .to_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cert() -> Certificate {
        Certificate {
            format: CERTIFICATE_FORMAT.into(),
            bot: BoundBot {
                content_hash: "ab".repeat(32),
                game: "matching-pennies".into(),
                player: 1,
                method: "patrol".into(),
                seed: 3,
                run_id: Some("r".into()),
            },
            partner: None,
            value_kind: "payoff".into(),
            value_range: [-1.0, 1.0],
            estimate: ValueClaim {
                value: 0.01,
                episodes: 1000,
                confidence: 0.95,
                epsilon: 0.086,
                seed: 9,
            },
            training_gap: None,
            lower_bound: Some(-0.1),
            basis: "test".into(),
            exact_worst_case: None,
            audit: vec![],
            created: "2026-12-17T00:00:00Z".into(),
            signature: None,
        }
    }

    #[test]
    fn signatures_bind_the_contents_and_the_key() {
        let secret = [7u8; 32];
        let public = public_key_of(&secret);
        let mut c = cert();
        assert!(c.verify_signature(&public).is_err(), "unsigned");
        c.sign(&secret);
        c.verify_signature(&public).unwrap();
        // Round trip through JSON keeps it valid.
        let again = Certificate::from_json(&serde_json::to_string(&c).unwrap()).unwrap();
        again.verify_signature(&public).unwrap();
        // Another key is refused; so is any change to the contents.
        assert!(c.verify_signature(&public_key_of(&[8u8; 32])).is_err());
        let mut altered = c.clone();
        altered.lower_bound = Some(0.5);
        assert!(altered.verify_signature(&public).is_err());
    }

    #[test]
    fn a_signed_certificate_survives_being_written_and_read() {
        // Values whose printed shortest form serde_json's default parser may not read back
        // exactly; after normalising, every one round-trips and the signature holds.
        let secret = [3u8; 32];
        let public = public_key_of(&secret);
        let mut x = 0.123_456_789_012_345_67f64;
        for i in 0..2000 {
            x = (x * 3.718_281_828_459_045 + 0.1).fract();
            let mut c = cert();
            c.estimate.value = x - 0.5;
            c.estimate.epsilon = x * 1e-3;
            c.lower_bound = Some(x - 0.5 - x * 1e-3 - 1e-7 * f64::from(i));
            c.sign(&secret);
            let back = Certificate::from_json(&serde_json::to_string(&c).unwrap()).unwrap();
            assert_eq!(back, c, "round {i}");
            back.verify_signature(&public).unwrap();
        }
    }

    #[test]
    fn malformed_certificates_are_refused() {
        assert!(Certificate::from_json("{}").is_err());
        assert!(Certificate::from_json("[1,2]").is_err());
        let mut c = cert();
        c.value_range = [1.0, -1.0];
        assert!(Certificate::from_json(&serde_json::to_string(&c).unwrap()).is_err());
        let mut v = serde_json::to_value(cert()).unwrap();
        v["surprise"] = serde_json::json!(1);
        assert!(Certificate::from_json(&v.to_string()).is_err());
        let mut c = cert();
        c.format = "other/9".into();
        assert!(Certificate::from_json(&serde_json::to_string(&c).unwrap()).is_err());
    }
}

//! Checkpoints of a training run: the policy (layout and parameters, normaliser included),
//! the critic, both Adam states (m, v, step), the running observation statistics, the
//! learner's generator (ChaCha8 seed, stream and word position) and its iteration count, as
//! JSON. Floats are stored as their bit patterns (`u32`/`u64`), so a resumed run equals the
//! uninterrupted one bit for bit (decimal round trips of f32 are not guaranteed by every
//! reader).

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use patrol_runtime::Layout;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::learner::{Learner, RunningMeanStd};
use crate::net::{Adam, NetLayout};

/// The format's version; a different one is refused.
pub const CHECKPOINT_VERSION: u32 = 1;

/// Everything a [`Learner`] needs to continue exactly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    pub version: u32,
    pub layout: Layout,
    #[serde(with = "f32_bits")]
    pub params: Vec<f32>,
    pub critic_layout: Layout,
    #[serde(with = "f32_bits")]
    pub critic: Vec<f32>,
    pub actor_adam: Adam,
    pub critic_adam: Adam,
    pub obs_rms: Option<RunningMeanStd>,
    pub rng: RngState,
    pub iteration: u64,
    pub total_samples: u64,
}

/// A ChaCha8 generator's position.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RngState {
    pub seed: [u8; 32],
    pub stream: u64,
    /// The 128-bit word position as (high, low) halves.
    pub word_pos: [u64; 2],
}

impl RngState {
    pub fn of(rng: &ChaCha8Rng) -> Self {
        let w = rng.get_word_pos();
        RngState {
            seed: rng.get_seed(),
            stream: rng.get_stream(),
            word_pos: [(w >> 64) as u64, w as u64],
        }
    }

    pub fn restore(&self) -> ChaCha8Rng {
        use rand::SeedableRng;
        let mut r = ChaCha8Rng::from_seed(self.seed);
        r.set_stream(self.stream);
        r.set_word_pos((u128::from(self.word_pos[0]) << 64) | u128::from(self.word_pos[1]));
        r
    }
}

impl Learner {
    /// A snapshot of the run.
    pub fn checkpoint(&self) -> Checkpoint {
        Checkpoint {
            version: CHECKPOINT_VERSION,
            layout: self.layout.clone(),
            params: self.actor.clone(),
            critic_layout: self.critic_layout.clone(),
            critic: self.critic.clone(),
            actor_adam: self.actor_adam.clone(),
            critic_adam: self.critic_adam.clone(),
            obs_rms: self.obs_rms.clone(),
            rng: RngState::of(&self.rng),
            iteration: self.iteration,
            total_samples: self.total_samples,
        }
    }

    /// Continues a run from a snapshot.
    pub fn from_checkpoint(c: Checkpoint) -> Result<Self> {
        if c.version != CHECKPOINT_VERSION {
            return Err(anyhow!(
                "checkpoint format {} is not supported (this build reads {CHECKPOINT_VERSION})",
                c.version
            ));
        }
        let actor_net = NetLayout::new(&c.layout);
        let critic_net = NetLayout::new(&c.critic_layout);
        let ok = c.params.len() == actor_net.total
            && c.critic.len() == critic_net.total
            && c.actor_adam.m.len() == actor_net.total
            && c.actor_adam.v.len() == actor_net.total
            && c.critic_adam.m.len() == critic_net.total
            && c.critic_adam.v.len() == critic_net.total;
        if !ok {
            return Err(anyhow!(
                "the checkpoint is inconsistent: its vectors do not fit its layouts"
            ));
        }
        Ok(Learner {
            layout: c.layout,
            actor_net,
            actor: c.params,
            critic_layout: c.critic_layout,
            critic_net,
            critic: c.critic,
            actor_adam: c.actor_adam,
            critic_adam: c.critic_adam,
            obs_rms: c.obs_rms,
            rng: c.rng.restore(),
            iteration: c.iteration,
            total_samples: c.total_samples,
        })
    }

    /// Writes the checkpoint as JSON. The file is written beside `path` and renamed over it,
    /// so a crash mid-write leaves the previous checkpoint whole.
    pub fn save(&self, path: &Path) -> Result<()> {
        let s = serde_json::to_string(&self.checkpoint())?;
        crate::output::write_atomic(path, s.as_bytes())
    }

    /// Reads a checkpoint written by [`Learner::save`].
    pub fn load(path: &Path) -> Result<Self> {
        let s =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let c: Checkpoint = serde_json::from_str(&s)
            .with_context(|| format!("{} is not a patrol checkpoint", path.display()))?;
        Self::from_checkpoint(c)
    }
}

/// Serde for `Vec<f32>` as bit patterns.
pub mod f32_bits {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &[f32], s: S) -> Result<S::Ok, S::Error> {
        v.iter()
            .map(|x| x.to_bits())
            .collect::<Vec<u32>>()
            .serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f32>, D::Error> {
        Ok(Vec::<u32>::deserialize(d)?
            .into_iter()
            .map(f32::from_bits)
            .collect())
    }
}

/// Serde for `Vec<f64>` as bit patterns.
pub mod f64_bits {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
        v.iter()
            .map(|x| x.to_bits())
            .collect::<Vec<u64>>()
            .serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        Ok(Vec::<u64>::deserialize(d)?
            .into_iter()
            .map(f64::from_bits)
            .collect())
    }
}

/// Serde for one `f64` as its bit pattern.
pub mod f64_bit {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        v.to_bits().serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(f64::from_bits(u64::deserialize(d)?))
    }
}

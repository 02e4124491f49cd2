//! Synchronous advantage actor-critic (A2C), the self-play-VB baseline's learner.
//!
//! The paper's self-play-VB uses A3C (asynchronous workers updating shared parameters).
//! A2C is its honest one-machine equivalent: the same loss (`-A log π + vf · value loss -
//! ent · entropy`, advantages from n-step returns), with the workers' experience gathered
//! synchronously into one batch and one gradient step per batch. That removes A3C's
//! nondeterministic lock-free updates, so runs replay from their seed. The rollouts, critic,
//! gradient clipping and optimiser are PPO's ([`crate::ppo`]); only the objective differs
//! (one epoch, one minibatch, no ratio clipping, no value clipping).

use serde::{Deserialize, Serialize};

/// A2C's hyperparameters. Defaults follow Stable-Baselines3's A2C (lr 7e-4, 5 steps per
/// environment, GAE lambda 1 = plain n-step returns, vf 0.5, entropy 0, grad-norm 0.5, no
/// advantage normalisation), with Adam (eps 1e-5) in place of RMSprop so that A2C and PPO
/// share one optimiser implementation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
// A misspelt setting in a config file is an error, not silently the default.
#[serde(default, deny_unknown_fields)]
pub struct A2cConfig {
    pub envs: usize,
    pub steps_per_env: usize,
    pub learning_rate: f64,
    pub gamma: f64,
    pub gae_lambda: f64,
    pub ent_coef: f64,
    pub vf_coef: f64,
    pub max_grad_norm: f64,
    pub norm_adv: bool,
    pub adam_eps: f64,
    /// Worker threads; `None` uses rayon's current pool.
    pub threads: Option<usize>,
}

impl A2cConfig {
    /// Refuses settings A2C cannot run with, naming the field and its range.
    pub fn check(&self) -> anyhow::Result<()> {
        let mut c = crate::ppo::Checks::new("a2c");
        c.at_least_one("envs", self.envs);
        c.at_least_one("steps_per_env", self.steps_per_env);
        c.batch(self.envs, self.steps_per_env);
        c.positive("learning_rate", self.learning_rate);
        c.unit("gamma", self.gamma);
        c.unit("gae_lambda", self.gae_lambda);
        c.non_negative("ent_coef", self.ent_coef);
        c.non_negative("vf_coef", self.vf_coef);
        c.positive_or_inf("max_grad_norm", self.max_grad_norm);
        c.positive("adam_eps", self.adam_eps);
        c.threads(self.threads);
        c.done()
    }
}

impl Default for A2cConfig {
    fn default() -> Self {
        A2cConfig {
            envs: 8,
            steps_per_env: 5,
            learning_rate: 7e-4,
            gamma: 0.99,
            gae_lambda: 1.0,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            norm_adv: false,
            adam_eps: 1e-5,
            threads: None,
        }
    }
}

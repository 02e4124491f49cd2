//! # patrol-spaces
//!
//! What a player may do and what it did: [`ActionSpace`] and [`Action`], the one definition
//! the games (`patrol-games`) and the sandbox (`patrol-runtime`) share. Both mirror the WIT
//! contract's `action-space` and `action` (`wit/policy.wit`) as plain serde data, so a game's
//! spec and a guest's spec compare directly, and both print the same JSON:
//! `{"discrete":{"n":2}}`, `{"box":{"low":[-1.0],"high":[1.0]}}`, `{"discrete":1}`,
//! `{"box":[0.5]}`.
//!
//! Nothing here trusts its input: the fields are public and deserialisable, so every check
//! ([`ActionSpace::problem`], [`ActionSpace::checked`]) works on a space that is not a valid
//! one and says why instead of panicking.

use serde::{Deserialize, Serialize};

/// The actions a player may take.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ActionSpace {
    /// `n` actions, numbered `0..n`.
    Discrete { n: u32 },
    /// A vector `a` with `low[i] <= a[i] <= high[i]`.
    Box { low: Vec<f32>, high: Vec<f32> },
}

/// One player's action.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Action {
    Discrete(u32),
    Box(Vec<f32>),
}

impl ActionSpace {
    /// A box with the same bounds in every dimension, for a dimension fixed in code. A
    /// dimension that comes from input goes through
    /// [`try_uniform_box`](Self::try_uniform_box), which refuses one too large to allocate.
    pub fn uniform_box(dim: usize, low: f32, high: f32) -> Self {
        ActionSpace::Box {
            low: vec![low; dim],
            high: vec![high; dim],
        }
    }

    /// A box with the same bounds in every dimension, checked first: `dim` at most
    /// `max_dim`, `low` and `high` finite with `low <= high`.
    pub fn try_uniform_box(
        dim: usize,
        low: f32,
        high: f32,
        max_dim: usize,
    ) -> Result<Self, String> {
        if dim > max_dim {
            return Err(format!(
                "a box action space of dimension {dim} is larger than the limit of {max_dim}"
            ));
        }
        if !(low.is_finite() && high.is_finite() && low <= high) {
            return Err(format!(
                "a box action space needs finite bounds with low <= high, not [{low}, {high}]"
            ));
        }
        Ok(Self::uniform_box(dim, low, high))
    }

    /// The number of discrete actions, or the box's dimension.
    pub fn size(&self) -> usize {
        match self {
            ActionSpace::Discrete { n } => *n as usize,
            ActionSpace::Box { low, .. } => low.len(),
        }
    }

    /// Why this space is unusable, if it is: no actions, more than `max_len` of them or
    /// dimensions, or a box whose bounds are not finite with `low <= high` in every dimension.
    pub fn problem(&self, max_len: usize) -> Option<String> {
        match self {
            ActionSpace::Discrete { n } if *n == 0 => Some("a discrete space of 0 actions".into()),
            ActionSpace::Discrete { n } if *n as usize > max_len => Some(format!(
                "{n} discrete actions, more than the limit of {max_len}"
            )),
            ActionSpace::Discrete { .. } => None,
            ActionSpace::Box { low, high } => {
                if low.is_empty() {
                    Some("a box of dimension 0".into())
                } else if low.len() != high.len() {
                    Some(format!(
                        "a box whose low has {} values and high {}",
                        low.len(),
                        high.len()
                    ))
                } else if low.len() > max_len {
                    Some(format!(
                        "a box of dimension {}, more than the limit of {max_len}",
                        low.len()
                    ))
                } else if low
                    .iter()
                    .zip(high)
                    .any(|(l, h)| !l.is_finite() || !h.is_finite() || l > h)
                {
                    Some("a box with a bound that is not finite or with low > high".into())
                } else {
                    None
                }
            }
        }
    }

    /// Checks an action against this space and returns it ready to apply: a box action is
    /// clipped into the box, a discrete one is checked for range. The error says what was
    /// wrong.
    pub fn checked(&self, action: &Action) -> Result<Action, String> {
        match (self, action) {
            (ActionSpace::Discrete { n }, Action::Discrete(a)) => {
                if *a < *n {
                    Ok(Action::Discrete(*a))
                } else {
                    Err(format!("discrete action {a} is out of range 0..{n}"))
                }
            }
            (ActionSpace::Box { low, high }, Action::Box(v)) => {
                check_box(low, high, v)?;
                Ok(Action::Box(clipped(low, high, v).collect()))
            }
            (ActionSpace::Discrete { n }, Action::Box(_)) => Err(format!(
                "got a box action, the game expects a discrete action in 0..{n}"
            )),
            (ActionSpace::Box { low, .. }, Action::Discrete(_)) => Err(format!(
                "got a discrete action, the game expects a box action of {} values",
                low.len()
            )),
        }
    }

    /// [`Self::checked`] for a box space, with the clipped values appended to `out` instead of
    /// returned (no allocation once `out` has room). Any other action or space is refused,
    /// with `checked`'s reason.
    pub fn append_checked_box(&self, action: &Action, out: &mut Vec<f32>) -> Result<(), String> {
        match (self, action) {
            (ActionSpace::Box { low, high }, Action::Box(v)) => {
                check_box(low, high, v)?;
                out.extend(clipped(low, high, v));
                Ok(())
            }
            (ActionSpace::Discrete { .. }, Action::Discrete(_)) => {
                Err("a discrete action has no box values to append".into())
            }
            _ => self.checked(action).map(|_| ()),
        }
    }
}

/// Why `v` is not an action of the box `low..=high`, if it is not.
fn check_box(low: &[f32], high: &[f32], v: &[f32]) -> Result<(), String> {
    // A box that is not one would make `clamp` panic: it is refused instead.
    if let Some(i) = (0..low.len().max(high.len()))
        .find(|&i| !matches!((low.get(i), high.get(i)), (Some(lo), Some(hi)) if lo <= hi))
    {
        return Err(format!(
            "the game's action space is not a box: dimension {i} has bounds {:?} and {:?} (low \
             and high need the same length and low <= high)",
            low.get(i),
            high.get(i)
        ));
    }
    if v.len() != low.len() {
        return Err(format!(
            "box action has {} values, the game expects {}",
            v.len(),
            low.len()
        ));
    }
    if let Some(i) = v.iter().position(|x| x.is_nan()) {
        return Err(format!("box action value {i} is NaN"));
    }
    Ok(())
}

/// `v` clipped into the box (after [`check_box`]).
fn clipped<'a>(low: &'a [f32], high: &'a [f32], v: &'a [f32]) -> impl Iterator<Item = f32> + 'a {
    v.iter()
        .zip(low.iter().zip(high))
        .map(|(x, (lo, hi))| x.clamp(*lo, *hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_json_is_the_contracts_shape() {
        let s = serde_json::to_string(&ActionSpace::Discrete { n: 2 }).unwrap();
        assert_eq!(s, r#"{"discrete":{"n":2}}"#);
        let s = serde_json::to_string(&ActionSpace::uniform_box(1, -1.0, 1.0)).unwrap();
        assert_eq!(s, r#"{"box":{"low":[-1.0],"high":[1.0]}}"#);
        assert_eq!(
            serde_json::to_string(&Action::Discrete(1)).unwrap(),
            r#"{"discrete":1}"#
        );
        assert_eq!(
            serde_json::to_string(&Action::Box(vec![0.5])).unwrap(),
            r#"{"box":[0.5]}"#
        );
    }

    #[test]
    fn checks_clip_refuse_and_never_panic() {
        let b = ActionSpace::uniform_box(2, -1.0, 1.0);
        assert_eq!(
            b.checked(&Action::Box(vec![3.0, -0.5])),
            Ok(Action::Box(vec![1.0, -0.5]))
        );
        assert!(
            b.checked(&Action::Box(vec![f32::NAN, 0.0]))
                .unwrap_err()
                .contains("NaN")
        );
        assert!(
            b.checked(&Action::Box(vec![0.0]))
                .unwrap_err()
                .contains("1 values")
        );
        assert!(b.checked(&Action::Discrete(0)).is_err());
        let d = ActionSpace::Discrete { n: 3 };
        assert_eq!(d.checked(&Action::Discrete(2)), Ok(Action::Discrete(2)));
        assert!(
            d.checked(&Action::Discrete(3))
                .unwrap_err()
                .contains("out of range")
        );
        let broken = ActionSpace::Box {
            low: vec![1.0],
            high: vec![],
        };
        assert!(
            broken
                .checked(&Action::Box(vec![0.0]))
                .unwrap_err()
                .contains("not a box")
        );
        assert!(broken.problem(10).is_some());
        assert!(d.problem(2).unwrap().contains("limit of 2"));
        assert!(ActionSpace::try_uniform_box(11, -1.0, 1.0, 10).is_err());
        assert!(ActionSpace::try_uniform_box(2, 1.0, f32::NAN, 10).is_err());
    }
}

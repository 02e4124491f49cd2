//! The learning logic of `adaptive`, kept free of the bindings so that it runs (and is tested)
//! natively: [`FictitiousPlay`] for a discrete side, [`Evolution`] for a box.
//!
//! Every table is allocated by `new` (that is, by `fit`) and never grows afterwards; nothing
//! here panics on any reward (non-finite ones are ignored) or any call order.

/// The most discrete actions `fit` accepts: the payoff table holds `n * BUCKETS` cells.
pub const MAX_ACTIONS: u32 = 4096;
/// Opponent buckets: discrete opponent actions `0..BUCKETS` have one each; everything else
/// (a hidden action, a box action, a larger index) shares bucket 0.
pub const BUCKETS: usize = 64;
/// Episodes each of the incumbent and the candidate play per block of [`Evolution`].
pub const K: u32 = 8;
/// How many standard errors apart the two mean returns must be to end a round early.
pub const Z: f64 = 2.0;
/// The most blocks (of `K` episodes per point) in a round.
pub const MAX_BLOCKS: u32 = 128;
/// The incumbent's pooled returns are halved in weight when they reach this many episodes.
pub const POOL_MAX: f64 = 4096.0;
/// The initial step size of [`Evolution`], as a fraction of each dimension's width.
pub const SIGMA_INIT: f64 = 0.25;
/// The step size's bounds, as fractions of each dimension's width.
pub const SIGMA_MIN: f64 = 1e-4;
pub const SIGMA_MAX: f64 = 0.5;
/// The step size's factors after an accepted / a rejected candidate (a 1/5th-success rule:
/// `1.5^p * 0.9^(1-p) = 1` at a success rate `p` of about 0.21).
pub const SIGMA_UP: f64 = 1.5;
pub const SIGMA_DOWN: f64 = 0.9;

/// SplitMix64: advances the state and returns the next 64 random bits.
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Uniform in `[0, 1)`, 53 random bits.
pub fn uniform(rng: &mut u64) -> f64 {
    (splitmix64(rng) >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Uniform in `0..n` (`n >= 1`), by a multiply-high (bias below 2^-32 for `n <= 2^32`).
pub fn below(rng: &mut u64, n: u32) -> u32 {
    ((u128::from(splitmix64(rng)) * u128::from(n)) >> 64) as u32
}

/// A standard normal deviate, by Box–Muller (one of the pair; the other is dropped).
pub fn normal(rng: &mut u64) -> f64 {
    let u1 = 1.0 - uniform(rng); // (0, 1]: ln is finite
    let u2 = uniform(rng);
    libm::sqrt(-2.0 * libm::log(u1)) * libm::cos(core::f64::consts::TAU * u2)
}

/// Fictitious play against the opponent's empirical action frequencies, over a payoff table
/// `R̂[a][b]` learned from the rewards (the mean reward of own action `a` against opponent
/// bucket `b`).
///
/// Each step it explores uniformly with probability `eps_t = min(1, 2 / sqrt(t + 1))` (`t`
/// the steps since `new`), else plays `argmax_a Σ_b seen(b) · R̂[a][b]` (lowest index on ties).
/// A cell never tried counts optimistically as `r_max + 1 + (r_max - r_min)` (the extremes of
/// the rewards credited so far), so every action is tried against the buckets that occur,
/// while a bucket seen once does not lock play onto its untried cells.
pub struct FictitiousPlay {
    n: u32,
    /// `mean[a * BUCKETS + b]`: the mean reward credited to `(a, b)`.
    mean: Vec<f64>,
    /// `tries[a * BUCKETS + b]`: how many rewards `mean` averages (saturating).
    tries: Vec<u32>,
    /// How often each opponent bucket occurred (saturating); `BUCKETS` entries.
    seen: Vec<u64>,
    /// Bit `b`: bucket `b` occurred at least once.
    active: u64,
    /// The range of the rewards credited so far, if any.
    range: Option<(f64, f64)>,
    /// Steps since `new`.
    t: u64,
    /// The action `act` returned and `observe` has not credited yet.
    played: Option<u32>,
}

impl FictitiousPlay {
    /// A learner over `n` actions; `n` is clamped into `1..=MAX_ACTIONS` (`fit` refuses the
    /// rest first).
    pub fn new(n: u32) -> Self {
        let n = n.clamp(1, MAX_ACTIONS);
        let cells = n as usize * BUCKETS;
        FictitiousPlay {
            n,
            mean: vec![0.0; cells],
            tries: vec![0; cells],
            seen: vec![0; BUCKETS],
            active: 0,
            range: None,
            t: 0,
            played: None,
        }
    }

    /// The exploration probability of the next step.
    pub fn epsilon(&self) -> f64 {
        (2.0 / libm::sqrt(self.t as f64 + 1.0)).min(1.0)
    }

    /// Chooses (and remembers) the next action.
    pub fn act(&mut self, rng: &mut u64) -> u32 {
        let a = if uniform(rng) < self.epsilon() {
            below(rng, self.n)
        } else {
            self.greedy()
        };
        self.t = self.t.saturating_add(1);
        self.played = Some(a);
        a
    }

    /// Forgets the action not yet credited (a new episode starts).
    pub fn new_episode(&mut self) {
        self.played = None;
    }

    /// Credits `reward` to the action last played and the opponent's `bucket` (out of range:
    /// bucket 0), and counts the bucket. A non-finite reward only counts the bucket.
    pub fn observe(&mut self, reward: f32, bucket: usize) {
        let b = if bucket < BUCKETS { bucket } else { 0 };
        if let Some(seen) = self.seen.get_mut(b) {
            *seen = seen.saturating_add(1);
        }
        self.active |= 1 << b;
        let Some(a) = self.played.take() else {
            return;
        };
        if !reward.is_finite() {
            return;
        }
        let r = f64::from(reward);
        let i = a as usize * BUCKETS + b;
        let (Some(tries), Some(mean)) = (self.tries.get_mut(i), self.mean.get_mut(i)) else {
            return;
        };
        *tries = tries.saturating_add(1);
        *mean += (r - *mean) / f64::from(*tries);
        self.range = Some(match self.range {
            None => (r, r),
            Some((lo, hi)) => (lo.min(r), hi.max(r)),
        });
    }

    /// The value an untried cell counts as.
    fn optimistic(&self) -> f64 {
        match self.range {
            None => 0.0,
            Some((lo, hi)) => hi + 1.0 + (hi - lo),
        }
    }

    /// `Σ_b seen(b) · R̂[a][b]`: the expected reward of `a` against the empirical opponent,
    /// times the number of steps observed.
    pub fn value(&self, a: u32) -> f64 {
        let optimistic = self.optimistic();
        let row = a as usize * BUCKETS;
        let mut v = 0.0;
        let mut mask = self.active;
        while mask != 0 {
            let b = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            let r = match self.tries.get(row + b) {
                Some(0) | None => optimistic,
                Some(_) => self.mean.get(row + b).copied().unwrap_or(optimistic),
            };
            v += self.seen.get(b).copied().unwrap_or(0) as f64 * r;
        }
        v
    }

    /// The best response to the empirical opponent (lowest index on ties).
    pub fn greedy(&self) -> u32 {
        let mut best = 0;
        let mut best_v = self.value(0);
        for a in 1..self.n {
            let v = self.value(a);
            if v > best_v {
                best = a;
                best_v = v;
            }
        }
        best
    }
}

/// A running mean and variance (Welford), with fractional weights so that it can forget.
#[derive(Clone, Copy, Default)]
struct Stats {
    n: f64,
    mean: f64,
    m2: f64,
}

impl Stats {
    fn push(&mut self, x: f64) {
        self.n += 1.0;
        let d = x - self.mean;
        self.mean += d / self.n;
        self.m2 += d * (x - self.mean);
    }

    /// The variance of the mean (infinite below two samples).
    fn var_of_mean(&self) -> f64 {
        if self.n < 2.0 {
            f64::INFINITY
        } else {
            (self.m2 / (self.n - 1.0)).max(0.0) / self.n
        }
    }

    /// Halves the weight of everything seen so far (the mean stays).
    fn halve(&mut self) {
        self.n *= 0.5;
        self.m2 *= 0.5;
    }
}

/// A (1+1) evolution strategy over one constant point of a box, played every step of an
/// episode.
///
/// Rounds alternate the incumbent `μ` (even episodes) and a candidate `clip(μ + σ · N(0, I))`
/// (odd episodes), in blocks of `K` episodes each; an episode's return is the sum of its
/// rewards until `done`. After each block the round ends if the two mean returns differ by
/// more than `Z` standard errors, or after `MAX_BLOCKS` blocks; then the candidate replaces
/// the incumbent if its mean return is higher (`σ *= 1.5`), else `σ *= 0.9`; `σ` stays within
/// `[1e-4, 0.5]` of each dimension's width.
///
/// Against a noisy opponent: the incumbent is re-measured in every block, with fresh
/// episodes, so one lucky round does not keep it (the episodes that won it the place are
/// dropped when it is accepted), and its mean pools these re-measurements while it stays
/// incumbent (forgetting half of them whenever they reach `POOL_MAX`, for an opponent that
/// drifts). Extending a round until the difference is significant keeps noise from passing
/// for progress, which would otherwise inflate `σ` through the 1/5th rule.
pub struct Evolution {
    low: Vec<f32>,
    high: Vec<f32>,
    mu: Vec<f32>,
    candidate: Vec<f32>,
    /// `σ` as a fraction of each dimension's width.
    scale: f64,
    /// Whether this round's candidate has been drawn.
    drawn: bool,
    /// The episode within the block, `0..2 K`: even ones play `mu`, odd ones `candidate`.
    episode: u32,
    /// Blocks finished this round.
    blocks: u32,
    /// The returns of the incumbent (since it was accepted) and of this round's candidate.
    incumbent_returns: Stats,
    candidate_returns: Stats,
    /// The return of the current episode so far.
    ret: f64,
    rounds: u64,
    accepted: u64,
}

impl Evolution {
    /// A learner over the box `[low, high]`, starting at its centre; the bounds are checked
    /// by `fit` (finite, `low <= high`, equal lengths; extra entries of the longer are
    /// ignored).
    pub fn new(low: &[f32], high: &[f32]) -> Self {
        let d = low.len().min(high.len());
        let (low, high) = (low[..d].to_vec(), high[..d].to_vec());
        let mu: Vec<f32> = low
            .iter()
            .zip(&high)
            .map(|(&lo, &hi)| into_box(0.5 * (f64::from(lo) + f64::from(hi)), lo, hi))
            .collect();
        Evolution {
            candidate: mu.clone(),
            mu,
            low,
            high,
            scale: SIGMA_INIT,
            drawn: false,
            episode: 0,
            blocks: 0,
            incumbent_returns: Stats::default(),
            candidate_returns: Stats::default(),
            ret: 0.0,
            rounds: 0,
            accepted: 0,
        }
    }

    /// The incumbent.
    #[cfg(test)]
    pub fn incumbent(&self) -> &[f32] {
        &self.mu
    }

    /// `σ` as a fraction of each dimension's width.
    #[cfg(test)]
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// Rounds finished, and how many of them accepted their candidate.
    #[cfg(test)]
    pub fn rounds(&self) -> (u64, u64) {
        (self.rounds, self.accepted)
    }

    /// The point to play this step (drawing the round's candidate on its first step).
    pub fn act(&mut self, rng: &mut u64) -> &[f32] {
        if !self.drawn {
            self.draw(rng);
        }
        if self.episode.is_multiple_of(2) {
            &self.mu
        } else {
            &self.candidate
        }
    }

    /// A new episode starts: the return of one left unfinished (no `done`) is dropped.
    pub fn new_episode(&mut self) {
        self.ret = 0.0;
    }

    /// Adds a step's reward (ignored if not finite); `done` ends the episode and credits its
    /// return to the point it played.
    pub fn observe(&mut self, reward: f32, done: bool) {
        if reward.is_finite() {
            self.ret += f64::from(reward);
        }
        if !done {
            return;
        }
        let ret = core::mem::take(&mut self.ret);
        if self.episode.is_multiple_of(2) {
            self.incumbent_returns.push(ret);
            if self.incumbent_returns.n >= POOL_MAX {
                self.incumbent_returns.halve();
            }
        } else {
            self.candidate_returns.push(ret);
        }
        self.episode += 1;
        if self.episode >= 2 * K {
            self.episode = 0;
            self.blocks += 1;
            self.end_block();
        }
    }

    fn end_block(&mut self) {
        let (inc, cand) = (self.incumbent_returns, self.candidate_returns);
        let diff = cand.mean - inc.mean;
        let se = libm::sqrt(inc.var_of_mean() + cand.var_of_mean());
        // Deterministic returns (`se` 0) will not tell more with more episodes.
        let decided = diff.abs() > Z * se || se == 0.0;
        if !decided && self.blocks < MAX_BLOCKS {
            return;
        }
        if cand.mean > inc.mean {
            self.mu.copy_from_slice(&self.candidate);
            // The candidate's episodes won it the place: measure it afresh.
            self.incumbent_returns = Stats::default();
            self.scale *= SIGMA_UP;
            self.accepted += 1;
        } else {
            self.scale *= SIGMA_DOWN;
        }
        self.scale = self.scale.clamp(SIGMA_MIN, SIGMA_MAX);
        self.candidate_returns = Stats::default();
        self.rounds += 1;
        self.blocks = 0;
        self.drawn = false;
    }

    fn draw(&mut self, rng: &mut u64) {
        for (i, c) in self.candidate.iter_mut().enumerate() {
            let (lo, hi) = (self.low[i], self.high[i]);
            let width = f64::from(hi) - f64::from(lo);
            let step = self.scale * width * normal(rng);
            *c = into_box(f64::from(self.mu[i]) + step, lo, hi);
        }
        self.drawn = true;
    }
}

/// `x` as an `f32` in `[lo, hi]` (`lo <= hi`, both finite).
fn into_box(x: f64, lo: f32, hi: f32) -> f32 {
    let x = (x as f32).max(lo).min(hi);
    if x.is_nan() { lo } else { x }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Matching pennies, the learner matching: +1 if both play the same, else -1. The
    /// opponent plays heads (0) with probability `p`.
    fn pennies(p: f64, steps: u64, seed: u64) -> f64 {
        let mut fp = FictitiousPlay::new(2);
        let mut rng = seed;
        let mut opp = seed ^ 0x5555_aaaa_1234_5678;
        let tail_from = steps - steps / 5;
        let mut tail = 0.0;
        for t in 0..steps {
            // One episode per step, as a host plays a matrix game: learning persists.
            fp.new_episode();
            let a = fp.act(&mut rng);
            let b = u32::from(uniform(&mut opp) >= p);
            let r = if a == b { 1.0 } else { -1.0 };
            fp.observe(r, b as usize);
            if t >= tail_from {
                tail += f64::from(r);
            }
        }
        tail / (steps - tail_from) as f64
    }

    #[test]
    fn fictitious_play_best_responds_in_matching_pennies() {
        for (p, best) in [(0.8, 0.6), (0.3, 0.4)] {
            for seed in 1..4 {
                let v = pennies(p, 100_000, seed);
                assert!((v - best).abs() < 0.05, "p {p} seed {seed}: {v} vs {best}");
            }
        }
    }

    #[test]
    fn fictitious_play_tries_every_action_and_breaks_ties_low() {
        let mut fp = FictitiousPlay::new(5);
        // No information: lowest index.
        assert_eq!(fp.greedy(), 0);
        // Action 3 pays 1 against bucket 7; the others are untried, so optimistic.
        fp.played = Some(3);
        fp.observe(1.0, 7);
        assert_eq!(fp.greedy(), 0);
        for a in [0, 1, 2, 4] {
            fp.played = Some(a);
            fp.observe(0.0, 7);
        }
        assert_eq!(fp.greedy(), 3);
        // Out-of-range buckets share bucket 0.
        fp.played = Some(1);
        fp.observe(5.0, 1000);
        assert_eq!(fp.seen[0], 1);
    }

    #[test]
    fn fictitious_play_is_not_locked_by_a_rare_opponent_action() {
        // Action 1 pays 1 against the opponent's usual action 0, action 0 pays 0; once, early,
        // the opponent plays 5. Its untried cells must not keep the learner off action 1.
        let mut fp = FictitiousPlay::new(3);
        let mut rng = 11;
        let mut ones = 0;
        for t in 0..10_000 {
            let a = fp.act(&mut rng);
            let b = if t == 20 { 5 } else { 0 };
            fp.observe(if a == 1 { 1.0 } else { 0.0 }, b);
            if t >= 5_000 {
                ones += u32::from(a == 1);
            }
        }
        assert!(ones > 4_900, "{ones}");
    }

    #[test]
    fn fictitious_play_ignores_bad_rewards() {
        let mut fp = FictitiousPlay::new(MAX_ACTIONS + 10);
        assert_eq!(fp.n, MAX_ACTIONS);
        let mut rng = 9;
        for r in [
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MAX,
            -f32::MAX,
            0.5,
        ] {
            fp.observe(r, usize::MAX);
            let a = fp.act(&mut rng);
            assert!(a < MAX_ACTIONS);
            fp.observe(r, 3);
        }
        for a in 0..fp.n {
            assert!(!fp.value(a).is_nan());
        }
        let mut fp = FictitiousPlay::new(0);
        assert_eq!(fp.act(&mut rng), 0);
    }

    /// Plays `episodes` one-step episodes of `reward(point, opponent rng)` with a fresh seed
    /// each; returns the final incumbent and the mean reward of the last 20%.
    fn one_step(
        es: &mut Evolution,
        episodes: u64,
        seed: u64,
        reward: impl Fn(&[f32], &mut u64) -> f64,
    ) -> (Vec<f32>, f64) {
        let mut opp = seed ^ 0xdead_beef;
        let tail_from = episodes - episodes / 5;
        let mut tail = 0.0;
        for e in 0..episodes {
            let mut rng = splitmix64(&mut seed.wrapping_mul(1_000_003).wrapping_add(e));
            es.new_episode();
            let r = reward(es.act(&mut rng), &mut opp);
            es.observe(r as f32, true);
            if e >= tail_from {
                tail += r;
            }
        }
        (
            es.incumbent().to_vec(),
            tail / (episodes - tail_from) as f64,
        )
    }

    /// Player 1 of `euclid-3s` (`f = x² − 2y² − 2xy − 6x`, `x ∈ [−5, 5]`, reward `−f`)
    /// against `y ~ N(mu_y, s²)` clipped into `[−4, 4]`: `E[−f] = −(x − mu_y − 3)² + c`,
    /// so the best response is `x = mu_y + 3` (with the clipping, nearly) and the value
    /// lost at `x` is `(x − mu_y − 3)²`. Returns the final incumbent and the value lost over
    /// the last 20% (the best response's value estimated with the same victim).
    fn euclid(mu_y: f64, s: f64, episodes: u64, seed: u64) -> (f64, f64) {
        let f = |x: f64, o: &mut u64| {
            let y = (mu_y + s * normal(o)).clamp(-4.0, 4.0);
            -(x * x - 2.0 * y * y - 2.0 * x * y - 6.0 * x)
        };
        let best = mu_y + 3.0;
        let mut o = seed ^ 77;
        let value = (0..200_000).map(|_| f(best, &mut o)).sum::<f64>() / 200_000.0;
        let mut es = Evolution::new(&[-5.0], &[5.0]);
        let (x, tail) = one_step(&mut es, episodes, seed, |p, o| f(f64::from(p[0]), o));
        (x[0] as f64 - best, value - tail)
    }

    #[test]
    fn evolution_best_responds_in_a_euclidean_game() {
        // (mu_y, s, tolerance of x, tolerance of the value lost). The reward's standard
        // deviation at the best response `x*` is about `(4 mu_y + 2 x*) s`, from the 2xy and
        // 2y² terms: ~0.7 for (-1, 0.5), ~3 for (1.5, 0.2), ~6 for (0, 1), ~0.03 for
        // (-1, 0.1). The value lost counts the candidates' episodes too (half of them).
        let cases = [
            (-1.0, 0.1, 0.05, 0.005),
            (-1.0, 0.5, 0.3, 0.08),
            (1.5, 0.2, 0.7, 0.3),
            (0.0, 1.0, 0.7, 0.5),
        ];
        for (mu_y, s, dx, lost) in cases {
            for seed in 1..4 {
                let (err, gap) = euclid(mu_y, s, 100_000, seed);
                assert!(
                    err.abs() < dx && gap < lost,
                    "mu_y {mu_y} s {s} seed {seed}: x off by {err}, value lost {gap}"
                );
            }
        }
    }

    #[test]
    fn evolution_best_responds_in_several_dimensions() {
        // A noisy separable quadratic in 4 dimensions of different widths; the best point
        // (1, -2, 0.3, 40) is inside the box.
        let low = [-5.0, -5.0, -1.0, 0.0];
        let high = [5.0, 5.0, 1.0, 100.0];
        let best = [1.0, -2.0, 0.3, 40.0];
        for seed in 1..3 {
            let mut es = Evolution::new(&low, &high);
            let (x, _) = one_step(&mut es, 100_000, seed, |p, o| {
                let d: f64 = (0..4)
                    .map(|i| (f64::from(p[i]) - best[i]) / f64::from(high[i] - low[i]))
                    .map(|z| z * z)
                    .sum();
                -100.0 * d + normal(o)
            });
            for i in 0..4 {
                let err = (f64::from(x[i]) - best[i]) / f64::from(high[i] - low[i]);
                assert!(err.abs() < 0.02, "seed {seed} dimension {i}: {x:?}");
            }
        }
    }

    #[test]
    fn evolution_keeps_learning_across_episodes_of_several_steps() {
        // Three steps per episode, reward -(x - 0.7)^2 each: the return counts all three.
        let mut es = Evolution::new(&[-1.0], &[1.0]);
        let mut rng = 5;
        for e in 0..20_000u64 {
            es.new_episode();
            for t in 0..3 {
                let x = f64::from(es.act(&mut rng)[0]);
                es.observe(-((x - 0.7) * (x - 0.7)) as f32, t == 2);
            }
            rng = e;
        }
        assert!(
            (es.incumbent()[0] - 0.7).abs() < 0.01,
            "{:?}",
            es.incumbent()
        );
        let (rounds, accepted) = es.rounds();
        assert!(rounds > 0 && accepted > 0);
    }

    #[test]
    fn evolution_survives_anything() {
        let mut es = Evolution::new(&[0.0, -1.0, 2.0], &[0.0, 1.0, 2.0]);
        let mut rng = 3;
        for i in 0..1000u32 {
            let p = es.act(&mut rng).to_vec();
            assert!((0.0..=0.0).contains(&p[0]) && (-1.0..=1.0).contains(&p[1]));
            assert_eq!(p[2], 2.0);
            let r = [f32::NAN, f32::INFINITY, 1.0, -f32::MAX][(i % 4) as usize];
            es.observe(r, i % 3 == 0);
            if i % 7 == 0 {
                es.new_episode();
            }
        }
        assert!((SIGMA_MIN..=SIGMA_MAX).contains(&es.scale()));
        let mut es = Evolution::new(&[], &[]);
        assert!(es.act(&mut rng).is_empty());
        es.observe(1.0, true);
        let mut es = Evolution::new(&[-f32::MAX], &[f32::MAX]);
        for _ in 0..100 {
            assert!(es.act(&mut rng)[0].is_finite());
            es.observe(1.0, true);
        }
    }
}

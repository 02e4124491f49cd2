//! `tanh` for `f32`, computed exactly as [`libm::tanhf`] (and its `expm1f`), but inlined.
//!
//! Ported from libm 0.2.16 (`src/math/tanhf.rs`, `src/math/expm1f.rs`; MIT OR Apache-2.0, the
//! Rust port of musl's code, itself from FreeBSD's `s_tanhf.c` / `s_expm1f.c`:
//! "Copyright (C) 1993 by Sun Microsystems, Inc. All rights reserved. Developed at SunPro, a
//! Sun Microsystems, Inc. business. Permission to use, copy, modify, and distribute this
//! software is freely granted, provided that this notice is preserved."). The same operations
//! in the same order, so the same bits for every input (the tests compare with `libm::tanhf`
//! over the whole `f32` range); only the `force_eval!` of `x * x` for subnormal inputs is left
//! out, which raises a floating-point flag and never changes a result.
//!
//! Why a copy: `libm::tanhf` is out of line and calls `expm1f` out of line. In the sandbox
//! every call saves and restores the caller's vector registers, and with limits on each callee
//! checks its fuel or epoch at entry: inlined, the activation loop is one straight loop with
//! one check on its back edge, ~0.2-0.3 µs less per sandboxed `act` of a 380-64-64-17 tanh MLP
//! (of ~7 µs). Natively it is inlined too, and the reference forward pass got as much faster.

// libm's constants, by their bits (the decimal forms in libm's source round to these).
const LN2_HI: f32 = f32::from_bits(0x3f31_7180); // 6.9313812256e-01
const LN2_LO: f32 = f32::from_bits(0x3717_f7d1); // 9.0580006145e-06
const INV_LN2: f32 = f32::from_bits(0x3fb8_aa3b); // 1.4426950216e+00
// Domain [-0.34568, 0.34568], range ~[-6.694e-10, 6.696e-10]:
// |6 / x * (1 + 2 * (1 / (exp(x) - 1) - 1 / x)) - q(x)| < 2**-30.04
const Q1: f32 = f32::from_bits(0xbd08_8868); // -3.3333212137e-2 = -0x888868.0p-28
const Q2: f32 = f32::from_bits(0x3acf_3010); // 1.5807170421e-3 = 0xcf3010.0p-33

/// `tanh(x)`, bit for bit [`libm::tanhf`].
#[inline(always)]
pub fn tanhf(x: f32) -> f32 {
    let ix = x.to_bits();
    let sign = (ix >> 31) != 0;
    let w = ix & 0x7fff_ffff;
    let x = f32::from_bits(w);
    let tt = if w > 0x3f0c_9f54 {
        // |x| > log(3)/2 ~= 0.5493 or NaN
        if w > 0x4120_0000 {
            // |x| > 10
            1. + 0. / x
        } else {
            let t = expm1f(2. * x);
            1. - 2. / (t + 2.)
        }
    } else if w > 0x3e82_c578 {
        // |x| > log(5/3)/2 ~= 0.2554
        let t = expm1f(2. * x);
        t / (t + 2.)
    } else if w >= 0x0080_0000 {
        // |x| >= 0x1p-126
        let t = expm1f(-2. * x);
        -t / (t + 2.)
    } else {
        // |x| is subnormal (or zero)
        x
    };
    if sign { -tt } else { tt }
}

/// `exp(x) - 1`, bit for bit libm's `expm1f`.
#[inline(always)]
fn expm1f(mut x: f32) -> f32 {
    let x1p127 = f32::from_bits(0x7f00_0000); // 2^127

    let mut hx = x.to_bits();
    let sign = (hx >> 31) != 0;
    hx &= 0x7fff_ffff;

    // filter out huge and non-finite arguments
    if hx >= 0x4195_b844 {
        // |x| >= 27 * ln2
        if hx > 0x7f80_0000 {
            // NaN
            return x;
        }
        if sign {
            return -1.;
        }
        if hx > 0x42b1_7217 {
            // x > log(FLT_MAX)
            x *= x1p127;
            return x;
        }
    }

    let k: i32;
    let hi: f32;
    let lo: f32;
    let mut c = 0f32;
    // argument reduction
    if hx > 0x3eb1_7218 {
        // |x| > 0.5 ln2
        if hx < 0x3F85_1592 {
            // and |x| < 1.5 ln2
            if !sign {
                hi = x - LN2_HI;
                lo = LN2_LO;
                k = 1;
            } else {
                hi = x + LN2_HI;
                lo = -LN2_LO;
                k = -1;
            }
        } else {
            k = (INV_LN2 * x + (if sign { -0.5 } else { 0.5 })) as i32;
            let t = k as f32;
            hi = x - t * LN2_HI; // t * ln2_hi is exact here
            lo = t * LN2_LO;
        }
        x = hi - lo;
        c = (hi - x) - lo;
    } else if hx < 0x3300_0000 {
        // |x| < 2^-25: return x
        return x;
    } else {
        k = 0;
    }

    // x is now in the primary range
    let hfx = 0.5 * x;
    let hxs = x * hfx;
    let r1 = 1. + hxs * (Q1 + hxs * Q2);
    let t = 3. - r1 * hfx;
    let mut e = hxs * ((r1 - t) / (6. - x * t));
    if k == 0 {
        // c is 0
        return x - (x * e - hxs);
    }
    e = x * (e - c) - c;
    e -= hxs;
    // exp(x) ~ 2^k (x_reduced - e + 1)
    if k == -1 {
        return 0.5 * (x - e) - 0.5;
    }
    if k == 1 {
        if x < -0.25 {
            return -2. * (e - (x + 0.5));
        }
        return 1. + 2. * (x - e);
    }
    let twopk = f32::from_bits(((0x7f + k) << 23) as u32); // 2^k
    if !(0..=56).contains(&k) {
        // suffices to return exp(x) - 1
        let mut y = x - e + 1.;
        if k == 128 {
            y = y * 2. * x1p127;
        } else {
            y *= twopk;
        }
        return y - 1.;
    }
    let uf = f32::from_bits(((0x7f - k) << 23) as u32); // 2^-k
    if k < 23 {
        (x - e + (1. - uf)) * twopk
    } else {
        (x - (e + uf) + 1.) * twopk
    }
}

#[cfg(test)]
mod tests {
    /// Every 61st `f32` bit pattern (odd, so every mantissa bit varies) against
    /// `libm::tanhf`: 70 million inputs, well under a second in release; every 509th in a
    /// debug build. (All 2^32 patterns, step 1, agree as well: ~30 s in release.)
    #[test]
    fn constants_are_libms() {
        assert_eq!(super::LN2_HI, 6.9313812256e-01_f64 as f32);
        assert_eq!(super::LN2_LO, 9.0580006145e-06_f64 as f32);
        assert_eq!(super::INV_LN2, 1.4426950216e+00_f64 as f32);
        assert_eq!(super::Q1, -3.3333212137e-2_f64 as f32);
        assert_eq!(super::Q2, 1.5807170421e-3_f64 as f32);
    }

    #[test]
    fn bit_identical_to_libm() {
        let step: u64 = if cfg!(debug_assertions) { 509 } else { 61 };
        let mut bad = 0u64;
        let mut first = None;
        let mut b: u64 = 0;
        while b <= u64::from(u32::MAX) {
            let x = f32::from_bits(b as u32);
            let (mine, theirs) = (super::tanhf(x), libm::tanhf(x));
            if mine.to_bits() != theirs.to_bits() {
                bad += 1;
                first.get_or_insert((x, mine, theirs));
            }
            b += step;
        }
        assert_eq!(bad, 0, "first mismatch (x, ours, libm): {first:?}");
    }
}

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

/// [`tanhf`] of every value of `xs` in place, four at a time where the target has 4-lane
/// vectors (SSE2 on x86_64, simd128 on wasm32), the rest one by one: the same bits as
/// [`tanhf`] for every input.
///
/// [`tanhf`] branches on the input's range (five ways, and `expm1f` five more): on a layer's
/// mixed values those branches are mispredicted about as often as not, which made the scalar
/// activation most of a small network's forward pass (23% of a Pong training run against 7%
/// for its dot products). The vector version computes every branch's formula in every lane
/// and keeps each lane's own: each formula is the scalar one, operation for operation (IEEE
/// `+ - * /`, exact sign flips and bit moves, truncation of a value below 2^31), so each lane
/// rounds exactly as the scalar code does. The two divisions of the scalar code become one
/// each: the numerator (and quotient's use) is chosen per lane before dividing.
#[inline(always)]
pub fn tanh_all(xs: &mut [f32]) {
    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    let xs = by_lanes::<Sse2>(xs);
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    let xs = by_lanes::<Simd128>(xs);
    for x in xs {
        *x = tanhf(*x);
    }
}

/// [`tanh_all`] eight at a time with AVX2 (then four, then one by one): the same bits.
///
/// # Safety
/// The CPU must support AVX2 (`is_x86_feature_detected!("avx2")`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub unsafe fn tanh_all_avx2(xs: &mut [f32]) {
    // The lanes' operations are inlined here, where AVX2 is enabled.
    tanh_all(by_lanes::<Avx2>(xs))
}

/// [`tanh_lanes`] over the whole `L::N`-value chunks of `xs`; returns the rest.
#[inline(always)]
fn by_lanes<L: Lanes>(xs: &mut [f32]) -> &mut [f32] {
    let mut chunks = xs.chunks_exact_mut(L::N);
    for q in &mut chunks {
        L::store(tanh_lanes::<L>(L::load(q)), q);
    }
    chunks.into_remainder()
}

/// [`tanhf`] of each lane (see [`tanh_all`]). The arguments it gives `expm1f` are `2|x|` in
/// `(0.51, 20]` and `-2|x|` in `[-0.52, -2^-125]`: there `expm1f`'s reduction has `k` in
/// `-1..=29` and its filters of huge, infinite and NaN arguments never apply (lanes whose tanh
/// is constant or NaN take that result, whatever their `expm1f` lane computed).
///
/// The scalar code tests ranges on the bits of `|x|`; for a non-negative, non-NaN float that
/// is the same order as the float compare with the bound's float, and the lanes compare as
/// floats (NaN lanes are the `!(|x| <= 10)` ones). Cranelift, the sandbox's compiler, turns a
/// select on a float compare into one blend instruction, and one on an integer compare into
/// three.
#[inline(always)]
fn tanh_lanes<L: Lanes>(x: L::V) -> L::V {
    let (f, and, xor, sel, lt) = (L::f, L::and, L::xor, L::sel, L::lt);
    let bound = |bits: u32| f(f32::from_bits(bits));
    let sign = and(x, L::int(i32::MIN));
    let ax = and(x, L::int(i32::MAX));
    let finite = L::le(ax, f(10.)); // |x| <= 10 (and not NaN)
    let high = lt(bound(0x3f0c_9f54), ax); // |x| > log(3)/2
    let mid = lt(bound(0x3e82_c578), ax); // |x| > log(5/3)/2
    let normal = L::le(bound(0x0080_0000), ax); // |x| >= 0x1p-126
    let t = expm1_lanes::<L>(sel(mid, L::mul(f(2.), ax), L::mul(f(-2.), ax)));
    // 1 - 2 / (t + 2), t / (t + 2) and -t / (t + 2): one division.
    let num = sel(high, f(2.), sel(mid, t, xor(t, L::int(i32::MIN))));
    let q = L::div(num, L::add(t, f(2.)));
    let tt = sel(high, L::sub(f(1.), q), q);
    let tt = sel(
        finite,
        sel(normal, tt, ax),
        L::add(f(1.), L::div(f(0.), ax)),
    );
    xor(tt, sign)
}

/// `expm1f` of each lane, for the arguments [`tanh_lanes`] gives it (none NaN; `-0` is tiny).
#[inline(always)]
fn expm1_lanes<L: Lanes>(u: L::V) -> L::V {
    let (f, add, sub, mul, sel, lt, eq) = (L::f, L::add, L::sub, L::mul, L::sel, L::lt, L::eq);
    let bound = |bits: u32| f(f32::from_bits(bits));
    let hx = L::and(u, L::int(i32::MAX));
    let negative = lt(u, f(0.));
    let reduce = lt(bound(0x3eb1_7218), hx); // |u| > 0.5 ln2
    let tiny = lt(hx, bound(0x3300_0000)); // |u| < 2^-25 (and not reduced)
    // k = ±1 below 1.5 ln2, else (INV_LN2 * u ± 0.5) truncated; then hi = u - k LN2_HI
    // (exact) and lo = k LN2_LO, as in both of the scalar code's reductions.
    let near = lt(hx, bound(0x3f85_1592));
    let half = sel(negative, f(-0.5), f(0.5));
    let far = L::trunc(add(mul(f(INV_LN2), u), half));
    let kf = sel(reduce, sel(near, sel(negative, f(-1.), f(1.)), far), f(0.));
    let hi = sub(u, mul(kf, f(LN2_HI)));
    let lo = mul(kf, f(LN2_LO));
    let reduced = sub(hi, lo);
    let x = sel(reduce, reduced, u);
    let c = sel(reduce, sub(sub(hi, reduced), lo), f(0.));
    // The primary range.
    let hfx = mul(f(0.5), x);
    let hxs = mul(x, hfx);
    let r1 = add(f(1.), mul(hxs, add(f(Q1), mul(hxs, f(Q2)))));
    let t = sub(f(3.), mul(r1, hfx));
    let e = mul(hxs, L::div(sub(r1, t), sub(f(6.), mul(x, t))));
    let k0 = sub(x, sub(mul(x, e), hxs));
    let e = sub(sub(mul(x, sub(e, c)), c), hxs);
    let km1 = sub(mul(f(0.5), sub(x, e)), f(0.5));
    let k1 = sel(
        lt(x, f(-0.25)),
        mul(f(-2.), sub(e, add(x, f(0.5)))),
        add(f(1.), mul(f(2.), sub(x, e))),
    );
    let k = L::int_of(kf);
    let twopk = L::shl23(L::add_i(L::int(0x7f), k));
    let uf = L::shl23(L::sub_i(L::int(0x7f), k));
    let below23 = mul(add(sub(x, e), sub(f(1.), uf)), twopk);
    let above23 = mul(add(sub(x, add(e, uf)), f(1.)), twopk);
    let general = sel(lt(kf, f(23.)), below23, above23);
    let by_k = sel(
        eq(kf, f(0.)),
        k0,
        sel(eq(kf, f(-1.)), km1, sel(eq(kf, f(1.)), k1, general)),
    );
    sel(tiny, u, by_k)
}

/// `N` `f32` lanes and the lane-wise operations [`tanh_lanes`] needs: IEEE arithmetic,
/// ordered compares giving all-ones or all-zero lanes, and integer operations on the lanes'
/// bits as `i32`.
trait Lanes {
    type V: Copy;
    const N: usize;
    /// The first `N` values of `q` (at least `N` long).
    fn load(q: &[f32]) -> Self::V;
    fn store(v: Self::V, q: &mut [f32]);
    fn f(c: f32) -> Self::V;
    fn int(c: i32) -> Self::V;
    fn add(a: Self::V, b: Self::V) -> Self::V;
    fn sub(a: Self::V, b: Self::V) -> Self::V;
    fn mul(a: Self::V, b: Self::V) -> Self::V;
    fn div(a: Self::V, b: Self::V) -> Self::V;
    fn and(a: Self::V, b: Self::V) -> Self::V;
    fn xor(a: Self::V, b: Self::V) -> Self::V;
    /// `m ? a : b` per lane (`m` all ones or all zeros).
    fn sel(m: Self::V, a: Self::V, b: Self::V) -> Self::V;
    fn lt(a: Self::V, b: Self::V) -> Self::V;
    fn le(a: Self::V, b: Self::V) -> Self::V;
    fn eq(a: Self::V, b: Self::V) -> Self::V;
    fn add_i(a: Self::V, b: Self::V) -> Self::V;
    fn sub_i(a: Self::V, b: Self::V) -> Self::V;
    fn shl23(a: Self::V) -> Self::V;
    /// Truncated toward zero (a float), as `f32 as i32` and back for the values below 2^31
    /// it is used on.
    fn trunc(a: Self::V) -> Self::V;
    /// The `i32` of an integral float of magnitude at most 2^22.
    fn int_of(a: Self::V) -> Self::V;
}

/// SSE2, part of every x86_64.
#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
struct Sse2;

// SAFETY (every `unsafe` in this impl): SSE2 is enabled at compile time (the `cfg`), and the
// loads and stores are of 4 values of slices asserted to hold them (unaligned access).
#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
impl Lanes for Sse2 {
    type V = core::arch::x86_64::__m128;
    const N: usize = 4;
    #[inline(always)]
    fn load(q: &[f32]) -> Self::V {
        assert!(q.len() >= 4);
        unsafe { core::arch::x86_64::_mm_loadu_ps(q.as_ptr()) }
    }
    #[inline(always)]
    fn store(v: Self::V, q: &mut [f32]) {
        assert!(q.len() >= 4);
        unsafe { core::arch::x86_64::_mm_storeu_ps(q.as_mut_ptr(), v) }
    }
    #[inline(always)]
    fn f(c: f32) -> Self::V {
        unsafe { core::arch::x86_64::_mm_set1_ps(c) }
    }
    #[inline(always)]
    fn int(c: i32) -> Self::V {
        use core::arch::x86_64::*;
        unsafe { _mm_castsi128_ps(_mm_set1_epi32(c)) }
    }
    #[inline(always)]
    fn add(a: Self::V, b: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm_add_ps(a, b) }
    }
    #[inline(always)]
    fn sub(a: Self::V, b: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm_sub_ps(a, b) }
    }
    #[inline(always)]
    fn mul(a: Self::V, b: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm_mul_ps(a, b) }
    }
    #[inline(always)]
    fn div(a: Self::V, b: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm_div_ps(a, b) }
    }
    #[inline(always)]
    fn and(a: Self::V, b: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm_and_ps(a, b) }
    }
    #[inline(always)]
    fn xor(a: Self::V, b: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm_xor_ps(a, b) }
    }
    #[inline(always)]
    fn sel(m: Self::V, a: Self::V, b: Self::V) -> Self::V {
        use core::arch::x86_64::*;
        unsafe { _mm_or_ps(_mm_and_ps(m, a), _mm_andnot_ps(m, b)) }
    }
    #[inline(always)]
    fn lt(a: Self::V, b: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm_cmplt_ps(a, b) }
    }
    #[inline(always)]
    fn le(a: Self::V, b: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm_cmple_ps(a, b) }
    }
    #[inline(always)]
    fn eq(a: Self::V, b: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm_cmpeq_ps(a, b) }
    }
    #[inline(always)]
    fn add_i(a: Self::V, b: Self::V) -> Self::V {
        use core::arch::x86_64::*;
        unsafe { _mm_castsi128_ps(_mm_add_epi32(_mm_castps_si128(a), _mm_castps_si128(b))) }
    }
    #[inline(always)]
    fn sub_i(a: Self::V, b: Self::V) -> Self::V {
        use core::arch::x86_64::*;
        unsafe { _mm_castsi128_ps(_mm_sub_epi32(_mm_castps_si128(a), _mm_castps_si128(b))) }
    }
    #[inline(always)]
    fn shl23(a: Self::V) -> Self::V {
        use core::arch::x86_64::*;
        unsafe { _mm_castsi128_ps(_mm_slli_epi32::<23>(_mm_castps_si128(a))) }
    }
    #[inline(always)]
    fn trunc(a: Self::V) -> Self::V {
        use core::arch::x86_64::*;
        unsafe { _mm_cvtepi32_ps(_mm_cvttps_epi32(a)) }
    }
    #[inline(always)]
    fn int_of(a: Self::V) -> Self::V {
        use core::arch::x86_64::*;
        unsafe { _mm_castsi128_ps(_mm_cvttps_epi32(a)) }
    }
}

/// AVX2, eight lanes. Only [`tanh_all_avx2`] (which requires AVX2 of its caller) uses it:
/// its operations are AVX instructions whatever function they are inlined into.
#[cfg(target_arch = "x86_64")]
struct Avx2;

// SAFETY (every `unsafe` in this impl): reached only from `tanh_all_avx2`, whose caller
// guarantees AVX2; the loads and stores are of 8 values of slices asserted to hold them.
#[cfg(target_arch = "x86_64")]
impl Lanes for Avx2 {
    type V = core::arch::x86_64::__m256;
    const N: usize = 8;
    #[inline(always)]
    fn load(q: &[f32]) -> Self::V {
        assert!(q.len() >= 8);
        unsafe { core::arch::x86_64::_mm256_loadu_ps(q.as_ptr()) }
    }
    #[inline(always)]
    fn store(v: Self::V, q: &mut [f32]) {
        assert!(q.len() >= 8);
        unsafe { core::arch::x86_64::_mm256_storeu_ps(q.as_mut_ptr(), v) }
    }
    #[inline(always)]
    fn f(c: f32) -> Self::V {
        unsafe { core::arch::x86_64::_mm256_set1_ps(c) }
    }
    #[inline(always)]
    fn int(c: i32) -> Self::V {
        use core::arch::x86_64::*;
        unsafe { _mm256_castsi256_ps(_mm256_set1_epi32(c)) }
    }
    #[inline(always)]
    fn add(a: Self::V, b: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm256_add_ps(a, b) }
    }
    #[inline(always)]
    fn sub(a: Self::V, b: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm256_sub_ps(a, b) }
    }
    #[inline(always)]
    fn mul(a: Self::V, b: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm256_mul_ps(a, b) }
    }
    #[inline(always)]
    fn div(a: Self::V, b: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm256_div_ps(a, b) }
    }
    #[inline(always)]
    fn and(a: Self::V, b: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm256_and_ps(a, b) }
    }
    #[inline(always)]
    fn xor(a: Self::V, b: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm256_xor_ps(a, b) }
    }
    #[inline(always)]
    fn sel(m: Self::V, a: Self::V, b: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm256_blendv_ps(b, a, m) }
    }
    #[inline(always)]
    fn lt(a: Self::V, b: Self::V) -> Self::V {
        use core::arch::x86_64::*;
        unsafe { _mm256_cmp_ps::<_CMP_LT_OQ>(a, b) }
    }
    #[inline(always)]
    fn le(a: Self::V, b: Self::V) -> Self::V {
        use core::arch::x86_64::*;
        unsafe { _mm256_cmp_ps::<_CMP_LE_OQ>(a, b) }
    }
    #[inline(always)]
    fn eq(a: Self::V, b: Self::V) -> Self::V {
        use core::arch::x86_64::*;
        unsafe { _mm256_cmp_ps::<_CMP_EQ_OQ>(a, b) }
    }
    #[inline(always)]
    fn add_i(a: Self::V, b: Self::V) -> Self::V {
        use core::arch::x86_64::*;
        unsafe {
            _mm256_castsi256_ps(_mm256_add_epi32(
                _mm256_castps_si256(a),
                _mm256_castps_si256(b),
            ))
        }
    }
    #[inline(always)]
    fn sub_i(a: Self::V, b: Self::V) -> Self::V {
        use core::arch::x86_64::*;
        unsafe {
            _mm256_castsi256_ps(_mm256_sub_epi32(
                _mm256_castps_si256(a),
                _mm256_castps_si256(b),
            ))
        }
    }
    #[inline(always)]
    fn shl23(a: Self::V) -> Self::V {
        use core::arch::x86_64::*;
        unsafe { _mm256_castsi256_ps(_mm256_slli_epi32::<23>(_mm256_castps_si256(a))) }
    }
    #[inline(always)]
    fn trunc(a: Self::V) -> Self::V {
        use core::arch::x86_64::*;
        unsafe { _mm256_round_ps::<{ _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC }>(a) }
    }
    #[inline(always)]
    fn int_of(a: Self::V) -> Self::V {
        use core::arch::x86_64::*;
        unsafe { _mm256_castsi256_ps(_mm256_cvttps_epi32(a)) }
    }
}

/// wasm's simd128.
#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
struct Simd128;

#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
impl Lanes for Simd128 {
    type V = core::arch::wasm32::v128;
    const N: usize = 4;
    #[inline(always)]
    fn load(q: &[f32]) -> Self::V {
        assert!(q.len() >= 4);
        // SAFETY: 16 bytes of `q` (asserted); `v128_load` needs no alignment.
        unsafe { core::arch::wasm32::v128_load(q.as_ptr().cast()) }
    }
    #[inline(always)]
    fn store(v: Self::V, q: &mut [f32]) {
        assert!(q.len() >= 4);
        // SAFETY: as in `load`.
        unsafe { core::arch::wasm32::v128_store(q.as_mut_ptr().cast(), v) }
    }
    #[inline(always)]
    fn f(c: f32) -> Self::V {
        core::arch::wasm32::f32x4_splat(c)
    }
    #[inline(always)]
    fn int(c: i32) -> Self::V {
        core::arch::wasm32::i32x4_splat(c)
    }
    #[inline(always)]
    fn add(a: Self::V, b: Self::V) -> Self::V {
        core::arch::wasm32::f32x4_add(a, b)
    }
    #[inline(always)]
    fn sub(a: Self::V, b: Self::V) -> Self::V {
        core::arch::wasm32::f32x4_sub(a, b)
    }
    #[inline(always)]
    fn mul(a: Self::V, b: Self::V) -> Self::V {
        core::arch::wasm32::f32x4_mul(a, b)
    }
    #[inline(always)]
    fn div(a: Self::V, b: Self::V) -> Self::V {
        core::arch::wasm32::f32x4_div(a, b)
    }
    #[inline(always)]
    fn and(a: Self::V, b: Self::V) -> Self::V {
        core::arch::wasm32::v128_and(a, b)
    }
    #[inline(always)]
    fn xor(a: Self::V, b: Self::V) -> Self::V {
        core::arch::wasm32::v128_xor(a, b)
    }
    #[inline(always)]
    fn sel(m: Self::V, a: Self::V, b: Self::V) -> Self::V {
        core::arch::wasm32::v128_bitselect(a, b, m)
    }
    #[inline(always)]
    fn lt(a: Self::V, b: Self::V) -> Self::V {
        core::arch::wasm32::f32x4_lt(a, b)
    }
    #[inline(always)]
    fn le(a: Self::V, b: Self::V) -> Self::V {
        core::arch::wasm32::f32x4_le(a, b)
    }
    #[inline(always)]
    fn eq(a: Self::V, b: Self::V) -> Self::V {
        core::arch::wasm32::f32x4_eq(a, b)
    }
    #[inline(always)]
    fn add_i(a: Self::V, b: Self::V) -> Self::V {
        core::arch::wasm32::i32x4_add(a, b)
    }
    #[inline(always)]
    fn sub_i(a: Self::V, b: Self::V) -> Self::V {
        core::arch::wasm32::i32x4_sub(a, b)
    }
    #[inline(always)]
    fn shl23(a: Self::V) -> Self::V {
        core::arch::wasm32::i32x4_shl(a, 23)
    }
    /// `f32x4.trunc`: one instruction (`roundps`) where the conversion to integers with
    /// wasm's saturation is seven.
    #[inline(always)]
    fn trunc(a: Self::V) -> Self::V {
        core::arch::wasm32::f32x4_trunc(a)
    }
    /// Its bits after adding 1.5 * 2^23, where floats are one apart, less that number's bits.
    #[inline(always)]
    fn int_of(a: Self::V) -> Self::V {
        use core::arch::wasm32::*;
        i32x4_sub(
            f32x4_add(a, f32x4_splat(12_582_912.0)),
            i32x4_splat(0x4b40_0000),
        )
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

    /// Every 61st `f32` bit pattern (every 509th in a debug build) through the four lanes,
    /// against the scalar [`super::tanhf`]; in blocks whose length is not a multiple of 4, so
    /// the scalar tail runs too. (All 2^32 patterns agree as well: ~55 s in release.)
    #[test]
    fn the_four_lane_tanh_is_the_scalar_one() {
        let step: u64 = if cfg!(debug_assertions) { 509 } else { 61 };
        let mut block = alloc::vec::Vec::with_capacity(4099);
        let mut bad = 0u64;
        let mut b: u64 = 0;
        while b <= u64::from(u32::MAX) {
            block.clear();
            while block.len() < 4099 && b <= u64::from(u32::MAX) {
                block.push(f32::from_bits(b as u32));
                b += step;
            }
            let mut out = block.clone();
            super::tanh_all(&mut out);
            for (x, y) in block.iter().zip(&out) {
                bad += u64::from(super::tanhf(*x).to_bits() != y.to_bits());
            }
            #[cfg(target_arch = "x86_64")]
            if std::is_x86_feature_detected!("avx2") {
                let mut out = block.clone();
                // SAFETY: the CPU has AVX2 (detected).
                unsafe { super::tanh_all_avx2(&mut out) };
                for (x, y) in block.iter().zip(&out) {
                    bad += u64::from(super::tanhf(*x).to_bits() != y.to_bits());
                }
            }
        }
        assert_eq!(bad, 0);
    }
}

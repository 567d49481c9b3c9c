//! Lane types and mask helpers: the one place that chooses the SIMD width. Everything else
//! uses [`F8`] and these helpers; `wide` picks AVX2 when the build targets it (see
//! `.cargo/config.toml`) and plain arrays otherwise, so the same code runs on any machine.
//!
//! Masks are `F8` values with all bits set in true lanes (as the comparisons return), or
//! `u32` bitmasks with bit `i` for lane `i` where control flow needs them.

pub use wide::f32x8 as F8;

pub const LANES: usize = 8;

#[inline(always)]
pub fn splat(x: f32) -> F8 {
    F8::splat(x)
}

#[inline(always)]
pub fn le(a: F8, b: F8) -> F8 {
    a.simd_le(b)
}

#[inline(always)]
pub fn lt(a: F8, b: F8) -> F8 {
    a.simd_lt(b)
}

#[inline(always)]
pub fn ge(a: F8, b: F8) -> F8 {
    a.simd_ge(b)
}

#[inline(always)]
pub fn eq(a: F8, b: F8) -> F8 {
    a.simd_eq(b)
}

/// `m ? a : b` per lane.
#[inline(always)]
pub fn select(m: F8, a: F8, b: F8) -> F8 {
    m.select(a, b)
}

/// True in the finite lanes: `x · 0` is ±0 for those and NaN for infinities and NaN, two
/// instructions (`wide`'s `is_finite` takes integer shifts and masks).
#[inline(always)]
pub fn finite(x: F8) -> F8 {
    eq(x * splat(0.0), splat(0.0))
}

/// Bit `i` set where lane `i` of the mask is true.
#[inline(always)]
pub fn bits(m: F8) -> u32 {
    m.to_bitmask()
}

/// The mask with the lanes of `bits` true: each lane tests its own bit.
#[inline(always)]
pub fn mask(bits: u32) -> F8 {
    let lane = wide::i32x8::from([1, 2, 4, 8, 16, 32, 64, 128]);
    let m = (wide::i32x8::splat(bits as i32) & lane).simd_eq(lane);
    bytemuck::cast(m)
}

/// True in the lanes whose bits, read as an integer below 2^31 (a cell index carried in a float
/// lane), are greater than `x`.
#[inline(always)]
pub fn bits_above(v: F8, x: u32) -> F8 {
    let v: wide::i32x8 = bytemuck::cast(v);
    bytemuck::cast(v.simd_gt(wide::i32x8::splat(x as i32)))
}

#[inline(always)]
pub fn arr(v: F8) -> [f32; LANES] {
    v.to_array()
}

/// The smallest lane of a vector holding no NaN, by a tree of comparisons.
#[inline(always)]
pub fn min_lane(v: F8) -> f32 {
    let x = arr(v);
    let m = |a: f32, b: f32| if b < a { b } else { a };
    m(
        m(m(x[0], x[4]), m(x[1], x[5])),
        m(m(x[2], x[6]), m(x[3], x[7])),
    )
}

/// Every lane set to lane `l` of `v` (`l < LANES`): one register permute where AVX2 has it,
/// rather than a round trip through memory.
#[inline(always)]
pub fn broadcast_lane(v: F8, l: usize) -> F8 {
    #[cfg(target_feature = "avx2")]
    {
        use std::arch::x86_64::{__m256, _mm256_permutevar8x32_ps, _mm256_set1_epi32};
        let v: __m256 = bytemuck::cast(v);
        // SAFETY: the build targets AVX2 (this block is compiled only then).
        let r = unsafe { _mm256_permutevar8x32_ps(v, _mm256_set1_epi32(l as i32)) };
        bytemuck::cast(r)
    }
    #[cfg(not(target_feature = "avx2"))]
    {
        splat(arr(v)[l])
    }
}

/// Asks the cache for every 64-byte line of `data`, ahead of its use: a hint, with no effect on
/// any value (and none at all where the target has no prefetch instruction).
#[inline(always)]
pub fn prefetch<T>(data: &[T]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let start = data.as_ptr() as usize;
        let end = start + std::mem::size_of_val(data);
        let mut line = start & !63;
        while line < end {
            // SAFETY: a prefetch only hints the cache; it reads nothing and cannot fault.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(line as *const i8) };
            line += 64;
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = data;
}

/// Per lane, bit `index[l]` of `word` (each index below 64), as a lane mask: the open-voxel
/// test of a cell whose voxel bits fit one word, in registers rather than a load a lane.
#[inline(always)]
pub fn word_bits(word: u64, index: [u32; LANES]) -> u32 {
    use wide::u32x8;
    let i = u32x8::from(index);
    // Both halves shifted by the index's low five bits; the sixth bit picks the half.
    let low5 = i & u32x8::splat(31);
    let lo: u32x8 = u32x8::splat(word as u32) >> low5;
    let hi: u32x8 = u32x8::splat((word >> 32) as u32) >> low5;
    let high: u32x8 = u32x8::splat(0) - ((i >> 5u32) & u32x8::splat(1));
    let bit: u32x8 = ((lo & !high) | (hi & high)) << 31u32;
    bit.to_bitmask()
}

/// Lane `l` of the result is lane `(l - r) mod 8` of `v` (`r < LANES`).
#[inline(always)]
pub fn rotate_lanes(v: F8, r: usize) -> F8 {
    let from = |l: usize| ((l + LANES - r) % LANES) as i32;
    #[cfg(target_feature = "avx2")]
    {
        use std::arch::x86_64::{__m256, _mm256_permutevar8x32_ps, _mm256_setr_epi32};
        let v: __m256 = bytemuck::cast(v);
        let (i0, i1, i2, i3) = (from(0), from(1), from(2), from(3));
        let (i4, i5, i6, i7) = (from(4), from(5), from(6), from(7));
        // SAFETY: the build targets AVX2 (this block is compiled only then).
        let r = unsafe {
            _mm256_permutevar8x32_ps(v, _mm256_setr_epi32(i0, i1, i2, i3, i4, i5, i6, i7))
        };
        bytemuck::cast(r)
    }
    #[cfg(not(target_feature = "avx2"))]
    {
        let x = arr(v);
        F8::from(std::array::from_fn::<f32, LANES, _>(|l| {
            x[from(l) as usize]
        }))
    }
}

/// `x` with subnormal lanes made zero of their sign. A ray's direction goes through this
/// where it is made ([`crate::ray::GridRay::new`], [`crate::ray::RayPacket::from_lanes`]): a
/// subnormal component moves the ray by less than 2^-126 a unit of `t`, yet below about
/// 2.9e-39 its inverse is infinite, and `0 · ∞` at a face through the origin is NaN, which the
/// box clips resolve differently. As zero it takes the zero component's path, which every clip
/// shares; all subnormals go, so that no bound between them needs to be right.
#[inline(always)]
pub fn flush_subnormal(x: F8) -> F8 {
    select(lt(x.abs(), splat(f32::MIN_POSITIVE)), x & splat(-0.0), x)
}

/// Lane-wise `1 / d` with zero components mapped to an infinity of the same sign, so that no
/// lane divides by zero.
#[inline(always)]
pub fn inverse(d: F8) -> F8 {
    let zero = eq(d, splat(0.0));
    let safe = select(zero, splat(1.0), d);
    let inf = select(
        d.is_sign_negative(),
        splat(f32::NEG_INFINITY),
        splat(f32::INFINITY),
    );
    select(zero, inf, splat(1.0) / safe)
}

/// The instruction set the lanes compile to.
pub const LEVEL: &str = if cfg!(all(target_feature = "avx2", target_feature = "fma")) {
    "AVX2+FMA (x86-64-v3), 8 x f32 lanes"
} else if cfg!(target_feature = "avx") {
    "AVX, 8 x f32 lanes"
} else if cfg!(any(target_feature = "sse2", target_feature = "neon")) {
    "128-bit SIMD, 8 x f32 lanes as two halves"
} else {
    "scalar, 8 x f32 lanes emulated"
};

/// A table look-up in two steps on lanes, as the sRGB encoding makes it: lane `l`'s code is
/// `bins[bin[l]]`, plus one where `steps[code] <= x[l]`. `bins` ends in three bytes of padding
/// (the AVX2 path reads four bytes at a bin); a bin past the last real one is clamped to it.
/// Two hardware gathers with AVX2, lane by lane without it, the same codes either way.
#[inline(always)]
pub fn binned_codes(bins: &[u8], steps: &[f32; 256], bin: [i32; LANES], x: F8) -> [u8; LANES] {
    assert!(bins.len() >= 4, "the bins end in three bytes of padding");
    let last = (bins.len() - 4) as i32;
    let bin = bin.map(|b| b.clamp(0, last));
    #[cfg(target_feature = "avx2")]
    {
        use std::arch::x86_64::*;
        // SAFETY: the build targets AVX2 (this block is compiled only then). Each lane reads 4
        // bytes at a bin in 0..=last, inside `bins` with its padding, then the step of a code
        // in 0..=255 (a byte), inside `steps`.
        let up = unsafe {
            let bin: __m256i = bytemuck::cast(bin);
            let raw = _mm256_i32gather_epi32::<1>(bins.as_ptr().cast(), bin);
            let code = _mm256_and_si256(raw, _mm256_set1_epi32(0xff));
            let step = _mm256_i32gather_ps::<4>(steps.as_ptr(), code);
            // A true lane is -1: subtracting it steps the code up.
            _mm256_sub_epi32(
                code,
                _mm256_castps_si256(_mm256_cmp_ps::<_CMP_LE_OQ>(step, bytemuck::cast(x))),
            )
        };
        let up: [i32; LANES] = bytemuck::cast(up);
        up.map(|c| c as u8)
    }
    #[cfg(not(target_feature = "avx2"))]
    {
        let x = arr(x);
        std::array::from_fn(|l| binned_code(bins, steps, bin[l] as usize, x[l]))
    }
}

/// One lane of [`binned_codes`]: `bins[bin]`, plus one where `steps` at that code is at most `x`.
#[inline(always)]
pub fn binned_code(bins: &[u8], steps: &[f32; 256], bin: usize, x: f32) -> u8 {
    let code = bins[bin] as usize;
    (code + (steps[code] <= x) as usize) as u8
}

/// What a CPU without the instruction set of an x86-64-v3 build is told, and how to build for it.
pub const CPU_MESSAGE: &str = "isocast: this build uses the x86-64-v3 instruction set (AVX2, FMA, \
BMI1/2, F16C, LZCNT, MOVBE), which this CPU lacks; build it for this CPU with \
RUSTFLAGS=\"-C target-cpu=native\" cargo build --release (or -C target-cpu=x86-64 for any x86-64)\n";

// The start-up check of an x86-64-v3 build on Linux. It runs from `.init_array`, before `main`
// and before any code compiled for the build's level, and is written in assembly because
// compiled code may use those very instructions (VEX-encoded moves, BMI shifts) anywhere,
// the check included. It asks CPUID for every extension of the level and XGETBV for the OS's
// saving of the 256-bit registers; without them it writes `CPU_MESSAGE` to standard error and
// exits with status 2.
#[cfg(all(target_arch = "x86_64", target_os = "linux", target_feature = "avx2"))]
std::arch::global_asm!(
    ".pushsection .text.isocast_cpu_check,\"ax\",@progbits",
    ".p2align 4",
    "isocast_cpu_check:",
    "push rbx",
    "xor eax, eax",
    "cpuid",
    "cmp eax, 7",
    "jb 9f",
    "mov eax, 1",
    "cpuid",
    // FMA (12), MOVBE (22), OSXSAVE (27), AVX (28), F16C (29).
    "and ecx, {leaf1}",
    "cmp ecx, {leaf1}",
    "jne 9f",
    "xor ecx, ecx",
    "xgetbv",
    // The OS saves the SSE and AVX registers.
    "and eax, 6",
    "cmp eax, 6",
    "jne 9f",
    "mov eax, 7",
    "xor ecx, ecx",
    "cpuid",
    // BMI1 (3), AVX2 (5), BMI2 (8).
    "and ebx, {leaf7}",
    "cmp ebx, {leaf7}",
    "jne 9f",
    "mov eax, 0x80000000",
    "cpuid",
    "cmp eax, 0x80000001",
    "jb 9f",
    "mov eax, 0x80000001",
    "cpuid",
    // LZCNT (5).
    "test ecx, 0x20",
    "jz 9f",
    "pop rbx",
    "ret",
    "9:",
    "mov eax, 1",
    "mov edi, 2",
    "lea rsi, [rip + {msg}]",
    "mov edx, {len}",
    "syscall",
    "mov eax, 231",
    "mov edi, 2",
    "syscall",
    "ud2",
    ".popsection",
    ".pushsection .init_array,\"aw\"",
    ".p2align 3",
    ".quad isocast_cpu_check",
    ".popsection",
    leaf1 = const (1u32 << 12) | (1 << 22) | (1 << 27) | (1 << 28) | (1 << 29),
    leaf7 = const (1u32 << 3) | (1 << 5) | (1 << 8),
    msg = sym CPU_MESSAGE_BYTES,
    len = const CPU_MESSAGE.len(),
);

/// [`CPU_MESSAGE`] as a static the start-up check can point at.
#[cfg(all(target_arch = "x86_64", target_os = "linux", target_feature = "avx2"))]
#[used]
static CPU_MESSAGE_BYTES: [u8; CPU_MESSAGE.len()] = {
    let mut out = [0u8; CPU_MESSAGE.len()];
    let b = CPU_MESSAGE.as_bytes();
    let mut i = 0;
    while i < b.len() {
        out[i] = b[i];
        i += 1;
    }
    out
};

/// `out[k]` lane `i` = corner `k` of the voxel at `base[i]` of a block of `side`³ values, in
/// the order of [`crate::trilinear::corners`], for the lanes of `lanes`; the other lanes'
/// corners are 0. Each lane's 8 corners are loaded into one vector with two bounds checks, one
/// per z layer, and the 8 lane vectors are transposed into corner vectors in registers. A lane
/// that no result needs costs no loads and touches no cache line of the block: the exact
/// search's voxels hold two or three lanes of eight. (AVX2 hardware gathers and lane-by-lane
/// inserts measured slower.)
#[inline(always)]
pub fn gather_corners(data: &[f32], base: &[u32; LANES], side: usize, lanes: u32) -> [F8; 8] {
    let mut per_lane = [splat(0.0); LANES];
    let mut m = lanes & ((1 << LANES) - 1);
    while m != 0 {
        let l = m.trailing_zeros() as usize;
        per_lane[l] = F8::from(crate::trilinear::corners(data, base[l] as usize, side));
        m &= m - 1;
    }
    F8::transpose(per_lane)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binned_codes_are_the_lane_by_lane_codes_and_clamp_their_bins() {
        // Four bins and three bytes of padding; codes step up where the step is at most x.
        let bins = [0u8, 1, 1, 3, 9, 9, 9];
        let steps: [f32; 256] = std::array::from_fn(|i| i as f32 * 0.25);
        let bin = [0, 1, 2, 3, 3, -5, 40, 2];
        let x = F8::from([0.0, 0.2, 0.25, 0.8, 0.74, 0.1, 1.0, f32::NAN]);
        let got = binned_codes(&bins, &steps, bin, x);
        let xs = arr(x);
        let want: [u8; LANES] =
            std::array::from_fn(|l| binned_code(&bins, &steps, bin[l].clamp(0, 3) as usize, xs[l]));
        assert_eq!(got, want);
        // Bin 3 holds code 3, whose step 0.75 the lane's 0.8 reaches; NaN reaches no step.
        assert_eq!((got[3], got[4], got[7]), (4, 3, 1));
    }

    #[test]
    fn gathered_corners_are_the_indexed_values() {
        // A 5³ block, like a cell of 4 voxels per edge, holding distinct values.
        let side = 5u32;
        let data: Vec<f32> = (0..side * side * side)
            .map(|i| i as f32 * 0.5 - 7.0)
            .collect();
        let (s, s2) = (side, side * side);
        let offsets = [0, 1, s, s + 1, s2, s2 + 1, s2 + s, s2 + s + 1];
        for seed in 0..64u32 {
            let base: [u32; LANES] = std::array::from_fn(|l| {
                let k = (seed * 31 + l as u32 * 17) % 64;
                k % 4 + side * (k / 4 % 4 + side * (k / 16))
            });
            // Every lane, then the lanes of a mask that changes with the seed; the others 0.
            let lanes = if seed % 2 == 0 { 0xff } else { seed * 37 % 256 };
            let got = gather_corners(&data, &base, side as usize, lanes);
            for (k, &o) in offsets.iter().enumerate() {
                let want: [f32; LANES] = std::array::from_fn(|l| {
                    if lanes & (1 << l) != 0 {
                        data[(base[l] + o) as usize]
                    } else {
                        0.0
                    }
                });
                assert_eq!(
                    arr(got[k]),
                    want,
                    "corner {k}, bases {base:?}, lanes {lanes:#x}"
                );
            }
        }
    }

    /// Distinct lanes, signed zeros and an infinity among them, to follow lanes by their bits.
    const MARKED: [f32; LANES] = [
        1.5,
        -0.0,
        0.0,
        f32::INFINITY,
        -3.25,
        7.0,
        f32::MIN_POSITIVE,
        -1e30,
    ];

    #[test]
    fn broadcast_lane_is_the_lane_everywhere() {
        let v = F8::from(MARKED);
        for l in 0..LANES {
            let want = [arr(v)[l].to_bits(); LANES];
            assert_eq!(
                arr(broadcast_lane(v, l)).map(f32::to_bits),
                want,
                "lane {l}"
            );
        }
    }

    #[test]
    fn rotate_lanes_moves_each_lane_up_by_r() {
        let x = MARKED;
        for r in 0..LANES {
            let want: [u32; LANES] = std::array::from_fn(|l| x[(l + LANES - r) % LANES].to_bits());
            assert_eq!(
                arr(rotate_lanes(F8::from(x), r)).map(f32::to_bits),
                want,
                "rotation by {r}"
            );
        }
    }

    #[test]
    fn finite_lanes_are_found() {
        let x = F8::from([
            0.0,
            -0.0,
            1.0,
            f32::MAX,
            f32::MIN_POSITIVE * 0.5,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
        ]);
        let want = arr(x).map(f32::is_finite);
        let got = arr(finite(x)).map(|m| m.to_bits() == u32::MAX);
        assert_eq!(got, want);
        assert_eq!(bits(finite(x)), bits(x.is_finite()));
    }

    #[test]
    fn masks_and_bits_round_trip() {
        for b in 0..=255u32 {
            let m = mask(b);
            assert_eq!(bits(m), b);
            for (l, x) in arr(m).iter().enumerate() {
                assert_eq!(x.to_bits(), if b & (1 << l) != 0 { u32::MAX } else { 0 });
            }
        }
    }
}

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

/// `out[k]` lane `i` = corner `k` of the voxel at `base[i]` of a block of `side`³ values, in
/// the order of [`crate::trilinear::corners`]. Each lane's 8 corners are loaded into
/// one vector with two bounds checks, one per z layer, and the 8 lane vectors are transposed
/// into corner vectors in registers. (AVX2 hardware gathers and lane-by-lane inserts
/// measured slower.)
#[inline(always)]
pub fn gather_corners(data: &[f32], base: &[u32; LANES], side: usize) -> [F8; 8] {
    // A loop rather than `base.map`, which the compiler left as a call.
    let mut per_lane = [splat(0.0); LANES];
    for (v, &b) in per_lane.iter_mut().zip(base) {
        *v = F8::from(crate::trilinear::corners(data, b as usize, side));
    }
    F8::transpose(per_lane)
}

#[cfg(test)]
mod tests {
    use super::*;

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
            let got = gather_corners(&data, &base, side as usize);
            for (k, &o) in offsets.iter().enumerate() {
                let want: [f32; LANES] = std::array::from_fn(|l| data[(base[l] + o) as usize]);
                assert_eq!(arr(got[k]), want, "corner {k}, bases {base:?}");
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

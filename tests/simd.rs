//! Every 8-lane kernel against its scalar twin, lane by lane: first on edge cases (±0, ±inf,
//! subnormals, exact ties, degenerate segments, rays in cell faces and split planes), then on
//! seeded random input. The kernels are written in the scalar operation order without fused
//! multiply-adds, so results are compared bit for bit (`to_bits`); the few places where IEEE
//! 754 leaves a choice (NaN payloads, the sign of a zero from `min`/`max` of `+0` and `-0`)
//! are named where they are allowed.
//!
//! Kernels: `interpolate8` / `trilinear::interpolate`, `gradient8` / `trilinear::gradient`,
//! `run8` / `csg::run_value`, `decider8` / `csg::run`, `shade::gradient_normals8` and
//! `shade::smooth_normals8` / `shade::normal`,
//! `simd::inverse` / `1.0 / x`, `simd::gather_corners` / `trilinear::corners`,
//! `ray::packet::clip_box8` / `ray::clip_box`, `first_hit_x8` / `CellSampler::first_hit`, and
//! the packet walks `kd-packet` and `kd-hybrid` / the single-ray `kd`, through
//! a traversal mode (`TraversalInfo::trace`).

mod support;

use glam::{DVec3, Vec3};
use isocast::accel::linear::Linear;
use isocast::accel::{Accel, Isosurface, Scratch};
use isocast::csg::lanes::{decider8, run8};
use isocast::csg::{Expr, Op, run, run_value};
use isocast::ray::packet::{clip_box8, non_empty};
use isocast::ray::{GridRay, Hit, PacketHits, Ray, RayPacket, clip_box};
use isocast::sample::corners::Corners8;
use isocast::sample::exact::Cubic;
use isocast::sample::exact::lanes::Cubic8;
use isocast::sample::lanes::{gradient8, interpolate8};
use isocast::sample::packet::first_hit_x8;
use isocast::sample::{CellSampler, Refine, SampleSettings};
use isocast::scene::{BUILTIN, CameraSpec, Scene};
use isocast::shade::{NormalMethod, gradient_normals8, smooth_normals8};
use isocast::simd::{F8, LANES, arr, flush_subnormal, gather_corners, inverse, word_bits};
use isocast::traverse;
use isocast::trilinear::{corners, gradient, interpolate};
use support::*;

/// Equal bits, or both NaN: which NaN payload an operation returns is not part of any
/// kernel's contract (IEEE 754 only asks for a quiet NaN), and nothing reads it.
fn same_bits(a: f32, b: f32) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

/// One lane vector from a per-lane function.
fn lanes(f: impl Fn(usize) -> f32) -> F8 {
    F8::from(std::array::from_fn::<f32, LANES, _>(f))
}

// ---------------------------------------------------------------------------------------------
// Trilinear interpolation

type InterpCase = ([f32; 8], [f32; 3]);

/// Runs the cases eight at a time (the last group padded with its first case) and compares
/// every lane with the scalar kernel. Returns how many results were finite.
fn check_interpolate(label: &str, cases: &[InterpCase]) -> usize {
    let mut finite = 0;
    for (k, chunk) in cases.chunks(LANES).enumerate() {
        let case = |l: usize| &chunk[if l < chunk.len() { l } else { 0 }];
        let c: [F8; 8] = std::array::from_fn(|i| lanes(|l| case(l).0[i]));
        let f: [F8; 3] = std::array::from_fn(|a| lanes(|l| case(l).1[a]));
        let got = arr(interpolate8(&c, f));
        for (l, (corners, frac)) in chunk.iter().enumerate() {
            let want = interpolate(corners, Vec3::from_array(*frac));
            assert!(
                same_bits(got[l], want),
                "{label} case {}: corners {corners:?} fractions {frac:?}: \
                 x8 {:?} ({:#010x}) vs scalar {want:?} ({:#010x})",
                k * LANES + l,
                got[l],
                got[l].to_bits(),
                want.to_bits()
            );
            finite += want.is_finite() as usize;
        }
    }
    finite
}

#[test]
fn interpolate8_matches_scalar_on_edge_cases() {
    let fracs = [
        0.0,
        -0.0,
        1.0,
        0.5,
        f32::from_bits(1), // the smallest subnormal
        f32::MIN_POSITIVE,
        1.0 - f32::EPSILON / 2.0, // the float just below 1
        0.25,
    ];
    let mut frac_triples = vec![];
    for &x in &fracs {
        for &y in &fracs {
            for &z in &fracs {
                frac_triples.push([x, y, z]);
            }
        }
    }
    let inf = f32::INFINITY;
    let patterns: Vec<(&str, [f32; 8])> = vec![
        ("all +0", [0.0; 8]),
        ("all -0", [-0.0; 8]),
        ("equal corners", [3.5; 8]),
        ("equal negative corners", [-0.125; 8]),
        ("a ramp", [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]),
        ("mixed signs", [-1.0, 1.0, -2.0, 2.0, 0.5, -0.5, 0.0, -0.0]),
        (
            "large",
            [1e30, -1e30, 3e38, -3e38, f32::MAX, f32::MIN, 1e38, 2e38],
        ),
        (
            "small",
            [
                1e-38,
                -1e-38,
                f32::MIN_POSITIVE,
                -f32::MIN_POSITIVE,
                f32::from_bits(1),
                -f32::from_bits(1),
                1e-45,
                0.0,
            ],
        ),
        (
            "mixed magnitudes",
            [1e20, 1e-20, -1e20, 1.0, 7.0, -1e-30, 1e10, 0.0],
        ),
        ("one +inf", [inf, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
        ("+inf far corner", [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, inf]),
        ("all +inf", [inf; 8]),
        ("all -inf", [-inf; 8]),
        (
            "+inf and -inf",
            [inf, -inf, inf, -inf, inf, -inf, inf, -inf],
        ),
        ("-inf on x", [1.0, -inf, 1.0, -inf, 1.0, -inf, 1.0, -inf]),
    ];
    let (mut total, mut finite) = (0, 0);
    for (name, c) in &patterns {
        let cases: Vec<InterpCase> = frac_triples.iter().map(|f| (*c, *f)).collect();
        finite += check_interpolate(name, &cases);
        total += cases.len();
    }
    // Every sign pattern of zero corners, at the fractions where a zero sign can survive.
    for signs in 0u32..256 {
        let c = std::array::from_fn(|i| if signs & (1 << i) != 0 { -0.0 } else { 0.0 });
        let fracs = [
            [0.0; 3],
            [1.0; 3],
            [-0.0; 3],
            [0.5, 0.0, 1.0],
            [1.0, -0.0, 0.5],
        ];
        let cases: Vec<InterpCase> = fracs.iter().map(|f| (c, *f)).collect();
        finite += check_interpolate(&format!("zero signs {signs:#010b}"), &cases);
        total += cases.len();
    }
    // The infinite patterns must also have produced some defined answers (an infinite corner
    // with a nonzero weight and no inf - inf), not only NaN.
    let inf_defined = patterns
        .iter()
        .filter(|(_, c)| c.iter().any(|v| v.is_infinite()))
        .flat_map(|(_, c)| {
            frac_triples
                .iter()
                .map(move |f| interpolate(c, Vec3::from_array(*f)))
        })
        .filter(|v| v.is_infinite())
        .count();
    assert!(finite > total / 2, "edge cases: {finite} of {total} finite");
    assert!(inf_defined > 0, "edge cases: no defined infinite result");
}

#[test]
fn interpolate8_matches_scalar_on_random_input() {
    let mut rng = Rng::new(0x1e7e);
    let mut cases = Vec::with_capacity(12_000);
    for k in 0..12_000 {
        let corner = |rng: &mut Rng| -> f32 {
            match k % 3 {
                // Field values as the cells hold them: distances of a few tens of voxels.
                0 => rng.range(-40.0, 40.0) as f32,
                // Any magnitude, both signs.
                1 => {
                    let m = rng.range(1.0, 10.0) * 10f64.powi(rng.below(61) as i32 - 30);
                    (if rng.below(2) == 0 { m } else { -m }) as f32
                }
                // Any finite bit pattern, subnormals included.
                _ => loop {
                    let v = f32::from_bits(rng.u64() as u32);
                    if v.is_finite() {
                        break v;
                    }
                },
            }
        };
        let c: [f32; 8] = std::array::from_fn(|_| corner(&mut rng));
        let f: [f32; 3] = std::array::from_fn(|_| match rng.below(10) {
            0 => 0.0,
            1 => 1.0,
            _ => rng.f64() as f32,
        });
        cases.push((c, f));
    }
    check_interpolate("random", &cases);
}

#[test]
fn gradient8_matches_scalar() {
    let mut rng = Rng::new(0x9dad);
    let mut cases: Vec<InterpCase> = vec![];
    // Flat, ramps along each axis, ties and signed zeros, then random corners and fractions.
    cases.push(([0.0; 8], [0.5; 3]));
    cases.push((
        [-0.0, 0.0, -0.0, 0.0, 0.0, -0.0, 0.0, -0.0],
        [0.0, 1.0, -0.0],
    ));
    for a in 0..3 {
        let c: [f32; 8] = std::array::from_fn(|k| ((k >> a) & 1) as f32 * 2.0 - 1.0);
        cases.push((c, [0.0, 0.5, 1.0]));
    }
    for _ in 0..4000 {
        let c: [f32; 8] = std::array::from_fn(|_| rng.range(-3.0, 3.0) as f32);
        let f: [f32; 3] = std::array::from_fn(|_| rng.f64() as f32);
        cases.push((c, f));
    }
    for (k, chunk) in cases.chunks(LANES).enumerate() {
        let case = |l: usize| &chunk[if l < chunk.len() { l } else { 0 }];
        let c: [F8; 8] = std::array::from_fn(|i| lanes(|l| case(l).0[i]));
        let f: [F8; 3] = std::array::from_fn(|a| lanes(|l| case(l).1[a]));
        let got = gradient8(&c, f).map(arr);
        for (l, (corners, frac)) in chunk.iter().enumerate() {
            let want = gradient(corners, Vec3::from_array(*frac));
            for a in 0..3 {
                assert!(
                    same_bits(got[a][l], want[a]),
                    "case {}: corners {corners:?} fractions {frac:?}: axis {a}: {} vs {}",
                    k * LANES + l,
                    got[a][l],
                    want[a]
                );
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// CSG programs

fn names() -> Vec<String> {
    ["a", "b", "c", "d"].map(String::from).to_vec()
}

fn random_expr(rng: &mut Rng, depth: u32) -> String {
    if depth == 0 || rng.below(4) == 0 {
        let name = ["a", "b", "c", "d"][rng.below(4)];
        return if rng.below(4) == 0 {
            format!("!{name}")
        } else {
            name.to_string()
        };
    }
    let op = ["|", "&", "-"][rng.below(3)];
    let e = format!(
        "({} {op} {})",
        random_expr(rng, depth - 1),
        random_expr(rng, depth - 1)
    );
    if rng.below(6) == 0 {
        format!("!{e}")
    } else {
        e
    }
}

/// One lane value: special values, exact ties with (or the negation of) an earlier slot, or
/// a plain random number.
fn slot_value(rng: &mut Rng, earlier: &[f32]) -> f32 {
    const SPECIAL: [f32; 10] = [
        0.0,
        -0.0,
        1.0,
        -1.0,
        0.5,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::MIN_POSITIVE,
        -1e-45,
        f32::MAX,
    ];
    match rng.below(8) {
        0 | 1 => SPECIAL[rng.below(SPECIAL.len())],
        2 | 3 if !earlier.is_empty() => {
            let v = earlier[rng.below(earlier.len())];
            if rng.below(2) == 0 { v } else { -v }
        }
        _ => rng.range(-10.0, 10.0) as f32,
    }
}

fn check_program(label: &str, src: &str, rng: &mut Rng, packs: usize) {
    let e = Expr::parse(src, &names()).unwrap_or_else(|err| panic!("{label}: {src}: {err:?}"));
    let mut slots = vec![];
    e.fields(&mut slots);
    let mut prog: Vec<Op> = vec![];
    e.compile(&slots, &mut prog);
    let n = slots.len();
    for k in 0..packs {
        // vals[lane][slot]
        let mut vals = [[0.0f32; 4]; LANES];
        for lane in vals.iter_mut() {
            for s in 0..n {
                lane[s] = slot_value(rng, &lane[..s]);
            }
        }
        let slot8: Vec<F8> = (0..n).map(|s| lanes(|l| vals[l][s])).collect();
        let got = arr(run8(&prog, &slot8));
        let (decider, negated) = decider8(&prog, &slot8);
        let (decider, negated) = (arr(decider), arr(negated));
        for l in 0..LANES {
            let want = run_value(&prog, &vals[l][..n]);
            // The deciding slot and its sign, for the gradient normal: ties keep the left
            // operand in both, so they agree exactly.
            let (_, slot, neg) = run(&prog, &vals[l][..n]);
            assert_eq!(
                (decider[l], negated[l].to_bits() != 0),
                (slot as f32, neg),
                "{label}: decider of {src} (ops {prog:?}) pack {k} lane {l}: slots {:?}",
                &vals[l][..n]
            );
            // `min` / `max` of +0 and -0 may return either operand (IEEE 754 minNum/maxNum);
            // `f32::min` and `vminps` choose differently on that tie. Only the sign of a zero
            // can differ, and the sample loop only asks `v <= 0`, true for both.
            let ok = same_bits(got[l], want)
                || ((got[l] <= 0.0) == (want <= 0.0)
                    && got[l].abs().to_bits() == want.abs().to_bits());
            assert!(
                ok,
                "{label}: program {src} (ops {prog:?}) pack {k} lane {l}: slots {:?}: \
                 x8 {:?} vs scalar {want:?}",
                &vals[l][..n],
                got[l]
            );
        }
    }
}

#[test]
fn run8_matches_run_value_on_fixed_programs() {
    let mut rng = Rng::new(8);
    for src in [
        "a",
        "!a",
        "!!a",
        "a | b",
        "a & b",
        "a - b",
        "a - a",
        "a | a",
        "a & !a",
        "!(a & !b)",
        "(a | b) - (c & d)",
        "a | b | c | d",
        "a & b & c & d",
        "a - b - c - d",
        "a | (b & (c - (d | (a & !b))))",
        "((((a | b) & c) - d) | !a) & (b - !c)",
    ] {
        check_program("fixed", src, &mut rng, 200);
    }
}

#[test]
fn run8_matches_run_value_on_random_programs() {
    let mut rng = Rng::new(0xc59);
    for k in 0..600 {
        let src = random_expr(&mut rng, 1 + (k % 5) as u32);
        check_program(&format!("random program {k}"), &src, &mut rng, 20);
    }
}

// ---------------------------------------------------------------------------------------------
// The safe inverse

/// The scalar twin: `1 / x`, with zero mapped to an infinity of its sign.
fn inverse_scalar(x: f32) -> f32 {
    if x == 0.0 {
        f32::INFINITY.copysign(x)
    } else {
        1.0 / x
    }
}

/// `word_bits` gives, lane by lane, the bit a shift of the word gives (the exact search's
/// open-voxel test for cells whose bits fit one word), for every index on every lane.
#[test]
fn word_bits_match_shifts() {
    let mut rng = Rng::new(0xb17);
    let words = [
        0u64,
        u64::MAX,
        1,
        1 << 63,
        1 << 31,
        1 << 32,
        0x5555_5555_5555_5555,
    ];
    for k in 0..4000 {
        let word = words.get(k).copied().unwrap_or_else(|| rng.u64());
        let index: [u32; LANES] = std::array::from_fn(|l| match k % 3 {
            0 => ((k * LANES + l) % 64) as u32,
            _ => rng.below(64) as u32,
        });
        let want = (0..LANES).fold(0, |m, l| m | (((word >> index[l]) & 1) as u32) << l);
        assert_eq!(word_bits(word, index), want, "{word:#x} at {index:?}");
    }
}

/// `flush_subnormal` on lanes and `GridRay::new` (its scalar twin, on each component) make
/// exactly the subnormals zero, of their sign, and keep every other value's bits.
#[test]
fn subnormals_are_flushed_to_zero_of_their_sign() {
    let mut rng = Rng::new(0xf1);
    let xs: Vec<f32> = (0..24_000)
        .map(|k| match k % 3 {
            0 => f32::from_bits(rng.u64() as u32),
            1 => f32::from_bits(rng.u64() as u32 & 0x807f_ffff), // subnormals and ±0
            _ => f32::from_bits(rng.u64() as u32 & 0x80ff_ffff), // the smallest normals too
        })
        .chain([
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            f32::from_bits(1),
            0.0,
            -0.0,
        ])
        .collect();
    for chunk in xs.chunks(LANES) {
        let v = lanes(|l| chunk.get(l).copied().unwrap_or(1.0));
        for (l, got) in arr(flush_subnormal(v)).iter().enumerate() {
            let x = arr(v)[l];
            let want = if x.is_subnormal() {
                0.0f32.copysign(x)
            } else {
                x
            };
            assert_eq!(got.to_bits(), want.to_bits(), "lane {l} of {x:e}");
            let r = GridRay::new(Vec3::ZERO, Vec3::new(x, -x, 1.0));
            let mine = [want.to_bits(), (-want).to_bits()];
            assert_eq!(
                [r.dir.x.to_bits(), r.dir.y.to_bits()],
                mine,
                "GridRay::new of {x:e}"
            );
        }
    }
}

fn check_inverse(label: &str, xs: &[f32]) {
    for chunk in xs.chunks(LANES) {
        let got = arr(inverse(lanes(|l| chunk[l % chunk.len()])));
        for (l, &x) in chunk.iter().enumerate() {
            let want = inverse_scalar(x);
            assert!(
                same_bits(got[l], want),
                "{label}: inverse({x:?} = {:#010x}): x8 {:?} vs scalar {want:?}",
                x.to_bits(),
                got[l]
            );
        }
    }
}

#[test]
fn inverse_matches_scalar() {
    let edge = [
        0.0,
        -0.0,
        1.0,
        -1.0,
        3.0,
        0.1,
        -7.25,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::MAX,
        f32::MIN,
        f32::MIN_POSITIVE,
        -f32::MIN_POSITIVE,
        f32::from_bits(1),
        -f32::from_bits(1),
        f32::from_bits(0x0040_0000), // a subnormal whose inverse is finite... or not
        f32::from_bits(0x007f_ffff), // the largest subnormal
        1e-39,
        -1e-39,
        2.9e-39, // just above 1 / f32::MAX
        f32::NAN,
    ];
    // The named answers first, so a wrong convention reads plainly.
    let at = |x: f32| arr(inverse(lanes(|_| x)))[0];
    assert_eq!(at(0.0), f32::INFINITY, "inverse(+0)");
    assert_eq!(at(-0.0), f32::NEG_INFINITY, "inverse(-0)");
    assert_eq!(
        at(f32::INFINITY).to_bits(),
        0.0f32.to_bits(),
        "inverse(+inf)"
    );
    assert_eq!(
        at(f32::NEG_INFINITY).to_bits(),
        (-0.0f32).to_bits(),
        "inverse(-inf)"
    );
    assert!(at(f32::NAN).is_nan(), "inverse(NaN)");
    check_inverse("edge", &edge);
    // Zeros in every lane position among other values: the select must not leak across lanes.
    for z in 0..LANES {
        let xs: Vec<f32> = (0..LANES)
            .map(|l| {
                if l == z {
                    if z % 2 == 0 { 0.0 } else { -0.0 }
                } else {
                    l as f32 - 3.5
                }
            })
            .collect();
        check_inverse(&format!("zero in lane {z}"), &xs);
    }
    let mut rng = Rng::new(0x1a7);
    let random: Vec<f32> = (0..40_000)
        .map(|k| match k % 4 {
            0 => f32::from_bits(rng.u64() as u32),
            1 => f32::from_bits(rng.u64() as u32 & 0x807f_ffff), // subnormals and ±0
            _ => rng.range(-100.0, 100.0) as f32,
        })
        .collect();
    check_inverse("random", &random);
}

// ---------------------------------------------------------------------------------------------
// Corner loads and box clipping

#[test]
fn gather_corners_matches_scalar_corners() {
    let mut rng = Rng::new(0x9a7);
    for side in [2usize, 3, 5, 9] {
        // Any bit pattern, NaN payloads included: loads must move bits unchanged.
        let block: Vec<f32> = (0..side * side * side)
            .map(|_| f32::from_bits(rng.u64() as u32))
            .collect();
        let s2 = side * side;
        let voxel = |rng: &mut Rng| {
            let v = [0; 3].map(|_| rng.below(side - 1));
            v[0] + side * (v[1] + side * v[2])
        };
        for k in 0..200 {
            // Lanes on distinct voxels, then all on one, then on the first and last voxels.
            let base: [usize; LANES] = match k % 4 {
                0 => [voxel(&mut rng); LANES],
                1 => std::array::from_fn(|l| {
                    if l % 2 == 0 {
                        0
                    } else {
                        s2 * side - s2 - side - 2
                    }
                }),
                _ => std::array::from_fn(|_| voxel(&mut rng)),
            };
            // All lanes, or some: the lanes left out read as 0.
            let lanes = if k % 3 == 0 {
                0xff
            } else {
                rng.below(256) as u32
            };
            let got = gather_corners(&block, &base.map(|b| b as u32), side, lanes).map(arr);
            for (l, &b) in base.iter().enumerate() {
                let want = if lanes & (1 << l) != 0 {
                    corners(&block, b, side)
                } else {
                    [0.0; 8]
                };
                for c in 0..8 {
                    assert_eq!(
                        got[c][l].to_bits(),
                        want[c].to_bits(),
                        "side {side} case {k} lane {l} base {b} corner {c}"
                    );
                }
            }
        }
    }
}

/// Compares `clip_box8` with `clip_box` lane by lane for eight rays and one box.
fn check_clip(label: &str, rays: &[GridRay; LANES], lo: Vec3, hi: Vec3) {
    let r8 = RayPacket::new(rays);
    let (enter, exit) = clip_box8(&r8, lo, hi);
    let hit = non_empty(enter, exit);
    let (enter, exit) = (arr(enter), arr(exit));
    for (l, r) in rays.iter().enumerate() {
        let want = clip_box(r.origin, r.dir, lo, hi);
        // A tie between a -0 and a +0 slab distance: `clip_box` keeps the first (strict `>`),
        // `max` on lanes returns the second. Only the sign of a zero distance can differ.
        let same = |a: f32, b: f32| a.to_bits() == b.to_bits() || (a == 0.0 && b == 0.0);
        let ok = match want {
            None => hit & (1 << l) == 0,
            Some((t0, t1, _)) => hit & (1 << l) != 0 && same(enter[l], t0) && same(exit[l], t1),
        };
        assert!(
            ok,
            "{label} lane {l}: origin {:?} dir {:?} box {lo:?}..{hi:?}: x8 [{:?}, {:?}] \
             (non-empty {}) vs scalar {want:?}",
            r.origin,
            r.dir,
            enter[l],
            exit[l],
            hit & (1 << l) != 0
        );
    }
}

#[test]
fn clip_box8_matches_clip_box() {
    let mut rng = Rng::new(0xc11b);
    let boxes = [
        (Vec3::ZERO, Vec3::splat(63.0)),
        (Vec3::new(28.0, 12.0, 32.0), Vec3::new(32.0, 16.0, 36.0)),
        (Vec3::new(60.0, 0.0, 4.0), Vec3::new(63.0, 4.0, 8.0)),
    ];
    for (b, &(lo, hi)) in boxes.iter().enumerate() {
        let mut cases = vec![random_cell_rays(&mut rng, lo, hi)];
        cases.extend(edge_cell_rays(&mut rng, lo, hi));
        // Origins inside the box, on its faces, and rays pointing away from it.
        cases.push(std::array::from_fn(|l| {
            let mut origin = rand_in(&mut rng, lo, hi);
            if l % 2 == 1 {
                origin[l % 3] = if l < 4 { lo[l % 3] } else { hi[l % 3] };
            }
            GridRay {
                origin,
                dir: rng.unit().as_vec3() * [1.0, -1.0][l / 4],
            }
        }));
        for _ in 0..200 {
            cases.push(std::array::from_fn(|_| {
                let centre = (lo + hi) * 0.5;
                let mut dir = rng.unit().as_vec3();
                if rng.below(4) == 0 {
                    dir[rng.below(3)] = [0.0, -0.0][rng.below(2)];
                }
                GridRay {
                    origin: centre + rng.unit().as_vec3() * (hi - lo).length() * 1.5,
                    dir,
                }
            }));
        }
        for (k, rays) in cases.iter().enumerate() {
            check_clip(&format!("box {b} packet {k}"), rays, lo, hi);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The exact search's cubics

/// `Cubic8::pieces` and `Cubic8::root` against `Cubic::pieces` and `Cubic::root`, bit for bit,
/// on the shapes their branches take (constant, linear, quadratic, a double turning point, a
/// zero `q`, turning points on the ends, ±0 and huge coefficients, empty and tiny pieces) and
/// on random cubics; and every root is within `ROOT_TOL` of its piece of the float64 root, on
/// its inside.
#[test]
fn exact_cubics_match_scalar() {
    let mut rng = Rng::new(0xc0b1c);
    let mut cases: Vec<([f32; 4], f32)> = vec![
        ([1.0, -1.0, 0.0, 0.0], 2.0),
        ([-0.5, 1.0, 0.0, 0.0], 1.0),
        ([0.0, 0.0, 0.0, 0.0], 1.0),
        ([-0.0, -0.0, 0.0, -0.0], 1.0),
        ([2.0, 0.0, 0.0, 0.0], 1.0),
        // a == 0, b != 0: one turning point.
        ([0.1, -1.0, 1.0, 0.0], 1.0),
        // A double turning point (disc == 0): (s - 0.5)^3 - 0.01.
        ([-0.135, 0.75, -1.5, 1.0], 1.0),
        // b == 0 and c == 0: q == 0.
        ([0.25, 0.0, 0.0, -1.0], 1.0),
        // Two turning points inside, three roots: (s-0.2)(s-0.5)(s-0.8).
        ([-0.08, 0.66, -1.5, 1.0], 1.0),
        // A turning point on the end.
        ([0.5, 0.0, -1.0, 0.0], 1.0),
        ([1e30, -3e30, 1e30, 1e29], 1.0),
        ([1e-38, -1e-38, 0.0, 0.0], 1.0),
        ([0.3, -1.0, 0.0, 0.0], 0.0),
        ([1e-7, -1.0, 0.0, 0.0], 1e-6),
        ([1.0, -2.0, 0.0, 0.0], 0.5),
    ];
    for _ in 0..4000 {
        let k = std::array::from_fn(|i| rng.range_f32(-1.0, 1.0) * [1.0, 2.0, 1.0, 0.5][i]);
        cases.push((k, rng.range_f32(0.0, 1.8)));
    }
    let (mut roots, mut changes) = (0, 0);
    for (n, chunk) in cases.chunks(LANES).enumerate() {
        let case = |l: usize| chunk[if l < chunk.len() { l } else { 0 }];
        let c8 = Cubic8(std::array::from_fn(|i| lanes(|l| case(l).0[i])));
        let len8 = lanes(|l| case(l).1);
        let (q8, f8) = c8.pieces(len8);
        for j in 0..3 {
            let change = lanes(|l| {
                let f = arr(f8[j])[l] <= 0.0;
                let g = arr(f8[j + 1])[l] <= 0.0;
                if f != g {
                    f32::from_bits(u32::MAX)
                } else {
                    0.0
                }
            });
            let got = arr(c8.root(q8[j], f8[j], q8[j + 1], f8[j + 1], change));
            for (l, &(k, len)) in chunk.iter().enumerate() {
                let c = Cubic(k);
                let (q, f) = c.pieces(len);
                for i in 0..4 {
                    assert!(
                        same_bits(arr(q8[i])[l], q[i]) && same_bits(arr(f8[i])[l], f[i]),
                        "case {}: {k:?} on [0, {len}]: pieces {:?} {:?} vs {q:?} {f:?}",
                        n * LANES + l,
                        q8.map(|x| arr(x)[l]),
                        f8.map(|x| arr(x)[l])
                    );
                }
                if !Cubic::changes(&f, j) {
                    continue;
                }
                changes += 1;
                let want = c.root(q[j], f[j], q[j + 1], f[j + 1]);
                assert!(
                    same_bits(got[l], want),
                    "case {}: {k:?} piece {j}: root {} vs {want}",
                    n * LANES + l,
                    got[l]
                );
                // The inside end, close to the float64 root of the piece.
                assert!(c.at(want) <= 0.0, "{k:?} piece {j}: {want} is outside");
                let k64 = k.map(f64::from);
                let at = |s: f64| ((k64[3] * s + k64[2]) * s + k64[1]) * s + k64[0];
                let (mut a, mut b) = (q[j] as f64, q[j + 1] as f64);
                let fa = at(a) <= 0.0;
                for _ in 0..200 {
                    let m = 0.5 * (a + b);
                    if (at(m) <= 0.0) == fa { a = m } else { b = m }
                }
                let width = (q[j + 1] - q[j]) as f64;
                let err = (want as f64 - a).abs();
                // Float rounding of the cubic's value bounds how close any f32 search gets.
                let noise = 1e-5 * k64.iter().map(|x| x.abs()).sum::<f64>().max(1e-30);
                assert!(
                    err <= width * isocast::sample::exact::ROOT_TOL as f64 * 1.01
                        + 4.0 * f32::EPSILON as f64 * (a.abs() + width)
                        || at(want as f64).abs() <= noise,
                    "case {}: {k:?} piece {j}: root {want} vs float64 {a} (piece width {width})",
                    n * LANES + l
                );
                roots += 1;
            }
        }
    }
    assert!(
        roots > 1000 && changes == roots,
        "{roots} roots of {changes} sign changes"
    );
}

// ---------------------------------------------------------------------------------------------
// Cell sampling

const SETTINGS_SAMPLES: [u32; 3] = [2, 3, 10];
const REFINES: [Refine; 6] = [
    Refine::None,
    Refine::Bisect,
    Refine::Secant,
    Refine::Neubauer,
    Refine::Adaptive,
    Refine::Exact,
];

/// Every method at every sample count, and the exact search's any-hit mode.
fn all_settings() -> Vec<SampleSettings> {
    let mut out = vec![];
    for samples in SETTINGS_SAMPLES {
        for refine in REFINES {
            out.push(SampleSettings::new(samples, refine));
        }
    }
    out.push(SampleSettings {
        any_hit: true,
        ..SampleSettings::new(10, Refine::Exact)
    });
    out
}

/// What a batch of cell checks met, so a test can insist that it met every outcome.
#[derive(Default, Debug)]
struct Seen {
    lanes: usize,
    hits: usize,
    entered: usize,
    misses: usize,
}

/// Samples `cell` for eight rays over their segments (`None`: the lane is left out of `want`)
/// with every setting, and compares each lane with the scalar sampler.
fn check_cell(
    label: &str,
    iso: &Isosurface,
    cell: u32,
    rays: &[GridRay; LANES],
    segs: &[Option<(f32, f32)>; LANES],
    seen: &mut Seen,
) {
    let want = (0..LANES).fold(0u32, |m, l| m | ((segs[l].is_some() as u32) << l));
    let a = lanes(|l| segs[l].map_or(0.0, |s| s.0));
    let b = lanes(|l| segs[l].map_or(0.0, |s| s.1));
    let r8 = RayPacket::new(rays);
    let scalar = CellSampler::new(&iso.cells, cell);
    let mut room = Corners8::default();
    for s in all_settings() {
        let h = first_hit_x8(&iso.cells, cell, &r8, a, b, want, &s, &mut room);
        let ctx = || {
            format!(
                "{label}: cell {cell} (lo {:?}, hi {:?}, {} slots, ops {:?}), samples {} refine {:?}",
                iso.cells.lo[cell as usize],
                iso.cells.hi[cell as usize],
                iso.cells.cell_slots(cell).len(),
                iso.cells.program(cell),
                s.samples,
                s.refine
            )
        };
        assert_eq!(h.hit & !want, 0, "{}: a lane outside want hit", ctx());
        assert_eq!(h.entered & !h.hit, 0, "{}: entered without a hit", ctx());
        for l in 0..LANES {
            let Some((t0, t1)) = segs[l] else { continue };
            let w = scalar.first_hit(&rays[l], t0, t1, &s);
            let got = (h.hit & (1 << l) != 0).then(|| Hit {
                t: h.t[l],
                cell,
                entered_inside: h.entered & (1 << l) != 0,
            });
            let same = match (got, w) {
                (None, None) => true,
                (Some(g), Some(w)) => {
                    g.t.to_bits() == w.t.to_bits() && g.entered_inside == w.entered_inside
                }
                _ => false,
            };
            assert!(
                same,
                "{}: lane {l}: ray origin {:?} dir {:?} segment [{t0:?}, {t1:?}]: \
                 x8 {got:?} vs scalar {w:?}",
                ctx(),
                rays[l].origin,
                rays[l].dir
            );
            if s.any_hit {
                // Any hit will do, but only where the nearest-hit search finds one.
                let nearest =
                    scalar.first_hit(&rays[l], t0, t1, &SampleSettings::new(10, s.refine));
                assert_eq!(
                    w.map(|h| (h.cell, h.entered_inside)),
                    nearest.map(|h| (h.cell, h.entered_inside)),
                    "{}: lane {l}: any hit {w:?} against the nearest {nearest:?}",
                    ctx()
                );
                if let Some(w) = w {
                    assert!(
                        t0 <= w.t && w.t <= t1,
                        "{}: lane {l}: {w:?} off [{t0}, {t1}]",
                        ctx()
                    );
                }
            }
            seen.lanes += 1;
            match w {
                Some(w) if w.entered_inside => seen.entered += 1,
                Some(_) => seen.hits += 1,
                None => seen.misses += 1,
            }
        }
    }
}

/// The segment of a ray in the cell's box, as the traversals clip it.
fn cell_segment(iso: &Isosurface, cell: u32, ray: &GridRay) -> Option<(f32, f32)> {
    let c = cell as usize;
    clip_box(ray.origin, ray.dir, iso.cells.lo[c], iso.cells.hi[c]).map(|(a, b, _)| (a, b))
}

fn rand_in(rng: &mut Rng, lo: Vec3, hi: Vec3) -> Vec3 {
    lo + (hi - lo) * Vec3::new(rng.f64() as f32, rng.f64() as f32, rng.f64() as f32)
}

/// Eight rays from random points around the cell aimed at random points inside it.
fn random_cell_rays(rng: &mut Rng, lo: Vec3, hi: Vec3) -> [GridRay; LANES] {
    let centre = (lo + hi) * 0.5;
    let diag = (hi - lo).length();
    std::array::from_fn(|_| {
        let origin = centre + rng.unit().as_vec3() * diag * rng.range(0.6, 3.0) as f32;
        let target = rand_in(rng, lo, hi);
        // Directions of any length: t is the world distance, not a unit parameter.
        let dir = (target - origin) * rng.range(0.05, 3.0) as f32;
        GridRay { origin, dir }
    })
}

/// Rays along the axes, with zero (and negative zero) components, in the cell's faces and
/// along its edges, and through its corners.
fn edge_cell_rays(rng: &mut Rng, lo: Vec3, hi: Vec3) -> Vec<[GridRay; LANES]> {
    let mut packets = vec![];
    // Axis-parallel, both signs, zero components +0 in one packet and -0 in the next.
    for zero in [0.0f32, -0.0] {
        packets.push(std::array::from_fn(|l| {
            let axis = l % 3;
            let sign = if l % 2 == 0 { 1.0 } else { -1.0 };
            let mut origin = rand_in(rng, lo, hi);
            origin[axis] = if sign > 0.0 {
                lo[axis] - 2.5
            } else {
                hi[axis] + 2.5
            };
            let mut dir = Vec3::splat(zero);
            dir[axis] = sign * [1.0, 0.5, 3.0][l % 3];
            GridRay { origin, dir }
        }));
    }
    // General directions with one or two components -0.0 (or +0.0), through inner points.
    packets.push(std::array::from_fn(|l| {
        let target = rand_in(rng, lo, hi);
        let mut dir = rng.unit().as_vec3();
        dir[l % 3] = if l < 4 { -0.0 } else { 0.0 };
        if l % 2 == 1 {
            dir[(l + 1) % 3] = -0.0;
        }
        GridRay {
            origin: target - dir * 6.0,
            dir,
        }
    }));
    // Rays lying in a face of the cell (one coordinate on the box, that component zero).
    packets.push(std::array::from_fn(|l| {
        let axis = l % 3;
        let mut target = rand_in(rng, lo, hi);
        target[axis] = if l < 4 { lo[axis] } else { hi[axis] };
        let mut dir = rng.unit().as_vec3();
        dir[axis] = if l % 2 == 0 { 0.0 } else { -0.0 };
        GridRay {
            origin: target - dir * 5.0,
            dir,
        }
    }));
    // Rays along an edge of the cell, and rays from outside through a corner only (their
    // segment in the box is a single point).
    packets.push(std::array::from_fn(|l| {
        let corner = Vec3::new(
            if l & 1 == 0 { lo.x } else { hi.x },
            if l & 2 == 0 { lo.y } else { hi.y },
            if l & 4 == 0 { lo.z } else { hi.z },
        );
        if l < 4 {
            let axis = l % 3;
            let mut dir = Vec3::ZERO;
            dir[axis] = 1.0;
            let mut origin = corner;
            origin[axis] = lo[axis] - 1.0;
            GridRay { origin, dir }
        } else {
            // Away from the box on every axis at the corner: only the corner is shared.
            let out = Vec3::new(
                if l & 1 == 0 { -1.0 } else { 1.0 },
                if l & 2 == 0 { -1.0 } else { 1.0 },
                if l & 4 == 0 { -1.0 } else { 1.0 },
            );
            let tangent = Vec3::new(out.y, -out.x, 0.0);
            let origin = corner + out * 0.25 + tangent * 3.0;
            GridRay {
                origin,
                dir: (corner - origin) * 0.5,
            }
        }
    }));
    packets
}

/// Cells of every kind: evenly spread over the stored cells, solid ones, and ones with more
/// slots than the 8-lane sampler takes.
fn test_cells(iso: &Isosurface, spread: usize) -> Vec<u32> {
    let n = iso.cells.len();
    let mut out: Vec<u32> = (0..spread.min(n))
        .map(|k| (k * n / spread.min(n)) as u32)
        .collect();
    let solid = (0..n as u32).filter(|&c| iso.cells.program(c).is_empty());
    out.extend(solid.take(4));
    let wide = (0..n as u32).filter(|&c| iso.cells.cell_slots(c).len() > 8);
    out.extend(wide.take(8));
    out.sort_unstable();
    out.dedup();
    out
}

fn check_scene_cells(label: &str, iso: &Isosurface, rng: &mut Rng, spread: usize, seen: &mut Seen) {
    for cell in test_cells(iso, spread) {
        let c = cell as usize;
        let (lo, hi) = (iso.cells.lo[c], iso.cells.hi[c]);
        let mut packets = vec![random_cell_rays(rng, lo, hi), random_cell_rays(rng, lo, hi)];
        packets.extend(edge_cell_rays(rng, lo, hi));
        for (k, rays) in packets.iter().enumerate() {
            let mut segs: [Option<(f32, f32)>; LANES] =
                std::array::from_fn(|l| cell_segment(iso, cell, &rays[l]));
            if k == 0 {
                // A degenerate segment a == b inside the cell, in one lane.
                if let Some((a, b)) = segs[3] {
                    let m = 0.5 * (a + b);
                    segs[3] = Some((m, m));
                }
            }
            check_cell(&format!("{label} packet {k}"), iso, cell, rays, &segs, seen);
        }
    }
}

#[test]
fn first_hit_x8_matches_scalar_on_builtin_scenes() {
    let mut rng = Rng::new(0xce11);
    let mut seen = Seen::default();
    for b in BUILTIN {
        let iso = build(&builtin(b.name));
        check_scene_cells(b.name, &iso, &mut rng, 48, &mut seen);
    }
    assert!(
        seen.hits > 1000 && seen.entered > 1000 && seen.misses > 1000,
        "every outcome is exercised: {seen:?}"
    );
}

#[test]
fn first_hit_x8_matches_scalar_on_random_scenes() {
    let mut rng = Rng::new(0x5ce9e);
    let mut seen = Seen::default();
    for k in 0..10 {
        let scene = parse(&random_scene_toml(&mut rng));
        let iso = build(&scene);
        check_scene_cells(&format!("random scene {k}"), &iso, &mut rng, 32, &mut seen);
    }
    assert!(
        seen.hits > 1000 && seen.entered > 500 && seen.misses > 1000,
        "every outcome is exercised: {seen:?}"
    );
}

/// Nine concentric-ish spheres, unioned: cells on the shell keep all nine fields, more than the
/// 8-lane sampler's slots, and take the per-lane scalar fallback.
fn nine_spheres() -> Scene {
    let mut fields = String::new();
    for i in 0..9 {
        let c = 16.0 + 0.05 * i as f64;
        fields += &format!(
            "s{i} = {{ sphere = {{ center = [{c}, 16, {}], radius = {} }} }}\n",
            32.0 - c,
            8.0 + 0.1 * i as f64
        );
    }
    parse(&format!("[grid]\ndims = [32, 32, 32]\n[fields]\n{fields}"))
}

#[test]
fn first_hit_x8_matches_scalar_on_cells_with_many_slots() {
    let iso = build(&nine_spheres());
    let wide = (0..iso.cells.len() as u32)
        .filter(|&c| iso.cells.cell_slots(c).len() > 8)
        .count();
    assert!(wide > 0, "the nine-sphere scene has cells with 9 slots");
    let mut rng = Rng::new(9);
    let mut seen = Seen::default();
    check_scene_cells("nine spheres", &iso, &mut rng, 24, &mut seen);
    assert!(
        seen.hits > 0 && seen.misses > 0,
        "every outcome is exercised: {seen:?}"
    );
}

// ---------------------------------------------------------------------------------------------
// RayPacket traversal

/// A packet of grid-space rays (`None`: no ray in that lane), clipped to the grid box with
/// `clip_box` and started at `t = max(enter, 0)`, as the single-ray `Renderer::first_hit` does
/// (the renderer's lane clip `clip_box8` is held to `clip_box` above).
fn packet(iso: &Isosurface, rays: &[Option<GridRay>; LANES]) -> RayPacket {
    let max = iso.cells.grid.grid_max().as_vec3();
    let mut lanes = [GridRay {
        origin: Vec3::ZERO,
        dir: Vec3::X,
    }; LANES];
    let (mut t0s, mut t1s, mut valid) = ([0.0; LANES], [0.0; LANES], 0);
    for (l, r) in rays.iter().enumerate() {
        let Some(g) = r else { continue };
        lanes[l] = *g;
        if let Some((enter, exit, _)) = clip_box(g.origin, g.dir, Vec3::ZERO, max) {
            let t0 = enter.max(0.0);
            if t0 <= exit {
                t0s[l] = t0;
                t1s[l] = exit;
                valid |= 1 << l;
            }
        }
    }
    RayPacket::with_ranges(&lanes, t0s, t1s, valid)
}

fn same_hit(a: &Option<Hit>, b: &Option<Hit>) -> bool {
    match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => {
            a.t.to_bits() == b.t.to_bits()
                && a.cell == b.cell
                && a.entered_inside == b.entered_inside
        }
        _ => false,
    }
}

/// Traces the packet with the `packet` and `hybrid` modes and every lane with the single-ray walk;
/// returns the number of lanes that hit.
fn check_packet(
    label: &str,
    iso: &Isosurface,
    p: &RayPacket,
    settings: &SampleSettings,
    scratch: &mut Scratch,
) -> usize {
    let linear = Linear::new(&iso.cells);
    let want: [Option<Hit>; LANES] = std::array::from_fn(|l| {
        if p.valid & (1 << l) == 0 {
            return None;
        }
        (iso.accel).trace(iso.query(settings), &p.lane(l), p.t0[l], p.t1[l], scratch)
    });
    for name in ["packet", "hybrid"] {
        let v = traverse::find(name).expect("packet modes are registered");
        let found = (v.trace)(&*iso.accel, iso.query(settings), p, scratch);
        check_gradients(&format!("{label}: {name}"), iso, p, &found);
        let got = found.hits();
        for l in 0..LANES {
            // By the tie rule the packet picks the cell the single ray picks, to the bit.
            if same_hit(&got[l], &want[l]) {
                continue;
            }
            // The brute-force list as a third opinion, for the report.
            let (ray, q) = (p.lane(l), iso.query(settings));
            let reference = linear.trace(q, &ray, p.t0[l], p.t1[l], scratch);
            panic!(
                "{label}: {name} lane {l} (valid {:#04x}, samples {} refine {:?}): \
                 ray origin {:?} dir {:?}, t [{:?}, {:?}]: packet {:?} vs kd {:?} \
                 (linear {reference:?})",
                p.valid,
                settings.samples,
                settings.refine,
                p.lane(l).origin,
                p.lane(l).dir,
                p.t0[l],
                p.t1[l],
                got[l],
                want[l]
            );
        }
    }
    want.iter().filter(|h| h.is_some()).count()
}

/// The gradients a packet variant hands over for its `graded` lanes give the normals that
/// `gradient_normals8` finds from scratch, bit for bit; returns the number of graded lanes.
fn check_gradients(label: &str, iso: &Isosurface, p: &RayPacket, found: &PacketHits) -> usize {
    let (mut t, mut cell, mut hit) = ([0.0; LANES], [0; LANES], 0u32);
    for (l, h) in found.hits().iter().enumerate() {
        if let Some(h) = h {
            (t[l], cell[l], hit) = (h.t, h.cell, hit | 1 << l);
        }
    }
    assert_eq!(
        found.graded & !hit,
        0,
        "{label}: a graded lane without a hit"
    );
    let mut room = Corners8::default();
    let known = (found.grad, found.graded);
    let (given, given_done) = gradient_normals8(&iso.cells, p, &t, &cell, hit, &mut room, known);
    let none = ([F8::splat(0.0); 3], 0);
    let (fresh, fresh_done) = gradient_normals8(&iso.cells, p, &t, &cell, hit, &mut room, none);
    assert_eq!(given_done, fresh_done, "{label}: lanes with a normal");
    let (given, fresh) = (given.map(arr), fresh.map(arr));
    for l in 0..LANES {
        if fresh_done & (1 << l) != 0 {
            let bits = |n: &[[f32; LANES]; 3]| n.map(|a| a[l].to_bits());
            assert_eq!(bits(&given), bits(&fresh), "{label}: lane {l} normal");
        }
    }
    found.graded.count_ones() as usize
}

/// Every 4×2 block of a camera's primary rays, blocks at the image edge with lanes missing.
fn check_frame(
    label: &str,
    iso: &Isosurface,
    scene: &Scene,
    spec: Option<&CameraSpec>,
    settings: &SampleSettings,
) -> usize {
    let (w, h) = (42, 31);
    let cam = camera_for(scene, spec, w, h);
    let mut scratch = Scratch::default();
    let mut hits = 0;
    for by in (0..h).step_by(2) {
        for bx in (0..w).step_by(4) {
            let rays: [Option<GridRay>; LANES] = std::array::from_fn(|l| {
                let (x, y) = (bx + l as u32 % 4, by + l as u32 / 4);
                (x < w && y < h).then(|| cam.ray(x, y).to_grid(&scene.grid.frame))
            });
            let p = packet(iso, &rays);
            hits += check_packet(
                &format!("{label} block ({bx}, {by})"),
                iso,
                &p,
                settings,
                &mut scratch,
            );
        }
    }
    hits
}

fn settings_for(k: usize) -> SampleSettings {
    SampleSettings::new(
        SETTINGS_SAMPLES[(k / REFINES.len()) % SETTINGS_SAMPLES.len()],
        REFINES[k % REFINES.len()],
    )
}

/// A camera with its eye inside the grid: every ray starts at `t = 0`.
fn inside_camera(rng: &mut Rng) -> CameraSpec {
    let eye = DVec3::splat(32.0) + rng.unit() * rng.range(3.0, 25.0);
    CameraSpec {
        eye,
        target: eye + rng.unit(),
        up: rng.unit(),
        fov_y: 70.0,
    }
}

#[test]
fn packet_samplers_hand_over_the_renderers_gradients() {
    // With the fixed samples the packet sampler keeps its cells' corners, and the exact
    // search the corners of each hit's voxel, so both grade most of the packet walk's hits;
    // each graded normal must be the one found from scratch. The built-in scenes from their cameras, and the
    // OpenVDB dragon (many small cells, hits on their faces) where the data is there.
    let mut scenes: Vec<Scene> = BUILTIN.iter().map(|b| builtin(b.name)).collect();
    let d = isocast::scene::data::find("dragon-vdb").expect("a data scene");
    if has_data(d.file) {
        let limits = isocast::scene::LoadLimits::default();
        scenes.push(Scene::load_data(d, &data_dir(), &limits).unwrap());
    }
    for scene in &scenes {
        let iso = build_with(scene, 4);
        for refine in [Refine::Bisect, Refine::Exact] {
            let settings = SampleSettings::new(10, refine);
            let (w, h) = (64, 48);
            let cam = camera_for(scene, None, w, h);
            let mut scratch = Scratch::default();
            let (mut hits, mut graded) = (0, 0);
            for v in ["packet", "hybrid"] {
                let trace = traverse::find(v)
                    .expect("packet modes are registered")
                    .trace;
                for by in (0..h).step_by(2) {
                    for bx in (0..w).step_by(4) {
                        let rays: [Option<GridRay>; LANES] = std::array::from_fn(|l| {
                            let (x, y) = (bx + l as u32 % 4, by + l as u32 / 4);
                            Some(cam.ray(x, y).to_grid(&scene.grid.frame))
                        });
                        let p = packet(&iso, &rays);
                        let q = iso.query(&settings);
                        let found = trace(&*iso.accel, q, &p, &mut scratch);
                        let label = format!("{} {refine:?} {v} block ({bx}, {by})", scene.name);
                        let g = check_gradients(&label, &iso, &p, &found);
                        // The hybrid samples cells few lanes pass one by one, ungraded.
                        if v == "packet" {
                            hits += found.hits().iter().filter(|h| h.is_some()).count();
                            graded += g;
                        }
                    }
                }
            }
            assert!(
                graded * 2 > hits,
                "{} {refine:?}: {graded} of {hits} hits graded",
                scene.name
            );
        }
    }
}

#[test]
fn packets_match_single_rays_on_builtin_scenes() {
    let mut rng = Rng::new(0xb10c);
    let mut hits = 0;
    for (k, b) in BUILTIN.iter().enumerate() {
        let scene = builtin(b.name);
        for leaf in [1, 4, 16] {
            let iso = build_with(&scene, leaf);
            let s = settings_for(k + leaf as usize);
            let label = format!("{} leaf {leaf}", b.name);
            hits += check_frame(&format!("{label} default camera"), &iso, &scene, None, &s);
            let spec = random_camera(&mut rng, &scene);
            hits += check_frame(
                &format!("{label} camera {spec:?}"),
                &iso,
                &scene,
                Some(&spec),
                &s,
            );
            let spec = inside_camera(&mut rng);
            hits += check_frame(
                &format!("{label} inside {spec:?}"),
                &iso,
                &scene,
                Some(&spec),
                &s,
            );
        }
    }
    assert!(hits > 10_000, "{hits} hits");
}

#[test]
fn packets_match_single_rays_on_random_scenes() {
    let mut rng = Rng::new(0x9ac7e7);
    let mut hits = 0;
    for k in 0..20 {
        let scene = parse(&random_scene_toml(&mut rng));
        let iso = build_with(&scene, [1, 2, 4, 8][k % 4]);
        let s = settings_for(k);
        // A camera outside the grid, then one inside it.
        let outside = random_camera(&mut rng, &scene);
        for (at, spec) in [("", outside), ("inside ", inside_camera(&mut rng))] {
            let label = format!("random scene {k} {at}{spec:?}");
            hits += check_frame(&label, &iso, &scene, Some(&spec), &s);
        }
    }
    assert!(hits > 5_000, "{hits} hits");
}

/// Scenes for the hand-made packets: the built-ins and a few random ones.
fn packet_scenes(rng: &mut Rng) -> Vec<(String, Scene)> {
    let mut out: Vec<(String, Scene)> = BUILTIN
        .iter()
        .map(|b| (b.name.to_string(), builtin(b.name)))
        .collect();
    for k in 0..4 {
        out.push((format!("random scene {k}"), parse(&random_scene_toml(rng))));
    }
    out
}

/// One of the `packet_scenes`, built, as the hand-made packet tests see it.
struct PacketScene<'a> {
    name: &'a str,
    scene: &'a Scene,
    iso: &'a Isosurface,
    scratch: &'a mut Scratch,
    hits: usize,
}

impl PacketScene<'_> {
    /// A grid-space lane from world `origin` along world `dir`.
    fn ray(&self, origin: DVec3, dir: DVec3) -> Option<GridRay> {
        Some(Ray { origin, dir }.to_grid(&self.scene.grid.frame))
    }

    /// The packet of `rays` (see `packet`).
    fn packet(&self, rays: &[Option<GridRay>; LANES]) -> RayPacket {
        packet(self.iso, rays)
    }

    /// `check_packet` under the label `"{scene name} {label}"`; counts the lanes that hit.
    fn check(&mut self, label: &str, p: &RayPacket, settings: &SampleSettings) {
        let label = format!("{} {label}", self.name);
        self.hits += check_packet(&label, self.iso, p, settings, self.scratch);
    }
}

/// Runs `body` on each of the `packet_scenes` drawn from `seed`, with that generator; more
/// than `min_hits` lanes must hit over all scenes, or the packets missed what they aim at.
fn for_packet_scenes(seed: u64, min_hits: usize, mut body: impl FnMut(&mut Rng, &mut PacketScene)) {
    let mut rng = Rng::new(seed);
    let mut scratch = Scratch::default();
    let mut hits = 0;
    for (name, scene) in packet_scenes(&mut rng) {
        let iso = build(&scene);
        let mut on = PacketScene {
            name: &name,
            scene: &scene,
            iso: &iso,
            scratch: &mut scratch,
            hits: 0,
        };
        body(&mut rng, &mut on);
        hits += on.hits;
    }
    assert!(hits > min_hits, "{hits} hits");
}

#[test]
fn packets_with_mixed_signs_and_invalid_lanes_match_single_rays() {
    for_packet_scenes(0x317, 1000, |rng, on| {
        let centre = DVec3::splat(32.0);
        for k in 0..60 {
            let s = settings_for(k);
            // Eight unrelated rays, from outside or inside the grid: signs disagree.
            let rays: [Option<GridRay>; LANES] = std::array::from_fn(|_| {
                let origin = centre + rng.unit() * rng.range(0.0, 80.0);
                let target = centre + rng.unit() * rng.range(0.0, 20.0);
                on.ray(origin, (target - origin).normalize())
            });
            let mut p = on.packet(&rays);
            on.check(&format!("mixed {k}"), &p, &s);
            // Some lanes switched off, their rays left in place.
            p.valid &= rng.u64() as u32;
            on.check(&format!("mixed {k} masked"), &p, &s);

            // Coherent rays from one eye, one lane pointing the other way but invalid: its
            // sign must not split the packet, and its result must stay None.
            let eye = centre + rng.unit() * 90.0;
            let aim = centre + rng.unit() * 10.0;
            let mut rays: [Option<GridRay>; LANES] = std::array::from_fn(|_| {
                let target = aim + rng.unit() * 3.0;
                on.ray(eye, (target - eye).normalize())
            });
            let odd = rng.below(LANES);
            rays[odd] = on.ray(eye, (eye - aim).normalize());
            let mut p = on.packet(&rays);
            p.valid &= !(1 << odd);
            on.check(&format!("coherent {k} invalid lane {odd}"), &p, &s);
            // No valid lane at all (no hits to count).
            p.valid = 0;
            on.check(&format!("coherent {k} none valid"), &p, &s);
        }
    });
}

#[test]
fn packets_along_the_axes_match_single_rays() {
    for_packet_scenes(0xa815, 500, |rng, on| {
        for axis in 0..3 {
            for sign in [1.0, -1.0] {
                for k in 0..12 {
                    let s = settings_for(k);
                    // Origins outside the grid on the entry side, the other coordinates either
                    // random or on cell faces (multiples of 4, off the split planes at 32).
                    let rays: [Option<GridRay>; LANES] = std::array::from_fn(|l| {
                        let mut o = DVec3::new(
                            rng.range(1.0, 62.0),
                            rng.range(1.0, 62.0),
                            rng.range(1.0, 62.0),
                        );
                        if (k + l) % 2 == 0 {
                            o = (o / 4.0).round() * 4.0;
                            o = DVec3::select(o.cmpeq(DVec3::splat(32.0)), o + 4.0, o);
                        }
                        o[axis] = if sign > 0.0 { -5.0 } else { 70.0 };
                        let mut d = DVec3::ZERO;
                        d[axis] = sign;
                        on.ray(o, d)
                    });
                    let label = format!("along axis {axis} sign {sign} packet {k}");
                    on.check(&label, &on.packet(&rays), &s);
                }
            }
        }
    });
}

#[test]
fn packets_with_zero_and_negative_zero_components_match_single_rays() {
    for_packet_scenes(0x2e60, 300, |rng, on| {
        for k in 0..48 {
            let s = settings_for(k);
            // One shared sign pattern; components zeroed as +0 or -0 (each counts with its
            // sign bit, so a packet holds one kind), origins off the split planes.
            let zero = if k % 2 == 0 { 0.0 } else { -0.0 };
            let zeroed = [k % 3, (k / 3) % 3];
            let base = rng.unit();
            let rays: [Option<GridRay>; LANES] = std::array::from_fn(|_| {
                let mut d = (base + rng.unit() * 0.2).normalize();
                for &a in &zeroed[..1 + k % 2] {
                    d[a] = zero;
                }
                let d = d.normalize();
                let target = DVec3::new(
                    rng.range(1.0, 62.0),
                    rng.range(1.0, 62.0),
                    rng.range(1.0, 62.0),
                );
                on.ray(target - d * 80.0, d)
            });
            on.check(&format!("zero components {k}"), &on.packet(&rays), &s);
        }
    });
}

/// Packets whose rays start exactly on the plane `axis = 32` (the root split of the 64³
/// scenes), each lane with a nonzero component on that axis: from outside the grid (they enter
/// later, at `t0 > 0`) or, with `inside`, from points inside the grid (`t0 = 0` on the plane).
fn check_starting_on_split_planes(seed: u64, inside: bool) {
    for_packet_scenes(seed, 300, |rng, on| {
        for axis in 0..3 {
            for k in 0..16 {
                let s = settings_for(k);
                let base = rng.unit();
                let rays: [Option<GridRay>; LANES] = std::array::from_fn(|_| {
                    let d = (base + rng.unit() * 0.15).normalize();
                    let mut o = if inside {
                        DVec3::new(
                            rng.range(2.0, 61.0),
                            rng.range(2.0, 61.0),
                            rng.range(2.0, 61.0),
                        )
                    } else {
                        // Behind the grid on every other axis, so the ray enters it later.
                        let back = DVec3::select(d.cmpgt(DVec3::ZERO), DVec3::ONE, -DVec3::ONE);
                        DVec3::splat(32.0) - back * 40.0
                    };
                    o[axis] = 32.0;
                    on.ray(o, d)
                });
                let label = format!("starting on plane {axis} = 32 (inside {inside}), packet {k}");
                on.check(&label, &on.packet(&rays), &s);
            }
        }
    });
}

#[test]
fn packets_entering_from_split_planes_match_single_rays() {
    check_starting_on_split_planes(0x5b11, false);
}

/// An origin exactly on a split plane at `t0 = 0`: every walk also enters the child behind the
/// plane with the empty range `[0, 0]` and samples the cells the ray touches only at its start,
/// as `linear` does (a start inside the solid is a hit at 0). A `-0.0` entry is made `+0.0`
/// so that the bits agree. These cases once differed between `kd` and the packet walks.
#[test]
fn packets_starting_on_split_planes_inside_the_grid_match_single_rays() {
    check_starting_on_split_planes(0x5b12, true);
}

/// Packets lying in the plane `axis = 32`: that component is exactly `zero` (`+0.0` or
/// `-0.0`), so they never cross it and run along the shared faces of the cells on both sides.
fn check_lying_in_split_planes(seed: u64, zero: f32) {
    for_packet_scenes(seed, 100, |rng, on| {
        for axis in 0..3 {
            for k in 0..16 {
                let s = settings_for(k);
                let base = rng.unit();
                let rays: [Option<GridRay>; LANES] = std::array::from_fn(|_| {
                    let mut d = base + rng.unit() * 0.15;
                    d[axis] = 0.0;
                    let mut d = d.normalize();
                    d[axis] = zero as f64;
                    let mut target = DVec3::new(
                        rng.range(8.0, 56.0),
                        rng.range(8.0, 56.0),
                        rng.range(8.0, 56.0),
                    );
                    target[axis] = 32.0;
                    on.ray(target - d * 80.0, d)
                });
                let label = format!("in plane {axis} = 32 ({zero:?} component), packet {k}");
                on.check(&label, &on.packet(&rays), &s);
            }
        }
    });
}

#[test]
fn packets_lying_in_split_planes_match_single_rays() {
    check_lying_in_split_planes(0x91a7e, 0.0);
}

/// A ray in a split plane with that component `-0.0`: every walk keeps it below the plane, the
/// side `linear` meets first (lower cell index); the sign bit alone must not pick the side.
#[test]
fn packets_lying_in_split_planes_with_negative_zero_match_single_rays() {
    check_lying_in_split_planes(0x91a7f, -0.0);
}

// ---------------------------------------------------------------------------------------------
// Gradient normals on lanes

/// Packets whose lanes hit points of one to three cells (near and on their faces, edges and
/// corners, where the clamp and the voxel search have their edge cases), compared lane by
/// lane with the scalar normal of `method` (gradient or smooth). Returns how many lanes the
/// lanes' version took.
fn check_normals(
    label: &str,
    iso: &Isosurface,
    rng: &mut Rng,
    cells: &[u32],
    method: NormalMethod,
) -> usize {
    let mut taken = 0;
    let mut room = Corners8::default();
    for round in 0..cells.len() * 6 {
        let group: Vec<u32> = (0..1 + round % 3)
            .map(|_| cells[rng.below(cells.len())])
            .collect();
        let cell: [u32; LANES] = std::array::from_fn(|l| group[l % group.len()]);
        let mut t = [0.0f32; LANES];
        let rays: [GridRay; LANES] = std::array::from_fn(|l| {
            let c = cell[l] as usize;
            let (lo, hi) = (iso.cells.lo[c], iso.cells.hi[c]);
            // A point of the cell, sometimes snapped to a face or just past it (clamped).
            let mut target = rand_in(rng, lo, hi);
            if l % 4 == 0 {
                let a = rng.below(3);
                target[a] = if rng.below(2) == 0 {
                    lo[a]
                } else {
                    hi[a] + 1e-3
                };
            }
            let origin = target + rng.unit().as_vec3() * rng.range(2.0, 40.0) as f32;
            let dir = (target - origin) * rng.range(0.05, 3.0) as f32;
            t[l] = 1.0;
            GridRay { origin, dir }
        });
        let lanes_wanted = (rng.below(255) + 1) as u32;
        let packet = RayPacket::new(&rays);
        let (normals, done) = match method {
            NormalMethod::Gradient => gradient_normals8(
                &iso.cells,
                &packet,
                &t,
                &cell,
                lanes_wanted,
                &mut room,
                ([F8::splat(0.0); 3], 0),
            ),
            NormalMethod::Smooth => smooth_normals8(&iso.cells, &packet, &t, &cell, lanes_wanted),
            _ => unreachable!("no lane twin"),
        };
        assert_eq!(
            done & !lanes_wanted,
            0,
            "{label}: only wanted lanes are done"
        );
        let normals = normals.map(arr);
        for l in 0..LANES {
            if lanes_wanted & (1 << l) == 0 {
                continue;
            }
            let hit = Hit {
                t: t[l],
                cell: cell[l],
                entered_inside: false,
            };
            let want = isocast::shade::normal(&iso.cells, &hit, &rays[l], None, method);
            if done & (1 << l) == 0 {
                // Left to the scalar normal: a cell of many fields, a solid cell, or no
                // gradient there (the normal then faces the viewer).
                let slots = iso.cells.cell_slots(cell[l]).len();
                let spacing = iso.cells.grid.frame.spacing.as_vec3();
                let facing = -(rays[l].dir * spacing).normalize();
                assert!(
                    slots > 4
                        || iso.cells.program(cell[l]).is_empty()
                        || want.to_array().map(f32::to_bits) == facing.to_array().map(f32::to_bits),
                    "{label}: lane {l} left out, with the scalar normal {want}"
                );
                continue;
            }
            taken += 1;
            let got = Vec3::new(normals[0][l], normals[1][l], normals[2][l]);
            assert_eq!(
                got.to_array().map(f32::to_bits),
                want.to_array().map(f32::to_bits),
                "{label} round {round} lane {l}: cell {} ray {:?}: {got} vs {want}",
                cell[l],
                rays[l]
            );
        }
    }
    taken
}

fn lane_normals_match_normal(method: NormalMethod, seed: u64) {
    let mut rng = Rng::new(seed);
    let mut taken = 0;
    for b in BUILTIN {
        let iso = build(&builtin(b.name));
        taken += check_normals(b.name, &iso, &mut rng, &test_cells(&iso, 40), method);
    }
    for k in 0..6 {
        let scene = parse(&random_scene_toml(&mut rng));
        let iso = build(&scene);
        taken += check_normals(
            &format!("random scene {k}"),
            &iso,
            &mut rng,
            &test_cells(&iso, 24),
            method,
        );
    }
    let iso = build(&nine_spheres());
    taken += check_normals(
        "nine spheres",
        &iso,
        &mut rng,
        &test_cells(&iso, 24),
        method,
    );
    assert!(taken > 5000, "{taken} lanes compared");
}

#[test]
fn gradient_normals8_match_normal() {
    lane_normals_match_normal(NormalMethod::Gradient, 0x40a1);
}

#[test]
fn smooth_normals8_match_normal() {
    lane_normals_match_normal(NormalMethod::Smooth, 0x5e07);
}

// ---------------------------------------------------------------------------------------------
// Phong on lanes

#[test]
fn phong_shade8_matches_shade() {
    use isocast::scene::{Light, Material};
    use isocast::shade::Phong;
    let mut rng = Rng::new(0x9404);
    let mut lit_lanes = 0;
    for k in 0..400 {
        let lights: Vec<Light> = (0..1 + k % 3)
            .map(|_| Light {
                position: rng.unit() * rng.range(1.0, 200.0),
                color: Vec3::new(rng.f32(), rng.f32(), rng.f32()),
            })
            .collect();
        // Whole exponents (powers by squaring, including 0 and 1) and a fractional one.
        let shininess = [0.0, 1.0, 2.0, 7.0, 32.0, 100.0, 12.5][k % 7];
        let material = Material {
            color: Vec3::new(rng.f32(), rng.f32(), rng.f32()),
            ambient: rng.f32() * 0.2,
            diffuse: rng.f32(),
            specular: rng.f32(),
            shininess,
        };
        let phong = Phong::new(&lights, &material, rng.unit() * 5.0);
        let eye = rng.unit() * rng.range(10.0, 100.0);
        let dirs: [Vec3; LANES] = std::array::from_fn(|_| rng.unit().as_vec3().normalize());
        let t: [f32; LANES] = std::array::from_fn(|_| rng.range(0.0, 150.0) as f32);
        // Normals of either orientation (facing away from the viewer is flipped), and one
        // lane whose normal is the view direction's exact opposite.
        let mut normals: [Vec3; LANES] = std::array::from_fn(|_| rng.unit().as_vec3().normalize());
        normals[7] = -dirs[7];
        let got = phong
            .shade8(
                eye,
                &std::array::from_fn(|a| lanes(|l| dirs[l][a])),
                F8::from(t),
                &std::array::from_fn(|a| lanes(|l| normals[l][a])),
            )
            .map(arr);
        for l in 0..LANES {
            let p = eye + dirs[l].as_dvec3() * t[l] as f64;
            let want = phong.shade(p, normals[l], dirs[l], |_, _, _| true);
            let got = Vec3::new(got[0][l], got[1][l], got[2][l]);
            if want.cmpgt(material.color * material.ambient).any() {
                lit_lanes += 1;
            }
            assert_eq!(
                got.to_array().map(f32::to_bits),
                want.to_array().map(f32::to_bits),
                "case {k} lane {l}: {got} vs {want}"
            );
        }
    }
    assert!(lit_lanes > 1000, "{lit_lanes} lit lanes");
}

//! Self-tests of the exact reference (`support/exact.rs`) that the render tests trust: span
//! endpoints are zeros of the exact distance, span interiors inside and gaps outside, dense
//! sampling agrees with span membership, normals match the numeric gradient, CSG span algebra
//! agrees with min / max of distances, and hand-made first hits (clip faces, zero components).

#[path = "support/exact.rs"]
mod exact;

use exact::*;
use glam::DVec3;

// ---- tiny deterministic RNG (no dev-dependencies) ----
/// Seeds can be varied with EXACT_SEED to run the random tests on other draws.
fn seed(base: u64) -> u64 {
    base ^ std::env::var("EXACT_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0)
}

struct Rng(u64);
impl Rng {
    fn u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        z ^ (z >> 31)
    }
    fn f(&mut self) -> f64 {
        (self.u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.f()
    }
    fn below(&mut self, n: usize) -> usize {
        (self.u64() % n as u64) as usize
    }
    fn vec(&mut self, a: f64, b: f64) -> DVec3 {
        DVec3::new(self.range(a, b), self.range(a, b), self.range(a, b))
    }
    fn unit(&mut self) -> DVec3 {
        loop {
            let v = self.vec(-1.0, 1.0);
            let l = v.length_squared();
            if l > 1e-4 && l <= 1.0 {
                return v / l.sqrt();
            }
        }
    }
    /// Mostly generic directions, sometimes exact axis directions or axis-plane directions,
    /// because zero components are where slab code produces NaNs.
    fn dir(&mut self) -> DVec3 {
        match self.below(10) {
            0 => {
                let mut v = DVec3::ZERO;
                v[self.below(3)] = if self.below(2) == 0 { 1.0 } else { -1.0 };
                v
            }
            1 => {
                let mut v = self.unit();
                v[self.below(3)] = 0.0;
                v.normalize()
            }
            _ => self.unit(),
        }
    }
}

fn rand_prim(rng: &mut Rng, scale: f64, kind: usize) -> Prim {
    let c = rng.vec(-1.0, 1.0) * scale;
    match kind {
        0 => Prim::Sphere {
            center: c,
            radius: rng.range(0.2, 1.5) * scale,
        },
        1 => {
            let h = rng.vec(0.1, 1.5) * scale;
            Prim::Box {
                min: c - h,
                max: c + h,
            }
        }
        2 | 3 => Prim::Cylinder {
            center: c,
            axis: if rng.below(3) == 0 {
                DVec3::AXES[rng.below(3)] * 2.0
            } else {
                rng.unit() * rng.range(0.5, 3.0)
            },
            radius: rng.range(0.2, 1.2) * scale,
            height: (kind == 3).then(|| rng.range(0.2, 3.0) * scale),
        },
        4 => Prim::Plane {
            point: c,
            normal: if rng.below(3) == 0 {
                DVec3::AXES[rng.below(3)]
            } else {
                rng.unit() * 3.0
            },
        },
        _ => {
            let major = rng.range(0.3, 1.5) * scale;
            // Mostly ring tori, some horn/spindle ones (minor >= major).
            let minor = if rng.below(6) == 0 {
                major * rng.range(1.0, 1.6)
            } else {
                major * rng.range(0.05, 0.9)
            };
            Prim::Torus {
                center: c,
                axis: if rng.below(3) == 0 {
                    DVec3::AXES[rng.below(3)]
                } else {
                    rng.unit() * rng.range(0.5, 3.0)
                },
                major,
                minor,
            }
        }
    }
}

fn rand_ray(rng: &mut Rng, scale: f64) -> (DVec3, DVec3) {
    let o = rng.vec(-4.0, 4.0) * scale;
    let d = if rng.below(3) == 0 {
        rng.dir()
    } else {
        // Aim near the prims so most rays hit something.
        (rng.vec(-1.5, 1.5) * scale - o).normalize()
    };
    // Sometimes snap the origin onto a coordinate to get rays in exact axis planes.
    let mut o = o;
    if rng.below(8) == 0 {
        o[rng.below(3)] = 0.0;
    }
    (o, d)
}

fn num_grad(f: &dyn Fn(DVec3) -> f64, p: DVec3, h: f64) -> DVec3 {
    let mut g = DVec3::ZERO;
    for k in 0..3 {
        let e = DVec3::AXES[k] * h;
        g[k] = (f(p + e) - f(p - e)) / (2.0 * h);
    }
    g
}

fn inside(spans: &[Span], t: f64) -> bool {
    spans.iter().any(|s| s.t0 <= t && t <= s.t1)
}

/// Structural checks every span list must pass.
fn check_structure(spans: &[Span], what: &str) {
    for (i, s) in spans.iter().enumerate() {
        assert!(!s.t0.is_nan() && !s.t1.is_nan(), "{what}: NaN t in {s:?}");
        assert!(s.t0 < s.t1, "{what}: degenerate {s:?}");
        if i > 0 {
            assert!(
                spans[i - 1].t1 < s.t0,
                "{what}: not disjoint/sorted {spans:?}"
            );
        }
        for (t, n) in [(s.t0, s.n0), (s.t1, s.n1)] {
            assert!(n.is_finite(), "{what}: non-finite normal {s:?}");
            if t.is_finite() {
                assert!(
                    (n.length() - 1.0).abs() < 1e-9,
                    "{what}: normal not unit {s:?}"
                );
            } else {
                assert_eq!(n, DVec3::ZERO, "{what}: infinite end with a normal {s:?}");
            }
        }
    }
}

/// Checks a span list against a signed distance along the ray: boundary zeros, signs inside
/// spans and gaps, dense sampling, and normals vs the numeric gradient.
/// Returns (number of endpoints checked, number of normals checked).
fn check_against_distance(
    spans: &[Span],
    dist: &dyn Fn(DVec3) -> f64,
    o: DVec3,
    d: DVec3,
    scale: f64,
    normal_ok_at: &dyn Fn(DVec3) -> bool,
    what: &str,
) -> (usize, usize) {
    let at = |t: f64| o + t * d;
    let (mut ends, mut normals) = (0, 0);
    for s in spans {
        for (t, n) in [(s.t0, s.n0), (s.t1, s.n1)] {
            if !t.is_finite() {
                continue;
            }
            let p = at(t);
            let dv = dist(p);
            assert!(
                dv.abs() < 1e-6 * scale,
                "{what}: end t={t} has distance {dv}; spans {spans:?} o={o} d={d}"
            );
            ends += 1;
            if normal_ok_at(p) {
                let g = num_grad(dist, p, 1e-6 * scale);
                let g2 = num_grad(dist, p, 1e-4 * scale);
                // A kink (edge, rim) within the stencil makes the two stencils disagree; only
                // smooth spots are a fair comparison.
                if (g.normalize() - g2.normalize()).length() < 1e-3 {
                    assert!(
                        (n - g.normalize()).length() < 1e-4,
                        "{what}: normal {n} vs gradient {} at t={t}, p={p}; spans {spans:?}",
                        g.normalize()
                    );
                    normals += 1;
                }
            }
        }
    }
    // Interior of each span and each gap, including the outer rays.
    let mut bounds: Vec<(f64, f64, bool)> = Vec::new();
    let mut prev = -f64::INFINITY;
    for s in spans {
        if s.t0 > prev {
            bounds.push((prev, s.t0, false));
        }
        bounds.push((s.t0, s.t1, true));
        prev = s.t1;
    }
    if prev < f64::INFINITY {
        bounds.push((prev, f64::INFINITY, false));
    }
    for &(a, b, ins) in &bounds {
        let m = match (a.is_finite(), b.is_finite()) {
            (true, true) => 0.5 * (a + b),
            (true, false) => a + scale,
            (false, true) => b - scale,
            (false, false) => 0.0,
        };
        if (b - a) < 1e-6 * scale {
            continue;
        }
        let dv = dist(at(m));
        if ins {
            assert!(
                dv < 0.0,
                "{what}: span midpoint t={m} has distance {dv}; spans {spans:?} o={o} d={d}"
            );
        } else {
            assert!(
                dv > 0.0,
                "{what}: gap midpoint t={m} has distance {dv}; spans {spans:?} o={o} d={d}"
            );
        }
    }
    // Dense sampling: would catch missed roots (e.g. a torus lobe).
    let n = 4000;
    for i in 0..=n {
        let t = (-12.0 + 24.0 * i as f64 / n as f64) * scale;
        let dv = dist(at(t));
        if dv.abs() < 1e-9 * scale {
            continue;
        }
        assert_eq!(
            inside(spans, t),
            dv < 0.0,
            "{what}: sample t={t} distance {dv}; spans {spans:?} o={o} d={d}"
        );
    }
    (ends, normals)
}

const KINDS: [&str; 6] = [
    "sphere",
    "box",
    "inf-cylinder",
    "capped-cylinder",
    "plane",
    "torus",
];

#[test]
fn primitives_random_rays() {
    let mut rng = Rng(seed(12345));
    for scale in [1.0, 0.01, 250.0] {
        for (kind, name) in KINDS.iter().enumerate() {
            let (mut hits, mut ends, mut normals) = (0, 0, 0);
            for _ in 0..300 {
                let prim = rand_prim(&mut rng, scale, kind);
                for _ in 0..20 {
                    let (o, d) = rand_ray(&mut rng, scale);
                    let spans = prim_spans(&prim, o, d);
                    let what = format!("{name} {prim:?}");
                    check_structure(&spans, &what);
                    let dist = |p: DVec3| prim_distance(&prim, p);
                    let (e, n) =
                        check_against_distance(&spans, &dist, o, d, scale, &|_| true, &what);
                    hits += (!spans.is_empty()) as usize;
                    ends += e;
                    normals += n;
                }
            }
            eprintln!(
                "{name} scale {scale}: {hits} rays hit, {ends} ends, {normals} normals checked"
            );
            assert!(
                hits > 1000,
                "{name}: too few hits ({hits}) for a meaningful test"
            );
            if kind != 4 {
                assert!(
                    normals > 1500,
                    "{name}: too few normals checked ({normals})"
                );
            }
        }
    }
}

fn rand_csg(rng: &mut Rng, n_prims: usize, depth: usize) -> Csg {
    if depth == 0 || rng.below(4) == 0 {
        return Csg::Leaf(rng.below(n_prims));
    }
    let op = rng.below(7);
    let mut sub = || Box::new(rand_csg(rng, n_prims, depth - 1));
    match op {
        0 => Csg::Not(sub()),
        1 | 2 => Csg::Union(sub(), sub()),
        3 | 4 => Csg::Inter(sub(), sub()),
        _ => Csg::Diff(sub(), sub()),
    }
}

/// `least` to `least + 2` random primitives of any kind at scale 1 and a random CSG tree of
/// them at most `depth` deep.
fn rand_scene(rng: &mut Rng, least: usize, depth: usize) -> (Vec<Prim>, Csg) {
    let np = least + rng.below(3);
    let prims = (0..np)
        .map(|_| {
            let k = rng.below(6);
            rand_prim(rng, 1.0, k)
        })
        .collect();
    (prims, rand_csg(rng, np, depth))
}

/// How many of `prims` have their surface within 1e-3 of `p`.
fn active_prims(prims: &[Prim], p: DVec3) -> usize {
    prims
        .iter()
        .filter(|q| prim_distance(q, p).abs() < 1e-3)
        .count()
}

#[test]
fn csg_random_against_distance_sampling() {
    let mut rng = Rng(seed(777));
    let (mut nonempty, mut ends, mut normals) = (0, 0, 0);
    for _ in 0..1500 {
        let (prims, csg) = rand_scene(&mut rng, 2, 3);
        for _ in 0..10 {
            let (o, d) = rand_ray(&mut rng, 1.0);
            let spans = csg_spans(&csg, &prims, o, d);
            let what = format!("{csg:?} over {prims:?}");
            check_structure(&spans, &what);
            let dist = |p: DVec3| csg_distance(&csg, &prims, p);
            // The min/max distance has the right gradient only where one primitive is active.
            let one_active = |p: DVec3| active_prims(&prims, p) == 1;
            let (e, n) = check_against_distance(&spans, &dist, o, d, 1.0, &one_active, &what);
            nonempty += (!spans.is_empty()) as usize;
            ends += e;
            normals += n;
        }
    }
    eprintln!("csg: {nonempty} non-empty, {ends} ends, {normals} normals checked");
    assert!(nonempty > 3000 && normals > 3000);
}

#[test]
fn span_algebra_identities() {
    let mut rng = Rng(seed(99));
    let mk = |rng: &mut Rng| {
        let mut ts: Vec<f64> = (0..2 * rng.below(4))
            .map(|_| rng.range(-5.0, 5.0))
            .collect();
        ts.sort_by(f64::total_cmp);
        let mut v: Vec<Span> = ts
            .chunks(2)
            .map(|c| Span {
                t0: c[0],
                t1: c[1],
                n0: -DVec3::X,
                n1: DVec3::X,
            })
            .filter(|s| s.t0 < s.t1)
            .collect();
        if rng.below(4) == 0 && !v.is_empty() {
            v[0].t0 = -f64::INFINITY;
            v[0].n0 = DVec3::ZERO;
        }
        v
    };
    for _ in 0..2000 {
        let (a, b) = (mk(&mut rng), mk(&mut rng));
        for _ in 0..50 {
            let t = rng.range(-6.0, 6.0);
            assert_eq!(
                inside(&span_union(&a, &b), t),
                inside(&a, t) || inside(&b, t)
            );
            assert_eq!(
                inside(&span_intersection(&a, &b), t),
                inside(&a, t) && inside(&b, t)
            );
            assert_eq!(inside(&span_complement(&a), t), !inside(&a, t));
            assert_eq!(
                inside(&span_difference(&a, &b), t),
                inside(&a, t) && !inside(&b, t)
            );
        }
        assert_eq!(span_complement(&span_complement(&a)), a);
        check_structure(&span_union(&a, &b), "union");
        check_structure(&span_intersection(&a, &b), "inter");
        check_structure(&span_complement(&a), "complement");
    }
    assert_eq!(span_complement(&[]).len(), 1);
    assert!(
        span_complement(&[Span {
            t0: -f64::INFINITY,
            t1: f64::INFINITY,
            n0: DVec3::ZERO,
            n1: DVec3::ZERO
        }])
        .is_empty()
    );
}

fn close(a: DVec3, b: DVec3) -> bool {
    (a - b).length() < 1e-12
}

fn hit(
    csg: &Csg,
    prims: &[Prim],
    o: DVec3,
    d: DVec3,
    bmin: DVec3,
    bmax: DVec3,
) -> Option<(f64, DVec3)> {
    let h = first_hit(csg, prims, o, d, bmin, bmax);
    if let Some((t, n)) = h {
        assert!(
            t.is_finite() && t >= 0.0 && n.is_finite() && (n.length() - 1.0).abs() < 1e-12,
            "{h:?}"
        );
    }
    h
}

/// What a hand-made ray must give: a hit at `t` to within `tol` with the normal `n` (`Hit`) or
/// any normal (`HitAt`), exactly `(t, n)`, or nothing.
#[derive(Clone, Copy, Debug)]
enum Want {
    Hit(f64, f64, DVec3),
    HitAt(f64, f64),
    Exactly(f64, DVec3),
    Miss,
}
use Want::*;

/// Casts each `(origin, dir, want)` at `csg` over `prims` clipped to `clip`.
fn check_hits(
    what: &str,
    csg: &Csg,
    prims: &[Prim],
    clip: (DVec3, DVec3),
    rays: &[([f64; 3], DVec3, Want)],
) {
    for &(o, d, want) in rays {
        let o = DVec3::from_array(o);
        let got = hit(csg, prims, o, d, clip.0, clip.1);
        let ok = match (want, got) {
            (Hit(t, tol, n), Some((gt, gn))) => (gt - t).abs() < tol && close(gn, n),
            (HitAt(t, tol), Some((gt, _))) => (gt - t).abs() < tol,
            (Exactly(t, n), _) => got == Some((t, n)),
            (Miss, _) => got.is_none(),
            _ => false,
        };
        assert!(ok, "{what}: from {o} along {d}: {got:?}, want {want:?}");
    }
}

/// A ring torus around z, R = 2, r = 0.5.
fn ring_torus() -> Prim {
    Prim::Torus {
        center: DVec3::ZERO,
        axis: DVec3::Z,
        major: 2.0,
        minor: 0.5,
    }
}

#[test]
fn first_hit_hand_cases() {
    let big = DVec3::splat(2.0);
    let unit = (-DVec3::ONE, DVec3::ONE);
    let down = -DVec3::Z;
    let leaf = Csg::Leaf(0);

    let unit_box = Prim::Box {
        min: -DVec3::ONE,
        max: DVec3::ONE,
    };
    check_hits(
        "unit box",
        &leaf,
        &[unit_box],
        (-big, big),
        &[
            // Straight down onto a box face, dir with two zero components.
            ([0.3, -0.2, 5.0], down, Hit(4.0, 1e-15, DVec3::Z)),
            // Exactly in the face plane x = 1 and along the edge x = y = 1: closed solid,
            // still a hit.
            ([1.0, 0.0, 5.0], down, Hit(4.0, 1e-15, DVec3::Z)),
            ([1.0, 1.0, 5.0], down, HitAt(4.0, 1e-15)),
            // Just outside the face plane: miss.
            ([1.0 + 1e-12, 0.0, 5.0], down, Miss),
        ],
    );

    // Solid larger than the clip box: the ray enters the clip box already inside the solid,
    // so the hit is the clip face with its normal.
    let huge = Prim::Box {
        min: DVec3::splat(-3.0),
        max: DVec3::splat(3.0),
    };
    let d = DVec3::new(1.0, 2.0, -2.0) / 3.0;
    check_hits(
        "box larger than the clip box",
        &leaf,
        &[huge],
        unit,
        &[
            ([0.5, 0.5, 5.0], down, Hit(4.0, 1e-15, DVec3::Z)),
            ([5.0, 0.25, 0.5], -DVec3::X, Hit(4.0, 1e-15, DVec3::X)),
            // Origin inside both: (0, -dir).
            ([0.0; 3], d, Exactly(0.0, -d)),
            // Inside the solid, outside the clip box, looking into it: box entry.
            ([0.0, 0.0, 2.0], down, Hit(1.0, 1e-15, DVec3::Z)),
            // Looking away from the clip box: nothing.
            ([0.0, 0.0, 2.0], DVec3::Z, Miss),
        ],
    );
    // Origin inside the clip box but outside a small solid box below it.
    let small = Prim::Box {
        min: DVec3::new(-0.2, -0.2, -0.3),
        max: DVec3::new(0.2, 0.2, 0.1),
    };
    let rays = [([0.0, 0.0, 0.5], down, Hit(0.4, 1e-15, DVec3::Z))];
    check_hits("small box", &leaf, &[small], unit, &rays);

    // Sphere cut by the clip box top at z = 0.5: a flat face with the box normal in the middle,
    // the sphere's own surface outside the cut circle (radius sqrt(0.75)).
    let sphere = Prim::Sphere {
        center: DVec3::ZERO,
        radius: 1.0,
    };
    let cut = (DVec3::splat(-2.0), DVec3::new(2.0, 2.0, 0.5));
    let z = (1.0f64 - 0.95 * 0.95).sqrt();
    check_hits(
        "sphere cut by the clip box",
        &leaf,
        std::slice::from_ref(&sphere),
        cut,
        &[
            ([0.0, 0.0, 5.0], down, Hit(4.5, 1e-15, DVec3::Z)),
            ([0.8, 0.0, 5.0], down, Hit(4.5, 1e-15, DVec3::Z)),
            (
                [0.95, 0.0, 5.0],
                down,
                Hit(5.0 - z, 1e-14, DVec3::new(0.95, 0.0, z)),
            ),
            // Sideways into the sphere, under the cut: sphere surface.
            ([-5.0, 0.0, 0.0], DVec3::X, Hit(4.0, 1e-14, -DVec3::X)),
            // Misses: beside the sphere.
            ([0.0, 1.5, 5.0], down, Miss),
        ],
    );
    // A sphere wholly outside the clip box.
    let far = Prim::Sphere {
        center: DVec3::new(0.0, 0.0, 4.0),
        radius: 1.0,
    };
    let rays = [([0.0, 0.0, 10.0], down, Miss)];
    check_hits("sphere above the clip box", &leaf, &[far], cut, &rays);
    // Ray misses the clip box entirely although it would hit the solid.
    let tiny = (DVec3::splat(-0.1), DVec3::splat(0.1));
    let rays = [([0.5, 0.0, 5.0], down, Miss)];
    let what = "sphere beside a small clip box";
    check_hits(what, &leaf, std::slice::from_ref(&sphere), tiny, &rays);

    // Difference: a sphere with a box bitten out of its top shows the box's floor facing up.
    let bite = Prim::Box {
        min: DVec3::new(-0.3, -0.3, 0.2),
        max: DVec3::new(0.3, 0.3, 5.0),
    };
    let diff = Csg::Diff(Box::new(Csg::Leaf(0)), Box::new(Csg::Leaf(1)));
    let x = (1.0f64 - 0.25).sqrt();
    check_hits(
        "sphere minus a box",
        &diff,
        &[sphere.clone(), bite],
        (-big, big),
        &[
            ([0.1, 0.1, 5.0], down, Hit(4.8, 1e-14, DVec3::Z)),
            // A sideways ray through the bite at z = 0.5 enters the sphere, then meets the
            // bite's wall from the inside of the difference: the first hit is the sphere's
            // surface.
            (
                [-5.0, 0.0, 0.5],
                DVec3::X,
                Hit(5.0 - x, 1e-14, DVec3::new(-x, 0.0, 0.5)),
            ),
            // Starting inside the bite hole, looking +x: hits the bite's wall, normal facing -x.
            ([0.0, 0.0, 0.5], DVec3::X, Hit(0.3, 1e-15, -DVec3::X)),
        ],
    );

    // Complement of a sphere inside the clip box: from the centre outwards the first hit is the
    // sphere's surface with the normal pointing back at the centre.
    let not = Csg::Not(Box::new(Csg::Leaf(0)));
    let rays = [([0.0; 3], DVec3::Y, Hit(1.0, 1e-15, -DVec3::Y))];
    check_hits("not sphere", &not, &[sphere], (-big, big), &rays);

    // Plane z < 0 (normal need not be unit): hit from above; parallel rays below the plane
    // start inside the solid, so they hit the clip box face.
    let plane = Prim::Plane {
        point: DVec3::ZERO,
        normal: DVec3::new(0.0, 0.0, 7.0),
    };
    check_hits(
        "plane",
        &leaf,
        &[plane],
        (-big, big),
        &[
            ([0.3, 0.3, 5.0], down, Hit(5.0, 1e-15, DVec3::Z)),
            ([-5.0, 0.0, -1.0], DVec3::X, Hit(3.0, 1e-15, -DVec3::X)),
            ([-5.0, 0.0, 1.0], DVec3::X, Miss),
            ([0.0, 0.0, 1.0], DVec3::Z, Miss),
        ],
    );

    // Capped cylinder along z: rays parallel to the axis hit a cap, rays parallel to the caps
    // hit the side, a ray in the cap plane is on the (closed) solid, one just above misses.
    let cyl = Prim::Cylinder {
        center: DVec3::ZERO,
        axis: DVec3::new(0.0, 0.0, 3.0),
        radius: 1.0,
        height: Some(2.0),
    };
    check_hits(
        "capped cylinder",
        &leaf,
        &[cyl],
        (-big, big),
        &[
            ([0.5, 0.0, 5.0], down, Hit(4.0, 1e-15, DVec3::Z)),
            ([0.5, 0.0, -5.0], DVec3::Z, Hit(4.0, 1e-15, -DVec3::Z)),
            ([5.0, 0.0, 0.5], -DVec3::X, Hit(4.0, 1e-15, DVec3::X)),
            ([5.0, 0.0, 1.0], -DVec3::X, HitAt(4.0, 1e-15)),
            ([5.0, 0.0, 1.0 + 1e-12], -DVec3::X, Miss),
            ([1.5, 0.0, 5.0], down, Miss),
        ],
    );
    // Infinite cylinder along z, ray along the axis from inside the clip box: clip face below.
    let inf = Prim::Cylinder {
        center: DVec3::ZERO,
        axis: DVec3::Z,
        radius: 1.0,
        height: None,
    };
    let rays = [([0.2, 0.0, 5.0], down, Hit(3.0, 1e-15, DVec3::Z))];
    check_hits("infinite cylinder", &leaf, &[inf], (-big, big), &rays);

    let torus = ring_torus();
    check_hits(
        "torus",
        &leaf,
        std::slice::from_ref(&torus),
        (-big * 2.0, big * 2.0),
        &[
            ([2.0, 0.0, 5.0], down, Hit(4.5, 1e-13, DVec3::Z)),
            ([0.0, 0.0, 5.0], down, Miss),
        ],
    );
    let spans = prim_spans(&torus, DVec3::new(-5.0, 0.0, 0.0), DVec3::X);
    assert_eq!(spans.len(), 2, "{spans:?}");
    for (s, (a, b)) in spans.iter().zip([(2.5, 3.5), (6.5, 7.5)]) {
        assert!(
            (s.t0 - a).abs() < 1e-12 && (s.t1 - b).abs() < 1e-12,
            "{spans:?}"
        );
    }
    assert!(close(spans[0].n0, -DVec3::X) && close(spans[0].n1, DVec3::X));
    assert!(close(spans[1].n0, -DVec3::X) && close(spans[1].n1, DVec3::X));
}

#[test]
fn torus_tangent_and_near_tangent() {
    let torus = ring_torus();
    // Exactly tangent to the top of the tube at x = ±2: at most zero-length touches, never
    // a real span, never NaN.
    let spans = prim_spans(&torus, DVec3::new(-5.0, 0.0, 0.5), DVec3::X);
    assert!(spans.iter().all(|s| s.t1 - s.t0 < 1e-6), "{spans:?}");
    // Slightly below: two short spans of half-width sqrt(r² - (r - e)²) ~ sqrt(2 r e).
    for e in [1e-2, 1e-4, 1e-6, 1e-8, 1e-10] {
        let z = 0.5 - e;
        let spans = prim_spans(&torus, DVec3::new(-5.0, 0.0, z), DVec3::X);
        let w = (0.25f64 - z * z).sqrt();
        assert_eq!(spans.len(), 2, "e={e}: {spans:?}");
        for (s, c) in spans.iter().zip([3.0, 7.0]) {
            assert!(
                (s.t0 - (c - w)).abs() < 1e-7 && (s.t1 - (c + w)).abs() < 1e-7,
                "e={e}: {spans:?}"
            );
        }
    }
    // Tangent to the inner equator from inside the hole (x = 1.5 circle), along y.
    let spans = prim_spans(&torus, DVec3::new(1.5, -5.0, 0.0), DVec3::Y);
    assert!(spans.iter().all(|s| s.t1 - s.t0 > 0.1), "{spans:?}");
    // Far origin: coefficients stay well-scaled.
    let spans = prim_spans(&torus, DVec3::new(-1e6, 0.0, 0.0), DVec3::X);
    assert_eq!(spans.len(), 2);
    assert!(
        (spans[0].t0 - (1e6 - 2.5)).abs() < 1e-8 && (spans[1].t1 - (1e6 + 2.5)).abs() < 1e-8,
        "{spans:?}"
    );
    // Spindle torus (r > R): the inner sheet of the quartic lies inside the solid and must not
    // split the span through the centre.
    let spindle = Prim::Torus {
        center: DVec3::ZERO,
        axis: DVec3::Z,
        major: 1.0,
        minor: 1.5,
    };
    let spans = prim_spans(&spindle, DVec3::new(-5.0, 0.0, 0.0), DVec3::X);
    assert_eq!(spans.len(), 1, "{spans:?}");
    assert!((spans[0].t0 - 2.5).abs() < 1e-12 && (spans[0].t1 - 7.5).abs() < 1e-12);
}

#[test]
fn axis_aligned_rays_no_nan() {
    let prims = [
        Prim::Sphere {
            center: DVec3::ZERO,
            radius: 1.0,
        },
        Prim::Box {
            min: -DVec3::ONE,
            max: DVec3::ONE,
        },
        Prim::Cylinder {
            center: DVec3::ZERO,
            axis: DVec3::Y,
            radius: 1.0,
            height: Some(2.0),
        },
        Prim::Cylinder {
            center: DVec3::ZERO,
            axis: DVec3::X,
            radius: 1.0,
            height: None,
        },
        Prim::Plane {
            point: DVec3::ZERO,
            normal: DVec3::Z,
        },
        Prim::Torus {
            center: DVec3::ZERO,
            axis: DVec3::Z,
            major: 1.0,
            minor: 0.25,
        },
    ];
    // Origins on a lattice that includes face planes, edges, axes and corners.
    let vals = [-1.0, -0.5, 0.0, 0.75, 1.0, 5.0];
    for prim in &prims {
        for &x in &vals {
            for &y in &vals {
                for &z in &vals {
                    for d in [
                        DVec3::X,
                        -DVec3::X,
                        DVec3::Y,
                        -DVec3::Y,
                        DVec3::Z,
                        -DVec3::Z,
                    ] {
                        let o = DVec3::new(x, y, z);
                        let spans = prim_spans(prim, o, d);
                        check_structure(&spans, &format!("{prim:?} o={o} d={d}"));
                        let h = first_hit(
                            &Csg::Leaf(0),
                            std::slice::from_ref(prim),
                            o,
                            d,
                            -DVec3::splat(2.0),
                            DVec3::splat(2.0),
                        );
                        if let Some((t, n)) = h {
                            assert!(
                                t.is_finite() && t >= 0.0 && n.is_finite() && n != DVec3::ZERO,
                                "{prim:?} {o} {d} {h:?}"
                            );
                        }
                    }
                }
            }
        }
    }
}

/// first_hit vs brute force along the ray for random CSG scenes and clip boxes.
#[test]
fn first_hit_random_against_sampling() {
    let mut rng = Rng(seed(4242));
    let (mut hits, mut normals) = (0, 0);
    for _ in 0..1500 {
        let (prims, csg) = rand_scene(&mut rng, 1, 2);
        let c = rng.vec(-0.5, 0.5);
        let h = rng.vec(0.5, 2.0);
        let (bmin, bmax) = (c - h, c + h);
        let clip = Prim::Box {
            min: bmin,
            max: bmax,
        };
        let dist = |p: DVec3| csg_distance(&csg, &prims, p).max(prim_distance(&clip, p));
        for _ in 0..10 {
            let (o, d) = rand_ray(&mut rng, 1.0);
            let res = first_hit(&csg, &prims, o, d, bmin, bmax);
            let tmax = 20.0;
            let n = 8000;
            let first_inside = (0..=n)
                .map(|i| tmax * i as f64 / n as f64)
                .find(|&t| dist(o + t * d) < -1e-9);
            match res {
                None => assert!(
                    first_inside.is_none(),
                    "missed hit near t={first_inside:?}: {csg:?} {prims:?} {o} {d}"
                ),
                Some((t, nrm)) => {
                    hits += 1;
                    let ctx =
                        format!("t={t} n={nrm}: {csg:?} {prims:?} box {bmin}..{bmax} o={o} d={d}");
                    // Nothing inside before the hit.
                    if let Some(fi) = first_inside {
                        assert!(fi >= t - 1e-9, "sampled inside at {fi} before hit; {ctx}");
                    }
                    if t == 0.0 && nrm == -d {
                        assert!(dist(o) <= 1e-9, "claimed origin inside; {ctx}");
                        continue;
                    }
                    let p = o + t * d;
                    assert!(dist(p).abs() < 1e-6, "hit not on surface; {ctx}");
                    // Normals where exactly one surface (prim or clip face) is active.
                    let mut active = active_prims(&prims, p);
                    active += (0..3)
                        .filter(|&k| (p[k] - bmin[k]).abs() < 1e-3 || (p[k] - bmax[k]).abs() < 1e-3)
                        .count();
                    if active == 1 {
                        let g = num_grad(&dist, p, 1e-7).normalize();
                        assert!((g - nrm).length() < 1e-4, "normal vs gradient {g}; {ctx}");
                        normals += 1;
                    }
                }
            }
        }
    }
    eprintln!("first_hit: {hits} hits, {normals} normals checked");
    assert!(hits > 2000 && normals > 1000);
}

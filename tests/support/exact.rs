//! Exact analytic reference that the render tests compare isocast's images against.
//!
//! Pure f64 math, independent of the library: each primitive is intersected with a ray in
//! closed form as the *set of ray parameters inside the solid* (sorted, disjoint spans), CSG is
//! plain set algebra on those span lists, and [`first_hit`] clips the result to the grid box.
//!
//! Conventions:
//! - A ray is `origin + t * dir` over all real `t`; `dir` is expected to be unit length (the
//!   span math tolerates any non-zero `dir`, `t` then scales with it).
//! - Solids are closed sets: a ray running exactly along a box face or a cap plane is inside.
//!   Zero-length spans (tangent grazes, edge touches) are dropped.
//! - Span ends at `±f64::INFINITY` carry the normal `DVec3::ZERO`; every finite end carries the
//!   solid's outward unit normal there. Complementing a span list negates its normals.
//! - Distances are signed (negative inside). [`prim_distance`] is the exact Euclidean distance;
//!   [`csg_distance`] combines them with min/max, so it has the right sign and zero set but is
//!   only a bound away from the surface.
#![allow(dead_code)]

use glam::DVec3;

#[derive(Clone, Debug, PartialEq)]
pub enum Prim {
    Sphere {
        center: DVec3,
        radius: f64,
    },
    /// Axis-aligned.
    Box {
        min: DVec3,
        max: DVec3,
    },
    /// `center` is the middle of the axis segment; `axis` need not be unit. `height: None` is an
    /// infinite cylinder, `Some(h)` a capped one of total length `h`.
    Cylinder {
        center: DVec3,
        axis: DVec3,
        radius: f64,
        height: Option<f64>,
    },
    /// Half-space `(p - point) · normal <= 0`; `normal` need not be unit and points outward.
    Plane {
        point: DVec3,
        normal: DVec3,
    },
    /// Ring around `axis` (need not be unit) through `center`; `major` is the ring radius,
    /// `minor` the tube radius.
    Torus {
        center: DVec3,
        axis: DVec3,
        major: f64,
        minor: f64,
    },
}

#[derive(Clone, Debug, PartialEq)]
pub enum Csg {
    /// Index into the `prims` slice.
    Leaf(usize),
    Not(Box<Csg>),
    Union(Box<Csg>, Box<Csg>),
    Inter(Box<Csg>, Box<Csg>),
    Diff(Box<Csg>, Box<Csg>),
}

/// One span `[t0, t1]` where the ray is inside; `n0` / `n1` are the outward unit normals of the
/// solid at the entry and exit points (`DVec3::ZERO` at an infinite end).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Span {
    pub t0: f64,
    pub t1: f64,
    pub n0: DVec3,
    pub n1: DVec3,
}

const INF: f64 = f64::INFINITY;

impl Span {
    fn new(t0: f64, t1: f64, n0: DVec3, n1: DVec3) -> Span {
        Span { t0, t1, n0, n1 }
    }

    fn everything() -> Span {
        Span::new(-INF, INF, DVec3::ZERO, DVec3::ZERO)
    }
}

// ---------------------------------------------------------------------------------------------
// Span-list set algebra. Inputs and outputs are sorted, disjoint, non-degenerate span lists.

/// The set complement, over the whole real line.
pub fn span_complement(a: &[Span]) -> Vec<Span> {
    let mut out = Vec::with_capacity(a.len() + 1);
    let mut t = -INF;
    // An exit of the original is an entry of the complement, facing the other way.
    let mut n = DVec3::ZERO;
    for s in a {
        if s.t0 > t {
            out.push(Span::new(t, s.t0, n, -s.n0));
        }
        t = s.t1;
        n = -s.n1;
    }
    if t < INF {
        out.push(Span::new(t, INF, n, DVec3::ZERO));
    }
    out
}

/// The set intersection. On a tie at an end the normal of `a` is kept.
pub fn span_intersection(a: &[Span], b: &[Span]) -> Vec<Span> {
    let mut out = Vec::new();
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        let (x, y) = (&a[i], &b[j]);
        // The later entry and the earlier exit bound the overlap, and the solid whose surface
        // that is supplies the normal.
        let (t0, n0) = if x.t0 >= y.t0 {
            (x.t0, x.n0)
        } else {
            (y.t0, y.n0)
        };
        let (t1, n1) = if x.t1 <= y.t1 {
            (x.t1, x.n1)
        } else {
            (y.t1, y.n1)
        };
        if t0 < t1 {
            out.push(Span::new(t0, t1, n0, n1));
        }
        if x.t1 <= y.t1 {
            i += 1;
        } else {
            j += 1;
        }
    }
    out
}

/// The set union. Spans that touch at a point are merged.
pub fn span_union(a: &[Span], b: &[Span]) -> Vec<Span> {
    let mut all: Vec<Span> = a.iter().chain(b).copied().collect();
    all.sort_by(|x, y| x.t0.total_cmp(&y.t0));
    let mut out: Vec<Span> = Vec::with_capacity(all.len());
    for s in all {
        match out.last_mut() {
            Some(last) if s.t0 <= last.t1 => {
                if s.t1 > last.t1 {
                    last.t1 = s.t1;
                    last.n1 = s.n1;
                }
            }
            _ => out.push(s),
        }
    }
    out
}

/// `a ∩ complement(b)`.
pub fn span_difference(a: &[Span], b: &[Span]) -> Vec<Span> {
    span_intersection(a, &span_complement(b))
}

// ---------------------------------------------------------------------------------------------
// Primitives.

/// Sorted, disjoint spans of `prim` along `origin + t * dir` for `t` in (-inf, inf).
pub fn prim_spans(prim: &Prim, origin: DVec3, dir: DVec3) -> Vec<Span> {
    match *prim {
        Prim::Sphere { center, radius } => sphere_spans(center, radius, origin, dir),
        Prim::Box { min, max } => box_span(min, max, origin, dir).into_iter().collect(),
        Prim::Cylinder {
            center,
            axis,
            radius,
            height,
        } => cylinder_spans(center, axis, radius, height, origin, dir),
        Prim::Plane { point, normal } => plane_spans(point, normal, origin, dir),
        Prim::Torus {
            center,
            axis,
            major,
            minor,
        } => torus_spans(center, axis, major, minor, origin, dir),
    }
}

fn sphere_spans(center: DVec3, radius: f64, o: DVec3, d: DVec3) -> Vec<Span> {
    round_span(o - center, d, radius).into_iter().collect()
}

/// The span where `|p + t v| < radius`, with the normals pointing away from the centre: a ball
/// (`p`, `v` in 3D), or a cylinder's tube (both projected onto its cross-section's plane).
/// `v` must be nonzero.
fn round_span(p: DVec3, v: DVec3, radius: f64) -> Option<Span> {
    let vv = v.length_squared();
    let tm = -p.dot(v) / vv;
    // Half-chord from the distance of closest approach rather than b² - c: no cancellation
    // when the origin is far away.
    let closest = p + tm * v;
    let h2 = radius * radius - closest.length_squared();
    if h2.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let s = (h2 / vv).sqrt();
    let (t0, t1) = (tm - s, tm + s);
    let normal = |t: f64| (p + t * v).normalize_or_zero();
    Some(Span::new(t0, t1, normal(t0), normal(t1)))
}

/// Slab method; an axis with a zero direction component is either a whole-line slab or empty,
/// which keeps 0 * inf out of the arithmetic.
fn box_span(min: DVec3, max: DVec3, o: DVec3, d: DVec3) -> Option<Span> {
    let mut s = Span::everything();
    for k in 0..3 {
        let (lo, hi, ok, dk) = (min[k], max[k], o[k], d[k]);
        if dk == 0.0 {
            if ok < lo || ok > hi {
                return None;
            }
            continue;
        }
        let e = DVec3::AXES[k];
        let (ta, tb) = ((lo - ok) / dk, (hi - ok) / dk);
        let (tn, nn, tf, nf) = if dk > 0.0 {
            (ta, -e, tb, e)
        } else {
            (tb, e, ta, -e)
        };
        if tn > s.t0 {
            s.t0 = tn;
            s.n0 = nn;
        }
        if tf < s.t1 {
            s.t1 = tf;
            s.n1 = nf;
        }
    }
    (s.t0 < s.t1).then_some(s)
}

/// The slab `lo <= (o + t d)·â <= hi` as a span with normals `-â` / `+â` on its faces.
fn axis_slab(a: DVec3, lo: f64, hi: f64, o: DVec3, d: DVec3) -> Option<Span> {
    let (h, hd) = (o.dot(a), d.dot(a));
    if hd == 0.0 {
        return (lo <= h && h <= hi).then(Span::everything);
    }
    let (ta, tb) = ((lo - h) / hd, (hi - h) / hd);
    let s = if hd > 0.0 {
        Span::new(ta, tb, -a, a)
    } else {
        Span::new(tb, ta, a, -a)
    };
    (s.t0 < s.t1).then_some(s)
}

fn cylinder_spans(
    center: DVec3,
    axis: DVec3,
    radius: f64,
    height: Option<f64>,
    o: DVec3,
    d: DVec3,
) -> Vec<Span> {
    let a = axis.normalize_or(DVec3::Z);
    let oc = o - center;
    // Work in the plane orthogonal to the axis, where the cylinder is a disc.
    let op = oc - oc.dot(a) * a;
    let dp = d - d.dot(a) * a;
    let dd = dp.length_squared();
    // Below this the ray is parallel to the axis to within the rounding of a unit vector, and
    // dividing by `dd` would only manufacture huge or infinite t.
    let tube = if dd <= 1e-28 * d.length_squared() {
        if op.length_squared() > radius * radius {
            return Vec::new();
        }
        Span::everything()
    } else {
        match round_span(op, dp, radius) {
            Some(tube) => tube,
            None => return Vec::new(),
        }
    };
    let Some(h) = height else {
        return vec![tube];
    };
    match axis_slab(a, -0.5 * h, 0.5 * h, oc, d) {
        Some(slab) => span_intersection(&[tube], &[slab]),
        None => Vec::new(),
    }
}

fn plane_spans(point: DVec3, normal: DVec3, o: DVec3, d: DVec3) -> Vec<Span> {
    let n = normal.normalize_or(DVec3::Z);
    let s = (o - point).dot(n);
    let dn = d.dot(n);
    if dn == 0.0 {
        return if s <= 0.0 {
            vec![Span::everything()]
        } else {
            Vec::new()
        };
    }
    let t = -s / dn;
    if dn > 0.0 {
        vec![Span::new(-INF, t, DVec3::ZERO, n)]
    } else {
        vec![Span::new(t, INF, n, DVec3::ZERO)]
    }
}

/// Torus: the surface is the zero set of the quartic
/// `F(p) = (|q|² + R² - r²)² - 4R²|q⊥|²` (q = p - center, q⊥ its part orthogonal to the axis).
///
/// Method, chosen for robustness over closed-form Ferrari (which loses roots to cancellation):
/// 1. Re-parametrise the ray around its closest approach to the centre, `t = tm + s`, so the
///    quartic's coefficients in `s` are of the torus' own scale however far the origin is.
/// 2. Every root lies within the bounding sphere of radius R + r, i.e. in a finite `s` interval
///    whose (slightly widened) ends are provably outside (F > 0 there).
/// 3. Real roots in that interval are isolated by recursion on derivatives ([`poly_roots`]):
///    between consecutive real roots of F' the quartic is monotonic, so each such piece holds at
///    most one root, found by bisection to the last bit. The critical points themselves come
///    from the same recursion on the cubic F', whose monotonic pieces come from the quadratic
///    F'', and so on down to a line. Critical points where |F| is within its rounding-error
///    bound are kept as (double-root) candidates, which is how tangency is caught.
/// 4. The candidates only cut the interval into pieces; each piece is classified by the sign
///    of the exact signed distance at its midpoint, and adjacent inside pieces are merged. This
///    makes double roots, spurious candidates and the spindle torus' inner sheet (roots of F
///    that lie inside the solid when r > R) harmless.
fn torus_spans(
    center: DVec3,
    axis: DVec3,
    major: f64,
    minor: f64,
    o: DVec3,
    d: DVec3,
) -> Vec<Span> {
    let a = axis.normalize_or(DVec3::Z);
    let dd = d.length_squared();
    let oc = o - center;
    let tm = -oc.dot(d) / dd;
    let o1 = oc + tm * d;
    let bound = major.abs() + minor.abs();
    let h2 = bound * bound - o1.length_squared();
    if h2 < 0.0 {
        return Vec::new();
    }
    // Any positive margin puts the interval ends strictly outside the bounding sphere.
    let half = (h2 / dd).sqrt() + 1e-3 * bound / dd.sqrt();

    let k = major * major - minor * minor;
    let four_r2 = 4.0 * major * major;
    // |q|² = a2 s² + a1 s + a0; G = |q|² + R² - r²; (q·â)² = (oa + s da)².
    let (a2, a1, a0) = (dd, 2.0 * o1.dot(d), o1.length_squared());
    let (g2, g1, g0) = (a2, a1, a0 + k);
    let (oa, da) = (o1.dot(a), d.dot(a));
    // |q⊥|² = |q|² - (q·â)².
    let (p2, p1, p0) = (a2 - da * da, a1 - 2.0 * oa * da, a0 - oa * oa);
    let coeffs = [
        g0 * g0 - four_r2 * p0,
        2.0 * g1 * g0 - four_r2 * p1,
        g1 * g1 + 2.0 * g2 * g0 - four_r2 * p2,
        2.0 * g2 * g1,
        g2 * g2,
    ];

    let mut cuts = vec![-half];
    cuts.extend(poly_roots(&coeffs, -half, half));
    cuts.push(half);

    let dist = |s: f64| torus_distance(center, a, major, minor, o + (tm + s) * d);
    let normal = |s: f64| torus_normal(center, a, major, o + (tm + s) * d);
    let mut out = Vec::new();
    let mut open: Option<f64> = None;
    for w in cuts.windows(2) {
        if w[1] <= w[0] {
            continue;
        }
        let inside = dist(0.5 * (w[0] + w[1])) < 0.0;
        match (inside, open) {
            (true, None) => open = Some(w[0]),
            (false, Some(s0)) => {
                out.push(Span::new(tm + s0, tm + w[0], normal(s0), normal(w[0])));
                open = None;
            }
            _ => {}
        }
    }
    // Unreachable in exact arithmetic (the last piece is outside the bounding sphere), but a
    // span must never be left open.
    if let Some(s0) = open {
        out.push(Span::new(tm + s0, tm + half, normal(s0), normal(half)));
    }
    out
}

fn torus_distance(center: DVec3, a: DVec3, major: f64, minor: f64, p: DVec3) -> f64 {
    let q = p - center;
    let h = q.dot(a);
    let rho = (q - h * a).length();
    (rho - major).hypot(h) - minor
}

/// Gradient of the exact distance: away from the nearest point of the ring circle. It equals
/// the normalised gradient of the quartic on the surface, without its 4|q|·… scale issues.
fn torus_normal(center: DVec3, a: DVec3, major: f64, p: DVec3) -> DVec3 {
    let q = p - center;
    let h = q.dot(a);
    let qp = q - h * a;
    let rho = qp.length();
    let n = if rho > 0.0 {
        q - major * qp / rho
    } else {
        // On the axis (only a spindle or horn torus has surface there): the ring is equally
        // near in every direction, and the outward side is along the axis.
        h * a
    };
    n.normalize_or(a)
}

// ---------------------------------------------------------------------------------------------
// Real roots of a polynomial on an interval.

fn poly_eval(c: &[f64], x: f64) -> f64 {
    c.iter().rev().fold(0.0, |acc, &ci| acc * x + ci)
}

/// Forward error bound of Horner evaluation (Higham, Accuracy and Stability, §5.1).
fn poly_eval_error(c: &[f64], x: f64) -> f64 {
    let ax = x.abs();
    let mag = c
        .iter()
        .rev()
        .fold(0.0, |acc: f64, &ci| acc * ax + ci.abs());
    let n = c.len() as f64;
    2.0 * n * f64::EPSILON * mag
}

fn poly_derivative(c: &[f64]) -> Vec<f64> {
    c.iter()
        .enumerate()
        .skip(1)
        .map(|(i, &ci)| i as f64 * ci)
        .collect()
}

/// Sorted real roots of `Σ c[i] xⁱ` in `[lo, hi]`, by derivative recursion: the roots of p'
/// split `[lo, hi]` into pieces on which p is monotonic, each bisected where p changes sign.
/// Critical points where |p| is within rounding noise are returned too (double roots), so the
/// result may hold candidates that are not sign changes; callers must classify between them.
fn poly_roots(c: &[f64], lo: f64, hi: f64) -> Vec<f64> {
    let deg = match c.iter().rposition(|&ci| ci != 0.0) {
        Some(deg) => deg,
        None => return Vec::new(),
    };
    let c = &c[..=deg];
    if deg == 0 {
        return Vec::new();
    }
    if deg == 1 {
        let x = -c[0] / c[1];
        return if lo <= x && x <= hi {
            vec![x]
        } else {
            Vec::new()
        };
    }
    let crit = poly_roots(&poly_derivative(c), lo, hi);
    let mut pts = Vec::with_capacity(crit.len() + 2);
    pts.push(lo);
    pts.extend(crit.iter().copied().filter(|&x| lo < x && x < hi));
    pts.push(hi);

    let mut roots = Vec::new();
    // Neighbouring pieces can report the same shared end.
    let push = |roots: &mut Vec<f64>, x: f64| {
        if roots.last() != Some(&x) {
            roots.push(x);
        }
    };
    let width = hi - lo;
    for (i, w) in pts.windows(2).enumerate() {
        let (a, b) = (w[0], w[1]);
        let (fa, fb) = (poly_eval(c, a), poly_eval(c, b));
        let is_crit = i > 0;
        if fa == 0.0 || (is_crit && fa.abs() <= poly_eval_error(c, a)) {
            push(&mut roots, a);
        }
        if (fa < 0.0 && fb > 0.0) || (fa > 0.0 && fb < 0.0) {
            push(&mut roots, bisect(c, a, b, fa < 0.0, width));
        }
    }
    if poly_eval(c, hi) == 0.0 {
        push(&mut roots, hi);
    }
    roots
}

/// Bisection on a bracket with a sign change, down to adjacent floats (or 1e-17 of the whole
/// search interval, which is far below the tests' tolerance and bounds the iteration count).
fn bisect(c: &[f64], mut a: f64, mut b: f64, neg_at_a: bool, width: f64) -> f64 {
    let tol = width * 1e-17;
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if m <= a || m >= b || b - a <= tol {
            break;
        }
        let fm = poly_eval(c, m);
        if fm == 0.0 {
            return m;
        }
        if (fm < 0.0) == neg_at_a {
            a = m;
        } else {
            b = m;
        }
    }
    if poly_eval(c, a).abs() <= poly_eval(c, b).abs() {
        a
    } else {
        b
    }
}

// ---------------------------------------------------------------------------------------------
// Distances.

/// Exact Euclidean signed distance of a primitive (negative inside).
pub fn prim_distance(prim: &Prim, p: DVec3) -> f64 {
    match *prim {
        Prim::Sphere { center, radius } => (p - center).length() - radius,
        Prim::Box { min, max } => {
            let q = (p - 0.5 * (min + max)).abs() - 0.5 * (max - min);
            q.max(DVec3::ZERO).length() + q.max_element().min(0.0)
        }
        Prim::Cylinder {
            center,
            axis,
            radius,
            height,
        } => {
            let a = axis.normalize_or(DVec3::Z);
            let v = p - center;
            let h = v.dot(a);
            let radial = (v - h * a).length() - radius;
            match height {
                None => radial,
                Some(height) => {
                    let axial = h.abs() - 0.5 * height;
                    radial.max(0.0).hypot(axial.max(0.0)) + radial.max(axial).min(0.0)
                }
            }
        }
        Prim::Plane { point, normal } => (p - point).dot(normal.normalize_or(DVec3::Z)),
        Prim::Torus {
            center,
            axis,
            major,
            minor,
        } => torus_distance(center, axis.normalize_or(DVec3::Z), major, minor, p),
    }
}

/// Signed distance bound of a CSG expression: min for union, max for intersection,
/// max(a, -b) for difference, -a for complement. Exact in sign and zero set only.
pub fn csg_distance(csg: &Csg, prims: &[Prim], p: DVec3) -> f64 {
    match csg {
        Csg::Leaf(i) => prim_distance(&prims[*i], p),
        Csg::Not(a) => -csg_distance(a, prims, p),
        Csg::Union(a, b) => csg_distance(a, prims, p).min(csg_distance(b, prims, p)),
        Csg::Inter(a, b) => csg_distance(a, prims, p).max(csg_distance(b, prims, p)),
        Csg::Diff(a, b) => csg_distance(a, prims, p).max(-csg_distance(b, prims, p)),
    }
}

// ---------------------------------------------------------------------------------------------
// CSG and the clipped first hit.

/// Spans of a CSG expression along `origin + t * dir`.
pub fn csg_spans(csg: &Csg, prims: &[Prim], origin: DVec3, dir: DVec3) -> Vec<Span> {
    let spans = |c: &Csg| csg_spans(c, prims, origin, dir);
    match csg {
        Csg::Leaf(i) => prim_spans(&prims[*i], origin, dir),
        Csg::Not(a) => span_complement(&spans(a)),
        Csg::Union(a, b) => span_union(&spans(a), &spans(b)),
        Csg::Inter(a, b) => span_intersection(&spans(a), &spans(b)),
        Csg::Diff(a, b) => span_difference(&spans(a), &spans(b)),
    }
}

/// The first hit for `t >= 0` of the CSG solid intersected with the box `[box_min, box_max]`,
/// as `(t, outward unit normal)`.
///
/// Where the ray enters the box already inside the solid, the hit is on the box face and the
/// normal is that face's. An origin strictly inside both gives `(0.0, -dir)`; a span that ends
/// exactly at `t = 0` is behind the ray and not a hit.
pub fn first_hit(
    csg: &Csg,
    prims: &[Prim],
    origin: DVec3,
    dir: DVec3,
    box_min: DVec3,
    box_max: DVec3,
) -> Option<(f64, DVec3)> {
    let clip = box_span(box_min, box_max, origin, dir)?;
    let solid = csg_spans(csg, prims, origin, dir);
    let s = span_intersection(&solid, &[clip])
        .into_iter()
        .find(|s| s.t1 > 0.0)?;
    if s.t0 < 0.0 {
        Some((0.0, -dir))
    } else {
        // `+ 0.0` turns a -0.0 entry into 0.0, so callers never see a negative zero.
        Some((s.t0 + 0.0, s.n0))
    }
}

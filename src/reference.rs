//! The float64 reference: the first point of a ray where the scene's CSG expression over the
//! trilinear fields is `<= 0`, found slowly and plainly, for tests and `isocast accuracy`.
//!
//! It shares nothing with the fast path but the fields' node values (`Field::node_value`, the
//! same numbers the cells store): no cells, no simplified programs, no tree. The ray is
//! clipped to the grid box and walked voxel by voxel over the whole grid in f64. In each voxel
//! every field is a cubic along the ray; the roots of its derivative split it into monotone
//! pieces, each sign change is bisected to f64 precision, and the roots of all fields are
//! tried in order with the full expression (see `sample::exact` for why that is complete).
//! A voxel whose node values prove the expression positive (interval bounds over its corners,
//! which bound a trilinear field) is skipped without solving.
//!
//! The hit's normal is the world-space gradient of the field that decides the expression
//! there (negated where the expression negates it), or the grid box face's outward normal
//! where the ray enters the box already inside (SPEC 4).

use glam::{DVec3, IVec3};
use rayon::prelude::*;

use crate::csg::Expr;
use crate::ray::{Camera, Ray};
use crate::scene::Scene;

/// The reference answer for one ray: `t` is the world distance from the origin (the ray's
/// direction is unit), `normal` the outward unit normal in world space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefHit {
    pub t: f64,
    pub normal: DVec3,
    /// The ray's first point in the box was already inside.
    pub entered_inside: bool,
}

/// Reference depth (`+inf` for a miss) and normal (zero for a miss) per pixel, row-major.
pub struct RefFrame {
    pub width: u32,
    pub height: u32,
    pub depth: Vec<f64>,
    pub normals: Vec<DVec3>,
}

/// The reference for every primary ray of `camera`, in parallel over rows.
pub fn render(scene: &Scene, camera: &Camera) -> RefFrame {
    let (w, h) = (camera.width, camera.height);
    let rows: Vec<Vec<Option<RefHit>>> = (0..h)
        .into_par_iter()
        .map(|row| {
            (0..w)
                .map(|col| first_hit(scene, &camera.ray(col, row)))
                .collect()
        })
        .collect();
    let hits: Vec<Option<RefHit>> = rows.into_iter().flatten().collect();
    RefFrame {
        width: w,
        height: h,
        depth: hits
            .iter()
            .map(|h| h.map_or(f64::INFINITY, |h| h.t))
            .collect(),
        normals: hits
            .iter()
            .map(|h| h.map_or(DVec3::ZERO, |h| h.normal))
            .collect(),
    }
}

/// The reference first hit of a world-space ray (unit direction) from `t = 0`.
pub fn first_hit(scene: &Scene, ray: &Ray) -> Option<RefHit> {
    let g = &scene.grid;
    let o = g.frame.point_to_grid(ray.origin);
    let d = g.frame.dir_to_grid(ray.dir);
    let max = g.grid_max();
    let (enter, exit, axis) = clip(o, d, max)?;
    let t0 = enter.max(0.0);
    if t0 > exit {
        return None;
    }
    let nf = scene.fields.len();
    let mut corners = vec![[0.0f64; 8]; nf];
    let mut cubics = vec![[0.0f64; 4]; nf];
    let mut vals = vec![0.0f64; nf];

    // The DDA over the grid's voxels.
    let last = (g.dims.as_ivec3() - IVec3::ONE - IVec3::ONE).max(IVec3::ZERO);
    let p0 = o + d * t0;
    let mut vox = IVec3::ZERO;
    let mut step = IVec3::ZERO;
    let mut next = DVec3::splat(f64::INFINITY);
    for a in 0..3 {
        let mut v = (p0[a].floor() as i32).clamp(0, last[a]);
        if d[a] < 0.0 && v > 0 && p0[a] <= v as f64 {
            v -= 1;
        }
        vox[a] = v;
        if d[a] > 0.0 {
            step[a] = 1;
            next[a] = ((v + 1) as f64 - o[a]) / d[a];
        } else if d[a] < 0.0 {
            step[a] = -1;
            next[a] = (v as f64 - o[a]) / d[a];
        }
    }

    let mut ta = t0;
    let mut first = true;
    loop {
        let tb = next.min_element().min(exit).max(ta);
        for (f, c) in scene.fields.iter().zip(corners.iter_mut()) {
            for (k, v) in c.iter_mut().enumerate() {
                let n = vox.as_uvec3()
                    + glam::UVec3::new(k as u32 & 1, (k as u32 >> 1) & 1, k as u32 >> 2);
                *v = f.node_value(g, n.x, n.y, n.z) as f64;
            }
        }
        let local = o + d * ta - vox.as_dvec3();
        if first {
            first = false;
            for (v, c) in vals.iter_mut().zip(&corners) {
                *v = trilinear(c, local);
            }
            if eval(&scene.csg, &vals) <= 0.0 {
                let normal = match axis {
                    Some(a) if enter >= 0.0 => {
                        let mut n = DVec3::ZERO;
                        n[a] = if d[a] > 0.0 { -1.0 } else { 1.0 };
                        n
                    }
                    _ => decider_normal(scene, &corners, &vals, None, local, ray),
                };
                return Some(RefHit {
                    t: t0,
                    normal,
                    entered_inside: true,
                });
            }
        }
        let bounds: Vec<(f32, f32)> = corners
            .iter()
            .map(|c| {
                let lo = c.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = c.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                (lo as f32, hi as f32)
            })
            .collect();
        if scene.csg.interval(&bounds).0 <= 0.0 {
            let len = tb - ta;
            for (k, c) in cubics.iter_mut().zip(&corners) {
                *k = cubic_along(c, local, d, len);
            }
            // Roots in the fit's parameter x = 3 s / len. The voxel's start counts as one:
            // the previous voxel ended outside by its own cubics, but rounding may put this
            // voxel's start inside (a surface through the shared face).
            let mut roots: Vec<(f64, usize)> = vec![(0.0, usize::MAX)];
            for (k, c) in cubics.iter().enumerate() {
                for x in sign_changes(c, 3.0) {
                    roots.push((x, k));
                }
            }
            roots.sort_by(|a, b| a.0.total_cmp(&b.0).then(b.1.cmp(&a.1)));
            for (x, k) in roots {
                for (j, v) in vals.iter_mut().enumerate() {
                    *v = if j == k { 0.0 } else { poly(&cubics[j], x) };
                }
                if eval(&scene.csg, &vals) <= 0.0 {
                    let s = len * x / 3.0;
                    let p = local + d * s;
                    return Some(RefHit {
                        t: ta + s,
                        normal: decider_normal(
                            scene,
                            &corners,
                            &vals,
                            Some(k).filter(|&k| k != usize::MAX),
                            p,
                            ray,
                        ),
                        entered_inside: false,
                    });
                }
            }
        }
        if tb >= exit {
            return None;
        }
        let a = if next.x <= next.y && next.x <= next.z {
            0
        } else if next.y <= next.z {
            1
        } else {
            2
        };
        vox[a] += step[a];
        if vox[a] < 0 || vox[a] > last[a] {
            return None;
        }
        next[a] = ((vox[a] + i32::from(step[a] > 0)) as f64 - o[a]) / d[a];
        ta = tb;
    }
}

/// Slab clipping in f64 to `[0, max]`, with the entry axis; zero components never divided by.
fn clip(o: DVec3, d: DVec3, max: DVec3) -> Option<(f64, f64, Option<usize>)> {
    let (mut t0, mut t1, mut axis) = (f64::NEG_INFINITY, f64::INFINITY, None);
    for a in 0..3 {
        if d[a] == 0.0 {
            if o[a] < 0.0 || o[a] > max[a] {
                return None;
            }
            continue;
        }
        let (mut near, mut far) = (-o[a] / d[a], (max[a] - o[a]) / d[a]);
        if near > far {
            std::mem::swap(&mut near, &mut far);
        }
        if near > t0 {
            t0 = near;
            axis = Some(a);
        }
        t1 = t1.min(far);
    }
    (t0 <= t1).then_some((t0, t1, axis))
}

/// The expression in f64.
fn eval(e: &Expr, v: &[f64]) -> f64 {
    match e {
        Expr::Field(i) => v[*i],
        Expr::Not(a) => -eval(a, v),
        Expr::Union(a, b) => eval(a, v).min(eval(b, v)),
        Expr::Inter(a, b) => eval(a, v).max(eval(b, v)),
        Expr::Diff(a, b) => eval(a, v).max(-eval(b, v)),
    }
}

/// The expression with the field that gives its value and whether it is negated there; on a
/// tie the operand holding `prefer` wins, then the left one.
fn decide(e: &Expr, v: &[f64], prefer: Option<usize>) -> (f64, usize, bool) {
    let pick = |a: (f64, usize, bool), b: (f64, usize, bool), take_b: bool| {
        if take_b || (a.0 == b.0 && Some(b.1) == prefer && Some(a.1) != prefer) {
            b
        } else {
            a
        }
    };
    match e {
        Expr::Field(i) => (v[*i], *i, false),
        Expr::Not(a) => {
            let (x, i, n) = decide(a, v, prefer);
            (-x, i, !n)
        }
        Expr::Union(a, b) => {
            let (x, y) = (decide(a, v, prefer), decide(b, v, prefer));
            pick(x, y, y.0 < x.0)
        }
        Expr::Inter(a, b) => {
            let (x, y) = (decide(a, v, prefer), decide(b, v, prefer));
            pick(x, y, y.0 > x.0)
        }
        Expr::Diff(a, b) => {
            let x = decide(a, v, prefer);
            let (y, i, n) = decide(b, v, prefer);
            let y = (-y, i, !n);
            pick(x, y, y.0 > x.0)
        }
    }
}

fn decider_normal(
    scene: &Scene,
    corners: &[[f64; 8]],
    vals: &[f64],
    prefer: Option<usize>,
    local: DVec3,
    ray: &Ray,
) -> DVec3 {
    let (_, field, negated) = decide(&scene.csg, vals, prefer);
    let g = (scene.grid.frame).gradient_to_world_f64(gradient(&corners[field], local));
    let g = if negated { -g } else { g };
    let len = g.length();
    if len > 0.0 && len.is_finite() {
        g / len
    } else {
        -ray.dir
    }
}

fn trilinear(c: &[f64; 8], p: DVec3) -> f64 {
    let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
    let x00 = lerp(c[0], c[1], p.x);
    let x10 = lerp(c[2], c[3], p.x);
    let x01 = lerp(c[4], c[5], p.x);
    let x11 = lerp(c[6], c[7], p.x);
    lerp(lerp(x00, x10, p.y), lerp(x01, x11, p.y), p.z)
}

fn gradient(c: &[f64; 8], p: DVec3) -> DVec3 {
    let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
    DVec3::new(
        lerp(
            lerp(c[1] - c[0], c[3] - c[2], p.y),
            lerp(c[5] - c[4], c[7] - c[6], p.y),
            p.z,
        ),
        lerp(
            lerp(c[2] - c[0], c[3] - c[1], p.x),
            lerp(c[6] - c[4], c[7] - c[5], p.x),
            p.z,
        ),
        lerp(
            lerp(c[4] - c[0], c[5] - c[1], p.x),
            lerp(c[6] - c[2], c[7] - c[3], p.x),
            p.y,
        ),
    )
}

/// The trilinear field of `c` along `p + s d`, `s` in `[0, len]`, as cubic coefficients in
/// `x = 3 s / len`, interpolated through `x` = 0, 1, 2, 3 (exact for a cubic). Sampling inside
/// the segment keeps the fit well conditioned however long or short the segment is.
fn cubic_along(c: &[f64; 8], p: DVec3, d: DVec3, len: f64) -> [f64; 4] {
    let y = [0.0, 1.0, 2.0, 3.0].map(|x| trilinear(c, p + d * (len * x / 3.0)));
    let d1 = y[1] - y[0];
    let d2 = y[2] - 2.0 * y[1] + y[0];
    let d3 = y[3] - 3.0 * y[2] + 3.0 * y[1] - y[0];
    // Newton's forward form y0 + d1 x + d2 x(x-1)/2 + d3 x(x-1)(x-2)/6, expanded.
    [
        y[0],
        d1 - d2 / 2.0 + d3 / 3.0,
        d2 / 2.0 - d3 / 2.0,
        d3 / 6.0,
    ]
}

fn poly(k: &[f64; 4], s: f64) -> f64 {
    ((k[3] * s + k[2]) * s + k[1]) * s + k[0]
}

/// Every sign change of the cubic on `[0, len]`, ascending, each bisected until no f64 lies
/// between the bracket's ends; the returned point is the inside end (`<= 0`).
fn sign_changes(k: &[f64; 4], len: f64) -> Vec<f64> {
    let (a, b, c) = (3.0 * k[3], 2.0 * k[2], k[1]);
    let mut cuts = vec![0.0];
    let mut inner = vec![];
    if a == 0.0 {
        if b != 0.0 {
            inner.push(-c / b);
        }
    } else {
        let disc = b * b - 4.0 * a * c;
        if disc >= 0.0 {
            let q = -0.5 * (b + disc.sqrt().copysign(b));
            inner.push(q / a);
            if q != 0.0 {
                inner.push(c / q);
            }
        }
    }
    inner.retain(|&x| x > 0.0 && x < len);
    inner.sort_by(f64::total_cmp);
    cuts.extend(inner);
    cuts.push(len);
    let mut out = vec![];
    for w in cuts.windows(2) {
        let (mut lo, mut hi) = (w[0], w[1]);
        let lo_inside = poly(k, lo) <= 0.0;
        if lo_inside == (poly(k, hi) <= 0.0) {
            continue;
        }
        loop {
            let m = 0.5 * (lo + hi);
            if m <= lo || m >= hi {
                break;
            }
            if (poly(k, m) <= 0.0) == lo_inside {
                lo = m;
            } else {
                hi = m;
            }
        }
        out.push(if lo_inside { lo } else { hi });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cubic_coefficients_reproduce_the_trilinear_field() {
        let c = [0.3, -1.2, 0.7, 2.0, -0.4, 1.1, -0.9, 0.25];
        let p = DVec3::new(0.2, 0.9, 0.4);
        let d = DVec3::new(0.3, -0.5, 0.8);
        let k = cubic_along(&c, p, d, 0.6);
        for s in [0.0, 0.1, 0.37, 0.5, 0.6] {
            assert!((poly(&k, 3.0 * s / 0.6) - trilinear(&c, p + d * s)).abs() < 1e-12);
        }
    }

    #[test]
    fn both_crossings_of_a_saddle_are_found() {
        // f = (u - 0.5)(v - 0.5)·4 - small: along the diagonal u = v = s it is 4(s - 0.5)² - e,
        // negative only on a short stretch around s = 0.5.
        let e = 1e-4;
        let c = [
            1.0 - e,
            -1.0 - e,
            -1.0 - e,
            1.0 - e,
            1.0 - e,
            -1.0 - e,
            -1.0 - e,
            1.0 - e,
        ];
        let k = cubic_along(
            &c,
            DVec3::new(0.0, 0.0, 0.5),
            DVec3::new(1.0, 1.0, 0.0),
            1.0,
        );
        let r: Vec<f64> = sign_changes(&k, 3.0).iter().map(|x| x / 3.0).collect();
        assert_eq!(r.len(), 2, "{r:?}");
        let half = (e / 4.0f64).sqrt();
        assert!((r[0] - (0.5 - half)).abs() < 1e-12 && (r[1] - (0.5 + half)).abs() < 1e-12);
    }
}

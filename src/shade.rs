//! Normals and the Phong model of the thesis (3.3):
//! `I = Ia·ka·Od + Σ f_att·Ip·[kd·Od·(N·L) + ks·Os·(R·V)^n]`, with Ia and Os white.
//!
//! Normals point out of the solid, in world space. `gradient` is the analytic gradient of the
//! trilinear interpolant of the field that decides the CSG result at the hit (negated where
//! the CSG negates it); `central` takes central differences of the interpolated CSG field,
//! reaching into neighbour cells through the cell map; `central-cell` does the same with the
//! points clamped into the hit's cell; `smooth` interpolates trilinearly, between the 8 nodes
//! of the hit's voxel, node gradients of the deciding field taken by central differences of its
//! node samples (Hansson-Söderlund, Evans and Akenine-Möller, "Ray Tracing of Signed Distance
//! Function Grids", JCGT 2022), which makes it continuous across voxel faces where the other
//! methods jump. A hit on a face of the grid box, where the solid is cut (SPEC 1), has that
//! face's outward normal.

use glam::{DVec3, IVec3, Vec3};

use crate::cells::CellGrid;
use crate::csg::Op;
use crate::ray::{GridRay, Hit, RayPacket};
use crate::sample::corners::Corners8;
use crate::sample::lanes::{cell_gradient8, interpolate8};
use crate::scene::{Light, Material};
use crate::simd::{
    F8, LANES, arr, binned_code, binned_codes, bits, eq, finite, le, lt, mask, select, splat,
};
use crate::trilinear;
use wide::f64x4;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NormalMethod {
    Gradient,
    Central,
    CentralCell,
    Smooth,
}

pub struct NormalInfo {
    pub method: NormalMethod,
    pub name: &'static str,
    pub about: &'static str,
}

pub static NORMALS: &[NormalInfo] = &[
    NormalInfo {
        method: NormalMethod::Gradient,
        name: "gradient",
        about: "analytic gradient of the trilinear field that decides the CSG result",
    },
    NormalInfo {
        method: NormalMethod::Central,
        name: "central",
        about: "central differences of the CSG field, across cell borders via the cell map",
    },
    NormalInfo {
        method: NormalMethod::CentralCell,
        name: "central-cell",
        about: "central differences clamped inside the hit's cell (the thesis's; seams at cell borders)",
    },
    NormalInfo {
        method: NormalMethod::Smooth,
        name: "smooth",
        about: "node gradients by central differences, interpolated trilinearly (no jumps at voxel faces)",
    },
];

impl NormalMethod {
    pub fn from_name(name: &str) -> Option<NormalMethod> {
        NORMALS.iter().find(|n| n.name == name).map(|n| n.method)
    }

    pub fn name(self) -> &'static str {
        NORMALS
            .iter()
            .find(|n| n.method == self)
            .map(|n| n.name)
            .expect("every method is listed")
    }
}

/// Step of the central differences, in voxels.
const CENTRAL_STEP: f32 = 0.5;

/// The outward world-space unit normal at a hit. `box_face` is the outward normal of the grid
/// box face the ray entered through, when the hit is that entry point.
pub fn normal(
    cells: &CellGrid,
    hit: &Hit,
    ray: &GridRay,
    box_face: Option<Vec3>,
    method: NormalMethod,
) -> Vec3 {
    if let (true, Some(n)) = (hit.entered_inside, box_face) {
        return n;
    }
    let p = ray.origin + ray.dir * hit.t;
    let grad_grid = match method {
        NormalMethod::Gradient => gradient(cells, hit.cell, p),
        NormalMethod::Central => central(cells, hit.cell, p, value_near),
        NormalMethod::CentralCell => {
            central(cells, hit.cell, p, |cells, home, p| cells.eval(home, p).0)
        }
        NormalMethod::Smooth => smooth(cells, hit.cell, p),
    };
    let frame = &cells.grid.frame;
    let g = frame.gradient_to_world(grad_grid);
    let len = g.length();
    if len > 0.0 && len.is_finite() {
        g / len
    } else {
        // No gradient (a solid cell, a flat spot): face the viewer.
        -frame.dir_to_world(ray.dir).normalize()
    }
}

fn gradient(cells: &CellGrid, cell: u32, p: Vec3) -> Vec3 {
    let slots = cells.cell_slots(cell);
    if slots.len() > FUSED_SLOTS {
        return gradient_eval(cells, cell, p);
    }
    let prog = cells.program(cell);
    if prog.is_empty() {
        return Vec3::ZERO;
    }
    // `CellGrid::eval` and the decider's gradient in one pass: the voxel is located and its
    // corners loaded once, with the same operations, so the result is the same.
    let c = cell as usize;
    let ext = cells.hi[c] - cells.lo[c];
    let local = (p - cells.lo[c]).clamp(Vec3::ZERO, ext);
    let (base, f) = trilinear::locate(local, ext.as_uvec3(), cells.side);
    if let [Op(0)] = prog {
        // One field decides alone (the most common cell): no program to run.
        return trilinear::gradient(
            &trilinear::corners(cells.block(slots[0]), base, cells.side),
            f,
        );
    }
    let mut corners = [[0.0f32; 8]; FUSED_SLOTS];
    let mut vals = [0.0f32; FUSED_SLOTS];
    for (s, &slot) in slots.iter().enumerate() {
        corners[s] = trilinear::corners(cells.block(slot), base, cells.side);
        vals[s] = trilinear::interpolate(&corners[s], f);
    }
    let (_, slot, negated) = crate::csg::run(prog, &vals[..slots.len()]);
    let g = trilinear::gradient(&corners[slot as usize], f);
    if negated { -g } else { g }
}

/// The lane twin of [`normal`] with the gradient method, bit for bit: lane `l` of `lanes` hit
/// cell `cell[l]` at `t[l]` (not on a face of the grid box). The lanes of `known.1` come with
/// their gradient in grid units (`known.0`, as the packet sampler found it); the others are
/// taken a hit cell at a time, with `room` for the corners. Returns the normals and the lanes
/// done; the others (no gradient, or a cell of more fields than `room` holds) are left to
/// [`normal`].
pub fn gradient_normals8(
    cells: &CellGrid,
    rays: &RayPacket,
    t: &[f32; LANES],
    cell: &[u32; LANES],
    lanes: u32,
    room: &mut Corners8,
    known: ([F8; 3], u32),
) -> ([F8; 3], u32) {
    let mut done = known.1 & lanes;
    let mut g = known.0.map(|x| select(mask(done), x, splat(0.0)));
    let mut rest = lanes & !done;
    while rest != 0 {
        let c = cell[rest.trailing_zeros() as usize];
        let here = (0..LANES).fold(0, |m, l| m | ((cell[l] == c) as u32) << l) & rest;
        rest &= !here;
        let Some(d) = cell_gradient8(cells, c, rays, F8::from(*t), here, room) else {
            continue;
        };
        let m = mask(here);
        for (ga, d) in g.iter_mut().zip(d) {
            *ga = select(m, d, *ga);
        }
        done |= here;
    }
    unit_world8(cells, g, done)
}

/// Lane gradients `g` in grid units to world unit normals, as [`normal`] scales them: the
/// lanes of `done` with a gradient of finite non-zero length are returned as done.
fn unit_world8(cells: &CellGrid, g: [F8; 3], done: u32) -> ([F8; 3], u32) {
    // In world units, then unit length where there is a gradient.
    let g = cells.grid.frame.gradient_to_world8(g);
    let len = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    let ok = bits(lt(splat(0.0), len) & finite(len)) & done;
    (g.map(|x| x / len), ok)
}

/// Cells with more slots than this take the two-pass gradient.
const FUSED_SLOTS: usize = 8;

fn gradient_eval(cells: &CellGrid, cell: u32, p: Vec3) -> Vec3 {
    let (_, decider) = cells.eval(cell, p);
    let Some((slot, negated)) = decider else {
        return Vec3::ZERO;
    };
    let c = cell as usize;
    let ext = cells.hi[c] - cells.lo[c];
    let local = (p - cells.lo[c]).clamp(Vec3::ZERO, ext);
    let (base, f) = trilinear::locate(local, ext.as_uvec3(), cells.side);
    let block = cells.block(cells.cell_slots(cell)[slot as usize]);
    let g = trilinear::gradient(&trilinear::corners(block, base, cells.side), f);
    if negated { -g } else { g }
}

/// The CSG value at `p`, from the stored cell that holds it, else from `home` (clamped), so that
/// differences at a border with an unstored cell become one-sided.
fn value_near(cells: &CellGrid, home: u32, p: Vec3) -> f32 {
    let cell = cells.cell_at(p).unwrap_or(home);
    cells.eval(cell, p).0
}

/// Central differences of `value(cells, cell, point)`. With `CellGrid::eval` itself the
/// points are clamped into the hit's cell, so near a border the difference spans less than
/// two steps and is still divided by two: the thesis's version, whose normals jump at cell
/// borders.
fn central(
    cells: &CellGrid,
    cell: u32,
    p: Vec3,
    value: impl Fn(&CellGrid, u32, Vec3) -> f32,
) -> Vec3 {
    let mut g = Vec3::ZERO;
    for a in 0..3 {
        let mut e = Vec3::ZERO;
        e[a] = CENTRAL_STEP;
        g[a] = (value(cells, cell, p + e) - value(cells, cell, p - e)) / (2.0 * CENTRAL_STEP);
    }
    g
}

/// The `smooth` gradient at grid point `p` of cell `cell`, in grid units: the deciding field's
/// gradient at each node of the voxel holding `p`, by central differences of the node samples,
/// interpolated trilinearly (negated where the CSG negates the field).
///
/// A node's difference along an axis is one-sided where the node beyond it is not stored:
/// past the grid box, in an unstored cell, or in cells whose program dropped the field
/// (`CellGrid::node_value`). The other node of the voxel along that axis is always in the
/// hit's cell, so every node has at least the one-sided difference. Each node gradient depends
/// on the node and field alone, whichever cell asks, so the normal is continuous across voxel
/// and cell faces wherever one field decides.
fn smooth(cells: &CellGrid, cell: u32, p: Vec3) -> Vec3 {
    let Some(s) = smooth_stencil(cells, cell, p) else {
        return Vec3::ZERO;
    };
    // Per axis, the 8 corners' gradient component, in `trilinear::corners` order: central
    // where the node beyond is stored, one-sided over the voxel's own edge where it is not.
    let mut g = [[0.0f32; 8]; 3];
    for (a, ga) in g.iter_mut().enumerate() {
        for (k, gk) in ga.iter_mut().enumerate() {
            let (here, other, past) = (s.corner[k], s.corner[k ^ 1 << a], s.beyond[a][k]);
            let up = k >> a & 1 == 1;
            *gk = match (up, s.stored[a][k]) {
                (false, true) => (other - past) * 0.5,
                (false, false) => other - here,
                (true, true) => (past - other) * 0.5,
                (true, false) => here - other,
            };
        }
    }
    let grad = Vec3::from_array(g.map(|ga| trilinear::interpolate(&ga, s.f)));
    if s.negated { -grad } else { grad }
}

/// The lane twin of [`normal`] with the smooth method, bit for bit: lane `l` of `lanes` hit
/// cell `cell[l]` at `t[l]` (not on a face of the grid box). Each lane's nodes are gathered as
/// the scalar version gathers them (they may come from any neighbour cell); the differences,
/// the interpolation and the scaling run on lanes. Returns the normals and the lanes done; the
/// others (a solid cell, or no gradient) are left to [`normal`].
pub fn smooth_normals8(
    cells: &CellGrid,
    rays: &RayPacket,
    t: &[f32; LANES],
    cell: &[u32; LANES],
    lanes: u32,
) -> ([F8; 3], u32) {
    let mut corner = [[0.0f32; LANES]; 8];
    let mut beyond = [[[0.0f32; LANES]; 8]; 3];
    let mut stored = [[0u32; 8]; 3];
    let mut f = [[0.0f32; LANES]; 3];
    let (mut negated, mut done) = (0u32, 0u32);
    let mut rest = lanes;
    while rest != 0 {
        let l = rest.trailing_zeros() as usize;
        rest &= rest - 1;
        let ray = rays.lane(l);
        let Some(s) = smooth_stencil(cells, cell[l], ray.origin + ray.dir * t[l]) else {
            continue;
        };
        for k in 0..8 {
            corner[k][l] = s.corner[k];
            for a in 0..3 {
                beyond[a][k][l] = s.beyond[a][k];
                stored[a][k] |= (s.stored[a][k] as u32) << l;
            }
        }
        for (fa, sf) in f.iter_mut().zip(s.f.to_array()) {
            fa[l] = sf;
        }
        negated |= (s.negated as u32) << l;
        done |= 1 << l;
    }
    let corner = corner.map(F8::from);
    let f = f.map(F8::from);
    let half = splat(0.5);
    let g: [F8; 3] = std::array::from_fn(|a| {
        let ga: [F8; 8] = std::array::from_fn(|k| {
            let (here, other, past) = (corner[k], corner[k ^ 1 << a], F8::from(beyond[a][k]));
            let (central, one_sided) = if k >> a & 1 == 1 {
                ((past - other) * half, here - other)
            } else {
                ((other - past) * half, other - here)
            };
            select(mask(stored[a][k]), central, one_sided)
        });
        let d = interpolate8(&ga, f);
        select(mask(negated), -d, d)
    });
    unit_world8(cells, g, done)
}

/// What [`smooth`] reads at a hit: the 8 corners of the deciding field's voxel, the node past
/// each corner along each axis and whether it is stored, the fractions in the voxel, and
/// whether the CSG negates the field.
struct Stencil {
    corner: [f32; 8],
    beyond: [[f32; 8]; 3],
    stored: [[bool; 8]; 3],
    f: Vec3,
    negated: bool,
}

/// The nodes [`smooth`] reads at grid point `p` of cell `cell`; `None` in a solid cell.
fn smooth_stencil(cells: &CellGrid, cell: u32, p: Vec3) -> Option<Stencil> {
    let (slot, negated) = match cells.program(cell) {
        // One field decides alone (the most common cell): no program to run.
        [Op(0)] => (0, false),
        _ => cells.eval(cell, p).1?,
    };
    let c = cell as usize;
    let slot = cells.cell_slots(cell)[slot as usize];
    let side = cells.side;
    let ext = (cells.hi[c] - cells.lo[c]).as_uvec3();
    let local = (p - cells.lo[c]).clamp(Vec3::ZERO, ext.as_vec3());
    let (base, f) = trilinear::locate(local, ext, side);
    let block = cells.block(slot);
    let corner = trilinear::corners(block, base, side);
    // The voxel's low node, in the cell's own node coordinates (as `locate` finds it).
    let voxel = (local - f).as_ivec3();
    let at = |n: IVec3| n.x as usize + side * (n.y as usize + side * n.z as usize);
    // Per axis and corner, the node one step past the voxel from that corner (4 nodes on each
    // of the voxel's 6 sides), and whether it is stored. A side's nodes are in the hit cell's
    // block, or all in the neighbour cell across that face (found once), or else wherever a
    // stored cell has them.
    let mut beyond = [[0.0f32; 8]; 3];
    let mut stored = [[true; 8]; 3];
    for a in 0..3 {
        for up in [false, true] {
            let e = if up { IVec3::AXES[a] } else { -IVec3::AXES[a] };
            let face = FACE_CORNERS[a][up as usize];
            if (0..=ext[a] as i32).contains(&(voxel[a] + if up { 2 } else { -1 })) {
                for k in face {
                    beyond[a][k] = block[at(voxel + CORNER_OFFSET[k] + e)];
                }
                continue;
            }
            let across = cells.stored(cells.coord[c].as_ivec3() + e).and_then(|n| {
                let s = *cells.cell_slots(n).iter().find(|s| s.field == slot.field)?;
                Some(cells.block(s))
            });
            // The neighbour's block starts `cell` nodes along `e` from this one's.
            let size = cells.grid.cell as i32;
            for k in face {
                let n = voxel + CORNER_OFFSET[k] + e;
                // Without the neighbour, only a node on an edge of it (or any node, with cells
                // one voxel wide) can be in another cell's block.
                let inner = |b: usize| b == a || (0 < n[b] && n[b] < ext[b] as i32);
                let v = match across {
                    Some(b) => Some(b[at(n - e * size)]),
                    None if size > 1 && (0..3).all(inner) => None,
                    None => cells.node_value(slot.field, cells.lo[c].as_ivec3() + n),
                };
                (beyond[a][k], stored[a][k]) = (v.unwrap_or(0.0), v.is_some());
            }
        }
    }
    Some(Stencil {
        corner,
        beyond,
        stored,
        f,
        negated,
    })
}

/// Corner `k` of a voxel (`trilinear::corners` order) is this far from its low node.
const CORNER_OFFSET: [IVec3; 8] = [
    IVec3::new(0, 0, 0),
    IVec3::new(1, 0, 0),
    IVec3::new(0, 1, 0),
    IVec3::new(1, 1, 0),
    IVec3::new(0, 0, 1),
    IVec3::new(1, 0, 1),
    IVec3::new(0, 1, 1),
    IVec3::new(1, 1, 1),
];

/// Per axis, the voxel's corners on its low side (`[a][0]`) and on its high side (`[a][1]`).
const FACE_CORNERS: [[[usize; 4]; 2]; 3] = [
    [[0, 2, 4, 6], [1, 3, 5, 7]],
    [[0, 1, 4, 5], [2, 3, 6, 7]],
    [[0, 1, 2, 3], [4, 5, 6, 7]],
];

/// Phong with distance attenuation relative to each light's distance to the scene centre.
pub struct Phong<'a> {
    pub lights: &'a [Light],
    pub material: &'a Material,
    /// Per light: the distance at which attenuation is 1.
    pub reference: Vec<f64>,
}

impl<'a> Phong<'a> {
    pub fn new(lights: &'a [Light], material: &'a Material, centre: DVec3) -> Self {
        let reference = lights
            .iter()
            .map(|l| (l.position - centre).length().max(1e-9))
            .collect();
        Phong {
            lights,
            material,
            reference,
        }
    }

    /// f_att = min(1, 1 / (c1 + c2·d' + c3·d'²)) with d' the distance over the reference.
    pub fn attenuation(&self, light: usize, dist: f64) -> f32 {
        let d = (dist / self.reference[light]) as f32;
        (1.0 / (0.25 + 0.5 * d + 0.25 * d * d)).min(1.0)
    }

    /// Linear RGB at world point `p` with outward normal `n`, seen along `view_dir` (from the
    /// eye). `lit(i)` says whether light `i` reaches `p` (shadows).
    pub fn shade(
        &self,
        p: DVec3,
        n: Vec3,
        view_dir: Vec3,
        mut lit: impl FnMut(usize, DVec3, f64) -> bool,
    ) -> Vec3 {
        let m = self.material;
        let v = -view_dir;
        // A normal facing away from the viewer (a hit from inside) is lit as seen.
        let n = if n.dot(v) < 0.0 { -n } else { n };
        let mut c = m.color * m.ambient;
        for (i, light) in self.lights.iter().enumerate() {
            let to = light.position - p;
            let dist = to.length();
            let l = (to / dist).as_vec3();
            let ndl = n.dot(l);
            if ndl <= 0.0 || !lit(i, to / dist, dist) {
                continue;
            }
            let r = 2.0 * ndl * n - l;
            let spec = specular_power(r.dot(v).max(0.0), m.shininess);
            let f = self.attenuation(i, dist);
            c += f * light.color * (m.diffuse * m.color * ndl + m.specular * Vec3::ONE * spec);
        }
        c
    }

    /// The lane twin of [`Phong::shade`] without shadows, bit for bit: lane `l` sees the world
    /// point `eye + dir[l]·t[l]` (`dir` unit, from the eye) with outward normal `n[l]`. The
    /// distances to the lights are taken in f64 on two halves of four lanes, as the scalar
    /// version takes them in f64.
    pub fn shade8(&self, eye: DVec3, dir: &[F8; 3], t: F8, n: &[F8; 3]) -> [F8; 3] {
        let m = self.material;
        let zero = splat(0.0);
        let dot = |a: &[F8; 3], b: &[F8; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let v = dir.map(|d| -d);
        let facing_away = lt(dot(n, &v), zero);
        let n = n.map(|c| select(facing_away, -c, c));
        // The point in f64, per half: eye + dir · t with both widened exactly.
        let wide = |x: F8| -> [f64x4; 2] {
            let a = arr(x).map(f64::from);
            [
                f64x4::from([a[0], a[1], a[2], a[3]]),
                f64x4::from([a[4], a[5], a[6], a[7]]),
            ]
        };
        let (tw, dw) = (wide(t), dir.map(wide));
        let p: [[f64x4; 3]; 2] = std::array::from_fn(|h| {
            std::array::from_fn(|a| f64x4::splat(eye[a]) + dw[a][h] * tw[h])
        });
        let narrow = |x: [f64x4; 2]| -> F8 {
            let (a, b) = (x[0].to_array(), x[1].to_array());
            F8::from(std::array::from_fn::<f32, LANES, _>(|l| {
                if l < 4 { a[l] as f32 } else { b[l - 4] as f32 }
            }))
        };
        let mut c = (m.color * m.ambient).to_array().map(splat);
        let diffuse = (m.diffuse * m.color).to_array().map(splat);
        let specular = splat(m.specular * 1.0);
        for (i, light) in self.lights.iter().enumerate() {
            let mut dist = [f64x4::splat(0.0); 2];
            let mut l = [[f64x4::splat(0.0); 2]; 3];
            for h in 0..2 {
                let to: [f64x4; 3] =
                    std::array::from_fn(|a| f64x4::splat(light.position[a]) - p[h][a]);
                dist[h] = (to[0] * to[0] + to[1] * to[1] + to[2] * to[2]).sqrt();
                for a in 0..3 {
                    l[a][h] = to[a] / dist[h];
                }
            }
            let l = l.map(narrow);
            let ndl = dot(&n, &l);
            // As `ndl <= 0.0` skips a light in the scalar version (and a NaN does not).
            let lit = !le(ndl, zero);
            if bits(lit) == 0 {
                continue;
            }
            let twice = splat(2.0) * ndl;
            let r: [F8; 3] = std::array::from_fn(|a| twice * n[a] - l[a]);
            let spec = specular_power8(dot(&r, &v).fast_max(zero), m.shininess);
            let reference = f64x4::splat(self.reference[i]);
            let d = narrow([dist[0] / reference, dist[1] / reference]);
            let quarter = splat(0.25);
            let f =
                (splat(1.0) / (quarter + splat(0.5) * d + quarter * d * d)).fast_min(splat(1.0));
            for a in 0..3 {
                let term = f * splat(light.color[a]) * (diffuse[a] * ndl + specular * spec);
                c[a] = select(lit, c[a] + term, c[a]);
            }
        }
        c
    }
}

/// `x^n`, by repeated squaring for the usual whole exponents.
#[inline]
fn specular_power(x: f32, n: f32) -> f32 {
    match whole_exponent(n) {
        Some(k) => power_by_squaring(x, k, |a, b| a * b, 1.0),
        None => x.powf(n),
    }
}

/// The lane twin of [`specular_power`].
#[inline]
fn specular_power8(x: F8, n: f32) -> F8 {
    match whole_exponent(n) {
        Some(k) => power_by_squaring(x, k, |a, b| a * b, splat(1.0)),
        None => F8::from(arr(x).map(|x| x.powf(n))),
    }
}

fn whole_exponent(n: f32) -> Option<u32> {
    (n.fract() == 0.0 && (0.0..=1024.0).contains(&n)).then_some(n as u32)
}

/// `x^k` by binary powers, low bits first: the scalar and lane versions multiply in the same
/// order, so they agree bit for bit.
#[inline(always)]
fn power_by_squaring<T: Copy>(mut x: T, mut k: u32, mul: impl Fn(T, T) -> T, one: T) -> T {
    let mut acc = one;
    loop {
        if k & 1 != 0 {
            acc = mul(acc, x);
        }
        k >>= 1;
        if k == 0 {
            return acc;
        }
        x = mul(x, x);
    }
}

/// sRGB decoding (linear from encoded).
fn srgb_decode(s: f32) -> f32 {
    if s <= 0.040_45 {
        s / 12.92
    } else {
        ((s + 0.055) / 1.055).powf(2.4)
    }
}

/// Entry `k` is the linear value at which the 8-bit code steps from k to k + 1, for
/// k = 0..=254, and entry 255 is infinite (the top code never steps): encoding becomes a
/// look-up instead of a `powf` per channel.
fn srgb_steps() -> &'static [f32; 256] {
    static STEPS: std::sync::OnceLock<[f32; 256]> = std::sync::OnceLock::new();
    STEPS.get_or_init(|| {
        std::array::from_fn(|k| match k {
            255 => f32::INFINITY,
            _ => srgb_decode((k as f32 + 0.5) / 255.0),
        })
    })
}

/// Bins of the linear range [0, 1] for [`to_srgb8`]'s first guess.
const SRGB_BINS: usize = 4096;

/// Per bin, the code at the bin's low end. Steps are at least 1 / (255 · 12.92) apart, more
/// than a bin is wide, so at most one lies inside a bin: one comparison then finishes the
/// code, with no search and no branch.
///
/// Three bytes of padding follow the last bin, so that a 4-byte read at any bin stays inside.
fn srgb_bins() -> &'static [u8; SRGB_BINS + 4] {
    static BINS: std::sync::OnceLock<[u8; SRGB_BINS + 4]> = std::sync::OnceLock::new();
    BINS.get_or_init(|| {
        let steps = srgb_steps();
        std::array::from_fn(|i| {
            let x = i as f32 / SRGB_BINS as f32;
            steps[..255].partition_point(|&t| t <= x) as u8
        })
    })
}

/// Linear to sRGB, 8 bits: the code nearest to the encoded value.
pub fn to_srgb8(c: Vec3) -> [u8; 3] {
    let (steps, bins) = (srgb_steps(), srgb_bins());
    let enc = |x: f32| {
        let x = if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) };
        // The bin count is a power of two, so the product is exact and the bin holds x.
        // The code of the bin, and one more if the one step the bin may hold is at most `x`.
        binned_code(bins, steps, (x * SRGB_BINS as f32) as usize, x)
    };
    [enc(c.x), enc(c.y), enc(c.z)]
}

/// The lane twin of [`to_srgb8`] for 8 pixels, bit for bit, all on lanes: the bins and the
/// steps are gathered (`simd::binned_codes`).
pub fn to_srgb8_x8(c: &[F8; 3]) -> [[u8; 3]; LANES] {
    let (steps, bins) = (srgb_steps(), srgb_bins());
    let mut out = [[0u8; 3]; LANES];
    let n = splat(SRGB_BINS as f32);
    for (a, &x) in c.iter().enumerate() {
        // NaN to 0, then [0, 1]; `x != x` only in NaN lanes.
        let x = select(eq(x, x), x, splat(0.0))
            .fast_max(splat(0.0))
            .fast_min(splat(1.0));
        // `x · n` is exact (a power of two), in [0, SRGB_BINS].
        let bin = (x * n).fast_trunc_int();
        let code = binned_codes(bins, steps, bin.to_array(), x);
        for (o, &c) in out.iter_mut().zip(&code) {
            o[a] = c;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_on_lanes_matches_to_srgb8() {
        // Every code step and its neighbours, the ends, out-of-range values and NaN.
        let mut xs: Vec<f32> = vec![0.0, -0.0, 1.0, -1.0, 2.0, f32::NAN, f32::INFINITY, 1e-30];
        for &t in srgb_steps().iter() {
            xs.extend([t, t.next_down(), t.next_up(), t * 0.999, t * 1.001]);
        }
        xs.extend((0..=4096).map(|i| i as f32 / 4096.0));
        for chunk in xs.chunks(LANES * 3) {
            let v = |k: usize| chunk.get(k).copied().unwrap_or(0.5);
            let c: [F8; 3] = std::array::from_fn(|a| {
                F8::from(std::array::from_fn::<f32, LANES, _>(|l| v(l * 3 + a)))
            });
            let got = to_srgb8_x8(&c);
            for (l, g) in got.iter().enumerate() {
                let want = to_srgb8(Vec3::new(v(l * 3), v(l * 3 + 1), v(l * 3 + 2)));
                assert_eq!(*g, want, "{:?}", [v(l * 3), v(l * 3 + 1), v(l * 3 + 2)]);
            }
        }
    }

    #[test]
    fn no_srgb_bin_holds_two_steps() {
        // The one comparison after the bin look-up relies on it.
        let steps = &srgb_steps()[..255];
        for i in 0..SRGB_BINS {
            let (lo, hi) = (
                i as f32 / SRGB_BINS as f32,
                (i + 1) as f32 / SRGB_BINS as f32,
            );
            let inside = steps.iter().filter(|&&t| lo < t && t < hi).count();
            assert!(inside <= 1, "bin {i} holds {inside} steps");
        }
    }

    /// sRGB encoding of a linear value in [0, 1], the formula the step table replaces.
    fn srgb_encode(x: f32) -> f32 {
        if x <= 0.003_130_8 {
            12.92 * x
        } else {
            1.055 * x.powf(1.0 / 2.4) - 0.055
        }
    }

    #[test]
    fn srgb_steps_match_the_formula() {
        // The direct formula, rounded; the step table may differ only where the encoded value
        // lies within rounding of a half code.
        for i in 0..=100_000 {
            let x = i as f32 / 100_000.0;
            let direct = srgb_encode(x) * 255.0;
            let code = to_srgb8(Vec3::splat(x))[0] as f32;
            assert!(
                (code - direct).abs() <= 0.5 + 1e-3,
                "{x}: {code} vs {direct}"
            );
        }
        assert_eq!(to_srgb8(Vec3::new(0.0, 1.0, 2.0)), [0, 255, 255]);
        // The binned lookup gives the binary search's code, at and around every step.
        let steps = &srgb_steps()[..255];
        for &t in steps.iter() {
            for x in [t, t.next_down(), t.next_up(), t * 0.999, t * 1.001] {
                let want = steps.partition_point(|&s| s <= x.clamp(0.0, 1.0)) as u8;
                assert_eq!(to_srgb8(Vec3::splat(x))[0], want, "{x}");
            }
        }
        assert_eq!(to_srgb8(Vec3::new(-1.0, f32::NAN, 0.5))[0], 0);
    }

    #[test]
    fn fused_gradient_matches_the_two_pass_one() {
        use crate::scene::{BUILTIN, LoadLimits, Scene};
        let mut checked = 0;
        for b in BUILTIN {
            let scene = Scene::load(b.name, &LoadLimits::default()).expect("built-in scenes load");
            let cells = CellGrid::build(&scene);
            for cell in (0..cells.len() as u32).step_by(7) {
                let c = cell as usize;
                for k in 0..27u32 {
                    // Corners, face and edge midpoints and the centre of the cell, and points
                    // just past its faces (clamped into it).
                    let w = Vec3::new((k % 3) as f32, (k / 3 % 3) as f32, (k / 9) as f32) * 0.5;
                    let p = cells.lo[c] + (cells.hi[c] - cells.lo[c]) * (w * 1.02 - 0.01);
                    let (a, b) = (gradient(&cells, cell, p), gradient_eval(&cells, cell, p));
                    assert_eq!(
                        a.to_array().map(f32::to_bits),
                        b.to_array().map(f32::to_bits)
                    );
                    checked += 1;
                }
            }
        }
        assert!(checked > 1000, "{checked} points");
    }

    #[test]
    fn smooth_gradient_is_exact_on_a_linear_field() {
        // The plane's distance is linear, so central and one-sided node differences alike are
        // its gradient, and so is their interpolation: at cell borders, grid box faces and
        // unstored neighbours too.
        use crate::scene::{LoadLimits, Scene};
        let scene = Scene::load("diagonal", &LoadLimits::default()).expect("built-in scene");
        let cells = CellGrid::build(&scene);
        let want = Vec3::ONE / 3f32.sqrt();
        let mut checked = 0;
        // Solid boundary cells have no field and no gradient.
        for cell in (0..cells.len() as u32).filter(|&c| !cells.program(c).is_empty()) {
            let c = cell as usize;
            for k in 0..27u32 {
                let w = Vec3::new((k % 3) as f32, (k / 3 % 3) as f32, (k / 9) as f32) * 0.5;
                let p = cells.lo[c] + (cells.hi[c] - cells.lo[c]) * w;
                checked += 1;
                let g = smooth(&cells, cell, p);
                assert!((g - want).length() < 1e-5, "cell {cell} at {p}: {g}");
            }
        }
        assert!(checked > 1000, "{checked} points");
    }

    /// [`smooth`] node by node, every neighbour through `CellGrid::node_value`: the plain
    /// version the face-at-a-time one must equal.
    fn smooth_plain(cells: &CellGrid, cell: u32, p: Vec3) -> Vec3 {
        let Some((slot, negated)) = cells.eval(cell, p).1 else {
            return Vec3::ZERO;
        };
        let c = cell as usize;
        let field = cells.cell_slots(cell)[slot as usize].field;
        let ext = cells.hi[c] - cells.lo[c];
        let local = (p - cells.lo[c]).clamp(Vec3::ZERO, ext);
        let voxel = local.floor().max(Vec3::ZERO).min(ext - 1.0);
        let f = local - voxel;
        let value = |n: IVec3| cells.node_value(field, n);
        let mut g = [[0.0f32; 8]; 3];
        for k in 0..8 {
            let n = (cells.lo[c] + voxel).as_ivec3() + IVec3::new(k & 1, k >> 1 & 1, k >> 2 & 1);
            let here = value(n).expect("the voxel's nodes are in its cell");
            for (a, ga) in g.iter_mut().enumerate() {
                let e = IVec3::AXES[a];
                ga[k as usize] = match (value(n - e), value(n + e)) {
                    (Some(below), Some(above)) => (above - below) * 0.5,
                    (None, Some(above)) => above - here,
                    (Some(below), None) => here - below,
                    (None, None) => panic!("the voxel's other node along an axis is stored"),
                };
            }
        }
        let grad = Vec3::from_array(g.map(|ga| trilinear::interpolate(&ga, f)));
        if negated { -grad } else { grad }
    }

    #[test]
    fn smooth_matches_the_plain_node_by_node_version() {
        use crate::scene::{BUILTIN, LoadLimits, Scene};
        let mut checked = 0;
        for b in BUILTIN {
            let scene = Scene::load(b.name, &LoadLimits::default()).expect("built-in scenes load");
            let cells = CellGrid::build(&scene);
            for cell in 0..cells.len() as u32 {
                let c = cell as usize;
                for k in 0..64u32 {
                    // Voxel corners and middles all over the cell, borders and box faces too.
                    let w = Vec3::new((k % 4) as f32, (k / 4 % 4) as f32, (k / 16) as f32) / 3.0;
                    let p = cells.lo[c] + (cells.hi[c] - cells.lo[c]) * w + 0.37 * (k % 2) as f32;
                    let (a, b) = (smooth(&cells, cell, p), smooth_plain(&cells, cell, p));
                    assert_eq!(
                        a.to_array().map(f32::to_bits),
                        b.to_array().map(f32::to_bits),
                        "cell {cell} at {p}"
                    );
                    checked += 1;
                }
            }
        }
        assert!(checked > 10_000, "{checked} points");
    }

    #[test]
    fn node_values_match_every_block_that_holds_the_node() {
        use crate::scene::{BUILTIN, LoadLimits, Scene};
        for b in BUILTIN {
            let scene = Scene::load(b.name, &LoadLimits::default()).expect("built-in scenes load");
            let cells = CellGrid::build(&scene);
            for cell in (0..cells.len() as u32).step_by(5) {
                let c = cell as usize;
                let (lo, ext) = (
                    cells.lo[c].as_ivec3(),
                    (cells.hi[c] - cells.lo[c]).as_ivec3(),
                );
                for &slot in cells.cell_slots(cell) {
                    let block = cells.block(slot);
                    for n in [IVec3::ZERO, ext, IVec3::new(ext.x, 0, ext.z), ext / 2] {
                        let i =
                            n.x as usize + cells.side * (n.y as usize + cells.side * n.z as usize);
                        let got = cells.node_value(slot.field, lo + n);
                        assert_eq!(
                            got.map(f32::to_bits),
                            Some(block[i].to_bits()),
                            "{}",
                            b.name
                        );
                    }
                }
            }
            let outside = cells.grid.dims.as_ivec3();
            assert_eq!(cells.node_value(0, outside), None);
            assert_eq!(cells.node_value(0, IVec3::new(-1, 0, 0)), None);
        }
    }

    #[test]
    fn whole_specular_exponents_use_powers() {
        for n in [1.0f32, 2.0, 32.0, 100.0] {
            for x in [0.0f32, 0.3, 0.9, 1.0] {
                assert!((specular_power(x, n) - x.powf(n)).abs() <= 1e-5);
            }
        }
        assert!((specular_power(0.5, 2.5) - 0.5f32.powf(2.5)).abs() < 1e-6);
    }
}

//! The narrow-band signed distance of a triangle mesh on a grid, stored sparsely in bricks.
//!
//! The grid's nodes are grouped in bricks of 8³ (`BRICK`). A triangle can only matter to the
//! nodes within `band` (world units) of its bounding box, so triangles are binned into the
//! bricks those boxes reach, and each such brick (in parallel) computes, per node, the distance
//! to the nearest of its triangles (closed-form closest point, Ericson 2005, §5.1.5). Where that
//! is below `band`, the node keeps ±distance; the sign comes from the angle-weighted
//! pseudo-normal of the closest feature (Bærentzen and Aanæs 2005), which is exact for a closed,
//! consistently oriented mesh, and from the winding number (`winding`) where the feature is
//! on a hole's rim or a non-manifold edge, so holes do not flip the sign. Real meshes fold and
//! intersect themselves, which misleads a pseudo-normal here and there; neighbours whose signs
//! cannot both be right are therefore settled by the winding number too (`repair`).
//!
//! Every other node holds the clamped value ±`band`. Its sign inside a band brick spreads from
//! its axis neighbours: a node farther than `band` from the surface cannot be joined to a
//! neighbour across the surface, because the neighbour is one voxel away and `band` is more
//! than a voxel (the band is at least [`MIN_BAND`] voxels of the widest spacing). A brick that
//! has no node within the band stores no values, only one sign, from the winding number at its
//! middle node.
//!
//! Invariants: `table[b]` is `INSIDE`, `OUTSIDE` or the index of brick b's 512 values in
//! `values` (x fastest, then y, then z, as the grid); every value is in `[-band, band]`; a
//! brick marked INSIDE or OUTSIDE has every node at exactly `-band` or `+band`.

use glam::{DVec3, UVec3};
use rayon::prelude::*;

use super::TriMesh;
use super::winding::WindingTree;
use crate::field::Grid;

/// Nodes along a brick edge.
pub const BRICK: u32 = 8;
const BRICK_LEN: usize = (BRICK * BRICK * BRICK) as usize;
const INSIDE: u32 = u32::MAX;
const OUTSIDE: u32 = u32::MAX - 1;
/// The narrowest band, in voxels, that keeps the sign spreading of the module comment sound.
pub const MIN_BAND: f64 = 1.5;
/// The closest triangle index of a node that no triangle is within the band of.
const NONE: u32 = u32::MAX;

#[derive(Clone, Debug)]
pub struct MeshSdf {
    dims: UVec3,
    bricks: UVec3,
    table: Vec<u32>,
    values: Vec<f32>,
    /// The clamp value: the band in world units.
    band: f32,
    /// What was built, for `info`.
    pub triangles: usize,
    pub band_bricks: usize,
}

/// The part of a triangle its closest point lies on: decides which pseudo-normal signs it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Feature {
    Face,
    /// Vertex k of the triangle.
    Vertex(usize),
    /// Edge k, from vertex k to vertex (k + 1) % 3.
    Edge(usize),
}

/// Per-triangle data for the sign: the unit face normal, the edge pseudo-normals and whether
/// each edge (and so the sign near it) can be trusted: exactly two faces, opposite directions.
#[derive(Clone, Copy, Debug)]
struct Normals {
    face: DVec3,
    edge: [DVec3; 3],
    edge_ok: [bool; 3],
}

/// Bytes per triangle the build holds at its peak, for the budget check: the corners three
/// times over (the build's, the winding hierarchy's copy and its own), normals, the edge list,
/// node ranges, boxes and hierarchy. The heap's peak on the `dragon` data scene (202,520
/// triangles, `valgrind --tool=massif`) was 534 bytes a triangle beyond the mesh itself; the
/// sum of these parts was 412 before, and the process then outgrew its budget by 17 MiB.
const BYTES_PER_TRIANGLE: u64 = 3 * 72 + 120 + 48 + 28 + 48 + 100;

impl MeshSdf {
    /// Builds the field of `mesh` on `grid` with a band of `band_voxels` voxels of the grid's
    /// widest spacing. `max_bytes` bounds what the build allocates.
    pub fn build(
        mesh: &TriMesh,
        grid: &Grid,
        band_voxels: f64,
        max_bytes: u64,
    ) -> std::result::Result<MeshSdf, String> {
        debug_assert!(band_voxels >= MIN_BAND);
        let band = band_voxels * grid.frame.spacing.max_element();
        let dims = grid.dims;
        let bricks = (dims + UVec3::splat(BRICK - 1)) / BRICK;
        let brick_count = bricks.x as u64 * bricks.y as u64 * bricks.z as u64;
        let mut used = 0u64;
        let mut reserve = |what: &str, bytes: u64| -> std::result::Result<(), String> {
            used = used.saturating_add(bytes);
            if used > max_bytes {
                return Err(format!(
                    "the signed distance field needs more than the memory budget of {} MiB ({what})",
                    max_bytes >> 20
                ));
            }
            Ok(())
        };
        reserve("the brick table", brick_count * 4)?;
        reserve(
            "the triangle data",
            mesh.triangles.len() as u64 * BYTES_PER_TRIANGLE + mesh.vertices.len() as u64 * 32,
        )?;

        let tris: Vec<[DVec3; 3]> = mesh
            .triangles
            .iter()
            .map(|t| t.map(|v| mesh.vertices[v as usize]))
            .collect();
        let (normals, vertex_normals, vertex_ok) = pseudo_normals(mesh);

        // Node ranges each triangle can reach, and the bricks they fall in.
        let node_range = |t: &[DVec3; 3]| -> Option<(UVec3, UVec3)> {
            let lo = t[0].min(t[1]).min(t[2]) - DVec3::splat(band);
            let hi = t[0].max(t[1]).max(t[2]) + DVec3::splat(band);
            let max = (dims - UVec3::ONE).as_dvec3();
            let [glo, ghi] = grid.grid_box(lo, hi);
            let (glo, ghi) = (glo.ceil().max(DVec3::ZERO), ghi.floor().min(max));
            if glo.cmpgt(ghi).any() {
                return None;
            }
            Some((glo.as_uvec3(), ghi.as_uvec3()))
        };
        let ranges: Vec<Option<(UVec3, UVec3)>> = tris.par_iter().map(node_range).collect();
        let pairs: u64 = ranges
            .iter()
            .flatten()
            .map(|(lo, hi)| {
                let n = hi / BRICK - lo / BRICK + UVec3::ONE;
                n.x as u64 * n.y as u64 * n.z as u64
            })
            .fold(0u64, u64::saturating_add);
        reserve("the triangle bins", pairs.saturating_mul(16))?;
        let key =
            |b: UVec3| b.x as u64 + bricks.x as u64 * (b.y as u64 + bricks.y as u64 * b.z as u64);
        let mut bins: Vec<(u64, u32)> = ranges
            .par_iter()
            .enumerate()
            .flat_map_iter(|(t, r)| {
                let (lo, hi) = r.unwrap_or((UVec3::ONE, UVec3::ZERO));
                let (blo, bhi) = (lo / BRICK, hi / BRICK);
                let empty = r.is_none();
                (blo.z..=bhi.z)
                    .flat_map(move |z| {
                        (blo.y..=bhi.y)
                            .flat_map(move |y| (blo.x..=bhi.x).map(move |x| UVec3::new(x, y, z)))
                    })
                    .filter(move |_| !empty)
                    .map(move |b| (key(b), t as u32))
            })
            .collect();
        bins.par_sort_unstable();
        let mut groups: Vec<(u64, std::ops::Range<usize>)> = vec![];
        for (i, &(k, _)) in bins.iter().enumerate() {
            match groups.last_mut() {
                Some((last, r)) if *last == k => r.end = i + 1,
                _ => groups.push((k, i..i + 1)),
            }
        }
        reserve(
            "the band bricks",
            groups.len() as u64 * (BRICK_LEN as u64 * 4 + 16),
        )?;

        let tree = WindingTree::new(tris.clone());
        let inside_at = |p: DVec3| tree.winding_number(p) > 0.5;
        let ctx = BrickCtx {
            grid,
            dims,
            band,
            tris: &tris,
            normals: &normals,
            vertex_normals: &vertex_normals,
            vertex_ok: &vertex_ok,
            mesh,
            inside_at: &inside_at,
        };
        let brick_of = |k: u64| {
            let x = k % bricks.x as u64;
            let y = (k / bricks.x as u64) % bricks.y as u64;
            let z = k / (bricks.x as u64 * bricks.y as u64);
            UVec3::new(x as u32, y as u32, z as u32)
        };
        let results: Vec<(u64, BrickResult)> = groups
            .par_iter()
            .map(|(k, r)| {
                let ids: Vec<u32> = bins[r.clone()].iter().map(|&(_, t)| t).collect();
                (*k, ctx.brick(brick_of(*k), &ids))
            })
            .collect();
        drop(bins);

        const UNKNOWN: u32 = u32::MAX - 2;
        let mut table = vec![UNKNOWN; brick_count as usize];
        let band_bricks = results
            .iter()
            .filter(|(_, r)| matches!(r, BrickResult::Values(_)))
            .count();
        let mut values = Vec::with_capacity(band_bricks * BRICK_LEN);
        for (k, r) in results {
            table[k as usize] = match r {
                BrickResult::Inside => INSIDE,
                BrickResult::Outside => OUTSIDE,
                BrickResult::Values(v) => {
                    values.extend_from_slice(&v);
                    (values.len() / BRICK_LEN - 1) as u32
                }
            };
        }
        // Bricks no triangle reaches: one winding number at the middle node each.
        table.par_iter_mut().enumerate().for_each(|(k, e)| {
            if *e == UNKNOWN {
                let mid =
                    (brick_of(k as u64) * BRICK + UVec3::splat(BRICK / 2)).min(dims - UVec3::ONE);
                let p = grid.node_world(mid.x, mid.y, mid.z);
                *e = if inside_at(p) { INSIDE } else { OUTSIDE };
            }
        });
        Ok(MeshSdf {
            dims,
            bricks,
            table,
            values,
            band: band as f32,
            triangles: mesh.triangles.len(),
            band_bricks,
        })
    }

    /// The band in world units: the magnitude of every value outside it.
    pub fn band(&self) -> f32 {
        self.band
    }

    pub fn dims(&self) -> UVec3 {
        self.dims
    }

    /// Bricks in the grid, band or not.
    pub fn brick_count(&self) -> usize {
        self.table.len()
    }

    #[inline]
    fn entry(&self, b: UVec3) -> u32 {
        let k = b.x as usize
            + self.bricks.x as usize * (b.y as usize + self.bricks.y as usize * b.z as usize);
        self.table[k]
    }

    /// The signed distance at node (i, j, k), clamped to ±band.
    #[inline]
    pub fn value(&self, i: u32, j: u32, k: u32) -> f32 {
        match self.entry(UVec3::new(i, j, k) / BRICK) {
            INSIDE => -self.band,
            OUTSIDE => self.band,
            at => {
                let local = (i % BRICK) + BRICK * ((j % BRICK) + BRICK * (k % BRICK));
                self.values[at as usize * BRICK_LEN + local as usize]
            }
        }
    }

    /// The one value every node in `lo..=hi` has, when they all lie in bricks that store only
    /// a sign, and the same sign: the cell builder then needs no samples.
    pub fn constant(&self, lo: UVec3, hi: UVec3) -> Option<f32> {
        let (blo, bhi) = (lo / BRICK, hi / BRICK);
        let mut sign = None;
        for z in blo.z..=bhi.z {
            for y in blo.y..=bhi.y {
                for x in blo.x..=bhi.x {
                    let e = self.entry(UVec3::new(x, y, z));
                    if e != INSIDE && e != OUTSIDE {
                        return None;
                    }
                    if sign.is_some_and(|s| s != e) {
                        return None;
                    }
                    sign = Some(e);
                }
            }
        }
        sign.map(|e| if e == INSIDE { -self.band } else { self.band })
    }

    /// Bytes held: the brick table and the band bricks.
    pub fn memory_bytes(&self) -> usize {
        self.table.len() * 4 + self.values.len() * 4
    }
}

enum BrickResult {
    Inside,
    Outside,
    Values(Vec<f32>),
}

struct BrickCtx<'a> {
    grid: &'a Grid,
    dims: UVec3,
    band: f64,
    tris: &'a [[DVec3; 3]],
    normals: &'a [Normals],
    vertex_normals: &'a [DVec3],
    vertex_ok: &'a [bool],
    mesh: &'a TriMesh,
    inside_at: &'a (dyn Fn(DVec3) -> bool + Sync),
}

impl BrickCtx<'_> {
    /// The values of one brick from the triangles binned into it.
    fn brick(&self, b: UVec3, ids: &[u32]) -> BrickResult {
        let n0 = b * BRICK;
        let n1 = (n0 + UVec3::splat(BRICK - 1)).min(self.dims - UVec3::ONE);
        let g = self.grid;
        let idx = |p: UVec3| {
            let l = p - n0;
            (l.x + BRICK * (l.y + BRICK * l.z)) as usize
        };
        let band2 = self.band * self.band;
        let mut d2 = [band2; BRICK_LEN];
        let mut best = [NONE; BRICK_LEN];
        for &t in ids {
            let tri = &self.tris[t as usize];
            let lo = tri[0].min(tri[1]).min(tri[2]);
            let hi = tri[0].max(tri[1]).max(tri[2]);
            let band = DVec3::splat(self.band);
            let [glo, ghi] = g.grid_box(lo - band, hi + band);
            let glo = glo.ceil().max(n0.as_dvec3()).as_uvec3();
            let ghi = ghi.floor().min(n1.as_dvec3());
            if ghi.cmplt(glo.as_dvec3()).any() {
                continue;
            }
            let ghi = ghi.as_uvec3();
            // Step through the nodes of the triangle's reach in this brick; the distance to
            // its box rejects most before the closest point is computed.
            for k in glo.z..=ghi.z {
                for j in glo.y..=ghi.y {
                    for i in glo.x..=ghi.x {
                        let p = g.node_world(i, j, k);
                        let at = idx(UVec3::new(i, j, k));
                        let out = (lo - p).max(p - hi).max(DVec3::ZERO);
                        if out.length_squared() >= d2[at] {
                            continue;
                        }
                        let (c, _) = closest_point(tri, p);
                        let dd = (p - c).length_squared();
                        if dd < d2[at] {
                            d2[at] = dd;
                            best[at] = t;
                        }
                    }
                }
            }
        }
        if best.iter().all(|&t| t == NONE) {
            let mid = (n0 + UVec3::splat(BRICK / 2)).min(n1);
            let p = g.node_world(mid.x, mid.y, mid.z);
            return if (self.inside_at)(p) {
                BrickResult::Inside
            } else {
                BrickResult::Outside
            };
        }
        // Signs of the band nodes, then spread to the rest (module comment).
        let mut vals = vec![self.band as f32; BRICK_LEN];
        // 0: unknown, 1: outside, 2: inside; nodes past the grid's end stay unknown.
        let mut sign = [0u8; BRICK_LEN];
        let mut queue = Vec::with_capacity(BRICK_LEN);
        for k in n0.z..=n1.z {
            for j in n0.y..=n1.y {
                for i in n0.x..=n1.x {
                    let at = idx(UVec3::new(i, j, k));
                    let t = best[at];
                    if t == NONE {
                        continue;
                    }
                    let p = g.node_world(i, j, k);
                    let inside = self.inside(t as usize, p);
                    let d = d2[at].sqrt();
                    vals[at] = (if inside { -d } else { d }) as f32;
                    sign[at] = if inside { 2 } else { 1 };
                    queue.push(UVec3::new(i, j, k));
                }
            }
        }
        self.repair(n0, n1, &best, &mut sign, &mut vals);
        let mut head = 0;
        while head < queue.len() {
            let p = queue[head];
            head += 1;
            let s = sign[idx(p)];
            for axis in 0..3 {
                for up in [false, true] {
                    let mut q = p;
                    if up {
                        if q[axis] == n1[axis] {
                            continue;
                        }
                        q[axis] += 1;
                    } else {
                        if q[axis] == n0[axis] {
                            continue;
                        }
                        q[axis] -= 1;
                    }
                    let at = idx(q);
                    if sign[at] == 0 {
                        sign[at] = s;
                        vals[at] = if s == 2 {
                            -self.band as f32
                        } else {
                            self.band as f32
                        };
                        queue.push(q);
                    }
                }
            }
        }
        BrickResult::Values(vals)
    }

    /// Checks the pseudo-normal signs of a brick's band nodes against each other and puts the
    /// winding number's sign where they contradict. Two axis neighbours whose distances add up
    /// to more than the voxel between them cannot have the surface between them, so they must
    /// share a sign; where they do not (a fold or self-intersection of the mesh misleads the
    /// pseudo-normal), both are decided by the winding number, and so, in turn, are the
    /// neighbours that a changed sign contradicts, until the brick agrees with itself.
    fn repair(
        &self,
        n0: UVec3,
        n1: UVec3,
        best: &[u32; BRICK_LEN],
        sign: &mut [u8; BRICK_LEN],
        vals: &mut [f32],
    ) {
        let g = self.grid;
        let side = BRICK as usize;
        let stride = [1, side, side * side];
        let at = |p: UVec3| {
            let l = p - n0;
            (l.x + BRICK * (l.y + BRICK * l.z)) as usize
        };
        // Band neighbours of a node along each axis, with the voxel length between them.
        let neighbours = |p: UVec3| {
            let mut out = [(0usize, 0.0f64); 6];
            let mut n = 0;
            for axis in 0..3 {
                if p[axis] > n0[axis] {
                    out[n] = (at(p) - stride[axis], g.frame.spacing[axis]);
                    n += 1;
                }
                if p[axis] < n1[axis] {
                    out[n] = (at(p) + stride[axis], g.frame.spacing[axis]);
                    n += 1;
                }
            }
            (out, n)
        };
        let node = |i: usize| {
            n0 + UVec3::new(
                (i % side) as u32,
                ((i / side) % side) as u32,
                (i / (side * side)) as u32,
            )
        };
        let contradicts = |a: usize, b: usize, h: f64, sign: &[u8; BRICK_LEN], vals: &[f32]| {
            best[b] != NONE
                && sign[a] != sign[b]
                && (vals[a].abs() as f64 + vals[b].abs() as f64) > h * (1.0 + 1e-6)
        };
        let mut work = vec![];
        for (a, &t) in best.iter().enumerate() {
            if t == NONE {
                continue;
            }
            let (nb, n) = neighbours(node(a));
            if nb[..n]
                .iter()
                .any(|&(b, h)| contradicts(a, b, h, sign, vals))
            {
                work.push(a);
            }
        }
        let mut verified = [false; BRICK_LEN];
        while let Some(a) = work.pop() {
            if verified[a] {
                continue;
            }
            verified[a] = true;
            let p = node(a);
            let inside = (self.inside_at)(g.node_world(p.x, p.y, p.z));
            if inside == (sign[a] == 2) {
                continue;
            }
            sign[a] = if inside { 2 } else { 1 };
            vals[a] = -vals[a];
            let (nb, n) = neighbours(p);
            for &(b, h) in &nb[..n] {
                if !verified[b] && contradicts(a, b, h, sign, vals) {
                    work.push(b);
                }
            }
        }
    }

    /// Whether `p` is inside, judged at its closest point on triangle `t`.
    fn inside(&self, t: usize, p: DVec3) -> bool {
        let tri = &self.tris[t];
        let (c, feature) = closest_point(tri, p);
        let nm = &self.normals[t];
        let normal = match feature {
            Feature::Face => Some(nm.face),
            Feature::Edge(e) => nm.edge_ok[e].then_some(nm.edge[e]),
            Feature::Vertex(v) => {
                let id = self.mesh.triangles[t][v] as usize;
                self.vertex_ok[id].then_some(self.vertex_normals[id])
            }
        };
        match normal {
            Some(n) => (p - c).dot(n) < 0.0,
            None => (self.inside_at)(p),
        }
    }
}

/// The closest point of triangle `t` to `p`, and the feature it lies on (Ericson 2005,
/// "Real-Time Collision Detection", §5.1.5).
fn closest_point(t: &[DVec3; 3], p: DVec3) -> (DVec3, Feature) {
    let [a, b, c] = *t;
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, Feature::Vertex(0));
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (b, Feature::Vertex(1));
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (a + ab * v, Feature::Edge(0));
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (c, Feature::Vertex(2));
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (a + ac * w, Feature::Edge(2));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (b + (c - b) * w, Feature::Edge(1));
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    (a + ab * v + ac * w, Feature::Face)
}

/// Face normals, edge pseudo-normals (sum of the two faces' normals) and angle-weighted vertex
/// pseudo-normals. An edge is trusted when exactly two faces share it and run it in opposite
/// directions; a vertex when every edge at it is trusted.
fn pseudo_normals(mesh: &TriMesh) -> (Vec<Normals>, Vec<DVec3>, Vec<bool>) {
    let corners = |t: &[u32; 3]| t.map(|v| mesh.vertices[v as usize]);
    let mut normals: Vec<Normals> = mesh
        .triangles
        .par_iter()
        .map(|t| {
            let [a, b, c] = corners(t);
            Normals {
                face: (b - a).cross(c - a).normalize(),
                edge: [DVec3::ZERO; 3],
                edge_ok: [false; 3],
            }
        })
        .collect();
    // Edges sorted by their undirected key bring the faces that share them together.
    let mut edges: Vec<(u64, u32, u8)> = mesh
        .triangles
        .iter()
        .enumerate()
        .flat_map(|(t, tri)| {
            (0..3).map(move |e| {
                let (a, b) = (tri[e], tri[(e + 1) % 3]);
                ((a.min(b) as u64) << 32 | a.max(b) as u64, t as u32, e as u8)
            })
        })
        .collect();
    edges.par_sort_unstable();
    let mut vertex_ok = vec![true; mesh.vertices.len()];
    for group in edges.chunk_by(|x, y| x.0 == y.0) {
        let ok = group.len() == 2 && {
            let (t0, e0) = (group[0].1 as usize, group[0].2 as usize);
            let (t1, e1) = (group[1].1 as usize, group[1].2 as usize);
            mesh.triangles[t0][e0] != mesh.triangles[t1][e1]
        };
        if ok {
            let n = normals[group[0].1 as usize].face + normals[group[1].1 as usize].face;
            for &(_, t, e) in group {
                normals[t as usize].edge[e as usize] = n;
                normals[t as usize].edge_ok[e as usize] = true;
            }
        } else {
            let k = group[0].0;
            vertex_ok[(k >> 32) as usize] = false;
            vertex_ok[(k & 0xffff_ffff) as usize] = false;
        }
    }
    let mut vertex_normals = vec![DVec3::ZERO; mesh.vertices.len()];
    for (t, tri) in mesh.triangles.iter().enumerate() {
        let p = corners(tri);
        for k in 0..3 {
            let u = (p[(k + 1) % 3] - p[k]).normalize();
            let v = (p[(k + 2) % 3] - p[k]).normalize();
            let angle = u.dot(v).clamp(-1.0, 1.0).acos();
            vertex_normals[tri[k] as usize] += angle * normals[t].face;
        }
    }
    (normals, vertex_normals, vertex_ok)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_point_features() {
        let t = [DVec3::ZERO, DVec3::X, DVec3::Y];
        let cases = [
            (
                DVec3::new(0.2, 0.2, 1.0),
                Feature::Face,
                DVec3::new(0.2, 0.2, 0.0),
            ),
            (DVec3::new(-1.0, -1.0, 0.5), Feature::Vertex(0), DVec3::ZERO),
            (DVec3::new(2.0, -0.1, 0.0), Feature::Vertex(1), DVec3::X),
            (DVec3::new(-0.1, 3.0, 0.0), Feature::Vertex(2), DVec3::Y),
            (
                DVec3::new(0.5, -1.0, 0.0),
                Feature::Edge(0),
                DVec3::new(0.5, 0.0, 0.0),
            ),
            (
                DVec3::new(1.0, 1.0, 0.0),
                Feature::Edge(1),
                DVec3::new(0.5, 0.5, 0.0),
            ),
            (
                DVec3::new(-1.0, 0.5, 2.0),
                Feature::Edge(2),
                DVec3::new(0.0, 0.5, 0.0),
            ),
        ];
        for (p, f, c) in cases {
            let (got, feat) = closest_point(&t, p);
            assert_eq!(feat, f, "{p}");
            assert!(got.distance(c) < 1e-12, "{p}: {got} != {c}");
        }
    }
}

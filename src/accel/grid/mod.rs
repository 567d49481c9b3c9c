//! `grid`: a uniform grid of macrocells over the stored cells, the classic volume structure
//! (Parker et al. 1998), walked by a 3D DDA (`dda.rs`, Amanatides and Woo) for single rays and
//! slice by slice for packets (`packet.rs`, Wald et al.'s coherent grid traversal).
//!
//! A macrocell is a cube of `s`³ cells of the cell lattice, aligned to it, so every stored
//! cell lies in exactly one macrocell; `s` is the smallest side whose face holds
//! `--leaf-cells` cells (a surface passes about `s²` cells of a macrocell it crosses), made
//! larger where the lattice would hold more than [`MAX_MACROS_PER_CELL`] macrocells a stored
//! cell, so that memory follows the cells. The lattice spans the macrocells between the
//! stored cells' lowest and highest coordinates. Empty macrocells hold nothing: only cells the
//! surface can pass are stored, so an occupied macrocell is the min–max grid's "may hold the
//! isovalue" and an empty one its "cannot".
//!
//! Layout: macrocells x fastest; `start[m]..start[m + 1]` indexes macrocell `m`'s cells in
//! `runs` (compressed rows), cells in index order within a run.
//!
//! Invariants (checked by [`MacroGrid::validate`]): `start` rises from 0 to the cell count;
//! every stored cell is in exactly one run, that of the macrocell its box lies in; `bounds` is
//! the box of the cells.
//!
//! Both walks hand macrocells to the shared samplers of `accel::leaf` in order of the ray's
//! entry and keep the rule there: a macrocell's cells are entered no earlier than the ray
//! enters the macrocell (both computed with `clip_box`'s formula, whose steps are monotone), so
//! a walk stops at the first macrocell entered after its hit cell's entry; ties are visited.

mod dda;
mod packet;

use glam::{UVec3, Vec3};

use super::{Accel, AccelInfo, Query, Scratch, Shape, cells_box};
use crate::cells::CellGrid;
use crate::ray::{GridRay, Hit, PacketHits, RayPacket};

pub const INFO: AccelInfo = AccelInfo {
    name: "grid",
    about: "uniform macrocell grid (cubes of cells, side from --leaf-cells) walked by a 3D DDA, packets slice by slice",
    leaves: true,
    build: |cells, opts| Ok(Box::new(MacroGrid::build(cells, opts.leaf_cells))),
    peak_bytes: |cells, opts| MacroGrid::peak_bytes(cells, opts.leaf_cells),
};

/// The most macrocells the lattice may hold per stored cell (plus [`MIN_MACROS`]): a sparser
/// lattice gets larger macrocells. With 4-byte offsets this keeps the grid within 4 bytes a
/// macrocell, 32 bytes a cell.
pub const MAX_MACROS_PER_CELL: u64 = 8;
const MIN_MACROS: u64 = 4096;

/// The lattice of macrocells: their side in cells, the cell coordinate of macrocell 0's
/// lowest cell, and their count along each axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Lattice {
    pub side: u32,
    pub first: UVec3,
    pub dims: UVec3,
}

impl Lattice {
    /// The lattice for `cells` with about `leaf_cells` cells on a macrocell's face.
    pub fn of(cells: &CellGrid, leaf_cells: u32) -> Lattice {
        let (mut lo, mut hi) = (UVec3::MAX, UVec3::ZERO);
        for &c in &cells.coord {
            (lo, hi) = (lo.min(c), hi.max(c));
        }
        if cells.coord.is_empty() {
            (lo, hi) = (UVec3::ZERO, UVec3::ZERO);
        }
        let want = leaf_cells.max(1) as u64;
        let mut side = (1..)
            .find(|&s: &u32| s as u64 * s as u64 >= want)
            .unwrap_or(1);
        let limit = cells.len() as u64 * MAX_MACROS_PER_CELL + MIN_MACROS;
        loop {
            let l = Lattice::with_side(side, lo, hi);
            if l.len() as u64 <= limit {
                return l;
            }
            side += 1;
        }
    }

    fn with_side(side: u32, lo: UVec3, hi: UVec3) -> Lattice {
        let first = lo / side;
        Lattice {
            side,
            first: first * side,
            dims: hi / side - first + UVec3::ONE,
        }
    }

    pub fn len(&self) -> usize {
        self.dims.as_u64vec3().element_product() as usize
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The macrocell a cell coordinate lies in.
    #[inline]
    pub fn of_cell(&self, coord: UVec3) -> usize {
        let m = (coord - self.first) / self.side;
        self.index(m)
    }

    #[inline(always)]
    pub fn index(&self, m: UVec3) -> usize {
        (m.x + self.dims.x * (m.y + self.dims.y * m.z)) as usize
    }
}

pub struct MacroGrid {
    pub lattice: Lattice,
    /// Macrocell edge in grid units (voxels): `side · cell`.
    pub size: f32,
    /// Grid coordinates of macrocell 0's lowest corner.
    pub origin: Vec3,
    /// Per macrocell, where its run starts in `runs`; one more entry closes the last.
    pub start: Vec<u32>,
    pub runs: Vec<u32>,
    /// Per macrocell, its chessboard distance in macrocells to the nearest occupied one (0
    /// for an occupied one, at most 255): the cube of macrocells within one less of it is
    /// empty, which a walk leaps over.
    pub empty: Vec<u8>,
    pub bounds: [Vec3; 2],
    /// The most cells in one macrocell.
    pub most: u32,
}

impl MacroGrid {
    pub fn build(cells: &CellGrid, leaf_cells: u32) -> MacroGrid {
        let lattice = Lattice::of(cells, leaf_cells);
        let n = lattice.len();
        // Counting sort of the cells by macrocell: counts, then offsets, then the cells.
        let mut start = vec![0u32; n + 1];
        for &c in &cells.coord {
            start[lattice.of_cell(c) + 1] += 1;
        }
        let most = start.iter().copied().max().unwrap_or(0);
        for m in 0..n {
            start[m + 1] += start[m];
        }
        let mut fill = start.clone();
        fill.pop();
        let mut runs = vec![0u32; cells.len()];
        for (i, &c) in cells.coord.iter().enumerate() {
            let m = lattice.of_cell(c);
            runs[fill[m] as usize] = i as u32;
            fill[m] += 1;
        }
        let cell = cells.grid.cell;
        let empty = chessboard(&lattice, &start);
        MacroGrid {
            empty,
            lattice,
            size: (lattice.side * cell) as f32,
            origin: (lattice.first * cell).as_vec3(),
            start,
            runs,
            bounds: cells_box(cells, 0..cells.len() as u32),
            most,
        }
    }

    /// What `build` holds at its peak: the offsets twice (the fill cursor is a copy), the
    /// runs and the distances.
    pub fn peak_bytes(cells: &CellGrid, leaf_cells: u32) -> u64 {
        let n = Lattice::of(cells, leaf_cells).len() as u64;
        (2 * (n + 1) + cells.len() as u64) * 4 + n + std::mem::size_of::<MacroGrid>() as u64
    }

    /// The cells of macrocell `m`.
    #[inline(always)]
    pub fn run(&self, m: usize) -> &[u32] {
        &self.runs[self.start[m] as usize..self.start[m + 1] as usize]
    }

    /// Grid coordinate of lattice plane `k` on axis `a` (plane `k` is macrocell `k`'s low face).
    #[inline(always)]
    pub fn plane(&self, a: usize, k: i32) -> f32 {
        self.origin[a] + k as f32 * self.size
    }

    pub fn validate(&self, cells: &CellGrid) -> std::result::Result<(), String> {
        let n = self.lattice.len();
        if self.start.len() != n + 1 || self.start[0] != 0 {
            return Err("the offsets do not cover the lattice from 0".into());
        }
        if self.start.windows(2).any(|w| w[0] > w[1]) {
            return Err("the offsets fall".into());
        }
        if self.start[n] as usize != self.runs.len() || self.runs.len() != cells.len() {
            return Err("the runs do not hold every cell once".into());
        }
        let mut seen = vec![false; cells.len()];
        let l = &self.lattice;
        for z in 0..l.dims.z {
            for y in 0..l.dims.y {
                for x in 0..l.dims.x {
                    let m = UVec3::new(x, y, z);
                    let lo = self.origin + m.as_vec3() * self.size;
                    let region = [lo, lo + Vec3::splat(self.size)];
                    let run = self.run(l.index(m));
                    super::check_leaf_run(cells, l.index(m), run, &mut seen, Some(region))?;
                    if run.windows(2).any(|w| w[0] >= w[1]) {
                        return Err(format!("macrocell {m} holds its cells out of order"));
                    }
                }
            }
        }
        if self.bounds != cells_box(cells, 0..cells.len() as u32) {
            return Err("the box is not the cells' box".into());
        }
        if self.empty != chessboard(l, &self.start) {
            return Err("the empty distances are not the chessboard distances".into());
        }
        Ok(())
    }
}

impl Accel for MacroGrid {
    fn info(&self) -> &'static AccelInfo {
        &INFO
    }

    fn bounds(&self) -> [Vec3; 2] {
        self.bounds
    }

    fn memory_bytes(&self) -> usize {
        (self.start.len() + self.runs.len()) * 4
            + self.empty.len()
            + std::mem::size_of::<MacroGrid>()
    }

    fn shape(&self) -> Shape {
        Shape {
            nodes: self.lattice.len() as u64,
            depth: 0,
            leaf_cells: self.most,
        }
    }

    fn describe(&self) -> String {
        let l = &self.lattice;
        let occupied = self.start.windows(2).filter(|w| w[1] > w[0]).count();
        format!(
            "{}×{}×{} macrocells of {}³ cells ({} voxels a side), {} of them occupied, at most {} cells in one",
            l.dims.x, l.dims.y, l.dims.z, l.side, self.size, occupied, self.most
        )
    }

    fn validate(&self, cells: &CellGrid) -> std::result::Result<(), String> {
        MacroGrid::validate(self, cells)
    }

    fn trace(&self, q: Query, ray: &GridRay, t0: f32, t1: f32, s: &mut Scratch) -> Option<Hit> {
        crate::count!(s.counters.rays += 1);
        dda::walk(self, q, ray, [t0, t1], [t0, t1], None, s).map(|r| r.hit)
    }

    fn trace_packet(&self, q: Query, p: &RayPacket, single_at: u32, s: &mut Scratch) -> PacketHits {
        packet::trace_packet(self, q, p, single_at, s)
    }
}

/// Each macrocell's chessboard (L∞) distance to the nearest occupied macrocell, capped at 255
/// (where none is occupied, 255 everywhere): two raster sweeps of the 26-neighbour unit mask,
/// which give that distance exactly.
fn chessboard(l: &Lattice, start: &[u32]) -> Vec<u8> {
    let n = l.len();
    let mut d: Vec<u8> = (0..n)
        .map(|m| if start[m + 1] > start[m] { 0 } else { 255 })
        .collect();
    let dims = l.dims.as_ivec3();
    let at = |x: i32, y: i32, z: i32| (x + dims.x * (y + dims.y * z)) as usize;
    let sweep = |d: &mut Vec<u8>, forward: bool| {
        let order = |k: i32, len: i32| if forward { k } else { len - 1 - k };
        for zi in 0..dims.z {
            for yi in 0..dims.y {
                for xi in 0..dims.x {
                    let (x, y, z) = (order(xi, dims.x), order(yi, dims.y), order(zi, dims.z));
                    let mut best = d[at(x, y, z)];
                    // The 13 neighbours a sweep has passed: earlier in raster order.
                    for (dz, dy, dx) in HALF {
                        let s = if forward { -1 } else { 1 };
                        let (nx, ny, nz) = (x + s * dx, y + s * dy, z + s * dz);
                        if (0..dims.x).contains(&nx)
                            && (0..dims.y).contains(&ny)
                            && (0..dims.z).contains(&nz)
                        {
                            best = best.min(d[at(nx, ny, nz)].saturating_add(1));
                        }
                    }
                    d[at(x, y, z)] = best;
                }
            }
        }
    };
    sweep(&mut d, true);
    sweep(&mut d, false);
    d
}

/// The neighbours `(dz, dy, dx)` before a macrocell in raster order (x fastest).
const HALF: [(i32, i32, i32); 13] = [
    (0, 0, 1),
    (0, 1, -1),
    (0, 1, 0),
    (0, 1, 1),
    (1, -1, -1),
    (1, -1, 0),
    (1, -1, 1),
    (1, 0, -1),
    (1, 0, 0),
    (1, 0, 1),
    (1, 1, -1),
    (1, 1, 0),
    (1, 1, 1),
];

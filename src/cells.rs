//! The sparse cell grid: only the cells the scene's surface can pass, each self-contained.
//!
//! The grid is cut into cells of `cell`³ voxels from node 0 (the last along an axis may be
//! thinner). A cell is stored when the CSG expression, pushed through the node minima and
//! maxima of its fields as intervals, can change sign in it, or when it is inside the solid
//! and touches the grid box, whose faces are then surface (SPEC 1). A stored cell keeps its
//! simplified CSG program and, for each field left in it, a block of `(cell+1)³` node samples.
//!
//! Layout (structure of arrays, no heap allocation per cell):
//! - `slabs[f]`: one contiguous `f32` slab per field; a cell's block for field `f` starts at
//!   a multiple of `block_len`, x fastest. Cells thinner than `cell` repeat their last node.
//! - per cell, parallel arrays: `coord` (cell coordinate), `lo`/`hi` (grid-space bounds),
//!   `slots[slot_start[c]..slot_start[c+1]]` (field and slab offset of each slot),
//!   `ops[prog_start[c]..prog_start[c+1]]` (the postfix program; empty means solid inside).
//! - `gradient_bound`: per cell, the largest difference between neighbouring nodes along each
//!   axis over all its fields, which bounds the trilinear CSG field's gradient in the cell
//!   (the adaptive search's safe step).
//! - `open`: per cell, `open_words` words of one bit per voxel (`x + cell (y + cell z)`), set
//!   where the voxel may hold surface: where the program's interval extension over the
//!   voxel's corner ranges is not positive. The exact search steps over the others unread.
//! - `interior`: one bit per grid cell, set where an unstored cell is wholly inside the solid,
//!   so that an eye there knows it is inside.
//! - `map`: cell coordinate → cell index, for neighbours (central differences across cells,
//!   node samples outside a cell's own block: `node_value`).
//! - `fetch_ahead`: set where the cells outgrow a core's cache, so that the walks fetch a
//!   leaf's cells ahead of sampling them (`prefetch`); it changes no value.
//!
//! Invariant: every slot of a cell is read by its program; every program is non-constant
//! unless its cell is a solid boundary cell.
//!
//! The build holds at most the bytes it is given ([`CellGrid::build_within`], `--max-memory`),
//! counting each cell as it is found, and refuses with the peak it would need.
//!
//! The build runs on all cores: each z-layer of cells is found and laid out by one task, and
//! the layers are joined in z order (their samples copied in parallel), so the cells and their
//! order do not depend on the thread count.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use glam::{IVec3, UVec3, Vec3};
use rayon::prelude::*;
use rustc_hash::FxHashMap;

use crate::csg::{Class, Op, Simplified};
use crate::field::Grid;
use crate::scene::Scene;
use crate::trilinear;

/// One slot of a cell: which field, and where its block starts in that field's slab.
#[derive(Clone, Copy, Debug, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct Slot {
    pub field: u32,
    pub offset: u32,
}

#[derive(Debug)]
pub struct CellGrid {
    pub grid: Grid,
    pub cells_per_axis: UVec3,
    /// Samples along a block edge: `cell + 1`.
    pub side: usize,
    /// Samples in one block: `side³`.
    pub block_len: usize,
    pub coord: Vec<UVec3>,
    pub lo: Vec<Vec3>,
    pub hi: Vec<Vec3>,
    pub slot_start: Vec<u32>,
    pub slots: Vec<Slot>,
    pub prog_start: Vec<u32>,
    pub ops: Vec<Op>,
    pub slabs: Vec<Vec<f32>>,
    pub gradient_bound: Vec<Vec3>,
    /// Words of `open` per cell: `cell³` bits.
    pub open_words: usize,
    /// Per cell, one bit per voxel: set where the voxel may hold surface (see the module).
    pub open: Vec<u64>,
    /// One bit per cell of the grid: set for the unstored cells that are wholly inside.
    pub interior: Vec<u64>,
    pub map: FxHashMap<u64, u32>,
    /// Whether the walks ask the cache for a leaf's cells ahead of sampling them
    /// ([`CellGrid::prefetch`]): only where the cells outgrow a core's cache
    /// ([`PREFETCH_BYTES`]); below that they stay cached from frame to frame and the requests
    /// are only cost.
    pub fetch_ahead: bool,
}

/// What the builder found for one cell before it is laid out.
struct Built {
    coord: UVec3,
    fields: Vec<usize>,
    ops: Vec<Op>,
    blocks: Vec<f32>,
    open: Vec<u64>,
}

/// One z-layer's cells laid out as the grid lays them out, so that the grid is the layers
/// joined in order: a slot's offset counts from the layer's own part of its field's slab, and
/// `slot_end` / `prog_end` (each cell's end) from the layer's own slots and ops.
struct Layer {
    coord: Vec<UVec3>,
    slot_end: Vec<u32>,
    slots: Vec<Slot>,
    prog_end: Vec<u32>,
    ops: Vec<Op>,
    slabs: Vec<Vec<f32>>,
    gradient_bound: Vec<Vec3>,
    open: Vec<u64>,
    /// The layer's unstored cells that are wholly inside.
    interior: Vec<UVec3>,
}

impl Layer {
    /// Lays out the cells a layer found, each array at its exact size, dropping each cell's
    /// own arrays once copied: so the layer never holds more than its cells as found (which
    /// is what the build counts for them), and the layers are laid out on all cores.
    fn lay_out(found: Vec<Built>, interior: Vec<UVec3>, nf: usize, side: usize) -> Layer {
        let block_len = side * side * side;
        let mut slab_len = vec![0usize; nf];
        let (mut slots, mut ops, mut open) = (0, 0, 0);
        for b in &found {
            for &f in &b.fields {
                slab_len[f] += block_len;
            }
            slots += b.fields.len();
            ops += b.ops.len();
            open += b.open.len();
        }
        let n = found.len();
        let mut l = Layer {
            coord: Vec::with_capacity(n),
            slot_end: Vec::with_capacity(n),
            slots: Vec::with_capacity(slots),
            prog_end: Vec::with_capacity(n),
            ops: Vec::with_capacity(ops),
            slabs: slab_len
                .iter()
                .map(|&len| Vec::with_capacity(len))
                .collect(),
            gradient_bound: Vec::with_capacity(n),
            open: Vec::with_capacity(open),
            interior,
        };
        for b in found {
            l.coord.push(b.coord);
            for (s, &f) in b.fields.iter().enumerate() {
                let slab = &mut l.slabs[f];
                l.slots.push(Slot {
                    field: f as u32,
                    offset: u32::try_from(slab.len()).expect("slab offsets fit in u32"),
                });
                slab.extend_from_slice(&b.blocks[s * block_len..(s + 1) * block_len]);
            }
            l.gradient_bound.push(
                b.blocks
                    .chunks_exact(block_len)
                    .map(|blk| edge_bound(blk, side))
                    .fold(Vec3::ZERO, Vec3::max),
            );
            l.ops.extend_from_slice(&b.ops);
            l.open.extend_from_slice(&b.open);
            l.slot_end.push(l.slots.len() as u32);
            l.prog_end.push(l.ops.len() as u32);
        }
        l
    }
}

/// Cells of more bytes than this (more than a core's second-level cache holds on the CPUs
/// of today) are fetched ahead by the walks; measured on `dragon-vdb` (24 MB of cells) it
/// pays, on the built-in scenes (under 1 MB) it costs.
pub const PREFETCH_BYTES: usize = 4 << 20;

/// Bytes a stored cell's record takes in the laid-out grid besides its samples and bits:
/// `coord`, `lo`, `hi`, `gradient_bound`, `slot_start`, `prog_start` (as `memory_bytes` counts).
const RECORD_BYTES: usize = 12 + 12 + 12 + 12 + 4 + 4;

/// Cells along x taken together by the build's first look: a run that the fields' cheap bounds
/// settle as outside is passed over whole.
const RUN: u32 = 8;

/// Whether the box `lo..=hi` is outside the solid by the fields' cheap bounds alone. Then so is
/// every cell in it, and none is stored or interior: a cell's bound holds its nodes, which the
/// box's bound holds too, so a field the box settles settles the same way in the cell, and the
/// expression's classes only sharpen from box to cell. `class` is scratch, a slot a field.
fn run_outside(scene: &Scene, grid: &Grid, lo: UVec3, hi: UVec3, class: &mut [Class]) -> bool {
    for (f, field) in scene.fields.iter().enumerate() {
        class[f] = match field.bound(grid, lo, hi) {
            Some((a, b)) => Class::of(a, b),
            None => return false,
        };
    }
    matches!(scene.csg.simplify(class), Simplified::Outside)
}

/// `slice` cut into consecutive parts of the given lengths (which sum to at most its length).
fn split_by<T>(mut slice: &mut [T], lens: impl Iterator<Item = usize>) -> Vec<&mut [T]> {
    lens.map(|n| {
        let (part, rest) = std::mem::take(&mut slice).split_at_mut(n);
        slice = rest;
        part
    })
    .collect()
}

/// Bytes the neighbour map of `cells` entries takes: hashbrown's buckets (a power of two at
/// least 8/7 of the entries) of key, value and control byte.
fn map_bytes(cells: usize) -> usize {
    (cells * 8 / 7 + 1).next_power_of_two() * (8 + 4 + 1)
}

impl Built {
    /// Bytes it holds until laid out, its heap blocks and its place in a layer's list, whose
    /// doubling may leave half of it unused.
    fn bytes(&self) -> usize {
        const HEAP: usize = 16; // the allocator's own header per block
        2 * std::mem::size_of::<Built>()
            + self.fields.len() * 8
            + self.ops.len()
            + self.blocks.len() * 4
            + self.open.len() * 8
            + 4 * HEAP
    }

    /// Bytes it takes once laid out (the map's share not counted).
    fn laid_out_bytes(&self) -> usize {
        RECORD_BYTES
            + self.fields.len() * std::mem::size_of::<Slot>()
            + self.ops.len()
            + self.blocks.len() * 4
            + self.open.len() * 8
    }
}

/// Why [`CellGrid::build_within`] refused a scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Refused {
    /// The build would hold this many bytes at its peak, more than it was given.
    Memory(u64),
    /// Field `field`'s samples in the stored cells (at least `samples`) pass what a slot's
    /// `u32` offset into its slab reaches.
    Slab { field: usize, samples: u64 },
}

impl CellGrid {
    /// The cells of `scene`, with no bound on memory.
    pub fn build(scene: &Scene) -> CellGrid {
        Self::build_within(scene, u64::MAX).expect("an unbounded build is never refused")
    }

    /// The cells of `scene`, built holding at most `max_bytes` at once: the cells found so far
    /// (each is held twice for a moment, as found and as laid out, so both count), the
    /// neighbour map and the interior bits. Where that would be passed, the build goes on
    /// counting what it finds without keeping it, and the error is the peak it would have
    /// needed. A field whose samples in the stored cells would pass what a slot's `u32`
    /// offset reaches is refused the same way, before its slab is laid out.
    pub fn build_within(scene: &Scene, max_bytes: u64) -> Result<CellGrid, Refused> {
        Self::build_bounded(scene, max_bytes, u32::MAX as u64)
    }

    /// [`build_within`](Self::build_within) with `max_slab` samples at most in a field's slab
    /// (`u32::MAX`; smaller in the tests, which cannot fill 16 GiB).
    fn build_bounded(scene: &Scene, max_bytes: u64, max_slab: u64) -> Result<CellGrid, Refused> {
        let grid = scene.grid.clone();
        let n = grid.cells_per_axis();
        let side = grid.cell as usize + 1;
        let block_len = side * side * side;
        let open_words = (grid.cell as usize).pow(3).div_ceil(64);
        let nf = scene.fields.len();

        let cells_total = n.x as usize * n.y as usize * n.z as usize;
        let fixed = cells_total.div_ceil(64) * 8;
        // Bytes reserved by the cells found so far; once past the budget, cells are counted
        // and dropped.
        let held = AtomicU64::new(fixed as u64);
        let found = AtomicU64::new(0);
        let dropped = AtomicBool::new(false);
        // Samples per field of the cells found; a cell that would take a field past
        // `max_slab` is not kept.
        let slab_samples: Vec<AtomicU64> = (0..nf).map(|_| AtomicU64::new(0)).collect();
        let keep = |b: &Built| {
            let cost = (b.bytes() + b.laid_out_bytes()) as u64;
            found.fetch_add(1, Ordering::Relaxed);
            let before = held.fetch_add(cost, Ordering::Relaxed);
            let mut kept = before.saturating_add(cost) <= max_bytes;
            if !kept {
                dropped.store(true, Ordering::Relaxed);
            }
            for &f in &b.fields {
                let n = block_len as u64;
                if slab_samples[f].fetch_add(n, Ordering::Relaxed) + n > max_slab {
                    kept = false;
                }
            }
            kept
        };

        // Each z-layer of cells is independent; layers are concatenated in order, so the cell
        // order (z, then y, then x) does not depend on the thread count.
        let layers: Vec<Layer> = (0..n.z)
            .into_par_iter()
            .map(|cz| {
                let mut out = vec![];
                let mut interior = vec![];
                let mut blocks = vec![0.0f32; nf * block_len];
                let mut bounds = vec![(0.0f32, 0.0f32); nf];
                let mut sampled = vec![false; nf];
                let mut class = vec![Class::Mixed; nf];
                for cy in 0..n.y {
                    for x0 in (0..n.x).step_by(RUN as usize) {
                        let x1 = (x0 + RUN).min(n.x);
                        let lo = UVec3::new(x0, cy, cz) * grid.cell;
                        let hi = (UVec3::new(x1, cy + 1, cz + 1) * grid.cell)
                            .min(grid.dims - UVec3::ONE);
                        if run_outside(scene, &grid, lo, hi, &mut class) {
                            continue;
                        }
                        for cx in x0..x1 {
                            let coord = UVec3::new(cx, cy, cz);
                            let lo = coord * grid.cell;
                            let hi = (lo + UVec3::splat(grid.cell)).min(grid.dims - UVec3::ONE);
                            for (f, field) in scene.fields.iter().enumerate() {
                                sampled[f] = false;
                                let cheap = field.bound(&grid, lo, hi);
                                bounds[f] = match cheap {
                                    Some(b) if Class::of(b.0, b.1) != Class::Mixed => b,
                                    _ => {
                                        sampled[f] = true;
                                        let blk = &mut blocks[f * block_len..(f + 1) * block_len];
                                        sample_block(field, &grid, lo, hi, side, blk)
                                    }
                                };
                                class[f] = Class::of(bounds[f].0, bounds[f].1);
                            }
                            let on_boundary = lo.cmpeq(UVec3::ZERO).any()
                                || hi.cmpeq(grid.dims - UVec3::ONE).any();
                            match scene.csg.simplify(&class) {
                                Simplified::Outside => {}
                                Simplified::Inside => {
                                    if on_boundary {
                                        let b = Built {
                                            coord,
                                            fields: vec![],
                                            ops: vec![],
                                            blocks: vec![],
                                            open: vec![0; open_words],
                                        };
                                        if keep(&b) {
                                            out.push(b);
                                        }
                                    } else {
                                        // Its coordinate, in a list that may double.
                                        held.fetch_add(2 * 12, Ordering::Relaxed);
                                        interior.push(coord);
                                    }
                                }
                                Simplified::Expr(e) => {
                                    let mut used = vec![];
                                    e.fields(&mut used);
                                    let mut ops = vec![];
                                    e.compile(&used, &mut ops);
                                    let mut cell_blocks =
                                        Vec::with_capacity(used.len() * block_len);
                                    for &f in &used {
                                        debug_assert!(sampled[f], "a mixed field was sampled");
                                        cell_blocks.extend_from_slice(
                                            &blocks[f * block_len..(f + 1) * block_len],
                                        );
                                    }
                                    let open = open_voxels(&ops, &cell_blocks, hi - lo, &grid);
                                    let b = Built {
                                        coord,
                                        fields: used,
                                        ops,
                                        blocks: cell_blocks,
                                        open,
                                    };
                                    if keep(&b) {
                                        out.push(b);
                                    }
                                }
                            }
                        }
                    }
                }
                Layer::lay_out(out, interior, nf, side)
            })
            .collect();

        // The map, sized by the cells found, comes on top of them.
        let found = found.into_inner() as usize;
        let need = held.into_inner() + map_bytes(found) as u64;
        let samples: Vec<u64> = slab_samples.into_iter().map(|a| a.into_inner()).collect();
        if let Some(field) = samples.iter().position(|&k| k > max_slab) {
            return Err(Refused::Slab {
                field,
                samples: samples[field],
            });
        }
        if dropped.into_inner() || need > max_bytes {
            return Err(Refused::Memory(need));
        }
        let count = found;
        let total = |len: fn(&Layer) -> usize| layers.iter().map(len).sum::<usize>();
        let slab_len: Vec<usize> = (0..nf)
            .map(|f| layers.iter().map(|l| l.slabs[f].len()).sum())
            .collect();
        // Laid out at their final sizes, so that no array doubles on the way (a doubling
        // slab held half again its size at the peak).
        let mut cg = CellGrid {
            cells_per_axis: n,
            side,
            block_len,
            coord: Vec::with_capacity(count),
            lo: Vec::with_capacity(count),
            hi: Vec::with_capacity(count),
            slot_start: Vec::with_capacity(count + 1),
            slots: Vec::with_capacity(total(|l| l.slots.len())),
            prog_start: Vec::with_capacity(count + 1),
            ops: Vec::with_capacity(total(|l| l.ops.len())),
            slabs: vec![],
            gradient_bound: Vec::with_capacity(count),
            open_words,
            open: Vec::with_capacity(count * open_words),
            interior: vec![0; (n.x as usize * n.y as usize * n.z as usize).div_ceil(64)],
            map: FxHashMap::with_capacity_and_hasher(count, Default::default()),
            fetch_ahead: false,
            grid,
        };
        // The samples, nearly all the bytes, are copied on all cores, each layer's part of a
        // slab into its place.
        cg.slabs = slab_len
            .iter()
            .enumerate()
            .map(|(f, &len)| {
                let mut slab = vec![0.0f32; len];
                let parts = split_by(&mut slab, layers.iter().map(|l| l.slabs[f].len()));
                parts
                    .into_par_iter()
                    .zip(&layers)
                    .for_each(|(part, l)| part.copy_from_slice(&l.slabs[f]));
                slab
            })
            .collect();
        let mut slab_at = vec![0u32; nf];
        cg.slot_start.push(0);
        cg.prog_start.push(0);
        for l in layers {
            for &c in &l.interior {
                let k = cg.key(c) as usize;
                cg.interior[k / 64] |= 1 << (k % 64);
            }
            let first = cg.coord.len() as u32;
            for (i, &c) in l.coord.iter().enumerate() {
                let lo = c * cg.grid.cell;
                let hi = (lo + UVec3::splat(cg.grid.cell)).min(cg.grid.dims - UVec3::ONE);
                cg.map.insert(cg.key(c), first + i as u32);
                cg.lo.push(lo.as_vec3());
                cg.hi.push(hi.as_vec3());
            }
            let (slot_at, op_at) = (cg.slots.len() as u32, cg.ops.len() as u32);
            cg.coord.extend_from_slice(&l.coord);
            cg.slots.extend(l.slots.iter().map(|s| {
                Slot {
                    field: s.field,
                    offset: slab_at[s.field as usize]
                        .checked_add(s.offset)
                        .expect("slab offsets fit in u32"),
                }
            }));
            cg.slot_start
                .extend(l.slot_end.iter().map(|&e| slot_at + e));
            cg.prog_start.extend(l.prog_end.iter().map(|&e| op_at + e));
            cg.ops.extend_from_slice(&l.ops);
            for (at, part) in slab_at.iter_mut().zip(&l.slabs) {
                *at = u32::try_from(*at as usize + part.len()).expect("slab offsets fit in u32");
            }
            cg.gradient_bound.extend_from_slice(&l.gradient_bound);
            cg.open.extend_from_slice(&l.open);
        }
        cg.fetch_ahead = cg.memory_bytes() > PREFETCH_BYTES;
        Ok(cg)
    }

    pub fn len(&self) -> usize {
        self.coord.len()
    }

    pub fn is_empty(&self) -> bool {
        self.coord.is_empty()
    }

    /// The map key of a cell coordinate.
    #[inline]
    pub fn key(&self, c: UVec3) -> u64 {
        let n = self.cells_per_axis;
        c.x as u64 + n.x as u64 * (c.y as u64 + n.y as u64 * c.z as u64)
    }

    /// The stored cell containing grid point `p`, if any (points on a shared face go to the
    /// cell above it, the grid's last face to the last cell).
    pub fn cell_at(&self, p: Vec3) -> Option<u32> {
        self.map.get(&self.key(self.coord_of(p)?)).copied()
    }

    /// The cell coordinate of grid point `p` in the grid box (the rule of `cell_at`).
    fn coord_of(&self, p: Vec3) -> Option<UVec3> {
        let max = self.grid.grid_max().as_vec3();
        if !(p.cmpge(Vec3::ZERO).all() && p.cmple(max).all()) {
            return None;
        }
        Some(
            (p / self.grid.cell as f32)
                .floor()
                .as_uvec3()
                .min(self.cells_per_axis - UVec3::ONE),
        )
    }

    /// The stored cell at cell coordinate `c`, if `c` is in the grid and that cell is stored.
    pub fn stored(&self, c: IVec3) -> Option<u32> {
        let inside = c.cmpge(IVec3::ZERO).all() && c.cmplt(self.cells_per_axis.as_ivec3()).all();
        inside
            .then(|| self.map.get(&self.key(c.as_uvec3())).copied())
            .flatten()
    }

    /// Whether grid point `p` lies in an unstored cell that is wholly inside the solid.
    pub fn in_interior(&self, p: Vec3) -> bool {
        self.coord_of(p).is_some_and(|c| {
            let k = self.key(c) as usize;
            self.interior[k / 64] & (1 << (k % 64)) != 0
        })
    }

    /// The open-voxel bits of a cell (see the module).
    #[inline]
    pub fn open_bits(&self, cell: u32) -> &[u64] {
        let o = cell as usize * self.open_words;
        &self.open[o..o + self.open_words]
    }

    #[inline]
    pub fn program(&self, cell: u32) -> &[Op] {
        let c = cell as usize;
        &self.ops[self.prog_start[c] as usize..self.prog_start[c + 1] as usize]
    }

    #[inline]
    pub fn cell_slots(&self, cell: u32) -> &[Slot] {
        let c = cell as usize;
        &self.slots[self.slot_start[c] as usize..self.slot_start[c + 1] as usize]
    }

    /// Asks the cache for what sampling `cell` reads first (its gradient bound, open-voxel
    /// bits and sample blocks), so that the loads of the cells of a leaf overlap rather than
    /// each cell's waiting in turn when it is sampled.
    #[inline]
    pub fn prefetch(&self, cell: u32) {
        let c = cell as usize;
        crate::simd::prefetch(&self.gradient_bound[c..c + 1]);
        crate::simd::prefetch(self.open_bits(cell));
        for &slot in self.cell_slots(cell) {
            crate::simd::prefetch(self.block(slot));
        }
    }

    /// The block of node samples of one slot.
    #[inline]
    pub fn block(&self, slot: Slot) -> &[f32] {
        let o = slot.offset as usize;
        &self.slabs[slot.field as usize][o..o + self.block_len]
    }

    /// Bytes of cell samples, cell records (open-voxel bits included) and the neighbour map.
    pub fn memory_bytes(&self) -> usize {
        let n = self.len();
        let samples: usize = self.slabs.iter().map(|s| s.len() * 4).sum();
        let records =
            n * RECORD_BYTES + self.slots.len() * std::mem::size_of::<Slot>() + self.ops.len();
        let map = self.map.capacity() * (8 + 4 + 1);
        samples + records + map + (self.interior.len() + self.open.len()) * 8
    }

    /// The sample of field `field` at grid node `node`, from a stored cell whose block holds
    /// that node and keeps that field, or `None` where no stored cell does (outside the grid,
    /// in unstored cells, or where every cell around the node simplified the field away). A
    /// node on a face, edge or corner between cells is in the blocks of each of them, all
    /// sampled from the same node, so the answer depends on the node and field alone.
    pub fn node_value(&self, field: u32, node: IVec3) -> Option<f32> {
        if node.cmplt(IVec3::ZERO).any() || node.cmpge(self.grid.dims.as_ivec3()).any() {
            return None;
        }
        let node = node.as_uvec3();
        let size = self.grid.cell;
        let home = (node / size).min(self.cells_per_axis - UVec3::ONE);
        // The cell whose low corner is at or below the node, then those below it along each
        // axis where the node lies on their shared face.
        for below in 0..8u32 {
            let mut c = home.as_ivec3();
            let mut holds = true;
            for a in 0..3 {
                if below >> a & 1 == 1 {
                    holds &= node[a] == home[a] * size;
                    c[a] -= 1;
                }
            }
            let Some(cell) = holds.then(|| self.stored(c)).flatten() else {
                continue;
            };
            let Some(&slot) = self.cell_slots(cell).iter().find(|s| s.field == field) else {
                continue;
            };
            let l = node - c.as_uvec3() * size;
            let i = l.x as usize + self.side * (l.y as usize + self.side * l.z as usize);
            return Some(self.block(slot)[i]);
        }
        None
    }

    /// The CSG value at grid point `p` in cell `cell` (clamped into the cell), with the
    /// deciding slot and its sign. Solid cells have no program and report −1.
    pub fn eval(&self, cell: u32, p: Vec3) -> (f32, Option<(u8, bool)>) {
        let prog = self.program(cell);
        if prog.is_empty() {
            return (-1.0, None);
        }
        let c = cell as usize;
        let local = (p - self.lo[c]).clamp(Vec3::ZERO, self.hi[c] - self.lo[c]);
        let ext = (self.hi[c] - self.lo[c]).as_uvec3();
        let (base, f) = trilinear::locate(local, ext, self.side);
        let mut vals = [0.0f32; Op::MAX_SLOTS];
        for (s, &slot) in self.cell_slots(cell).iter().enumerate() {
            vals[s] =
                trilinear::interpolate(&trilinear::corners(self.block(slot), base, self.side), f);
        }
        let (v, slot, neg) = crate::csg::run(prog, &vals[..self.cell_slots(cell).len()]);
        (v, Some((slot, neg)))
    }
}

/// A cell's open-voxel bits (see the module) from its program and its slots' blocks (each
/// `side³`, in slot order), for the `ext` voxels it has along each axis: the decision the exact
/// search would make from the voxel's corners, `corner_range` and `run_lower`, made once.
fn open_voxels(ops: &[Op], blocks: &[f32], ext: UVec3, grid: &Grid) -> Vec<u64> {
    let cell = grid.cell as usize;
    let side = cell + 1;
    let block_len = side * side * side;
    let n = blocks.len() / block_len;
    let mut bits = vec![0u64; (cell * cell * cell).div_ceil(64)];
    let (mut lo, mut hi) = (vec![0.0f32; n], vec![0.0f32; n]);
    for z in 0..ext.z as usize {
        for y in 0..ext.y as usize {
            for x in 0..ext.x as usize {
                let base = x + side * (y + side * z);
                for (k, blk) in blocks.chunks_exact(block_len).enumerate() {
                    let c = trilinear::corners(blk, base, side);
                    (lo[k], hi[k]) = crate::sample::exact::corner_range(&c);
                }
                if crate::csg::run_lower(ops, &lo, &hi) <= 0.0 {
                    let v = x + cell * (y + cell * z);
                    bits[v / 64] |= 1 << (v % 64);
                }
            }
        }
    }
    bits
}

/// The largest absolute difference between neighbouring nodes of a block along each axis: the
/// trilinear gradient along an axis interpolates those differences, so it never exceeds them.
fn edge_bound(block: &[f32], side: usize) -> Vec3 {
    // Each axis's neighbours as pairs of equal slices offset by the axis's stride, so the
    // loops run without a branch a node. `f32::max` skips NaN, as a lone comparison would.
    let largest =
        |a: &[f32], b: &[f32], m: f32| a.iter().zip(b).fold(m, |m, (&u, &v)| m.max((v - u).abs()));
    let (row, slab) = (side, side * side);
    let mut m = Vec3::ZERO;
    for r in block.chunks_exact(row) {
        m.x = largest(&r[..row - 1], &r[1..], m.x);
    }
    for s in block.chunks_exact(slab) {
        m.y = largest(&s[..slab - row], &s[row..], m.y);
    }
    m.z = largest(&block[..block.len() - slab], &block[slab..], m.z);
    m
}

/// Samples a field's nodes `lo..=hi` into a `side³` block, repeating the last node past a thin
/// cell's end, and returns the minimum and maximum of the real nodes.
fn sample_block(
    field: &crate::field::Field,
    grid: &Grid,
    lo: UVec3,
    hi: UVec3,
    side: usize,
    blk: &mut [f32],
) -> (f32, f32) {
    let mut min = f32::INFINITY;
    let mut max = f32::NEG_INFINITY;
    field.block_values(grid, lo, hi, side, blk);
    for &v in blk.iter() {
        min = min.min(v);
        max = max.max(v);
    }
    (min, max)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The edge bound is the largest difference of neighbours taken node by node, NaN skipped.
    #[test]
    fn edge_bound_is_the_largest_neighbour_difference() {
        let mut rng = crate::test_rng::Rng::new(0x5eed);
        for side in 2..=9 {
            for k in 0..20 {
                let block: Vec<f32> = (0..side * side * side)
                    .map(|_| match rng.f32() {
                        u if k % 4 == 3 && u < 0.05 => f32::NAN,
                        u => (u - 0.5) * 8.0,
                    })
                    .collect();
                let at = |x: usize, y: usize, z: usize| block[x + side * (y + side * z)];
                let mut want = Vec3::ZERO;
                for z in 0..side {
                    for y in 0..side {
                        for x in 0..side {
                            let v = at(x, y, z);
                            if x + 1 < side {
                                want.x = want.x.max((at(x + 1, y, z) - v).abs());
                            }
                            if y + 1 < side {
                                want.y = want.y.max((at(x, y + 1, z) - v).abs());
                            }
                            if z + 1 < side {
                                want.z = want.z.max((at(x, y, z + 1) - v).abs());
                            }
                        }
                    }
                }
                let got = edge_bound(&block, side);
                assert_eq!(
                    got.to_array().map(f32::to_bits),
                    want.to_array().map(f32::to_bits)
                );
            }
        }
    }

    /// A field's slab is refused once its samples pass the bound a slot's offset reaches, and
    /// a bound it stays within changes nothing.
    #[test]
    fn a_slab_past_its_offsets_reach_is_refused() {
        let limits = crate::scene::LoadLimits::default();
        // Three fields, each in its own cells' slab.
        let scene = crate::scene::Scene::load("sphere-minus-cylinders", &limits).unwrap();
        let free = CellGrid::build(&scene);
        let len = |f: usize| free.slabs[f].len() as u64;
        assert!((0..scene.fields.len()).all(|f| len(f) > 0));
        for f in 0..scene.fields.len() {
            let fit = CellGrid::build_bounded(&scene, u64::MAX, len(f) - 1);
            let Err(Refused::Slab { field, samples }) = fit else {
                panic!("field {f}'s slab one sample short is not refused");
            };
            // The lowest field of those past the bound is named, with all its samples.
            assert!(
                field <= f && len(field) >= len(f),
                "field {field} named for {f}"
            );
            assert_eq!(samples, len(field), "samples named for field {field}");
        }
        let most = (0..scene.fields.len()).map(len).max().unwrap();
        let bounded = CellGrid::build_bounded(&scene, u64::MAX, most).unwrap();
        assert_eq!((bounded.slabs, bounded.slots), (free.slabs, free.slots));
    }
}

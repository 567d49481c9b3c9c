//! Acceleration structures: what is built over the stored cells so that a ray, or a packet of
//! eight, finds the cells it meets in order, and the registry of them that the command line,
//! the tests and the benchmarks all read.
//!
//! A structure is built from the [`CellGrid`] and [`AccelOptions`] and answers, through
//! [`Accel`], everything the rest of the renderer asks of it: the first hit of a single ray or
//! of a packet's lanes (cells are sampled by the shared code of [`leaf`], so structures differ
//! only in which cells they hand it in what order), where a tile's packets may start (an
//! entry node for the tile's frustum), the box of all cells for culling, its
//! memory and shape for `info` and `--stats`, and a check of its invariants for the tests. Each
//! structure may keep per-thread memory in the shared [`Scratch`]. Every structure agrees hit
//! for hit with [`linear`], the brute-force list, by the tie rule of [`leaf`].
//!
//! Adding a structure is a folder (or file) here and one line in [`ACCELS`]; the traversal
//! modes (`traverse`) then run over it. Calls go through `dyn Accel` once per ray or packet,
//! never in a structure's inner loops.

pub mod bvh;
pub mod grid;
pub mod kd;
pub mod kdsah;
pub mod leaf;
pub mod linear;

use glam::Vec3;

use crate::cells::CellGrid;
use crate::error::Result;
use crate::ray::{Frustum, GridRay, Hit, PacketHits, RayPacket};
use crate::sample::SampleSettings;
use crate::sample::corners::Corners8;
use crate::simd::{F8, LANES};
use crate::stats::Counters;

/// What rays are cast against: the stored cells and the structure over them.
pub struct Isosurface {
    pub cells: CellGrid,
    pub accel: Box<dyn Accel>,
}

/// What every walk reads besides its rays: the cells and how to sample them. Two pointers,
/// passed by value.
#[derive(Clone, Copy)]
pub struct Query<'a> {
    pub cells: &'a CellGrid,
    pub settings: &'a SampleSettings,
}

impl Isosurface {
    /// The query of these cells under `settings`.
    pub fn query<'a>(&'a self, settings: &'a SampleSettings) -> Query<'a> {
        Query {
            cells: &self.cells,
            settings,
        }
    }
}

/// Options a structure is built with.
#[derive(Clone, Copy, Debug)]
pub struct AccelOptions {
    /// The most cells per leaf, for structures with leaves.
    pub leaf_cells: u32,
}

/// Default maximum cells per leaf.
pub const DEFAULT_LEAF_CELLS: u32 = 4;

impl Default for AccelOptions {
    fn default() -> Self {
        AccelOptions {
            leaf_cells: DEFAULT_LEAF_CELLS,
        }
    }
}

/// The box of no cells, a point at infinity: clipping any ray to it leaves nothing (both slab
/// distances are the same infinity, and a zero direction component is outside the slab).
pub const EMPTY_BOX: [Vec3; 2] = [Vec3::INFINITY, Vec3::INFINITY];

/// A structure's size, for `info`, `--stats` and the benchmarks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shape {
    /// Nodes a walk can reach (inner nodes and leaves); 0 for no structure.
    pub nodes: u64,
    /// The deepest of them (the root is depth 0).
    pub depth: u32,
    /// The most cells per leaf; 0 where the structure has no leaves.
    pub leaf_cells: u32,
}

/// An acceleration structure over the stored cells. Rays come in grid space, clipped to the
/// grid box (`[t0, t1]` per ray or lane); the answer is the nearest hit by the tie rule of
/// [`leaf`].
pub trait Accel: Send + Sync {
    /// Its registry entry.
    fn info(&self) -> &'static AccelInfo;

    /// The box of all stored cells in grid coordinates ([`EMPTY_BOX`] without cells): every
    /// hit lies in it, so rays that miss it need no walk.
    fn bounds(&self) -> [Vec3; 2];

    /// Bytes the structure holds (the cells not counted).
    fn memory_bytes(&self) -> usize;

    fn shape(&self) -> Shape;

    /// One line for `info`.
    fn describe(&self) -> String;

    /// Checks the structure's invariants against `cells`; says which one fails.
    fn validate(&self, cells: &CellGrid) -> std::result::Result<(), String>;

    /// The first hit on `[t0, t1]` of a single ray.
    fn trace(&self, q: Query, ray: &GridRay, t0: f32, t1: f32, s: &mut Scratch) -> Option<Hit>;

    /// A node where the packet walk of any packet of rays in `frustum` may start instead of
    /// the root, with the same hits (`RayPacket::entry`): the subtrees it leaves out hold no
    /// box those rays can meet. 0, the root, for a structure without entry points.
    fn entry(&self, frustum: &Frustum) -> u32 {
        let _ = frustum;
        0
    }

    /// The first hits of a packet's valid lanes, walked together. Lanes still looking once no
    /// more than `single_at` remain may be finished as single rays, and a cell that no more
    /// than `single_at` lanes pass sampled lane by lane (0: never). The default traces the
    /// lanes one by one, for a structure without a packet walk.
    fn trace_packet(&self, q: Query, p: &RayPacket, single_at: u32, s: &mut Scratch) -> PacketHits {
        let _ = single_at;
        trace_lanes(self, q, p, s)
    }
}

/// The packet's valid lanes one by one through `accel`'s single-ray walk.
pub fn trace_lanes<A: Accel + ?Sized>(
    accel: &A,
    q: Query,
    p: &RayPacket,
    s: &mut Scratch,
) -> PacketHits {
    let mut out = PacketHits::none();
    for l in 0..LANES {
        if p.valid & (1 << l) != 0 {
            let hit = accel.trace(q, &p.lane(l), p.t0[l], p.t1[l], s);
            out.set(l, hit);
        }
    }
    out
}

/// Reusable per-thread memory, so that no walk allocates per ray.
#[derive(Default)]
pub struct Scratch {
    /// Cells a single ray passes in a leaf: entry, exit, cell.
    pub candidates: Vec<(f32, f32, u32)>,
    /// Cells of a leaf for a packet: nearest lane entry, cell, and where in `packet_segs`
    /// its per-lane segment is (sorting moves only the small entries).
    pub packet_cells: Vec<(f32, u32, u32)>,
    pub packet_segs: Vec<(F8, F8)>,
    /// A hierarchy's packet walk: its stack of far children, node and per-lane `t` range (kept
    /// here so that no packet pays for setting up a stack of its own).
    pub packet_stack: Vec<(u32, F8, F8)>,
    /// Cells gathered from several places for one packet step (the macrocell grid's slice).
    pub cell_run: Vec<u32>,
    /// The packet sampler's corner values.
    pub corners: Corners8,
    pub counters: Counters,
}

/// A structure in the registry.
pub struct AccelInfo {
    pub name: &'static str,
    pub about: &'static str,
    /// Whether `--leaf-cells` means anything to it.
    pub leaves: bool,
    pub build: fn(&CellGrid, &AccelOptions) -> Result<Box<dyn Accel>>,
    /// The most bytes `build` holds at once (what it keeps and what it lets go), found before
    /// it allocates: `--max-memory` weighs this.
    pub peak_bytes: fn(&CellGrid, &AccelOptions) -> u64,
}

pub static ACCELS: &[AccelInfo] = &[kd::INFO, kdsah::INFO, bvh::INFO, grid::INFO, linear::INFO];

/// The structure used when none is named: the kd-tree in its fastest form on the data scenes,
/// SAH planes in the compact layout (as fast as the thesis's `kd` or faster on every scene
/// measured, 8–10% on the OpenVDB dragon at 1024², and a twentieth of its memory there;
/// docs/PERFORMANCE.md). Every structure gives the same hits, so the default changes no image.
pub const DEFAULT_ACCEL: &str = "kd-sah";

pub fn find(name: &str) -> Option<&'static AccelInfo> {
    ACCELS.iter().find(|a| a.name == name)
}

/// Checks leaf `leaf`'s run for a structure's `validate`: every cell it names exists, is in no
/// leaf seen before (`seen` marks them), and lies in `region` where the structure has regions.
pub fn check_leaf_run(
    cells: &CellGrid,
    leaf: usize,
    run: &[u32],
    seen: &mut [bool],
    region: Option<[Vec3; 2]>,
) -> std::result::Result<(), String> {
    for &c in run {
        let c = c as usize;
        if c >= cells.len() {
            return Err(format!("leaf {leaf} names cell {c}, past the last"));
        }
        if std::mem::replace(&mut seen[c], true) {
            return Err(format!("cell {c} is in two leaves"));
        }
        if let Some([lo, hi]) = region
            && (cells.lo[c].cmplt(lo).any() || cells.hi[c].cmpgt(hi).any())
        {
            return Err(format!("cell {c} lies outside leaf {leaf}'s region"));
        }
    }
    Ok(())
}

/// The box of `cells`' boxes ([`EMPTY_BOX`] for none).
pub fn cells_box(cells: &CellGrid, of: impl IntoIterator<Item = u32>) -> [Vec3; 2] {
    let mut b = [Vec3::INFINITY, Vec3::NEG_INFINITY];
    for c in of {
        b = [
            b[0].min(cells.lo[c as usize]),
            b[1].max(cells.hi[c as usize]),
        ];
    }
    if b[0].x > b[1].x { EMPTY_BOX } else { b }
}

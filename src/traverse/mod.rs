//! Finding the first surface point along a ray: the traversal variants behind one interface,
//! and the registry that the command line, the tests and the benchmarks all read.
//!
//! Every variant sees the same input: a grid-space ray already clipped to the grid box
//! (`[t0, t1]`), and the same [`SampleSettings`]; it returns the first [`CellHit`] (for a
//! packet, [`PacketHits`], which may carry the gradient at each hit as well). Cell sampling is
//! shared (`sample`), so variants differ only in which cells they visit in what order, and
//! must agree hit for hit with the brute-force `linear` list.
//! Adding a variant is one file here and one line in [`VARIANTS`].

mod kd;
mod kd_hybrid;
mod kd_packet;
mod linear;

use crate::cells::CellGrid;
use crate::kdtree::KdTree;
use crate::ray::clip_box;
use crate::sample::{CellHit, CellSampler, GridRay, SampleSettings};
use crate::simd::LANES;
use crate::stats::Counters;

/// What rays are cast against: the stored cells and the tree over them.
pub struct Isosurface {
    pub cells: CellGrid,
    pub tree: KdTree,
}

/// Reusable per-thread memory, so that no variant allocates per ray.
#[derive(Default)]
pub struct Scratch {
    /// Cells a ray passes in a leaf: entry, exit, cell.
    pub candidates: Vec<(f32, f32, u32)>,
    /// Cells of a leaf for a packet: nearest lane entry, cell, and where in `packet_segs`
    /// its per-lane segment is (sorting moves only the small entries).
    pub packet_cells: Vec<(f32, u32, u32)>,
    pub packet_segs: Vec<(crate::simd::F8, crate::simd::F8)>,
    /// The packet walk's stack of far children: node, per-lane `t` range (kept here so that
    /// no packet pays for setting up a stack of its own).
    pub packet_stack: Vec<(u32, crate::simd::F8, crate::simd::F8)>,
    /// The packet sampler's corner values.
    pub corners: crate::sample::packet::Corners8,
    pub counters: Counters,
}

/// Eight rays for a packet variant: grid-space rays (one by one and as lanes), their clipped
/// ranges, and which lanes hold a ray that meets the grid box at all.
pub struct RayPacket {
    pub rays: [GridRay; LANES],
    /// The same rays as lanes.
    pub soa: crate::ray::packet::Rays8,
    /// Their inverse directions (`simd::inverse`: zero components give a signed infinity).
    pub inv: [crate::simd::F8; 3],
    pub t0: [f32; LANES],
    pub t1: [f32; LANES],
    pub valid: u32,
}

impl RayPacket {
    /// A packet of single rays with their ranges.
    pub fn new(
        rays: [GridRay; LANES],
        t0: [f32; LANES],
        t1: [f32; LANES],
        valid: u32,
    ) -> RayPacket {
        let soa = crate::ray::packet::Rays8::new(&rays);
        RayPacket {
            inv: soa.dir.map(crate::simd::inverse),
            soa,
            rays,
            t0,
            t1,
            valid,
        }
    }
}

/// What a packet's rays found: each lane's hit and, for the lanes of `graded` (some of those
/// that hit), the field's gradient at the hit in grid units, where the sampler had it at
/// hand (`sample::packet::Hits8`). The renderer finds the other lanes' normals itself.
pub struct PacketHits {
    pub hits: [Option<CellHit>; LANES],
    pub graded: u32,
    pub grad: [crate::simd::F8; 3],
}

impl PacketHits {
    /// Hits without gradients.
    pub fn new(hits: [Option<CellHit>; LANES]) -> PacketHits {
        PacketHits {
            hits,
            graded: 0,
            grad: [crate::simd::splat(0.0); 3],
        }
    }
}

pub trait Traversal: Sync {
    /// The first hit on `[t0, t1]` of a ray clipped to the grid box.
    fn trace(
        &self,
        iso: &Isosurface,
        ray: &GridRay,
        t0: f32,
        t1: f32,
        settings: &SampleSettings,
        scratch: &mut Scratch,
    ) -> Option<CellHit>;

    /// Eight rays at once; the default traces them one by one.
    fn trace_packet(
        &self,
        iso: &Isosurface,
        p: &RayPacket,
        settings: &SampleSettings,
        scratch: &mut Scratch,
    ) -> PacketHits {
        PacketHits::new(std::array::from_fn(|l| {
            if p.valid & (1 << l) == 0 {
                return None;
            }
            self.trace(iso, &p.rays[l], p.t0[l], p.t1[l], settings, scratch)
        }))
    }
}

pub struct Variant {
    pub name: &'static str,
    pub about: &'static str,
    pub imp: &'static dyn Traversal,
}

pub static VARIANTS: &[Variant] = &[
    Variant {
        name: "kd-hybrid",
        about: "8-ray packets through the kd-tree, single rays once few lanes remain active",
        imp: &kd_hybrid::KdHybrid,
    },
    Variant {
        name: "kd-packet",
        about: "8-ray packets through the kd-tree with one shared stack, SIMD cell sampling",
        imp: &kd_packet::KdPacket,
    },
    Variant {
        name: "kd",
        about: "single rays through the kd-tree, front to back with a stack of far children",
        imp: &kd::Kd,
    },
    Variant {
        name: "linear",
        about: "single rays against every stored cell, no tree (the brute-force baseline)",
        imp: &linear::Linear,
    },
];

/// The variant used when none is named: the fastest by measurement.
pub const DEFAULT_TRAVERSAL: &str = "kd-packet";

pub fn find(name: &str) -> Option<&'static Variant> {
    VARIANTS.iter().find(|v| v.name == name)
}

/// Samples the candidate cells in `scratch.candidates` in order of entry distance and returns
/// the first hit. Cells are disjoint boxes, so their segments are ordered as their entries.
fn first_hit_in(
    cells: &CellGrid,
    ray: &GridRay,
    candidates: &mut [(f32, f32, u32)],
    settings: &SampleSettings,
    counters: &mut Counters,
) -> Option<CellHit> {
    candidates.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.2.cmp(&b.2)));
    let _ = &counters;
    for &(enter, exit, cell) in candidates.iter() {
        crate::count!(counters.cells += 1);
        if let Some(hit) = CellSampler::new(cells, cell).first_hit(ray, enter, exit, settings) {
            crate::count!(counters.samples += sample_count(hit.t, enter, exit, settings));
            return Some(hit);
        }
        crate::count!(counters.samples += settings.samples);
    }
    None
}

/// Samples the search took in a cell when it stopped at `t` (refinement not counted).
#[cfg(feature = "stats")]
fn sample_count(t: f32, enter: f32, exit: f32, s: &SampleSettings) -> u32 {
    let n = s.samples.max(2);
    if exit <= enter {
        return 1;
    }
    (((t - enter) / (exit - enter) * (n - 1) as f32).ceil() as u32 + 1).min(n)
}

/// Pushes `cell` onto the candidates if the ray's segment `[t0, t1]` passes through it.
#[inline]
fn consider(
    cells: &CellGrid,
    ray: &GridRay,
    cell: u32,
    t0: f32,
    t1: f32,
    out: &mut Vec<(f32, f32, u32)>,
) {
    let c = cell as usize;
    if let Some((enter, exit, _)) = clip_box(ray.origin, ray.dir, cells.lo[c], cells.hi[c]) {
        // `+ 0.0` makes a −0 entry +0, so that every variant reports the same bits.
        let (enter, exit) = (enter.max(t0) + 0.0, exit.min(t1));
        if enter <= exit {
            out.push((enter, exit, cell));
        }
    }
}

//! Finding the first surface point along a ray: the traversal variants behind one interface,
//! and the registry that the command line, the tests and the benchmarks all read.
//!
//! Every variant sees the same input: a grid-space ray already clipped to the grid box
//! (`[t0, t1]`), and the same [`SampleSettings`]; it returns the first [`CellHit`]. Cell
//! sampling is shared (`sample`), so variants differ only in which cells they visit in what
//! order, and must agree hit for hit with the brute-force `linear` list.
//! Adding a variant is one file here and one line in [`VARIANTS`].

mod kd;
mod linear;

use crate::cells::CellGrid;
use crate::kdtree::KdTree;
use crate::ray::clip_box;
use crate::sample::{CellHit, CellSampler, GridRay, SampleSettings};

/// What rays are cast against: the stored cells and the tree over them.
pub struct Isosurface {
    pub cells: CellGrid,
    pub tree: KdTree,
}

/// Reusable per-thread memory, so that no variant allocates per ray.
#[derive(Default)]
pub struct Scratch {
    pub candidates: Vec<(f32, u32)>,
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
}

pub struct Variant {
    pub name: &'static str,
    pub about: &'static str,
    pub imp: &'static dyn Traversal,
}

pub static VARIANTS: &[Variant] = &[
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
pub const DEFAULT_TRAVERSAL: &str = "kd";

pub fn find(name: &str) -> Option<&'static Variant> {
    VARIANTS.iter().find(|v| v.name == name)
}

/// Samples the candidate cells in `scratch.candidates` in order of entry distance and returns
/// the first hit. Cells are disjoint boxes, so their segments are ordered as their entries.
fn first_hit_in(
    cells: &CellGrid,
    ray: &GridRay,
    candidates: &mut [(f32, u32)],
    settings: &SampleSettings,
    t1: f32,
) -> Option<CellHit> {
    candidates.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    for &(enter, cell) in candidates.iter() {
        let c = cell as usize;
        let Some((_, exit, _)) = clip_box(ray.origin, ray.dir, cells.lo[c], cells.hi[c]) else {
            continue;
        };
        if let Some(hit) =
            CellSampler::new(cells, cell).first_hit(ray, enter, exit.min(t1), settings)
        {
            return Some(hit);
        }
    }
    None
}

/// Pushes `cell` onto the candidates if the ray's segment `[t0, t1]` passes through it.
#[inline]
fn consider(
    cells: &CellGrid,
    ray: &GridRay,
    cell: u32,
    t0: f32,
    t1: f32,
    out: &mut Vec<(f32, u32)>,
) {
    let c = cell as usize;
    if let Some((enter, exit, _)) = clip_box(ray.origin, ray.dir, cells.lo[c], cells.hi[c]) {
        let enter = enter.max(t0);
        if enter <= exit.min(t1) {
            out.push((enter, cell));
        }
    }
}

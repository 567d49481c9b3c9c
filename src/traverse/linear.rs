//! `linear`: every stored cell is tested, no tree at all (the thesis's baseline). Slow by
//! design; it is the brute-force answer the other variants are checked against.

use super::{Isosurface, Scratch, Traversal, consider, first_hit_in};
use crate::sample::{CellHit, GridRay, SampleSettings};

pub struct Linear;

impl Traversal for Linear {
    fn trace(
        &self,
        iso: &Isosurface,
        ray: &GridRay,
        t0: f32,
        t1: f32,
        settings: &SampleSettings,
        scratch: &mut Scratch,
    ) -> Option<CellHit> {
        crate::count!(scratch.counters.rays += 1);
        let cand = &mut scratch.candidates;
        cand.clear();
        for cell in 0..iso.cells.len() as u32 {
            consider(&iso.cells, ray, cell, t0, t1, cand);
        }
        first_hit_in(&iso.cells, ray, cand, settings, &mut scratch.counters)
    }
}

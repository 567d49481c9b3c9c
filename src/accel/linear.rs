//! `linear`: no structure; every stored cell is tested for every ray (the thesis's baseline).
//! Slow by design: it is the brute-force answer the other structures are checked against. Its
//! packet walk is one leaf of all cells, sampled by the shared packet code.

use glam::Vec3;

use super::leaf::{Nearest8, first_hit_in_run};
use super::{Accel, AccelInfo, Query, Scratch, Shape, cells_box};
use crate::cells::CellGrid;
use crate::ray::packet::finite_axes;
use crate::ray::{GridRay, Hit, PacketHits, RayPacket};

pub const INFO: AccelInfo = AccelInfo {
    name: "linear",
    about: "no structure: every ray tests every stored cell (the brute-force reference)",
    leaves: false,
    build: |cells, _| Ok(Box::new(Linear::new(cells))),
    peak_bytes: |cells, _| (cells.len() * 4 + std::mem::size_of::<Linear>()) as u64,
};

pub struct Linear {
    /// Every cell, in index order: the one run a walk hands to the samplers.
    all: Vec<u32>,
    bounds: [Vec3; 2],
}

impl Linear {
    pub fn new(cells: &CellGrid) -> Linear {
        let all: Vec<u32> = (0..cells.len() as u32).collect();
        Linear {
            bounds: cells_box(cells, all.iter().copied()),
            all,
        }
    }
}

impl Accel for Linear {
    fn info(&self) -> &'static AccelInfo {
        &INFO
    }

    fn bounds(&self) -> [Vec3; 2] {
        self.bounds
    }

    fn memory_bytes(&self) -> usize {
        self.all.len() * 4 + std::mem::size_of::<Linear>()
    }

    fn shape(&self) -> Shape {
        Shape {
            nodes: 0,
            depth: 0,
            leaf_cells: 0,
        }
    }

    fn describe(&self) -> String {
        format!(
            "no structure: every ray tests all {} cells (--leaf-cells means nothing here)",
            self.all.len()
        )
    }

    fn validate(&self, cells: &CellGrid) -> std::result::Result<(), String> {
        if self.all.len() != cells.len()
            || self.all.iter().enumerate().any(|(i, &c)| c as usize != i)
        {
            return Err("the list is not every cell once, in order".into());
        }
        if self.bounds != cells_box(cells, 0..cells.len() as u32) {
            return Err("the box is not the cells' box".into());
        }
        Ok(())
    }

    fn trace(&self, q: Query, ray: &GridRay, t0: f32, t1: f32, s: &mut Scratch) -> Option<Hit> {
        crate::count!(s.counters.rays += 1);
        first_hit_in_run(q, ray, &self.all, [t0, t1], None, s).map(|r| r.hit)
    }

    fn trace_packet(&self, q: Query, p: &RayPacket, single_at: u32, s: &mut Scratch) -> PacketHits {
        crate::count!(s.counters.rays += p.valid.count_ones() as u64);
        let mut best = Nearest8::new();
        best.sample_run(q, &self.all, p, finite_axes(p), p.valid, single_at, s);
        best.hits(p.valid)
    }
}

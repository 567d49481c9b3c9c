//! Sampling a run of cells, for a single ray or for a packet's lanes: the part of every walk
//! that does not depend on the structure. A structure hands over the cells of a leaf (or all
//! of them), and these functions clip the ray to each cell, sample the cells in order of entry
//! and keep the nearest hit.
//!
//! The rule, the same for every structure: of the cells whose box the ray's clipped range
//! meets, taken in order of the entry `t` of the ray's segment in them and then of cell index,
//! the first whose sampling finds a hit gives the answer. It is `linear`'s order, and it settles
//! ties between cells (a hit on a face two cells share) without regard to any structure. Cells
//! are disjoint boxes, so a ray's segments in them are ordered as their entries and that first
//! hit is also the nearest; the order differs from the nearest-`t` one only where a segment is
//! a single point on another cell's face.
//!
//! A walk may hand over a cell entered before the best one so far after that best one was
//! found (a hierarchy's far child that starts where the best cell is entered): each walk keeps
//! the best (entry, index) so far and goes on while a node could hold a cell before it.
//!
//! Two more pieces the trees' walks share live here: a leaf's run where runs are stored as a
//! count and its cells ([`counted_run`]), and a packet walk's step to the next stacked node
//! with a live lane ([`Nearest8::live_lanes`]).

use super::{Query, Scratch};
use crate::cells::CellGrid;
use crate::ray::{GridRay, Hit, PacketHits, RayPacket, clip_box};
use crate::sample::CellSampler;
use crate::sample::packet::{first_hit_x8, scalar_lanes};
use crate::simd::{F8, arr, bits, bits_above, eq, le, lt, mask, min_lane, select, splat};
use crate::stats::Counters;

/// A hit with the entry `t` of the ray's segment in the hit cell, which orders it by the rule.
#[derive(Clone, Copy, Debug)]
pub struct Ranked {
    pub hit: Hit,
    pub enter: f32,
}

impl Ranked {
    /// Whether a cell entered at `enter` comes before this hit's cell by the rule.
    #[inline]
    pub fn ranks_before(&self, enter: f32, cell: u32) -> bool {
        (enter, cell) < (self.enter, self.hit.cell)
    }
}

/// The first hit by the rule among the cells of `run` that the ray's segment `[t0, t1]`
/// passes, of those that come before `best` (all of them without one): a leaf's answer for a
/// single ray.
#[inline]
pub fn first_hit_in_run(
    q: Query,
    ray: &GridRay,
    run: &[u32],
    [t0, t1]: [f32; 2],
    best: Option<Ranked>,
    s: &mut Scratch,
) -> Option<Ranked> {
    let cand = &mut s.candidates;
    cand.clear();
    for &cell in run {
        consider(q.cells, ray, cell, t0, t1, cand);
    }
    if let Some(b) = best {
        cand.retain(|&(enter, _, cell)| b.ranks_before(enter, cell));
    }
    first_hit_in(q, ray, cand, &mut s.counters)
}

/// Samples the candidate cells in `candidates` in order of entry distance (then index) and
/// returns the first hit.
pub fn first_hit_in(
    q: Query,
    ray: &GridRay,
    candidates: &mut [(f32, f32, u32)],
    counters: &mut Counters,
) -> Option<Ranked> {
    let (cells, settings) = (q.cells, q.settings);
    candidates.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.2.cmp(&b.2)));
    let _ = &counters;
    for &(enter, exit, cell) in candidates.iter() {
        crate::count!(counters.cells += 1);
        if let Some(hit) = CellSampler::new(cells, cell).first_hit(ray, enter, exit, settings) {
            crate::count!(counters.samples += sample_count(hit.t, enter, exit, settings));
            return Some(Ranked { hit, enter });
        }
        crate::count!(counters.samples += settings.samples);
    }
    None
}

/// Samples the search took in a cell when it stopped at `t` (refinement not counted).
#[cfg(feature = "stats")]
fn sample_count(t: f32, enter: f32, exit: f32, s: &crate::sample::SampleSettings) -> u32 {
    let n = s.samples.max(2);
    if exit <= enter {
        return 1;
    }
    (((t - enter) / (exit - enter) * (n - 1) as f32).ceil() as u32 + 1).min(n)
}

/// Pushes `cell` onto the candidates if the ray's segment `[t0, t1]` passes through it.
#[inline]
pub fn consider(
    cells: &CellGrid,
    ray: &GridRay,
    cell: u32,
    t0: f32,
    t1: f32,
    out: &mut Vec<(f32, f32, u32)>,
) {
    let c = cell as usize;
    if let Some((enter, exit, _)) = clip_box(ray.origin, ray.dir, cells.lo[c], cells.hi[c]) {
        // `+ 0.0` makes a −0 entry +0, so that every structure reports the same bits.
        let (enter, exit) = (enter.max(t0) + 0.0, exit.min(t1));
        if enter <= exit {
            out.push((enter, exit, cell));
        }
    }
}

/// The run at `offset` of `leaves`, where runs are stored as a count, then that many cell
/// indices (as the kd-tree and the hierarchy store them).
#[inline(always)]
pub fn counted_run(leaves: &[u32], offset: usize) -> &[u32] {
    let n = leaves[offset] as usize;
    &leaves[offset + 1..offset + 1 + n]
}

/// The nearest hit of each lane of a packet so far, as a walk collects it over leaves.
pub struct Nearest8 {
    pub t: F8,
    /// The entry of the segment the hit is in.
    pub enter: F8,
    /// Cell indices, as float bits (a blend, not a branch a lane).
    pub cell: F8,
    pub grad: [F8; 3],
    pub graded: u32,
    pub entered: u32,
}

impl Nearest8 {
    pub fn new() -> Nearest8 {
        let inf = splat(f32::INFINITY);
        Nearest8 {
            t: inf,
            enter: inf,
            cell: splat(0.0),
            grad: [splat(0.0); 3],
            graded: 0,
            entered: 0,
        }
    }

    /// Lanes that have a hit.
    #[inline]
    pub fn found(&self) -> u32 {
        bits(lt(self.t, splat(f32::INFINITY)))
    }

    /// The hits of the lanes in `lanes` (those of them that have one).
    pub fn hits(&self, lanes: u32) -> PacketHits {
        let hit = self.found() & lanes;
        PacketHits {
            hit,
            t: arr(self.t),
            cell: arr(self.cell).map(f32::to_bits),
            entered: self.entered & hit,
            graded: self.graded & hit,
            grad: self.grad,
        }
    }

    /// The lanes of `lanes` live where a packet walk is, at node `index` with the lanes' ranges
    /// `[tmin, tmax]` there (a lane is live where its range is not empty). Where none is, the
    /// walk goes on at the next node on `stack` (its stacked nodes, each with its lanes' ranges)
    /// where a lane could find a cell before its hit so far (a lane without one: any cell),
    /// with each lane's range there ending at its hit cell's entry; 0 once no node is left.
    #[inline(always)]
    pub fn live_lanes(
        &self,
        stack: &mut Vec<(u32, F8, F8)>,
        lanes: u32,
        (index, tmin, tmax): (&mut usize, &mut F8, &mut F8),
    ) -> u32 {
        let live = bits(le(*tmin, *tmax)) & lanes;
        if live != 0 {
            return live;
        }
        while let Some((i, a, b)) = stack.pop() {
            let b = b.fast_min(self.enter);
            let live = bits(le(a, b)) & lanes;
            if live != 0 {
                (*index, *tmin, *tmax) = (i as usize, a, b);
                return live;
            }
        }
        0
    }

    /// Samples the cells of `run` for the lanes of `live` (each over its clipped range
    /// `[p.t0, p.t1]`), keeping each lane's first hit by the rule. Cells go in order of their nearest
    /// lane entry, so that a lane that hits early skips the cells behind its hit; a cell that
    /// no more than `single_at` lanes pass is sampled lane by lane.
    // Inlined into each walk, so that the nearest hits stay in registers over a leaf's cells.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub fn sample_run(
        &mut self,
        q: Query,
        run: &[u32],
        p: &RayPacket,
        finite: [bool; 3],
        live: u32,
        single_at: u32,
        scratch: &mut Scratch,
    ) {
        let (cells, settings) = (q.cells, q.settings);
        let (order, segs) = (&mut scratch.packet_cells, &mut scratch.packet_segs);
        order.clear();
        segs.clear();
        let (t0, t1) = (F8::from(p.t0), F8::from(p.t1));
        let inf = splat(f32::INFINITY);
        let lm = mask(live);
        for &cell in run {
            let c = cell as usize;
            let (enter, exit) =
                crate::ray::packet::clip_box8_with(p, finite, cells.lo[c], cells.hi[c]);
            let a = enter.max(t0) + splat(0.0);
            let b = exit.min(t1);
            let key = min_lane(select(lm & le(a, b), a, inf));
            if key < f32::INFINITY {
                if cells.fetch_ahead {
                    cells.prefetch(cell);
                }
                order.push((key, cell, segs.len() as u32));
                segs.push((a, b));
            }
        }
        sort_cells(order);
        for i in 0..scratch.packet_cells.len() {
            let (_, cell, k) = scratch.packet_cells[i];
            let (a, b) = scratch.packet_segs[k as usize];
            let want = live & bits(le(a, b)) & bits(le(a, self.enter));
            if want == 0 {
                continue;
            }
            crate::count!(scratch.counters.cells += want.count_ones());
            crate::count!(scratch.counters.samples += want.count_ones() * settings.samples);
            let h = if want.count_ones() <= single_at {
                scalar_lanes(cells, cell, p, a, b, want, settings)
            } else {
                first_hit_x8(cells, cell, p, a, b, want, settings, &mut scratch.corners)
            };
            if h.hit == 0 {
                continue;
            }
            let ta = F8::from(h.t);
            // The rule: the cell entered first, then the lower index.
            let better = lt(a, self.enter) | (eq(a, self.enter) & bits_above(self.cell, cell));
            let take = bits(better) & h.hit;
            if take == 0 {
                continue;
            }
            let m = mask(take);
            self.t = select(m, ta, self.t);
            self.enter = select(m, a, self.enter);
            self.cell = select(m, F8::from(f32::from_bits(cell)), self.cell);
            self.entered = (self.entered & !take) | (h.entered & take);
            self.graded = (self.graded & !take) | (h.graded & take);
            for (g, &hg) in self.grad.iter_mut().zip(&h.grad) {
                *g = select(m, hg, *g);
            }
        }
    }
}

impl Default for Nearest8 {
    fn default() -> Self {
        Nearest8::new()
    }
}

/// Orders a leaf's cells by their key, then index. Leaves hold a few cells, for which an
/// insertion sort is cheaper than the general sort's set-up.
fn sort_cells(order: &mut [(f32, u32, u32)]) {
    let before = |x: &(f32, u32, u32), y: &(f32, u32, u32)| (x.0, x.1) < (y.0, y.1);
    if order.len() > 8 {
        order.sort_unstable_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        return;
    }
    for i in 1..order.len() {
        let mut j = i;
        while j > 0 && before(&order[j], &order[j - 1]) {
            order.swap(j, j - 1);
            j -= 1;
        }
    }
}

//! What rays find: a [`Hit`] for one ray, [`PacketHits`] for the eight lanes of a packet (from
//! one cell's sampling or from a whole walk).

use crate::simd::{F8, LANES, splat};

/// A surface point: where along the ray, and in which stored cell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub cell: u32,
    /// The ray's segment in the cell started inside the solid (a hit at its entry point).
    pub entered_inside: bool,
}

/// What the lanes of a packet found. Lane `l` hit where bit `l` of `hit` is set; only those
/// lanes' `t` and `cell` mean anything. For the lanes of `graded` (some of those that hit), `grad`
/// is the field's gradient at the hit in grid units, where the sampler had it at hand, so that
/// the renderer need not find it again.
#[derive(Clone, Copy, Debug)]
pub struct PacketHits {
    pub hit: u32,
    pub t: [f32; LANES],
    pub cell: [u32; LANES],
    /// Lanes of `hit` whose hit is at the entry of a segment that started inside.
    pub entered: u32,
    pub graded: u32,
    pub grad: [F8; 3],
}

impl PacketHits {
    /// No lane hit.
    pub fn none() -> PacketHits {
        PacketHits {
            hit: 0,
            t: [f32::INFINITY; LANES],
            cell: [0; LANES],
            entered: 0,
            graded: 0,
            grad: [splat(0.0); 3],
        }
    }

    /// The hit of lane `l`.
    #[inline]
    pub fn lane(&self, l: usize) -> Option<Hit> {
        (self.hit & (1 << l) != 0).then(|| Hit {
            t: self.t[l],
            cell: self.cell[l],
            entered_inside: self.entered & (1 << l) != 0,
        })
    }

    /// Every lane's hit.
    pub fn hits(&self) -> [Option<Hit>; LANES] {
        std::array::from_fn(|l| self.lane(l))
    }

    /// Sets lane `l`'s hit (found without a gradient).
    #[inline]
    pub fn set(&mut self, l: usize, hit: Option<Hit>) {
        let bit = 1 << l;
        self.graded &= !bit;
        self.entered &= !bit;
        self.hit &= !bit;
        if let Some(h) = hit {
            self.hit |= bit;
            self.t[l] = h.t;
            self.cell[l] = h.cell;
            if h.entered_inside {
                self.entered |= bit;
            }
        }
    }
}

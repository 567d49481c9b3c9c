//! `kd-hybrid`: the `kd-packet` walk until no more than [`SINGLE_AT`] lanes are still looking
//! for a hit, then those lanes go on as single rays from where each got to (Embree's hybrid
//! traversal). Packets pay off while lanes are coherent; a nearly empty packet pays SIMD work
//! for one or two rays, which single rays do not.

use super::kd_packet::trace_packet;
use super::{Isosurface, PacketHits, RayPacket, Scratch, Traversal};
use crate::sample::{CellHit, GridRay, SampleSettings};

/// Lanes at or below which the packet splits into single rays (chosen by measurement; see
/// docs/PERFORMANCE.md).
pub const SINGLE_AT: u32 = 1;

pub struct KdHybrid;

impl Traversal for KdHybrid {
    fn trace(
        &self,
        iso: &Isosurface,
        ray: &GridRay,
        t0: f32,
        t1: f32,
        settings: &SampleSettings,
        scratch: &mut Scratch,
    ) -> Option<CellHit> {
        super::kd::Kd.trace(iso, ray, t0, t1, settings, scratch)
    }

    fn trace_packet(
        &self,
        iso: &Isosurface,
        p: &RayPacket,
        settings: &SampleSettings,
        scratch: &mut Scratch,
    ) -> PacketHits {
        trace_packet(iso, p, settings, scratch, SINGLE_AT)
    }
}

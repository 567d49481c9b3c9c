//! `packet`: the eight rays walk the structure together (for the kd-tree, with one shared
//! stack of far children), and each cell is sampled for all the lanes that pass it at once.

use super::{Traversal, TraversalInfo};
use crate::accel::{Isosurface, Scratch};
use crate::ray::{PacketHits, RayPacket};
use crate::sample::SampleSettings;

pub const INFO: TraversalInfo = TraversalInfo {
    name: "packet",
    about: "8-ray packets with one shared stack, SIMD cell sampling",
    imp: &Packet,
};

pub struct Packet;

impl Traversal for Packet {
    fn trace_packet(
        &self,
        iso: &Isosurface,
        p: &RayPacket,
        settings: &SampleSettings,
        scratch: &mut Scratch,
    ) -> PacketHits {
        iso.accel.trace_packet(&iso.cells, p, settings, scratch, 0)
    }
}

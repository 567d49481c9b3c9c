//! `packet`: the eight rays walk the structure together (for the kd-tree, with one shared
//! stack of far children), and each cell is sampled for all the lanes that pass it at once.

use super::{Traversal, TraversalInfo};
use crate::accel::{Accel, Query, Scratch};
use crate::ray::{PacketHits, RayPacket};

pub const INFO: TraversalInfo = TraversalInfo {
    name: "packet",
    about: "8-ray packets with one shared stack, SIMD cell sampling",
    imp: &Packet,
};

pub struct Packet;

impl Traversal for Packet {
    fn trace_packet(
        &self,
        accel: &dyn Accel,
        q: Query,
        p: &RayPacket,
        s: &mut Scratch,
    ) -> PacketHits {
        accel.trace_packet(q, p, 0, s)
    }
}

//! `single`: the packet's lanes one at a time, each through the structure's single-ray walk.

use super::{Traversal, TraversalInfo};
use crate::accel::{Accel, Query, Scratch, trace_lanes};
use crate::ray::{PacketHits, RayPacket};

pub const INFO: TraversalInfo = TraversalInfo {
    name: "single",
    about: "one ray at a time, front to back with a stack of far children",
    imp: &Single,
};

pub struct Single;

impl Traversal for Single {
    fn trace_packet(
        &self,
        accel: &dyn Accel,
        q: Query,
        p: &RayPacket,
        s: &mut Scratch,
    ) -> PacketHits {
        trace_lanes(accel, q, p, s)
    }
}

//! `single`: the packet's lanes one at a time, each through the structure's single-ray walk.

use super::{Traversal, TraversalInfo};
use crate::accel::{Isosurface, Scratch, trace_lanes};
use crate::ray::{PacketHits, RayPacket};
use crate::sample::SampleSettings;

pub const INFO: TraversalInfo = TraversalInfo {
    name: "single",
    about: "one ray at a time, front to back with a stack of far children",
    imp: &Single,
};

pub struct Single;

impl Traversal for Single {
    fn trace_packet(
        &self,
        iso: &Isosurface,
        p: &RayPacket,
        settings: &SampleSettings,
        scratch: &mut Scratch,
    ) -> PacketHits {
        trace_lanes(iso.accel.as_ref(), &iso.cells, p, settings, scratch)
    }
}

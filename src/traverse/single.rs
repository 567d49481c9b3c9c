//! `single`: the packet's lanes one at a time, each through the structure's single-ray walk.

use super::TraversalInfo;
use crate::accel::trace_lanes;

pub const INFO: TraversalInfo = TraversalInfo {
    name: "single",
    about: "one ray at a time, front to back with a stack of far children",
    trace: |accel, q, p, s| trace_lanes(accel, q, p, s),
};

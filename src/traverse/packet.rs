//! `packet`: the eight rays walk the structure together (for the kd-tree, with one shared
//! stack of far children), and each cell is sampled for all the lanes that pass it at once.

use super::TraversalInfo;

pub const INFO: TraversalInfo = TraversalInfo {
    name: "packet",
    about: "8-ray packets with one shared stack, SIMD cell sampling",
    trace: |accel, q, p, s| accel.trace_packet(q, p, 0, s),
};

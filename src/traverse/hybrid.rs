//! `hybrid`: the `packet` walk until no more than [`SINGLE_AT`] lanes are still looking for a
//! hit, then those lanes go on as single rays from where each got to (Embree's hybrid
//! traversal). Packets pay off while lanes are coherent; a nearly empty packet pays SIMD work
//! for one or two rays, which single rays do not.

use super::TraversalInfo;

/// Lanes at or below which the packet splits into single rays (chosen by measurement; see
/// docs/PERFORMANCE-LOG.md, "The hybrid's switch point").
pub const SINGLE_AT: u32 = 1;

pub const INFO: TraversalInfo = TraversalInfo {
    name: "hybrid",
    about: "8-ray packets that finish as single rays once few lanes remain active",
    trace: |accel, q, p, s| accel.trace_packet(q, p, SINGLE_AT, s),
};

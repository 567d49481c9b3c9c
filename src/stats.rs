//! Work counters: nodes visited, cells tested, samples taken, packet steps and their active
//! lanes. They exist only with the `stats` feature; without it [`count!`](crate::count!)
//! compiles to nothing, so the hot loops carry no counting cost.

/// Per-thread totals, summed over a frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Rays traced (primary and shadow).
    pub rays: u64,
    /// Tree nodes visited (inner and leaf).
    pub nodes: u64,
    /// Cells whose samples were evaluated.
    pub cells: u64,
    /// CSG samples evaluated (one per ray and point; a packet step counts its active lanes).
    pub samples: u64,
    /// Traversal steps taken by packets.
    pub packet_steps: u64,
    /// Active lanes summed over packet steps.
    pub active_lanes: u64,
}

impl Counters {
    pub fn add(&mut self, o: &Counters) {
        self.rays += o.rays;
        self.nodes += o.nodes;
        self.cells += o.cells;
        self.samples += o.samples;
        self.packet_steps += o.packet_steps;
        self.active_lanes += o.active_lanes;
    }

    /// Whether the counters were compiled in.
    pub const ENABLED: bool = cfg!(feature = "stats");
}

/// `count!(counters.field += n)`: adds only when the `stats` feature is on.
#[macro_export]
macro_rules! count {
    ($c:ident . $f:ident += $n:expr) => {
        #[cfg(feature = "stats")]
        {
            $c.$f += $n as u64;
        }
    };
    ($c:ident . $g:ident . $f:ident += $n:expr) => {
        #[cfg(feature = "stats")]
        {
            $c.$g.$f += $n as u64;
        }
    };
}

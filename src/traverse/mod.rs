//! Traversal modes: how rays walk whatever structure was built (`accel`), and the registry of
//! modes that the command line, the tests and the benchmarks all read.
//!
//! Every mode sees the same input: a packet of grid-space rays already clipped to the grid box
//! (`[t0, t1]` per lane) and the same [`SampleSettings`](crate::sample::SampleSettings); it returns the lanes' first hits
//! ([`PacketHits`], which may carry the gradient at each hit as well). Modes differ only in how
//! they ask the structure: one ray at a time, eight together, or eight that finish alone, and
//! every pair of structure and mode agrees hit for hit with `linear` and `single`. Shadow
//! rays go through the frame's mode too, a light's rays from a packet's hits as one packet.
//!
//! Adding a mode is one file here and one line in [`TRAVERSALS`]. The names of the first
//! version, which named a structure and a mode at once, stay accepted ([`ALIASES`]).

mod hybrid;
mod packet;
mod single;

use crate::accel::{self, Accel, AccelInfo, Query, Scratch};
use crate::error::{Error, Result, known};
use crate::ray::{PacketHits, RayPacket};

/// What a mode is: how it traces a packet through a structure, returning the first hits of the
/// packet's valid lanes.
pub type TraceFn = fn(&dyn Accel, Query, &RayPacket, &mut Scratch) -> PacketHits;

pub struct TraversalInfo {
    pub name: &'static str,
    pub about: &'static str,
    pub trace: TraceFn,
}

pub static TRAVERSALS: &[TraversalInfo] = &[single::INFO, packet::INFO, hybrid::INFO];

/// The mode used when none is named: the fastest by measurement.
pub const DEFAULT_TRAVERSAL: &str = "packet";

pub fn find(name: &str) -> Option<&'static TraversalInfo> {
    TRAVERSALS.iter().find(|t| t.name == name)
}

/// A name of the first version: a structure and a mode in one.
pub struct Alias {
    pub name: &'static str,
    pub accel: &'static str,
    pub traversal: &'static str,
}

pub static ALIASES: &[Alias] = &[
    Alias {
        name: "kd",
        accel: "kd",
        traversal: "single",
    },
    Alias {
        name: "kd-packet",
        accel: "kd",
        traversal: "packet",
    },
    Alias {
        name: "kd-hybrid",
        accel: "kd",
        traversal: "hybrid",
    },
    Alias {
        name: "linear",
        accel: "linear",
        traversal: "single",
    },
];

/// The structure and mode that `--accel` (if given) and `--traversal` name together. An alias
/// brings its structure; naming another one with `--accel` is an error.
pub fn resolve(
    accel: Option<&str>,
    traversal: &str,
) -> Result<(&'static AccelInfo, &'static TraversalInfo)> {
    let find_accel = |name: &str| {
        accel::find(name).ok_or_else(|| {
            Error::Usage(format!(
                "--accel: unknown '{name}' (known: {})",
                known(accel::ACCELS.iter().map(|a| a.name))
            ))
        })
    };
    if let Some(t) = find(traversal) {
        return Ok((find_accel(accel.unwrap_or(accel::DEFAULT_ACCEL))?, t));
    }
    let Some(alias) = ALIASES.iter().find(|a| a.name == traversal) else {
        let names = TRAVERSALS.iter().map(|t| t.name);
        return Err(Error::Usage(format!(
            "--traversal: unknown '{traversal}' (known: {})",
            known(names.chain(ALIASES.iter().map(|a| a.name)))
        )));
    };
    if let Some(a) = accel
        && a != alias.accel
    {
        find_accel(a)?;
        return Err(Error::Usage(format!(
            "--traversal {} means --accel {} --traversal {}; it cannot go with --accel {a}",
            alias.name, alias.accel, alias.traversal
        )));
    }
    Ok((
        find_accel(alias.accel)?,
        find(alias.traversal).expect("aliases name registered modes"),
    ))
}

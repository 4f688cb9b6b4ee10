//! semmap's pure core: class relations, observation likelihoods and Markov
//! localization on a topological map (Sarsembayev & Sgorbissa, *Semantics
//! in Human Localization and Mapping*, §2), as functions over plain data.
//!
//! * [`semantics`]: [`ClassId`](semantics::ClassId)s, relations and the
//!   likelihood models; nothing here knows where classes come from.
//! * [`mapping`]: the topological map, the belief, odometry, the engine's
//!   parameters and [`localize`](mapping::localize), one step with the state
//!   passed in and out.
//! * [`geo`]: a map frame's place on the Earth ([`GeoOrigin`](geo::GeoOrigin)),
//!   map positions to WGS 84 and back.
//!
//! No I/O, nothing async, no RDF and no RPC: this crate's dependency tree
//! holds none of oxigraph, tonic, tokio or prost (checked by
//! `tests/architecture.rs`), so its tests build in seconds.

#![warn(missing_docs)]

pub mod geo;
pub mod mapping;
pub mod semantics;

/// A value as echoed in an error message: quoted, and cut to 64 characters
/// (with its length) so a huge input cannot make a huge message.
pub fn shown(value: &str) -> String {
    if value.chars().count() <= 64 {
        format!("{value:?}")
    } else {
        let head: String = value.chars().take(64).collect();
        format!("{head:?}... ({} bytes)", value.len())
    }
}

//! semmap: semantic topological localization and mapping.
//!
//! A walker reports what she sees ("a bakery") and how far she walked; semmap
//! keeps a topological map of places and localizes her on it by Markov
//! localization, with observation likelihoods from an environment ontology
//! (Sarsembayev & Sgorbissa, *Semantics in Human Localization and Mapping*).
//!
//! * [`semantics`]: class relations and likelihood models over plain data.
//! * [`ontology`]: ontologies on an oxigraph store, labels, the relation index.
//! * [`mapping`]: the topological map and the localization step, pure.
//! * [`sim`]: the simulation framework that reproduces the paper's Table 1.

#![warn(missing_docs)]

/// The fuzz harnesses, one per layer, shared by the cargo fuzz targets in
/// `fuzz/` and the corpus replay test (`tests/fuzz_corpus.rs`).
pub mod fuzz {
    pub use crate::ontology::fuzz::ontology_load;
    pub use crate::service::fuzz::request_conversion;
    pub use crate::storage::fuzz::sparql_gate;
}
pub mod hub;
pub mod mapping;
pub mod ontology;
pub mod semantics;
pub mod service;
pub mod sim;
pub mod storage;

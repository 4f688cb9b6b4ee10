//! Class relations and observation likelihoods over plain data.
//!
//! Nothing here knows where classes come from: [`ClassId`]s are dense indices
//! handed out by the ontology loader, and the [`RelationTable`] is an index
//! built from the answers of the SPARQL queries in `ontology/queries/`.
//! This module imports no oxigraph, tonic or tokio.

mod likelihood;
mod relation;

pub use likelihood::{HopDecay, LikelihoodError, LikelihoodModel, Likelihoods, PaperTable};
pub use relation::{ClassId, ClassRelations, Relation, RelationFacts, RelationTable, TooManyAncestors, find_cycles};

//! Two degenerate mappers, kept as permanent baselines for the metrics.
//!
//! A metric that rates either of them well can be gamed, so the tests run
//! both on the built-in worlds and hold the metrics to it:
//! * [`MergeAll`] puts every visit on one node. Its ratio, 1/|places|, is
//!   "better than perfect" by the paper's measure; its purity is the
//!   largest place's share and its pairwise F1 near 2/|places|.
//! * [`NeverRecognise`] makes a new node for every visit: no loop is ever
//!   closed, purity is 1.0, pairwise precision 1.0 (no pair on one node),
//!   recall 0.
//!
//! [`NeverRecognise`] places its nodes where the legs lead (the sum of the
//! legs), [`MergeAll`] its one node at the start. Neither looks at the
//! words.

use semmap_core::mapping::{EngineParams, Leg};
use semmap_ontology::Ontology;

use super::mapper::{Mapper, MapperError, MapperFactory, MapperStep};

/// The position after `legs` from `from`: Σ dᵢ (cos θᵢ, sin θᵢ).
fn walked(from: [f64; 2], legs: &[Leg]) -> [f64; 2] {
    legs.iter()
        .fold(from, |p, l| [p[0] + l.distance_m * l.heading_rad.cos(), p[1] + l.distance_m * l.heading_rad.sin()])
}

/// Every visit on one node, at the start.
#[derive(Clone, Debug, Default)]
pub struct MergeAll {
    started: bool,
}

impl Mapper for MergeAll {
    fn reset(&mut self) -> Result<(), MapperError> {
        *self = MergeAll::default();
        Ok(())
    }

    fn step(&mut self, _legs: &[Leg], _words: &[String]) -> Result<MapperStep, MapperError> {
        let created = !self.started;
        self.started = true;
        Ok(MapperStep { node: 0, created, position_m: [0.0, 0.0] })
    }

    fn nodes(&self) -> Result<Vec<(u64, [f64; 2])>, MapperError> {
        Ok(if self.started { vec![(0, [0.0, 0.0])] } else { Vec::new() })
    }
}

/// A new node for every visit, where the legs lead.
#[derive(Clone, Debug, Default)]
pub struct NeverRecognise {
    nodes: Vec<[f64; 2]>,
}

impl Mapper for NeverRecognise {
    fn reset(&mut self) -> Result<(), MapperError> {
        self.nodes.clear();
        Ok(())
    }

    fn step(&mut self, legs: &[Leg], _words: &[String]) -> Result<MapperStep, MapperError> {
        let at = walked(self.nodes.last().copied().unwrap_or([0.0, 0.0]), legs);
        self.nodes.push(at);
        Ok(MapperStep { node: self.nodes.len() as u64 - 1, created: true, position_m: at })
    }

    fn nodes(&self) -> Result<Vec<(u64, [f64; 2])>, MapperError> {
        Ok(self.nodes.iter().enumerate().map(|(i, &p)| (i as u64, p)).collect())
    }
}

/// One of the baselines as a [`MapperFactory`], so the runner maps it like
/// any engine (the variant's parameters and the language are ignored).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Baseline {
    /// [`MergeAll`].
    MergeAll,
    /// [`NeverRecognise`].
    NeverRecognise,
}

impl MapperFactory for Baseline {
    fn make<'o>(
        &'o self,
        _ontology: &'o Ontology,
        _params: EngineParams,
        _lang: &str,
    ) -> Result<Box<dyn Mapper + 'o>, MapperError> {
        Ok(match self {
            Baseline::MergeAll => Box::new(MergeAll::default()),
            Baseline::NeverRecognise => Box::new(NeverRecognise::default()),
        })
    }
}

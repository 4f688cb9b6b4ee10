//! "The mapper" as the runner sees it: words and legs in, a place out.
//!
//! The runner speaks only this trait, in the terms a client of the service
//! would use (the words as said, the legs as measured), so the same
//! experiment runs through the gRPC API by a second implementation
//! (`semmap simulate --server URL`: `service::remote::RemoteMapper`).
//! [`LocalMapper`] is the in-process engine. A [`MapperFactory`] makes one
//! mapper per (run, error level, variant, mode).

use std::collections::HashMap;

use semmap_core::mapping::{EngineParams, Leg, MapState, ObservedLabel, Odometry, StepError, StepInput, localize};
use semmap_core::semantics::ClassId;
use semmap_ontology::{Ontology, OntologyError};

/// What a mapper answers for one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapperStep {
    /// The node the walker is placed at (the mapper's own id).
    pub node: u64,
    /// Whether the node was created by this step.
    pub created: bool,
    /// The node's position in the map frame, metres.
    pub position_m: [f64; 2],
}

/// A mapper failed.
#[derive(Debug, thiserror::Error)]
pub enum MapperError {
    /// A word the ontology does not know.
    #[error("the word {word:?} does not resolve: {source}")]
    Word {
        /// The word.
        word: String,
        /// Why.
        source: OntologyError,
    },
    /// The engine refused the step.
    #[error(transparent)]
    Step(#[from] StepError),
    /// A remote mapper (the service) failed or refused.
    #[error("remote mapper: {0}")]
    Remote(String),
}

/// Makes the mapper of one mapped episode. Shared by the runner's threads.
pub trait MapperFactory: Sync {
    /// A fresh mapper over `ontology` with `params`, resolving words in `lang`.
    fn make<'o>(
        &'o self,
        ontology: &'o Ontology,
        params: EngineParams,
        lang: &str,
    ) -> Result<Box<dyn Mapper + 'o>, MapperError>;
}

/// The in-process engine as a factory of [`LocalMapper`]s.
#[derive(Clone, Copy, Debug, Default)]
pub struct InProcess;

impl MapperFactory for InProcess {
    fn make<'o>(
        &'o self,
        ontology: &'o Ontology,
        params: EngineParams,
        lang: &str,
    ) -> Result<Box<dyn Mapper + 'o>, MapperError> {
        Ok(Box::new(LocalMapper::new(ontology, params, lang)))
    }
}

/// A mapping session the runner can drive.
pub trait Mapper {
    /// Forget everything: a new, empty map.
    fn reset(&mut self) -> Result<(), MapperError>;
    /// One step: the legs walked since the last place and the words said here.
    fn step(&mut self, legs: &[Leg], words: &[String]) -> Result<MapperStep, MapperError>;
    /// Every node of the map: id and position, metres, map frame.
    fn nodes(&self) -> Result<Vec<(u64, [f64; 2])>, MapperError>;
}

/// The in-process engine: [`localize`] on a [`MapState`], words resolved
/// with [`Ontology::resolve_one`] (cached per word).
pub struct LocalMapper<'o> {
    ontology: &'o Ontology,
    params: EngineParams,
    lang: String,
    state: MapState,
    words: HashMap<String, ClassId>,
}

impl<'o> LocalMapper<'o> {
    /// A mapper over `ontology` with `params`, resolving words in `lang`.
    pub fn new(ontology: &'o Ontology, params: EngineParams, lang: &str) -> Self {
        LocalMapper { ontology, params, lang: lang.to_string(), state: MapState::new(), words: HashMap::new() }
    }

    /// The engine state (for inspection and plots).
    pub fn state(&self) -> &MapState {
        &self.state
    }

    fn resolve(&mut self, word: &str) -> Result<ClassId, MapperError> {
        if let Some(&c) = self.words.get(word) {
            return Ok(c);
        }
        let c = self
            .ontology
            .resolve_one(word, Some(&self.lang))
            .map_err(|source| MapperError::Word { word: word.to_string(), source })?;
        self.words.insert(word.to_string(), c);
        Ok(c)
    }
}

impl Mapper for LocalMapper<'_> {
    fn reset(&mut self) -> Result<(), MapperError> {
        self.state = MapState::new();
        Ok(())
    }

    fn step(&mut self, legs: &[Leg], words: &[String]) -> Result<MapperStep, MapperError> {
        let mut labels = Vec::with_capacity(words.len());
        for w in words {
            labels.push(ObservedLabel { class: self.resolve(w)?, word: w.clone() });
        }
        let input = StepInput { odometry: Odometry::Legs(legs.to_vec()), labels };
        let out = localize(&self.params, self.ontology, &mut self.state, &input)?;
        Ok(MapperStep {
            node: out.place.0,
            created: out.created,
            position_m: [out.position_in_map.x, out.position_in_map.y],
        })
    }

    fn nodes(&self) -> Result<Vec<(u64, [f64; 2])>, MapperError> {
        Ok(self.state.map.places().map(|p| (p.id.0, [p.position_in_map.x, p.position_in_map.y])).collect())
    }
}

//! Markov localization on a topological map (paper, §2), as functions over
//! plain data.
//!
//! State goes in and out: [`localize`] takes a [`MapState`] and a
//! [`StepInput`] and either applies the whole step or, on invalid input,
//! returns an error and leaves the state untouched. This module imports no
//! oxigraph, tonic or tokio, and does no I/O.

mod belief;
mod engine;
mod map;
mod odometry;
mod params;

pub use belief::Belief;
pub use engine::{
    Hypothesis, LabelMatch, MapState, ObservedLabel, Prediction, StepChanges, StepError, StepInput, StepOutcome,
    localize, localize_recorded, observation_likelihood, predict_dense, predict_sparse,
};
pub use map::{Place, PlaceId, TopoMap, Transition};
pub use odometry::{Leg, Odometry, OdometryError};
pub use params::{DecisionRule, EngineParams, ParamError};

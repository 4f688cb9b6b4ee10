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
pub mod optimise;
mod params;
mod record;

pub use belief::Belief;
pub use engine::{
    Hypothesis, LabelMatch, MapState, ObservedLabel, Prediction, StepChanges, StepError, StepInput, StepOutcome,
    localize, localize_recorded, observation_likelihood, predict_dense, predict_sparse, undo_step,
};
pub use map::{MAX_COORDINATE_M, MAX_PLACE_ID, MapError, Place, PlaceId, TopoMap, Transition, check_position};
pub use odometry::{Leg, MAX_HEADING_RAD, MAX_HEADING_SD_RAD, MAX_STEP_M, Odometry, OdometryError};
pub use optimise::{ClosureCheck, ReportedVariance, WalkedStep};
pub use params::{DecisionRule, EngineParams, ParamError};
pub use record::{RebindError, ReplayError, SnapshotError, StateSnapshot, StepRecord, rebind_classes, replay};

/// A number as error messages show it: as Rust prints it when that is
/// short, in exponent form when it is very large or very small (Rust's
/// `Display` writes 1e308 with 309 digits and 1e-300 with 300 zeros).
pub fn show_number(v: f64) -> String {
    let a = v.abs();
    if v.is_finite() && a != 0.0 && !(1e-5..1e16).contains(&a) { format!("{v:e}") } else { v.to_string() }
}

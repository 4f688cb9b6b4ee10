//! The simulation framework that reproduces the paper's Table 1 (§3) and
//! lets anyone test the engine on their own worlds.
//!
//! * [`world`]: true places, streets, the 18 built-in worlds, JSON files.
//! * [`families`]: held-out world families no setting was tuned on.
//! * [`walk`]: the next-place rule, Manhattan legs, odometry noise.
//! * [`user`]: how the simulated user words what she sees.
//! * [`mapper`]: the [`Mapper`] trait the runner drives, and the in-process
//!   engine behind it.
//! * [`metrics`]: the paper's ratio, purity, pairwise precision, recall
//!   and F1, the adjusted Rand index, split and merge rates, paired
//!   differences with 95 % intervals.
//! * [`baseline`]: two degenerate mappers (merge everything, never
//!   recognise) that no honest metric may rate well.
//! * [`experiment`]: the parallel, deterministic runner.
//! * [`report`]: Table 1 beside the paper's figures; CSV.
//! * [`plot`]: SVG figures.
//! * `remote` (feature `remote`): the mapper over the gRPC API of a running
//!   server (`semmap simulate --server`).
//!
//! `docs/simulation.md` explains the choices and the results.

#![warn(missing_docs)]

pub mod baseline;
pub mod experiment;
pub mod families;
pub mod mapper;
pub mod metrics;
pub mod plot;
pub mod report;
pub mod user;
pub mod walk;
pub mod world;

#[cfg(feature = "remote")]
pub mod remote;

pub use baseline::Baseline;
pub use experiment::{
    Outcome, SigmaMode, SimConfig, SimError, SimParams, Variant, VsReference, run_experiment, run_experiment_with,
};
pub use families::Family;
pub use mapper::{InProcess, LocalMapper, Mapper, MapperError, MapperFactory, MapperStep};
pub use metrics::{MeanStd, PairedDiff, RunMetrics, score};
pub use user::{UserModel, feature_classes};
pub use walk::{Drift, HeadingNoise, OdometryNoise};
pub use world::{Difficulty, GeneratorParams, World, WorldError, builtin_worlds};

//! The simulation framework (issue: simulator). Owned by the simulator work.

pub mod cli;

//! The long crash run: ≥ 20 SIGKILL/restart cycles of a real `semmap serve`
//! under 64 concurrent clients walking through Localize, with the checks of
//! `tests/crash.rs` (whose harness this shares) and its figures: cycles,
//! steps answered, steps found in the store, in-flight steps found committed
//! or absent, and the time to restart.
//!
//! `cargo bench --profile dev --bench crash` runs the long version; without
//! `--bench` (as `cargo test --all-targets` runs it) it is a 1-cycle smoke
//! run. `SEMMAP_CRASH_SEED` picks the kill moments. Loopback only, bounded.

#[path = "../tests/crash.rs"]
#[allow(dead_code)]
mod crash;

use crash::harness;

fn main() {
    let full = std::env::args().any(|a| a == "--bench");
    let cfg = if full {
        harness::Config {
            sessions: 64,
            cycles: 20,
            kill_after_ms: (200, 2500),
            seed: crash::seed(),
            tail_steps: 10,
            max_steps_per_cycle: 100_000,
        }
    } else {
        harness::Config {
            sessions: 8,
            cycles: 1,
            kill_after_ms: (200, 500),
            seed: crash::seed(),
            tail_steps: 3,
            max_steps_per_cycle: 2_000,
        }
    };
    let f = harness::run(&cfg);
    harness::print(&cfg, &f);
    assert_eq!(f.cycles, cfg.cycles);
    assert_eq!(f.recovered, f.answered + f.inflight_committed, "steps in the store = answered + committed in flight");
}

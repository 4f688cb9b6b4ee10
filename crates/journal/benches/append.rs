//! Appends per second through the journal's group commit: K threads, each
//! appending records of a step's size to its own stream for a fixed time,
//! with each durability; reports appends/s, syncs, records per sync and
//! the latency percentiles of an acknowledged append.
//!
//! `cargo bench --profile dev -p semmap-journal --bench append` runs 3 s a
//! point; without `--bench` (as `cargo test --all-targets` runs it) it is a
//! 0.2 s smoke run. The journal lives under the target directory (a real
//! disk here, not tmpfs, so `fdatasync` costs what it costs).

use std::sync::Arc;
use std::time::{Duration, Instant};

use semmap_journal::{Durability, Journal, StepLog};

/// About what one localization step's record holds: odometry legs, a few
/// labels, the decision.
const RECORD_BYTES: usize = 200;

struct Point {
    appends: u64,
    secs: f64,
    syncs: u64,
    p50_us: f64,
    p99_us: f64,
}

fn run(durability: Durability, threads: usize, duration: Duration) -> Point {
    let base = std::env::var_os("CARGO_TARGET_TMPDIR").map(std::path::PathBuf::from).unwrap_or_else(std::env::temp_dir);
    let dir = tempfile::tempdir_in(base).expect("temp dir");
    let journal = Arc::new(Journal::open(dir.path(), durability).expect("open"));
    let started = Instant::now();
    let handles: Vec<_> = (0..threads)
        .map(|t| {
            let j = journal.clone();
            std::thread::spawn(move || {
                let record = vec![t as u8; RECORD_BYTES];
                let stream = format!("session-{t}");
                let mut latencies = Vec::new();
                while started.elapsed() < duration {
                    let t0 = Instant::now();
                    j.append(&stream, &record).expect("append");
                    latencies.push(t0.elapsed());
                }
                latencies
            })
        })
        .collect();
    let mut latencies: Vec<Duration> = handles.into_iter().flat_map(|h| h.join().expect("thread")).collect();
    let secs = started.elapsed().as_secs_f64();
    latencies.sort();
    let pct = |p: f64| {
        latencies
            .get(((latencies.len() as f64 * p) as usize).min(latencies.len().saturating_sub(1)))
            .map_or(0.0, |d| d.as_secs_f64() * 1e6)
    };
    Point { appends: latencies.len() as u64, secs, syncs: journal.sync_count(), p50_us: pct(0.5), p99_us: pct(0.99) }
}

fn main() {
    let full = std::env::args().any(|a| a == "--bench");
    let duration = if full { Duration::from_secs(3) } else { Duration::from_millis(200) };
    println!("journal append, {RECORD_BYTES}-byte records, {} s per point", duration.as_secs_f64());
    println!(
        "{:>6} {:>3} {:>12} {:>9} {:>12} {:>10} {:>10}",
        "mode", "K", "appends/s", "syncs", "records/sync", "p50 µs", "p99 µs"
    );
    for durability in [Durability::Fsync, Durability::Os] {
        for threads in [1, 16, 64] {
            let p = run(durability, threads, duration);
            assert!(p.appends > 0, "no append finished");
            println!(
                "{:>6} {threads:>3} {:>12.0} {:>9} {:>12.1} {:>10.0} {:>10.0}",
                format!("{durability:?}").to_lowercase(),
                p.appends as f64 / p.secs,
                p.syncs,
                p.appends as f64 / p.syncs.max(1) as f64,
                p.p50_us,
                p.p99_us
            );
        }
    }
}

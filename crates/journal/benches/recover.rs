//! How long a restart takes to read the log back: S streams of R records
//! each (a step's size), written with group commit, then the journal
//! reopened and every stream's tail recovered. The target is a
//! first answer within 1 s for 1,000 sessions and 10⁶ steps, of which this
//! is the journal's share (replaying the steps through the engine comes on
//! top, about a microsecond a step; snapshots shorten both).
//!
//! `cargo bench --profile dev -p semmap-journal --bench recover` writes
//! 1,000 × 1,000 records; without `--bench` it is a smoke run of 100 × 100.

use std::sync::Arc;
use std::time::Instant;

use semmap_journal::{Durability, Journal, StepLog};

fn main() {
    let full = std::env::args().any(|a| a == "--bench");
    let (streams, per_stream) = if full { (1_000usize, 1_000usize) } else { (100, 100) };
    let base = std::env::var_os("CARGO_TARGET_TMPDIR").map(std::path::PathBuf::from).unwrap_or_else(std::env::temp_dir);
    let dir = tempfile::tempdir_in(base).expect("temp dir");
    let record = vec![7u8; 200];
    let t = Instant::now();
    {
        // Os durability for the fill: the figure here is the read-back.
        let j = Arc::new(Journal::open(dir.path(), Durability::Os).expect("open"));
        let threads = 8;
        let handles: Vec<_> = (0..threads)
            .map(|w| {
                let (j, record) = (j.clone(), record.clone());
                std::thread::spawn(move || {
                    for s in (w..streams).step_by(threads) {
                        for _ in 0..per_stream {
                            j.append(&format!("session-{s}"), &record).expect("append");
                        }
                    }
                })
            })
            .collect();
        for h in handles {
            h.join().expect("writer");
        }
        j.snapshot("session-0", 0, b"").expect("a durable point");
        println!(
            "journal recovery: wrote {streams} streams × {per_stream} records in {:.1} s; {} MiB on disk",
            t.elapsed().as_secs_f64(),
            j.disk_space().expect("disk") / (1 << 20)
        );
    }
    let t = Instant::now();
    let j = Journal::open(dir.path(), Durability::Fsync).expect("reopen");
    let opened = t.elapsed().as_secs_f64();
    let recovered = j.recover().expect("recover");
    let total = t.elapsed().as_secs_f64();
    let records: usize = recovered.iter().map(|r| r.tail.len()).sum();
    assert_eq!(recovered.len(), streams);
    assert_eq!(records, streams * per_stream);
    println!(
        "reopen {:.3} s, reopen + recover every tail {:.3} s ({records} records, {:.2} µs/record)",
        opened,
        total,
        total * 1e6 / records as f64
    );
}

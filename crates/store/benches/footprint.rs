//! What a stored map costs, per place, in each of oxigraph's stores: the
//! figures the "does RocksDB stay?" decision needs (ARCHITECTURE.md). One
//! session of N places made by the engine (a straight walk, every step a
//! new place, two labels each) is written with `Storage::create_session`
//! and read back with `stored_session(..).decode(..)`, on the in-memory
//! store and on RocksDB; reported: write and read time per place, RSS
//! growth per place (in-memory; the process's VmRSS, so the map's own
//! memory is in it too: it is reported apart), and disk per place (RocksDB,
//! after a flush), and the engine's own state as a JSON snapshot
//! (`StateSnapshot`: bytes, encode and restore time per place).
//!
//! `cargo bench --profile dev -p semmap-store --bench footprint` runs
//! N = 10⁵ (`SEMMAP_FOOTPRINT_PLACES` overrides); without `--bench` it is a
//! smoke run with N = 10³.

use std::path::Path;
use std::time::Instant;

use semmap_core::mapping::{EngineParams, Leg, MapState, ObservedLabel, Odometry, StateSnapshot, StepInput, localize};
use semmap_ontology::Ontology;
use semmap_store::Storage;
use semmap_store::rdf::SessionMeta;

fn rss_bytes() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|kb| kb.parse::<f64>().ok())
        .unwrap_or(0.0)
        * 1024.0
}

fn dir_bytes(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .filter_map(Result::ok)
                .map(|e| {
                    let p = e.path();
                    if p.is_dir() { dir_bytes(&p) } else { e.metadata().map(|m| m.len()).unwrap_or(0) }
                })
                .sum()
        })
        .unwrap_or(0)
}

/// A map of `n` places made by the engine: every step 150 m on, so every
/// step makes a place; two labels a step.
fn walked_map(ontology: &Ontology, n: usize) -> MapState {
    let params = EngineParams::default();
    let words = ["bakery", "church", "pharmacy", "school", "cinema", "fountain", "bus stop", "pizzeria"];
    let mut state = MapState::new();
    for i in 0..n {
        let legs = if i == 0 { vec![] } else { vec![Leg { heading_rad: 0.0, distance_m: 150.0 }] };
        let labels = [words[i % words.len()], words[(i / 3) % words.len()]]
            .iter()
            .map(|w| ObservedLabel {
                class: ontology.resolve_one(w, Some("en")).expect("bundled word"),
                word: w.to_string(),
            })
            .collect();
        localize(&params, ontology.relations(), &mut state, &StepInput { odometry: Odometry::Legs(legs), labels })
            .expect("step");
    }
    assert_eq!(state.map.len(), n, "every step made a place");
    state
}

fn meta() -> SessionMeta {
    SessionMeta {
        id: "footprint".into(),
        ontology_name: "urban".into(),
        ontology_version: 1,
        ontology_hash: "0".repeat(64),
        params: EngineParams::default(),
        language: "en".into(),
        created_at: "2026-01-01T00:00:00.000Z".into(),
    }
}

fn main() {
    let full = std::env::args().any(|a| a == "--bench");
    let n: usize = std::env::var("SEMMAP_FOOTPRINT_PLACES").ok().and_then(|v| v.parse().ok()).unwrap_or(if full {
        100_000
    } else {
        1_000
    });
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let ontology = Ontology::read_file(&root.join("ontologies/urban.ttl"), None).expect("urban.ttl");
    let rss0 = rss_bytes();
    let state = walked_map(&ontology, n);
    let map_rss = rss_bytes() - rss0;
    let meta = meta();
    println!("stored map footprint, N = {n} places, {} transitions", state.map.transitions().len());
    println!("engine's MapState: {:.0} B RSS per place", map_rss / n as f64);
    // The state as a snapshot would keep it (JSON of StateSnapshot).
    let t = Instant::now();
    let snapshot = serde_json::to_vec(&StateSnapshot::from(&state)).expect("serialise");
    let encode = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let restored: StateSnapshot = serde_json::from_slice(&snapshot).expect("parse");
    let restored = MapState::try_from(restored).expect("restore");
    let decode = t.elapsed().as_secs_f64();
    assert_eq!(restored.map.len(), n);
    println!(
        "snapshot (JSON): {:.0} B per place; encode {:.2} µs/place, parse + restore {:.2} µs/place",
        snapshot.len() as f64 / n as f64,
        encode * 1e6 / n as f64,
        decode * 1e6 / n as f64
    );

    // In memory.
    let before = rss_bytes();
    let storage = Storage::in_memory().expect("in-memory store");
    let t = Instant::now();
    storage.create_session(&meta, &state, &ontology).expect("write");
    let write = t.elapsed().as_secs_f64();
    let grown = rss_bytes() - before;
    let t = Instant::now();
    let back = storage.stored_session(&meta.id).expect("read").decode(&ontology).expect("decode");
    let read = t.elapsed().as_secs_f64();
    assert_eq!(back.1.map.len(), n);
    let quads = storage.dump().expect("dump").len();
    println!(
        "in-memory: {quads} quads ({:.1} per place); write {:.1} µs/place, read {:.1} µs/place, RSS +{:.0} B/place",
        quads as f64 / n as f64,
        write * 1e6 / n as f64,
        read * 1e6 / n as f64,
        grown / n as f64
    );
    drop(storage);

    // RocksDB, on the target directory's disk.
    let base = std::env::var_os("CARGO_TARGET_TMPDIR").map(std::path::PathBuf::from).unwrap_or_else(std::env::temp_dir);
    let dir = tempfile::tempdir_in(base).expect("temp dir");
    let t = Instant::now();
    {
        let storage = Storage::open(dir.path()).expect("open");
        storage.create_session(&meta, &state, &ontology).expect("write");
    }
    let write = t.elapsed().as_secs_f64();
    let disk = dir_bytes(dir.path());
    let t = Instant::now();
    let storage = Storage::open(dir.path()).expect("reopen");
    let back = storage.stored_session(&meta.id).expect("read").decode(&ontology).expect("decode");
    let reopen_read = t.elapsed().as_secs_f64();
    assert_eq!(back.1.map.len(), n);
    println!(
        "rocksdb: write (and close) {:.1} µs/place; reopen + read {:.1} µs/place ({:.2} s); disk {:.0} B/place",
        write * 1e6 / n as f64,
        reopen_read * 1e6 / n as f64,
        reopen_read,
        disk as f64 / n as f64
    );
}

//! Restart to first answer on a large step log: S sessions with T steps
//! each are written through the hub in process (step log with `os`
//! durability; no snapshot, so every record is replayed), then the real `semmap
//! serve` is started on the directory and timed to "listening on", to its
//! first answered Localize (which replays that one session; the others are
//! replayed in the background) and to every session described.
//!
//! `cargo bench --profile dev --bench restart` runs S = 1,000, T = 1,000
//! (10^6 steps); without `--bench` (as `cargo test --all-targets` runs it)
//! a small smoke run. `SEMMAP_RESTART_SESSIONS` / `SEMMAP_RESTART_STEPS`
//! change the sizes.

use std::sync::Arc;
use std::time::Instant;

use semmap_app::{Caller, Durability, Hub, HubConfig, Journal, SessionSpec};
use semmap_core::mapping::{Leg, Odometry};
use semmap_grpc::pb;
use semmap_grpc::pb::session_service_client::SessionServiceClient;
use semmap_ontology::RdfFormat;
use tonic::transport::Channel;

const WORDS: [&str; 8] = ["bakery", "church", "pharmacy", "pizzeria", "bus stop", "fountain", "school", "cinema"];

/// Step `i` of session `k`: a 10×10 lattice walk, as in `benches/load.rs`.
fn legs(k: usize, i: usize) -> (Vec<Leg>, &'static str) {
    let at = |n: usize| {
        let cell = (n * 7 + k * 13) % 100;
        ((cell % 10) as f64 * 60.0, (cell / 10) as f64 * 60.0, WORDS[(cell * 5) % WORDS.len()])
    };
    let (x0, y0, _) = at(i);
    let (x1, y1, word) = at(i + 1);
    let legs = vec![
        Leg::new(if x1 >= x0 { 0.0 } else { std::f64::consts::PI }, (x1 - x0).abs()),
        Leg::new(std::f64::consts::FRAC_PI_2 * (y1 - y0).signum(), (y1 - y0).abs()),
    ];
    (legs, word)
}

fn env(name: &str, default: usize) -> usize {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// The writer: S sessions of T steps through the hub, then exit at once.
fn build(data: &std::path::Path, sessions: usize, steps: usize) -> ! {
    let storage = semmap_store::Storage::open(data).unwrap();
    let journal = Arc::new(Journal::open(&data.join("journal"), Durability::Os).unwrap());
    let config = HubConfig {
        // No snapshot: the restart replays every record, the worst case
        // (with the default `snapshot_every`, a tail of up to 999 records
        // per session is as bad).
        snapshot_every: u64::MAX,
        ..HubConfig::default()
    };
    let hub = Arc::new(Hub::open_with_log(storage, Some(journal), config).unwrap());
    let ttl = semmap_ontology::bundled("urban").unwrap();
    hub.load_ontology(&Caller::local(), "urban", ttl.as_bytes(), RdfFormat::Turtle).unwrap();
    for k in 0..sessions {
        hub.create_session(&Caller::local(), SessionSpec { id: &format!("r{k:04}"), ..SessionSpec::on("urban") })
            .unwrap();
    }
    std::thread::scope(|scope| {
        for part in 0..2 {
            let hub = hub.clone();
            scope.spawn(move || {
                for k in (part..sessions).step_by(2) {
                    for i in 0..steps {
                        let (legs, word) = legs(k, i);
                        hub.localize(&Caller::local(), &format!("r{k:04}"), Odometry::Legs(legs), &[word.into()])
                            .unwrap();
                    }
                }
            });
        }
    });
    // Every record is with the operating system (`os` durability).
    std::process::exit(0)
}

fn main() {
    if let Some(data) = std::env::var_os("SEMMAP_RESTART_BUILD") {
        build(std::path::Path::new(&data), env("SEMMAP_RESTART_SESSIONS", 0), env("SEMMAP_RESTART_STEPS", 0));
    }
    let full = std::env::args().any(|a| a == "--bench");
    let sessions = env("SEMMAP_RESTART_SESSIONS", if full { 1_000 } else { 10 });
    let steps = env("SEMMAP_RESTART_STEPS", if full { 1_000 } else { 20 });
    let base = std::env::var_os("CARGO_TARGET_TMPDIR").map(std::path::PathBuf::from).unwrap_or_else(std::env::temp_dir);
    let dir = tempfile::tempdir_in(base).unwrap();
    let data = dir.path().join("data");

    // The writer is a child process that exits without closing anything,
    // as a crash would (RocksDB's lock goes with it).
    let t = Instant::now();
    let status = std::process::Command::new(std::env::current_exe().unwrap())
        .env("SEMMAP_RESTART_BUILD", &data)
        .env("SEMMAP_RESTART_SESSIONS", sessions.to_string())
        .env("SEMMAP_RESTART_STEPS", steps.to_string())
        .status()
        .unwrap();
    assert!(status.success(), "the writer failed: {status}");
    let written = t.elapsed().as_secs_f64();
    let log_mib = dir_bytes(&data.join("journal")) as f64 / (1 << 20) as f64;
    println!(
        "wrote {sessions} sessions x {steps} steps = {} steps in {written:.1} s; step log {log_mib:.1} MiB",
        sessions * steps
    );

    let server = semmap_testkit::serve!(&data).log_level("warn").start().expect("semmap serve starts");
    let listen = server.listen_time().as_secs_f64();
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let first = rt.block_on(async {
        let ch = Channel::from_shared(server.url()).unwrap().connect().await.unwrap();
        let mut c = SessionServiceClient::new(ch);
        let (legs, word) = legs(0, steps);
        let r = c
            .localize(pb::LocalizeRequest {
                session_id: "r0000".into(),
                odometry: Some(pb::Odometry {
                    motion: Some(pb::odometry::Motion::Legs(pb::Legs {
                        legs: legs
                            .iter()
                            .map(|l| pb::Leg {
                                heading_rad: l.heading_rad,
                                distance_m: l.distance_m,
                                ..Default::default()
                            })
                            .collect(),
                    })),
                }),
                labels: vec![word.into()],
            })
            .await
            .expect("the first step after the restart")
            .into_inner();
        assert_eq!(r.step, steps as u64 + 1, "every step was replayed");
        let first = server.spawned().elapsed().as_secs_f64();
        // Every session described: each is replayed by then (by the
        // restorer, or for this call).
        for k in 0..sessions {
            let s = c
                .get_session(pb::GetSessionRequest { session_id: format!("r{k:04}") })
                .await
                .expect("every session restored")
                .into_inner();
            assert!(s.session.is_some_and(|s| s.steps >= steps as u64), "r{k:04} has every step");
        }
        (first, server.spawned().elapsed().as_secs_f64())
    });
    let (first, all) = first;
    println!(
        "restart on {} steps in {sessions} sessions: listening after {listen:.2} s, first answer after {first:.2} s, \
         every session answered after {all:.2} s",
        sessions * steps
    );
}

fn dir_bytes(p: &std::path::Path) -> u64 {
    std::fs::read_dir(p)
        .map(|rd| {
            rd.filter_map(Result::ok)
                .map(|e| {
                    let m = e.metadata().unwrap();
                    if m.is_dir() { dir_bytes(&e.path()) } else { m.len() }
                })
                .sum()
        })
        .unwrap_or(0)
}

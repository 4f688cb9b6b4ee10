//! Space reclaim: walk S sessions through a real `semmap serve`, delete
//! them all, and report the data directory's disk use (allocated blocks:
//! fjall and RocksDB files) and the server's RSS before the walk, after it,
//! and at intervals after the deletes.
//!
//! `cargo bench --profile dev --bench reclaim` walks 100 sessions of
//! 1,000 steps (more than fjall keeps in memory, so tables are written);
//! without `--bench` (as `cargo test --all-targets` runs it) a small smoke
//! run.

use std::os::unix::fs::MetadataExt;
use std::time::Duration;

use semmap_grpc::pb;
use semmap_grpc::pb::session_service_client::SessionServiceClient;
use tonic::transport::Channel;

const WORDS: [&str; 8] = ["bakery", "church", "pharmacy", "pizzeria", "bus stop", "fountain", "school", "cinema"];

/// Allocated bytes under `p` (st_blocks, so preallocated or sparse files
/// count what they hold on disk): in fjall's write-ahead journal files
/// (`*.jnl`), and in everything else.
fn disk_bytes(p: &std::path::Path) -> (u64, u64) {
    std::fs::read_dir(p)
        .map(|rd| {
            rd.filter_map(Result::ok).fold((0, 0), |(wal, rest), e| {
                // The live server deletes files as we walk (old manifests,
                // compacted tables): what is gone counts nothing.
                let Ok(m) = e.metadata() else { return (wal, rest) };
                if m.is_dir() {
                    let (w, r) = disk_bytes(&e.path());
                    (wal + w, rest + r)
                } else if e.path().extension().is_some_and(|x| x == "jnl") {
                    (wal + m.blocks() * 512, rest)
                } else {
                    (wal, rest + m.blocks() * 512)
                }
            })
        })
        .unwrap_or((0, 0))
}

/// "disk X MiB (tables and store Y, write-ahead journal Z)".
fn disk(p: &std::path::Path) -> String {
    let (wal, rest) = disk_bytes(p);
    let mib = |b: u64| b as f64 / (1 << 20) as f64;
    format!("disk {:.1} MiB (tables and store {:.1}, write-ahead journal {:.1})", mib(wal + rest), mib(rest), mib(wal))
}

fn step(id: &str, k: usize, i: usize) -> pb::LocalizeRequest {
    let cell = (i * 7 + k * 13) % 100;
    let legs = if i == 0 {
        vec![]
    } else {
        vec![pb::Leg {
            heading_rad: (cell % 8) as f64 * std::f64::consts::FRAC_PI_4,
            distance_m: 40.0,
            ..Default::default()
        }]
    };
    pb::LocalizeRequest {
        session_id: id.into(),
        odometry: Some(pb::Odometry { motion: Some(pb::odometry::Motion::Legs(pb::Legs { legs })) }),
        labels: vec![WORDS[cell % WORDS.len()].into()],
    }
}

fn main() {
    let full = std::env::args().any(|a| a == "--bench");
    let (sessions, steps, waits) = if full { (100, 1_000, vec![1, 10, 30]) } else { (4, 10, vec![1]) };
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let server = semmap_testkit::serve!(&data).log_level("warn").start().expect("semmap serve starts");
    println!("start: {}, RSS {:.0} MiB", disk(&data), server.rss_mib());
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    rt.block_on(async {
        // Several connections: one carries at most the server's
        // per-connection limit of calls at once.
        let mut channels = Vec::new();
        for _ in 0..4 {
            channels.push(Channel::from_shared(server.url()).unwrap().connect().await.unwrap());
        }
        let ch = channels[0].clone();
        let mut tasks = Vec::new();
        for k in 0..sessions {
            let mut c = SessionServiceClient::new(channels[k % channels.len()].clone());
            tasks.push(tokio::spawn(async move {
                let id = format!("reclaim-{k}");
                let req =
                    pb::CreateSessionRequest { ontology: "urban".into(), session_id: id.clone(), ..Default::default() };
                c.create_session(req).await.unwrap();
                for i in 0..steps {
                    c.localize(step(&id, k, i)).await.unwrap();
                }
            }));
        }
        for t in tasks {
            t.await.unwrap();
        }
        let mut c = SessionServiceClient::new(ch.clone());
        // Let the journal's background work settle before measuring.
        tokio::time::sleep(Duration::from_secs(1)).await;
        println!(
            "after {} steps in {sessions} sessions: {}, RSS {:.0} MiB",
            sessions * steps,
            disk(&data),
            server.rss_mib()
        );
        for k in 0..sessions {
            c.delete_session(pb::DeleteSessionRequest { session_id: format!("reclaim-{k}") }).await.unwrap();
        }
        let mut waited = 0;
        for w in waits {
            tokio::time::sleep(Duration::from_secs(w - waited)).await;
            waited = w;
            println!("{w:>3} s after deleting every session: {}, RSS {:.0} MiB", disk(&data), server.rss_mib());
        }
    });
}

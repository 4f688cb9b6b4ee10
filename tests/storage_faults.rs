//! Storage faults: a disk that fills up under a running server, and a data
//! dir that is read-only when the server starts. A step that cannot be
//! stored is refused with UNAVAILABLE and a message saying it is the
//! storage, the server does not panic, the map stays as it was, and after a
//! restart on the same dir every step that was answered is there and the
//! walk goes on.
//!
//! As root the faults are real file systems: a small tmpfs (ENOSPC) and a
//! tmpfs remounted read-only (EROFS). Without mount rights the same faults
//! come from RLIMIT_FSIZE (EFBIG) and removing write permission. (A file
//! system cannot be remounted read-only while the server holds files open
//! for writing, so "turns read-only while running" is the full-disk path:
//! RocksDB reports both as an I/O error on write.)

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use semmap_grpc::pb;
use semmap_grpc::pb::session_service_client::SessionServiceClient;
use semmap_testkit::Server;
use tonic::Code;
use tonic::transport::Channel;
use tonic_health::pb::HealthCheckRequest;
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::health_client::HealthClient;

/// A directory on a file system the test can fill or make read-only.
struct Disk {
    dir: PathBuf,
    mounted: bool,
}

impl Disk {
    fn new(parent: &Path, bytes: u64) -> Disk {
        let dir = parent.join("disk");
        std::fs::create_dir_all(&dir).unwrap();
        // SEMMAP_TEST_NO_MOUNT=1 takes the unprivileged path even as root.
        let ok = std::env::var_os("SEMMAP_TEST_NO_MOUNT").is_none()
            && Command::new("mount")
                .args(["-t", "tmpfs", "-o", &format!("size={bytes}"), "tmpfs"])
                .arg(&dir)
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success());
        Disk { dir, mounted: ok }
    }

    fn remount(&self, options: &str) {
        if self.mounted {
            let s = Command::new("mount").args(["-o", &format!("remount,{options}")]).arg(&self.dir).status().unwrap();
            assert!(s.success(), "remount {options}");
        } else {
            let mode = if options.contains("ro") { "a-w" } else { "u+w" };
            let s = Command::new("chmod").args(["-R", mode]).arg(&self.dir).status().unwrap();
            assert!(s.success(), "chmod {mode}");
        }
    }
}

impl Drop for Disk {
    fn drop(&mut self) {
        if self.mounted {
            let _ = Command::new("umount").arg("-l").arg(&self.dir).status();
        } else {
            let _ = Command::new("chmod").args(["-R", "u+w"]).arg(&self.dir).status();
        }
    }
}

/// Start `semmap serve` on `data` with its stderr kept; `file_limit` sets
/// RLIMIT_FSIZE (see [`semmap_testkit::Serve::file_size_limit`]). The error
/// is the exit status and stderr of a server that did not start.
fn start_server(data: &Path, file_limit: Option<u64>) -> Result<Server, String> {
    let mut serve = semmap_testkit::serve!(data).capture_stderr();
    if let Some(limit) = file_limit {
        serve = serve.file_size_limit(limit);
    }
    serve.start().map_err(|e| e.to_string())
}

/// A client and a checked stop, for this file's servers.
trait ServerExt {
    /// A SessionService client on a new channel.
    async fn client(&self) -> SessionServiceClient<Channel>;
    /// SIGTERM, wait, assert no panic was logged; the stderr text.
    fn stop(self) -> String;
}

impl ServerExt for Server {
    async fn client(&self) -> SessionServiceClient<Channel> {
        let ch = Channel::from_shared(self.url()).unwrap().connect().await.unwrap();
        SessionServiceClient::new(ch)
    }

    fn stop(mut self) -> String {
        let _ = self.terminate(Duration::from_secs(60));
        // The stderr reader may still be copying the last lines.
        std::thread::sleep(Duration::from_millis(100));
        let text = self.stderr();
        assert!(!text.contains("panicked"), "the server panicked:\n{text}");
        text
    }
}

/// Step `i` of a walk along a straight street: always a new place.
fn step(i: usize) -> pb::LocalizeRequest {
    let words = ["bakery", "church", "chemist", "butcher", "bookstore", "cafe", "pub", "dentist"];
    let legs =
        if i == 0 { vec![] } else { vec![pb::Leg { heading_rad: 0.0, distance_m: 150.0, ..Default::default() }] };
    pb::LocalizeRequest {
        session_id: "w".into(),
        odometry: Some(pb::Odometry { motion: Some(pb::odometry::Motion::Legs(pb::Legs { legs })) }),
        labels: vec![words[i % words.len()].into()],
    }
}

async fn create(c: &mut SessionServiceClient<Channel>) {
    let req = pb::CreateSessionRequest { ontology: "urban".into(), session_id: "w".into(), ..Default::default() };
    c.create_session(req).await.unwrap();
}

async fn steps_of(c: &mut SessionServiceClient<Channel>) -> (u64, String) {
    let s = c.get_session(pb::GetSessionRequest { session_id: "w".into() }).await.unwrap().into_inner();
    let m = c.get_map(pb::GetMapRequest { session_id: "w".into() }).await.unwrap().into_inner();
    (s.session.unwrap().steps, format!("{m:?}"))
}

/// The health of `service`, once it stops changing (the server checks for
/// storage faults twice a second).
async fn health(server: &Server, service: &str) -> ServingStatus {
    let ch = Channel::from_shared(server.url()).unwrap().connect().await.unwrap();
    let mut h = HealthClient::new(ch);
    let mut last = None;
    for _ in 0..20 {
        let r = h.check(HealthCheckRequest { service: service.into() }).await.unwrap().into_inner();
        let status = ServingStatus::try_from(r.status).unwrap();
        if last == Some(status) && status != ServingStatus::Serving {
            return status;
        }
        last = Some(status);
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    last.unwrap()
}

/// A refusal that blames the storage, as the issue asks: UNAVAILABLE or
/// INTERNAL with a message that says so.
fn assert_storage_refusal(e: &tonic::Status) {
    assert!(matches!(e.code(), Code::Unavailable | Code::Internal), "{e:?}");
    assert!(e.message().contains("storage"), "{}", e.message());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_disk_refuses_steps_with_unavailable_and_loses_nothing_answered() {
    let tmp = tempfile::tempdir().unwrap();
    let disk = Disk::new(tmp.path(), 3 << 20);
    let data = disk.dir.join("data");
    let limit = (!disk.mounted).then_some(3 << 20);
    let mut server = start_server(&data, limit).expect("starts on the small disk");
    let mut c = server.client().await;
    create(&mut c).await;
    let mut answered = 0usize;
    let mut refusal = None;
    for i in 0..50_000 {
        match c.localize(step(i)).await {
            Ok(_) => answered += 1,
            Err(e) => {
                refusal = Some(e);
                break;
            }
        }
    }
    let e = refusal.expect("the disk fills up within 50,000 steps");
    println!("disk full after {answered} steps: {:?}: {}", e.code(), e.message());
    assert_storage_refusal(&e);
    assert!(answered > 0);
    assert!(server.alive(), "the server died on a full disk");
    // The map did not take the refused step, and further steps are refused
    // the same way rather than half-applied.
    let (steps, map) = steps_of(&mut c).await;
    assert_eq!(steps, answered as u64);
    for i in 0..3 {
        assert_storage_refusal(&c.localize(step(answered + i)).await.unwrap_err());
    }
    assert_eq!(steps_of(&mut c).await, (steps, map.clone()));
    // The store stays refusing writes until reopened, so health says so.
    assert_eq!(health(&server, "").await, ServingStatus::NotServing);
    assert_eq!(health(&server, "semmap.v1.SessionService").await, ServingStatus::NotServing);
    assert_eq!(health(&server, "semmap.v1.QueryService").await, ServingStatus::Serving);
    server.stop();

    // More room, restart: every answered step is there and the walk goes on.
    // The first refused step's record may have reached the disk before the
    // write that failed (its outcome is unknown until the restart, as with
    // any commit whose sync failed): then it is there whole, never half.
    if disk.mounted {
        disk.remount("size=64m");
    }
    let places_before = map.matches("Place {").count() as u64;
    let server = start_server(&data, None).expect("restarts");
    let mut c = server.client().await;
    let (steps_after, map_after) = steps_of(&mut c).await;
    let next = if steps_after == answered as u64 {
        assert_eq!(map_after, map);
        answered
    } else {
        assert_eq!(steps_after, answered as u64 + 1, "answered steps lost, or more than the refused one appeared");
        let places = map_after.matches("Place {").count() as u64;
        assert_eq!(places, places_before + 1, "the refused step is there whole (a new place)");
        answered + 1
    };
    println!("after the restart: {steps_after} steps ({answered} answered)");
    c.localize(step(next)).await.expect("the walk goes on");
    server.stop();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_read_only_data_dir_is_refused_at_start_with_a_clear_message_and_nothing_is_lost() {
    let tmp = tempfile::tempdir().unwrap();
    let disk = Disk::new(tmp.path(), 64 << 20);
    let data = disk.dir.join("data");
    let server = start_server(&data, None).expect("starts");
    let mut c = server.client().await;
    create(&mut c).await;
    for i in 0..5 {
        c.localize(step(i)).await.unwrap();
    }
    let before = steps_of(&mut c).await;
    server.stop();

    // The volume comes back read-only: the server will not start on it, and
    // says why (the path and the cause), without a panic.
    disk.remount("ro");
    let e = start_server(&data, None).expect_err("refuses to start on a read-only data dir");
    println!("read-only start: {e}");
    assert!(e.contains(&data.display().to_string()), "{e}");
    assert!(e.contains("Read-only file system") || e.contains("Permission denied"), "{e}");
    assert!(!e.contains("panicked"), "{e}");

    disk.remount("rw");
    let server = start_server(&data, None).expect("restarts");
    let mut c = server.client().await;
    assert_eq!(steps_of(&mut c).await, before, "answered steps lost");
    c.localize(step(5)).await.expect("the walk goes on");
    server.stop();
}

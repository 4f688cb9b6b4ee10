//! Load benchmark of the gRPC service: K concurrent sessions driving
//! Localize against a real `semmap serve` process on loopback, with latency
//! percentiles and the server's CPU per call, beside the same figures for a
//! trivial RPC (health check) of the same server — the transport's ceiling.
//! Ends with the store's size per place.
//!
//! `cargo bench --profile dev --bench load` runs K = 1, 16, 64 for 10 s each,
//! once with `--durability fsync` (the default) and once with `os`; then,
//! for each K, the walkers again for as long with a probe session beside
//! them that steps and queries its own step at once, whose query latency is
//! what reading one's own writes costs a caller (apart, so that the probe's
//! queries are not counted in Localize's CPU per call);
//! `cargo bench --profile dev --bench load -- --soak` drives 64 sessions for
//! 10 minutes (`SEMMAP_SOAK_SECS` to change; `SEMMAP_LOAD_DURABILITY=os`
//! for the `os` mode, fsync by default) and prints the server's memory,
//! throughput and store size every 30 s; without `--bench` (as `cargo test
//! --all-targets` runs it) it is a short smoke run. Bounded in calls and
//! time; loopback only. `SEMMAP_LOAD_KS=16` and `SEMMAP_LOAD_DURABILITY=fsync`
//! narrow the run to one configuration (for a profiler attached to the server).

use std::sync::Arc;
use std::time::{Duration, Instant};

use semmap_grpc::pb;
use semmap_grpc::pb::query_service_client::QueryServiceClient;
use semmap_grpc::pb::session_service_client::SessionServiceClient;
use semmap_testkit::Server;
use semmap_testkit::percentile;
use tonic::transport::Channel;
use tonic_health::pb::HealthCheckRequest;
use tonic_health::pb::health_client::HealthClient;

mod common;
use common::step_request;

/// The real binary on `dir` with `--durability durability`, logging warnings.
fn start_server_with(dir: &std::path::Path, durability: &str) -> Server {
    semmap_testkit::serve!(dir)
        .args(["--durability", durability])
        .log_level("warn")
        .start()
        .expect("semmap serve starts")
}

/// The probe's query: the session's step count, from the store.
const STEPS_QUERY: &str =
    "PREFIX smm: <https://w3id.org/semmap/vocab#> SELECT ?n WHERE { ?s a smm:Session ; smm:steps ?n }";

/// Query the probe session's step count; its latency, ms.
async fn probe_query(q: &mut QueryServiceClient<Channel>, session: &str, expect: u64) -> f64 {
    let t = Instant::now();
    let mut stream = q
        .query(pb::QueryRequest {
            query: STEPS_QUERY.into(),
            sessions: vec![session.into()],
            format: pb::ResultFormat::Csv as i32,
            ..Default::default()
        })
        .await
        .expect("query")
        .into_inner();
    let mut data = Vec::new();
    while let Some(chunk) = stream.message().await.expect("query chunk") {
        data.extend(chunk.data);
    }
    let ms = t.elapsed().as_secs_f64() * 1e3;
    let text = String::from_utf8(data).unwrap();
    assert_eq!(text.lines().nth(1).map(str::trim), Some(expect.to_string().as_str()), "read-your-writes: {text}");
    ms
}

struct Figures {
    calls: usize,
    secs: f64,
    p50: f64,
    p99: f64,
    p999: f64,
    cpu_ms_per_call: f64,
}

async fn drive<F, Fut>(server: &Server, k: usize, duration: Duration, max_calls: usize, call: F) -> Figures
where
    F: Fn(usize, usize) -> Fut + Send + Sync + 'static,
    Fut: std::future::Future<Output = ()> + Send,
{
    let call = Arc::new(call);
    let cpu0 = server.cpu_seconds();
    let start = Instant::now();
    let per_task = max_calls / k.max(1);
    let mut tasks = Vec::new();
    for task in 0..k {
        let call = call.clone();
        tasks.push(tokio::spawn(async move {
            let mut lat = Vec::new();
            let mut i = 0;
            while start.elapsed() < duration && i < per_task {
                let t = Instant::now();
                call(task, i).await;
                lat.push(t.elapsed().as_secs_f64() * 1e3);
                i += 1;
            }
            lat
        }));
    }
    let mut lat = Vec::new();
    for t in tasks {
        lat.extend(t.await.unwrap());
    }
    let secs = start.elapsed().as_secs_f64();
    let cpu = server.cpu_seconds() - cpu0;
    lat.sort_by(f64::total_cmp);
    Figures {
        calls: lat.len(),
        secs,
        p50: percentile(&lat, 0.5),
        p99: percentile(&lat, 0.99),
        p999: percentile(&lat, 0.999),
        cpu_ms_per_call: cpu * 1e3 / lat.len().max(1) as f64,
    }
}

fn print(name: &str, k: usize, f: &Figures) {
    println!(
        "{name:<9} K={k:<3} calls={:<7} {:>8.0} calls/s  p50 {:>6.2} ms  p99 {:>6.2} ms  p99.9 {:>6.2} ms  server CPU {:.3} ms/call",
        f.calls,
        f.calls as f64 / f.secs,
        f.p50,
        f.p99,
        f.p999,
        f.cpu_ms_per_call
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

/// Soak: 64 sessions walking for `secs` on a server with `--durability
/// durability`, a line of figures every 30 s.
fn soak(secs: u64, durability: &str) {
    println!("== soak, --durability {durability}, {secs} s");
    let dir = tempfile::tempdir().unwrap();
    let server = start_server_with(dir.path(), durability);
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    rt.block_on(async {
        let url = server.url();
        let ch = Channel::from_shared(url).unwrap().connect().await.unwrap();
        let k = 64;
        let mut c = SessionServiceClient::new(ch.clone());
        for s in 0..k {
            let req = pb::CreateSessionRequest {
                ontology: "urban".into(),
                session_id: format!("soak-{s}"),
                ..Default::default()
            };
            c.create_session(req).await.unwrap();
        }
        let calls = Arc::new(std::sync::atomic::AtomicU64::new(0));
        let end = Instant::now() + Duration::from_secs(secs);
        let mut tasks = Vec::new();
        for task in 0..k {
            let (ch, calls) = (ch.clone(), calls.clone());
            tasks.push(tokio::spawn(async move {
                let mut c = SessionServiceClient::new(ch);
                let mut i = 0;
                while Instant::now() < end {
                    c.localize(step_request(&format!("soak-{task}"), task, i)).await.expect("localize");
                    calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    i += 1;
                }
            }));
        }
        let start = Instant::now();
        let mut last = 0;
        let mut last_t = Instant::now();
        while Instant::now() < end {
            tokio::time::sleep(Duration::from_secs(30).min(end.saturating_duration_since(Instant::now()))).await;
            let n = calls.load(std::sync::atomic::Ordering::Relaxed);
            let interval = last_t.elapsed().as_secs_f64().max(1e-3);
            last_t = Instant::now();
            println!(
                "t={:>4.0}s  calls={n:<8} {:>6.0} calls/s  RSS {:>6.0} MiB  store {:>7.1} MiB",
                start.elapsed().as_secs_f64(),
                (n - last) as f64 / interval,
                server.rss_mib(),
                dir_bytes(dir.path()) as f64 / (1 << 20) as f64
            );
            last = n;
        }
        for t in tasks {
            t.await.unwrap();
        }
        let mut places = 0u64;
        for s in 0..k {
            let info = c.get_session(pb::GetSessionRequest { session_id: format!("soak-{s}") }).await.unwrap();
            places += u64::from(info.into_inner().session.unwrap().place_count);
        }
        let (rss, disk) = (server.rss_mib(), dir_bytes(dir.path()) as f64 / (1 << 20) as f64);
        println!(
            "end: {places} places; RSS {rss:.0} MiB ({:.0} B/place), store {disk:.1} MiB ({:.0} B/place)",
            rss * (1 << 20) as f64 / places.max(1) as f64,
            disk * (1 << 20) as f64 / places.max(1) as f64
        );
    });
}

fn main() {
    if std::env::args().any(|a| a == "--soak") {
        let secs = std::env::var("SEMMAP_SOAK_SECS").ok().and_then(|s| s.parse().ok()).unwrap_or(600);
        let durability = std::env::var("SEMMAP_LOAD_DURABILITY").unwrap_or_else(|_| "fsync".into());
        soak(secs, &durability);
        return;
    }
    let full = std::env::args().any(|a| a == "--bench");
    let (ks, duration, max_calls): (Vec<usize>, _, _) = if full {
        (vec![1, 16, 64], Duration::from_secs(10), 200_000)
    } else {
        (vec![2], Duration::from_millis(500), 200)
    };
    // For profiling one configuration: SEMMAP_LOAD_KS=16 SEMMAP_LOAD_DURABILITY=fsync.
    let ks = std::env::var("SEMMAP_LOAD_KS")
        .ok()
        .map(|v| v.split(',').map(|k| k.trim().parse().expect("SEMMAP_LOAD_KS: a comma-separated list of K")).collect())
        .unwrap_or(ks);
    let modes =
        std::env::var("SEMMAP_LOAD_DURABILITY").map(|m| vec![m]).unwrap_or_else(|_| vec!["fsync".into(), "os".into()]);
    for durability in &modes {
        println!("== --durability {durability}");
        run(durability, &ks, duration, max_calls);
    }
}

fn run(durability: &str, ks: &[usize], duration: Duration, max_calls: usize) {
    let dir = tempfile::tempdir().unwrap();
    let server = start_server_with(dir.path(), durability);
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    rt.block_on(async {
        let url = server.url();
        let mut channels = Vec::new();
        for _ in 0..4 {
            channels.push(Channel::from_shared(url.clone()).unwrap().connect().await.unwrap());
        }
        let mut total_places = 0u64;
        let mut c = SessionServiceClient::new(channels[0].clone());
        let mut q = QueryServiceClient::new(channels[1].clone());
        // The probe: one more session, its query latency idle first.
        let probe = "probe".to_string();
        c.create_session(pb::CreateSessionRequest {
            ontology: "urban".into(),
            session_id: probe.clone(),
            ..Default::default()
        })
        .await
        .unwrap();
        let mut probe_steps = 0u64;
        let mut idle = Vec::new();
        for _ in 0..20 {
            c.localize(step_request(&probe, 99, probe_steps as usize)).await.unwrap();
            probe_steps += 1;
            tokio::time::sleep(Duration::from_millis(20)).await;
            idle.push(probe_query(&mut q, &probe, probe_steps).await);
        }
        idle.sort_by(f64::total_cmp);
        println!("probe query, idle (20 ms after its step): p50 {:.2} ms  p99 {:.2} ms", percentile(&idle, 0.5), percentile(&idle, 0.99));
        for &k in ks {
            for s in 0..k {
                c.create_session(pb::CreateSessionRequest {
                    ontology: "urban".into(),
                    session_id: format!("k{k}-{s}"),
                    ..Default::default()
                })
                .await
                .unwrap();
            }
            // Throughput and CPU per call first, the walkers alone: the
            // probe's queries (each makes its session's graph) are not
            // Localize calls, and their CPU is not counted in Localize's.
            let chans = channels.clone();
            let walk = move |task: usize, i: usize| {
                let mut c = SessionServiceClient::new(chans[task % chans.len()].clone());
                async move {
                    c.localize(step_request(&format!("k{k}-{task}"), task, i)).await.expect("localize");
                }
            };
            let f = drive(&server, k, duration, max_calls, walk.clone()).await;
            print("Localize", k, &f);
            let chans = channels.clone();
            let h = drive(&server, k, duration, max_calls, move |task, _| {
                let mut c = HealthClient::new(chans[task % chans.len()].clone());
                async move {
                    c.check(HealthCheckRequest { service: String::new() }).await.expect("health");
                }
            })
            .await;
            print("Health", k, &h);
            println!(
                "          K={k:<3} Localize reaches {:.1}% of the trivial RPC's throughput; server CPU per call {:.1}x the trivial RPC's",
                100.0 * (f.calls as f64 / f.secs) / (h.calls as f64 / h.secs),
                f.cpu_ms_per_call / h.cpu_ms_per_call
            );
            // Then reading one's writes under that load: the walkers again
            // (their walk goes on from a later point of the lattice), and
            // beside them the probe, which steps and at once reads its step
            // back.
            let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
            let probe_task = {
                let (mut c, mut q, stop, probe) = (c.clone(), q.clone(), stop.clone(), probe.clone());
                let mut n = probe_steps;
                tokio::spawn(async move {
                    let mut lat = Vec::new();
                    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                        c.localize(step_request(&probe, 99, n as usize)).await.unwrap();
                        n += 1;
                        lat.push(probe_query(&mut q, &probe, n).await);
                        tokio::time::sleep(Duration::from_millis(50)).await;
                    }
                    (lat, n)
                })
            };
            let later = f.calls;
            let under = drive(&server, k, duration, max_calls, move |task, i| walk(task, later + i)).await;
            stop.store(true, std::sync::atomic::Ordering::Relaxed);
            let (mut lat, n) = probe_task.await.unwrap();
            probe_steps = n;
            lat.sort_by(f64::total_cmp);
            println!(
                "          K={k:<3} probe query straight after its step, under load ({:.0} Localize calls/s beside it): n={} p50 {:.2} ms  p99 {:.2} ms",
                under.calls as f64 / under.secs,
                lat.len(),
                percentile(&lat, 0.5),
                percentile(&lat, 0.99)
            );
            for s in 0..k {
                let info = c.get_session(pb::GetSessionRequest { session_id: format!("k{k}-{s}") }).await.unwrap();
                total_places += u64::from(info.into_inner().session.unwrap().place_count);
            }
        }
        println!("server RSS {:.0} MiB", server.rss_mib());
        let bytes = dir_bytes(dir.path());
        let journal = dir_bytes(&dir.path().join("journal"));
        println!(
            "store: {:.1} MiB on disk for {total_places} places ({:.0} bytes/place; of it the step log {:.1} MiB), before compaction",
            bytes as f64 / (1 << 20) as f64,
            bytes as f64 / total_places.max(1) as f64,
            journal as f64 / (1 << 20) as f64
        );
    });
}

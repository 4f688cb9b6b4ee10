//! Cluster bench (docs/cluster.md): three NATS JetStream nodes
//! (`sync_interval: always`), two `semmap serve --cluster` localizers
//! behind HAProxy (the committed docs/haproxy.cfg), walkers calling through
//! the router; in the same run, as baselines, the health check through the
//! same router and one embedded `semmap serve` (`--durability fsync`)
//! walked the same way. Everything on this machine, on loopback.
//!
//! 1. **Throughput**: K = 16 and 64 sessions walking concurrently for 10 s:
//!    committed steps/s, latency, and CPU per committed step of the two
//!    localizers, of the three NATS nodes and of HAProxy.
//! 2. **Projection lag**: a `semmap project` beside the localizers, 16
//!    walkers through the router for 10 s; a sampler polls the projector
//!    for each walker's last answered step in turn: the time from the
//!    answer until the projector shows it, and the projector's CPU per
//!    step.
//! 3. **Leader loss**: 16 walkers; after 3 s the node leading the step
//!    log's stream is SIGKILLed. Unavailability is the longest time in
//!    which no step was answered; afterwards a fresh localizer reads every
//!    session from the log, and none may have fewer steps than the last
//!    step answered to its walker (no acknowledged step lost).
//! 4. **Replica loss**: a session of 1,000 places on one localizer, which
//!    is SIGKILLed: the time from the kill to the session's first answer
//!    through the router (HAProxy sends the call to the other localizer,
//!    which reads the session from the log).
//!
//! `cargo bench --profile dev --bench cluster`; without `--bench` (as
//! `cargo test --all-targets` runs it) a short smoke run of every phase.
//! `SEMMAP_CLUSTER_KILLS=N` changes the number of leader kills (5).

use std::collections::BTreeSet;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use semmap_grpc::about_session;
use semmap_grpc::pb;
use semmap_grpc::pb::session_service_client::SessionServiceClient;
use semmap_testkit::Server;
use semmap_testkit::nats::NatsCluster;
use semmap_testkit::percentile;
use semmap_testkit::router::Router;
use tonic::transport::Channel;
use tonic_health::pb::HealthCheckRequest;
use tonic_health::pb::health_client::HealthClient;

mod common;
use common::step_request;

/// How long and how wide each phase runs.
struct Sizes {
    ks: Vec<usize>,
    duration: Duration,
    leader_k: usize,
    leader_kills: usize,
    before_kill: Duration,
    after_kill: Duration,
    places: usize,
}

fn create(id: &str) -> pb::CreateSessionRequest {
    pb::CreateSessionRequest { ontology: "urban".into(), session_id: id.into(), ..Default::default() }
}

fn localizer(dir: &std::path::Path, cluster: &NatsCluster) -> Server {
    semmap_testkit::serve!(dir)
        .args(["--cluster", &cluster.urls()])
        .log_level("warn")
        .start()
        .unwrap_or_else(|e| panic!("a localizer on the cluster did not start: {e}"))
}

async fn channel(url: String) -> Channel {
    Channel::from_shared(url).unwrap().connect().await.expect("connect")
}

/// What a phase of calls measured.
struct Run {
    calls: usize,
    secs: f64,
    p50: f64,
    p99: f64,
}

/// `k` tasks calling `call(task, i)` for `duration` over `channels`; the
/// latencies of the calls.
async fn drive<F, Fut>(k: usize, duration: Duration, call: F) -> Run
where
    F: Fn(usize, usize) -> Fut + Send + Sync + 'static,
    Fut: std::future::Future<Output = ()> + Send,
{
    let call = Arc::new(call);
    let start = Instant::now();
    let tasks: Vec<_> = (0..k)
        .map(|task| {
            let call = call.clone();
            tokio::spawn(async move {
                let mut lat = Vec::new();
                let mut i = 0;
                while start.elapsed() < duration {
                    let t = Instant::now();
                    call(task, i).await;
                    lat.push(t.elapsed().as_secs_f64() * 1e3);
                    i += 1;
                }
                lat
            })
        })
        .collect();
    let mut lat = Vec::new();
    for t in tasks {
        lat.extend(t.await.unwrap());
    }
    let secs = start.elapsed().as_secs_f64();
    lat.sort_by(f64::total_cmp);
    Run { calls: lat.len(), secs, p50: percentile(&lat, 0.5), p99: percentile(&lat, 0.99) }
}

/// Walkers on sessions `{prefix}-{task}` (made first), every call through
/// `channels` with the affinity header.
async fn walk(channels: &[Channel], prefix: &str, k: usize, duration: Duration) -> Run {
    let mut c = SessionServiceClient::new(channels[0].clone());
    for s in 0..k {
        let id = format!("{prefix}-{s}");
        c.create_session(about_session(&id, create(&id))).await.expect("create");
    }
    let (chans, prefix) = (channels.to_vec(), prefix.to_string());
    drive(k, duration, move |task, i| {
        let mut c = SessionServiceClient::new(chans[task % chans.len()].clone());
        let id = format!("{prefix}-{task}");
        async move {
            c.localize(about_session(&id, step_request(&id, task, i))).await.expect("localize");
        }
    })
    .await
}

fn line(name: &str, k: usize, r: &Run, cpu: &[(&str, f64)]) {
    let per_call: Vec<String> =
        cpu.iter().map(|(who, s)| format!("{who} {:.0} µs", s * 1e6 / r.calls.max(1) as f64)).collect();
    println!(
        "{name:<22} K={k:<3} {:>7.0} calls/s  p50 {:>6.2} ms  p99 {:>6.2} ms  CPU per call: {}",
        r.calls as f64 / r.secs,
        r.p50,
        r.p99,
        per_call.join(", ")
    );
}

/// What the projection-lag phase measured.
struct Lag {
    /// Steps answered to the walkers.
    steps: u64,
    /// Sampled lags, ms, sorted.
    lags: Vec<f64>,
    /// The projector's CPU seconds over the phase.
    projector_cpu: f64,
}

/// A walker's last answered step and when it was answered.
type Acked = Option<(u64, Instant)>;

/// `k` walkers through the router on sessions `lag-{task}` for `duration`;
/// beside them a sampler takes the walkers in turn, and for each one's last
/// answered step polls the projector's GetSession (every 2 ms) until it
/// shows that step: the lag is from the walker's answer to that moment
/// (the poll's own period included, so it is an upper bound within 2 ms).
async fn projection_lag(channels: &[Channel], projector: String, k: usize, duration: Duration, p: &Server) -> Lag {
    let mut c = SessionServiceClient::new(channels[0].clone());
    for s in 0..k {
        let id = format!("lag-{s}");
        c.create_session(about_session(&id, create(&id))).await.expect("create");
    }
    let acked: Arc<Vec<Mutex<Acked>>> = Arc::new((0..k).map(|_| Mutex::new(None)).collect());
    let cpu_before = p.cpu_seconds();
    let start = Instant::now();
    let walkers: Vec<_> = (0..k)
        .map(|task| {
            let (chan, acked) = (channels[task % channels.len()].clone(), acked.clone());
            tokio::spawn(async move {
                let mut c = SessionServiceClient::new(chan);
                let id = format!("lag-{task}");
                let mut i = 0;
                while start.elapsed() < duration {
                    let r = c.localize(about_session(&id, step_request(&id, task, i))).await.expect("localize");
                    *acked[task].lock().unwrap() = Some((r.into_inner().step, Instant::now()));
                    i += 1;
                }
                i as u64
            })
        })
        .collect();
    let mut on_projector = SessionServiceClient::new(channel(projector).await);
    let mut lags = Vec::new();
    let mut task = 0;
    while start.elapsed() < duration {
        task = (task + 1) % k;
        let Some((step, at)) = *acked[task].lock().unwrap() else {
            tokio::time::sleep(Duration::from_millis(2)).await;
            continue;
        };
        let id = format!("lag-{task}");
        loop {
            let seen = match on_projector.get_session(pb::GetSessionRequest { session_id: id.clone() }).await {
                Ok(r) => r.into_inner().session.map_or(0, |s| s.steps),
                Err(e) if e.code() == tonic::Code::NotFound => 0,
                Err(e) => panic!("the projector's GetSession {id}: {e}"),
            };
            if seen >= step {
                lags.push(at.elapsed().as_secs_f64() * 1e3);
                break;
            }
            assert!(at.elapsed() < Duration::from_secs(30), "the projector is 30 s behind on {id}");
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    }
    let mut steps = 0;
    for w in walkers {
        steps += w.await.unwrap();
    }
    lags.sort_by(f64::total_cmp);
    assert!(!lags.is_empty(), "no lag was sampled");
    Lag { steps, lags, projector_cpu: p.cpu_seconds() - cpu_before }
}

/// The ids of the sessions a localizer holds.
async fn held(url: String) -> BTreeSet<String> {
    let mut c = SessionServiceClient::new(channel(url).await);
    let r = c.list_sessions(pb::ListSessionsRequest { page_size: 1000, ..Default::default() }).await.unwrap();
    r.into_inner().sessions.into_iter().map(|s| s.id).collect()
}

fn main() {
    let sizes = if std::env::args().any(|a| a == "--bench") {
        Sizes {
            ks: vec![16, 64],
            duration: Duration::from_secs(10),
            leader_k: 16,
            leader_kills: std::env::var("SEMMAP_CLUSTER_KILLS").ok().and_then(|v| v.parse().ok()).unwrap_or(5),
            before_kill: Duration::from_secs(3),
            after_kill: Duration::from_secs(12),
            places: 1000,
        }
    } else {
        Sizes {
            ks: vec![2],
            duration: Duration::from_millis(500),
            leader_k: 2,
            leader_kills: 1,
            before_kill: Duration::from_millis(500),
            after_kill: Duration::from_secs(8),
            places: 30,
        }
    };
    let dir = tempfile::tempdir().unwrap();
    let mut cluster = NatsCluster::start(&dir.path().join("nats")).expect("a three-node NATS cluster starts");
    let mut localizers = vec![localizer(&dir.path().join("a"), &cluster), localizer(&dir.path().join("b"), &cluster)];
    let backends: Vec<String> = localizers.iter().map(|l| l.addr().to_string()).collect();
    let router = Router::start(&dir.path().join("router"), &backends).expect("haproxy starts");
    let embedded = semmap_testkit::serve!(&dir.path().join("embedded"))
        .args(["--durability", "fsync"])
        .log_level("warn")
        .start()
        .expect("the embedded server starts");
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    rt.block_on(async {
        let mut routed = Vec::new();
        let mut direct = Vec::new();
        for _ in 0..4 {
            routed.push(channel(router.url()).await);
            direct.push(channel(embedded.url()).await);
        }
        let cpu = |localizers: &[Server]| -> [f64; 3] {
            [localizers.iter().map(Server::cpu_seconds).sum(), cluster.cpu_seconds(), router.cpu_seconds()]
        };

        println!("== throughput (NATS R3 sync_interval always, 2 localizers behind HAProxy; embedded fsync beside)");
        for &k in &sizes.ks {
            let before = cpu(&localizers);
            let r = walk(&routed, &format!("t{k}"), k, sizes.duration).await;
            let after = cpu(&localizers);
            let d: Vec<f64> = (0..3).map(|i| after[i] - before[i]).collect();
            line("Localize via router", k, &r, &[("localizers", d[0]), ("NATS", d[1]), ("HAProxy", d[2])]);
            let localizer_per_step = d[0] / r.calls.max(1) as f64;

            let before = cpu(&localizers);
            let chans = routed.clone();
            let h = drive(k, sizes.duration, move |task, _| {
                let mut c = HealthClient::new(chans[task % chans.len()].clone());
                async move {
                    c.check(HealthCheckRequest { service: String::new() }).await.expect("health");
                }
            })
            .await;
            let after = cpu(&localizers);
            let hd: Vec<f64> = (0..3).map(|i| after[i] - before[i]).collect();
            line("Health via router", k, &h, &[("localizers", hd[0]), ("HAProxy", hd[2])]);
            let health_per_call = hd[0] / h.calls.max(1) as f64;

            let before = embedded.cpu_seconds();
            let e = walk(&direct, &format!("e{k}"), k, sizes.duration).await;
            let ed = embedded.cpu_seconds() - before;
            line("Localize embedded", k, &e, &[("server", ed)]);
            println!(
                "{:<22} K={k:<3} localizer CPU per committed step {:.1}x the health check's through the router, \
                 {:.1}x the embedded server's; {:.0}% of the embedded server's steps/s",
                "",
                localizer_per_step / health_per_call.max(1e-12),
                localizer_per_step / (ed / e.calls.max(1) as f64).max(1e-12),
                100.0 * (r.calls as f64 / r.secs) / (e.calls as f64 / e.secs).max(1e-12)
            );
        }

        println!("== projection lag: a projector beside, {} walkers through the router", sizes.leader_k);
        let projector = semmap_testkit::serve!(&dir.path().join("projector"))
            .projector()
            .args(["--cluster", &cluster.urls()])
            .log_level("warn")
            .start()
            .expect("the projector starts");
        let lag = projection_lag(&routed, projector.url(), sizes.leader_k, sizes.duration, &projector).await;
        println!(
            "{:<22} K={:<3} {} steps answered, {} sampled: lag p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms; projector \
             CPU {:.0} µs per step",
            "projector",
            sizes.leader_k,
            lag.steps,
            lag.lags.len(),
            percentile(&lag.lags, 0.5),
            percentile(&lag.lags, 0.99),
            lag.lags.last().copied().unwrap_or(0.0),
            lag.projector_cpu * 1e6 / lag.steps.max(1) as f64
        );
        drop(projector);

        println!("== leader loss: the step log's stream leader SIGKILLed under {} walkers", sizes.leader_k);
        let k = sizes.leader_k;
        let mut c = SessionServiceClient::new(routed[0].clone());
        for s in 0..k {
            let id = format!("ll-{s}");
            c.create_session(about_session(&id, create(&id))).await.expect("create");
        }
        // Each walker's answer times, and its last answered step.
        let answers = Arc::new(Mutex::new(vec![Vec::<Instant>::new(); k]));
        let last_step = Arc::new(Mutex::new(vec![0u64; k]));
        let errors = Arc::new(Mutex::new(std::collections::BTreeMap::<String, usize>::new()));
        let start = Instant::now();
        let cycle = sizes.before_kill + sizes.after_kill;
        let end = start + cycle * sizes.leader_kills as u32;
        let tasks: Vec<_> = (0..k)
            .map(|task| {
                let (answers, last_step, errors) = (answers.clone(), last_step.clone(), errors.clone());
                let mut c = SessionServiceClient::new(routed[task % routed.len()].clone());
                tokio::spawn(async move {
                    let id = format!("ll-{task}");
                    let mut i = 0;
                    while Instant::now() < end {
                        match c.localize(about_session(&id, step_request(&id, task, i))).await {
                            Ok(r) => {
                                answers.lock().unwrap()[task].push(Instant::now());
                                last_step.lock().unwrap()[task] = r.into_inner().step;
                                i += 1;
                            }
                            // Not answered: the step may or may not be in
                            // the log; the walker says it again.
                            Err(e) => {
                                let what: String = format!("{:?}: {}", e.code(), e.message()).chars().take(160).collect();
                                *errors.lock().unwrap().entry(what).or_default() += 1;
                                tokio::time::sleep(Duration::from_millis(20)).await;
                            }
                        }
                    }
                })
            })
            .collect();
        // Each cycle: walk, SIGKILL the stream's leader, walk on, restart
        // the node (it catches up from the others) in time for the next.
        let mut kills = Vec::new();
        for c in 0..sizes.leader_kills {
            tokio::time::sleep_until((start + cycle * c as u32 + sizes.before_kill).into()).await;
            // Asked again for a while: a node's monitoring endpoint once
            // answered without the stream's leader (a run here, just after
            // the projection phase).
            let asked = Instant::now();
            let leader = loop {
                if let Some(l) = cluster.stream_leader("SEMMAP_P0") {
                    break l;
                }
                assert!(asked.elapsed() < Duration::from_secs(15), "the step log's stream has no leader for 15 s");
                tokio::time::sleep(Duration::from_millis(100)).await;
            };
            kills.push((leader, Instant::now()));
            cluster.kill(leader);
            tokio::time::sleep_until((start + cycle * (c + 1) as u32 - Duration::from_secs(1).min(sizes.after_kill / 4)).into())
                .await;
            cluster.restart(leader).expect("the killed node restarts");
        }
        for t in tasks {
            t.await.unwrap();
        }
        cluster.wait_healthy(Duration::from_secs(30)).expect("the cluster is healthy again");
        // A cycle's unavailability for a walker: the longest it waited for
        // an answer between the kill and the node's restart (from the kill
        // to its first answer after it, or between two answers).
        let per_walker: Vec<Vec<Instant>> = answers.lock().unwrap().clone();
        let answered: usize = per_walker.iter().map(Vec::len).sum();
        let mut worst = Vec::new();
        for &(leader, at) in &kills {
            let until = at + sizes.after_kill - Duration::from_secs(1).min(sizes.after_kill / 4);
            let waits: Vec<f64> = per_walker
                .iter()
                .map(|times| {
                    let mut marks = vec![at];
                    marks.extend(times.iter().copied().filter(|t| *t > at && *t < until));
                    if marks.len() == 1 {
                        // No answer in the whole window: it was all a wait.
                        marks.push(until);
                    }
                    marks.windows(2).map(|w| w[1].duration_since(w[0]).as_secs_f64() * 1e3).fold(0.0, f64::max)
                })
                .collect();
            let mut sorted = waits.clone();
            sorted.sort_by(f64::total_cmp);
            println!(
                "kill of n{} (the stream's leader): a walker's longest wait for an answer: median {:.0} ms, max {:.0} ms",
                leader + 1,
                percentile(&sorted, 0.5),
                sorted.last().copied().unwrap_or(f64::NAN)
            );
            worst.push(sorted.last().copied().unwrap_or(f64::NAN));
        }
        // A fresh localizer reads each session from the log.
        let fresh = localizer(&dir.path().join("fresh"), &cluster);
        let mut f = SessionServiceClient::new(channel(fresh.url()).await);
        let mut lost = 0u64;
        let last_steps = last_step.lock().unwrap().clone();
        for (s, &last) in last_steps.iter().enumerate() {
            let id = format!("ll-{s}");
            let info = f.get_session(pb::GetSessionRequest { session_id: id.clone() }).await.expect("the session");
            let steps = info.into_inner().session.expect("a session").steps;
            lost += last.saturating_sub(steps);
        }
        worst.sort_by(f64::total_cmp);
        println!(
            "{} leader kills: unavailability (a walker's longest wait) median {:.0} ms, max {:.0} ms; {answered} \
             steps answered, {} calls failed and were said again; acknowledged steps lost: {lost}",
            kills.len(),
            percentile(&worst, 0.5),
            worst.last().copied().unwrap_or(f64::NAN),
            errors.lock().unwrap().values().sum::<usize>()
        );
        for (what, n) in errors.lock().unwrap().iter() {
            println!("  {n:>6} × {what}");
        }
        assert_eq!(lost, 0, "an acknowledged step is missing from the log");
        drop(fresh);

        println!("== replica loss: the localizer holding a {}-place session SIGKILLed", sizes.places);
        let id = "big";
        c.create_session(about_session(id, create(id))).await.expect("create");
        // Due east, 80 m a step: nothing mapped is ever predicted, so every
        // step is a new place.
        let step = |i: usize| pb::LocalizeRequest {
            session_id: id.into(),
            odometry: Some(pb::Odometry {
                motion: Some(pb::odometry::Motion::Legs(pb::Legs {
                    legs: if i == 0 {
                        vec![]
                    } else {
                        vec![pb::Leg { heading_rad: 0.0, distance_m: 80.0, ..Default::default() }]
                    },
                })),
            }),
            labels: vec![["bakery", "church", "pharmacy", "school"][i % 4].into()],
        };
        for i in 0..sizes.places {
            c.localize(about_session(id, step(i))).await.expect("localize");
        }
        let t = Instant::now();
        let warm = c.localize(about_session(id, step(sizes.places))).await.expect("localize").into_inner();
        let warm_ms = t.elapsed().as_secs_f64() * 1e3;
        let holder = if held(localizers[0].url()).await.contains(id) { 0 } else { 1 };
        let killed_at = Instant::now();
        localizers[holder].kill();
        let mut failed = Vec::new();
        let moved = loop {
            let t = Instant::now();
            match c.localize(about_session(id, step(sizes.places + 1))).await {
                Ok(r) => break r.into_inner(),
                Err(e) => {
                    failed.push(format!("{:?} after {:.0} ms", e.code(), t.elapsed().as_secs_f64() * 1e3));
                    assert!(killed_at.elapsed() < Duration::from_secs(30), "no answer 30 s after the kill: {e}");
                    tokio::time::sleep(Duration::from_millis(10)).await;
                }
            }
        };
        let first_ms = killed_at.elapsed().as_secs_f64() * 1e3;
        assert_eq!(moved.step, warm.step + 1, "the moved session goes on from its last step");
        let places = SessionServiceClient::new(routed[1].clone())
            .get_session(about_session(id, pb::GetSessionRequest { session_id: id.into() }))
            .await
            .expect("the session")
            .into_inner()
            .session
            .expect("a session")
            .place_count;
        println!(
            "{places} places, {} steps: first answer {first_ms:.0} ms after the kill, from the other localizer \
             (a step on the warm localizer before: {warm_ms:.1} ms); calls failed before it: {}",
            moved.step,
            if failed.is_empty() { "none".to_string() } else { failed.join(", ") }
        );
    });
}

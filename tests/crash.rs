//! Crash test: the real `semmap serve` binary, many concurrent sessions
//! walking deterministic walks through Localize, SIGKILL at random (seeded)
//! moments, restart on the same data dir. After every restart:
//!
//! * (a) every answered step is in the store: `GetSession.steps` ≥ answered,
//!   and `GetMap` holds that many steps;
//! * (b) a step in flight at the kill is all there or not at all: steps ==
//!   answered or answered + 1, and the map agrees (Σ visits == steps,
//!   Σ transition counts == steps − 1, and the whole map equals the
//!   uninterrupted reference run's map after that many steps);
//! * (c) every session continues correctly: each session resumes its walk
//!   from the stored step count, and every answer of the crash run (before
//!   and after restarts) equals the answer an uninterrupted reference run
//!   (separate data dir, no kills) gives for the same step.
//!
//! The harness is shared with `benches/crash.rs` (the long run).

pub mod harness {
    use std::collections::BTreeMap;
    use std::path::{Path, PathBuf};
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::time::{Duration, Instant};

    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use semmap_grpc::pb;
    use semmap_grpc::pb::session_service_client::SessionServiceClient;
    use tonic::transport::Channel;

    /// What a crash run does.
    #[derive(Clone, Debug)]
    pub struct Config {
        /// Concurrent sessions, one client task each.
        pub sessions: usize,
        /// Kill/restart cycles.
        pub cycles: usize,
        /// The kill comes this long (uniform, ms) after the clients start.
        pub kill_after_ms: (u64, u64),
        /// Seed of the kill moments.
        pub seed: u64,
        /// Steps every session takes after the last restart (no kill).
        pub tail_steps: usize,
        /// Upper bound of steps per session per cycle.
        pub max_steps_per_cycle: usize,
    }

    /// What a crash run measured.
    #[derive(Clone, Debug, Default)]
    pub struct Figures {
        /// Kill/restart cycles done.
        pub cycles: usize,
        /// Localize calls answered (all cycles, tail included).
        pub answered: u64,
        /// Steps found in the store after the last restart (all sessions).
        pub recovered: u64,
        /// Steps in flight at a kill found committed after the restart.
        pub inflight_committed: u64,
        /// Steps in flight at a kill not found after the restart.
        pub inflight_absent: u64,
        /// Answers compared with the reference run.
        pub answers_compared: u64,
        /// Maps compared with the reference run.
        pub maps_compared: u64,
        /// Per restart: spawn to "listening on" line, ms.
        pub listen_ms: Vec<f64>,
        /// Per restart: spawn to the first answered RPC, ms.
        pub ready_ms: Vec<f64>,
        /// Wall time of the crash run (without the reference run), s.
        pub crash_run_s: f64,
        /// Wall time of the reference run, s.
        pub reference_run_s: f64,
    }

    const WORDS: [&str; 8] = ["bakery", "church", "pharmacy", "pizzeria", "bus stop", "fountain", "school", "cinema"];

    /// Session `k`'s id.
    pub fn session_id(k: usize) -> String {
        format!("crash-{k:03}")
    }

    /// Step `i` (0-based) of session `k`'s deterministic walk: a 10×10
    /// lattice of places 60 m apart, each with a fixed label (as
    /// benches/load.rs walks).
    pub fn step_request(k: usize, i: usize) -> pb::LocalizeRequest {
        let at = |n: usize| {
            let cell = (n * 7 + k * 13) % 100;
            ((cell % 10) as f64 * 60.0, (cell / 10) as f64 * 60.0, WORDS[(cell * 5) % WORDS.len()])
        };
        let (x0, y0, _) = at(i);
        let (x1, y1, word) = at(i + 1);
        let legs = [
            (if x1 >= x0 { 0.0 } else { std::f64::consts::PI }, (x1 - x0).abs()),
            (std::f64::consts::FRAC_PI_2 * (y1 - y0).signum(), (y1 - y0).abs()),
        ];
        pb::LocalizeRequest {
            session_id: session_id(k),
            odometry: Some(pb::Odometry {
                motion: Some(pb::odometry::Motion::Legs(pb::Legs {
                    legs: legs
                        .iter()
                        .map(|&(h, d)| pb::Leg { heading_rad: h, distance_m: d, ..Default::default() })
                        .collect(),
                })),
            }),
            labels: vec![word.into()],
        }
    }

    /// A `semmap serve` process on 127.0.0.1:0.
    pub type ServerProcess = semmap_testkit::Server;

    /// Start the binary on `data_dir`, its stderr appended to `log`; panics
    /// with the log if it does not start.
    pub fn start_server(data_dir: &Path, log: &Path) -> ServerProcess {
        semmap_testkit::serve!(data_dir).log_level("warn").stderr_to(log).start().unwrap_or_else(|e| {
            panic!(
                "semmap serve did not start on {} ({e}); its log:\n{}",
                data_dir.display(),
                std::fs::read_to_string(log).unwrap_or_default()
            )
        })
    }

    /// `n` channels (HTTP/2 connections) to a server.
    pub async fn channels(server: &ServerProcess, n: usize) -> Vec<Channel> {
        let mut out = Vec::new();
        for _ in 0..n {
            let ch = Channel::from_shared(server.url())
                .unwrap()
                .connect_timeout(Duration::from_secs(10))
                .connect()
                .await
                .expect("connect");
            out.push(ch);
        }
        out
    }

    const CALL_TIMEOUT: Duration = Duration::from_secs(30);

    async fn call<T>(f: impl std::future::Future<Output = Result<tonic::Response<T>, tonic::Status>>) -> T {
        tokio::time::timeout(CALL_TIMEOUT, f).await.expect("call timed out").expect("call failed").into_inner()
    }

    /// An answer without its commit token, which names the step's place in
    /// the log: the reference server's log holds other records than the
    /// crashed one's, the answers must be equal otherwise.
    fn without_token(mut r: pb::LocalizeResponse) -> pb::LocalizeResponse {
        assert!(!r.commit_token.is_empty(), "step {} has no commit token", r.step);
        r.commit_token.clear();
        r
    }

    /// One session's progress through a cycle.
    struct Run {
        answers: Vec<pb::LocalizeResponse>,
        in_flight: bool,
        failure: Option<String>,
    }

    /// Walk session `k` from step `from` until the server dies (or `max`
    /// steps). Errors are expected only once `killed` is set.
    async fn walk(
        mut c: SessionServiceClient<Channel>,
        k: usize,
        from: usize,
        max: usize,
        killed: Arc<AtomicBool>,
    ) -> Run {
        let mut run = Run { answers: Vec::new(), in_flight: false, failure: None };
        for i in from..from + max {
            match tokio::time::timeout(CALL_TIMEOUT, c.localize(step_request(k, i))).await {
                Ok(Ok(r)) => {
                    let r = without_token(r.into_inner());
                    if r.step != i as u64 + 1 {
                        run.failure = Some(format!("{}: step {} answered as step {}", session_id(k), i + 1, r.step));
                        return run;
                    }
                    run.answers.push(r);
                }
                Ok(Err(status)) => {
                    run.in_flight = true;
                    if !killed.load(Ordering::SeqCst) {
                        run.failure =
                            Some(format!("{}: step {} failed before the kill: {status:?}", session_id(k), i + 1));
                    }
                    return run;
                }
                Err(_) => {
                    run.in_flight = true;
                    run.failure = Some(format!("{}: step {} hung for {CALL_TIMEOUT:?}", session_id(k), i + 1));
                    return run;
                }
            }
        }
        run
    }

    /// Per session: steps answered (= the step number of the last answer)
    /// and whether a call was outstanding at the kill.
    #[derive(Clone, Copy, Default)]
    struct Progress {
        answered: u64,
        in_flight: bool,
    }

    /// Check (a) and (b) on a restarted server; returns the stored steps
    /// per session, and records the maps for the reference comparison.
    async fn verify(
        c: &mut SessionServiceClient<Channel>,
        progress: &[Progress],
        maps: &mut BTreeMap<(usize, u64), pb::GetMapResponse>,
        figures: &mut Figures,
    ) -> Vec<u64> {
        let list = call(c.list_sessions(pb::ListSessionsRequest { page_size: 1000, page_token: String::new() })).await;
        assert_eq!(list.sessions.len(), progress.len(), "sessions after the restart");
        let mut stored = Vec::new();
        for (k, p) in progress.iter().enumerate() {
            let id = session_id(k);
            let info = call(c.get_session(pb::GetSessionRequest { session_id: id.clone() })).await.session.unwrap();
            let s = info.steps;
            assert!(s >= p.answered, "{id}: {} steps answered but only {s} in the store", p.answered);
            assert!(
                s == p.answered || (p.in_flight && s == p.answered + 1),
                "{id}: {} answered (in flight: {}), but {s} steps in the store",
                p.answered,
                p.in_flight
            );
            if p.in_flight {
                if s > p.answered {
                    figures.inflight_committed += 1;
                } else {
                    figures.inflight_absent += 1;
                }
            }
            let map = call(c.get_map(pb::GetMapRequest { session_id: id.clone() })).await;
            assert_eq!(map.steps, s, "{id}: GetMap steps");
            assert_eq!(map.places.len() as u32, info.place_count, "{id}: place count");
            let visits: u64 = map.places.iter().map(|p| u64::from(p.visits)).sum();
            assert_eq!(visits, s, "{id}: Σ visits of places != steps");
            let walked: u64 = map.transitions.iter().map(|t| u64::from(t.count)).sum();
            assert_eq!(walked, s.saturating_sub(1), "{id}: Σ transition counts != steps - 1");
            assert_eq!(map.current_place_id == 0, s == 0, "{id}: current place {}", map.current_place_id);
            if s > 0 {
                let belief: f64 = map.places.iter().map(|p| p.belief).sum();
                assert!((belief - 1.0).abs() < 1e-6, "{id}: belief sums to {belief}");
            }
            maps.insert((k, s), map);
            stored.push(s);
        }
        stored
    }

    async fn first_answer(server: &ServerProcess, c: &mut SessionServiceClient<Channel>) -> f64 {
        let _ = call(c.list_sessions(pb::ListSessionsRequest { page_size: 1, page_token: String::new() })).await;
        server.spawned().elapsed().as_secs_f64() * 1e3
    }

    /// The uninterrupted run: every session walked to `lengths[k]` steps on
    /// a fresh data dir; the answers, and the maps after the steps asked for.
    async fn reference(
        server: &ServerProcess,
        lengths: &[usize],
        snapshots: &BTreeMap<usize, Vec<u64>>,
    ) -> (Vec<Vec<pb::LocalizeResponse>>, BTreeMap<(usize, u64), pb::GetMapResponse>) {
        let chans = channels(server, 4).await;
        let mut tasks = Vec::new();
        for (k, &len) in lengths.iter().enumerate() {
            let mut c = SessionServiceClient::new(chans[k % chans.len()].clone());
            let at: Vec<u64> = snapshots.get(&k).cloned().unwrap_or_default();
            tasks.push(tokio::spawn(async move {
                call(c.create_session(pb::CreateSessionRequest {
                    ontology: "urban".into(),
                    session_id: session_id(k),
                    ..Default::default()
                }))
                .await;
                let mut answers = Vec::with_capacity(len);
                let mut maps = BTreeMap::new();
                for i in 0..=len {
                    if at.contains(&(i as u64)) {
                        maps.insert(
                            (k, i as u64),
                            call(c.get_map(pb::GetMapRequest { session_id: session_id(k) })).await,
                        );
                    }
                    if i < len {
                        answers.push(without_token(call(c.localize(step_request(k, i))).await));
                    }
                }
                (answers, maps)
            }));
        }
        let mut answers = Vec::new();
        let mut maps = BTreeMap::new();
        for t in tasks {
            let (a, m) = t.await.unwrap();
            answers.push(a);
            maps.extend(m);
        }
        (answers, maps)
    }

    /// Run the crash test; panics on the first violation.
    pub fn run(cfg: &Config) -> Figures {
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(4).enable_all().build().unwrap();
        rt.block_on(run_async(cfg))
    }

    async fn run_async(cfg: &Config) -> Figures {
        let tmp = tempfile::tempdir().unwrap();
        let data: PathBuf = tmp.path().join("crash-data");
        let log = tmp.path().join("server.log");
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let mut figures = Figures::default();
        let mut progress = vec![Progress::default(); cfg.sessions];
        let mut answers: Vec<Vec<pb::LocalizeResponse>> = vec![Vec::new(); cfg.sessions];
        let mut maps = BTreeMap::new();
        let started = Instant::now();

        let mut server = start_server(&data, &log);
        {
            let mut c = SessionServiceClient::new(channels(&server, 1).await.remove(0));
            for k in 0..cfg.sessions {
                call(c.create_session(pb::CreateSessionRequest {
                    ontology: "urban".into(),
                    session_id: session_id(k),
                    ..Default::default()
                }))
                .await;
            }
        }
        for cycle in 0..=cfg.cycles {
            let chans = channels(&server, 4).await;
            let mut c = SessionServiceClient::new(chans[0].clone());
            if cycle > 0 {
                figures.ready_ms.push(first_answer(&server, &mut c).await);
                figures.listen_ms.push(server.listen_time().as_secs_f64() * 1e3);
                let stored = verify(&mut c, &progress, &mut maps, &mut figures).await;
                for (p, s) in progress.iter_mut().zip(stored) {
                    *p = Progress { answered: s, in_flight: false };
                }
            }
            let last = cycle == cfg.cycles;
            let killed = Arc::new(AtomicBool::new(false));
            let max = if last { cfg.tail_steps } else { cfg.max_steps_per_cycle };
            let mut tasks = Vec::new();
            for (k, p) in progress.iter().enumerate() {
                let c = SessionServiceClient::new(chans[k % chans.len()].clone());
                tasks.push(tokio::spawn(walk(c, k, p.answered as usize, max, killed.clone())));
            }
            if !last {
                let wait = rng.random_range(cfg.kill_after_ms.0..=cfg.kill_after_ms.1);
                tokio::time::sleep(Duration::from_millis(wait)).await;
                killed.store(true, Ordering::SeqCst);
                server.kill();
            }
            for (k, t) in tasks.into_iter().enumerate() {
                let run = tokio::time::timeout(CALL_TIMEOUT * 2, t).await.expect("client task hung").unwrap();
                if let Some(f) = run.failure {
                    panic!("cycle {cycle}: {f}\nserver log:\n{}", std::fs::read_to_string(&log).unwrap_or_default());
                }
                figures.answered += run.answers.len() as u64;
                progress[k].answered += run.answers.len() as u64;
                progress[k].in_flight = run.in_flight;
                answers[k].extend(run.answers);
            }
            if last {
                assert!(progress.iter().all(|p| !p.in_flight), "a call failed after the last restart");
                let stored = verify(&mut c, &progress, &mut maps, &mut figures).await;
                figures.recovered = stored.iter().sum();
            } else {
                drop(chans);
                drop(c);
                figures.cycles += 1;
                server = start_server(&data, &log);
            }
        }
        drop(server);
        figures.crash_run_s = started.elapsed().as_secs_f64();

        // The uninterrupted reference on its own data dir.
        let started = Instant::now();
        let lengths: Vec<usize> = (0..cfg.sessions)
            .map(|k| {
                let a = answers[k].last().map_or(0, |r| r.step);
                let m = maps.keys().filter(|(s, _)| *s == k).map(|&(_, n)| n).max().unwrap_or(0);
                a.max(m) as usize
            })
            .collect();
        let mut snapshots: BTreeMap<usize, Vec<u64>> = BTreeMap::new();
        for &(k, n) in maps.keys() {
            snapshots.entry(k).or_default().push(n);
        }
        let ref_server = start_server(&tmp.path().join("reference-data"), &tmp.path().join("reference.log"));
        let (ref_answers, ref_maps) = reference(&ref_server, &lengths, &snapshots).await;
        drop(ref_server);
        figures.reference_run_s = started.elapsed().as_secs_f64();
        for (k, got) in answers.iter().enumerate() {
            for r in got {
                let want = &ref_answers[k][r.step as usize - 1];
                assert_eq!(
                    r,
                    want,
                    "{} step {}: the crash run answered differently from the reference",
                    session_id(k),
                    r.step
                );
                figures.answers_compared += 1;
            }
        }
        for (key, m) in &maps {
            assert_eq!(
                Some(m),
                ref_maps.get(key),
                "{} after {} steps: the map differs from the reference",
                session_id(key.0),
                key.1
            );
            figures.maps_compared += 1;
        }
        figures
    }

    fn stats(v: &[f64]) -> String {
        if v.is_empty() {
            return "-".into();
        }
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        format!("min {:.0} / median {:.0} / max {:.0} ms", s[0], s[s.len() / 2], s[s.len() - 1])
    }

    /// Print the figures, one per line.
    pub fn print(cfg: &Config, f: &Figures) {
        println!("crash run: {} sessions, seed {}, kill after {:?} ms", cfg.sessions, cfg.seed, cfg.kill_after_ms);
        println!("cycles (SIGKILL + restart)      {}", f.cycles);
        println!("steps answered                   {}", f.answered);
        println!("steps in the store at the end    {} (none answered was lost)", f.recovered);
        println!("in-flight steps found committed  {}", f.inflight_committed);
        println!("in-flight steps found absent     {}", f.inflight_absent);
        println!("answers equal to the reference   {}", f.answers_compared);
        println!("maps equal to the reference      {}", f.maps_compared);
        println!("restart: spawn to listening      {}", stats(&f.listen_ms));
        println!("restart: spawn to first answer   {}", stats(&f.ready_ms));
        println!("crash run {:.1} s, reference run {:.1} s", f.crash_run_s, f.reference_run_s);
    }
}

/// The seed: `SEMMAP_CRASH_SEED` or a fixed one.
pub fn seed() -> u64 {
    std::env::var("SEMMAP_CRASH_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(6)
}

#[test]
fn sigkill_at_random_moments_loses_no_answered_step() {
    let cfg = harness::Config {
        sessions: 16,
        cycles: 3,
        kill_after_ms: (300, 1200),
        seed: seed(),
        tail_steps: 5,
        max_steps_per_cycle: 5_000,
    };
    let f = harness::run(&cfg);
    harness::print(&cfg, &f);
    assert_eq!(f.cycles, 3);
    assert!(f.answered > 0);
    assert_eq!(f.recovered, f.answered + f.inflight_committed);
}

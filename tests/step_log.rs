//! The step log and the session graphs, through the real `semmap serve`:
//! a caller reads its own steps from SPARQL and RDF exports under
//! concurrent walks (the graphs are made on demand, cached between steps),
//! a restart replays the log, `--durability` is checked, and a record that
//! does not replay as it was taken quarantines its session.

use std::time::Duration;

use semmap_grpc::pb;
use semmap_grpc::pb::query_service_client::QueryServiceClient;
use semmap_grpc::pb::session_service_client::SessionServiceClient;
use semmap_testkit::Server;
use tonic::transport::Channel;

struct Clients {
    session: SessionServiceClient<Channel>,
    query: QueryServiceClient<Channel>,
}

async fn clients(server: &Server) -> Clients {
    let ch = Channel::from_shared(server.url()).unwrap().connect().await.unwrap();
    Clients { session: SessionServiceClient::new(ch.clone()), query: QueryServiceClient::new(ch) }
}

fn start(data: &std::path::Path, args: &[&str]) -> Server {
    semmap_testkit::serve!(data).args(args.iter().copied()).capture_stderr().start().expect("semmap serve starts")
}

fn stop(mut server: Server) {
    let _ = server.terminate(Duration::from_secs(60));
    std::thread::sleep(Duration::from_millis(100));
    let text = server.stderr();
    assert!(!text.contains("panicked"), "the server panicked:\n{text}");
}

/// Step `i` of session `k`'s walk: a loop of 5 places walked again and
/// again (so steps both create places and come back to them).
fn step(id: &str, k: usize, i: usize) -> pb::LocalizeRequest {
    let words = ["bakery", "church", "pharmacy", "pizzeria", "fountain"];
    let heading = (i % 5) as f64 * std::f64::consts::TAU / 5.0 + 0.1 * k as f64;
    let legs =
        if i == 0 { vec![] } else { vec![pb::Leg { heading_rad: heading, distance_m: 60.0, ..Default::default() }] };
    pb::LocalizeRequest {
        session_id: id.into(),
        odometry: Some(pb::Odometry { motion: Some(pb::odometry::Motion::Legs(pb::Legs { legs })) }),
        labels: vec![words[(i + k) % words.len()].into()],
    }
}

async fn create(c: &mut Clients, id: &str) {
    let req = pb::CreateSessionRequest { ontology: "urban".into(), session_id: id.into(), ..Default::default() };
    c.session.create_session(req).await.unwrap();
}

/// A SELECT's CSV body.
async fn select_csv(c: &mut Clients, q: &str, session: &str) -> String {
    let mut stream = c
        .query
        .query(pb::QueryRequest {
            query: q.into(),
            sessions: vec![session.into()],
            ontologies: vec![],
            format: pb::ResultFormat::Csv as i32,
            timeout_ms: 0,
            row_limit: 0,
            commit_tokens: Vec::new(),
        })
        .await
        .unwrap()
        .into_inner();
    let mut data = Vec::new();
    while let Some(chunk) = stream.message().await.unwrap() {
        data.extend(chunk.data);
    }
    String::from_utf8(data).unwrap()
}

const STEPS_AND_VISITS: &str = "PREFIX smm: <https://w3id.org/semmap/vocab#>
SELECT ?steps (SUM(?v) AS ?visits) (COUNT(?p) AS ?places) WHERE {
  ?s a smm:Session ; smm:steps ?steps . ?p a smm:Place ; smm:inSession ?s ; smm:visits ?v .
} GROUP BY ?steps";

/// Every answered step is visible to the caller's next query and export,
/// while other sessions walk at the same time.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_caller_reads_its_own_steps_from_sparql_and_exports_under_concurrent_walks() {
    let dir = tempfile::tempdir().unwrap();
    let server = start(&dir.path().join("data"), &[]);
    let mut walkers = Vec::new();
    for k in 0..6 {
        let mut c = clients(&server).await;
        walkers.push(tokio::spawn(async move {
            let id = format!("ryw-{k}");
            create(&mut c, &id).await;
            for i in 0..30 {
                let r = c.session.localize(step(&id, k, i)).await.unwrap().into_inner();
                let places = c
                    .session
                    .get_map(pb::GetMapRequest { session_id: id.clone() })
                    .await
                    .unwrap()
                    .into_inner()
                    .places
                    .len();
                // Straight after the answer: the store has this very step.
                let csv = select_csv(&mut c, STEPS_AND_VISITS, &id).await;
                let n = i + 1;
                assert_eq!(csv.replace('\r', ""), format!("steps,visits,places\n{n},{n},{places}\n"), "{id} step {n}");
                assert_eq!(r.step, n as u64);
                if i % 10 == 9 {
                    let ttl = c
                        .session
                        .export_map(pb::ExportMapRequest {
                            session_id: id.clone(),
                            format: pb::MapFormat::Turtle as i32,
                        })
                        .await
                        .unwrap()
                        .into_inner();
                    let text = String::from_utf8(ttl.content).unwrap();
                    assert!(text.contains(&format!("vocab#steps> {n} ")), "{id}: the export has step {n}:\n{text}");
                }
            }
        }));
    }
    for w in walkers {
        w.await.unwrap();
    }
    stop(server);
}

/// A restart replays the log: the maps, the answers that follow and the
/// store's graphs are what they would have been without it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restart_replays_the_log_and_the_walk_goes_on_as_without_it() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    // "a" is stopped and restarted half way; "b" walks straight through.
    let server_b = start(&b, &["--durability", "os"]);
    let mut cb = clients(&server_b).await;
    create(&mut cb, "w").await;
    let mut server_a = start(&a, &[]);
    let mut ca = clients(&server_a).await;
    create(&mut ca, "w").await;
    for i in 0..40 {
        if i == 20 {
            server_a.kill();
            server_a = start(&a, &[]);
            ca = clients(&server_a).await;
        }
        let ra = ca.session.localize(step("w", 0, i)).await.unwrap().into_inner();
        let rb = cb.session.localize(step("w", 0, i)).await.unwrap().into_inner();
        assert_eq!(format!("{ra:?}"), format!("{rb:?}"), "step {i}");
    }
    let map = |c: &mut Clients| {
        let mut s = c.session.clone();
        async move { s.get_map(pb::GetMapRequest { session_id: "w".into() }).await.unwrap().into_inner() }
    };
    assert_eq!(map(&mut ca).await, map(&mut cb).await);
    let q = "SELECT ?s ?p ?o WHERE { ?s ?p ?o } ORDER BY ?s ?p ?o";
    let (ga, gb) = (select_csv(&mut ca, q, "w").await, select_csv(&mut cb, q, "w").await);
    // Creation times differ, nothing else.
    let strip = |t: &str| t.lines().filter(|l| !l.contains("createdAt")).collect::<Vec<_>>().join("\n");
    assert_eq!(strip(&ga), strip(&gb));
    assert!(ga.lines().count() > 100, "{ga}");
    stop(server_a);
    stop(server_b);
}

#[test]
fn a_bad_durability_is_refused_naming_the_flag_and_the_value() {
    let dir = tempfile::tempdir().unwrap();
    let e = semmap_testkit::serve!(dir.path().join("data"))
        .args(["--durability", "sometimes"])
        .capture_stderr()
        .start()
        .expect_err("refused");
    let text = e.to_string();
    assert!(text.contains("--durability") && text.contains("sometimes"), "{text}");
    assert!(text.contains("fsync") && text.contains("os"), "{text}");
}

/// A record that does not replay as it was taken (another place than the
/// log says) is never silently applied: the session is quarantined with the
/// reason, the others are served.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_record_that_replays_otherwise_quarantines_its_session() {
    use semmap_app::StepLog;
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let server = start(&data, &[]);
    let mut c = clients(&server).await;
    for id in ["bad", "good"] {
        create(&mut c, id).await;
        for i in 0..8 {
            c.session.localize(step(id, 0, i)).await.unwrap();
        }
    }
    let good = c.session.get_map(pb::GetMapRequest { session_id: "good".into() }).await.unwrap().into_inner();
    stop(server);
    {
        let journal = semmap_app::Journal::open(&data.join("journal"), semmap_app::Durability::Fsync).unwrap();
        let bad = journal.recover().unwrap().into_iter().find(|r| r.stream == "bad").expect("bad's stream");
        let (_, last) = bad.tail.last().expect("records");
        let mut record: serde_json::Value = serde_json::from_slice(last).unwrap();
        record["step"] = serde_json::json!(9);
        record["place"] = serde_json::json!(9999);
        journal.append("bad", &serde_json::to_vec(&record).unwrap()).unwrap();
    }
    let server = start(&data, &[]);
    let mut c = clients(&server).await;
    let e = c.session.get_session(pb::GetSessionRequest { session_id: "bad".into() }).await.unwrap_err();
    assert_eq!(e.code(), tonic::Code::FailedPrecondition, "{e:?}");
    assert!(e.message().contains("quarantined") && e.message().contains("the log says p9999"), "{}", e.message());
    let again = c.session.get_map(pb::GetMapRequest { session_id: "good".into() }).await.unwrap().into_inner();
    assert_eq!(again, good);
    c.session.delete_session(pb::DeleteSessionRequest { session_id: "bad".into() }).await.unwrap();
    stop(server);
}

//! Hostile input, round two: requests any token holder can send that used to
//! abort the server or leave its data dir unable to start. Each test runs
//! the real `semmap serve` binary on 127.0.0.1:0 over a RocksDB directory,
//! sends the request, checks the status and message, checks the server is
//! still alive and SERVING, and — where something could have been stored —
//! stops it, starts it again on the same directory and checks that it starts
//! and serves the session as it was.

use std::path::Path;
use std::time::Duration;

use semmap_grpc::pb;
use semmap_grpc::pb::ontology_service_client::OntologyServiceClient;
use semmap_grpc::pb::query_service_client::QueryServiceClient;
use semmap_grpc::pb::session_service_client::SessionServiceClient;
use semmap_testkit::Server;
use tonic::Code;
use tonic::transport::Channel;
use tonic_health::pb::HealthCheckRequest;
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::health_client::HealthClient;

/// The real binary on `data` with `extra` flags.
fn start_server(data: &Path, extra: &[&str]) -> Server {
    semmap_testkit::serve!(data)
        .args(extra)
        .start()
        .unwrap_or_else(|e| panic!("the server did not start on {}: {e}", data.display()))
}

/// Clients and a checked stop, for this file's servers.
trait ServerExt {
    /// One channel, every client on it.
    async fn clients(&self) -> Clients;
    /// Graceful stop (SIGTERM), asserting it exits cleanly.
    fn stop(self);
}

impl ServerExt for Server {
    async fn clients(&self) -> Clients {
        let ch = Channel::from_shared(self.url()).unwrap().connect().await.unwrap();
        Clients {
            ontology: OntologyServiceClient::new(ch.clone()).max_decoding_message_size(64 << 20),
            session: SessionServiceClient::new(ch.clone())
                .max_decoding_message_size(64 << 20)
                .max_encoding_message_size(64 << 20),
            query: QueryServiceClient::new(ch.clone()).max_encoding_message_size(64 << 20),
            health: HealthClient::new(ch),
        }
    }

    fn stop(mut self) {
        let status = self.terminate(Duration::from_secs(60)).expect("the server stops within 60 s of SIGTERM");
        assert!(status.success(), "the server exited with {status}");
    }
}

#[derive(Clone)]
struct Clients {
    ontology: OntologyServiceClient<Channel>,
    session: SessionServiceClient<Channel>,
    query: QueryServiceClient<Channel>,
    health: HealthClient<Channel>,
}

impl Clients {
    async fn health(&mut self, service: &str) -> ServingStatus {
        let r = self.health.check(HealthCheckRequest { service: service.into() }).await.unwrap().into_inner();
        ServingStatus::try_from(r.status).unwrap()
    }

    /// The status of `service` once it is `want`, or after 4 s of polling
    /// (the health watcher polls every 500 ms).
    async fn health_becomes(&mut self, service: &str, want: ServingStatus) -> ServingStatus {
        let mut status = self.health(service).await;
        for _ in 0..40 {
            if status == want {
                break;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
            status = self.health(service).await;
        }
        status
    }

    /// The server is SERVING and answers a real call.
    async fn assert_serving(&mut self) {
        assert_eq!(self.health("").await, ServingStatus::Serving);
        self.ontology.list_ontologies(pb::ListOntologiesRequest {}).await.expect("ListOntologies answers");
    }

    async fn create(&mut self, id: &str) {
        self.session
            .create_session(pb::CreateSessionRequest {
                ontology: "urban".into(),
                session_id: id.into(),
                ..Default::default()
            })
            .await
            .unwrap();
    }

    async fn step(
        &mut self,
        id: &str,
        legs: &[(f64, f64)],
        labels: &[&str],
    ) -> Result<pb::LocalizeResponse, tonic::Status> {
        self.session.localize(step(id, legs, labels)).await.map(|r| r.into_inner())
    }

    async fn map(&mut self, id: &str) -> pb::GetMapResponse {
        self.session.get_map(pb::GetMapRequest { session_id: id.into() }).await.unwrap().into_inner()
    }

    async fn import(&mut self, id: &str, turtle: String) -> Result<pb::ImportMapResponse, tonic::Status> {
        self.session
            .import_map(pb::ImportMapRequest {
                content: turtle.into_bytes(),
                format: pb::MapFormat::Turtle as i32,
                session: Some(pb::CreateSessionRequest {
                    ontology: "urban".into(),
                    session_id: id.into(),
                    ..Default::default()
                }),
                start_place_id: 0,
            })
            .await
            .map(|r| r.into_inner())
    }
}

fn step(id: &str, legs: &[(f64, f64)], labels: &[&str]) -> pb::LocalizeRequest {
    pb::LocalizeRequest {
        session_id: id.into(),
        odometry: Some(pb::Odometry {
            motion: Some(pb::odometry::Motion::Legs(pb::Legs {
                legs: legs
                    .iter()
                    .map(|&(h, d)| pb::Leg { heading_rad: h, distance_m: d, ..Default::default() })
                    .collect(),
            })),
        }),
        labels: labels.iter().map(|s| s.to_string()).collect(),
    }
}

/// Twelve ordinary steps: a walk round a block and back.
async fn ordinary_walk(c: &mut Clients, id: &str) {
    let words = ["bakery", "church", "chemist", "bar", "bakery", "church"];
    c.step(id, &[], &["bakery"]).await.unwrap();
    for i in 1..12 {
        let heading = (i % 4) as f64 * std::f64::consts::FRAC_PI_2;
        c.step(id, &[(heading, 60.0)], &[words[i % words.len()]]).await.unwrap();
    }
}

fn expect_err<T: std::fmt::Debug>(r: Result<T, tonic::Status>, code: Code, needles: &[&str]) {
    let e = r.expect_err("the request must be refused");
    assert_eq!(e.code(), code, "{e:?}");
    for n in needles {
        assert!(e.message().contains(n), "message {:?} does not mention {n:?}", e.message());
    }
}

const SMM: &str = "https://w3id.org/semmap/vocab#";
const BAKERY: &str = "https://w3id.org/semmap/ontology/urban#Bakery";

/// A map of places (id, x, y, visits, word, word count) in Turtle.
fn map_turtle(places: &[(&str, &str, &str, u32, &str, &str)]) -> String {
    let mut t = format!("@prefix smm: <{SMM}> .\n@prefix xsd: <http://www.w3.org/2001/XMLSchema#> .\n");
    for (i, (id, x, y, visits, word, count)) in places.iter().enumerate() {
        t.push_str(&format!(
            "<urn:x:p{i}> a smm:Place ; smm:placeId {id} ; smm:x \"{x}\"^^xsd:double ; smm:y \"{y}\"^^xsd:double ; \
             smm:visits {visits} ; smm:observation <urn:x:p{i}:o> ; smm:utterance <urn:x:p{i}:u> .\n\
             <urn:x:p{i}:o> a smm:Observation ; smm:observedClass <{BAKERY}> ; smm:count 1 .\n\
             <urn:x:p{i}:u> a smm:Utterance ; smm:said \"{word}\" ; smm:count {count} .\n"
        ));
    }
    t
}

/// Finite odometry whose sum overflows, after a dozen ordinary steps: it
/// used to store a place at x = ∞ and make every restart exit 101.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn finite_odometry_that_overflows_is_refused_and_the_store_restarts() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let mut server = start_server(&data, &[]);
    let mut c = server.clients().await;
    c.create("walk").await;
    ordinary_walk(&mut c, "walk").await;
    let before = c.map("walk").await;
    expect_err(
        c.step("walk", &[(0.0, 1e308), (0.0, 1e308)], &["bakery"]).await,
        Code::InvalidArgument,
        &["legs[0].distance_m", "1e308"],
    );
    expect_err(c.step("walk", &[(1e300, 10.0)], &["bakery"]).await, Code::InvalidArgument, &["legs[0].heading_rad"]);
    let far = semmap_core::mapping::MAX_STEP_M;
    // Within each leg's bound, but 10,000 legs east put a new place past
    // the map's coordinate bound: refused by the engine, nothing changed.
    let legs: Vec<(f64, f64)> = vec![(0.0, far); 10_000];
    expect_err(c.step("walk", &legs, &["zebra crossing"]).await, Code::InvalidArgument, &["new place"]);
    assert_eq!(c.map("walk").await, before, "a refused step changed the map");
    // The session still steps.
    c.step("walk", &[(0.0, 10.0)], &["bakery"]).await.unwrap();
    let after = c.map("walk").await;
    c.assert_serving().await;
    assert!(server.alive());
    server.stop();

    let server = start_server(&data, &[]);
    let mut c = server.clients().await;
    assert_eq!(c.map("walk").await, after, "the restarted server serves another map");
    c.step("walk", &[(0.0, 10.0)], &["church"]).await.unwrap();
    assert_eq!(c.health(semmap_grpc::QUARANTINE_HEALTH).await, ServingStatus::Serving);
    server.stop();
}

/// Maps whose numbers the map cannot hold are refused at import, naming
/// the value; a map at the edge of every range imports, and the server
/// restarts with it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn imported_numbers_are_validated_and_the_store_restarts() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let mut server = start_server(&data, &["--max-places-per-session", "10"]);
    let mut c = server.clients().await;
    let max = u64::MAX.to_string();
    let max1 = (u64::MAX - 1).to_string();
    let too_big = ((1u64 << 53) + 1).to_string();
    let cases: Vec<(&str, String, Code, Vec<&str>)> = vec![
        ("nan-x", map_turtle(&[("1", "NaN", "0", 1, "bakery", "1")]), Code::InvalidArgument, vec!["x = NaN"]),
        ("inf-y", map_turtle(&[("1", "0", "INF", 1, "bakery", "1")]), Code::InvalidArgument, vec!["y = inf"]),
        ("far-x", map_turtle(&[("1", "1e300", "0", 1, "bakery", "1")]), Code::InvalidArgument, vec!["x = 1e300"]),
        ("id-max", map_turtle(&[(&max, "0", "0", 1, "bakery", "1")]), Code::InvalidArgument, vec!["place id", &max]),
        ("id-max-1", map_turtle(&[(&max1, "0", "0", 1, "bakery", "1")]), Code::InvalidArgument, vec![&max1]),
        ("id-2p53", map_turtle(&[(&too_big, "0", "0", 1, "bakery", "1")]), Code::InvalidArgument, vec![&too_big]),
        ("id-0", map_turtle(&[("0", "0", "0", 1, "bakery", "1")]), Code::InvalidArgument, vec!["place id 0"]),
        (
            "duplicate-id",
            map_turtle(&[("1", "0", "0", 1, "bakery", "1"), ("1", "50", "0", 1, "bakery", "1")]),
            Code::InvalidArgument,
            vec!["used twice"],
        ),
        (
            "long-word",
            map_turtle(&[("1", "0", "0", 1, &"w".repeat(300), "1")]),
            Code::InvalidArgument,
            vec!["300 bytes"],
        ),
        (
            "too-many-places",
            map_turtle(
                &(1..=11)
                    .map(|i| {
                        (["1", "2", "3", "4", "5", "6", "7", "8", "9", "10", "11"][i - 1], "0", "0", 1, "bakery", "1")
                    })
                    .collect::<Vec<_>>(),
            ),
            Code::ResourceExhausted,
            vec!["11 places", "max_places_per_session"],
        ),
    ];
    for (id, turtle, code, needles) in cases {
        let r = c.import(id, turtle).await;
        expect_err(r, code, &needles);
        expect_err(c.session.get_session(pb::GetSessionRequest { session_id: id.into() }).await, Code::NotFound, &[id]);
    }
    // At the edges: the largest id and coordinates, counts at u32::MAX.
    let top = ((1u64 << 53) - 1).to_string();
    let edge = map_turtle(&[
        (&top, "1e9", "-1e9", u32::MAX, "bakery", &u32::MAX.to_string()),
        ("1", "0", "0", 1, "bakery", "1"),
    ]);
    c.import("edge", edge).await.unwrap();
    let edge_places = c.map("edge").await.places.len();
    assert_eq!(edge_places, 2, "the edge map imports whole");
    c.session.delete_session(pb::DeleteSessionRequest { session_id: "edge".into() }).await.unwrap();
    let counts = map_turtle(&[("1", "0", "0", 1, "bakery", &u32::MAX.to_string())]);
    c.import("counts", counts).await.unwrap();
    let before_counts = c.map("counts").await;
    // Recognising the place would overflow its word count: refused before
    // anything changes (it used to panic and leave the in-memory map
    // changed, never stored).
    expect_err(c.step("counts", &[], &["bakery"]).await, Code::ResourceExhausted, &["word", "count"]);
    assert_eq!(c.map("counts").await, before_counts, "a refused step changed the map");
    // The next place id would pass 2^53 - 1: no place can be added.
    let top_only = map_turtle(&[(&top, "0", "0", 1, "bakery", "1")]);
    c.import("top", top_only).await.unwrap();
    expect_err(c.step("top", &[(0.0, 500.0)], &["church"]).await, Code::ResourceExhausted, &["next place id"]);
    c.assert_serving().await;
    assert!(server.alive());
    server.stop();

    let server = start_server(&data, &["--max-places-per-session", "10"]);
    let mut c = server.clients().await;
    assert_eq!(c.map("counts").await, before_counts);
    assert_eq!(c.health(semmap_grpc::QUARANTINE_HEALTH).await, ServingStatus::Serving);
    c.assert_serving().await;
    server.stop();
}

/// A session that cannot be restored (a record in its step log that does
/// not replay as it was taken, written behind the server's back) is
/// quarantined: the server starts, health reports it, the session answers
/// FAILED_PRECONDITION with the reason, other sessions work, and
/// DeleteSession removes it. (The step log is what a restart trusts.)
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_that_cannot_be_restored_is_quarantined() {
    use semmap_app::StepLog;
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let server = start_server(&data, &[]);
    let mut c = server.clients().await;
    for id in ["bad", "good"] {
        c.create(id).await;
        ordinary_walk(&mut c, id).await;
    }
    let good = c.map("good").await;
    server.stop();

    // One more record for "bad" that says the step ended at place 9999.
    {
        let journal = semmap_app::Journal::open(&data.join("journal"), semmap_app::Durability::Fsync).unwrap();
        let bad = journal.recover().unwrap().into_iter().find(|r| r.stream == "bad").expect("bad's stream");
        let (_, last) = bad.tail.last().expect("bad has records");
        let mut record: serde_json::Value = serde_json::from_slice(last).unwrap();
        record["step"] = serde_json::json!(record["step"].as_u64().unwrap() + 1);
        record["place"] = serde_json::json!(9999);
        journal.append("bad", &serde_json::to_vec(&record).unwrap()).unwrap();
    }

    let mut server = start_server(&data, &[]);
    let mut c = server.clients().await;
    c.assert_serving().await;
    // Sessions are replayed in the background after the server listens.
    let status = c.health_becomes(semmap_grpc::QUARANTINE_HEALTH, ServingStatus::NotServing).await;
    assert_eq!(status, ServingStatus::NotServing, "health does not report the quarantined session");
    expect_err(
        c.session.get_session(pb::GetSessionRequest { session_id: "bad".into() }).await,
        Code::FailedPrecondition,
        &["quarantined", "the log says p9999"],
    );
    expect_err(c.step("bad", &[(0.0, 5.0)], &["bakery"]).await, Code::FailedPrecondition, &["quarantined"]);
    expect_err(
        c.session
            .create_session(pb::CreateSessionRequest {
                ontology: "urban".into(),
                session_id: "bad".into(),
                ..Default::default()
            })
            .await,
        Code::AlreadyExists,
        &["bad"],
    );
    assert_eq!(c.map("good").await, good);
    c.step("good", &[(0.0, 5.0)], &["bakery"]).await.unwrap();
    c.session.delete_session(pb::DeleteSessionRequest { session_id: "bad".into() }).await.unwrap();
    expect_err(
        c.session.get_session(pb::GetSessionRequest { session_id: "bad".into() }).await,
        Code::NotFound,
        &["bad"],
    );
    let status = c.health_becomes(semmap_grpc::QUARANTINE_HEALTH, ServingStatus::Serving).await;
    assert_eq!(status, ServingStatus::Serving, "health still reports a quarantined session after its delete");
    assert!(server.alive());
    server.stop();
}

/// Bounded requests: labels per step, names per query (and repeats are one
/// graph), a step's numbers, parameters that give NaN.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn requests_are_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let mut server = start_server(&data, &[]);
    let mut c = server.clients().await;
    c.create("probe").await;
    ordinary_walk(&mut c, "probe").await;
    let before = c.map("probe").await;

    let many: Vec<&str> = vec!["bakery"; 200_000];
    expect_err(c.step("probe", &[(0.0, 5.0)], &many).await, Code::InvalidArgument, &["labels", "200000", "64"]);
    let at_cap: Vec<&str> = vec!["bakery"; semmap_app::MAX_LABELS_PER_STEP + 1];
    expect_err(c.step("probe", &[(0.0, 5.0)], &at_cap).await, Code::InvalidArgument, &["labels"]);
    assert_eq!(c.map("probe").await, before);

    // One session named 300,000 times: refused, cheaply; three times: one
    // graph, so COUNT is not three times too big.
    let count = "SELECT (COUNT(*) AS ?n) WHERE { ?p a <https://w3id.org/semmap/vocab#Place> }";
    let query = |sessions: Vec<String>| pb::QueryRequest {
        query: count.into(),
        sessions,
        format: pb::ResultFormat::Tsv as i32,
        ..Default::default()
    };
    let r = c.query.query(query(vec!["probe".into(); 300_000])).await;
    expect_err(r.map(|_| ()), Code::InvalidArgument, &["sessions", "300000"]);
    let once = collect(&mut c, query(vec!["probe".into()])).await;
    let thrice = collect(&mut c, query(vec!["probe".into(); 3])).await;
    assert_eq!(once, thrice, "a session named three times is counted three times");

    // sigma0_m = 1e-300 used to be accepted and give NaN.
    let r = c
        .session
        .create_session(pb::CreateSessionRequest {
            ontology: "urban".into(),
            session_id: "tiny-sigma".into(),
            params: Some(pb::EngineParams { sigma0_m: Some(1e-300), ..Default::default() }),
            ..Default::default()
        })
        .await;
    expect_err(r, Code::InvalidArgument, &["sigma0_m", "1e-300"]);
    c.assert_serving().await;
    assert!(server.alive());
    server.stop();
}

async fn collect(c: &mut Clients, q: pb::QueryRequest) -> String {
    let mut s = c.query.query(q).await.unwrap().into_inner();
    let mut out = Vec::new();
    while let Some(m) = s.message().await.unwrap() {
        out.extend(m.data);
    }
    String::from_utf8(out).unwrap()
}

/// A Walk stream is bound to the session it started on: after that session
/// is deleted and another is created under the same id, the stream answers
/// its next step NOT_FOUND (in the stream, which stays open), and the new
/// session is untouched.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_walk_stream_does_not_write_into_a_recreated_session() {
    let dir = tempfile::tempdir().unwrap();
    let server = start_server(&dir.path().join("data"), &[]);
    let mut c = server.clients().await;
    c.create("w").await;
    let (tx, rx) = tokio::sync::mpsc::channel::<pb::WalkRequest>(4);
    let mut out = c.session.walk(tokio_stream::wrappers::ReceiverStream::new(rx)).await.unwrap().into_inner();
    let walk = |legs: &[(f64, f64)], label: &str| {
        let s = step("w", legs, &[label]);
        pb::WalkRequest { session_id: s.session_id, odometry: s.odometry, labels: s.labels }
    };
    tx.send(walk(&[], "bakery")).await.unwrap();
    out.message().await.unwrap().expect("first step answered");
    c.session.delete_session(pb::DeleteSessionRequest { session_id: "w".into() }).await.unwrap();
    c.create("w").await;
    tx.send(walk(&[(0.0, 50.0)], "church")).await.unwrap();
    let r = out.message().await.unwrap().expect("the step is answered");
    let e = r.error.expect("the stream's next step must be refused");
    assert_eq!(Code::from(e.code), Code::NotFound, "{e:?}");
    assert!(r.step.is_none());
    let fresh = c.session.get_session(pb::GetSessionRequest { session_id: "w".into() }).await.unwrap().into_inner();
    assert_eq!(fresh.session.unwrap().steps, 0, "the stream wrote into the re-created session");
    server.stop();
}

/// SIGTERM ends the server within its grace period even while a call is
/// busy in blocking work that does not finish by itself in time.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_stops_the_server_whatever_is_running() {
    let dir = tempfile::tempdir().unwrap();
    let server = start_server(
        &dir.path().join("data"),
        &["--shutdown-grace-ms", "1500", "--query-timeout-ms", "600000", "--row-limit", "10"],
    );
    let mut c = server.clients().await;
    c.create("s").await;
    c.step("s", &[], &["bakery"]).await.unwrap();
    // A cross product of 10^9 rows counted in memory: minutes of work.
    let mut q = c.query.clone();
    let busy = tokio::spawn(async move {
        let values = (0..1000).map(|i| i.to_string()).collect::<Vec<_>>().join(" ");
        let text = format!(
            "SELECT (COUNT(*) AS ?n) WHERE {{ VALUES ?a {{ {values} }} VALUES ?b {{ {values} }} VALUES ?c {{ {values} }} }}"
        );
        q.query(pb::QueryRequest { query: text, sessions: vec!["s".into()], ..Default::default() }).await.map(|_| ())
    });
    tokio::time::sleep(Duration::from_millis(1000)).await;
    let status = tokio::task::spawn_blocking(move || {
        let mut server = server;
        server.terminate(Duration::from_secs(60))
    })
    .await
    .unwrap();
    status.expect("the server did not stop within 60 s of SIGTERM");
    busy.abort();
}

/// A query whose work is all in memory (a 10^9-row VALUES product) ends at
/// its deadline and frees its `--max-inflight` slot then: with one slot,
/// the next call is served, not shed.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_in_memory_query_frees_its_slot_at_the_deadline() {
    let dir = tempfile::tempdir().unwrap();
    let mut server = start_server(&dir.path().join("data"), &["--max-inflight", "1", "--query-timeout-ms", "500"]);
    let mut c = server.clients().await;
    c.create("s").await;
    let values = (0..1000).map(|i| i.to_string()).collect::<Vec<_>>().join(" ");
    let text = format!(
        "SELECT (COUNT(*) AS ?n) WHERE {{ VALUES ?a {{ {values} }} VALUES ?b {{ {values} }} VALUES ?c {{ {values} }} }}"
    );
    let r = tokio::time::timeout(
        Duration::from_secs(60),
        collect_status(&mut c, pb::QueryRequest { query: text, sessions: vec!["s".into()], ..Default::default() }),
    )
    .await
    .expect("the query answers");
    assert_eq!(r, Code::DeadlineExceeded);
    c.session.get_session(pb::GetSessionRequest { session_id: "s".into() }).await.expect("the slot is free again");
    c.step("s", &[], &["bakery"]).await.expect("a step is served");
    assert!(server.alive());
    server.stop();
}

async fn collect_status(c: &mut Clients, q: pb::QueryRequest) -> Code {
    match c.query.query(q).await {
        Err(e) => e.code(),
        Ok(s) => {
            let mut s = s.into_inner();
            loop {
                match s.message().await {
                    Ok(Some(_)) => continue,
                    Ok(None) => break Code::Ok,
                    Err(e) => break e.code(),
                }
            }
        }
    }
}

/// Deeply nested RDF (JSON-LD objects, Turtle blank-node lists, RDF/XML
/// elements) in ImportMap and LoadOntology is refused by a scan before any
/// parser runs, naming the limit; 5,000 nested JSON-LD objects used to
/// abort the server on a stack overflow.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn deeply_nested_rdf_is_refused_before_parsing() {
    let dir = tempfile::tempdir().unwrap();
    let mut server = start_server(&dir.path().join("data"), &[]);
    let mut c = server.clients().await;
    let nested_json = |levels: usize| {
        let mut s = String::new();
        for _ in 0..levels {
            s.push_str("{\"http://x/p\": ");
        }
        s.push_str("\"v\"");
        s.push_str(&"}".repeat(levels));
        s
    };
    let turtle = format!("<urn:x:s> <urn:x:p> {} .", "[ <urn:x:p> ".repeat(100_000) + &"]".repeat(100_000));
    let rdfxml = format!(
        "<rdf:RDF xmlns:rdf=\"http://www.w3.org/1999/02/22-rdf-syntax-ns#\">{}{}</rdf:RDF>",
        "<rdf:Description><rdf:value>".repeat(20_000),
        "</rdf:value></rdf:Description>".repeat(20_000)
    );
    let import = |content: Vec<u8>, format: pb::MapFormat| pb::ImportMapRequest {
        content,
        format: format as i32,
        session: Some(pb::CreateSessionRequest {
            ontology: "urban".into(),
            session_id: "deep".into(),
            ..Default::default()
        }),
        start_place_id: 0,
    };
    expect_err(
        c.session.import_map(import(nested_json(5_000).into_bytes(), pb::MapFormat::JsonLd)).await,
        Code::InvalidArgument,
        &["5000", "rdf_max_depth"],
    );
    expect_err(
        c.session.import_map(import(turtle.clone().into_bytes(), pb::MapFormat::Turtle)).await,
        Code::InvalidArgument,
        &["rdf_max_depth"],
    );
    let load = |content: String, format: pb::RdfFormat| pb::LoadOntologyRequest {
        name: "deep".into(),
        content: content.into_bytes(),
        format: format as i32,
        ..Default::default()
    };
    for (content, format) in
        [(nested_json(5_000), pb::RdfFormat::JsonLd), (turtle, pb::RdfFormat::Turtle), (rdfxml, pb::RdfFormat::RdfXml)]
    {
        expect_err(c.ontology.load_ontology(load(content, format)).await, Code::InvalidArgument, &["rdf_max_depth"]);
    }
    c.assert_serving().await;
    assert!(server.alive());
    server.stop();
}

/// Deep nesting and long chains in SPARQL are refused before parsing,
/// naming the limit; 10,000 levels of parentheses used to abort the server
/// on a stack overflow.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn deep_or_long_sparql_is_refused_before_parsing() {
    let dir = tempfile::tempdir().unwrap();
    let mut server = start_server(&dir.path().join("data"), &[]);
    let mut c = server.clients().await;
    c.create("s").await;
    let parens = format!("SELECT ({}1{} AS ?x) WHERE {{}}", "(".repeat(10_000), ")".repeat(10_000));
    let braces = format!("SELECT * WHERE {}{}", "{ ".repeat(10_000), "}".repeat(10_000));
    let unions = format!("SELECT * WHERE {{ {} }}", vec!["{ ?s ?p ?o }"; 5_000].join(" UNION "));
    let ands = format!("SELECT * WHERE {{ ?s ?p ?o FILTER({}) }}", vec!["?o"; 5_000].join(" && "));
    let path = format!("SELECT * WHERE {{ ?s {} ?o }}", vec!["<urn:x:p>"; 5_000].join("/"));
    for (name, text) in [("parens", parens), ("braces", braces), ("unions", unions), ("ands", ands), ("path", path)] {
        let q = pb::QueryRequest { query: text, sessions: vec!["s".into()], ..Default::default() };
        let code = collect_status(&mut c, q).await;
        assert_eq!(code, Code::InvalidArgument, "{name}");
        assert!(server.alive(), "{name} killed the server");
    }
    let r = c
        .query
        .query(pb::QueryRequest {
            query: format!("SELECT ({}1{} AS ?x) WHERE {{}}", "(".repeat(10_000), ")".repeat(10_000)),
            sessions: vec!["s".into()],
            ..Default::default()
        })
        .await;
    expect_err(r.map(|_| ()), Code::InvalidArgument, &["query_max_depth"]);
    // A string that mentions SERVICE is not a SERVICE call.
    let q = pb::QueryRequest {
        query: "SELECT (\"SERVICE <http://x/>\" AS ?s) WHERE {}".into(),
        sessions: vec!["s".into()],
        ..Default::default()
    };
    assert_eq!(collect_status(&mut c, q).await, Code::Ok);
    c.assert_serving().await;
    server.stop();
}

/// The SPARQL limits are settings: a server started with a lower
/// `--query-max-depth` refuses what the default accepts, naming it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_sparql_depth_limit_is_a_setting() {
    let dir = tempfile::tempdir().unwrap();
    let server = start_server(&dir.path().join("data"), &["--query-max-depth", "4"]);
    let mut c = server.clients().await;
    c.create("s").await;
    let q = |levels: usize| pb::QueryRequest {
        query: format!("SELECT ({}1{} AS ?x) WHERE {{}}", "(".repeat(levels), ")".repeat(levels)),
        sessions: vec!["s".into()],
        ..Default::default()
    };
    assert_eq!(collect_status(&mut c, q(2)).await, Code::Ok);
    let r = c.query.query(q(10)).await;
    expect_err(r.map(|_| ()), Code::InvalidArgument, &["limit is 4", "query_max_depth"]);
    server.stop();
    let server = start_server(&dir.path().join("data"), &["--query-max-chain", "3"]);
    let mut c = server.clients().await;
    let chain = |n: usize| pb::QueryRequest {
        query: format!("SELECT * WHERE {{ {} }}", vec!["{ ?s ?p ?o }"; n].join(" UNION ")),
        sessions: vec!["s".into()],
        ..Default::default()
    };
    assert_eq!(collect_status(&mut c, chain(2)).await, Code::Ok);
    let r = c.query.query(chain(10)).await;
    expect_err(r.map(|_| ()), Code::InvalidArgument, &["query_max_chain"]);
    server.stop();
}

//! A table of bad inputs against the real `semmap serve` binary: each row is
//! one RPC with a bad input, the status code it must get and a substring
//! its message must contain (naming the field or the value). After every
//! row the test checks that nothing changed: the probe session's map, the
//! list of ontologies, the list of sessions, and the triple count of every
//! graph a query can see are what they were before the table.
//!
//! The server runs with a short query timeout and a small row limit, so
//! regex bombs, cross joins and huge results meet the limits quickly.
//! Nothing in any response may contain the content of /etc/passwd (XXE).

use std::fmt::Debug;
use std::path::Path;
use std::time::{Duration, Instant};

use semmap_grpc::pb;
use semmap_grpc::pb::ontology_service_client::OntologyServiceClient;
use semmap_grpc::pb::query_service_client::QueryServiceClient;
use semmap_grpc::pb::session_service_client::SessionServiceClient;
use semmap_testkit::Server;
use tonic::Code;
use tonic::transport::Channel;

/// Server query timeout, ms.
const QUERY_TIMEOUT_MS: u64 = 1500;
/// Server row limit.
const ROW_LIMIT: usize = 50;
/// Every call is bounded by this.
const CALL_TIMEOUT: Duration = Duration::from_secs(30);

/// The real binary with this table's query limits.
fn start_server(dir: &Path) -> Server {
    semmap_testkit::serve!(dir.join("data"))
        .arg("--query-timeout-ms")
        .arg(QUERY_TIMEOUT_MS.to_string())
        .arg("--row-limit")
        .arg(ROW_LIMIT.to_string())
        .start()
        .expect("semmap serve starts")
}

#[derive(Clone)]
struct Clients {
    ontology: OntologyServiceClient<Channel>,
    session: SessionServiceClient<Channel>,
    query: QueryServiceClient<Channel>,
}

fn legs(legs: &[(f64, f64)]) -> Option<pb::Odometry> {
    Some(pb::Odometry {
        motion: Some(pb::odometry::Motion::Legs(pb::Legs {
            legs: legs.iter().map(|&(h, d)| pb::Leg { heading_rad: h, distance_m: d, ..Default::default() }).collect(),
        })),
    })
}

/// One leg of 10 m east with a reported accuracy.
fn leg_with_sd(heading_sd_rad: Option<f64>, distance_sd_m: Option<f64>) -> Option<pb::Odometry> {
    Some(pb::Odometry {
        motion: Some(pb::odometry::Motion::Legs(pb::Legs {
            legs: vec![pb::Leg { heading_rad: 0.0, distance_m: 10.0, heading_sd_rad, distance_sd_m }],
        })),
    })
}

fn displacement(dx_m: f64, dy_m: f64) -> Option<pb::Odometry> {
    Some(pb::Odometry { motion: Some(pb::odometry::Motion::Displacement(pb::Displacement { dx_m, dy_m })) })
}

fn step(session: &str, odometry: Option<pb::Odometry>, labels: &[&str]) -> pb::LocalizeRequest {
    pb::LocalizeRequest { session_id: session.into(), odometry, labels: labels.iter().map(|s| s.to_string()).collect() }
}

fn create(id: &str, ontology: &str, params: Option<pb::EngineParams>) -> pb::CreateSessionRequest {
    pb::CreateSessionRequest {
        ontology: ontology.into(),
        params,
        session_id: id.into(),
        language: String::new(),
        origin: None,
    }
}

fn params(f: impl FnOnce(&mut pb::EngineParams)) -> Option<pb::EngineParams> {
    let mut p = pb::EngineParams::default();
    f(&mut p);
    Some(p)
}

fn load(name: &str, content: impl Into<Vec<u8>>, format: pb::RdfFormat) -> pb::LoadOntologyRequest {
    pb::LoadOntologyRequest {
        name: name.into(),
        content: content.into(),
        format: format as i32,
        file_name: String::new(),
        graphs: Vec::new(),
        reasoning: 0,
        preferred_namespaces: Vec::new(),
    }
}

fn fixture(name: &str) -> Vec<u8> {
    std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)).unwrap()
}

fn sparql(q: impl Into<String>, sessions: &[&str], format: pb::ResultFormat) -> pb::QueryRequest {
    pb::QueryRequest {
        query: q.into(),
        sessions: sessions.iter().map(|s| s.to_string()).collect(),
        ontologies: vec!["urban".into()],
        format: format as i32,
        timeout_ms: 0,
        row_limit: 0,
        commit_tokens: Vec::new(),
    }
}

/// The whole result of a query, or its error (at the call or mid-stream).
async fn run_query(c: &mut QueryServiceClient<Channel>, req: pb::QueryRequest) -> Result<(String, u64), tonic::Status> {
    let mut stream = c.query(req).await?.into_inner();
    let mut data = Vec::new();
    let mut rows = 0;
    while let Some(chunk) = stream.message().await? {
        data.extend(chunk.data);
        if chunk.last {
            rows = chunk.row_count;
        }
    }
    Ok((String::from_utf8_lossy(&data).into_owned(), rows))
}

/// Walk a stream of steps; the first error (of the stream, or a refused
/// step's, which the stream answers in place), or the answers.
async fn run_walk(
    c: &mut SessionServiceClient<Channel>,
    reqs: Vec<pb::WalkRequest>,
) -> Result<Vec<pb::WalkResponse>, tonic::Status> {
    let mut stream = c.walk(tokio_stream::iter(reqs)).await?.into_inner();
    let mut out = Vec::new();
    while let Some(r) = stream.message().await? {
        if let Some(e) = &r.error {
            return Err(tonic::Status::new(tonic::Code::from(e.code), e.message.clone()));
        }
        out.push(r);
    }
    Ok(out)
}

fn walk_req(session: &str, odometry: Option<pb::Odometry>, labels: &[&str]) -> pb::WalkRequest {
    let s = step(session, odometry, labels);
    pb::WalkRequest { session_id: s.session_id, odometry: s.odometry, labels: s.labels }
}

/// Everything a bad input must leave as it was.
#[derive(Debug, PartialEq)]
struct Snapshot {
    probe_map: pb::GetMapResponse,
    ontologies: pb::ListOntologiesResponse,
    sessions: pb::ListSessionsResponse,
    triples: String,
}

async fn snapshot(c: &mut Clients) -> Snapshot {
    for _ in 0..3 {
        if let Ok(s) = try_snapshot(c).await {
            return s;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    try_snapshot(c).await.expect("snapshot")
}

async fn try_snapshot(c: &mut Clients) -> Result<Snapshot, tonic::Status> {
    let probe_map = c.session.get_map(pb::GetMapRequest { session_id: "probe".into() }).await?.into_inner();
    let ontologies = c.ontology.list_ontologies(pb::ListOntologiesRequest {}).await?.into_inner();
    let sessions = c
        .session
        .list_sessions(pb::ListSessionsRequest { page_size: 1000, page_token: String::new() })
        .await
        .unwrap()
        .into_inner();
    let mut q = sparql(
        "SELECT ?g (COUNT(*) AS ?n) WHERE { GRAPH ?g { ?s ?p ?o } } GROUP BY ?g ORDER BY ?g",
        &["probe"],
        pb::ResultFormat::Tsv,
    );
    q.ontologies = ontologies.ontologies.iter().map(|o| o.name.clone()).collect();
    let (triples, _) = run_query(&mut c.query, q).await?;
    Ok(Snapshot { probe_map, ontologies, sessions, triples })
}

/// The table: runs rows, collects every mismatch.
struct Table {
    clients: Clients,
    before: Snapshot,
    secret: String,
    rows: usize,
    failures: Vec<String>,
}

impl Table {
    /// Check one row's result: the code, the needle, no secret, no change.
    async fn check<T: Debug>(
        &mut self,
        name: &str,
        code: Code,
        needle: &str,
        took: Duration,
        result: Option<Result<T, tonic::Status>>,
    ) {
        self.rows += 1;
        if std::env::var_os("SEMMAP_BAD_VERBOSE").is_some() {
            let shown = match &result {
                None => "no answer".to_string(),
                Some(Ok(_)) => "OK".to_string(),
                Some(Err(e)) => format!("{:?} {:?}", e.code(), e.message().chars().take(200).collect::<String>()),
            };
            println!("{:>7.1} ms  {name}: {shown}", took.as_secs_f64() * 1e3);
        }
        match result {
            None => self.failures.push(format!("{name}: no answer within {CALL_TIMEOUT:?}")),
            Some(Ok(v)) => {
                let shown = format!("{v:?}");
                let shown = if shown.len() > 300 { format!("{}...", &shown[..300]) } else { shown };
                self.failures.push(format!("{name}: expected {code:?} mentioning {needle:?}, got OK: {shown}"))
            }
            Some(Err(e)) => {
                let msg = e.message();
                if msg.contains(&self.secret) {
                    self.failures.push(format!("{name}: the message leaks /etc/passwd"));
                }
                if e.code() != code || !msg.contains(needle) {
                    let shown = if msg.len() > 300 { format!("{}...", &msg[..300]) } else { msg.to_string() };
                    self.failures.push(format!(
                        "{name}: expected {code:?} mentioning {needle:?}, got {:?}: {shown:?}",
                        e.code()
                    ));
                }
            }
        }
        let after = snapshot(&mut self.clients).await;
        if after != self.before {
            self.failures.push(format!("{name}: the row changed the state"));
            self.before = after;
        }
    }
}

/// One row: `row!(table, "name", Code, "needle", |c| async-expression)`.
macro_rules! row {
    ($t:ident, $name:expr, $code:expr, $needle:expr, |$c:ident| $call:expr) => {{
        #[allow(unused_mut)]
        let mut $c = $t.clients.clone();
        let started = Instant::now();
        let r = tokio::time::timeout(CALL_TIMEOUT, async { $call.await }).await.ok();
        $t.check($name, $code, $needle, started.elapsed(), r).await;
    }};
}

fn deep_chain(levels: usize) -> String {
    let mut s = String::from(
        "@prefix owl: <http://www.w3.org/2002/07/owl#> .\n@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n@prefix d: <http://example.org/deep#> .\nd:L0 a owl:Class ; rdfs:label \"level 0\" .\n",
    );
    for i in 1..levels {
        s.push_str(&format!("d:L{i} a owl:Class ; rdfs:subClassOf d:L{} ; rdfs:label \"level {i}\" .\n", i - 1));
    }
    s
}

fn cross_join() -> &'static str {
    "SELECT (COUNT(*) AS ?n) WHERE { ?a ?b ?c . ?d ?e ?f . ?g ?h ?i . ?j ?k ?l }"
}

async fn table(t: &mut Table) {
    use pb::ResultFormat as F;
    let mib = "a".repeat(1 << 20);
    let long300 = "b".repeat(300);
    let id65 = "x".repeat(65);

    // ----- Localize: odometry -----
    row!(t, "localize dx_m NaN", Code::InvalidArgument, "dx_m", |c| c.session.localize(step(
        "probe",
        displacement(f64::NAN, 0.0),
        &["bakery"]
    )));
    row!(t, "localize dy_m +inf", Code::InvalidArgument, "dy_m", |c| c.session.localize(step(
        "probe",
        displacement(0.0, f64::INFINITY),
        &["bakery"]
    )));
    row!(t, "localize dx_m -inf", Code::InvalidArgument, "dx_m", |c| c.session.localize(step(
        "probe",
        displacement(f64::NEG_INFINITY, 1.0),
        &["bakery"]
    )));
    row!(t, "localize leg heading NaN", Code::InvalidArgument, "legs[0].heading_rad", |c| c.session.localize(step(
        "probe",
        legs(&[(f64::NAN, 10.0)]),
        &["bakery"]
    )));
    row!(t, "localize leg heading -inf", Code::InvalidArgument, "legs[1].heading_rad", |c| c.session.localize(step(
        "probe",
        legs(&[(0.0, 10.0), (f64::NEG_INFINITY, 10.0)]),
        &["bakery"]
    )));
    row!(t, "localize leg distance +inf", Code::InvalidArgument, "legs[0].distance_m", |c| c.session.localize(step(
        "probe",
        legs(&[(0.0, f64::INFINITY)]),
        &["bakery"]
    )));
    row!(t, "localize leg distance NaN", Code::InvalidArgument, "legs[2].distance_m", |c| c.session.localize(step(
        "probe",
        legs(&[(0.0, 1.0), (1.0, 1.0), (2.0, f64::NAN)]),
        &["bakery"]
    )));
    row!(t, "localize negative leg distance", Code::InvalidArgument, "legs[0].distance_m = -5", |c| c
        .session
        .localize(step("probe", legs(&[(0.0, -5.0)]), &["bakery"])));
    row!(t, "localize negative heading sd", Code::InvalidArgument, "legs[0].heading_sd_rad = -0.1", |c| c
        .session
        .localize(step("probe", leg_with_sd(Some(-0.1), None), &["bakery"])));
    row!(t, "localize heading sd above pi", Code::InvalidArgument, "legs[0].heading_sd_rad = 4", |c| c
        .session
        .localize(step("probe", leg_with_sd(Some(4.0), Some(1.0)), &["bakery"])));
    row!(t, "localize distance sd NaN", Code::InvalidArgument, "legs[0].distance_sd_m", |c| c.session.localize(step(
        "probe",
        leg_with_sd(None, Some(f64::NAN)),
        &["bakery"]
    )));
    row!(t, "localize 10001 legs", Code::InvalidArgument, "odometry.legs", |c| c.session.localize(step(
        "probe",
        legs(&vec![(0.0, 0.01); 10_001]),
        &["bakery"]
    )));

    // ----- Localize: labels -----
    row!(t, "localize 1 MiB label", Code::InvalidArgument, "labels[0]", |c| c.session.localize(step(
        "probe",
        legs(&[(0.0, 10.0)]),
        &[&mib]
    )));
    row!(t, "localize 300-byte label", Code::InvalidArgument, "labels[1]: is 300 bytes", |c| c.session.localize(step(
        "probe",
        legs(&[(0.0, 10.0)]),
        &["bakery", &long300]
    )));
    row!(t, "localize empty label", Code::InvalidArgument, "labels[0]: empty label", |c| c.session.localize(step(
        "probe",
        legs(&[(0.0, 10.0)]),
        &[""]
    )));
    row!(t, "localize whitespace label", Code::InvalidArgument, "labels[1]: empty label", |c| c
        .session
        .localize(step("probe", legs(&[(0.0, 10.0)]), &["church", " \t\n "])));
    row!(t, "localize unknown label", Code::InvalidArgument, "labels[0]: unknown label \"xyzzy\"", |c| c
        .session
        .localize(step("probe", legs(&[(0.0, 10.0)]), &["xyzzy"])));
    row!(t, "localize unknown second label", Code::InvalidArgument, "labels[1]", |c| c.session.localize(step(
        "probe",
        legs(&[(0.0, 10.0)]),
        &["bakery", "qwertyuiop"]
    )));
    row!(t, "localize no labels", Code::InvalidArgument, "labels", |c| c.session.localize(step(
        "probe",
        legs(&[(0.0, 10.0)]),
        &[]
    )));
    row!(t, "localize unknown session", Code::NotFound, "\"ghost\"", |c| c.session.localize(step(
        "ghost",
        legs(&[(0.0, 10.0)]),
        &["bakery"]
    )));
    row!(t, "walk NaN in the stream", Code::InvalidArgument, "dx_m", |c| run_walk(
        &mut c.session,
        vec![walk_req("probe", displacement(f64::NAN, 0.0), &["bakery"])]
    ));
    row!(t, "walk unknown label in the stream", Code::InvalidArgument, "labels[0]", |c| run_walk(
        &mut c.session,
        vec![walk_req("probe", legs(&[(0.0, 1.0)]), &["nothing-like-it"])]
    ));

    // ----- CreateSession: ids, ontology, params, enums -----
    row!(t, "create session id with spaces", Code::InvalidArgument, "session_id", |c| c
        .session
        .create_session(create("a b", "urban", None)));
    row!(t, "create session id of 65 chars", Code::InvalidArgument, "session_id", |c| c
        .session
        .create_session(create(&id65, "urban", None)));
    row!(t, "create session id unicode", Code::InvalidArgument, "session_id", |c| c.session.create_session(create(
        "café-☕",
        "urban",
        None
    )));
    row!(t, "create session id IRI injection", Code::InvalidArgument, "session_id", |c| c
        .session
        .create_session(create("x> <urn:evil", "urban", None)));
    row!(t, "create session id taken", Code::AlreadyExists, "\"probe\"", |c| c
        .session
        .create_session(create("probe", "urban", None)));
    row!(t, "create session unknown ontology", Code::NotFound, "\"mars\"", |c| c
        .session
        .create_session(create("s1", "mars", None)));
    row!(t, "create session threshold 1", Code::InvalidArgument, "threshold = 1", |c| c
        .session
        .create_session(create("s1", "urban", params(|p| p.threshold = Some(1.0)))));
    row!(t, "create session threshold 1.5", Code::InvalidArgument, "threshold = 1.5", |c| c
        .session
        .create_session(create("s1", "urban", params(|p| p.threshold = Some(1.5)))));
    row!(t, "create session threshold NaN", Code::InvalidArgument, "threshold = NaN", |c| c
        .session
        .create_session(create("s1", "urban", params(|p| p.threshold = Some(f64::NAN)))));
    row!(t, "create session threshold 0", Code::InvalidArgument, "threshold = 0", |c| c
        .session
        .create_session(create("s1", "urban", params(|p| p.threshold = Some(0.0)))));
    row!(t, "create session sigma0_m -1", Code::InvalidArgument, "sigma0_m = -1", |c| c
        .session
        .create_session(create("s1", "urban", params(|p| p.sigma0_m = Some(-1.0)))));
    row!(t, "create session sigma_per_m inf", Code::InvalidArgument, "sigma_per_m = inf", |c| c
        .session
        .create_session(create("s1", "urban", params(|p| p.sigma_per_m = Some(f64::INFINITY)))));
    row!(t, "create session gate_sigmas 11", Code::InvalidArgument, "gate_sigmas = 11", |c| c
        .session
        .create_session(create("s1", "urban", params(|p| p.gate_sigmas = Some(11.0)))));
    row!(t, "create session rule 42", Code::InvalidArgument, "params.rule: 42", |c| c.session.create_session(create(
        "s1",
        "urban",
        params(|p| p.rule = 42)
    )));
    row!(t, "create session likelihood_model 7", Code::InvalidArgument, "params.likelihood_model: 7", |c| c
        .session
        .create_session(create("s1", "urban", params(|p| p.likelihood_model = 7))));
    row!(
        t,
        "create session new_place_likelihood above unrelated",
        Code::InvalidArgument,
        "new_place_likelihood = 0.5",
        |c| c.session.create_session(create("s1", "urban", params(|p| p.new_place_likelihood = Some(0.5))))
    );
    row!(t, "create session new_place_likelihood NaN", Code::InvalidArgument, "new_place_likelihood = NaN", |c| c
        .session
        .create_session(create("s1", "urban", params(|p| p.new_place_likelihood = Some(f64::NAN)))));
    row!(t, "create session sibling 2", Code::InvalidArgument, "sibling = 2", |c| c.session.create_session(create(
        "s1",
        "urban",
        params(|p| p.sibling = Some(2.0))
    )));
    row!(t, "create session same NaN", Code::InvalidArgument, "same = NaN", |c| c.session.create_session(create(
        "s1",
        "urban",
        params(|p| p.same = Some(f64::NAN))
    )));
    row!(t, "create session top_k 0", Code::InvalidArgument, "top_k = 0", |c| c.session.create_session(create(
        "s1",
        "urban",
        params(|p| p.top_k = Some(0))
    )));
    row!(t, "create session top_k 101", Code::InvalidArgument, "top_k = 101", |c| c.session.create_session(create(
        "s1",
        "urban",
        params(|p| p.top_k = Some(101))
    )));
    row!(t, "create session bad language", Code::InvalidArgument, "language", |c| c
        .session
        .create_session(pb::CreateSessionRequest { language: "en; DROP".into(), ..create("s1", "urban", None) }));

    let origin = |f: fn(&mut pb::GeoOrigin)| {
        let mut o = pb::GeoOrigin { latitude_deg: 44.4056, longitude_deg: 8.9463, ..Default::default() };
        f(&mut o);
        pb::CreateSessionRequest { origin: Some(o), ..create("s1", "urban", None) }
    };
    row!(t, "create session latitude 91", Code::InvalidArgument, "origin: latitude_deg = 91", |c| c
        .session
        .create_session(origin(|o| o.latitude_deg = 91.0)));
    row!(t, "create session longitude NaN", Code::InvalidArgument, "origin: longitude_deg = NaN", |c| c
        .session
        .create_session(origin(|o| o.longitude_deg = f64::NAN)));
    row!(t, "create session longitude -181", Code::InvalidArgument, "longitude_deg = -181", |c| c
        .session
        .create_session(origin(|o| o.longitude_deg = -181.0)));
    row!(t, "create session altitude 1e9", Code::InvalidArgument, "altitude_m = 1000000000", |c| c
        .session
        .create_session(origin(|o| o.altitude_m = 1e9)));
    row!(t, "create session bearing 360", Code::InvalidArgument, "y_axis_bearing_deg = 360", |c| c
        .session
        .create_session(origin(|o| o.y_axis_bearing_deg = 360.0)));
    row!(t, "create session bearing -inf", Code::InvalidArgument, "y_axis_bearing_deg = -inf", |c| c
        .session
        .create_session(origin(|o| o.y_axis_bearing_deg = f64::NEG_INFINITY)));

    // ----- Other session RPCs -----
    row!(t, "list sessions page_size 1001", Code::InvalidArgument, "page_size", |c| c
        .session
        .list_sessions(pb::ListSessionsRequest { page_size: 1001, page_token: String::new() }));
    row!(t, "list sessions page_size u32::MAX", Code::InvalidArgument, "page_size", |c| c
        .session
        .list_sessions(pb::ListSessionsRequest { page_size: u32::MAX, page_token: String::new() }));
    row!(t, "get map unknown session", Code::NotFound, "\"ghost\"", |c| c
        .session
        .get_map(pb::GetMapRequest { session_id: "ghost".into() }));
    row!(t, "delete unknown session", Code::NotFound, "\"ghost\"", |c| c
        .session
        .delete_session(pb::DeleteSessionRequest { session_id: "ghost".into() }));
    row!(t, "export map format 99", Code::InvalidArgument, "format: 99", |c| c
        .session
        .export_map(pb::ExportMapRequest { session_id: "probe".into(), format: 99 }));
    row!(t, "export map unknown session", Code::NotFound, "\"ghost\"", |c| c
        .session
        .export_map(pb::ExportMapRequest { session_id: "ghost".into(), format: 1 }));

    // ----- ImportMap -----
    let exported = t
        .clients
        .session
        .export_map(pb::ExportMapRequest { session_id: "probe".into(), format: pb::MapFormat::Turtle as i32 })
        .await
        .unwrap()
        .into_inner()
        .content;
    let import = |content: Vec<u8>, format: pb::MapFormat, session: Option<pb::CreateSessionRequest>, start: u64| {
        pb::ImportMapRequest { content, format: format as i32, session, start_place_id: start }
    };
    row!(t, "import map without session", Code::InvalidArgument, "session", |c| c.session.import_map(import(
        exported.clone(),
        pb::MapFormat::Turtle,
        None,
        0
    )));
    row!(t, "import map GeoJSON", Code::InvalidArgument, "GeoJSON", |c| c.session.import_map(import(
        br#"{"type":"FeatureCollection","features":[]}"#.to_vec(),
        pb::MapFormat::Geojson,
        Some(create("imp", "urban", None)),
        0
    )));
    row!(t, "import map latitude -90.5", Code::InvalidArgument, "origin: latitude_deg = -90.5", |c| c
        .session
        .import_map(import(exported.clone(), pb::MapFormat::Turtle, Some(origin(|o| o.latitude_deg = -90.5)), 0)));
    row!(t, "import map format 99", Code::InvalidArgument, "format: 99", |c| c.session.import_map(
        pb::ImportMapRequest {
            format: 99,
            ..import(exported.clone(), pb::MapFormat::Turtle, Some(create("imp", "urban", None)), 0)
        }
    ));
    row!(t, "import map malformed Turtle", Code::InvalidArgument, "content: not valid Turtle: line 2", |c| c
        .session
        .import_map(import(
            b"@prefix smm: <https://w3id.org/semmap/vocab#> .\n<urn:p> smm:x .\n".to_vec(),
            pb::MapFormat::Turtle,
            Some(create("imp", "urban", None)),
            0
        )));
    row!(t, "import map with no place", Code::InvalidArgument, "no smm:Place", |c| c.session.import_map(import(
        Vec::new(),
        pb::MapFormat::Turtle,
        Some(create("imp", "urban", None)),
        0
    )));
    row!(t, "import map classes not in the ontology", Code::InvalidArgument, "not in the ontology", |c| c
        .session
        .import_map(import(exported.clone(), pb::MapFormat::Turtle, Some(create("imp", "indoor", None)), 0)));
    row!(t, "import map unknown start place", Code::InvalidArgument, "start_place_id", |c| c
        .session
        .import_map(import(exported.clone(), pb::MapFormat::Turtle, Some(create("imp", "urban", None)), 999)));
    row!(t, "import map bad params", Code::InvalidArgument, "threshold", |c| c.session.import_map(import(
        exported.clone(),
        pb::MapFormat::Turtle,
        Some(create("imp", "urban", params(|p| p.threshold = Some(f64::INFINITY)))),
        0
    )));
    row!(t, "import map bad session id", Code::InvalidArgument, "session_id", |c| c.session.import_map(import(
        exported.clone(),
        pb::MapFormat::Turtle,
        Some(create("no/slashes", "urban", None)),
        0
    )));
    row!(t, "import map taken session id", Code::AlreadyExists, "\"probe\"", |c| c.session.import_map(import(
        exported.clone(),
        pb::MapFormat::Turtle,
        Some(create("probe", "urban", None)),
        0
    )));

    // ----- LoadOntology: names, formats, syntax -----
    let small = fixture("small.ttl");
    row!(t, "load ontology empty name", Code::InvalidArgument, "name", |c| c.ontology.load_ontology(load(
        "",
        small.clone(),
        pb::RdfFormat::Turtle
    )));
    row!(t, "load ontology name with slash", Code::InvalidArgument, "name", |c| c.ontology.load_ontology(load(
        "a/b",
        small.clone(),
        pb::RdfFormat::Turtle
    )));
    row!(t, "load ontology name of 65 chars", Code::InvalidArgument, "name", |c| c.ontology.load_ontology(load(
        &id65,
        small.clone(),
        pb::RdfFormat::Turtle
    )));
    row!(t, "load ontology name unicode", Code::InvalidArgument, "name", |c| c.ontology.load_ontology(load(
        "städte",
        small.clone(),
        pb::RdfFormat::Turtle
    )));
    row!(t, "load ontology format 99", Code::InvalidArgument, "format: 99", |c| c
        .ontology
        .load_ontology(pb::LoadOntologyRequest { format: 99, ..load("x", small.clone(), pb::RdfFormat::Turtle) }));
    row!(t, "load ontology reasoning 99", Code::InvalidArgument, "reasoning: 99", |c| c
        .ontology
        .load_ontology(pb::LoadOntologyRequest { reasoning: 99, ..load("x", small.clone(), pb::RdfFormat::Turtle) }));
    row!(t, "load ontology preferred namespace not an IRI", Code::InvalidArgument, "preferred_namespaces[1]", |c| c
        .ontology
        .load_ontology(pb::LoadOntologyRequest {
            preferred_namespaces: vec!["https://example.org/a#".into(), "not an iri".into()],
            ..load("x", small.clone(), pb::RdfFormat::Turtle)
        }));
    row!(t, "load ontology 17 preferred namespaces", Code::InvalidArgument, "preferred_namespaces", |c| c
        .ontology
        .load_ontology(pb::LoadOntologyRequest {
            preferred_namespaces: (0..17).map(|i| format!("https://example.org/{i}#")).collect(),
            ..load("x", small.clone(), pb::RdfFormat::Turtle)
        }));
    row!(t, "load ontology no format, no file name", Code::InvalidArgument, "format", |c| c
        .ontology
        .load_ontology(load("x", small.clone(), pb::RdfFormat::Unspecified)));
    row!(t, "load ontology unknown file extension", Code::InvalidArgument, "file_name", |c| c.ontology.load_ontology(
        pb::LoadOntologyRequest {
            file_name: "city.docx".into(),
            ..load("x", small.clone(), pb::RdfFormat::Unspecified)
        }
    ));
    row!(t, "load ontology malformed Turtle", Code::InvalidArgument, "not valid Turtle: line 3", |c| c
        .ontology
        .load_ontology(load("x", fixture("not_rdf.ttl"), pb::RdfFormat::Turtle)));
    row!(t, "load ontology malformed N-Triples", Code::InvalidArgument, "not valid N-Triples: line 3", |c| c
        .ontology
        .load_ontology(load("x", fixture("bad/bad.nt"), pb::RdfFormat::NTriples)));
    row!(t, "load ontology malformed JSON-LD", Code::InvalidArgument, "not valid JSON-LD: line 2", |c| c
        .ontology
        .load_ontology(load("x", fixture("bad/bad.jsonld"), pb::RdfFormat::JsonLd)));
    row!(t, "load ontology malformed RDF/XML", Code::InvalidArgument, "expected `</owl:Class>`", |c| c
        .ontology
        .load_ontology(load("x", fixture("bad/unclosed.rdf"), pb::RdfFormat::RdfXml)));
    row!(t, "load ontology Turtle declared as RDF/XML", Code::InvalidArgument, "not valid RDF/XML", |c| c
        .ontology
        .load_ontology(load("x", small.clone(), pb::RdfFormat::RdfXml)));
    row!(t, "load ontology not UTF-8", Code::InvalidArgument, "content", |c| c.ontology.load_ontology(load(
        "x",
        vec![0xff, 0xfe, 0x00, 0x41, 0xc3],
        pb::RdfFormat::Turtle
    )));
    row!(t, "load ontology no classes", Code::InvalidArgument, "no classes", |c| c.ontology.load_ontology(load(
        "x",
        fixture("empty.ttl"),
        pb::RdfFormat::Turtle
    )));
    row!(t, "load ontology empty content", Code::InvalidArgument, "no classes", |c| c.ontology.load_ontology(load(
        "x",
        Vec::new(),
        pb::RdfFormat::Turtle
    )));
    // Subclass cycles are not bad input: they load as equivalences (tests/service.rs).
    let nq = "<http://e/A> <http://www.w3.org/1999/02/22-rdf-syntax-ns#type> <http://www.w3.org/2002/07/owl#Class> <http://e/g1> .\n";
    row!(
        t,
        "load ontology N-Quads graph it does not have",
        Code::InvalidArgument,
        "graphs: graph \"http://e/nope\" is not in the document; it has [\"http://e/g1\"]",
        |c| c.ontology.load_ontology(pb::LoadOntologyRequest {
            graphs: vec!["http://e/nope".into()],
            ..load("x", nq, pb::RdfFormat::NQuads)
        })
    );
    row!(
        t,
        "load ontology graphs of Turtle",
        Code::InvalidArgument,
        "graphs: graphs can be chosen only from an N-Quads or TriG document",
        |c| c.ontology.load_ontology(pb::LoadOntologyRequest {
            graphs: vec![String::new()],
            ..load("x", fixture("small.ttl"), pb::RdfFormat::Turtle)
        })
    );
    row!(t, "load ontology 101 graphs", Code::InvalidArgument, "graphs: names 101 graphs; at most 100", |c| c
        .ontology
        .load_ontology(pb::LoadOntologyRequest {
            graphs: vec![String::new(); 101],
            ..load("x", nq, pb::RdfFormat::NQuads)
        }));
    // 5,000 levels: 12.5 million (class, ancestor) pairs, over the index limit.
    row!(t, "load ontology 5000-level subclass chain", Code::InvalidArgument, "too large to index", |c| c
        .ontology
        .load_ontology(load("x", deep_chain(5000), pb::RdfFormat::Turtle)));

    // ----- LoadOntology: XML entities -----
    // Entity declarations are refused before parsing: expansion ("billion
    // laughs") would otherwise grow without bound, and external entities
    // would read files.
    row!(t, "load ontology RDF/XML billion laughs", Code::InvalidArgument, "<!ENTITY>", |c| c
        .ontology
        .load_ontology(load("x", fixture("bad/billion_laughs.rdf"), pb::RdfFormat::RdfXml)));
    row!(t, "load ontology RDF/XML billion laughs in an attribute", Code::InvalidArgument, "<!ENTITY>", |c| c
        .ontology
        .load_ontology(load("x", fixture("bad/billion_laughs_attr.rdf"), pb::RdfFormat::RdfXml)));
    row!(t, "load ontology RDF/XML external entity", Code::InvalidArgument, "content: refused", |c| c
        .ontology
        .load_ontology(load("x", fixture("bad/xxe.rdf"), pb::RdfFormat::RdfXml)));
    row!(t, "load ontology RDF/XML external parameter entity", Code::InvalidArgument, "content: refused", |c| c
        .ontology
        .load_ontology(load("x", fixture("bad/xxe_parameter.rdf"), pb::RdfFormat::RdfXml)));

    // ----- Other ontology RPCs -----
    row!(t, "delete ontology in use", Code::FailedPrecondition, "used by 1 session", |c| c
        .ontology
        .delete_ontology(pb::DeleteOntologyRequest { name: "urban".into() }));
    row!(t, "delete unknown ontology", Code::NotFound, "\"mars\"", |c| c
        .ontology
        .delete_ontology(pb::DeleteOntologyRequest { name: "mars".into() }));
    row!(t, "get ontology unknown version", Code::NotFound, "urban v99", |c| c
        .ontology
        .get_ontology(pb::GetOntologyRequest { name: "urban".into(), version: 99 }));
    row!(t, "resolve empty label", Code::InvalidArgument, "label: empty label", |c| c.ontology.resolve_label(
        pb::ResolveLabelRequest { ontology: "urban".into(), label: "   ".into(), language: String::new() }
    ));
    row!(t, "resolve 300-byte label", Code::InvalidArgument, "label", |c| c.ontology.resolve_label(
        pb::ResolveLabelRequest { ontology: "urban".into(), label: long300.clone(), language: String::new() }
    ));
    row!(t, "resolve 1 MiB label", Code::InvalidArgument, "label: is 1048576 bytes long; at most 256", |c| c
        .ontology
        .resolve_label(pb::ResolveLabelRequest {
            ontology: "urban".into(),
            label: mib.clone(),
            language: String::new()
        }));
    row!(t, "relate 1 MiB label", Code::InvalidArgument, "a: is 1048576 bytes long", |c| c.ontology.relate(
        pb::RelateRequest { ontology: "urban".into(), a: mib.clone(), b: "bakery".into(), language: String::new() }
    ));
    row!(t, "get session with a 1 MiB id", Code::InvalidArgument, "(1048576 bytes) must be 1-64 characters", |c| c
        .session
        .get_session(pb::GetSessionRequest { session_id: mib.clone() }));
    row!(t, "get session with an empty id", Code::InvalidArgument, "session_id: \"\" must be", |c| c
        .session
        .get_session(pb::GetSessionRequest { session_id: String::new() }));
    row!(t, "get session with a non-ASCII id", Code::InvalidArgument, "session_id", |c| c
        .session
        .get_session(pb::GetSessionRequest { session_id: "café".into() }));
    row!(t, "create session on an empty ontology name", Code::InvalidArgument, "ontology", |c| c
        .session
        .create_session(pb::CreateSessionRequest { ontology: String::new(), ..Default::default() }));
    row!(t, "relate unknown b", Code::InvalidArgument, "b: unknown label \"zzzq\"", |c| c.ontology.relate(
        pb::RelateRequest { ontology: "urban".into(), a: "bakery".into(), b: "zzzq".into(), language: String::new() }
    ));
    row!(t, "relate unknown ontology", Code::NotFound, "\"mars\"", |c| c.ontology.relate(pb::RelateRequest {
        ontology: "mars".into(),
        a: "bakery".into(),
        b: "church".into(),
        language: String::new()
    }));
    row!(t, "likelihood nothing seen", Code::InvalidArgument, "seen", |c| c.ontology.likelihood(
        pb::LikelihoodRequest {
            ontology: "urban".into(),
            observed: "bakery".into(),
            seen: vec![],
            language: String::new()
        }
    ));
    row!(t, "likelihood unknown seen[1]", Code::InvalidArgument, "seen[1]", |c| c.ontology.likelihood(
        pb::LikelihoodRequest {
            ontology: "urban".into(),
            observed: "bakery".into(),
            seen: vec!["church".into(), "blorp".into()],
            language: String::new()
        }
    ));

    // ----- Query -----
    let q = |c: &mut Clients, text: String, format: F| {
        let mut qc = c.query.clone();
        async move { run_query(&mut qc, sparql(text, &["probe"], format)).await }
    };
    row!(t, "query INSERT DATA", Code::FailedPrecondition, "read-only", |c| q(
        &mut c,
        "INSERT DATA { GRAPH <urn:semmap:session:probe> { <urn:a> <urn:b> <urn:c> } }".into(),
        F::Json
    ));
    row!(t, "query DELETE WHERE", Code::FailedPrecondition, "read-only", |c| q(
        &mut c,
        "DELETE WHERE { ?s ?p ?o }".into(),
        F::Json
    ));
    row!(t, "query INSERT ... WHERE", Code::FailedPrecondition, "read-only", |c| q(
        &mut c,
        "INSERT { ?s <urn:x> 1 } WHERE { ?s ?p ?o }".into(),
        F::Json
    ));
    row!(t, "query LOAD", Code::FailedPrecondition, "read-only", |c| q(
        &mut c,
        "LOAD <file:///etc/passwd> INTO GRAPH <urn:semmap:session:probe>".into(),
        F::Json
    ));
    row!(t, "query CLEAR ALL", Code::FailedPrecondition, "read-only", |c| q(&mut c, "CLEAR ALL".into(), F::Json));
    row!(t, "query DROP GRAPH", Code::FailedPrecondition, "read-only", |c| q(
        &mut c,
        "DROP GRAPH <urn:semmap:session:probe>".into(),
        F::Json
    ));
    row!(t, "query SERVICE", Code::FailedPrecondition, "SERVICE", |c| q(
        &mut c,
        "SELECT * WHERE { SERVICE <http://127.0.0.1:9/sparql> { ?s ?p ?o } }".into(),
        F::Json
    ));
    row!(t, "query SERVICE SILENT inside OPTIONAL", Code::FailedPrecondition, "SERVICE", |c| q(
        &mut c,
        "SELECT * WHERE { ?s ?p ?o OPTIONAL { SERVICE SILENT <http://127.0.0.1:9/> { ?s ?q ?r } } } LIMIT 1".into(),
        F::Json
    ));
    row!(t, "query malformed", Code::InvalidArgument, "SPARQL", |c| q(&mut c, "SELECT ?x WHERE {".into(), F::Json));
    row!(t, "query unknown custom function", Code::InvalidArgument, "custom function", |c| q(
        &mut c,
        "SELECT (<http://example.org/f>(1) AS ?x) WHERE {}".into(),
        F::Json
    ));
    row!(t, "query naming no graph", Code::InvalidArgument, "name at least one", |c| run_query(
        &mut c.query,
        pb::QueryRequest { ontologies: vec![], ..sparql("SELECT * WHERE { ?s ?p ?o }", &[], F::Json) }
    ));
    row!(t, "query format 99", Code::InvalidArgument, "format: 99", |c| run_query(
        &mut c.query,
        pb::QueryRequest { format: 99, ..sparql("ASK {}", &["probe"], F::Json) }
    ));
    row!(t, "query SELECT as Turtle", Code::InvalidArgument, "format", |c| q(
        &mut c,
        "SELECT * WHERE { ?s ?p ?o } LIMIT 1".into(),
        F::Turtle
    ));
    row!(t, "query over 1 MiB", Code::InvalidArgument, "query", |c| q(
        &mut c,
        format!("SELECT * WHERE {{ ?s ?p \"{mib}\" }}"),
        F::Json
    ));
    row!(t, "query unknown session", Code::NotFound, "\"ghost\"", |c| run_query(
        &mut c.query,
        sparql("ASK {}", &["ghost"], F::Json)
    ));
    row!(t, "query unknown ontology", Code::NotFound, "\"mars\"", |c| run_query(
        &mut c.query,
        pb::QueryRequest { ontologies: vec!["mars".into()], ..sparql("ASK {}", &["probe"], F::Json) }
    ));
    row!(t, "query enormous result set", Code::ResourceExhausted, "row limit of 50", |c| q(
        &mut c,
        "SELECT * WHERE { ?a ?b ?c . ?d ?e ?f }".into(),
        F::Json
    ));
    row!(t, "query enormous CONSTRUCT", Code::ResourceExhausted, "row limit of 50", |c| q(
        &mut c,
        "CONSTRUCT { ?a ?b ?d } WHERE { ?a ?b ?c . ?d ?e ?f }".into(),
        F::Turtle
    ));
    row!(t, "query cross join past the timeout", Code::DeadlineExceeded, "timeout", |c| q(
        &mut c,
        cross_join().into(),
        F::Json
    ));
    row!(t, "query regex over a cross product past the timeout", Code::DeadlineExceeded, "timeout", |c| q(
        &mut c,
        format!(
            "PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#> SELECT (COUNT(*) AS ?n) WHERE {{ ?c rdfs:label ?l . ?d rdfs:label ?k . FILTER(REGEX(CONCAT(?l, ?k, \"{}\"), \"^(a|aa|.*a)*b$\")) }}",
            "a".repeat(30_000)
        ),
        F::Json
    ));
    row!(t, "import map malformed JSON-LD", Code::InvalidArgument, "content: not valid JSON-LD", |c| c
        .session
        .import_map(import(b"[{\"@id\": ".to_vec(), pb::MapFormat::JsonLd, Some(create("imp", "urban", None)), 0)));
    row!(t, "import map JSON-LD remote context (file)", Code::InvalidArgument, "remote contexts", |c| c
        .session
        .import_map(import(
            br#"{"@context": "file:///etc/passwd", "@id": "urn:x", "urn:p": "v"}"#.to_vec(),
            pb::MapFormat::JsonLd,
            Some(create("imp", "urban", None)),
            0
        )));
    row!(t, "load ontology JSON-LD remote context (file)", Code::InvalidArgument, "remote contexts", |c| c
        .ontology
        .load_ontology(load(
            "x",
            br#"{"@context": "file:///etc/passwd", "@id": "urn:x", "@type": "http://www.w3.org/2002/07/owl#Class"}"#
                .to_vec(),
            pb::RdfFormat::JsonLd
        )));
    row!(t, "load ontology JSON-LD remote context (http)", Code::InvalidArgument, "remote contexts", |c| {
        c
        .ontology
        .load_ontology(load(
            "x",
            br#"{"@context": "http://127.0.0.1:9/context.jsonld", "@id": "urn:x", "@type": "http://www.w3.org/2002/07/owl#Class"}"#.to_vec(),
            pb::RdfFormat::JsonLd
        ))
    });
}

/// Inputs the server accepts: they must finish (within the limits), leak
/// nothing, and leave the state as it was (or as it was after a delete).
async fn accepted(t: &mut Table) {
    use pb::ResultFormat as F;
    let mut c = t.clients.clone();
    let run = |text: String| {
        let mut qc = c.query.clone();
        async move {
            let started = Instant::now();
            let r = tokio::time::timeout(CALL_TIMEOUT, run_query(&mut qc, sparql(text, &["probe"], F::Json))).await;
            (r.expect("query answers").expect("query succeeds"), started.elapsed())
        }
    };
    // A catastrophic-backtracking pattern on a 30,000-character string:
    // the regex engine is linear, so it finishes, well within the timeout.
    let long = "a".repeat(30_000);
    let ((json, rows), took) =
        run(format!("SELECT ?m WHERE {{ BIND(CONCAT(\"{long}\", \"!\") AS ?s) BIND(REGEX(?s, \"^(a+)+$\") AS ?m) }}"))
            .await;
    assert_eq!(rows, 1);
    assert!(json.contains("\"false\""), "{json}");
    assert!(took < Duration::from_millis(QUERY_TIMEOUT_MS), "regex bomb took {took:?}");
    // A pattern too large to compile: an evaluation error, so ?m is unbound.
    let ((json, rows), _) = run("SELECT ?m WHERE { BIND(REGEX(\"aaa\", \"(a{1000}){1000}\") AS ?m) }".into()).await;
    assert_eq!((rows, json.contains("\"m\":")), (1, false), "{json}");
    // FROM / FROM NAMED naming a file: the server sets the dataset.
    let ((json, _), _) =
        run("SELECT * FROM <file:///etc/passwd> FROM NAMED <file:///etc/passwd> WHERE { ?s ?p ?o } LIMIT 5".into())
            .await;
    assert!(!json.contains(&t.secret));
    let ((json, rows), _) = run("SELECT * WHERE { GRAPH <file:///etc/passwd> { ?s ?p ?o } }".into()).await;
    assert_eq!(rows, 0, "{json}");

    // A 2,000-level subclass chain loads (the relation closure has two
    // million pairs) and answers; deleting it restores the state.
    let started = Instant::now();
    let info = tokio::time::timeout(
        Duration::from_secs(120),
        c.ontology.load_ontology(load("deep", deep_chain(2000), pb::RdfFormat::Turtle)),
    )
    .await
    .expect("a 2000-level chain loads within 120 s")
    .unwrap()
    .into_inner()
    .ontology
    .unwrap();
    println!("2000-level chain loaded in {:.1} s", started.elapsed().as_secs_f64());
    assert_eq!((info.class_count, info.max_depth), (2000, 1999));
    let r = c
        .ontology
        .relate(pb::RelateRequest {
            ontology: "deep".into(),
            a: "level 1999".into(),
            b: "level 0".into(),
            language: String::new(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(r.relation, Some(pb::Relation { kind: pb::RelationKind::Descendant as i32, hops: 1999 }));
    c.ontology.delete_ontology(pb::DeleteOntologyRequest { name: "deep".into() }).await.unwrap();
    assert_eq!(snapshot(&mut c).await, t.before, "the deep ontology left something behind");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_bad_input_gets_its_status_and_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let mut server = start_server(dir.path());
    let ch = Channel::from_shared(server.url()).unwrap().connect().await.unwrap();
    let mut clients = Clients {
        ontology: OntologyServiceClient::new(ch.clone()).max_decoding_message_size(64 << 20),
        session: SessionServiceClient::new(ch.clone()).max_decoding_message_size(64 << 20),
        query: QueryServiceClient::new(ch).max_decoding_message_size(64 << 20),
    };
    // The probe session: three steps of the square walk.
    clients.session.create_session(create("probe", "urban", None)).await.unwrap();
    for (l, w) in [(vec![], "bakery"), (vec![(0.02, 100.0)], "church"), (vec![(1.60, 101.0)], "chemist")] {
        clients.session.localize(step("probe", legs(&l), &[w])).await.unwrap();
    }
    let secret = std::fs::read_to_string("/etc/passwd")
        .ok()
        .and_then(|s| s.lines().next().map(str::to_string))
        .unwrap_or_else(|| "root:x:0:0".into());
    let before = snapshot(&mut clients).await;
    let mut t = Table { clients, before, secret, rows: 0, failures: Vec::new() };
    let started = Instant::now();
    table(&mut t).await;
    println!("{} rows in {:.1} s", t.rows, started.elapsed().as_secs_f64());
    accepted(&mut t).await;
    assert!(server.alive(), "the server died during the table");
    assert!(t.failures.is_empty(), "{} of {} rows failed:\n{}", t.failures.len(), t.rows, t.failures.join("\n"));
    assert!(t.rows >= 40, "only {} rows", t.rows);
}

//! The HTTP face's protocol behaviour on a real hub (in-memory store),
//! through the router: methods, tokens, tenants, negotiation, limits and
//! the graph store. The same router behind a real `semmap serve` is
//! driven by rdflib and SPARQLWrapper in clients/python/tests.

use std::sync::Arc;

use axum::body::Body;
use http::{Request, StatusCode, header};
use tower::ServiceExt;

use semmap_app::{Caller, Hub, HubConfig, SessionSpec, Tokens};
use semmap_core::mapping::Odometry;
use semmap_http::{HttpFace, MAX_REQUEST_BYTES, router};
use semmap_ontology::RdfFormat;
use semmap_store::Storage;

const ALICE: &str = "alice-token-0123456789";
const BOB: &str = "bob-token-0123456789ab";

fn alice() -> Caller {
    Caller { tenant: "alice".into(), admin: false }
}

fn face(max_inflight: usize) -> HttpFace {
    let hub = Arc::new(Hub::open(Storage::in_memory().unwrap(), HubConfig::default()).unwrap());
    let ttl = semmap_ontology::bundled("urban").unwrap();
    hub.load_ontology(&Caller::local(), "urban", ttl.as_bytes(), RdfFormat::Turtle).unwrap();
    hub.create_session(&alice(), SessionSpec { id: "walk", ..SessionSpec::on("urban") }).unwrap();
    for (dx, word) in [(0.0, "bakery"), (40.0, "church"), (40.0, "pharmacy")] {
        let odo = Odometry::Displacement { dx_m: dx, dy_m: 0.0 };
        hub.localize(&alice(), "walk", odo, &[word.to_string()]).unwrap();
    }
    let tokens = Tokens::parse(&format!("{ALICE} alice\n{BOB} bob\n")).unwrap();
    HttpFace { hub, tokens: Some(Arc::new(tokens)), admit: Arc::new(tokio::sync::Semaphore::new(max_inflight)) }
}

struct Answer {
    status: StatusCode,
    media: String,
    body: String,
    allow: Option<String>,
}

async fn send(face: &HttpFace, req: Request<Body>) -> Answer {
    let r = router(face.clone()).oneshot(req).await.unwrap();
    let status = r.status();
    let h = |n: header::HeaderName| r.headers().get(n).map(|v| v.to_str().unwrap().to_string());
    let (media, allow) = (h(header::CONTENT_TYPE).unwrap_or_default(), h(header::ALLOW));
    let bytes = axum::body::to_bytes(r.into_body(), usize::MAX).await.unwrap();
    Answer { status, media, body: String::from_utf8_lossy(&bytes).into_owned(), allow }
}

fn get(uri: &str, token: Option<&str>, accept: Option<&str>) -> Request<Body> {
    let mut b = Request::get(uri);
    if let Some(t) = token {
        b = b.header(header::AUTHORIZATION, format!("Bearer {t}"));
    }
    if let Some(a) = accept {
        b = b.header(header::ACCEPT, a);
    }
    b.body(Body::empty()).unwrap()
}

fn enc(s: &str) -> String {
    percent_encoding::utf8_percent_encode(s, percent_encoding::NON_ALPHANUMERIC).to_string()
}

const PLACES: &str = "PREFIX sm: <https://w3id.org/semmap/vocab#> SELECT (COUNT(?p) AS ?n) WHERE { ?p a sm:Place }";

#[tokio::test]
async fn get_and_both_posts_answer_the_same_rows_in_every_results_format() {
    let f = face(8);
    let uri = format!("/sparql?session=walk&query={}", enc(PLACES));
    let a = send(&f, get(&uri, Some(ALICE), Some("text/csv"))).await;
    assert_eq!(a.status, StatusCode::OK, "{}", a.body);
    assert_eq!(a.media, "text/csv; charset=utf-8");
    assert_eq!(a.body.trim(), "n\r\n3", "three places were walked");
    for (accept, media, needle) in [
        ("application/sparql-results+json", "application/sparql-results+json", "\"value\":\"3\""),
        ("application/sparql-results+xml", "application/sparql-results+xml", ">3</literal>"),
        ("text/tab-separated-values", "text/tab-separated-values; charset=utf-8", "3"),
    ] {
        let a = send(&f, get(&uri, Some(ALICE), Some(accept))).await;
        assert_eq!((a.status, a.media.as_str()), (StatusCode::OK, media), "{accept}: {}", a.body);
        assert!(a.body.contains(needle), "{accept}: {}", a.body);
    }
    let form = Request::post("/sparql")
        .header(header::AUTHORIZATION, format!("Bearer {ALICE}"))
        .header(header::CONTENT_TYPE, "application/x-www-form-urlencoded")
        .header(header::ACCEPT, "text/csv")
        .body(Body::from(format!("query={}&default-graph-uri={}", enc(PLACES), enc("urn:semmap:session:alice:walk"))))
        .unwrap();
    let a = send(&f, form).await;
    assert_eq!((a.status, a.body.trim()), (StatusCode::OK, "n\r\n3"), "{}", a.body);
    let direct = Request::post("/sparql?ontology=urban&session=walk")
        .header(header::AUTHORIZATION, format!("Bearer {ALICE}"))
        .header(header::CONTENT_TYPE, "application/sparql-query")
        .header(header::ACCEPT, "text/csv")
        .body(Body::from(PLACES))
        .unwrap();
    let a = send(&f, direct).await;
    assert_eq!((a.status, a.body.trim()), (StatusCode::OK, "n\r\n3"), "{}", a.body);
}

#[tokio::test]
async fn graphs_are_negotiated_and_a_form_that_cannot_take_the_format_is_406() {
    let f = face(8);
    let construct =
        "CONSTRUCT { ?p a <https://w3id.org/semmap/vocab#Place> } WHERE { ?p a <https://w3id.org/semmap/vocab#Place> }";
    let uri = format!("/sparql?session=walk&query={}", enc(construct));
    for (accept, media, needle) in [
        ("text/turtle", "text/turtle; charset=utf-8", "urn:semmap:session:alice:walk:place:"),
        ("application/n-triples", "application/n-triples", "> <http://www.w3.org/1999/02/22-rdf-syntax-ns#type> <"),
        ("application/ld+json", "application/ld+json", "\"@id\""),
        ("application/rdf+xml", "application/rdf+xml", "rdf:RDF"),
    ] {
        let a = send(&f, get(&uri, Some(ALICE), Some(accept))).await;
        assert_eq!((a.status, a.media.as_str()), (StatusCode::OK, media), "{accept}: {}", a.body);
        assert!(a.body.contains(needle), "{accept}: {}", a.body);
    }
    let a = send(&f, get(&uri, Some(ALICE), Some("text/csv"))).await;
    assert_eq!(a.status, StatusCode::NOT_ACCEPTABLE, "{}", a.body);
    let a = send(&f, get(&uri, Some(ALICE), Some("image/png"))).await;
    assert_eq!(a.status, StatusCode::NOT_ACCEPTABLE);
    assert!(a.body.contains("text/turtle"), "a 406 says what is served: {}", a.body);
}

#[tokio::test]
async fn errors_have_the_protocols_statuses_and_name_what_is_wrong() {
    let f = face(8);
    let q = |text: &str| format!("/sparql?session=walk&query={}", enc(text));
    let a = send(&f, get(&q("SELEKT * {}"), Some(ALICE), None)).await;
    assert_eq!(a.status, StatusCode::BAD_REQUEST);
    assert!(a.body.contains("not valid SPARQL"), "{}", a.body);
    let a = send(&f, get(&q(PLACES), None, None)).await;
    assert_eq!(a.status, StatusCode::UNAUTHORIZED);
    assert!(a.body.contains("Bearer"), "{}", a.body);
    let a = send(&f, get(&q(PLACES), Some("not-a-token-0123456789"), None)).await;
    assert_eq!((a.status, a.body.trim()), (StatusCode::UNAUTHORIZED, "unknown API token"));
    let a = send(&f, Request::delete("/sparql").body(Body::empty()).unwrap()).await;
    assert_eq!((a.status, a.allow.as_deref()), (StatusCode::METHOD_NOT_ALLOWED, Some("GET, POST")));
    let a = send(&f, get(&q("INSERT DATA { <urn:a> <urn:b> <urn:c> }"), Some(ALICE), None)).await;
    assert_eq!(a.status, StatusCode::BAD_REQUEST, "{}", a.body);
    assert!(a.body.contains("read-only"), "{}", a.body);
    let upd = Request::post("/sparql?session=walk")
        .header(header::AUTHORIZATION, format!("Bearer {ALICE}"))
        .header(header::CONTENT_TYPE, "application/x-www-form-urlencoded")
        .body(Body::from("update=CLEAR+ALL"))
        .unwrap();
    let a = send(&f, upd).await;
    assert_eq!(a.status, StatusCode::BAD_REQUEST);
    assert!(a.body.starts_with("update: this endpoint is read-only"), "{}", a.body);
    let big = Request::post("/sparql?session=walk")
        .header(header::AUTHORIZATION, format!("Bearer {ALICE}"))
        .header(header::CONTENT_TYPE, "application/sparql-query")
        .body(Body::from(format!("SELECT * {{}} #{}", "x".repeat(MAX_REQUEST_BYTES))))
        .unwrap();
    assert_eq!(send(&f, big).await.status, StatusCode::PAYLOAD_TOO_LARGE);
    let a = send(&f, get(&format!("/sparql?query={}", enc(PLACES)), Some(ALICE), None)).await;
    assert_eq!(a.status, StatusCode::BAD_REQUEST);
    assert!(a.body.contains("the dataset is empty"), "{}", a.body);
    let a = send(&f, get(&format!("/sparql?session=walk&row-limit=x&query={}", enc(PLACES)), Some(ALICE), None)).await;
    assert_eq!((a.status, a.body.trim()), (StatusCode::BAD_REQUEST, "row-limit: \"x\" is not a whole number"));
    let rows = "SELECT ?p WHERE { ?p a <https://w3id.org/semmap/vocab#Place> }";
    let a = send(&f, get(&format!("{}&row-limit=2", q(rows)), Some(ALICE), None)).await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY, "3 rows over a limit of 2: {}", a.body);
    let bad = Request::post("/sparql").header(header::CONTENT_TYPE, "text/plain").body(Body::from("x")).unwrap();
    let mut bad = bad;
    bad.headers_mut().insert(header::AUTHORIZATION, format!("Bearer {ALICE}").parse().unwrap());
    assert_eq!(send(&f, bad).await.status, StatusCode::UNSUPPORTED_MEDIA_TYPE);
}

#[tokio::test]
async fn another_tenants_graph_cannot_be_named_or_reached() {
    let f = face(8);
    // Bob names Alice's session: as unknown to him as a missing one.
    let a = send(&f, get(&format!("/sparql?session=walk&query={}", enc(PLACES)), Some(BOB), None)).await;
    assert_eq!(a.status, StatusCode::BAD_REQUEST);
    assert!(a.body.contains("not found"), "{}", a.body);
    let uri = format!("/sparql?default-graph-uri={}&query={}", enc("urn:semmap:session:alice:walk"), enc(PLACES));
    let a = send(&f, get(&uri, Some(BOB), None)).await;
    assert_eq!(a.status, StatusCode::BAD_REQUEST, "{}", a.body);
    // FROM in the text cannot widen the dataset the server set.
    let from = "SELECT (COUNT(*) AS ?n) FROM <urn:semmap:session:alice:walk> WHERE { ?s a <https://w3id.org/semmap/vocab#Place> }";
    let a = send(&f, get(&format!("/sparql?ontology=urban&query={}", enc(from)), Some(BOB), Some("text/csv"))).await;
    assert_eq!((a.status, a.body.trim()), (StatusCode::OK, "n\r\n0"), "{}", a.body);
    let a = send(&f, get("/rdf-graph-store?graph=urn:semmap:session:alice:walk", Some(BOB), None)).await;
    assert_eq!(a.status, StatusCode::NOT_FOUND, "{}", a.body);
    let a = send(&f, get("/rdf-graph-store?graph=urn:semmap:registry", Some(ALICE), None)).await;
    assert_eq!(a.status, StatusCode::BAD_REQUEST, "{}", a.body);
}

#[tokio::test]
async fn the_graph_store_serves_a_session_map_and_an_ontology_version_read_only() {
    let f = face(8);
    let a = send(&f, get("/rdf-graph-store?graph=urn:semmap:session:alice:walk", Some(ALICE), None)).await;
    assert_eq!((a.status, a.media.as_str()), (StatusCode::OK, "text/turtle; charset=utf-8"), "{}", a.body);
    assert!(a.body.contains("urn:semmap:session:alice:walk:place:3"), "{}", a.body);
    assert!(!a.body.contains("subClassOf"), "the session graph alone, not the ontology: {}", a.body);
    let a = send(&f, get("/rdf-graph-store?graph=urn:semmap:ontology:urban", Some(BOB), Some("application/n-triples")))
        .await;
    assert_eq!(a.status, StatusCode::OK, "{}", a.body);
    assert!(a.body.lines().count() > 50, "the ontology's triples: {}", a.body.lines().count());
    let a = send(&f, get("/rdf-graph-store?graph=urn:semmap:ontology:urban:v9", Some(BOB), None)).await;
    assert_eq!(a.status, StatusCode::NOT_FOUND, "{}", a.body);
    let put = Request::put("/rdf-graph-store?graph=urn:semmap:session:alice:walk").body(Body::empty()).unwrap();
    let a = send(&f, put).await;
    assert_eq!((a.status, a.allow.as_deref()), (StatusCode::METHOD_NOT_ALLOWED, Some("GET, HEAD")));
    let a = send(&f, get("/rdf-graph-store?default", Some(ALICE), None)).await;
    assert_eq!(a.status, StatusCode::BAD_REQUEST);
}

#[tokio::test]
async fn a_request_over_the_admission_limit_is_shed_with_503() {
    let f = face(1);
    let _held = f.admit.clone().try_acquire_owned().unwrap();
    let a = send(&f, get(&format!("/sparql?session=walk&query={}", enc(PLACES)), Some(ALICE), None)).await;
    assert_eq!(a.status, StatusCode::SERVICE_UNAVAILABLE, "{}", a.body);
}

#[tokio::test]
async fn the_console_is_served_from_the_binary() {
    let f = face(8);
    let a = send(&f, get("/", None, None)).await;
    assert_eq!((a.status, a.media.as_str()), (StatusCode::OK, "text/html; charset=utf-8"));
    let a = send(&f, get("/console/yasgui.min.js", None, None)).await;
    assert_eq!(a.status, StatusCode::OK);
    assert!(a.body.len() > 100_000, "YASGUI is bundled");
    assert_eq!(send(&f, get("/console/nope.js", None, None)).await.status, StatusCode::NOT_FOUND);
}

/// `commit-token` as the gRPC query's `commit_tokens`: a step's token is met
/// at once (every answered step is in memory here), one of a session the
/// query does not read is 400 naming the parameter, and so is one ahead of
/// what this server's log holds (its step is not in this log: gRPC's
/// FAILED_PRECONDITION, which this face answers 400 as every other).
#[tokio::test]
async fn a_commit_token_is_met_and_a_bad_one_is_refused() {
    let log: Arc<dyn semmap_app::StepLog> = Arc::new(semmap_app::MemoryLog::new());
    let hub = Arc::new(Hub::open_with_log(Storage::in_memory().unwrap(), Some(log), HubConfig::default()).unwrap());
    let ttl = semmap_ontology::bundled("urban").unwrap();
    hub.load_ontology(&Caller::local(), "urban", ttl.as_bytes(), RdfFormat::Turtle).unwrap();
    hub.create_session(&alice(), SessionSpec { id: "walk", ..SessionSpec::on("urban") }).unwrap();
    hub.create_session(&alice(), SessionSpec { id: "other", ..SessionSpec::on("urban") }).unwrap();
    let mut token = String::new();
    for (dx, word) in [(0.0, "bakery"), (40.0, "church")] {
        let odo = Odometry::Displacement { dx_m: dx, dy_m: 0.0 };
        let report = hub.localize(&alice(), "walk", odo, &[word.to_string()]).unwrap();
        token = report.commit.expect("a hub with a step log gives a commit token").to_string();
    }
    let tokens = Tokens::parse(&format!("{ALICE} alice\n")).unwrap();
    let f = HttpFace { hub, tokens: Some(Arc::new(tokens)), admit: Arc::new(tokio::sync::Semaphore::new(4)) };
    let ask = |session: &str, token: &str| {
        format!("/sparql?session={session}&commit-token={}&query={}", enc(token), enc(PLACES))
    };
    let a = send(&f, get(&ask("walk", &token), Some(ALICE), Some("text/csv"))).await;
    assert_eq!((a.status, a.body.trim()), (StatusCode::OK, "n\r\n2"), "{}", a.body);
    // Named by graph IRI instead of by session: the same.
    let by_iri = format!(
        "/sparql?default-graph-uri={}&commit-token={}&query={}",
        enc("urn:semmap:session:alice:walk"),
        enc(&token),
        enc(PLACES)
    );
    let a = send(&f, get(&by_iri, Some(ALICE), Some("text/csv"))).await;
    assert_eq!((a.status, a.body.trim()), (StatusCode::OK, "n\r\n2"), "{}", a.body);
    let a = send(&f, get(&ask("other", &token), Some(ALICE), Some("text/csv"))).await;
    assert_eq!(a.status, StatusCode::BAD_REQUEST, "{}", a.body);
    assert!(a.body.contains("commit-token[0]"), "{}", a.body);
    let a = send(&f, get(&ask("walk", "walk@999999"), Some(ALICE), Some("text/csv"))).await;
    assert_eq!(a.status, StatusCode::BAD_REQUEST, "{}", a.body);
    assert!(a.body.contains("walk@999999") && a.body.contains("ahead"), "{}", a.body);
}

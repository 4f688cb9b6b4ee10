//! Limits and transport security: places per session, sessions per server,
//! load shedding of in-flight calls, message size, client deadlines, and
//! TLS with a generated self-signed certificate. Each refusal changes
//! nothing.

use std::f64::consts::{FRAC_PI_2, PI};
use std::time::Duration;

use semmap_app::HubConfig;
use semmap_grpc::ServiceConfig;
use semmap_grpc::pb::query_service_client::QueryServiceClient;
use semmap_grpc::pb::session_service_client::SessionServiceClient;
use semmap_grpc::pb::{self, ontology_service_client::OntologyServiceClient};
use tonic::Code;
use tonic::transport::{Certificate, Channel, ClientTlsConfig};

mod common;
use common::Server;

fn step(id: &str, heading: f64, distance: f64, label: &str) -> pb::LocalizeRequest {
    pb::LocalizeRequest {
        session_id: id.into(),
        odometry: Some(pb::Odometry {
            motion: Some(pb::odometry::Motion::Legs(pb::Legs {
                legs: vec![pb::Leg { heading_rad: heading, distance_m: distance, ..Default::default() }],
            })),
        }),
        labels: vec![label.into()],
    }
}

async fn create(c: &mut SessionServiceClient<Channel>, id: &str) -> Result<(), tonic::Status> {
    c.create_session(pb::CreateSessionRequest { ontology: "urban".into(), session_id: id.into(), ..Default::default() })
        .await
        .map(|_| ())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn places_and_sessions_are_limited_and_a_refusal_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let config = HubConfig { max_places_per_session: 3, max_sessions: 2, ..Default::default() };
    let server = Server::start_with(dir.path(), config, ServiceConfig::default()).await;
    let mut c = SessionServiceClient::new(server.channel().await);
    create(&mut c, "a").await.unwrap();
    create(&mut c, "b").await.unwrap();
    let e = create(&mut c, "c").await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    assert!(e.message().contains("max_sessions"), "{}", e.message());

    for (h, d, l) in [(0.0, 0.0, "bakery"), (0.0, 100.0, "church"), (FRAC_PI_2, 100.0, "pharmacy")] {
        c.localize(step("a", h, d, l)).await.unwrap();
    }
    let before = format!("{:?}", c.get_map(pb::GetMapRequest { session_id: "a".into() }).await.unwrap().into_inner());
    let e = c.localize(step("a", PI, 100.0, "pizzeria")).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    assert!(e.message().contains("max_places_per_session"), "{}", e.message());
    let after = format!("{:?}", c.get_map(pb::GetMapRequest { session_id: "a".into() }).await.unwrap().into_inner());
    assert_eq!(before, after);
    // Recognising a known place still works at the limit.
    let r = c.localize(step("a", -FRAC_PI_2, 100.0, "church")).await.unwrap().into_inner();
    assert_eq!((r.place_id, r.created), (2, false));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn calls_beyond_max_inflight_are_shed_not_queued() {
    let dir = tempfile::tempdir().unwrap();
    let config = HubConfig { query_timeout: Duration::from_millis(400), ..Default::default() };
    let service = ServiceConfig { max_inflight: 1, ..Default::default() };
    let server = Server::start_with(dir.path(), config, service).await;
    let ch = server.channel().await;
    create(&mut SessionServiceClient::new(ch.clone()), "q").await.unwrap();
    // Each slow query holds the only slot while it runs.
    let tasks: Vec<_> = (0..6).map(|_| slow_query(&ch)).collect();
    let mut codes = Vec::new();
    for t in tasks {
        codes.push(t.await.unwrap());
    }
    assert!(codes.contains(&Code::ResourceExhausted), "{codes:?}");
    assert!(codes.iter().any(|c| matches!(c, Code::DeadlineExceeded | Code::Ok)), "one query got the slot: {codes:?}");
    // Nothing queued up behind: once the slot is free, calls go through.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let mut o = OntologyServiceClient::new(ch);
    o.list_ontologies(pb::ListOntologiesRequest {}).await.unwrap();
    server.stop().await;
}

/// A slow query (a cross join over the vocabulary graph, cancelled at the
/// 400 ms timeout of the test servers) on its own task; its final code.
fn slow_query(ch: &Channel) -> tokio::task::JoinHandle<Code> {
    let mut q = QueryServiceClient::new(ch.clone());
    tokio::spawn(async move {
        let req = pb::QueryRequest {
            query: "SELECT (COUNT(*) AS ?n) WHERE { ?a ?b ?c . ?d ?e ?f . ?g ?h ?i }".into(),
            sessions: vec!["q".into()],
            ..Default::default()
        };
        match q.query(req).await {
            Ok(mut s) => loop {
                match s.get_mut().message().await {
                    Ok(Some(_)) => continue,
                    Ok(None) => break Code::Ok,
                    Err(e) => break e.code(),
                }
            },
            Err(e) => e.code(),
        }
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn calls_beyond_the_per_connection_limit_are_shed_and_other_connections_go_on() {
    let dir = tempfile::tempdir().unwrap();
    let config = HubConfig { query_timeout: Duration::from_millis(400), ..Default::default() };
    let service = ServiceConfig { max_inflight_per_connection: 2, ..Default::default() };
    let server = Server::start_with(dir.path(), config, service).await;
    let busy = server.channel().await;
    create(&mut SessionServiceClient::new(busy.clone()), "q").await.unwrap();
    let tasks: Vec<_> = (0..6).map(|_| slow_query(&busy)).collect();
    // Meanwhile a second connection is not affected by the first one's load.
    tokio::time::sleep(Duration::from_millis(100)).await;
    let mut other = OntologyServiceClient::new(server.channel().await);
    other.list_ontologies(pb::ListOntologiesRequest {}).await.unwrap();
    let mut codes = Vec::new();
    for t in tasks {
        codes.push(t.await.unwrap());
    }
    let shed = codes.iter().filter(|c| **c == Code::ResourceExhausted).count();
    assert!(shed >= 3, "at most 2 of 6 run on one connection: {codes:?}");
    assert!(codes.iter().any(|c| matches!(c, Code::DeadlineExceeded | Code::Ok)), "{codes:?}");
    // Nothing queued: the connection serves again once its calls are done.
    OntologyServiceClient::new(busy).list_ontologies(pb::ListOntologiesRequest {}).await.unwrap();
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn query_results_beyond_the_size_limit_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let config = HubConfig { query_max_bytes: 4096, ..Default::default() };
    let server = Server::start_with(dir.path(), config, ServiceConfig::default()).await;
    let mut q = QueryServiceClient::new(server.channel().await);
    let ask = |text: &str| pb::QueryRequest {
        query: text.into(),
        ontologies: vec!["urban".into()],
        format: pb::ResultFormat::Tsv as i32,
        ..Default::default()
    };
    async fn drain(q: &mut QueryServiceClient<Channel>, req: pb::QueryRequest) -> Result<(usize, u64), tonic::Status> {
        let mut s = q.query(req).await?.into_inner();
        let (mut bytes, mut rows) = (0, 0);
        while let Some(m) = s.message().await? {
            bytes += m.data.len();
            rows += m.row_count;
        }
        Ok((bytes, rows))
    }
    // Many rows, and one enormous row: both over 4 KiB, both refused.
    for text in
        ["SELECT * WHERE { ?s ?p ?o }", "SELECT (GROUP_CONCAT(STR(?o); separator=\" \") AS ?all) WHERE { ?s ?p ?o }"]
    {
        let e = drain(&mut q, ask(text)).await.unwrap_err();
        assert_eq!(e.code(), Code::ResourceExhausted, "{text}: {e:?}");
        assert!(e.message().contains("size limit of 4096 bytes"), "{}", e.message());
    }
    let (bytes, rows) = drain(&mut q, ask("SELECT ?s WHERE { ?s ?p ?o } LIMIT 10")).await.unwrap();
    assert!(bytes <= 4096 && rows == 10, "{bytes} bytes, {rows} rows");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn oversized_messages_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let service = ServiceConfig { max_message_bytes: 64 * 1024, ..Default::default() };
    let server = Server::start_with(dir.path(), HubConfig::default(), service).await;
    let mut o = OntologyServiceClient::new(server.channel().await);
    let big = pb::LoadOntologyRequest {
        name: "big".into(),
        content: vec![b' '; 100 * 1024],
        format: pb::RdfFormat::Turtle as i32,
        ..Default::default()
    };
    let e = o.load_ontology(big).await.unwrap_err();
    assert_eq!(e.code(), Code::OutOfRange, "{e:?}");
    assert!(e.message().contains("limit"), "{}", e.message());
    let list = o.list_ontologies(pb::ListOntologiesRequest {}).await.unwrap().into_inner();
    assert!(list.ontologies.iter().all(|x| x.name != "big"));
    server.stop().await;
}

/// A Localize whose deadline passes either completes or changes nothing:
/// the stored step count always matches the map (every step is one visit).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancelled_localize_is_whole_or_absent() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path()).await;
    let mut c = SessionServiceClient::new(server.channel().await);
    create(&mut c, "d").await.unwrap();
    let mut answered = 0u64;
    for i in 0..40 {
        let mut req = tonic::Request::new(step("d", (i % 4) as f64 * FRAC_PI_2, 60.0, "bakery"));
        req.set_timeout(Duration::from_micros(200 + (i * 37) % 900));
        if c.localize(req).await.is_ok() {
            answered += 1;
        }
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    let map = c.get_map(pb::GetMapRequest { session_id: "d".into() }).await.unwrap().into_inner();
    let visits: u64 = map.places.iter().map(|p| u64::from(p.visits)).sum();
    assert_eq!(visits, map.steps, "a half-applied step would break visits = steps");
    assert!(map.steps >= answered && map.steps <= 40, "answered {answered}, stored {}", map.steps);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tls_with_a_self_signed_certificate() {
    let key = rcgen::generate_simple_self_signed(vec!["localhost".to_string()]).unwrap();
    let cert_pem = key.cert.pem();
    let service = ServiceConfig {
        tls: Some((cert_pem.clone().into_bytes(), key.signing_key.serialize_pem().into_bytes())),
        ..Default::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start_with(dir.path(), HubConfig::default(), service).await;
    let tls = ClientTlsConfig::new().ca_certificate(Certificate::from_pem(&cert_pem)).domain_name("localhost");
    let ch = Channel::from_shared(format!("https://{}", server.addr))
        .unwrap()
        .tls_config(tls)
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut o = OntologyServiceClient::new(ch);
    let list = o.list_ontologies(pb::ListOntologiesRequest {}).await.unwrap().into_inner();
    assert_eq!(list.ontologies.len(), 2);
    // Plaintext to a TLS port fails.
    let plain = Channel::from_shared(format!("http://{}", server.addr)).unwrap().connect().await;
    if let Ok(ch) = plain {
        assert!(OntologyServiceClient::new(ch).list_ontologies(pb::ListOntologiesRequest {}).await.is_err());
    }
    // A client that does not trust the certificate fails too.
    let untrusting = ClientTlsConfig::new().domain_name("localhost");
    let ch = Channel::from_shared(format!("https://{}", server.addr))
        .unwrap()
        .tls_config(untrusting)
        .unwrap()
        .connect()
        .await;
    if let Ok(ch) = ch {
        assert!(OntologyServiceClient::new(ch).list_ontologies(pb::ListOntologiesRequest {}).await.is_err());
    }
    server.stop().await;
}

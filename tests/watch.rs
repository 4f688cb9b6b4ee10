//! WatchSession and the HTTP face against a real server on 127.0.0.1:0:
//! a watcher sees the map at once and again after each step, coalesced
//! when steps come faster than its interval, and the end when the session
//! is deleted; `/sparql` and the console answer HTTP/1.1 on the gRPC port
//! while gRPC and gRPC-Web keep working there.

use std::time::Duration;

use semmap_grpc::pb;
use semmap_grpc::pb::session_service_client::SessionServiceClient;
use tonic::Code;

mod common;
use common::{Server, http1};

fn displacement(dx: f64, dy: f64) -> Option<pb::Odometry> {
    Some(pb::Odometry { motion: Some(pb::odometry::Motion::Displacement(pb::Displacement { dx_m: dx, dy_m: dy })) })
}

async fn step(
    s: &mut SessionServiceClient<tonic::transport::Channel>,
    id: &str,
    dx: f64,
    word: &str,
) -> pb::LocalizeResponse {
    let req = pb::LocalizeRequest { session_id: id.into(), odometry: displacement(dx, 0.0), labels: vec![word.into()] };
    s.localize(req).await.unwrap().into_inner()
}

async fn next(stream: &mut tonic::Streaming<pb::WatchSessionResponse>) -> Result<pb::GetMapResponse, tonic::Status> {
    match tokio::time::timeout(Duration::from_secs(10), stream.message()).await.expect("a watch message in 10 s") {
        Ok(Some(m)) => Ok(m.map.expect("a map")),
        Ok(None) => Err(tonic::Status::ok("the stream ended")),
        Err(e) => Err(e),
    }
}

#[tokio::test]
async fn a_watcher_sees_each_step_then_the_deletion() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path()).await;
    let mut s = SessionServiceClient::new(server.channel().await);
    let create = pb::CreateSessionRequest { ontology: "urban".into(), session_id: "w".into(), ..Default::default() };
    s.create_session(create).await.unwrap();
    let watch = pb::WatchSessionRequest { session_id: "w".into(), min_interval_ms: 1 };
    let mut stream = s.watch_session(watch).await.unwrap().into_inner();
    let first = next(&mut stream).await.unwrap();
    assert_eq!((first.steps, first.places.len()), (0, 0), "the map as it is, at once");
    for (i, (dx, word)) in [(0.0, "bakery"), (60.0, "church"), (60.0, "pharmacy")].into_iter().enumerate() {
        let r = step(&mut s, "w", dx, word).await;
        let m = next(&mut stream).await.unwrap();
        assert_eq!(m.steps, i as u64 + 1, "the map after step {}", i + 1);
        assert_eq!(m.places.len(), i + 1);
        assert_eq!(m.current_place_id, r.place_id, "the watcher's current place is the step's");
    }
    s.delete_session(pb::DeleteSessionRequest { session_id: "w".into() }).await.unwrap();
    let end = next(&mut stream).await.unwrap_err();
    assert_eq!(end.code(), Code::NotFound, "{end:?}");
    server.stop().await;
}

#[tokio::test]
async fn a_slow_watcher_gets_the_latest_map_not_every_step() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path()).await;
    let mut s = SessionServiceClient::new(server.channel().await);
    let create = pb::CreateSessionRequest { ontology: "urban".into(), session_id: "fast".into(), ..Default::default() };
    s.create_session(create).await.unwrap();
    let watch = pb::WatchSessionRequest { session_id: "fast".into(), min_interval_ms: 1500 };
    let mut stream = s.watch_session(watch).await.unwrap().into_inner();
    assert_eq!(next(&mut stream).await.unwrap().steps, 0);
    for i in 0..20 {
        step(&mut s, "fast", if i == 0 { 0.0 } else { 30.0 }, ["bakery", "church"][i % 2]).await;
    }
    // The 20 steps took well under the interval: one map has them all.
    let m = next(&mut stream).await.unwrap();
    assert_eq!(m.steps, 20, "coalesced into one map of the latest state");
    let bad = pb::WatchSessionRequest { session_id: "fast".into(), min_interval_ms: 60_001 };
    let e = s.watch_session(bad).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().contains("min_interval_ms") && e.message().contains("60001"), "{}", e.message());
    let missing = pb::WatchSessionRequest { session_id: "nobody".into(), min_interval_ms: 0 };
    assert_eq!(s.watch_session(missing).await.unwrap_err().code(), Code::NotFound);
    server.stop().await;
}

#[tokio::test]
async fn sparql_and_the_console_share_the_grpc_port() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path()).await;
    let mut s = SessionServiceClient::new(server.channel().await);
    let create = pb::CreateSessionRequest { ontology: "urban".into(), session_id: "h".into(), ..Default::default() };
    s.create_session(create).await.unwrap();
    step(&mut s, "h", 0.0, "bakery").await;
    let q = "SELECT%20(COUNT(%3Fp)%20AS%20%3Fn)%20WHERE%20%7B%20%3Fp%20a%20%3Chttps%3A%2F%2Fw3id.org%2Fsemmap%2Fvocab%23Place%3E%20%7D";
    let (head, body) = http1(
        server.addr,
        format!(
            "GET /sparql?session=h&query={q} HTTP/1.1\r\nHost: {}\r\nAccept: text/csv\r\nConnection: close\r\n\r\n",
            server.addr
        )
        .into_bytes(),
    )
    .await;
    let body = String::from_utf8_lossy(&body);
    assert!(head.starts_with("http/1.1 200"), "{head}\n{body}");
    // Read-your-writes: the step acknowledged above is in the answer.
    assert!(body.contains("n\r\n1"), "{body}");
    let page = format!("GET / HTTP/1.1\r\nHost: {}\r\nConnection: close\r\n\r\n", server.addr);
    let (head, body) = http1(server.addr, page.into_bytes()).await;
    assert!(head.starts_with("http/1.1 200") && head.contains("content-type: text/html"), "{head}");
    assert!(String::from_utf8_lossy(&body).contains("/console/app.js"));
    // A browser on another origin may call /sparql (CORS allows GET).
    let (head, _) = http1(
        server.addr,
        format!(
            "OPTIONS /sparql HTTP/1.1\r\nHost: {}\r\nOrigin: http://localhost:5173\r\nAccess-Control-Request-Method: GET\r\n\
             Access-Control-Request-Headers: authorization,accept\r\nConnection: close\r\n\r\n",
            server.addr
        )
        .into_bytes(),
    )
    .await;
    assert!(head.contains("access-control-allow-origin: http://localhost:5173"), "{head}");
    assert!(head.contains("get"), "{head}");
    // gRPC on the same port still answers (the HTTP face did not swallow it).
    step(&mut s, "h", 40.0, "church").await;
    let mut health = tonic_health::pb::health_client::HealthClient::new(server.channel().await);
    let h = health.check(tonic_health::pb::HealthCheckRequest { service: String::new() }).await.unwrap();
    assert_eq!(h.into_inner().status, tonic_health::pb::health_check_response::ServingStatus::Serving as i32);
    server.stop().await;
}

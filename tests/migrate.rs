//! MigrateSession through a real server: a session moves to a newer version
//! of its ontology whose class ids all differ, keeps its map and walks on as
//! if it had been made on it (also after a restart); a version that lacks a
//! class it observed is refused with the class named, and changes nothing.

use semmap_grpc::pb;
use semmap_grpc::pb::ontology_service_client::OntologyServiceClient;
use semmap_grpc::pb::session_service_client::SessionServiceClient;
use tonic::Code;
use tonic::transport::Channel;

mod common;
use common::Server;

const PREFIXES: &str = "@prefix ex: <https://example.org/town#> .\n\
    @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n@prefix owl: <http://www.w3.org/2002/07/owl#> .\n";

/// Version 1: four shops under one parent.
fn town(extra: &str, without: &str) -> Vec<u8> {
    let mut s = String::from(PREFIXES);
    s.push_str("ex:Shop a owl:Class ; rdfs:label \"shop\"@en .\n");
    for c in ["Bakery", "Church", "Pharmacy", "Kiosk"] {
        if c != without {
            s.push_str(&format!("ex:{c} rdfs:subClassOf ex:Shop ; rdfs:label \"{}\"@en .\n", c.to_lowercase()));
        }
    }
    s.push_str(extra);
    s.into_bytes()
}

async fn load(o: &mut OntologyServiceClient<Channel>, content: Vec<u8>) -> u32 {
    o.load_ontology(pb::LoadOntologyRequest {
        name: "town".into(),
        content,
        format: pb::RdfFormat::Turtle as i32,
        ..Default::default()
    })
    .await
    .unwrap()
    .into_inner()
    .ontology
    .unwrap()
    .version
}

async fn step(s: &mut SessionServiceClient<Channel>, label: &str, dx: f64, dy: f64) -> pb::LocalizeResponse {
    s.localize(pb::LocalizeRequest {
        session_id: "walk".into(),
        labels: vec![label.into()],
        odometry: Some(pb::Odometry {
            motion: Some(pb::odometry::Motion::Displacement(pb::Displacement { dx_m: dx, dy_m: dy })),
        }),
    })
    .await
    .unwrap()
    .into_inner()
}

/// Each place's observed class IRIs, by place id: what re-binding keeps.
async fn classes_by_place(s: &mut SessionServiceClient<Channel>) -> Vec<(u64, Vec<String>)> {
    let map = s.get_map(pb::GetMapRequest { session_id: "walk".into() }).await.unwrap().into_inner();
    let mut v: Vec<(u64, Vec<String>)> = map
        .places
        .iter()
        .map(|p| (p.id, p.classes.iter().map(|c| c.ontology_class.as_ref().unwrap().iri.clone()).collect()))
        .collect();
    v.sort();
    v
}

async fn migrate(
    s: &mut SessionServiceClient<Channel>,
    version: u32,
) -> Result<pb::MigrateSessionResponse, tonic::Status> {
    s.migrate_session(pb::MigrateSessionRequest { session_id: "walk".into(), ontology_version: version })
        .await
        .map(|r| r.into_inner())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_moves_to_a_newer_version_by_iri_or_is_refused_naming_what_is_missing() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path()).await;
    let (mut o, mut s) =
        (OntologyServiceClient::new(server.channel().await), SessionServiceClient::new(server.channel().await));
    assert_eq!(load(&mut o, town("", "")).await, 1);
    s.create_session(pb::CreateSessionRequest {
        ontology: "town".into(),
        session_id: "walk".into(),
        ..Default::default()
    })
    .await
    .unwrap();
    // Three corners of a square: bakery, church, kiosk.
    assert!(step(&mut s, "bakery", 0.0, 0.0).await.created);
    assert!(step(&mut s, "church", 100.0, 0.0).await.created);
    assert!(step(&mut s, "kiosk", 0.0, 100.0).await.created);
    let before = classes_by_place(&mut s).await;

    // Version 2 has no kiosk: refused, naming it; the session is untouched.
    assert_eq!(load(&mut o, town("", "Kiosk")).await, 2);
    let e = migrate(&mut s, 0).await.unwrap_err();
    assert_eq!(e.code(), Code::FailedPrecondition, "{e:?}");
    assert!(
        e.message().contains("https://example.org/town#Kiosk") && e.message().contains("version 2"),
        "{}",
        e.message()
    );
    let info = s.get_session(pb::GetSessionRequest { session_id: "walk".into() }).await.unwrap().into_inner();
    assert_eq!(info.session.unwrap().ontology_version, 1);
    assert_eq!(classes_by_place(&mut s).await, before);

    // Version 3: every class kept, and classes whose IRIs sort first added,
    // so every class id of version 1 means another class in version 3.
    let extra = "ex:Arcade rdfs:subClassOf ex:Shop ; rdfs:label \"arcade\"@en .\n\
                 ex:Atm rdfs:subClassOf ex:Shop ; rdfs:label \"cash machine\"@en .\n";
    assert_eq!(load(&mut o, town(extra, "")).await, 3);
    let moved = migrate(&mut s, 0).await.unwrap();
    assert_eq!(moved.previous_version, 1);
    let info = moved.session.unwrap();
    assert_eq!((info.ontology_version, info.place_count, info.steps), (3, 3, 3));
    assert_eq!(classes_by_place(&mut s).await, before, "the same classes, by IRI, at the same places");
    // An older version is refused; the same one changes nothing.
    assert_eq!(migrate(&mut s, 1).await.unwrap_err().code(), Code::FailedPrecondition);
    assert_eq!(migrate(&mut s, 3).await.unwrap().previous_version, 3);

    // Walking on: the church is recognised (its class re-bound, not its id).
    let back = step(&mut s, "church", 0.0, -100.0).await;
    assert!(!back.created && back.loop_closed, "{back:?}");
    assert_eq!(back.place_id, 2);
    server.stop().await;

    // After a restart: still on version 3, the same map, the walk goes on.
    let server = Server::start(dir.path()).await;
    let mut s = SessionServiceClient::new(server.channel().await);
    let info = s.get_session(pb::GetSessionRequest { session_id: "walk".into() }).await.unwrap().into_inner();
    assert_eq!(info.session.unwrap().ontology_version, 3);
    assert_eq!(classes_by_place(&mut s).await, before);
    let r = step(&mut s, "bakery", -100.0, 0.0).await;
    assert!(!r.created && r.place_id == 1, "{r:?}");
    server.stop().await;
}

//! The gRPC service against a real server on 127.0.0.1:0 with a temporary
//! RocksDB directory: a whole walk, restart equivalence, parallel sessions,
//! SPARQL golden queries and isolation, every error status, health,
//! reflection and gRPC-Web over HTTP/1.1.

use std::path::Path;

use semmap_app::HubConfig;
use semmap_grpc::pb;
use semmap_grpc::pb::ontology_service_client::OntologyServiceClient;
use semmap_grpc::pb::query_service_client::QueryServiceClient;
use semmap_grpc::pb::session_service_client::SessionServiceClient;

mod common;
use common::{Server, http1};
use tonic::Code;
use tonic::transport::Channel;

struct Clients {
    ontology: OntologyServiceClient<Channel>,
    session: SessionServiceClient<Channel>,
    query: QueryServiceClient<Channel>,
}

async fn clients(s: &Server) -> Clients {
    let ch = s.channel().await;
    Clients {
        ontology: OntologyServiceClient::new(ch.clone()),
        session: SessionServiceClient::new(ch.clone()),
        query: QueryServiceClient::new(ch),
    }
}

fn legs(legs: &[(f64, f64)]) -> Option<pb::Odometry> {
    Some(pb::Odometry {
        motion: Some(pb::odometry::Motion::Legs(pb::Legs {
            legs: legs.iter().map(|&(h, d)| pb::Leg { heading_rad: h, distance_m: d, ..Default::default() }).collect(),
        })),
    })
}

/// Legs as (heading, distance) and the words said.
type Step = (Vec<(f64, f64)>, Vec<&'static str>);

/// The square walk of tests/golden/urban_walk.json.
fn square_walk() -> Vec<Step> {
    vec![
        (vec![], vec!["bakery"]),
        (vec![(0.02, 100.0)], vec!["church"]),
        (vec![(1.60, 101.0)], vec!["chemist"]),
        (vec![(3.16, 99.0)], vec!["pizzeria"]),
        (vec![(4.70, 98.0)], vec!["traffic lights"]),
        (vec![(0.03, 103.0)], vec!["Chiesa"]),
        (vec![(1.58, 100.0)], vec!["shop"]),
        (vec![(3.12, 100.0)], vec!["restaurant"]),
        (vec![(4.72, 101.0)], vec!["stoplight", "panetteria"]),
        (vec![(0.0, 50.0), (std::f64::consts::FRAC_PI_2, 50.0)], vec!["fountain"]),
    ]
}

fn localize_req(id: &str, step: &Step) -> pb::LocalizeRequest {
    pb::LocalizeRequest {
        session_id: id.into(),
        odometry: legs(&step.0),
        labels: step.1.iter().map(|s| s.to_string()).collect(),
    }
}

fn create_request(id: &str) -> pb::CreateSessionRequest {
    pb::CreateSessionRequest {
        ontology: "urban".into(),
        params: None,
        session_id: id.into(),
        language: "en".into(),
        origin: None,
    }
}

async fn create(c: &mut Clients, id: &str) -> pb::SessionInfo {
    c.session.create_session(create_request(id)).await.unwrap().into_inner().session.unwrap()
}

async fn walk_all(c: &mut Clients, id: &str, steps: &[Step]) -> Vec<pb::LocalizeResponse> {
    let mut out = Vec::new();
    for st in steps {
        out.push(common::answer(c.session.localize(localize_req(id, st)).await.unwrap().into_inner()));
    }
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_whole_walk_through_the_api() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path()).await;
    let mut c = clients(&server).await;

    let list = c.ontology.list_ontologies(pb::ListOntologiesRequest {}).await.unwrap().into_inner();
    let names: Vec<&str> = list.ontologies.iter().map(|o| o.name.as_str()).collect();
    assert_eq!(names, ["indoor", "urban"]);

    let info = create(&mut c, "walker").await;
    assert_eq!(info.ontology, "urban");
    assert_eq!(info.graph_iri, "urn:semmap:session:walker");
    let steps = walk_all(&mut c, "walker", &square_walk()).await;
    let created: Vec<bool> = steps.iter().map(|s| s.created).collect();
    assert_eq!(created, [true, true, true, true, false, false, false, false, false, true]);
    let loops = steps.iter().filter(|s| s.loop_closed).count();
    assert_eq!(loops, 5);
    assert_eq!(steps[5].top[0].matches[0].relation.unwrap().kind, pb::RelationKind::Same as i32);
    assert_eq!(steps[6].top[0].matches[0].matched.as_ref().unwrap().label, "Pharmacy");
    assert_eq!(steps.last().unwrap().step, 10);

    let map = c.session.get_map(pb::GetMapRequest { session_id: "walker".into() }).await.unwrap().into_inner();
    assert_eq!(map.places.len(), 5);
    assert_eq!(map.current_place_id, 5);
    assert_eq!(map.steps, 10);
    let p1 = &map.places[0];
    let mut labels: Vec<&str> = p1.classes.iter().map(|c| c.ontology_class.as_ref().unwrap().label.as_str()).collect();
    labels.sort();
    assert_eq!(labels, ["Bakery", "Traffic lights"]);
    assert_eq!(p1.visits, 3);

    // The walking stream gives the same answers as Localize would.
    let twin = create(&mut c, "twin").await;
    let reqs: Vec<pb::WalkRequest> = square_walk()
        .iter()
        .map(|st| {
            let l = localize_req(&twin.id, st);
            pb::WalkRequest { session_id: l.session_id, odometry: l.odometry, labels: l.labels }
        })
        .collect();
    let mut stream = c.session.walk(tokio_stream::iter(reqs.clone())).await.unwrap().into_inner();
    let mut walked = Vec::new();
    while let Some(r) = stream.message().await.unwrap() {
        walked.push(common::answer(r.step.unwrap()));
    }
    assert_eq!(walked, steps);

    // A mistyped label and a NaN in the middle of a walk: each is answered
    // in the stream with its status, changes nothing, and the walk goes on
    // with the same answers as without them.
    let typo = create(&mut c, "typo").await;
    let mut with_typos = Vec::new();
    for (i, r) in reqs.iter().enumerate() {
        let mut r = r.clone();
        r.session_id = typo.id.clone();
        if i == 3 {
            with_typos.push(pb::WalkRequest { labels: vec!["bakerry".into()], ..r.clone() });
        }
        if i == 6 {
            with_typos.push(pb::WalkRequest {
                odometry: Some(pb::Odometry {
                    motion: Some(pb::odometry::Motion::Displacement(pb::Displacement { dx_m: f64::NAN, dy_m: 0.0 })),
                }),
                ..r.clone()
            });
        }
        with_typos.push(r);
    }
    let mut stream = c.session.walk(tokio_stream::iter(with_typos)).await.unwrap().into_inner();
    let (mut answered, mut refused) = (Vec::new(), Vec::new());
    while let Some(r) = stream.message().await.expect("the stream is not ended by a refused step") {
        match (r.step, r.error) {
            (Some(s), None) => answered.push(common::answer(s)),
            (None, Some(e)) => refused.push((answered.len(), Code::from(e.code), e.message)),
            other => panic!("exactly one of step and error: {other:?}"),
        }
    }
    assert_eq!(answered, steps, "the refused steps changed nothing");
    assert_eq!(refused.len(), 2, "{refused:?}");
    assert_eq!((refused[0].0, refused[0].1), (3, Code::InvalidArgument));
    assert!(refused[0].2.contains("labels[0]") && refused[0].2.contains("bakerry"), "{}", refused[0].2);
    assert_eq!((refused[1].0, refused[1].1), (6, Code::InvalidArgument));
    assert!(refused[1].2.contains("dx_m"), "{}", refused[1].2);
    c.session.delete_session(pb::DeleteSessionRequest { session_id: typo.id.clone() }).await.unwrap();

    // Export in three formats, and import the Turtle as a new session.
    for (format, media) in [
        (pb::MapFormat::Turtle, "text/turtle"),
        (pb::MapFormat::JsonLd, "application/ld+json"),
        (pb::MapFormat::Geojson, "application/geo+json"),
    ] {
        let e = c
            .session
            .export_map(pb::ExportMapRequest { session_id: "walker".into(), format: format as i32 })
            .await
            .unwrap()
            .into_inner();
        assert_eq!(e.media_type, media);
        assert!(!e.content.is_empty());
        if format == pb::MapFormat::Geojson {
            let v: serde_json::Value = serde_json::from_slice(&e.content).unwrap();
            let points = v["features"].as_array().unwrap().iter().filter(|f| f["geometry"]["type"] == "Point").count();
            assert_eq!(points, 5);
        }
    }
    let ttl = c
        .session
        .export_map(pb::ExportMapRequest { session_id: "walker".into(), format: pb::MapFormat::Turtle as i32 })
        .await
        .unwrap()
        .into_inner()
        .content;
    let imported = c
        .session
        .import_map(pb::ImportMapRequest {
            content: ttl,
            format: pb::MapFormat::Turtle as i32,
            session: Some(pb::CreateSessionRequest {
                ontology: "urban".into(),
                params: None,
                session_id: "saved".into(),
                language: String::new(),
                origin: None,
            }),
            start_place_id: 1,
        })
        .await
        .unwrap()
        .into_inner()
        .session
        .unwrap();
    assert_eq!(imported.place_count, 5);
    // Walking east from p1 on the saved map recognises the church (p2).
    let r =
        c.session.localize(localize_req("saved", &(vec![(0.0, 101.0)], vec!["church"]))).await.unwrap().into_inner();
    assert_eq!((r.place_id, r.created, r.loop_closed), (2, false, true));

    let page = c
        .session
        .list_sessions(pb::ListSessionsRequest { page_size: 2, page_token: String::new() })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(page.sessions.iter().map(|s| s.id.as_str()).collect::<Vec<_>>(), ["saved", "twin"]);
    let page2 = c
        .session
        .list_sessions(pb::ListSessionsRequest { page_size: 2, page_token: page.next_page_token })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(page2.sessions.iter().map(|s| s.id.as_str()).collect::<Vec<_>>(), ["walker"]);
    assert!(page2.next_page_token.is_empty());

    c.session.delete_session(pb::DeleteSessionRequest { session_id: "twin".into() }).await.unwrap();
    let e = c.session.get_session(pb::GetSessionRequest { session_id: "twin".into() }).await.unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restart_mid_walk_changes_no_answer() {
    let walk = square_walk();
    let (first, second) = walk.split_at(6);

    let straight_dir = tempfile::tempdir().unwrap();
    let server = Server::start(straight_dir.path()).await;
    let mut c = clients(&server).await;
    create(&mut c, "w").await;
    let straight = walk_all(&mut c, "w", &walk).await;
    server.stop().await;

    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path()).await;
    let mut c = clients(&server).await;
    create(&mut c, "w").await;
    let mut interrupted = walk_all(&mut c, "w", first).await;
    drop(c);
    server.stop().await;
    let server = Server::start(dir.path()).await;
    let mut c = clients(&server).await;
    let info = c.session.get_session(pb::GetSessionRequest { session_id: "w".into() }).await.unwrap().into_inner();
    assert_eq!(info.session.unwrap().steps, first.len() as u64);
    interrupted.extend(walk_all(&mut c, "w", second).await);
    assert_eq!(interrupted, straight, "a restarted session must answer exactly as an uninterrupted one");
    server.stop().await;
}

/// A 100 m square walked twice whose heading drifts 4° further
/// anticlockwise every leg: with map optimisation the closures move
/// places.
fn drifting_square() -> Vec<Step> {
    let corners = ["bakery", "church", "chemist", "supermarket"];
    (0..9usize)
        .map(|k| {
            let heading = (k as f64 - 1.0) * std::f64::consts::FRAC_PI_2 + 4f64.to_radians() * k as f64;
            let legs = if k == 0 { vec![] } else { vec![(heading, 100.0)] };
            (legs, vec![corners[k % 4]])
        })
        .collect()
}

/// With map optimisation on, a restart between closures (the snapshot and
/// the journal carry the trajectory and the moved places) answers every
/// later step, moved places included, exactly as an uninterrupted server;
/// GetMap and SPARQL show the positions the last answers gave.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restart_with_map_optimisation_changes_no_answer() {
    let walk = drifting_square();
    let (first, second) = walk.split_at(6);
    let create_optimising = |c: &mut Clients| {
        let mut s = c.session.clone();
        async move {
            s.create_session(pb::CreateSessionRequest {
                ontology: "urban".into(),
                params: Some(pb::EngineParams {
                    map_optimisation: Some(true),
                    gate_sigmas: Some(4.0),
                    ..Default::default()
                }),
                session_id: "o".into(),
                language: "en".into(),
                origin: None,
            })
            .await
            .unwrap();
        }
    };

    let straight_dir = tempfile::tempdir().unwrap();
    let server = Server::start(straight_dir.path()).await;
    let mut c = clients(&server).await;
    create_optimising(&mut c).await;
    let straight = walk_all(&mut c, "o", &walk).await;
    server.stop().await;
    assert!(straight[4].closure.as_ref().is_some_and(|k| k.accepted), "{:?}", straight[4]);
    assert!(!straight[4].moved.is_empty());

    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path()).await;
    let mut c = clients(&server).await;
    create_optimising(&mut c).await;
    let mut interrupted = walk_all(&mut c, "o", first).await;
    drop(c);
    server.stop().await;
    let server = Server::start(dir.path()).await;
    let mut c = clients(&server).await;
    interrupted.extend(walk_all(&mut c, "o", second).await);
    assert_eq!(interrupted, straight, "a restarted session must answer exactly as an uninterrupted one");
    let map = c.session.get_map(pb::GetMapRequest { session_id: "o".into() }).await.unwrap().into_inner();
    let mut said = std::collections::BTreeMap::new();
    for r in &straight {
        for m in &r.moved {
            said.insert(m.place_id, m.position.unwrap());
        }
    }
    for (id, at) in said {
        let p = map.places.iter().find(|p| p.id == id).unwrap();
        assert_eq!(p.position.unwrap(), at, "place {id}");
        // And SPARQL over the session's graph sees it there, to the bit
        // (`{:e}` writes the shortest text that reads back as the same
        // double).
        let q = format!(
            "PREFIX smm: <https://w3id.org/semmap/vocab#> PREFIX xsd: <http://www.w3.org/2001/XMLSchema#> \
             ASK {{ ?p smm:placeId {id} ; smm:x ?x ; smm:y ?y \
             FILTER(?x = \"{:e}\"^^xsd:double && ?y = \"{:e}\"^^xsd:double) }}",
            at.x_m, at.y_m
        );
        let (ask, _) = query_text(&mut c, &q, &["o"], pb::ResultFormat::Json).await.unwrap();
        assert!(ask.contains("true"), "SPARQL sees place {id} where the last answer put it: {ask}");
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn many_sessions_in_parallel_each_get_their_own_map() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path()).await;
    let c = clients(&server).await;
    let mut tasks = Vec::new();
    for k in 0..16 {
        let mut c = Clients { ontology: c.ontology.clone(), session: c.session.clone(), query: c.query.clone() };
        tasks.push(tokio::spawn(async move {
            let id = format!("p{k}");
            create(&mut c, &id).await;
            walk_all(&mut c, &id, &square_walk()).await
        }));
    }
    let mut results = Vec::new();
    for t in tasks {
        results.push(t.await.unwrap());
    }
    for r in &results[1..] {
        assert_eq!(r, &results[0], "the same walk gives the same answers in every session");
    }
    let mut c = c;
    let list = c
        .session
        .list_sessions(pb::ListSessionsRequest { page_size: 100, page_token: String::new() })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(list.sessions.len(), 16);
    assert!(list.sessions.iter().all(|s| s.steps == 10 && s.place_count == 5));
    server.stop().await;
}

async fn query_text(
    c: &mut Clients,
    q: &str,
    sessions: &[&str],
    format: pb::ResultFormat,
) -> Result<(String, u64), tonic::Status> {
    let mut stream = c
        .query
        .query(pb::QueryRequest {
            query: q.into(),
            sessions: sessions.iter().map(|s| s.to_string()).collect(),
            ontologies: vec!["urban".into()],
            format: format as i32,
            timeout_ms: 0,
            row_limit: 0,
            commit_tokens: Vec::new(),
        })
        .await?
        .into_inner();
    let mut data = Vec::new();
    let mut rows = 0;
    while let Some(chunk) = stream.message().await? {
        data.extend(chunk.data);
        if chunk.last {
            rows = chunk.row_count;
        }
    }
    Ok((String::from_utf8(data).unwrap(), rows))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sparql_golden_queries_and_isolation() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path()).await;
    let mut c = clients(&server).await;
    // golden-a is georeferenced (tests/queries/places_east.rq), golden-b not.
    let genoa = pb::GeoOrigin { latitude_deg: 44.40725, longitude_deg: 8.93389, ..Default::default() };
    c.session
        .create_session(pb::CreateSessionRequest { origin: Some(genoa), ..create_request("golden-a") })
        .await
        .unwrap();
    walk_all(&mut c, "golden-a", &square_walk()).await;
    create(&mut c, "golden-b").await;
    walk_all(&mut c, "golden-b", &square_walk()[..3]).await;

    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/queries");
    let mut names: Vec<_> = std::fs::read_dir(&root)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "rq"))
        .collect();
    names.sort();
    assert!(names.len() >= 5);
    for rq in names {
        let q = std::fs::read_to_string(&rq).unwrap();
        let (got, _) = query_text(&mut c, &q, &["golden-a"], pb::ResultFormat::Tsv).await.unwrap();
        let expected_file = rq.with_extension("tsv");
        if std::env::var_os("SEMMAP_BLESS").is_some() {
            std::fs::write(&expected_file, &got).unwrap();
            continue;
        }
        let expected = std::fs::read_to_string(&expected_file).unwrap();
        assert_eq!(got, expected, "{}", rq.display());
    }

    // The other session's map is there, just not visible: asked for, it is.
    let (b, _) = query_text(
        &mut c,
        "PREFIX smm: <https://w3id.org/semmap/vocab#> SELECT ?id WHERE { ?s smm:sessionId ?id }",
        &["golden-b"],
        pb::ResultFormat::Tsv,
    )
    .await
    .unwrap();
    assert_eq!(b, "?id\n\"golden-b\"\n");

    // Other formats and forms.
    let (json, rows) = query_text(
        &mut c,
        "PREFIX smm: <https://w3id.org/semmap/vocab#> SELECT ?p WHERE { ?p a smm:Place }",
        &["golden-a"],
        pb::ResultFormat::Json,
    )
    .await
    .unwrap();
    assert_eq!(rows, 5);
    assert_eq!(
        serde_json::from_str::<serde_json::Value>(&json).unwrap()["results"]["bindings"].as_array().unwrap().len(),
        5
    );
    let (ask, _) = query_text(&mut c, "ASK { ?s ?p ?o }", &["golden-a"], pb::ResultFormat::Unspecified).await.unwrap();
    assert!(ask.contains("true"));
    let (ttl, triples) = query_text(
        &mut c,
        "PREFIX smm: <https://w3id.org/semmap/vocab#> CONSTRUCT { ?p smm:x ?x } WHERE { ?p smm:x ?x }",
        &["golden-a"],
        pb::ResultFormat::Turtle,
    )
    .await
    .unwrap();
    assert_eq!(triples, 5);
    assert!(ttl.contains("vocab#x"));
    server.stop().await;
}

fn assert_status(r: Result<impl std::fmt::Debug, tonic::Status>, code: Code, needle: &str) {
    let e = r.unwrap_err();
    assert_eq!(e.code(), code, "{e:?}");
    assert!(e.message().contains(needle), "{:?} does not mention {needle:?}", e.message());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_error_has_its_status_and_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start_with(
        dir.path(),
        HubConfig { query_timeout: std::time::Duration::from_millis(300), row_limit: 50, ..Default::default() },
        Default::default(),
    )
    .await;
    let mut c = clients(&server).await;
    create(&mut c, "e").await;
    walk_all(&mut c, "e", &square_walk()[..3]).await;
    let snapshot = |m: pb::GetMapResponse| format!("{m:?}");
    let before = snapshot(c.session.get_map(pb::GetMapRequest { session_id: "e".into() }).await.unwrap().into_inner());

    let nan = pb::LocalizeRequest {
        session_id: "e".into(),
        odometry: Some(pb::Odometry {
            motion: Some(pb::odometry::Motion::Displacement(pb::Displacement { dx_m: f64::NAN, dy_m: 0.0 })),
        }),
        labels: vec!["bakery".into()],
    };
    assert_status(c.session.localize(nan).await, Code::InvalidArgument, "dx_m");
    let inf = localize_req("e", &(vec![(0.0, f64::INFINITY)], vec!["bakery"]));
    assert_status(c.session.localize(inf).await, Code::InvalidArgument, "legs[0].distance_m");
    let unknown = localize_req("e", &(vec![(0.0, 10.0)], vec!["bakrey"]));
    assert_status(c.session.localize(unknown).await, Code::InvalidArgument, "did you mean \"Bakery\"");
    let none = localize_req("e", &(vec![(0.0, 10.0)], vec![]));
    assert_status(c.session.localize(none).await, Code::InvalidArgument, "labels");
    let ghost = localize_req("ghost", &(vec![(0.0, 10.0)], vec!["bakery"]));
    assert_status(c.session.localize(ghost).await, Code::NotFound, "ghost");
    let after = snapshot(c.session.get_map(pb::GetMapRequest { session_id: "e".into() }).await.unwrap().into_inner());
    assert_eq!(before, after, "rejected steps changed the map");

    let bad_params = pb::CreateSessionRequest {
        ontology: "urban".into(),
        params: Some(pb::EngineParams { threshold: Some(1.5), ..Default::default() }),
        session_id: "bad".into(),
        language: String::new(),
        origin: None,
    };
    assert_status(c.session.create_session(bad_params).await, Code::InvalidArgument, "threshold = 1.5");
    let bad_gain = pb::CreateSessionRequest {
        ontology: "urban".into(),
        params: Some(pb::EngineParams { heading_gain: Some(2.0), ..Default::default() }),
        session_id: "gain".into(),
        language: String::new(),
        origin: None,
    };
    assert_status(c.session.create_session(bad_gain).await, Code::InvalidArgument, "heading_gain = 2");
    let gain = pb::CreateSessionRequest {
        ontology: "urban".into(),
        params: Some(pb::EngineParams { heading_gain: Some(0.3), ..Default::default() }),
        session_id: "gain".into(),
        language: String::new(),
        origin: None,
    };
    let info = c.session.create_session(gain).await.unwrap().into_inner().session.unwrap();
    assert!(info.params_json.contains("\"heading_gain\":0.3"), "{}", info.params_json);
    c.session.delete_session(pb::DeleteSessionRequest { session_id: "gain".into() }).await.unwrap();
    let bad_id = pb::CreateSessionRequest { ontology: "urban".into(), session_id: "a b".into(), ..Default::default() };
    assert_status(c.session.create_session(bad_id).await, Code::InvalidArgument, "session_id");
    let no_onto = pb::CreateSessionRequest { ontology: "mars".into(), ..Default::default() };
    assert_status(c.session.create_session(no_onto).await, Code::NotFound, "mars");
    let dup = pb::CreateSessionRequest { ontology: "urban".into(), session_id: "e".into(), ..Default::default() };
    assert_status(c.session.create_session(dup).await, Code::AlreadyExists, "\"e\"");

    let broken = pb::LoadOntologyRequest {
        name: "broken".into(),
        content: b"@prefix ex: <http://e/> .\nex:a ex:b .\n".to_vec(),
        format: pb::RdfFormat::Turtle as i32,
        file_name: String::new(),
        ..Default::default()
    };
    assert_status(c.ontology.load_ontology(broken).await, Code::InvalidArgument, "line 2");
    let cyclic = pb::LoadOntologyRequest {
        name: "cyclic".into(),
        content: std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cycle.ttl")).unwrap(),
        format: 0,
        file_name: "cycle.ttl".into(),
        ..Default::default()
    };
    // A subclass cycle is an equivalence in OWL: it loads, with a warning.
    let loaded = c.ontology.load_ontology(cyclic).await.unwrap().into_inner().ontology.unwrap();
    assert_eq!(loaded.class_count, 2, "Root, and A ≡ B ≡ C");
    assert!(
        loaded.warnings.iter().any(|w| w.contains("cycle through") && w.contains("taken as one class")),
        "{:?}",
        loaded.warnings
    );
    let five = pb::LoadOntologyRequest {
        name: "cyclic-5".into(),
        content: std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/bad/cycle_long.ttl")).unwrap(),
        format: 0,
        file_name: "cycle_long.ttl".into(),
        ..Default::default()
    };
    let loaded = c.ontology.load_ontology(five).await.unwrap().into_inner().ontology.unwrap();
    assert!(
        loaded.warnings.iter().any(|w| w.contains("and 2 more")),
        "five classes, three named: {:?}",
        loaded.warnings
    );
    assert_status(
        c.ontology.get_ontology(pb::GetOntologyRequest { name: "broken".into(), version: 0 }).await,
        Code::NotFound,
        "broken",
    );
    assert_status(
        c.ontology.delete_ontology(pb::DeleteOntologyRequest { name: "urban".into() }).await,
        Code::FailedPrecondition,
        "used by 1 session",
    );

    assert_status(
        query_text(&mut c, "SELEKT * WHERE {}", &["e"], pb::ResultFormat::Json).await,
        Code::InvalidArgument,
        "SPARQL",
    );
    assert_status(
        query_text(&mut c, "INSERT DATA { <urn:a> <urn:b> <urn:c> }", &["e"], pb::ResultFormat::Json).await,
        Code::FailedPrecondition,
        "read-only",
    );
    assert_status(
        query_text(&mut c, "LOAD <http://example.org/x.ttl>", &["e"], pb::ResultFormat::Json).await,
        Code::FailedPrecondition,
        "read-only",
    );
    assert_status(
        query_text(
            &mut c,
            "SELECT * WHERE { SERVICE <http://example.org/sparql> { ?s ?p ?o } }",
            &["e"],
            pb::ResultFormat::Json,
        )
        .await,
        Code::FailedPrecondition,
        "SERVICE",
    );
    assert_status(
        query_text(&mut c, "SELECT * WHERE { ?s ?p ?o }", &["e"], pb::ResultFormat::Json).await,
        Code::ResourceExhausted,
        "row limit of 50",
    );
    assert_status(
        query_text(
            &mut c,
            "SELECT (COUNT(*) AS ?n) WHERE { GRAPH <urn:semmap:vocabulary> { ?a ?b ?c . ?d ?e ?f . ?g ?h ?i . ?j ?k ?l } }",
            &["e"],
            pb::ResultFormat::Json,
        )
        .await,
        Code::DeadlineExceeded,
        "timeout",
    );
    assert_status(
        query_text(&mut c, "SELECT * WHERE {}", &["nobody"], pb::ResultFormat::Json).await,
        Code::NotFound,
        "nobody",
    );
    assert_status(
        query_text(&mut c, "SELECT * WHERE {}", &["e"], pb::ResultFormat::Turtle).await,
        Code::InvalidArgument,
        "format",
    );
    // The update did not happen.
    let (n, _) = query_text(&mut c, "ASK { <urn:a> <urn:b> <urn:c> }", &["e"], pb::ResultFormat::Json).await.unwrap();
    assert!(n.contains("false"));
    let after = snapshot(c.session.get_map(pb::GetMapRequest { session_id: "e".into() }).await.unwrap().into_inner());
    assert_eq!(before, after);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_and_reflection_answer() {
    use tonic_health::pb::health_check_response::ServingStatus;
    use tonic_health::pb::{HealthCheckRequest, health_client::HealthClient};
    use tonic_reflection::pb::v1::ServerReflectionRequest;
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;

    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path()).await;
    let ch = server.channel().await;
    let mut health = HealthClient::new(ch.clone());
    for service in ["", "semmap.v1.SessionService", "semmap.v1.QueryService", "semmap.v1.OntologyService"] {
        let r = health.check(HealthCheckRequest { service: service.into() }).await.unwrap().into_inner();
        assert_eq!(r.status, ServingStatus::Serving as i32, "{service}");
    }
    let mut refl = ServerReflectionClient::new(ch);
    let req = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut resp = refl.server_reflection_info(tokio_stream::iter([req])).await.unwrap().into_inner();
    let msg = resp.message().await.unwrap().unwrap();
    let Some(MessageResponse::ListServicesResponse(list)) = msg.message_response else { panic!("{msg:?}") };
    let names: Vec<String> = list.service.into_iter().map(|s| s.name).collect();
    for s in
        ["semmap.v1.SessionService", "semmap.v1.OntologyService", "semmap.v1.QueryService", "grpc.health.v1.Health"]
    {
        assert!(names.iter().any(|n| n == s), "{s} missing from {names:?}");
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn grpc_web_over_http1_with_cors() {
    use prost::Message;
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path()).await;
    let origin = "http://127.0.0.1:5173";

    let (head, _) = http1(
        server.addr,
        format!(
            "OPTIONS /semmap.v1.OntologyService/Relate HTTP/1.1\r\nHost: {}\r\nOrigin: {origin}\r\nAccess-Control-Request-Method: POST\r\nAccess-Control-Request-Headers: content-type,x-grpc-web,x-user-agent\r\nConnection: close\r\n\r\n",
            server.addr
        )
        .into_bytes(),
    )
    .await;
    assert!(head.starts_with("http/1.1 200"), "{head}");
    assert!(head.contains(&format!("access-control-allow-origin: {origin}")), "{head}");
    assert!(head.contains("x-grpc-web"), "{head}");

    let msg = pb::RelateRequest {
        ontology: "urban".into(),
        a: "supermarket".into(),
        b: "bakery".into(),
        language: String::new(),
    }
    .encode_to_vec();
    let mut frame = vec![0u8];
    frame.extend((msg.len() as u32).to_be_bytes());
    frame.extend(&msg);
    let mut req = format!(
        "POST /semmap.v1.OntologyService/Relate HTTP/1.1\r\nHost: {}\r\nOrigin: {origin}\r\nContent-Type: application/grpc-web+proto\r\nX-Grpc-Web: 1\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        server.addr,
        frame.len()
    )
    .into_bytes();
    req.extend(frame);
    let (head, body) = http1(server.addr, req).await;
    assert!(head.starts_with("http/1.1 200"), "{head}");
    assert!(head.contains("application/grpc-web"), "{head}");
    assert!(head.contains("access-control-expose-headers"), "{head}");
    assert_eq!(body[0], 0, "first frame is data");
    let len = u32::from_be_bytes(body[1..5].try_into().unwrap()) as usize;
    let reply = pb::RelateResponse::decode(&body[5..5 + len]).unwrap();
    assert_eq!(reply.relation.unwrap().kind, pb::RelationKind::Sibling as i32);
    assert_eq!(reply.likelihood, 0.25);
    let trailer = &body[5 + len..];
    assert_eq!(trailer[0], 0x80, "then the trailers frame");
    assert!(String::from_utf8_lossy(&trailer[5..]).contains("grpc-status:0"));
    server.stop().await;
}

/// On a lone server every answered step is in memory: a query carrying a
/// step's commit token runs at once; a token is checked (its form, that the
/// query names its session) and one ahead of the session, which this
/// server's log never had, is FAILED_PRECONDITION, not a wait.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_query_with_a_commit_token_sees_its_step_and_a_bad_token_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path()).await;
    let mut c = clients(&server).await;
    create(&mut c, "t").await;
    create(&mut c, "u").await;
    let mut tokens = Vec::new();
    for st in square_walk().iter().take(3) {
        let r = c.session.localize(localize_req("t", st)).await.unwrap().into_inner();
        tokens.push(r.commit_token);
    }
    let lsn = |t: &str| t.strip_prefix("t@").and_then(|l| l.parse::<u64>().ok()).expect("t@<lsn>");
    assert!(lsn(&tokens[0]) < lsn(&tokens[1]) && lsn(&tokens[1]) < lsn(&tokens[2]), "{tokens:?}");
    let query = |tokens: Vec<String>, sessions: Vec<String>| pb::QueryRequest {
        query: "PREFIX smm: <https://w3id.org/semmap/vocab#> SELECT ?n WHERE { ?m smm:steps ?n }".into(),
        sessions,
        format: pb::ResultFormat::Tsv as i32,
        commit_tokens: tokens,
        ..Default::default()
    };
    let run = |req: pb::QueryRequest| {
        let mut q = c.query.clone();
        async move {
            let mut stream = q.query(req).await?.into_inner();
            let mut data = Vec::new();
            while let Some(chunk) = stream.message().await? {
                data.extend(chunk.data);
            }
            Ok::<String, tonic::Status>(String::from_utf8(data).unwrap())
        }
    };
    let out = run(query(tokens.clone(), vec!["t".into()])).await.unwrap();
    assert!(out.lines().nth(1).is_some_and(|l| l.contains('3')), "{out}");

    let e = run(query(vec![tokens[0].clone()], vec!["u".into()])).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
    assert!(e.message().contains("commit_tokens[0]") && e.message().contains("session \"t\""), "{e:?}");
    for bad in ["t", "t@", "t@0", "t@-1", "@5", "t u@5"] {
        let e = run(query(vec![tokens[0].clone(), bad.into()], vec!["t".into()])).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{bad:?}: {e:?}");
        assert!(e.message().contains("commit_tokens[1]") && e.message().contains(bad), "{bad:?}: {e:?}");
    }
    let ahead = format!("t@{}", lsn(&tokens[2]) + 1000);
    let e = run(query(vec![ahead.clone()], vec!["t".into()])).await.unwrap_err();
    assert_eq!(e.code(), Code::FailedPrecondition, "{e:?}");
    assert!(e.message().contains(&ahead), "{e:?}");
    server.stop().await;
}

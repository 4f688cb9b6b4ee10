//! An ontology version's identity is its graph's, not its bytes'
//! (RDFC-1.0 canonical hash, sophia), reasoning at load changes what the
//! index takes as direct parents (and survives a restart), and a map
//! exported and imported again is the same graph (sophia's isomorphism):
//! all through a real server on 127.0.0.1:0 with its RocksDB store.

use std::f64::consts::{FRAC_PI_2, PI};

use oxigraph::model::{NamedNode, Quad};
use semmap_grpc::pb;
use semmap_grpc::pb::ontology_service_client::OntologyServiceClient;
use semmap_grpc::pb::session_service_client::SessionServiceClient;
use semmap_ontology::RdfFormat;
use tonic::transport::Channel;

mod common;
use common::Server;

/// A small ontology whose structure reasoning changes: a sub-property of
/// `rdfs:subClassOf` (RDFS: Kitchen ⊑ Room), an asserted shortcut
/// (Bedroom ⊑ Location beside Bedroom ⊑ Room ⊑ Space ⊑ Location), and a
/// union (OWL 2 RL: Storey ⊑ Level).
const HOUSE: &str = "@prefix ex: <https://example.org/house#> .\n\
    @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n@prefix owl: <http://www.w3.org/2002/07/owl#> .\n\
    ex:Location a owl:Class ; rdfs:label \"location\"@en .\n\
    ex:Space rdfs:subClassOf ex:Location ; rdfs:label \"space\"@en .\n\
    ex:Room rdfs:subClassOf ex:Space ; rdfs:label \"room\"@en .\n\
    ex:Bedroom rdfs:subClassOf ex:Room , ex:Location ; rdfs:label \"bedroom\"@en .\n\
    ex:narrower rdfs:subPropertyOf rdfs:subClassOf .\n\
    ex:Kitchen ex:narrower ex:Room ; a owl:Class ; rdfs:label \"kitchen\"@en .\n\
    ex:Storey a owl:Class ; rdfs:label \"storey\"@en .\n\
    ex:Attic a owl:Class ; rdfs:label \"attic\"@en .\n\
    ex:Level owl:unionOf ( ex:Storey ex:Attic ) ; a owl:Class ; rdfs:label \"level\"@en .\n";

fn load(name: &str, content: &[u8], format: pb::RdfFormat, reasoning: pb::Reasoning) -> pb::LoadOntologyRequest {
    pb::LoadOntologyRequest {
        name: name.into(),
        content: content.to_vec(),
        format: format as i32,
        reasoning: reasoning as i32,
        preferred_namespaces: Vec::new(),
        ..Default::default()
    }
}

async fn relation(c: &mut OntologyServiceClient<Channel>, ontology: &str, a: &str, b: &str) -> (i32, u32) {
    let r = c
        .relate(pb::RelateRequest { ontology: ontology.into(), a: a.into(), b: b.into(), ..Default::default() })
        .await
        .unwrap()
        .into_inner();
    let rel = r.relation.unwrap();
    (rel.kind, rel.hops)
}

/// N-Triples of `quads`, in reverse order: another document of one graph.
fn ntriples_reversed(quads: &[Quad]) -> String {
    quads.iter().rev().map(|q| format!("{} {} {} .\n", q.subject, q.predicate, q.object)).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_same_graph_in_another_syntax_is_the_same_version() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path()).await;
    let mut c = OntologyServiceClient::new(server.channel().await);
    let urban = semmap_ontology::bundled("urban").unwrap();
    let preloaded = c
        .get_ontology(pb::GetOntologyRequest { name: "urban".into(), version: 0 })
        .await
        .unwrap()
        .into_inner()
        .ontology
        .unwrap();
    assert_eq!(
        preloaded.content_hash,
        semmap_ontology::canonical_hash_of_document(urban.as_bytes(), RdfFormat::Turtle).unwrap()
    );
    assert_eq!(preloaded.reasoning, pb::Reasoning::None as i32);

    // The bundled Turtle as N-Triples, statements reversed: unchanged.
    let graph = NamedNode::new("urn:test:g").unwrap();
    let quads = semmap_ontology::parse(urban.as_bytes(), RdfFormat::Turtle, &graph).unwrap();
    let again = c
        .load_ontology(load(
            "urban",
            ntriples_reversed(&quads).as_bytes(),
            pb::RdfFormat::NTriples,
            pb::Reasoning::None,
        ))
        .await
        .unwrap()
        .into_inner();
    assert!(again.unchanged);
    let info = again.ontology.unwrap();
    assert_eq!((info.version, &info.content_hash), (preloaded.version, &preloaded.content_hash));

    // One triple fewer is another graph: a new version, marked changed.
    let fewer = ntriples_reversed(&quads[1..]);
    let changed = c
        .load_ontology(load("urban", fewer.as_bytes(), pb::RdfFormat::NTriples, pb::Reasoning::None))
        .await
        .unwrap()
        .into_inner();
    assert!(!changed.unchanged);
    let info = changed.ontology.unwrap();
    assert_eq!(info.version, preloaded.version + 1);
    assert_ne!(info.content_hash, preloaded.content_hash);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reasoning_at_load_changes_the_parents_and_survives_a_restart() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path()).await;
    let mut c = OntologyServiceClient::new(server.channel().await);
    let (child, descendant, unrelated) =
        (pb::RelationKind::Child as i32, pb::RelationKind::Descendant as i32, pb::RelationKind::Unrelated as i32);

    let mut infos = Vec::new();
    for (name, level) in [("plain", pb::Reasoning::None), ("rdfs", pb::Reasoning::Rdfs), ("owl", pb::Reasoning::OwlRl)]
    {
        let r = c.load_ontology(load(name, HOUSE.as_bytes(), pb::RdfFormat::Turtle, level)).await.unwrap().into_inner();
        assert!(!r.unchanged);
        let info = r.ontology.unwrap();
        assert_eq!(info.reasoning, level as i32);
        infos.push(info);
    }
    assert_eq!(infos[0].entailed_triples, 0);
    assert!(infos[1].entailed_triples > 0 && infos[2].entailed_triples > infos[1].entailed_triples, "{infos:?}");
    assert_eq!(infos[1].triple_count, infos[0].triple_count + infos[1].entailed_triples);
    // What is stored differs, so the identities do.
    assert_ne!(infos[0].content_hash, infos[1].content_hash);
    assert_ne!(infos[1].content_hash, infos[2].content_hash);

    let check = |c: &mut OntologyServiceClient<Channel>| {
        let mut c = c.clone();
        async move {
            // As asserted: the kitchen's sub-property edge means nothing, the
            // bedroom's shortcut is a parent, the union no superclass.
            assert_eq!(relation(&mut c, "plain", "kitchen", "room").await.0, unrelated);
            assert_eq!(relation(&mut c, "plain", "bedroom", "location").await, (child, 1));
            assert_eq!(relation(&mut c, "plain", "storey", "level").await.0, unrelated);
            // RDFS: the kitchen is a room; the shortcut is implied by
            // bedroom ⊑ room ⊑ space ⊑ location, so it is no parent.
            assert_eq!(relation(&mut c, "rdfs", "kitchen", "room").await, (child, 1));
            assert_eq!(relation(&mut c, "rdfs", "bedroom", "location").await, (descendant, 3));
            assert_eq!(relation(&mut c, "rdfs", "storey", "level").await.0, unrelated);
            // OWL 2 RL: also the union.
            assert_eq!(relation(&mut c, "owl", "storey", "level").await, (child, 1));
            assert_eq!(relation(&mut c, "owl", "kitchen", "room").await, (child, 1));
        }
    };
    check(&mut c).await;
    // The same document with the same level again: unchanged.
    let r = c
        .load_ontology(load("rdfs", HOUSE.as_bytes(), pb::RdfFormat::Turtle, pb::Reasoning::Rdfs))
        .await
        .unwrap()
        .into_inner();
    assert!(r.unchanged);
    assert_eq!(r.ontology.unwrap().version, 1);
    // A level that is not one: INVALID_ARGUMENT naming the field.
    let e = c
        .load_ontology(pb::LoadOntologyRequest {
            reasoning: 7,
            ..load("x", HOUSE.as_bytes(), pb::RdfFormat::Turtle, pb::Reasoning::None)
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::InvalidArgument);
    assert!(e.message().contains("reasoning: 7"), "{}", e.message());
    server.stop().await;

    // Restarted on the same store: the versions keep their level and index.
    let server = Server::start(dir.path()).await;
    let mut c = OntologyServiceClient::new(server.channel().await);
    let rdfs = c.get_ontology(pb::GetOntologyRequest { name: "rdfs".into(), version: 0 }).await.unwrap().into_inner();
    let rdfs = rdfs.ontology.unwrap();
    assert_eq!(
        (rdfs.reasoning, rdfs.entailed_triples, &rdfs.content_hash),
        (infos[1].reasoning, infos[1].entailed_triples, &infos[1].content_hash)
    );
    check(&mut c).await;
    server.stop().await;
}

/// The triples of a map document, read as Turtle, with `from` (a session
/// id) renamed `to` in IRIs and literals, and the walker's state left out
/// (creation time, steps, current place, belief: ImportMap starts a new walk
/// at `start_place_id` by definition): the map, which must survive an export
/// and an import unchanged.
fn map_graph(turtle: &[u8], from: &str, to: &str) -> Vec<Quad> {
    let text = String::from_utf8(turtle.to_vec()).unwrap();
    let text = text
        .replace(&format!("session:{from}"), &format!("session:{to}"))
        .replace(&format!("\"{from}\""), &format!("\"{to}\""));
    let g = NamedNode::new("urn:test:map").unwrap();
    semmap_ontology::parse(text.as_bytes(), RdfFormat::Turtle, &g)
        .unwrap()
        .into_iter()
        .filter(|q| {
            !["#createdAt", "#steps", "#currentPlace", "#belief"].iter().any(|p| q.predicate.as_str().ends_with(p))
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_exported_map_imported_again_is_the_same_graph() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path()).await;
    let mut s = SessionServiceClient::new(server.channel().await);
    s.create_session(pb::CreateSessionRequest {
        ontology: "urban".into(),
        session_id: "walk".into(),
        ..Default::default()
    })
    .await
    .unwrap();
    // A square with a revisit: places, edges, visits, beliefs.
    for (labels, heading, length) in
        [(["bakery"], 0.0, 0.0), (["church"], 0.0, 100.0), (["pharmacy"], FRAC_PI_2, 100.0), (["bakery"], PI, 100.0)]
    {
        let legs = if length > 0.0 {
            vec![pb::Leg { heading_rad: heading, distance_m: length, ..Default::default() }]
        } else {
            vec![]
        };
        s.localize(pb::LocalizeRequest {
            session_id: "walk".into(),
            labels: labels.iter().map(|l| l.to_string()).collect(),
            odometry: Some(pb::Odometry { motion: Some(pb::odometry::Motion::Legs(pb::Legs { legs })) }),
        })
        .await
        .unwrap();
    }
    let export = |s: &mut SessionServiceClient<Channel>, id: &str| {
        let mut s = s.clone();
        let id = id.to_string();
        async move {
            s.export_map(pb::ExportMapRequest { session_id: id, format: pb::MapFormat::Turtle as i32 })
                .await
                .unwrap()
                .into_inner()
                .content
        }
    };
    let first = export(&mut s, "walk").await;
    s.import_map(pb::ImportMapRequest {
        content: first.clone(),
        format: pb::MapFormat::Turtle as i32,
        session: Some(pb::CreateSessionRequest {
            ontology: "urban".into(),
            session_id: "copy".into(),
            ..Default::default()
        }),
        start_place_id: 1,
    })
    .await
    .unwrap();
    let second = export(&mut s, "copy").await;
    let (a, b) = (map_graph(&first, "walk", "copy"), map_graph(&second, "copy", "copy"));
    assert!(a.len() > 20, "{} triples", a.len());
    let current = |v: &[u8]| {
        let g = NamedNode::new("urn:test:map").unwrap();
        let quads = semmap_ontology::parse(v, RdfFormat::Turtle, &g).unwrap();
        quads.iter().find(|q| q.predicate.as_str().ends_with("#currentPlace")).map(|q| q.object.to_string())
    };
    assert_eq!(
        current(&second).as_deref(),
        Some("<urn:semmap:session:copy:place:1>"),
        "the new walk starts where asked"
    );
    let text = |v: &[Quad]| {
        v.iter()
            .map(|q| format!("{} {} {}", q.subject, q.predicate, q.object))
            .collect::<std::collections::BTreeSet<_>>()
    };
    let (ta, tb) = (text(&a), text(&b));
    assert!(
        semmap_ontology::isomorphic(&a, &b).unwrap(),
        "the imported map is another graph: only exported {:#?}, only imported {:#?}",
        ta.difference(&tb).collect::<Vec<_>>(),
        tb.difference(&ta).collect::<Vec<_>>()
    );
    // And the check can fail: one place's label more is another graph.
    let mut c = b.clone();
    c.push(Quad::new(
        NamedNode::new("urn:test:x").unwrap(),
        NamedNode::new("urn:test:p").unwrap(),
        NamedNode::new("urn:test:y").unwrap(),
        NamedNode::new("urn:test:map").unwrap(),
    ));
    assert!(!semmap_ontology::isomorphic(&a, &c).unwrap());
    server.stop().await;
}

/// Brick's case in small: "Room" names a class in the ontology's own
/// namespace (most of its classes) and one in a namespace it imports;
/// "Zone" names two of its own.
const SHARED: &str = "@prefix b: <https://example.org/building#> .\n@prefix rec: <https://example.org/rec#> .\n\
    @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n@prefix owl: <http://www.w3.org/2002/07/owl#> .\n\
    b:Location a owl:Class ; rdfs:label \"location\"@en .\n\
    b:Room rdfs:subClassOf b:Location ; rdfs:label \"room\"@en .\n\
    b:Zone1 rdfs:subClassOf b:Location ; rdfs:label \"zone\"@en .\n\
    b:Zone2 rdfs:subClassOf b:Location ; rdfs:label \"zone\"@en .\n\
    rec:Space a owl:Class ; rdfs:label \"space\"@en .\n\
    rec:Room rdfs:subClassOf rec:Space ; rdfs:label \"room\"@en .\n";

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_label_of_several_namespaces_is_the_preferred_ones_or_refused_never_a_silent_pick() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path()).await;
    let mut c = OntologyServiceClient::new(server.channel().await);
    let mut s = SessionServiceClient::new(server.channel().await);
    let info = c.load_ontology(load("b", SHARED.as_bytes(), pb::RdfFormat::Turtle, pb::Reasoning::None)).await.unwrap();
    assert_eq!(info.into_inner().ontology.unwrap().preferred_namespaces, ["https://example.org/building#"]);
    let resolve = |c: &mut OntologyServiceClient<Channel>, ontology: &str, label: &str| {
        let mut c = c.clone();
        let (ontology, label) = (ontology.to_string(), label.to_string());
        async move {
            let r = c
                .resolve_label(pb::ResolveLabelRequest { ontology, label, ..Default::default() })
                .await
                .unwrap()
                .into_inner();
            (r.classes.iter().map(|k| k.iri.clone()).collect::<Vec<_>>(), r.ambiguous)
        }
    };
    // The own namespace decides "room"; Relate uses the same class.
    assert_eq!(
        resolve(&mut c, "b", "room").await,
        (vec!["https://example.org/building#Room".to_string(), "https://example.org/rec#Room".to_string()], 0)
    );
    assert_eq!(relation(&mut c, "b", "room", "location").await.0, pb::RelationKind::Child as i32);
    // Nothing decides "zone": listed as ambiguous, refused by Relate and
    // by Localize (naming both), which changes nothing.
    let (zones, ambiguous) = resolve(&mut c, "b", "zone").await;
    assert_eq!((zones.len(), ambiguous), (2, 2));
    let e = c
        .relate(pb::RelateRequest { ontology: "b".into(), a: "zone".into(), b: "room".into(), ..Default::default() })
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::FailedPrecondition, "{e:?}");
    assert!(
        e.message().contains("https://example.org/building#Zone1") && e.message().contains("Zone2"),
        "{}",
        e.message()
    );
    s.create_session(pb::CreateSessionRequest { ontology: "b".into(), session_id: "w".into(), ..Default::default() })
        .await
        .unwrap();
    let e = s
        .localize(pb::LocalizeRequest { session_id: "w".into(), labels: vec!["zone".into()], odometry: None })
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::FailedPrecondition, "{e:?}");
    let steps = s.get_session(pb::GetSessionRequest { session_id: "w".into() }).await.unwrap().into_inner();
    assert_eq!(steps.session.unwrap().steps, 0);
    // Said by IRI, it is one class.
    let zone1 = "https://example.org/building#Zone1";
    assert_eq!(relation(&mut c, "b", zone1, "location").await.0, pb::RelationKind::Child as i32);
    // Loaded preferring the imported namespace: "room" is REC's, and stays
    // so after a restart.
    let mut req = load("r", SHARED.as_bytes(), pb::RdfFormat::Turtle, pb::Reasoning::None);
    req.preferred_namespaces = vec!["https://example.org/rec#".into()];
    let info = c.load_ontology(req).await.unwrap().into_inner().ontology.unwrap();
    assert_eq!(info.preferred_namespaces, ["https://example.org/rec#"]);
    assert_eq!(relation(&mut c, "r", "room", "space").await.0, pb::RelationKind::Child as i32);
    server.stop().await;
    let server = Server::start(dir.path()).await;
    let mut c = OntologyServiceClient::new(server.channel().await);
    assert_eq!(resolve(&mut c, "r", "room").await.0[0], "https://example.org/rec#Room");
    assert_eq!(relation(&mut c, "r", "room", "space").await.0, pb::RelationKind::Child as i32);
    assert_eq!(relation(&mut c, "b", "room", "location").await.0, pb::RelationKind::Child as i32);
    server.stop().await;
}

/// A load that died after writing its graph and before its registry entry
/// (the graph is bulk-loaded first) leaves a graph nothing refers to: the
/// next open clears it, and the version number is loaded as new.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_graph_left_by_a_load_that_died_is_cleared_at_open() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path()).await;
    let mut c = OntologyServiceClient::new(server.channel().await);
    c.load_ontology(load("house", HOUSE.as_bytes(), pb::RdfFormat::Turtle, pb::Reasoning::None)).await.unwrap();
    server.stop().await;
    // What dead loads wrote: house's version 2 graph, and a graph of a name
    // never loaded again, neither with a registry entry.
    let orphan = NamedNode::new("urn:semmap:ontology:house:v2").unwrap();
    let gone = NamedNode::new("urn:semmap:ontology:gone:v1").unwrap();
    let ghost = NamedNode::new("https://example.org/house#Ghost").unwrap();
    {
        let store = oxigraph::store::Store::open(dir.path()).unwrap();
        for g in [&orphan, &gone] {
            let label = oxigraph::model::Literal::new_simple_literal("ghost");
            store.insert(&Quad::new(ghost.clone(), oxigraph::model::vocab::rdfs::LABEL, label, g.clone())).unwrap();
        }
        store.flush().unwrap();
    }
    // Opened: both cleared before anything runs.
    Server::start(dir.path()).await.stop().await;
    {
        let store = oxigraph::store::Store::open(dir.path()).unwrap();
        assert_eq!(store.quads_for_pattern(Some(ghost.as_ref().into()), None, None, None).count(), 0);
        assert!(!store.contains_named_graph(gone.as_ref()).unwrap());
    }
    let server = Server::start(dir.path()).await;
    let mut c = OntologyServiceClient::new(server.channel().await);
    let v2 =
        c.load_ontology(load("house", SHARED.as_bytes(), pb::RdfFormat::Turtle, pb::Reasoning::None)).await.unwrap();
    let v2 = v2.into_inner().ontology.unwrap();
    assert_eq!(v2.version, 2);
    let e = c
        .relate(pb::RelateRequest {
            ontology: "house".into(),
            a: "ghost".into(),
            b: "room".into(),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::InvalidArgument, "the ghost is gone: {e:?}");
    server.stop().await;
    let store = oxigraph::store::Store::open(dir.path()).unwrap();
    assert_eq!(store.quads_for_pattern(Some(ghost.as_ref().into()), None, None, None).count(), 0);
    assert!(store.contains_named_graph(orphan.as_ref()).unwrap(), "version 2 is registered now");
}

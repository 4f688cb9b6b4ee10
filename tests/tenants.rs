//! Tenants and API tokens: a caller sees only its own sessions (another
//! tenant's are NOT_FOUND, in every RPC and in SPARQL however the query
//! names graphs), missing or unknown tokens are UNAUTHENTICATED, and
//! ontology management needs the admin scope.

use semmap_app::HubConfig;
use semmap_grpc::pb::ontology_service_client::OntologyServiceClient;
use semmap_grpc::pb::query_service_client::QueryServiceClient;
use semmap_grpc::pb::session_service_client::SessionServiceClient;
use semmap_grpc::{ServiceConfig, Tokens, pb};
use tonic::Code;
use tonic::metadata::MetadataValue;
use tonic::service::Interceptor;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;

mod common;
use common::Server;

const ALICE: &str = "alice-token-0123456789";
const BOB: &str = "bob-token-0123456789ab";
const ADMIN: &str = "admin-token-0123456789";

#[derive(Clone)]
struct Bearer(Option<&'static str>);
impl Interceptor for Bearer {
    fn call(&mut self, mut req: tonic::Request<()>) -> Result<tonic::Request<()>, tonic::Status> {
        if let Some(t) = self.0 {
            req.metadata_mut().insert("authorization", MetadataValue::try_from(format!("Bearer {t}")).unwrap());
        }
        Ok(req)
    }
}

type Sess = SessionServiceClient<InterceptedService<Channel, Bearer>>;
type Onto = OntologyServiceClient<InterceptedService<Channel, Bearer>>;
type Query = QueryServiceClient<InterceptedService<Channel, Bearer>>;

fn as_(ch: &Channel, token: Option<&'static str>) -> (Sess, Onto, Query) {
    (
        SessionServiceClient::with_interceptor(ch.clone(), Bearer(token)),
        OntologyServiceClient::with_interceptor(ch.clone(), Bearer(token)),
        QueryServiceClient::with_interceptor(ch.clone(), Bearer(token)),
    )
}

fn step(id: &str, label: &str) -> pb::LocalizeRequest {
    pb::LocalizeRequest { session_id: id.into(), odometry: None, labels: vec![label.into()] }
}

async fn select(q: &mut Query, text: &str, sessions: &[&str]) -> Result<String, tonic::Status> {
    let req = pb::QueryRequest {
        query: text.into(),
        sessions: sessions.iter().map(|s| s.to_string()).collect(),
        format: pb::ResultFormat::Tsv as i32,
        ..Default::default()
    };
    let mut stream = q.query(req).await?.into_inner();
    let mut out = Vec::new();
    while let Some(c) = stream.message().await? {
        out.extend(c.data);
    }
    Ok(String::from_utf8(out).unwrap())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tenants_see_only_their_own_sessions() {
    let tokens = Tokens::parse(&format!("# test tokens\n{ALICE} alice\n{BOB} bob\n{ADMIN} ops admin\n")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start_with(
        dir.path(),
        HubConfig::default(),
        ServiceConfig { tokens: Some(tokens), ..Default::default() },
    )
    .await;
    let ch = server.channel().await;
    let (mut alice, mut alice_onto, mut alice_q) = as_(&ch, Some(ALICE));
    let (mut bob, _, mut bob_q) = as_(&ch, Some(BOB));
    let (mut nobody, _, _) = as_(&ch, None);
    let (mut forger, _, _) = as_(&ch, Some("not-a-token-0123456789"));
    let (_, mut admin_onto, _) = as_(&ch, Some(ADMIN));

    // No token, or a wrong one: UNAUTHENTICATED, and nothing is revealed.
    let e = nobody.list_sessions(pb::ListSessionsRequest::default()).await.unwrap_err();
    assert_eq!(e.code(), Code::Unauthenticated);
    let e = forger.list_sessions(pb::ListSessionsRequest::default()).await.unwrap_err();
    assert_eq!(e.code(), Code::Unauthenticated);
    assert!(!e.message().contains("not-a-token"), "{}", e.message());

    // The same id in two tenants is two sessions.
    for c in [&mut alice, &mut bob] {
        c.create_session(pb::CreateSessionRequest {
            ontology: "urban".into(),
            session_id: "walk".into(),
            ..Default::default()
        })
        .await
        .unwrap();
    }
    alice
        .create_session(pb::CreateSessionRequest {
            ontology: "urban".into(),
            session_id: "secret".into(),
            ..Default::default()
        })
        .await
        .unwrap();
    alice.localize(step("walk", "bakery")).await.unwrap();
    alice.localize(step("secret", "church")).await.unwrap();
    let bob_map = bob.get_map(pb::GetMapRequest { session_id: "walk".into() }).await.unwrap().into_inner();
    assert_eq!(bob_map.steps, 0, "bob's 'walk' is his own");

    // Alice's other session does not exist for Bob, through every RPC.
    let e = bob.get_session(pb::GetSessionRequest { session_id: "secret".into() }).await.unwrap_err();
    assert_eq!((e.code(), e.message()), (Code::NotFound, "session \"secret\" not found"));
    assert_eq!(bob.localize(step("secret", "bakery")).await.unwrap_err().code(), Code::NotFound);
    assert_eq!(
        bob.get_map(pb::GetMapRequest { session_id: "secret".into() }).await.unwrap_err().code(),
        Code::NotFound
    );
    let export = pb::ExportMapRequest { session_id: "secret".into(), format: 0 };
    assert_eq!(bob.export_map(export).await.unwrap_err().code(), Code::NotFound);
    let del = pb::DeleteSessionRequest { session_id: "secret".into() };
    assert_eq!(bob.delete_session(del).await.unwrap_err().code(), Code::NotFound);
    let listed = bob.list_sessions(pb::ListSessionsRequest::default()).await.unwrap().into_inner();
    assert_eq!(listed.sessions.iter().map(|s| s.id.as_str()).collect::<Vec<_>>(), ["walk"]);
    let listed = alice.list_sessions(pb::ListSessionsRequest::default()).await.unwrap().into_inner();
    assert_eq!(listed.sessions.iter().map(|s| s.id.as_str()).collect::<Vec<_>>(), ["secret", "walk"]);
    assert!(listed.sessions[0].graph_iri.contains("alice:secret"), "{}", listed.sessions[0].graph_iri);

    // SPARQL: naming Alice's session is NOT_FOUND; naming her graphs in the
    // text, in every way SPARQL allows, finds nothing of hers.
    assert_eq!(
        select(&mut bob_q, "SELECT * WHERE { ?s ?p ?o }", &["secret"]).await.unwrap_err().code(),
        Code::NotFound
    );
    let probes = [
        "SELECT ?s WHERE { ?s ?p \"secret\" }",
        "SELECT ?s FROM <urn:semmap:session:alice:secret> WHERE { ?s ?p ?o }",
        "SELECT ?s FROM NAMED <urn:semmap:session:alice:secret> WHERE { GRAPH ?g { ?s ?p ?o } }",
        "SELECT ?s WHERE { GRAPH <urn:semmap:session:alice:secret> { ?s ?p ?o } }",
        "SELECT ?s WHERE { GRAPH ?g { ?s <https://w3id.org/semmap/vocab#sessionId> ?id } FILTER(CONTAINS(STR(?g), \"alice\")) }",
        "SELECT ?s WHERE { GRAPH <urn:semmap:registry> { ?s ?p ?o } }",
        "ASK { GRAPH ?g { <urn:semmap:session:alice:secret> ?p ?o } }",
        "SELECT ?s WHERE { ?s ?p ?o FILTER(STRSTARTS(STR(?s), \"urn:semmap:session:alice\")) }",
        "CONSTRUCT { ?s ?p ?o } WHERE { GRAPH <urn:semmap:session:alice:walk> { ?s ?p ?o } }",
        "DESCRIBE <urn:semmap:session:alice:secret>",
    ];
    for q in probes {
        let out = select(&mut bob_q, q, &["walk"]).await;
        let out = match out {
            Ok(text) => text,
            Err(e) => {
                // CONSTRUCT/DESCRIBE cannot be TSV: ask again as Turtle.
                assert_eq!(e.code(), Code::InvalidArgument, "{q}: {e:?}");
                let req = pb::QueryRequest {
                    query: q.into(),
                    sessions: vec!["walk".into()],
                    format: pb::ResultFormat::NTriples as i32,
                    ..Default::default()
                };
                let mut s = bob_q.query(req).await.unwrap().into_inner();
                let mut v = Vec::new();
                while let Some(c) = s.message().await.unwrap() {
                    v.extend(c.data);
                }
                String::from_utf8(v).unwrap()
            }
        };
        assert!(!out.contains("alice"), "{q} leaked: {out}");
        assert!(!out.contains("\"true\"") && !out.trim_end().ends_with("true"), "{q}: {out}");
    }
    // Alice sees hers.
    let mine = select(
        &mut alice_q,
        "PREFIX smm: <https://w3id.org/semmap/vocab#> SELECT ?id WHERE { ?s smm:sessionId ?id }",
        &["secret"],
    )
    .await
    .unwrap();
    assert!(mine.contains("secret"), "{mine}");

    // Ontology management needs the admin scope.
    let load = pb::LoadOntologyRequest {
        name: "mine".into(),
        content: std::fs::read(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/small.ttl")).unwrap(),
        format: pb::RdfFormat::Turtle as i32,
        ..Default::default()
    };
    let e = alice_onto.load_ontology(load.clone()).await.unwrap_err();
    assert_eq!(e.code(), Code::PermissionDenied, "{e:?}");
    let e = alice_onto.delete_ontology(pb::DeleteOntologyRequest { name: "indoor".into() }).await.unwrap_err();
    assert_eq!(e.code(), Code::PermissionDenied);
    admin_onto.load_ontology(load).await.unwrap();
    admin_onto.delete_ontology(pb::DeleteOntologyRequest { name: "mine".into() }).await.unwrap();
    // Reading ontologies is for everyone with a token.
    let list = alice_onto.list_ontologies(pb::ListOntologiesRequest {}).await.unwrap().into_inner();
    assert_eq!(list.ontologies.len(), 2);
    server.stop().await;
}

#[test]
fn malformed_token_files_are_refused_without_echoing_tokens() {
    assert!(Tokens::parse("").is_err());
    let e = Tokens::parse("tiny alice").unwrap_err().to_string();
    assert!(e.contains("line 1") && e.contains("16") && !e.contains("tiny"), "{e}");
    let e = Tokens::parse("# c\nsecret-token-0123456789 bad:tenant").unwrap_err().to_string();
    assert!(e.contains("line 2") && !e.contains("secret-token"), "{e}");
    assert!(Tokens::parse("secret-token-0123456789 alice root").is_err());
    assert!(Tokens::parse("a-token-0123456789abc alice; b-token-0123456789abc bob admin").is_ok());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sessions_per_tenant_are_limited_without_touching_other_tenants() {
    let tokens = Tokens::parse(&format!("{ALICE} alice\n{BOB} bob\n")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let config = HubConfig { max_sessions_per_tenant: 2, ..Default::default() };
    let server =
        Server::start_with(dir.path(), config, ServiceConfig { tokens: Some(tokens), ..Default::default() }).await;
    let ch = server.channel().await;
    let (mut alice, _, _) = as_(&ch, Some(ALICE));
    let (mut bob, _, _) = as_(&ch, Some(BOB));
    let create =
        |id: &str| pb::CreateSessionRequest { ontology: "urban".into(), session_id: id.into(), ..Default::default() };
    alice.create_session(create("a1")).await.unwrap();
    alice.create_session(create("a2")).await.unwrap();
    let e = alice.create_session(create("a3")).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    assert!(e.message().contains("max_sessions_per_tenant") && e.message().contains("alice"), "{}", e.message());
    // The refusal created nothing, and bob's quota is his own.
    let e = alice.get_session(pb::GetSessionRequest { session_id: "a3".into() }).await.unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    bob.create_session(create("a3")).await.unwrap();
    bob.create_session(create("b2")).await.unwrap();
    // Deleting one frees a slot.
    alice.delete_session(pb::DeleteSessionRequest { session_id: "a1".into() }).await.unwrap();
    alice.create_session(create("a3")).await.unwrap();
    let listed = alice.list_sessions(pb::ListSessionsRequest::default()).await.unwrap().into_inner();
    let mut ids: Vec<String> = listed.sessions.iter().map(|s| s.id.clone()).collect();
    ids.sort();
    assert_eq!(ids, ["a2", "a3"]);
    server.stop().await;
}

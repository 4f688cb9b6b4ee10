//! Fuzz harness for request conversion (`fuzz/fuzz_targets/request_conversion.rs`,
//! and the corpus replay in `tests/fuzz_corpus.rs`): protobuf decoding,
//! the `TryFrom` conversions and validation of the handlers, and the hub
//! calls behind them, on an in-memory store.
//!
//! Input: one selector byte — the low 4 bits pick the RPC ([`RPCS`]), the
//! top bit calls as a non-admin tenant instead of the local admin — then
//! the request message in protobuf encoding. Each input gets a fresh
//! in-memory hub with the small test ontology `tiny` and a session `walk`
//! of two steps. The oracle: undecodable bytes are skipped; a refused
//! request is refused with a client-side status (never INTERNAL, UNKNOWN,
//! UNAVAILABLE or DATA_LOSS, which would mean a bad request broke
//! something) and a non-empty message, and leaves every quad of the store
//! and the `walk` map exactly as they were; an accepted request that stored
//! something must survive a restart: a new hub over the same store restores
//! every session (none quarantined) and the same `walk` map.

use std::sync::{Arc, OnceLock};
use std::time::Duration;

use prost::Message;
use tokio_util::sync::CancellationToken;
use tonic::{Code, Request};

use super::handlers::{OntologyApi, QueryApi, SessionApi};
use super::pb;
use super::pb::ontology_service_server::OntologyService;
use super::pb::query_service_server::QueryService;
use super::pb::session_service_server::SessionService;
use semmap_app::{Caller, Hub, HubConfig, MemoryLog};
use semmap_store::Storage;

/// The RPCs by selector (`selector & 0x0f`, modulo their number).
pub const RPCS: &[&str] = &[
    "Localize",
    "CreateSession",
    "ImportMap",
    "ExportMap",
    "GetMap",
    "GetSession",
    "ListSessions",
    "DeleteSession",
    "LoadOntology",
    "DeleteOntology",
    "GetOntology",
    "ResolveLabel",
    "Relate",
    "Likelihood",
    "Query",
    "MigrateSession",
];

/// The fixture ontology: a few classes, a subclass chain, an equivalence,
/// labels in two languages.
pub const TINY_ONTOLOGY: &str = r#"@prefix owl: <http://www.w3.org/2002/07/owl#> .
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
@prefix skos: <http://www.w3.org/2004/02/skos/core#> .
@prefix t: <http://example.org/tiny#> .
t:Place a owl:Class ; rdfs:label "place"@en .
t:Shop rdfs:subClassOf t:Place ; rdfs:label "shop"@en, "negozio"@it .
t:Bakery rdfs:subClassOf t:Shop ; rdfs:label "bakery"@en, "panetteria"@it ; skos:altLabel "baker"@en .
t:Chemist rdfs:subClassOf t:Shop ; rdfs:label "chemist"@en ; owl:equivalentClass t:Pharmacy .
t:Church rdfs:subClassOf t:Place ; rdfs:label "church"@en, "chiesa"@it .
t:Lights a owl:Class ; rdfs:label "traffic lights"@en .
"#;

fn runtime() -> &'static tokio::runtime::Runtime {
    static RT: OnceLock<tokio::runtime::Runtime> = OnceLock::new();
    RT.get_or_init(|| tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime"))
}

struct Fixture {
    hub: Arc<Hub>,
    /// The hub's step log, which a restart reopens.
    log: Arc<MemoryLog>,
    ontology: OntologyApi,
    session: SessionApi,
    query: QueryApi,
}

impl Fixture {
    async fn new() -> Fixture {
        let log = Arc::new(MemoryLog::new());
        let hub = Arc::new(
            Hub::open_with_log(Storage::in_memory().expect("store"), Some(log.clone()), fixture_config()).expect("hub"),
        );
        let admit = Arc::new(tokio::sync::Semaphore::new(4));
        let f = Fixture {
            ontology: OntologyApi { hub: hub.clone(), admit: admit.clone() },
            session: SessionApi {
                hub: hub.clone(),
                admit: admit.clone(),
                shutdown: CancellationToken::new(),
                max_response_bytes: 16 << 20,
                watchers: crate::watch::Watchers::new(4),
            },
            query: QueryApi { hub: hub.clone(), admit },
            hub,
            log,
        };
        let load = pb::LoadOntologyRequest {
            name: "tiny".into(),
            content: TINY_ONTOLOGY.as_bytes().to_vec(),
            format: pb::RdfFormat::Turtle as i32,
            file_name: String::new(),
            graphs: Vec::new(),
            reasoning: 0,
            preferred_namespaces: Vec::new(),
        };
        f.ontology.load_ontology(Request::new(load)).await.expect("fixture ontology");
        let create =
            pb::CreateSessionRequest { ontology: "tiny".into(), session_id: "walk".into(), ..Default::default() };
        f.session.create_session(Request::new(create)).await.expect("fixture session");
        for (heading_rad, label) in [(0.0, "bakery"), (1.57, "church")] {
            let odometry = pb::Odometry {
                motion: Some(pb::odometry::Motion::Legs(pb::Legs {
                    legs: vec![pb::Leg { heading_rad, distance_m: 100.0, ..Default::default() }],
                })),
            };
            let step =
                pb::LocalizeRequest { session_id: "walk".into(), odometry: Some(odometry), labels: vec![label.into()] };
            f.session.localize(Request::new(step)).await.expect("fixture step");
        }
        f
    }

    /// Every quad of the store, and the `walk` map as the service shows it.
    async fn snapshot(&self) -> (Vec<String>, Option<pb::GetMapResponse>) {
        let quads = self.hub.dump_rdf().expect("in-memory store");
        let map = self.session.get_map(Request::new(pb::GetMapRequest { session_id: "walk".into() })).await;
        (quads, map.ok().map(|m| m.into_inner()))
    }
}

fn request<T>(message: T, caller: &Caller) -> Request<T> {
    let mut r = Request::new(message);
    r.extensions_mut().insert(caller.clone());
    r
}

/// Decode `body` as `T` and call `$call` with it; undecodable bytes skip.
macro_rules! call {
    ($body:expr, $caller:expr, $ty:ty, $api:expr, $method:ident) => {{
        let Ok(m) = <$ty>::decode($body) else { return None };
        Some($api.$method(request(m, $caller)).await.map(|_| ()))
    }};
}

async fn dispatch(f: &Fixture, rpc: usize, body: &[u8], who: &Caller) -> Option<Result<(), tonic::Status>> {
    match rpc {
        0 => call!(body, who, pb::LocalizeRequest, f.session, localize),
        1 => call!(body, who, pb::CreateSessionRequest, f.session, create_session),
        2 => call!(body, who, pb::ImportMapRequest, f.session, import_map),
        3 => call!(body, who, pb::ExportMapRequest, f.session, export_map),
        4 => call!(body, who, pb::GetMapRequest, f.session, get_map),
        5 => call!(body, who, pb::GetSessionRequest, f.session, get_session),
        6 => call!(body, who, pb::ListSessionsRequest, f.session, list_sessions),
        7 => call!(body, who, pb::DeleteSessionRequest, f.session, delete_session),
        8 => call!(body, who, pb::LoadOntologyRequest, f.ontology, load_ontology),
        9 => call!(body, who, pb::DeleteOntologyRequest, f.ontology, delete_ontology),
        10 => call!(body, who, pb::GetOntologyRequest, f.ontology, get_ontology),
        11 => call!(body, who, pb::ResolveLabelRequest, f.ontology, resolve_label),
        12 => call!(body, who, pb::RelateRequest, f.ontology, relate),
        13 => call!(body, who, pb::LikelihoodRequest, f.ontology, likelihood),
        15 => call!(body, who, pb::MigrateSessionRequest, f.session, migrate_session),
        _ => {
            let Ok(m) = pb::QueryRequest::decode(body) else { return None };
            // A query's errors may come in the stream; drain it.
            Some(match f.query.query(request(m, who)).await {
                Err(s) => Err(s),
                Ok(stream) => {
                    use tokio_stream::StreamExt;
                    let mut stream = stream.into_inner();
                    let mut end = Ok(());
                    while let Some(item) = stream.next().await {
                        if let Err(s) = item {
                            end = Err(s);
                            break;
                        }
                    }
                    end
                }
            })
        }
    }
}

/// The fixture and its snapshot, kept between inputs while nothing changes
/// it (building one costs ~50 ms under the fuzzer's instrumentation; most
/// inputs are refused and must leave it as it was anyway).
type Kept = (Fixture, (Vec<String>, Option<pb::GetMapResponse>));

/// Run `data` as described in the module docs and check the oracle;
/// panics on a violation.
pub fn request_conversion(data: &[u8]) {
    static KEPT: std::sync::Mutex<Option<Kept>> = std::sync::Mutex::new(None);
    let Some((&selector, body)) = data.split_first() else { return };
    let rpc = usize::from(selector & 0x0f) % RPCS.len();
    let who = if selector & 0x80 != 0 { Caller { tenant: "tenant-b".into(), admin: false } } else { Caller::local() };
    // A panic below leaves the slot empty, so the next input starts afresh.
    let kept = KEPT.lock().unwrap_or_else(|e| e.into_inner()).take();
    runtime().block_on(async {
        let (f, before) = match kept {
            Some(k) => k,
            None => {
                let f = Fixture::new().await;
                let snapshot = f.snapshot().await;
                (f, snapshot)
            }
        };
        let Some(result) = dispatch(&f, rpc, body, &who).await else {
            *KEPT.lock().unwrap_or_else(|e| e.into_inner()) = Some((f, before));
            return;
        };
        let after = f.snapshot().await;
        if let Err(status) = &result {
            assert!(
                !matches!(status.code(), Code::Internal | Code::Unknown | Code::Unavailable | Code::DataLoss),
                "{} answered {:?}: {}",
                RPCS[rpc],
                status.code(),
                status.message()
            );
            assert!(!status.message().is_empty(), "{} answered {:?} with no message", RPCS[rpc], status.code());
            assert!(
                before == after,
                "{} was refused ({:?}: {}) but changed the store or the map",
                RPCS[rpc],
                status.code(),
                status.message()
            );
        }
        if before != after {
            // Something was stored: a restart must bring every session back
            // (none quarantined) and the `walk` map as the service showed it.
            restart_oracle(&f, RPCS[rpc], &after).await;
        }
        if before == after {
            *KEPT.lock().unwrap_or_else(|e| e.into_inner()) = Some((f, before));
        }
    });
}

/// "Then restart": a new hub over the same store restores every session
/// (nothing quarantined), and the `walk` map is what the old hub showed.
async fn restart_oracle(f: &Fixture, rpc: &str, after: &(Vec<String>, Option<pb::GetMapResponse>)) {
    let storage = f.hub.storage().clone();
    let log: Arc<dyn semmap_app::StepLog> = f.log.clone();
    let reopened = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        Hub::open_with_log(storage, Some(log), fixture_config())
    }));
    let hub = match reopened {
        Ok(Ok(hub)) => Arc::new(hub),
        Ok(Err(e)) => panic!("after an accepted {rpc}, a restart fails: {e}"),
        Err(_) => panic!("after an accepted {rpc}, a restart panics"),
    };
    hub.restore_all();
    let quarantined = hub.quarantined();
    assert!(quarantined.is_empty(), "after an accepted {rpc}, a restart quarantines {quarantined:?}");
    let session = SessionApi {
        hub,
        admit: Arc::new(tokio::sync::Semaphore::new(4)),
        shutdown: CancellationToken::new(),
        max_response_bytes: 16 << 20,
        watchers: crate::watch::Watchers::new(4),
    };
    let map = session.get_map(Request::new(pb::GetMapRequest { session_id: "walk".into() })).await;
    assert!(map.ok().map(|m| m.into_inner()) == after.1, "after an accepted {rpc}, a restart shows another walk map");
}

fn fixture_config() -> HubConfig {
    HubConfig {
        query_timeout: Duration::from_millis(200),
        row_limit: 100,
        query_max_bytes: 1 << 20,
        max_places_per_session: 8,
        max_sessions: 4,
        max_sessions_per_tenant: 3,
        ..HubConfig::default()
    }
}

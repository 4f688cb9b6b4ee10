//! The gRPC service: `semmap.v1` over tonic, with health, reflection,
//! gRPC-Web (HTTP/1.1 + CORS) and gzip. The only code that knows protobuf.

#![warn(missing_docs)]

pub mod auth;
pub mod convert;
/// Fuzz harness (see `fuzz/`).
pub mod fuzz;
pub mod handlers;
pub mod status;
pub mod watch;

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use http::header::HeaderName;
use tokio::net::TcpListener;
use tokio_util::sync::CancellationToken;
use tonic::codec::CompressionEncoding;
use tonic::transport::Server;
use tower_http::cors::{AllowOrigin, CorsLayer};

use semmap_app::{Caller, Hub, HubError};

/// Generated protobuf types and services.
#[allow(missing_docs, clippy::all, clippy::pedantic)]
pub mod pb {
    tonic::include_proto!("semmap.v1");
    /// Encoded descriptor set of proto/, for reflection.
    pub const FILE_DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/semmap_descriptor.bin"));
}

/// The header in which clients name the session a call is about, on every
/// call about one session (its value is the request's `session_id`). The
/// service does not read it: it is for a router in front of many
/// localizers, which sends all of a session's calls to one of them by
/// hashing it (docs/haproxy.cfg, docs/cluster.md). Browsers may send it
/// (it is allowed by CORS).
pub const SESSION_HEADER: &str = "semmap-session-id";

/// A request about session `session_id`, with the id in [`SESSION_HEADER`]
/// so that a router sends all of the session's calls to one localizer, as
/// the clients send it. An id that cannot be a header value (not visible
/// ASCII) goes without the header: the server then names what is wrong with
/// the request's `session_id`.
pub fn about_session<T>(session_id: &str, message: T) -> tonic::Request<T> {
    let mut req = tonic::Request::new(message);
    if let Ok(v) = tonic::metadata::MetadataValue::try_from(session_id) {
        req.metadata_mut().insert(SESSION_HEADER, v);
    }
    req
}

/// Server settings beyond the hub's.
#[derive(Clone, Debug)]
pub struct ServiceConfig {
    /// Largest request or response message, bytes.
    pub max_message_bytes: usize,
    /// Calls doing work at once; more are shed with RESOURCE_EXHAUSTED.
    pub max_inflight: usize,
    /// Calls in progress on one connection (until the response starts;
    /// a Walk stream holds no slot once open); more are shed with
    /// RESOURCE_EXHAUSTED, so one client cannot take every slot of
    /// `max_inflight` by multiplexing.
    pub max_inflight_per_connection: usize,
    /// TLS identity: PEM certificate chain and PEM private key.
    pub tls: Option<(Vec<u8>, Vec<u8>)>,
    /// API tokens; `None` turns authentication off (one local tenant).
    pub tokens: Option<Tokens>,
    /// WatchSession streams open at once; more are refused with
    /// RESOURCE_EXHAUSTED.
    pub max_watchers: usize,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        ServiceConfig {
            max_message_bytes: 16 * 1024 * 1024,
            max_inflight: 256,
            max_inflight_per_connection: 64,
            tls: None,
            tokens: None,
            max_watchers: 1024,
        }
    }
}

pub use semmap_app::{Tokens, TokensError};

/// Load the bundled ontologies that are not loaded yet (same name and
/// content hash: nothing to do).
pub fn preload_bundled(hub: &Hub) -> Result<(), HubError> {
    for (name, _, ttl) in semmap_ontology::BUNDLED {
        hub.load_ontology(&Caller::local(), name, ttl.as_bytes(), semmap_ontology::RdfFormat::Turtle)?;
    }
    Ok(())
}

/// The `grpc.health.v1` service name that is NOT_SERVING while any stored
/// session is quarantined (could not be restored at start-up; see
/// `Hub::quarantined`), SERVING otherwise.
pub const QUARANTINE_HEALTH: &str = "semmap.v1.Quarantine";

/// Serve on `listener` until `shutdown` completes; then open Walk streams
/// end, in-flight calls finish, and this returns.
pub async fn serve(
    hub: Arc<Hub>,
    listener: TcpListener,
    config: ServiceConfig,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), tonic::transport::Error> {
    use pb::ontology_service_server::OntologyServiceServer;
    use pb::query_service_server::QueryServiceServer;
    use pb::session_service_server::SessionServiceServer;

    let stop = CancellationToken::new();
    let max = config.max_message_bytes;
    let tokens = config.tokens.clone().map(Arc::new);
    let admit: handlers::Admission = Arc::new(tokio::sync::Semaphore::new(config.max_inflight.max(1)));
    let http_admit = admit.clone();
    let gzip = CompressionEncoding::Gzip;
    let ontology = OntologyServiceServer::new(handlers::OntologyApi { hub: hub.clone(), admit: admit.clone() })
        .accept_compressed(gzip)
        .send_compressed(gzip)
        .max_decoding_message_size(max)
        .max_encoding_message_size(max);
    let watchers = watch::Watchers::new(config.max_watchers.max(1));
    let fan_out = watchers.clone();
    hub.observe_changes(Arc::new(move |key: &str| fan_out.changed(key)));
    let session = SessionServiceServer::new(handlers::SessionApi {
        hub: hub.clone(),
        admit: admit.clone(),
        shutdown: stop.clone(),
        max_response_bytes: max,
        watchers,
    })
    .accept_compressed(gzip)
    .send_compressed(gzip)
    .max_decoding_message_size(max)
    .max_encoding_message_size(max);
    let query = QueryServiceServer::new(handlers::QueryApi { hub: hub.clone(), admit })
        .accept_compressed(gzip)
        .send_compressed(gzip)
        .max_decoding_message_size(max)
        .max_encoding_message_size(max);

    let (health, health_service) = tonic_health::server::health_reporter();
    health.set_serving::<OntologyServiceServer<handlers::OntologyApi>>().await;
    health.set_serving::<SessionServiceServer<handlers::SessionApi>>().await;
    health.set_serving::<QueryServiceServer<handlers::QueryApi>>().await;
    // After a failed write the store refuses writes until reopened: report
    // the writing services and the server as NOT_SERVING (queries still
    // work), so that a supervisor restarts it once the disk is fixed.
    //
    // Sessions that could not be restored at start-up are quarantined, not
    // fatal: the health service QUARANTINE_HEALTH reports NOT_SERVING while
    // any is (the server itself stays SERVING), so monitoring sees them.
    let watched = hub.clone();
    let reporter = health.clone();
    let watch_stop = stop.clone();
    let quarantine_status = |n: usize| {
        if n == 0 { tonic_health::ServingStatus::Serving } else { tonic_health::ServingStatus::NotServing }
    };
    let mut quarantined = hub.quarantined().len();
    // A shared step log that cannot take steps just now (a cluster without
    // its quorum): the session service and the server are NOT_SERVING
    // while it lasts, SERVING again after (ontologies and queries are this
    // process's own and go on).
    let mut outage: Option<String> = None;
    health.set_service_status(QUARANTINE_HEALTH, quarantine_status(quarantined)).await;
    tokio::spawn(async move {
        let mut tick = tokio::time::interval(Duration::from_millis(500));
        loop {
            tokio::select! {
                _ = watch_stop.cancelled() => return,
                _ = tick.tick() => {}
            }
            let now = watched.quarantined().len();
            if now != quarantined {
                quarantined = now;
                reporter.set_service_status(QUARANTINE_HEALTH, quarantine_status(now)).await;
            }
            let now = watched.log_outage();
            if now != outage {
                let status = match &now {
                    Some(why) => {
                        tracing::warn!(%why, "the step log cannot take steps; reporting NOT_SERVING while it lasts");
                        reporter.set_not_serving::<SessionServiceServer<handlers::SessionApi>>().await;
                        tonic_health::ServingStatus::NotServing
                    }
                    None => {
                        tracing::info!("the step log takes steps again; reporting SERVING");
                        reporter.set_serving::<SessionServiceServer<handlers::SessionApi>>().await;
                        tonic_health::ServingStatus::Serving
                    }
                };
                reporter.set_service_status("", status).await;
                outage = now;
            }
            if let Some(fault) = watched.write_fault() {
                tracing::error!(%fault, "storage writes are failing; reporting NOT_SERVING until restarted");
                reporter.set_not_serving::<SessionServiceServer<handlers::SessionApi>>().await;
                reporter.set_not_serving::<OntologyServiceServer<handlers::OntologyApi>>().await;
                reporter.set_service_status("", tonic_health::ServingStatus::NotServing).await;
                return;
            }
        }
    });

    let reflection_v1 = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()
        .expect("descriptor set is valid");
    let reflection_v1alpha = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1alpha()
        .expect("descriptor set is valid");

    let header = HeaderName::from_static;
    let cors = CorsLayer::new()
        .allow_origin(AllowOrigin::mirror_request())
        .allow_methods([http::Method::GET, http::Method::POST, http::Method::OPTIONS])
        .allow_headers([
            header("content-type"),
            header("accept"),
            header("authorization"),
            header("x-grpc-web"),
            header("x-user-agent"),
            header("grpc-timeout"),
            header(SESSION_HEADER),
        ])
        .expose_headers([header("grpc-status"), header("grpc-message"), header("grpc-status-details-bin")])
        .max_age(Duration::from_secs(3600));

    // One port, two faces: the HTTP face's paths (/sparql,
    // /rdf-graph-store, the console) and, for every other path, the gRPC
    // services behind the gRPC-Web translation (which answers any HTTP/1.1
    // request that is not gRPC-Web with 400, so it must not see the HTTP
    // face's).
    let mut grpc = tonic::service::Routes::builder();
    grpc.add_service(health_service)
        .add_service(reflection_v1)
        .add_service(reflection_v1alpha)
        .add_service(auth::Authenticated::new(ontology, tokens.clone()))
        .add_service(auth::Authenticated::new(session, tokens.clone()))
        .add_service(auth::Authenticated::new(query, tokens.clone()));
    let grpc = grpc.routes().into_axum_router().layer(tonic_web::GrpcWebLayer::new());
    let face = semmap_http::HttpFace { hub: hub.clone(), tokens: tokens.clone(), admit: http_admit };
    let routes = tonic::service::Routes::from(semmap_http::router(face).fallback_service(grpc));

    // No Nagle: a response leaves as several small writes (headers, data,
    // trailers), and with Nagle on the later ones waited for the client's
    // delayed ACK, 40 ms on Linux (tonic sets TCP_NODELAY only on the
    // listeners it makes itself, not on one handed in).
    let incoming = tokio_stream::StreamExt::map(tokio_stream::wrappers::TcpListenerStream::new(listener), |conn| {
        let conn = conn?;
        conn.set_nodelay(true)?;
        Ok::<_, std::io::Error>(conn)
    });
    let stop2 = stop.clone();
    let mut builder = Server::builder();
    if let Some((cert, key)) = &config.tls {
        let identity = tonic::transport::Identity::from_pem(cert, key);
        builder = builder.tls_config(tonic::transport::ServerTlsConfig::new().identity(identity))?;
    }
    // tonic's per-connection limit with load shedding answers
    // RESOURCE_EXHAUSTED at once instead of queueing the call.
    builder
        .concurrency_limit_per_connection(config.max_inflight_per_connection.max(1))
        .load_shed(true)
        .accept_http1(true)
        .layer(cors)
        .add_routes(routes)
        .serve_with_incoming_shutdown(incoming, async move {
            shutdown.await;
            // End the streams so the graceful shutdown does not wait on them.
            stop2.cancel();
        })
        .await
}

/// Bind a listener (port 0 picks a free one).
pub async fn bind(addr: SocketAddr) -> std::io::Result<TcpListener> {
    TcpListener::bind(addr).await
}

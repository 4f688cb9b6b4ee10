//! The HTTP face of `semmap serve`, on the gRPC port (the gRPC server
//! routes every path that is not a gRPC service here):
//!
//! - `/sparql`: the SPARQL 1.1 Protocol for queries (GET `?query=`, POST
//!   form-encoded or `application/sparql-query`), with the dataset narrowed
//!   by `default-graph-uri` / `named-graph-uri` (graph IRIs) or `session` /
//!   `ontology` (names, as the gRPC `Query` takes them), results negotiated
//!   by `Accept`; updates are refused.
//! - `/rdf-graph-store?graph=IRI`: the Graph Store Protocol's GET of one
//!   session's map or one ontology version; read-only.
//! - `/` and `/console/*`: the web console, bundled into the binary.
//!
//! Behind the same tokens (`Authorization: Bearer`), tenants, admission
//! control and query limits as gRPC. It knows no protobuf and no tonic.

#![warn(missing_docs)]

mod console;
mod params;
mod sparql;
mod status;

use std::sync::Arc;

use axum::Router;
use axum::routing::{any, get};

use semmap_app::{Hub, Tokens};

/// What the HTTP handlers share.
#[derive(Clone)]
pub struct HttpFace {
    /// The hub.
    pub hub: Arc<Hub>,
    /// API tokens; `None`: authentication off (one local tenant).
    pub tokens: Option<Arc<Tokens>>,
    /// Admission control, shared with the gRPC calls: at most this many
    /// requests do blocking work at once; more are shed with 503.
    pub admit: Arc<tokio::sync::Semaphore>,
}

/// The largest request body (a query text, a form): 1 MiB, as for gRPC's
/// `Query.query`. Larger is refused with 413.
pub const MAX_REQUEST_BYTES: usize = 1 << 20;

/// The router of the HTTP face.
pub fn router(face: HttpFace) -> Router {
    Router::new()
        .route("/sparql", any(sparql::endpoint))
        .route("/rdf-graph-store", any(sparql::graph_store))
        .route("/", get(console::index))
        .route("/console/{file}", get(console::asset))
        .with_state(face)
}

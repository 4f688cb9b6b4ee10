//! The one place where errors become HTTP responses.

use axum::response::{IntoResponse, Response};
use http::{HeaderValue, StatusCode, header};

use semmap_app::{ErrorCode, HubError};
use semmap_store::query::QueryError;

/// A plain-text error response: the message names the parameter and the
/// value, as gRPC's do.
pub fn problem(status: StatusCode, message: impl Into<String>) -> Response {
    let mut text = message.into();
    text.push('\n');
    let mut r = (status, text).into_response();
    r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("text/plain; charset=utf-8"));
    if status == StatusCode::UNAUTHORIZED {
        r.headers_mut().insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer realm=\"semmap\""));
    }
    if status == StatusCode::SERVICE_UNAVAILABLE {
        r.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
    }
    r
}

/// The status of a hub error on this face. A result format the query's
/// form cannot take is 406 (the caller's `Accept` asked for it); an update
/// is a request this endpoint does not serve (400, as the protocol has a
/// malformed query). A graph the caller cannot see is `missing` (400 on
/// /sparql, where it is a bad parameter; 404 on the graph store, where it
/// is the resource).
pub fn to_response(e: HubError, missing: StatusCode) -> Response {
    if let HubError::Query(QueryError::Format { .. }) = &e {
        return problem(StatusCode::NOT_ACCEPTABLE, e.to_string());
    }
    let status = match e.code() {
        ErrorCode::InvalidArgument | ErrorCode::FailedPrecondition => StatusCode::BAD_REQUEST,
        ErrorCode::NotFound => missing,
        ErrorCode::AlreadyExists | ErrorCode::Aborted => StatusCode::CONFLICT,
        ErrorCode::PermissionDenied => StatusCode::FORBIDDEN,
        // A result over the row or size limit: the query asks too much.
        ErrorCode::ResourceExhausted => StatusCode::UNPROCESSABLE_ENTITY,
        // As Fuseki answers a query timeout.
        ErrorCode::DeadlineExceeded | ErrorCode::Unavailable => StatusCode::SERVICE_UNAVAILABLE,
        ErrorCode::Internal => StatusCode::INTERNAL_SERVER_ERROR,
    };
    if matches!(status, StatusCode::INTERNAL_SERVER_ERROR) {
        tracing::error!(error = %e, "HTTP request failed");
    }
    problem(status, e.to_string())
}

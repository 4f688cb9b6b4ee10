//! The one place where errors become gRPC statuses.

use tonic::{Code, Status};

use semmap_app::{ErrorCode, HubError};

/// Map every error to its status. Messages name the field and the value;
/// internal failures are logged and reported without internals.
pub fn to_status(e: HubError) -> Status {
    let code = match e.code() {
        ErrorCode::InvalidArgument => Code::InvalidArgument,
        ErrorCode::NotFound => Code::NotFound,
        ErrorCode::AlreadyExists => Code::AlreadyExists,
        ErrorCode::FailedPrecondition => Code::FailedPrecondition,
        ErrorCode::PermissionDenied => Code::PermissionDenied,
        ErrorCode::ResourceExhausted => Code::ResourceExhausted,
        ErrorCode::DeadlineExceeded => Code::DeadlineExceeded,
        ErrorCode::Unavailable => Code::Unavailable,
        ErrorCode::Aborted => Code::Aborted,
        ErrorCode::Internal => Code::Internal,
    };
    if matches!(code, Code::Internal | Code::Unavailable) {
        tracing::error!(error = %e, "request failed");
    }
    Status::new(code, e.to_string())
}

/// A status for a bad field in a request, before the hub is called.
pub fn invalid(field: &str, message: impl std::fmt::Display) -> Status {
    Status::invalid_argument(format!("{field}: {message}"))
}

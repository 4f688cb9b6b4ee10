//! The one place where errors become gRPC statuses.

use tonic::{Code, Status};

use semmap_app::HubError;
use semmap_core::mapping::StepError;
use semmap_ontology::OntologyError;
use semmap_store::StorageError;
use semmap_store::query::QueryError;

/// Map every error to its status. Messages name the field and the value;
/// internal failures are logged and reported without internals.
pub fn to_status(e: HubError) -> Status {
    let code = match &e {
        HubError::InvalidArgument { .. } => Code::InvalidArgument,
        HubError::Ontology { source, .. } => match source {
            OntologyError::Syntax { .. }
            | OntologyError::UnknownFormat { .. }
            | OntologyError::NoClasses
            | OntologyError::Cycle { .. }
            | OntologyError::UnknownLabel { .. }
            | OntologyError::EmptyLabel { .. }
            | OntologyError::Unsafe { .. }
            | OntologyError::TooLarge(_)
            | OntologyError::TooDeep { .. } => Code::InvalidArgument,
            OntologyError::Io { .. } | OntologyError::Query(_) => Code::Internal,
            OntologyError::Storage(_) | OntologyError::Thread(_) => Code::Unavailable,
        },
        HubError::Step(s) => match s {
            StepError::Params(_)
            | StepError::Odometry(_)
            | StepError::NoLabels
            | StepError::UnknownClass { .. }
            | StepError::NotFinite { .. } => Code::InvalidArgument,
            // The map is full in one of its counters: a limit, as a full map.
            StepError::CountOverflow { .. } => Code::ResourceExhausted,
        },
        HubError::NotFound { .. } => Code::NotFound,
        HubError::AlreadyExists { .. } => Code::AlreadyExists,
        HubError::FailedPrecondition(_) => Code::FailedPrecondition,
        HubError::Query(q) => match q {
            QueryError::Syntax(_)
            | QueryError::Format { .. }
            | QueryError::Unsupported(_)
            | QueryError::TooComplex { .. } => Code::InvalidArgument,
            QueryError::Update | QueryError::Service => Code::FailedPrecondition,
            QueryError::Timeout(_) => Code::DeadlineExceeded,
            QueryError::TooManyRows(_) | QueryError::TooLarge(_) => Code::ResourceExhausted,
            QueryError::Eval(_) => Code::Internal,
        },
        HubError::ResourceExhausted(_) => Code::ResourceExhausted,
        HubError::PermissionDenied(_) => Code::PermissionDenied,
        HubError::Map(_) => Code::InvalidArgument,
        HubError::Internal(_) => Code::Internal,
        HubError::Journal(_) | HubError::Unavailable(_) => Code::Unavailable,
        HubError::Storage(s) => match s {
            StorageError::Store(_) | StorageError::Serialize(_) | StorageError::Dir { .. } => Code::Unavailable,
            StorageError::Ontology { .. } | StorageError::Corrupt(_) => Code::Internal,
        },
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

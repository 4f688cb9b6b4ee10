//! [`HubError`]: everything the hub can refuse or fail with.

use semmap_core::mapping::StepError;
use semmap_ontology::OntologyError;
use semmap_store::StorageError;
use semmap_store::query::QueryError;
use semmap_store::rdf::MapReadError;

/// Everything the hub can refuse or fail with. The gRPC layer maps each
/// variant to one status in one function.
#[derive(Debug, thiserror::Error)]
pub enum HubError {
    /// A field has a bad value.
    #[error("{field}: {message}")]
    InvalidArgument {
        /// The field.
        field: String,
        /// What is wrong, with the value.
        message: String,
    },
    /// An ontology problem (labels, syntax, cycles...).
    #[error("{field}: {source}")]
    Ontology {
        /// The field it came from.
        field: String,
        /// The cause.
        source: OntologyError,
    },
    /// A step was refused.
    #[error(transparent)]
    Step(#[from] StepError),
    /// Unknown session or ontology.
    #[error("{kind} {name:?} not found")]
    NotFound {
        /// "session" or "ontology".
        kind: &'static str,
        /// Its name.
        name: String,
    },
    /// The id is taken.
    #[error("{kind} {name:?} already exists")]
    AlreadyExists {
        /// "session".
        kind: &'static str,
        /// Its id.
        name: String,
    },
    /// The operation does not fit the current state.
    #[error("{0}")]
    FailedPrecondition(String),
    /// A query was refused or failed.
    #[error(transparent)]
    Query(#[from] QueryError),
    /// A configured limit was reached.
    #[error("{0}")]
    ResourceExhausted(String),
    /// The caller may not do this.
    #[error("{0}")]
    PermissionDenied(String),
    /// A stored map could not be read (import, restore).
    #[error(transparent)]
    Map(#[from] MapReadError),
    /// The store failed.
    #[error(transparent)]
    Storage(#[from] StorageError),
    /// The step log failed: the step is not durable, and was not taken.
    #[error("storage failure: the step log: {0}")]
    Journal(#[from] semmap_journal::JournalError),
    /// What the call waits for did not happen in its time (a commit token's
    /// step not yet read from a shared log).
    #[error("{0}")]
    DeadlineExceeded(String),
    /// A write path failed earlier: try again after a restart.
    #[error("{0}")]
    Unavailable(String),
    /// A bug was caught (a panic); what it touched was restored or
    /// quarantined.
    #[error("internal error: {0}")]
    Internal(String),
}

/// The canonical kind of a [`HubError`] (the gRPC status codes' names,
/// which are not tonic's: they are the common vocabulary of RPC errors).
/// Each face maps it once: the gRPC layer to a status code, the HTTP layer
/// to an HTTP status, so the two never disagree on what an error is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorCode {
    /// The request is wrong: a field, a label, a query's text.
    InvalidArgument,
    /// No such session or ontology.
    NotFound,
    /// The name is taken.
    AlreadyExists,
    /// The request is valid but does not fit the current state (an update
    /// sent to the read-only query service, an ontology still in use).
    FailedPrecondition,
    /// The caller may not do this.
    PermissionDenied,
    /// A limit was reached (rows, bytes, places, calls in flight).
    ResourceExhausted,
    /// A query ran out of time.
    DeadlineExceeded,
    /// The store or the step log cannot serve now; retry later.
    Unavailable,
    /// Another process changed what the call acted on first (a session
    /// stepped by another localizer on a shared log); nothing was done, and
    /// the same call may be retried at once.
    Aborted,
    /// A bug or corrupt data.
    Internal,
}

impl HubError {
    /// This error's kind. Every variant is matched here, once.
    pub fn code(&self) -> ErrorCode {
        use semmap_journal::JournalError;
        use semmap_store::query::QueryError as Q;
        match self {
            HubError::InvalidArgument { .. } => ErrorCode::InvalidArgument,
            HubError::Ontology { source, .. } => match source {
                OntologyError::Syntax { .. }
                | OntologyError::UnknownFormat { .. }
                | OntologyError::NoClasses
                | OntologyError::Cycle { .. }
                | OntologyError::UnknownLabel { .. }
                | OntologyError::EmptyLabel { .. }
                | OntologyError::Unsafe { .. }
                | OntologyError::TooLarge(_)
                | OntologyError::TooDeep { .. }
                | OntologyError::GraphsOfTriples { .. }
                | OntologyError::UnknownGraph { .. }
                | OntologyError::Canonical { .. }
                | OntologyError::Reasoning { .. } => ErrorCode::InvalidArgument,
                // The label is fine; the ontology cannot tell which class it
                // means until the caller says (by IRI) or a namespace is
                // preferred.
                OntologyError::AmbiguousLabel { .. } => ErrorCode::FailedPrecondition,
                OntologyError::Io { .. } | OntologyError::Query(_) => ErrorCode::Internal,
                OntologyError::Storage(_) | OntologyError::Thread(_) => ErrorCode::Unavailable,
            },
            HubError::Step(s) => match s {
                StepError::Params(_)
                | StepError::Odometry(_)
                | StepError::NoLabels
                | StepError::UnknownClass { .. }
                | StepError::NotFinite { .. } => ErrorCode::InvalidArgument,
                // The map is full in one of its counters: a limit, as a full map.
                StepError::CountOverflow { .. } => ErrorCode::ResourceExhausted,
            },
            HubError::NotFound { .. } => ErrorCode::NotFound,
            HubError::AlreadyExists { .. } => ErrorCode::AlreadyExists,
            HubError::FailedPrecondition(_) => ErrorCode::FailedPrecondition,
            HubError::DeadlineExceeded(_) => ErrorCode::DeadlineExceeded,
            HubError::Query(q) => match q {
                Q::Syntax(_) | Q::Format { .. } | Q::Unsupported(_) | Q::TooComplex { .. } => {
                    ErrorCode::InvalidArgument
                }
                Q::Update | Q::Service => ErrorCode::FailedPrecondition,
                Q::Timeout(_) => ErrorCode::DeadlineExceeded,
                Q::TooManyRows(_) | Q::TooLarge(_) => ErrorCode::ResourceExhausted,
                Q::Eval(_) => ErrorCode::Internal,
            },
            HubError::ResourceExhausted(_) => ErrorCode::ResourceExhausted,
            HubError::PermissionDenied(_) => ErrorCode::PermissionDenied,
            HubError::Map(_) => ErrorCode::InvalidArgument,
            HubError::Internal(_) => ErrorCode::Internal,
            HubError::Journal(j) => match j {
                JournalError::Fenced { .. } => ErrorCode::Aborted,
                JournalError::Store(_)
                | JournalError::Poisoned(_)
                | JournalError::Corrupt(_)
                | JournalError::BadStreamName(_)
                | JournalError::Unavailable(_) => ErrorCode::Unavailable,
            },
            HubError::Unavailable(_) => ErrorCode::Unavailable,
            HubError::Storage(s) => match s {
                StorageError::Store(_) | StorageError::Serialize(_) | StorageError::Dir { .. } => {
                    ErrorCode::Unavailable
                }
                StorageError::Ontology { .. } | StorageError::Corrupt(_) => ErrorCode::Internal,
            },
        }
    }
}

/// An [`HubError::InvalidArgument`] naming `field`.
pub(crate) fn invalid(field: &str, message: impl Into<String>) -> HubError {
    HubError::InvalidArgument { field: field.to_string(), message: message.into() }
}

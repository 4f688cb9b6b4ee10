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
    /// A write path failed earlier: try again after a restart.
    #[error("{0}")]
    Unavailable(String),
    /// A bug was caught (a panic); what it touched was restored or
    /// quarantined.
    #[error("internal error: {0}")]
    Internal(String),
}

/// An [`HubError::InvalidArgument`] naming `field`.
pub(crate) fn invalid(field: &str, message: impl Into<String>) -> HubError {
    HubError::InvalidArgument { field: field.to_string(), message: message.into() }
}

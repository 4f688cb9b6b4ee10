//! The application core behind the service: ontologies and sessions in
//! memory, made durable through [`semmap_store`]. Blocking and synchronous;
//! the gRPC layer calls it from blocking threads. It knows no protobuf.
//!
//! Concurrency: the registry is behind one `RwLock` held only to look things
//! up or insert them; each session has its own `Mutex`, held for the whole
//! step (engine + commit), so steps on one session are serialised and
//! different sessions run in parallel.

#![warn(missing_docs)]

mod config;
mod error;
mod maps;
mod ontologies;
mod queries;
mod sessions;
mod tenants;

pub use config::HubConfig;
pub use error::HubError;
pub(crate) use error::invalid;
pub use maps::{MapFormat, MapSnapshot};
pub use ontologies::{BestMatch, LoadedOntology, ObservationFactor, OntologySummary, Relatedness};
pub use semmap_core::shown;
pub use sessions::{SessionSpec, SessionSummary, StepReport};
pub(crate) use tenants::tenant_of;
pub use tenants::{Caller, DEFAULT_TENANT, public_id};

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex, RwLock};
use std::time::SystemTime;

use semmap_core::mapping::MapState;
use semmap_store::rdf::SessionMeta;
use semmap_store::{Storage, StorageError};

struct Session {
    meta: SessionMeta,
    ontology: Arc<LoadedOntology>,
    state: MapState,
    deleted: bool,
}

/// A session in the registry: what the registry needs without the lock
/// (so that counting a name's users never waits behind a slow step), and
/// the session behind its own mutex.
struct SessionSlot {
    /// The session's ontology name; fixed for its life.
    ontology_name: String,
    /// Unique among the slots this process made: a session deleted and
    /// re-created under the same id is another instance.
    instance: u64,
    cell: Mutex<Session>,
}

impl std::ops::Deref for SessionSlot {
    type Target = Mutex<Session>;
    fn deref(&self) -> &Mutex<Session> {
        &self.cell
    }
}

pub(crate) fn slot(session: Session) -> Arc<SessionSlot> {
    static NEXT_INSTANCE: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    let instance = NEXT_INSTANCE.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    Arc::new(SessionSlot { ontology_name: session.meta.ontology_name.clone(), instance, cell: Mutex::new(session) })
}

#[derive(Default)]
struct Registry {
    ontologies: BTreeMap<String, Vec<Arc<LoadedOntology>>>,
    sessions: BTreeMap<String, Arc<SessionSlot>>,
    /// Sessions that could not be restored at start-up, with why: kept
    /// stored, refused with FAILED_PRECONDITION, deletable.
    quarantined: BTreeMap<String, String>,
}

/// The most labels one step may carry. A step's response lists, for each of
/// at most `top_k` (≤ 100) hypotheses, one match per label, so this bounds
/// the response (≈ 100 · 64 · 60 bytes ≈ 0.4 MB, far below any message
/// limit) before anything is committed.
pub const MAX_LABELS_PER_STEP: usize = 64;

/// The most entries a query's `sessions` or `ontologies` list may have
/// (after removing repeats); the raw list may have at most 4 times as many.
pub const MAX_QUERY_GRAPHS: usize = 256;

/// The hub.
pub struct Hub {
    storage: Storage,
    registry: RwLock<Registry>,
    config: HubConfig,
    /// Serialises ontology loads (each name's versions are numbered in
    /// order) without holding the registry while a large ontology is stored.
    loading: Mutex<()>,
}

/// The text of a panic's payload, for logs and errors.
pub(crate) fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic".into())
}

/// Longest label a request may carry, bytes.
pub const MAX_LABEL_BYTES: usize = 256;

pub(crate) fn check_label(field: &str, label: &str) -> Result<(), HubError> {
    if label.len() > MAX_LABEL_BYTES {
        return Err(invalid(field, format!("is {} bytes long; at most {MAX_LABEL_BYTES}", label.len())));
    }
    Ok(())
}

/// A name or id: 1–64 characters of `[A-Za-z0-9_.-]` (they become IRIs).
pub fn validate_name(field: &str, value: &str) -> Result<(), HubError> {
    let ok = !value.is_empty()
        && value.len() <= 64
        && value.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '-'));
    if ok { Ok(()) } else { Err(invalid(field, format!("{} must be 1-64 characters of [A-Za-z0-9_.-]", shown(value)))) }
}

pub(crate) fn now_rfc3339() -> String {
    humantime::format_rfc3339_millis(SystemTime::now()).to_string()
}

pub(crate) fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    // A panic in another step must not wedge the session forever; the state
    // is only mutated after validation, and reloaded on a failed commit.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Hub {
    /// Open a hub over a storage, restoring every ontology and session.
    pub fn open(storage: Storage, config: HubConfig) -> Result<Hub, HubError> {
        let hub = Hub { storage, registry: RwLock::new(Registry::default()), config, loading: Mutex::new(()) };
        let records = hub.storage.ontology_records()?;
        {
            let mut reg = hub.registry.write().expect("registry lock");
            for record in records {
                let ontology = hub.storage.read_ontology(&record.name, record.version)?;
                reg.ontologies
                    .entry(record.name.clone())
                    .or_default()
                    .push(Arc::new(LoadedOntology { record, ontology }));
            }
        }
        for id in hub.storage.session_ids()? {
            // One session that cannot be restored must not keep the server
            // (and every other session) down: it is quarantined, and a
            // panic while reading it counts as a failure to restore.
            let restored = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| hub.read_session(&id)));
            let why = match restored {
                Ok(Ok(session)) => {
                    hub.registry.write().expect("registry lock").sessions.insert(id, slot(session));
                    continue;
                }
                Ok(Err(HubError::Storage(StorageError::Store(e)))) => return Err(StorageError::Store(e).into()),
                Ok(Err(e)) => e.to_string(),
                Err(payload) => format!("restoring it panicked: {}", panic_text(payload.as_ref())),
            };
            tracing::error!(session = %id, reason = %why, "session quarantined: it could not be restored");
            hub.registry.write().expect("registry lock").quarantined.insert(id, why);
        }
        Ok(hub)
    }

    /// Sessions that could not be restored at start-up, as (key, reason).
    pub fn quarantined(&self) -> Vec<(String, String)> {
        let reg = self.registry.read().expect("registry lock");
        reg.quarantined.iter().map(|(k, v)| (k.clone(), v.clone())).collect()
    }

    pub(crate) fn read_session(&self, id: &str) -> Result<Session, HubError> {
        let stored = self.storage.stored_session(id)?;
        let ontology = self.ontology_version(&stored.ontology_name, stored.ontology_version)?;
        let (meta, state) = stored.decode(&ontology.ontology)?;
        meta.params.validate().map_err(|e| invalid("params", format!("stored engine parameters are invalid: {e}")))?;
        Ok(Session { meta, ontology, state, deleted: false })
    }

    /// The storage (for the query layer and tests).
    pub fn storage(&self) -> &Storage {
        &self.storage
    }
}

pub(crate) fn lang_opt(lang: &str) -> Option<&str> {
    if lang.is_empty() { None } else { Some(lang) }
}

pub(crate) fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

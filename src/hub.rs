//! The application core behind the service: ontologies and sessions in
//! memory, made durable through [`crate::storage`]. Blocking and synchronous;
//! the gRPC layer calls it from blocking threads. It knows no protobuf.
//!
//! Concurrency: the registry is behind one `RwLock` held only to look things
//! up or insert them; each session has its own `Mutex`, held for the whole
//! step (engine + commit), so steps on one session are serialised and
//! different sessions run in parallel.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex, RwLock};
use std::time::{Duration, SystemTime};

use oxigraph::io::{JsonLdProfileSet, RdfFormat};
use oxigraph::model::NamedNode;
use oxigraph::sparql::CancellationToken;
use sha2::{Digest, Sha256};

use crate::mapping::{
    Belief, EngineParams, MapState, ObservedLabel, Odometry, PlaceId, StepError, StepInput, StepOutcome,
};
use crate::ontology::{Ontology, OntologyError, parse_with_limit};
use crate::semantics::{ClassId, ClassRelations, LikelihoodModel, PaperTable, Relation};
use crate::storage::query::{self, QueryError, QueryOutput, ResultFormat};
use crate::storage::rdf::{self, MapReadError, SessionMeta};
use crate::storage::{OntologyRecord, Storage, StorageError};

/// Everything the hub can refuse or fail with. The gRPC layer maps each
/// variant to one status in one function.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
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
    /// A bug was caught (a panic); what it touched was restored or
    /// quarantined.
    #[error("internal error: {0}")]
    Internal(String),
}

fn invalid(field: &str, message: impl Into<String>) -> HubError {
    HubError::InvalidArgument { field: field.to_string(), message: message.into() }
}

/// Who is calling: the tenant whose sessions a call may see, and whether it
/// may manage ontologies. Without authentication every call is
/// [`Caller::local`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Caller {
    /// Tenant name (`[A-Za-z0-9_.-]`, no `:`).
    pub tenant: String,
    /// May load and delete ontologies.
    pub admin: bool,
}

/// The tenant of unauthenticated, local use.
pub const DEFAULT_TENANT: &str = "default";

impl Caller {
    /// The single local tenant, with admin rights (authentication off).
    pub fn local() -> Caller {
        Caller { tenant: DEFAULT_TENANT.to_string(), admin: true }
    }

    /// The internal key of one of this tenant's sessions: the id itself for
    /// the default tenant, `tenant:id` otherwise (`:` is never in a name),
    /// so tenants have separate id spaces and graphs.
    pub fn session_key(&self, id: &str) -> Result<String, HubError> {
        validate_name("session_id", id)?;
        Ok(if self.tenant == DEFAULT_TENANT { id.to_string() } else { format!("{}:{id}", self.tenant) })
    }

    fn owns(&self, key: &str) -> bool {
        match key.split_once(':') {
            Some((t, _)) => t == self.tenant,
            None => self.tenant == DEFAULT_TENANT,
        }
    }

    fn require_admin(&self, what: &str) -> Result<(), HubError> {
        if self.admin {
            Ok(())
        } else {
            Err(HubError::PermissionDenied(format!(
                "{what} needs the admin scope; tenant {:?} does not have it",
                self.tenant
            )))
        }
    }
}

/// The tenant a session key belongs to.
fn tenant_of(key: &str) -> &str {
    key.split_once(':').map(|(t, _)| t).unwrap_or(DEFAULT_TENANT)
}

/// The id a caller knows a session by (its key without the tenant).
pub fn public_id(key: &str) -> &str {
    key.split_once(':').map(|(_, id)| id).unwrap_or(key)
}

/// Limits and defaults of the hub.
#[derive(Clone, Debug)]
pub struct HubConfig {
    /// Default and maximum SPARQL timeout.
    pub query_timeout: Duration,
    /// Default and maximum rows of a query result.
    pub row_limit: usize,
    /// Largest serialised query result, bytes.
    pub query_max_bytes: usize,
    /// Places a session's map may hold; a step that would add one more is
    /// refused with RESOURCE_EXHAUSTED (recognising known places goes on).
    pub max_places_per_session: usize,
    /// Sessions the server holds.
    pub max_sessions: usize,
    /// Sessions one tenant holds, so that one tenant cannot take the whole
    /// of `max_sessions`.
    pub max_sessions_per_tenant: usize,
    /// Deepest nesting an RDF document may have (JSON-LD objects/arrays,
    /// Turtle `[ ]`/`( )`, RDF/XML elements), checked by a linear scan before
    /// parsing (LoadOntology, ImportMap); at most
    /// [`crate::ontology::MAX_RDF_MAX_DEPTH`].
    pub rdf_max_depth: usize,
    /// Deepest bracket nesting of a SPARQL query, checked before parsing; at
    /// most [`query::DEFAULT_MAX_DEPTH`], which the query thread's stack is
    /// sized for (a larger value is lowered to it).
    pub query_max_depth: usize,
    /// Longest chain (UNION, `&&`, `||`, path steps, ...) in one group of a
    /// SPARQL query; at most [`query::DEFAULT_MAX_CHAIN`] (lowered to it).
    pub query_max_chain: usize,
    /// Links of all chains of a SPARQL query together; at most
    /// [`query::DEFAULT_MAX_TOTAL`] (lowered to it).
    pub query_max_total: usize,
    /// Re-reading spargebra's parser does for a query (it reads some
    /// arguments twice, so nesting them is exponential); at most
    /// [`query::DEFAULT_MAX_PARSE_WORK`] (lowered to it).
    pub query_max_parse_work: usize,
}

impl Default for HubConfig {
    fn default() -> Self {
        HubConfig {
            query_timeout: Duration::from_secs(10),
            row_limit: 10_000,
            query_max_bytes: 64 << 20,
            max_places_per_session: 100_000,
            max_sessions: 10_000,
            max_sessions_per_tenant: 1_000,
            rdf_max_depth: crate::ontology::DEFAULT_RDF_MAX_DEPTH,
            query_max_depth: query::DEFAULT_MAX_DEPTH,
            query_max_chain: query::DEFAULT_MAX_CHAIN,
            query_max_total: query::DEFAULT_MAX_TOTAL,
            query_max_parse_work: query::DEFAULT_MAX_PARSE_WORK,
        }
    }
}

/// A loaded ontology version.
#[derive(Debug)]
pub struct LoadedOntology {
    /// The registry record.
    pub record: OntologyRecord,
    /// The index.
    pub ontology: Ontology,
}

/// Summary of an ontology version for callers.
#[derive(Clone, Debug)]
pub struct OntologySummary {
    /// The loaded version.
    pub loaded: Arc<LoadedOntology>,
    /// Sessions using any version of the name.
    pub session_count: usize,
}

struct Session {
    meta: SessionMeta,
    ontology: Arc<LoadedOntology>,
    state: MapState,
    deleted: bool,
}

/// A session's description.
#[derive(Clone, Debug)]
pub struct SessionSummary {
    /// Stored metadata.
    pub meta: SessionMeta,
    /// Steps taken.
    pub steps: u64,
    /// Places on the map.
    pub places: usize,
}

/// A step's result with what callers need to name classes.
#[derive(Clone, Debug)]
pub struct StepReport {
    /// The engine's outcome.
    pub outcome: StepOutcome,
    /// Step number.
    pub step: u64,
    /// The ontology, to turn class ids into IRIs and labels.
    pub ontology: Arc<LoadedOntology>,
    /// The session's language.
    pub language: String,
    /// The session instance stepped (see [`Hub::localize_instance`]).
    pub instance: u64,
}

/// A session's map, copied out.
#[derive(Clone, Debug)]
pub struct MapSnapshot {
    /// The state.
    pub state: MapState,
    /// The ontology.
    pub ontology: Arc<LoadedOntology>,
    /// The session's language.
    pub language: String,
}

/// What a new session is made of.
#[derive(Clone, Debug)]
pub struct SessionSpec<'a> {
    /// Ontology name (latest version).
    pub ontology: &'a str,
    /// Engine parameters.
    pub params: EngineParams,
    /// Requested id; empty to generate one.
    pub id: &'a str,
    /// Preferred label language; empty for English.
    pub language: &'a str,
}

/// Map export formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapFormat {
    /// Turtle.
    Turtle,
    /// JSON-LD.
    JsonLd,
    /// GeoJSON in local metres.
    GeoJson,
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

fn slot(session: Session) -> Arc<SessionSlot> {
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
fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic".into())
}

/// A value as echoed in an error message: quoted, and cut to 64 characters
/// (with its length) so a huge input cannot make a huge message.
pub fn shown(value: &str) -> String {
    if value.chars().count() <= 64 {
        format!("{value:?}")
    } else {
        let head: String = value.chars().take(64).collect();
        format!("{head:?}... ({} bytes)", value.len())
    }
}

/// Longest label a request may carry, bytes.
pub const MAX_LABEL_BYTES: usize = 256;

fn check_label(field: &str, label: &str) -> Result<(), HubError> {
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

fn now_rfc3339() -> String {
    humantime::format_rfc3339_millis(SystemTime::now()).to_string()
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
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

    fn read_session(&self, id: &str) -> Result<Session, HubError> {
        let subjects = self.storage.session_subjects(id)?;
        let node = rdf::session_iri(id);
        let name = subjects
            .get(node.as_str())
            .and_then(|p| p.iter().find(|(k, _)| k.ends_with("#ontologyName")))
            .map(|(_, o)| match o {
                oxigraph::model::Term::Literal(l) => l.value().to_string(),
                other => other.to_string(),
            })
            .ok_or_else(|| StorageError::Corrupt(format!("session {id} has no ontology")))?;
        let version = subjects
            .get(node.as_str())
            .and_then(|p| p.iter().find(|(k, _)| k.ends_with("#ontologyVersion")))
            .and_then(|(_, o)| match o {
                oxigraph::model::Term::Literal(l) => l.value().parse::<u32>().ok(),
                _ => None,
            })
            .ok_or_else(|| StorageError::Corrupt(format!("session {id} has no ontology version")))?;
        let ontology = self.ontology_version(&name, version)?;
        let (meta, state) = rdf::read_session(id, &subjects, &ontology.ontology)?;
        meta.params.validate().map_err(|e| invalid("params", format!("stored engine parameters are invalid: {e}")))?;
        Ok(Session { meta, ontology, state, deleted: false })
    }

    /// The storage (for the query layer and tests).
    pub fn storage(&self) -> &Storage {
        &self.storage
    }

    // ----- ontologies -----

    fn ontology_version(&self, name: &str, version: u32) -> Result<Arc<LoadedOntology>, HubError> {
        validate_name("ontology", name)?;
        let reg = self.registry.read().expect("registry lock");
        let versions =
            reg.ontologies.get(name).ok_or_else(|| HubError::NotFound { kind: "ontology", name: name.into() })?;
        let found = if version == 0 { versions.last() } else { versions.iter().find(|o| o.record.version == version) };
        found.cloned().ok_or_else(|| HubError::NotFound { kind: "ontology", name: format!("{name} v{version}") })
    }

    /// The latest version of an ontology.
    pub fn ontology(&self, name: &str) -> Result<Arc<LoadedOntology>, HubError> {
        self.ontology_version(name, 0)
    }

    /// Load an ontology under `name` as a new version. If the latest version
    /// has the same content hash, nothing is loaded and it is returned.
    pub fn load_ontology(
        &self,
        caller: &Caller,
        name: &str,
        content: &[u8],
        format: RdfFormat,
    ) -> Result<OntologySummary, HubError> {
        caller.require_admin("LoadOntology")?;
        validate_name("name", name)?;
        let hash = hex(&Sha256::digest(content));
        // Loads are serialised by `loading` (so versions are numbered in
        // order); the registry is locked only to read the latest version and
        // to publish the new one, never while parsing or storing, so a large
        // load does not stall other tenants' calls.
        let _loading = lock(&self.loading);
        if let Ok(last) = self.ontology(name)
            && last.record.hash == hash
        {
            return Ok(self.summary(caller, last));
        }
        let version = self.ontology(name).map(|o| o.record.version + 1).unwrap_or(1);
        let graph = rdf::ontology_iri(name, version);
        let (ontology, quads) = Ontology::prepare_with_limit(content, format, graph, self.config.rdf_max_depth)
            .map_err(|source| HubError::Ontology { field: "content".into(), source })?;
        let record = OntologyRecord { name: name.to_string(), version, hash, loaded_at: now_rfc3339() };
        self.storage.save_ontology(&record, &quads)?;
        let loaded = Arc::new(LoadedOntology { record, ontology });
        self.registry
            .write()
            .expect("registry lock")
            .ontologies
            .entry(name.to_string())
            .or_default()
            .push(loaded.clone());
        Ok(self.summary(caller, loaded))
    }

    fn summary(&self, caller: &Caller, loaded: Arc<LoadedOntology>) -> OntologySummary {
        let session_count = self.sessions_using(caller, &loaded.record.name);
        OntologySummary { loaded, session_count }
    }

    /// The caller's sessions on any version of `name` (other tenants'
    /// sessions are not theirs to count). Takes no session lock.
    fn sessions_using(&self, caller: &Caller, name: &str) -> usize {
        let reg = self.registry.read().expect("registry lock");
        reg.sessions.iter().filter(|(k, s)| s.ontology_name == name && caller.owns(k)).count()
    }

    /// Latest version of every ontology, by name.
    pub fn list_ontologies(&self, caller: &Caller) -> Vec<OntologySummary> {
        let latest: Vec<Arc<LoadedOntology>> = self
            .registry
            .read()
            .expect("registry lock")
            .ontologies
            .values()
            .filter_map(|v| v.last().cloned())
            .collect();
        latest.into_iter().map(|l| self.summary(caller, l)).collect()
    }

    /// One ontology version (0 = latest).
    pub fn get_ontology(&self, caller: &Caller, name: &str, version: u32) -> Result<OntologySummary, HubError> {
        Ok(self.summary(caller, self.ontology_version(name, version)?))
    }

    /// Delete every version of an ontology; refused while a session uses it.
    pub fn delete_ontology(&self, caller: &Caller, name: &str) -> Result<usize, HubError> {
        caller.require_admin("DeleteOntology")?;
        validate_name("name", name)?;
        let _loading = lock(&self.loading);
        let mut reg = self.registry.write().expect("registry lock");
        if !reg.ontologies.contains_key(name) {
            return Err(HubError::NotFound { kind: "ontology", name: name.into() });
        }
        // The slots know their ontology without their locks: no session
        // lock is taken while the registry is held.
        let users: Vec<String> =
            reg.sessions.iter().filter(|(_, s)| s.ontology_name == name).map(|(id, _)| id.clone()).collect();
        if !users.is_empty() {
            return Err(HubError::FailedPrecondition(format!(
                "ontology {name:?} is used by {} session(s) ({}); delete them first",
                users.len(),
                users.iter().take(5).cloned().collect::<Vec<_>>().join(", ")
            )));
        }
        // Unpublished first (no new session can pick it), stored outside the
        // registry lock, put back if the store fails.
        let versions = reg.ontologies.remove(name).expect("checked above");
        drop(reg);
        let vs: Vec<u32> = versions.iter().map(|o| o.record.version).collect();
        if let Err(e) = self.storage.delete_ontology(name, &vs) {
            self.registry.write().expect("registry lock").ontologies.insert(name.to_string(), versions);
            return Err(e.into());
        }
        Ok(vs.len())
    }

    /// Resolve a label in the latest version of an ontology.
    pub fn resolve(
        &self,
        ontology: &str,
        label: &str,
        lang: &str,
    ) -> Result<(Arc<LoadedOntology>, Vec<ClassId>), HubError> {
        check_label("label", label)?;
        let o = self.ontology(ontology)?;
        let classes = o
            .ontology
            .resolve(label, lang_opt(lang))
            .map_err(|source| HubError::Ontology { field: "label".into(), source })?;
        Ok((o, classes))
    }

    /// Relation and paper likelihood between two labels.
    pub fn relate(
        &self,
        ontology: &str,
        a: &str,
        b: &str,
        lang: &str,
    ) -> Result<(Arc<LoadedOntology>, ClassId, ClassId, Relation, f64), HubError> {
        check_label("a", a)?;
        check_label("b", b)?;
        let o = self.ontology(ontology)?;
        let r = |field: &str, l: &str| {
            o.ontology
                .resolve_one(l, lang_opt(lang))
                .map_err(|source| HubError::Ontology { field: field.into(), source })
        };
        let (ca, cb) = (r("a", a)?, r("b", b)?);
        let relation = o.ontology.relate(ca, cb);
        Ok((o.clone(), ca, cb, relation, PaperTable::default().likelihood(relation)))
    }

    /// The observation factor of one label against the classes seen at a
    /// place (paper table): best likelihood, the class giving it, and each.
    #[allow(clippy::type_complexity)]
    pub fn likelihood(
        &self,
        ontology: &str,
        observed: &str,
        seen: &[String],
        lang: &str,
    ) -> Result<(Arc<LoadedOntology>, Option<(ClassId, Relation, f64)>, Vec<f64>), HubError> {
        if seen.is_empty() {
            return Err(invalid("seen", "is empty: give at least one class seen at the place"));
        }
        check_label("observed", observed)?;
        if seen.len() > 1000 {
            return Err(invalid("seen", format!("has {} entries; at most 1000", seen.len())));
        }
        for (i, l) in seen.iter().enumerate() {
            check_label(&format!("seen[{i}]"), l)?;
        }
        let o = self.ontology(ontology)?;
        let obs = o
            .ontology
            .resolve_one(observed, lang_opt(lang))
            .map_err(|source| HubError::Ontology { field: "observed".into(), source })?;
        let table = PaperTable::default();
        let mut best: Option<(ClassId, Relation, f64)> = None;
        let mut each = Vec::with_capacity(seen.len());
        for (i, s) in seen.iter().enumerate() {
            let c = o
                .ontology
                .resolve_one(s, lang_opt(lang))
                .map_err(|source| HubError::Ontology { field: format!("seen[{i}]"), source })?;
            let rel = o.ontology.relate(obs, c);
            let l = table.likelihood(rel);
            each.push(l);
            if best.is_none_or(|b| l > b.2) {
                best = Some((c, rel, l));
            }
        }
        Ok((o.clone(), best, each))
    }

    // ----- sessions -----

    /// One of the caller's sessions, by the id the caller knows; another
    /// tenant's session is NOT_FOUND, exactly as a missing one.
    fn session(&self, caller: &Caller, id: &str) -> Result<(String, Arc<SessionSlot>), HubError> {
        let key = caller.session_key(id)?;
        let reg = self.registry.read().expect("registry lock");
        if let Some(why) = reg.quarantined.get(&key) {
            return Err(HubError::FailedPrecondition(format!(
                "session {id:?} is quarantined: it could not be restored at start-up ({why}); DeleteSession removes it"
            )));
        }
        let s = reg
            .sessions
            .get(&key)
            .cloned()
            .ok_or_else(|| HubError::NotFound { kind: "session", name: id.to_string() })?;
        Ok((key, s))
    }

    fn new_session_meta(
        &self,
        caller: &Caller,
        ontology: &str,
        params: EngineParams,
        id: &str,
        language: &str,
    ) -> Result<(SessionMeta, Arc<LoadedOntology>), HubError> {
        let o = self.ontology(ontology).map_err(|e| match e {
            HubError::NotFound { .. } => HubError::NotFound { kind: "ontology", name: ontology.to_string() },
            other => other,
        })?;
        params.validate().map_err(|e| invalid("params", e.to_string()))?;
        let id = if id.is_empty() {
            use rand::Rng;
            caller.session_key(&format!("s-{:016x}", rand::rng().random::<u64>()))?
        } else {
            caller.session_key(id)?
        };
        // Empty means English; otherwise a BCP 47-looking tag.
        let tag_ok = language.len() <= 16 && language.chars().all(|c| c.is_ascii_alphanumeric() || c == '-');
        if !tag_ok {
            return Err(invalid("language", format!("{} is not a language tag", shown(language))));
        }
        let meta = SessionMeta {
            id,
            ontology_name: o.record.name.clone(),
            ontology_version: o.record.version,
            ontology_hash: o.record.hash.clone(),
            params,
            language: if language.is_empty() { "en".into() } else { language.to_ascii_lowercase() },
            created_at: now_rfc3339(),
        };
        Ok((meta, o))
    }

    fn insert_session(
        &self,
        meta: SessionMeta,
        ontology: Arc<LoadedOntology>,
        state: MapState,
    ) -> Result<SessionSummary, HubError> {
        let mut reg = self.registry.write().expect("registry lock");
        if reg.sessions.contains_key(&meta.id) || reg.quarantined.contains_key(&meta.id) {
            return Err(HubError::AlreadyExists { kind: "session", name: public_id(&meta.id).to_string() });
        }
        if reg.sessions.len() + reg.quarantined.len() >= self.config.max_sessions {
            return Err(HubError::ResourceExhausted(format!(
                "the server holds {} sessions, its limit (max_sessions); delete some first",
                reg.sessions.len()
            )));
        }
        let tenant = tenant_of(&meta.id);
        let held = reg.sessions.keys().filter(|k| tenant_of(k) == tenant).count();
        if held >= self.config.max_sessions_per_tenant {
            return Err(HubError::ResourceExhausted(format!(
                "tenant {tenant:?} holds {held} sessions, its limit (max_sessions_per_tenant); delete some first"
            )));
        }
        if !reg.ontologies.get(&meta.ontology_name).is_some_and(|v| v.iter().any(|o| Arc::ptr_eq(o, &ontology))) {
            return Err(HubError::NotFound { kind: "ontology", name: meta.ontology_name });
        }
        // The id is taken in the registry now, by a slot whose lock this call
        // holds; the registry is released before storing (an imported map
        // can take seconds), so only callers of this very id wait.
        let key = meta.id.clone();
        let summary = SessionSummary { meta: meta.clone(), steps: state.steps, places: state.map.len() };
        let new = slot(Session { meta, ontology, state, deleted: false });
        let mut guard = lock(&new);
        reg.sessions.insert(key.clone(), new.clone());
        drop(reg);
        let stored = self.storage.create_session(&guard.meta, &guard.state, &guard.ontology.ontology);
        if let Err(e) = stored {
            guard.deleted = true;
            drop(guard);
            let mut reg = self.registry.write().expect("registry lock");
            if reg.sessions.get(&key).is_some_and(|s| Arc::ptr_eq(s, &new)) {
                reg.sessions.remove(&key);
            }
            return Err(e.into());
        }
        Ok(summary)
    }

    /// Create a session on the latest version of an ontology.
    pub fn create_session(
        &self,
        caller: &Caller,
        ontology: &str,
        params: EngineParams,
        id: &str,
        language: &str,
    ) -> Result<SessionSummary, HubError> {
        let (meta, o) = self.new_session_meta(caller, ontology, params, id, language)?;
        self.insert_session(meta, o, MapState::new())
    }

    /// Describe a session.
    pub fn get_session(&self, caller: &Caller, id: &str) -> Result<SessionSummary, HubError> {
        let (_, s) = self.session(caller, id)?;
        let s = lock(&s);
        Ok(SessionSummary { meta: s.meta.clone(), steps: s.state.steps, places: s.state.map.len() })
    }

    /// A page of the caller's sessions with ids after `after`, and the
    /// token of the next page if more follow.
    pub fn list_sessions(
        &self,
        caller: &Caller,
        after: &str,
        page_size: usize,
    ) -> Result<(Vec<SessionSummary>, Option<String>), HubError> {
        let after = if after.is_empty() { String::new() } else { caller.session_key(after)? };
        let page: Vec<(String, Arc<SessionSlot>)> = {
            let reg = self.registry.read().expect("registry lock");
            reg.sessions
                .range::<str, _>((std::ops::Bound::Excluded(after.as_str()), std::ops::Bound::Unbounded))
                .filter(|(k, _)| caller.owns(k))
                .take(page_size + 1)
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect()
        };
        let more = page.len() > page_size;
        let items: Vec<SessionSummary> = page
            .iter()
            .take(page_size)
            .map(|(_, s)| {
                let s = lock(s);
                SessionSummary { meta: s.meta.clone(), steps: s.state.steps, places: s.state.map.len() }
            })
            .collect();
        let next = if more { items.last().map(|s| public_id(&s.meta.id).to_string()) } else { None };
        Ok((items, next))
    }

    /// Delete a session and its map (a quarantined one too).
    pub fn delete_session(&self, caller: &Caller, id: &str) -> Result<(), HubError> {
        let key = caller.session_key(id)?;
        if self.registry.read().expect("registry lock").quarantined.contains_key(&key) {
            self.storage.delete_session(&key)?;
            self.registry.write().expect("registry lock").quarantined.remove(&key);
            return Ok(());
        }
        let (key, s_slot) = self.session(caller, id)?;
        let mut s = lock(&s_slot);
        if s.deleted {
            return Err(HubError::NotFound { kind: "session", name: id.to_string() });
        }
        self.storage.delete_session(&key)?;
        s.deleted = true;
        // Never wait for the registry while holding a session (the lock
        // order is registry, then session). Only this slot is removed: a
        // session re-created under the same id since is another slot.
        drop(s);
        let mut reg = self.registry.write().expect("registry lock");
        if reg.sessions.get(&key).is_some_and(|x| Arc::ptr_eq(x, &s_slot)) {
            reg.sessions.remove(&key);
        }
        Ok(())
    }

    /// One localization step, committed before it returns.
    pub fn localize(
        &self,
        caller: &Caller,
        id: &str,
        odometry: Odometry,
        labels: &[String],
    ) -> Result<StepReport, HubError> {
        self.localize_instance(caller, id, None, odometry, labels)
    }

    /// [`Hub::localize`] on one instance of the session: with
    /// `expected_instance` set (a Walk stream's first step's
    /// [`StepReport::instance`]), a session deleted and re-created under the
    /// same id since is NOT_FOUND, not stepped.
    pub fn localize_instance(
        &self,
        caller: &Caller,
        id: &str,
        expected_instance: Option<u64>,
        odometry: Odometry,
        labels: &[String],
    ) -> Result<StepReport, HubError> {
        if labels.len() > MAX_LABELS_PER_STEP {
            return Err(invalid("labels", format!("has {} labels; at most {MAX_LABELS_PER_STEP}", labels.len())));
        }
        let (key, slot) = self.session(caller, id)?;
        if expected_instance.is_some_and(|i| i != slot.instance) {
            return Err(HubError::NotFound {
                kind: "session",
                name: format!("{id} (deleted since this stream's first step; the new one needs a new stream)"),
            });
        }
        let mut s = lock(&slot);
        if s.deleted {
            return Err(HubError::NotFound { kind: "session", name: id.to_string() });
        }
        if labels.is_empty() {
            return Err(HubError::Step(StepError::NoLabels));
        }
        let lang = s.meta.language.clone();
        let mut observed = Vec::with_capacity(labels.len());
        for (i, word) in labels.iter().enumerate() {
            check_label(&format!("labels[{i}]"), word)?;
            let class = s
                .ontology
                .ontology
                .resolve_one(word, Some(&lang))
                .map_err(|source| HubError::Ontology { field: format!("labels[{i}]"), source })?;
            observed.push(ObservedLabel { class, word: word.trim().to_string() });
        }
        let input = StepInput { odometry, labels: observed };
        let session = &mut *s;
        // The engine checks everything before it changes the state, so it
        // should never panic; if it does anyway (a bug), the state may be
        // half-changed: it is put back as stored, and the call fails.
        let stepped =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.step_locked(&key, id, session, &input)));
        let outcome = match stepped {
            Ok(result) => result?,
            Err(payload) => {
                let why = panic_text(payload.as_ref());
                tracing::error!(session = %key, panic = %why, "a step panicked; restoring the session as stored");
                match self.read_session(&key) {
                    Ok(fresh) => session.state = fresh.state,
                    Err(e) => {
                        // Neither memory nor store can be trusted: quarantine.
                        session.deleted = true;
                        drop(s);
                        let mut reg = self.registry.write().expect("registry lock");
                        if reg.sessions.get(&key).is_some_and(|x| Arc::ptr_eq(x, &slot)) {
                            reg.sessions.remove(&key);
                        }
                        reg.quarantined
                            .insert(key.clone(), format!("a step panicked ({why}) and reloading failed: {e}"));
                        return Err(HubError::Internal(format!("the step failed ({why}); the session is quarantined")));
                    }
                }
                return Err(HubError::Internal(format!("the step failed ({why}); the session is unchanged")));
            }
        };
        Ok(StepReport {
            outcome,
            step: session.state.steps,
            ontology: session.ontology.clone(),
            language: lang,
            instance: slot.instance,
        })
    }

    /// The step and its commit, with the session locked. On any error the
    /// in-memory state is as stored.
    fn step_locked(
        &self,
        key: &str,
        id: &str,
        session: &mut Session,
        input: &StepInput,
    ) -> Result<StepOutcome, HubError> {
        // At the place limit, step a copy: if the step would add a place it
        // is refused and nothing changes.
        let places_before = session.state.map.len();
        let at_limit = places_before >= self.config.max_places_per_session;
        let mut trial = at_limit.then(|| session.state.clone());
        let target = trial.as_mut().unwrap_or(&mut session.state);
        let (outcome, changes) = crate::mapping::localize_recorded(
            &session.meta.params,
            session.ontology.ontology.relations(),
            target,
            input,
        )?;
        if at_limit && outcome.created {
            return Err(HubError::ResourceExhausted(format!(
                "session {id:?} has {places_before} places, its limit (max_places_per_session): this step would add one"
            )));
        }
        let committed = self.storage.commit_step(key, target, outcome.place, &changes, &session.ontology.ontology);
        if let Err(e) = committed {
            // Nothing was stored: put the in-memory state back as stored.
            if let Ok(fresh) = self.read_session(key) {
                session.state = fresh.state;
            }
            return Err(e.into());
        }
        if let Some(t) = trial {
            session.state = t;
        }
        Ok(outcome)
    }

    /// A copy of a session's map and belief.
    pub fn get_map(&self, caller: &Caller, id: &str) -> Result<MapSnapshot, HubError> {
        let (_, s) = self.session(caller, id)?;
        let s = lock(&s);
        Ok(MapSnapshot { state: s.state.clone(), ontology: s.ontology.clone(), language: s.meta.language.clone() })
    }

    /// Export a session's map: its graph as Turtle or JSON-LD, or GeoJSON.
    pub fn export_map(
        &self,
        caller: &Caller,
        id: &str,
        format: MapFormat,
    ) -> Result<(Vec<u8>, &'static str), HubError> {
        let (key, s) = self.session(caller, id)?;
        let s = lock(&s);
        Ok(match format {
            MapFormat::Turtle => (self.storage.dump_session(&key, RdfFormat::Turtle)?, "text/turtle"),
            MapFormat::JsonLd => (
                self.storage.dump_session(&key, RdfFormat::JsonLd { profile: JsonLdProfileSet::empty() })?,
                "application/ld+json",
            ),
            MapFormat::GeoJson => {
                (geojson(&s.meta, &s.state, &s.ontology.ontology).into_bytes(), "application/geo+json")
            }
        })
    }

    /// Create a session from an exported map (Turtle or JSON-LD). The walker
    /// starts at `start` or, if none, anywhere (uniform belief).
    pub fn import_map(
        &self,
        caller: &Caller,
        content: &[u8],
        format: MapFormat,
        spec: SessionSpec<'_>,
        start: Option<PlaceId>,
    ) -> Result<SessionSummary, HubError> {
        let rdf_format = match format {
            MapFormat::Turtle => RdfFormat::Turtle,
            MapFormat::JsonLd => RdfFormat::JsonLd { profile: JsonLdProfileSet::empty() },
            MapFormat::GeoJson => return Err(invalid("format", "GeoJSON cannot be imported: use Turtle or JSON-LD")),
        };
        let (meta, o) = self.new_session_meta(caller, spec.ontology, spec.params, spec.id, spec.language)?;
        let scratch = NamedNode::new_unchecked("urn:semmap:import");
        let quads = parse_with_limit(content, rdf_format, &scratch, self.config.rdf_max_depth)
            .map_err(|source| HubError::Ontology { field: "content".into(), source })?;
        let subjects = rdf::group_by_subject(quads);
        // The limits a walk obeys, checked before anything is built or
        // stored: the place count, then (in read_map) ids, positions and
        // counts, then the words.
        let places = rdf::count_places(&subjects);
        if places > self.config.max_places_per_session {
            return Err(HubError::ResourceExhausted(format!(
                "content holds {places} places; a session may hold {} (max_places_per_session)",
                self.config.max_places_per_session
            )));
        }
        let (map, _) = rdf::read_map(&subjects, &o.ontology)?;
        if map.is_empty() {
            return Err(invalid("content", "holds no smm:Place"));
        }
        for p in map.places() {
            for word in p.words.keys() {
                check_label(&format!("content: place {} word", p.id.0), word)?;
            }
        }
        let belief = match start {
            Some(p) => {
                if map.place(p).is_none() {
                    return Err(invalid("start_place_id", format!("{} is not a place of the map", p.0)));
                }
                Belief::certain(p)
            }
            None => Belief::from_weights(map.places().map(|p| (p.id, 1.0)).collect(), 0.0),
        };
        let state = MapState { current: start, map, belief, steps: 0, heading_offset_rad: 0.0 };
        self.insert_session(meta, o, state)
    }

    // ----- queries -----

    /// The graphs a query may see: the named sessions (the caller's own
    /// only) and ontologies (latest versions), and the vocabulary.
    pub fn query_graphs(
        &self,
        caller: &Caller,
        sessions: &[String],
        ontologies: &[String],
    ) -> Result<Vec<NamedNode>, HubError> {
        // A name given twice is one graph; the lists are capped, raw and
        // without repeats, so a huge list is refused before any lookup.
        let unique = |field: &str, list: &[String]| -> Result<std::collections::BTreeSet<String>, HubError> {
            let too_many =
                |n: usize| invalid(field, format!("names {n} graphs; at most {MAX_QUERY_GRAPHS} (without repeats)"));
            if list.len() > 4 * MAX_QUERY_GRAPHS {
                return Err(too_many(list.len()));
            }
            let set: std::collections::BTreeSet<String> = list.iter().cloned().collect();
            if set.len() > MAX_QUERY_GRAPHS {
                return Err(too_many(set.len()));
            }
            Ok(set)
        };
        let (sessions, ontologies) = (unique("sessions", sessions)?, unique("ontologies", ontologies)?);
        let mut graphs = vec![NamedNode::new_unchecked(rdf::VOCABULARY_GRAPH)];
        for id in &sessions {
            let (key, _) = self.session(caller, id)?;
            graphs.push(rdf::session_iri(&key));
        }
        for name in &ontologies {
            let o = self.ontology(name)?;
            graphs.push(rdf::ontology_iri(name, o.record.version));
        }
        Ok(graphs)
    }

    /// Effective limits for a request's timeout and row limit (0 = the
    /// server's; never above it) and the server's size limit.
    pub fn query_limits(&self, timeout_ms: u32, row_limit: u32) -> query::Limits {
        let t = if timeout_ms == 0 {
            self.config.query_timeout
        } else {
            Duration::from_millis(timeout_ms.into()).min(self.config.query_timeout)
        };
        let r = if row_limit == 0 { self.config.row_limit } else { (row_limit as usize).min(self.config.row_limit) };
        query::Limits {
            rows: r,
            bytes: self.config.query_max_bytes,
            timeout: t,
            max_depth: self.config.query_max_depth.min(query::DEFAULT_MAX_DEPTH),
            max_chain: self.config.query_max_chain.min(query::DEFAULT_MAX_CHAIN),
            max_total: self.config.query_max_total.min(query::DEFAULT_MAX_TOTAL),
            max_parse_work: self.config.query_max_parse_work.min(query::DEFAULT_MAX_PARSE_WORK),
        }
    }

    /// Run a read-only query (blocking; cancel through `cancel`).
    pub fn query(
        &self,
        text: &str,
        graphs: &[NamedNode],
        format: Option<ResultFormat>,
        limits: query::Limits,
        cancel: CancellationToken,
    ) -> Result<QueryOutput, HubError> {
        Ok(query::run(self.storage.store(), text, graphs, format, limits, cancel)?)
    }
}

fn lang_opt(lang: &str) -> Option<&str> {
    if lang.is_empty() { None } else { Some(lang) }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// GeoJSON of a map: places as Points, transitions as LineStrings.
/// Coordinates are metres in the session's local frame (x east, y north),
/// not WGS 84; the collection says so in its `properties.frame`.
fn geojson(meta: &SessionMeta, state: &MapState, ontology: &Ontology) -> String {
    use serde_json::json;
    let mut features = Vec::new();
    for p in state.map.places() {
        let classes: Vec<_> = p
            .classes
            .iter()
            .map(|(c, n)| json!({"iri": ontology.class_iri(*c), "label": ontology.display_label(*c, Some(&meta.language)), "count": n}))
            .collect();
        features.push(json!({
            "type": "Feature",
            "id": p.id.0,
            "geometry": {"type": "Point", "coordinates": [p.position_in_map.x, p.position_in_map.y]},
            "properties": {"kind": "place", "classes": classes, "words": p.words, "visits": p.visits,
                           "belief": state.belief.probability(p.id)},
        }));
    }
    for (f, t, tr) in state.map.transitions() {
        let (a, b) = (state.map.place(f).expect("edge end"), state.map.place(t).expect("edge end"));
        features.push(json!({
            "type": "Feature",
            "geometry": {"type": "LineString", "coordinates": [[a.position_in_map.x, a.position_in_map.y], [b.position_in_map.x, b.position_in_map.y]]},
            "properties": {"kind": "transition", "from": f.0, "to": t.0, "count": tr.count,
                           "dx_m": tr.displacement_in_map.x, "dy_m": tr.displacement_in_map.y},
        }));
    }
    json!({
        "type": "FeatureCollection",
        "properties": {"session": public_id(&meta.id), "frame": "local metres: x east, y north, origin at the session start; not WGS 84",
                       "current_place": state.current.map(|c| c.0)},
        "features": features,
    })
    .to_string()
}

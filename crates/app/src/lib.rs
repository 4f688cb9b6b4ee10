//! The application core behind the service: ontologies and sessions in
//! memory, made durable through [`semmap_store`]. Blocking and synchronous;
//! the gRPC layer calls it from blocking threads. It knows no protobuf.
//!
//! Durability: a hub opened with a step log ([`Hub::open_with_log`], what
//! `semmap serve` does) answers a step once its record is durable in the
//! log. The sessions' RDF graphs are not stored: a query or an RDF export
//! makes the graph of each session it names from the session's state in
//! memory, under the session's lock ([`semmap_store::graph`]), so it has
//! every step acknowledged before it, and steps pay nothing for it. At
//! start the sessions come from the log (snapshot + replay). A hub without
//! a log ([`Hub::open`]: tests, fuzzing, in-memory stores) keeps its
//! sessions in memory only.
//!
//! Concurrency: the registry is behind one `RwLock` held only to look things
//! up or insert them; each session has its own `Mutex`, held for the whole
//! step (engine + append), so steps on one session are serialised and
//! different sessions run in parallel.

#![warn(missing_docs)]

mod config;
mod error;
mod follow;
mod log;
mod maps;
mod ontologies;
mod queries;
mod sessions;
mod tenants;

pub use config::HubConfig;
pub(crate) use error::invalid;
pub use error::{ErrorCode, HubError};
pub use follow::{CommitToken, MAX_COMMIT_TOKENS};
pub use maps::{MapFormat, MapSnapshot};
pub use ontologies::{BestMatch, LoadOptions, LoadedOntology, ObservationFactor, OntologySummary, Relatedness};
pub use semmap_core::shown;
pub use sessions::{SessionSpec, SessionSummary, Step, StepDone, StepReport};
pub(crate) use tenants::tenant_of;
pub use tenants::{Caller, DEFAULT_TENANT, Tokens, TokensError, authenticate, public_id};

use std::collections::BTreeMap;
use std::sync::{Arc, Condvar, Mutex, MutexGuard, RwLock, Weak};
use std::time::SystemTime;

use semmap_core::mapping::{MapState, StateSnapshot};
pub use semmap_journal::{Durability, Journal, JournalError, MemoryLog, Recovered, StepLog};
use semmap_store::rdf::SessionMeta;
use semmap_store::{Storage, StorageError};

use semmap_store::graph::SessionGraph;

struct Session {
    meta: SessionMeta,
    ontology: Arc<LoadedOntology>,
    state: MapState,
    deleted: bool,
    /// The session's RDF graph as of its last step, once a query or an
    /// export made it; every step drops it.
    graph: Option<Arc<SessionGraph>>,
    /// A step of this session is waiting for the step log to make it
    /// durable: nobody else may see or step the session until it is, or
    /// is undone (see [`SessionSlot::lock`]).
    stepping: bool,
    /// The LSN of the session's last record in the step log.
    lsn: u64,
    /// Records in the step log since its last snapshot.
    tail: u64,
}

impl Session {
    fn new(meta: SessionMeta, ontology: Arc<LoadedOntology>, state: MapState) -> Session {
        Session { meta, ontology, state, deleted: false, graph: None, stepping: false, lsn: 0, tail: 0 }
    }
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
    /// The session's stream as start-up read it, until it is replayed
    /// (by the restorer thread, or by the first call that needs the
    /// session, whichever comes first); the cell holds a placeholder until
    /// then.
    unrestored: Mutex<Option<Recovered>>,
    cell: Mutex<Session>,
    /// Signalled when a step stops `stepping`.
    idle: Condvar,
    /// With a shared step log: an append of this session was fenced or its
    /// outcome is unknown, so memory may be behind the log. The next call
    /// that finds the slot replaces it with the session read again.
    stale: std::sync::atomic::AtomicBool,
}

impl SessionSlot {
    /// The session, once no step of it waits for the step log: what every
    /// reader and writer takes, so nothing ever sees a step that is not
    /// durable yet (and may still be undone).
    fn lock(&self) -> MutexGuard<'_, Session> {
        let mut s = lock(&self.cell);
        while s.stepping {
            s = self.idle.wait(s).unwrap_or_else(|p| p.into_inner());
        }
        s
    }

    /// The session, if nobody holds it and no step of it waits for the step
    /// log (`None` otherwise): for callers that must not wait, even for a
    /// query making the session's graph under its lock.
    fn try_lock_idle(&self) -> Option<MutexGuard<'_, Session>> {
        let s = match self.cell.try_lock() {
            Ok(s) => s,
            Err(std::sync::TryLockError::Poisoned(p)) => p.into_inner(),
            Err(std::sync::TryLockError::WouldBlock) => return None,
        };
        (!s.stepping).then_some(s)
    }
}

pub(crate) fn slot(session: Session) -> Arc<SessionSlot> {
    static NEXT_INSTANCE: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    let instance = NEXT_INSTANCE.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    slot_of(session, instance)
}

/// A slot for `session` as instance `instance` (a session read again from a
/// shared log keeps the instance of the slot it replaces).
pub(crate) fn slot_of(session: Session, instance: u64) -> Arc<SessionSlot> {
    Arc::new(SessionSlot {
        ontology_name: session.meta.ontology_name.clone(),
        instance,
        unrestored: Mutex::new(None),
        cell: Mutex::new(session),
        idle: Condvar::new(),
        stale: std::sync::atomic::AtomicBool::new(false),
    })
}

/// Why a session registered from the step log is not replayed.
pub(crate) enum Unrestored {
    /// For good: it is quarantined, for this reason.
    Quarantined(String),
    /// Not now: reading its records failed in a way that may pass (a
    /// cluster electing a leader); it stays to be replayed at its next call.
    Later(semmap_journal::JournalError),
}

/// Replay a session registered at start-up (or read from a shared log), if
/// it is not yet: its stream replaces the placeholder. One that cannot be
/// restored is quarantined (removed from the sessions, its reason kept);
/// one whose records cannot be read just now is left to be replayed later.
/// Lock order: the slot's `unrestored`, then the registry, then the session.
fn restore_slot(
    registry: &RwLock<Registry>,
    log: Option<&dyn StepLog>,
    key: &str,
    slot: &Arc<SessionSlot>,
) -> Result<(), Unrestored> {
    let mut unrestored = lock(&slot.unrestored);
    let Some(mut r) = unrestored.take() else {
        return Ok(());
    };
    let ontology = slot.lock().ontology.clone();
    // The tail is read now, not at start: reading every stream's records
    // before serving was most of a restart's time (1.3 s for 10^6 records).
    let after = r.snapshot.as_ref().map_or(0, |(l, _)| *l);
    let restored = match log.map_or(Ok(Vec::new()), |log| log.tail(&r.stream, after)) {
        // A session is never quarantined for a log that cannot answer now:
        // with a cluster that is every leader election.
        Err(e @ semmap_journal::JournalError::Unavailable(_)) => {
            *unrestored = Some(r);
            return Err(Unrestored::Later(e));
        }
        Err(e) => Ok(Err(format!("reading its step log failed: {e}"))),
        Ok(tail) => {
            r.tail = tail;
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| log::restore(ontology, &r)))
        }
    };
    let why = match restored {
        Ok(Ok(session)) => {
            *slot.lock() = session;
            return Ok(());
        }
        Ok(Err(why)) => why,
        Err(payload) => format!("restoring it panicked: {}", panic_text(payload.as_ref())),
    };
    tracing::error!(session = %key, reason = %why, "session quarantined: it could not be restored");
    slot.lock().deleted = true;
    let mut reg = registry.write().expect("registry lock");
    if reg.sessions.get(key).is_some_and(|s| Arc::ptr_eq(s, slot)) {
        reg.sessions.remove(key);
    }
    reg.quarantined.insert(key.to_string(), why.clone());
    Err(Unrestored::Quarantined(why))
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
    /// Where steps are made durable; `None`: nowhere (in-memory hubs).
    log: Option<Arc<dyn StepLog>>,
    registry: Arc<RwLock<Registry>>,
    config: HubConfig,
    /// Serialises ontology loads (each name's versions are numbered in
    /// order) without holding the registry while a large ontology is stored.
    loading: Mutex<()>,
    /// The thread that replays the sessions registered at start-up.
    restorer: Mutex<Option<std::thread::JoinHandle<()>>>,
    stop_restoring: Arc<std::sync::atomic::AtomicBool>,
    /// Sessions whose snapshot is due, for the snapshotter thread.
    snapshots: Arc<SnapshotQueue>,
    snapshotter: Mutex<Option<std::thread::JoinHandle<()>>>,
    /// Sessions deleted since the hub opened (see [`Hub::deletions`]).
    deletions: std::sync::atomic::AtomicU64,
    /// Told of every change to a session (see [`Hub::observe_changes`]).
    observer: RwLock<Option<ChangeObserver>>,
}

/// Told the key of a session (as [`Caller::session_key`] makes it) each
/// time the session changed: a step was taken (durable), or it was
/// deleted. It runs on the thread that made the change — for a step, the
/// step log's committer — so it must be quick and must not call the hub.
pub type ChangeObserver = Arc<dyn Fn(&str) + Send + Sync>;

/// A session whose snapshot is due: its key and its slot (if it still is).
type DueSnapshot = (String, Weak<SessionSlot>);

/// Sessions whose snapshot is due (see [`sessions::snapshot_if_due`]): taken
/// off the step's path, which may be the step log's own thread.
#[derive(Default)]
pub(crate) struct SnapshotQueue {
    /// (key, slot); `None` once the hub is closing.
    due: Mutex<Option<std::collections::VecDeque<DueSnapshot>>>,
    wanted: Condvar,
}

impl SnapshotQueue {
    pub(crate) fn push(&self, key: String, slot: &Arc<SessionSlot>) {
        if let Some(q) = lock(&self.due).as_mut() {
            q.push_back((key, Arc::downgrade(slot)));
            self.wanted.notify_one();
        }
    }

    /// The next due session; `None` once closing.
    fn next(&self) -> Option<DueSnapshot> {
        let mut due = lock(&self.due);
        loop {
            match due.as_mut()?.pop_front() {
                Some(x) => return Some(x),
                None => due = self.wanted.wait(due).unwrap_or_else(|p| p.into_inner()),
            }
        }
    }
}

impl Drop for Hub {
    /// The restorer stops (between two sessions) and is joined.
    fn drop(&mut self) {
        self.stop_restoring.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = lock(&self.restorer).take() {
            let _ = t.join();
        }
        // Snapshots not yet taken are left: the records they would cover
        // stay in the log, and a restart replays them.
        *lock(&self.snapshots.due) = None;
        self.snapshots.wanted.notify_all();
        if let Some(t) = lock(&self.snapshotter).take() {
            let _ = t.join();
        }
    }
}

/// The error for a call on a quarantined session.
pub(crate) fn quarantined_error(id: &str, why: &str) -> HubError {
    HubError::FailedPrecondition(format!(
        "session {id:?} is quarantined: it could not be restored at start-up ({why}); DeleteSession removes it"
    ))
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
    /// Open a hub over a storage without a step log: ontologies from the
    /// store, sessions in memory only (tests, fuzzing, in-memory stores;
    /// see [`Hub::open_with_log`] for durability). Session graphs a store
    /// from before the step log holds are read.
    pub fn open(storage: Storage, config: HubConfig) -> Result<Hub, HubError> {
        Self::open_with_log(storage, None, config)
    }

    /// Open a hub over a storage and a step log: ontologies from the store,
    /// sessions from the log (snapshot + replay). A store whose sessions
    /// are not in the log yet (made before the step log) has them written
    /// into it first; session graphs left in the store by earlier versions
    /// (which stored them) are removed once the log has every session.
    pub fn open_with_log(storage: Storage, log: Option<Arc<dyn StepLog>>, config: HubConfig) -> Result<Hub, HubError> {
        let hub = Hub {
            storage,
            log,
            registry: Arc::new(RwLock::new(Registry::default())),
            config,
            loading: Mutex::new(()),
            restorer: Mutex::new(None),
            stop_restoring: Arc::new(std::sync::atomic::AtomicBool::new(false)),
            snapshots: Arc::new(SnapshotQueue { due: Mutex::new(Some(Default::default())), wanted: Condvar::new() }),
            snapshotter: Mutex::new(None),
            deletions: std::sync::atomic::AtomicU64::new(0),
            observer: RwLock::new(None),
        };
        // A projector never writes to the log: no snapshots.
        if let Some(log) = hub.log.clone().filter(|_| !hub.config.projector) {
            let (queue, every) = (hub.snapshots.clone(), hub.config.snapshot_every);
            let thread = std::thread::Builder::new()
                .name("semmap-snapshot".into())
                .spawn(move || {
                    while let Some((key, slot)) = queue.next() {
                        if let Some(slot) = slot.upgrade() {
                            sessions::snapshot_if_due(log.as_ref(), every, &key, &mut slot.lock());
                        }
                    }
                })
                .map_err(|e| HubError::Internal(format!("starting the snapshot thread: {e}")))?;
            *lock(&hub.snapshotter) = Some(thread);
        }
        let records = hub.storage.ontology_records()?;
        {
            let mut reg = hub.registry.write().expect("registry lock");
            for record in records {
                let ontology = hub.storage.read_ontology(&record)?;
                reg.ontologies
                    .entry(record.name.clone())
                    .or_default()
                    .push(Arc::new(LoadedOntology { record, ontology }));
            }
        }
        match hub.log.clone() {
            None => hub.restore_from_graphs()?,
            Some(log) => hub.restore_from_log(log.as_ref())?,
        }
        Ok(hub)
    }

    fn restore_from_graphs(&self) -> Result<(), HubError> {
        for id in self.storage.session_ids()? {
            // One session that cannot be restored must not keep the server
            // (and every other session) down: it is quarantined, and a
            // panic while reading it counts as a failure to restore.
            let restored = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.read_session(&id)));
            let why = match restored {
                Ok(Ok(session)) => {
                    self.registry.write().expect("registry lock").sessions.insert(id, slot(session));
                    continue;
                }
                Ok(Err(HubError::Storage(StorageError::Store(e)))) => return Err(StorageError::Store(e).into()),
                Ok(Err(e)) => e.to_string(),
                Err(payload) => format!("restoring it panicked: {}", panic_text(payload.as_ref())),
            };
            self.quarantine_at_start(id, why);
        }
        Ok(())
    }

    fn quarantine_at_start(&self, key: String, why: String) {
        tracing::error!(session = %key, reason = %why, "session quarantined: it could not be restored");
        self.registry.write().expect("registry lock").quarantined.insert(key, why);
    }

    fn restore_from_log(&self, log: &dyn StepLog) -> Result<(), HubError> {
        if log.shared() {
            // Many processes serve the sessions of a shared log: each reads
            // a session when a call for it first arrives (`read_shared`),
            // none reads them all at start (a projector reads them all once
            // its ontologies are loaded: `Hub::follow_log`).
            return Ok(());
        }
        let started = std::time::Instant::now();
        // Heads only (names and snapshots): each stream's records are read
        // when it is replayed (`restore_slot`).
        let streams = log.heads()?;
        let read = started.elapsed();
        if !streams.iter().any(|r| r.stream == log::ADOPTED_STREAM) {
            // The store's graphs are the truth this once: into the log.
            self.restore_from_graphs()?;
            let sessions: Vec<(String, Arc<SessionSlot>)> = self
                .registry
                .read()
                .expect("registry lock")
                .sessions
                .iter()
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect();
            for (key, slot) in sessions {
                let s = slot.lock();
                log.snapshot(&key, 0, &log::snapshot_bytes(&s.meta, &StateSnapshot::from(&s.state)))?;
            }
            log.snapshot(log::ADOPTED_STREAM, 0, b"every session is in this log")?;
            return self.remove_stored_session_graphs();
        }
        self.register_heads(streams, read)?;
        self.remove_stored_session_graphs()
    }

    /// Register each stream's session from its snapshot's metadata, to be
    /// replayed later: by the restorer thread, or at once by the first
    /// call that needs it. So the server answers before every session is
    /// replayed (a replay costs ≈ 3 µs per record). A session this process
    /// holds already is left as it is.
    pub(crate) fn register_heads(&self, streams: Vec<Recovered>, read: std::time::Duration) -> Result<(), HubError> {
        let mut waiting = Vec::new();
        for r in streams {
            if r.stream == log::ADOPTED_STREAM {
                continue;
            }
            let key = r.stream.clone();
            match self.placeholder(r, None) {
                Ok(new) => {
                    let mut reg = self.registry.write().expect("registry lock");
                    if reg.sessions.contains_key(&key) {
                        continue;
                    }
                    reg.sessions.insert(key.clone(), new.clone());
                    waiting.push((key, new));
                }
                Err(why) => self.quarantine_at_start(key, why),
            }
        }
        tracing::info!(
            sessions = waiting.len(),
            read_ms = read.as_millis() as u64,
            "sessions registered from the step log; replaying them in the background"
        );
        let (registry, stop, log) = (self.registry.clone(), self.stop_restoring.clone(), self.log.clone());
        let thread = std::thread::Builder::new()
            .name("semmap-restore".into())
            .spawn(move || {
                let started = std::time::Instant::now();
                let (mut restored, mut quarantined) = (0usize, 0usize);
                for (key, slot) in waiting {
                    if stop.load(std::sync::atomic::Ordering::Relaxed) {
                        return;
                    }
                    match restore_slot(&registry, log.as_deref(), &key, &slot) {
                        Ok(()) => restored += 1,
                        Err(Unrestored::Quarantined(_)) => quarantined += 1,
                        // Replayed at its first call instead.
                        Err(Unrestored::Later(_)) => {}
                    }
                }
                tracing::info!(
                    restored,
                    quarantined,
                    replay_ms = started.elapsed().as_millis() as u64,
                    "sessions replayed from the step log"
                );
            })
            .map_err(|e| HubError::Internal(format!("starting the restore thread: {e}")))?;
        *lock(&self.restorer) = Some(thread);
        Ok(())
    }

    /// A slot for a stream's head, its session registered from the
    /// snapshot's metadata and replayed when first needed (`restore_slot`);
    /// the error says why it cannot be.
    pub(crate) fn placeholder(&self, r: Recovered, instance: Option<u64>) -> Result<Arc<SessionSlot>, String> {
        let meta = log::snapshot_meta(&r)?;
        let ontology = self.ontology_version(&meta.ontology_name, meta.ontology_version).map_err(|e| e.to_string())?;
        let session = Session::new(meta, ontology, MapState::new());
        let new = match instance {
            Some(i) => slot_of(session, i),
            None => slot(session),
        };
        *lock(&new.unrestored) = Some(r);
        Ok(new)
    }

    /// Session graphs in the store are from versions that stored them (a
    /// projection of the log then): the log has every session, so they go.
    fn remove_stored_session_graphs(&self) -> Result<(), HubError> {
        let ids = self.storage.session_ids()?;
        if ids.is_empty() {
            return Ok(());
        }
        tracing::info!(graphs = ids.len(), "removing session graphs stored by an earlier version");
        for id in ids {
            self.storage.delete_session(&id)?;
        }
        if let Err(e) = self.storage.sync().and_then(|()| self.storage.compact()) {
            tracing::warn!(error = %e, "compacting the store after removing old session graphs failed");
        }
        Ok(())
    }

    /// Replay a session registered at start-up if it is not yet (see
    /// [`restore_slot`]); a session that cannot be is quarantined, and the
    /// call gets FAILED_PRECONDITION; one whose log cannot be read now,
    /// UNAVAILABLE.
    pub(crate) fn ready(&self, key: &str, slot: &Arc<SessionSlot>) -> Result<(), HubError> {
        restore_slot(&self.registry, self.log.as_deref(), key, slot).map_err(|e| match e {
            Unrestored::Quarantined(why) => quarantined_error(public_id(key), &why),
            Unrestored::Later(e) => HubError::Journal(e),
        })
    }

    /// Replay, on this thread, every session registered at start-up that
    /// is not yet (tests, and what a caller does before it trusts
    /// [`Hub::quarantined`] to be complete).
    pub fn restore_all(&self) {
        let slots: Vec<(String, Arc<SessionSlot>)> =
            self.registry.read().expect("registry lock").sessions.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
        for (key, slot) in slots {
            let _ = restore_slot(&self.registry, self.log.as_deref(), &key, &slot);
        }
    }

    /// The first failure of a write path (the store or the step log), if
    /// any: from then on steps are refused until a restart, and the service
    /// reports itself unhealthy.
    pub fn write_fault(&self) -> Option<String> {
        self.storage.write_fault().or_else(|| self.log.as_ref().and_then(|l| l.fault()))
    }

    /// Why steps cannot be made durable just now, if they cannot, where
    /// that passes without a restart (a shared step log that has lost its
    /// quorum): the service reports itself unhealthy while it lasts.
    pub fn log_outage(&self) -> Option<String> {
        self.log.as_ref().and_then(|l| l.outage())
    }

    /// Every quad the service shows, as sorted N-Quads lines: the store's
    /// (vocabulary, registry, ontologies) and every session's graph (tests
    /// and fuzzing compare these; not for big stores).
    pub fn dump_rdf(&self) -> Result<Vec<String>, HubError> {
        let mut quads = self.storage.dump()?;
        self.restore_all();
        let slots: Vec<Arc<SessionSlot>> =
            self.registry.read().expect("registry lock").sessions.values().cloned().collect();
        for slot in slots {
            if !slot.lock().deleted {
                quads.extend(self.session_graph(&slot).dump());
            }
        }
        quads.sort();
        Ok(quads)
    }

    /// A session's RDF graph as of its last step: the one a query or an
    /// export made since, or made now (with the session locked, so it is
    /// one state of the session, with every step acknowledged before).
    pub(crate) fn session_graph(&self, slot: &SessionSlot) -> Arc<SessionGraph> {
        let mut s = slot.lock();
        if let Some(g) = &s.graph {
            return g.clone();
        }
        let g = Arc::new(SessionGraph::new(&s.meta, &s.state, &s.ontology.ontology));
        s.graph = Some(g.clone());
        g
    }

    /// Install the hub's change observer, replacing any before (one per
    /// hub: the serving face fans the changes out to its watchers).
    pub fn observe_changes(&self, observer: ChangeObserver) {
        *self.observer.write().unwrap_or_else(|p| p.into_inner()) = Some(observer);
    }

    pub(crate) fn observer(&self) -> Option<ChangeObserver> {
        self.observer.read().unwrap_or_else(|p| p.into_inner()).clone()
    }

    pub(crate) fn changed(&self, key: &str) {
        if let Some(observe) = self.observer() {
            observe(key);
        }
    }

    /// How many sessions were deleted since the hub opened: a process that
    /// wants freed memory back from its allocator watches this.
    pub fn deletions(&self) -> u64 {
        self.deletions.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// Sessions that could not be restored at start-up, as (key, reason):
    /// those found so far, while the restorer replays in the background
    /// (see [`Hub::restore_all`]).
    pub fn quarantined(&self) -> Vec<(String, String)> {
        let reg = self.registry.read().expect("registry lock");
        reg.quarantined.iter().map(|(k, v)| (k.clone(), v.clone())).collect()
    }

    pub(crate) fn read_session(&self, id: &str) -> Result<Session, HubError> {
        let stored = self.storage.stored_session(id)?;
        let ontology = self.ontology_version(&stored.ontology_name, stored.ontology_version)?;
        let (meta, state) = stored.decode(&ontology.ontology)?;
        meta.params.validate().map_err(|e| invalid("params", format!("stored engine parameters are invalid: {e}")))?;
        Ok(Session::new(meta, ontology, state))
    }

    /// The storage (for the query layer and tests): ontologies and the
    /// vocabulary; session graphs are made on demand, not stored.
    pub fn storage(&self) -> &Storage {
        &self.storage
    }
}

pub(crate) fn lang_opt(lang: &str) -> Option<&str> {
    if lang.is_empty() { None } else { Some(lang) }
}

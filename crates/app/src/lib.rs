//! The application core behind the service: ontologies and sessions in
//! memory, made durable through [`semmap_store`]. Blocking and synchronous;
//! the gRPC layer calls it from blocking threads. It knows no protobuf.
//!
//! Durability: a hub opened with a step log ([`Hub::open_with_log`], what
//! `semmap serve` does) answers a step once its record is durable in the
//! log; the sessions' RDF graphs in the store are a projection, written in
//! batches by a background applier ([`projection`]), and reads that go to
//! the store (queries, RDF exports) first wait until the projection has
//! every step acknowledged before they began. At start the sessions come
//! from the log (snapshot + replay), and graphs that are behind are written
//! again. A hub without a log ([`Hub::open`]: tests, fuzzing, in-memory
//! stores) restores from the graphs and keeps nothing across a crash.
//!
//! Concurrency: the registry is behind one `RwLock` held only to look things
//! up or insert them; each session has its own `Mutex`, held for the whole
//! step (engine + append), so steps on one session are serialised and
//! different sessions run in parallel.

#![warn(missing_docs)]

mod config;
mod error;
mod log;
mod maps;
mod ontologies;
mod projection;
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

use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Arc, Mutex, RwLock};
use std::time::SystemTime;

use semmap_core::mapping::{MapState, StateSnapshot};
pub use semmap_journal::{Durability, Journal, JournalError, Recovered, StepLog};
use semmap_store::rdf::SessionMeta;
use semmap_store::{Storage, StorageError};

use projection::{Applier, Lagging, Pending, Projection};

struct Session {
    meta: SessionMeta,
    ontology: Arc<LoadedOntology>,
    state: MapState,
    deleted: bool,
    /// What the projection has not written yet.
    pending: Pending,
    /// The LSN of the session's last record in the step log.
    lsn: u64,
    /// Records in the step log since its last snapshot.
    tail: u64,
}

impl Session {
    fn new(meta: SessionMeta, ontology: Arc<LoadedOntology>, state: MapState) -> Session {
        Session { meta, ontology, state, deleted: false, pending: Pending::default(), lsn: 0, tail: 0 }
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
    /// Where steps are made durable; `None`: nowhere (in-memory hubs).
    log: Option<Arc<dyn StepLog>>,
    registry: RwLock<Registry>,
    config: HubConfig,
    /// Serialises ontology loads (each name's versions are numbered in
    /// order) without holding the registry while a large ontology is stored.
    loading: Mutex<()>,
    projection: Arc<Projection>,
    applier: Mutex<Option<std::thread::JoinHandle<()>>>,
    reclaim: Arc<Reclaim>,
    reclaimer: Mutex<Option<std::thread::JoinHandle<()>>>,
}

/// Deletes since the last compaction, for the reclaimer thread.
#[derive(Default)]
struct Reclaim {
    /// (deletes not yet compacted, stop)
    state: Mutex<(u64, bool)>,
    wake: std::sync::Condvar,
}

impl Reclaim {
    fn deleted(&self) {
        lock(&self.state).0 += 1;
        self.wake.notify_one();
    }

    fn stop(&self) {
        lock(&self.state).1 = true;
        self.wake.notify_one();
    }

    /// The reclaimer: after deletes (and 2 s without another, so a burst is
    /// one compaction), compact the store and the log.
    fn run(&self, storage: Storage, log: Option<Arc<dyn StepLog>>) {
        loop {
            let mut s = lock(&self.state);
            while s.0 == 0 && !s.1 {
                s = self.wake.wait(s).unwrap_or_else(|e| e.into_inner());
            }
            if s.1 {
                return;
            }
            loop {
                let before = s.0;
                s = self.wake.wait_timeout(s, std::time::Duration::from_secs(2)).unwrap_or_else(|e| e.into_inner()).0;
                if s.1 {
                    return;
                }
                if s.0 == before {
                    break;
                }
            }
            let deletes = std::mem::take(&mut s.0);
            drop(s);
            let started = std::time::Instant::now();
            let stored = storage.compact();
            let logged = log.as_ref().map_or(Ok(()), |l| l.reclaim());
            match (stored, logged) {
                (Ok(()), Ok(())) => tracing::info!(
                    deletes,
                    ms = started.elapsed().as_millis() as u64,
                    "compacted the store and the step log after deletes"
                ),
                (s, l) => tracing::warn!(store = ?s.err(), log = ?l.err(), "compacting after deletes failed"),
            }
        }
    }
}

impl Drop for Hub {
    /// The applier writes what is queued and stops.
    fn drop(&mut self) {
        self.projection.stop();
        self.reclaim.stop();
        if let Some(t) = lock(&self.applier).take() {
            let _ = t.join();
        }
        if let Some(t) = lock(&self.reclaimer).take() {
            let _ = t.join();
        }
    }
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
    /// Open a hub over a storage without a step log, restoring every
    /// ontology and session from the store's graphs. Steps are acknowledged
    /// before they are stored (tests, fuzzing, in-memory stores; see
    /// [`Hub::open_with_log`] for durability).
    pub fn open(storage: Storage, config: HubConfig) -> Result<Hub, HubError> {
        Self::open_with_log(storage, None, config)
    }

    /// Open a hub over a storage and a step log: ontologies from the store,
    /// sessions from the log (snapshot + replay), graphs that are behind the
    /// log written again in the background. A store whose sessions are not
    /// in the log yet (made before the step log) has them written into it
    /// first.
    pub fn open_with_log(storage: Storage, log: Option<Arc<dyn StepLog>>, config: HubConfig) -> Result<Hub, HubError> {
        let projection = Projection::new();
        let applier = Applier {
            projection: projection.clone(),
            storage: storage.clone(),
            log: log.clone(),
            snapshot_every: config.snapshot_every,
            interval: config.projection_interval,
        };
        let thread = std::thread::Builder::new()
            .name("semmap-projection".into())
            .spawn(move || applier.run())
            .map_err(|e| HubError::Internal(format!("starting the projection thread: {e}")))?;
        let reclaim = Arc::new(Reclaim::default());
        let reclaimer = {
            let (reclaim, storage, log) = (reclaim.clone(), storage.clone(), log.clone());
            std::thread::Builder::new()
                .name("semmap-reclaim".into())
                .spawn(move || reclaim.run(storage, log))
                .map_err(|e| HubError::Internal(format!("starting the reclaim thread: {e}")))?
        };
        let hub = Hub {
            reclaim,
            reclaimer: Mutex::new(Some(reclaimer)),
            storage,
            log,
            registry: RwLock::new(Registry::default()),
            config,
            loading: Mutex::new(()),
            projection,
            applier: Mutex::new(Some(thread)),
        };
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
        let started = std::time::Instant::now();
        let streams = log.recover()?;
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
                let s = lock(&slot);
                log.snapshot(&key, 0, &log::snapshot_bytes(&s.meta, &StateSnapshot::from(&s.state)))?;
            }
            log.snapshot(log::ADOPTED_STREAM, 0, b"every session is in this log")?;
            return Ok(());
        }
        let mut in_log = BTreeSet::new();
        for r in &streams {
            if r.stream == log::ADOPTED_STREAM {
                continue;
            }
            in_log.insert(r.stream.clone());
            let restored = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| log::restore(self, r)));
            let session = match restored {
                Ok(Ok(session)) => session,
                Ok(Err(why)) => {
                    self.quarantine_at_start(r.stream.clone(), why);
                    continue;
                }
                Err(payload) => {
                    self.quarantine_at_start(
                        r.stream.clone(),
                        format!("restoring it panicked: {}", panic_text(payload.as_ref())),
                    );
                    continue;
                }
            };
            // The graph is a projection: if it is behind the log (a crash
            // before a batch was written), it is written again.
            let behind = self.storage.stored_steps(&r.stream)? != Some(session.state.steps);
            let new = slot(session);
            if behind {
                lock(&new).pending.whole = true;
                self.projection.enqueue(&r.stream, &new);
            }
            self.registry.write().expect("registry lock").sessions.insert(r.stream.clone(), new);
        }
        let records: usize = streams.iter().map(|r| r.tail.len()).sum();
        tracing::info!(
            streams = streams.len(),
            records,
            read_ms = read.as_millis() as u64,
            restored_ms = started.elapsed().as_millis() as u64,
            "sessions restored from the step log (snapshot + replay)"
        );
        // A graph without a stream is a session whose delete was
        // interrupted after the log dropped it.
        for id in self.storage.session_ids()? {
            if !in_log.contains(&id) {
                tracing::warn!(session = %id, "removing the graph of a deleted session");
                self.storage.delete_session(&id)?;
            }
        }
        Ok(())
    }

    /// Wait until the store has every step acknowledged before this call
    /// (at most [`HubConfig::projection_wait`]): what a read of the store
    /// does first, so that a caller reads its own writes.
    pub fn settle(&self) -> Result<(), HubError> {
        self.projection.wait(self.config.projection_wait).map_err(lagging)
    }

    /// Wait, before a step, while the projection is more than
    /// [`HubConfig::max_unprojected_steps`] behind (at most
    /// [`HubConfig::projection_wait`], then UNAVAILABLE).
    pub(crate) fn admit_step(&self) -> Result<(), HubError> {
        self.projection.admit(self.config.max_unprojected_steps, self.config.projection_wait).map_err(lagging)
    }

    /// The first failure of a write path (the store, the step log or the
    /// projection), if any: from then on steps are refused until a restart,
    /// and the service reports itself unhealthy.
    pub fn write_fault(&self) -> Option<String> {
        self.storage
            .write_fault()
            .or_else(|| self.log.as_ref().and_then(|l| l.fault()))
            .or_else(|| self.projection.fault())
    }

    /// The largest time a step waited from its acknowledgement until its
    /// graph was written, since the last call, and the batches written so
    /// far (for benches and logs).
    pub fn projection_lag(&self) -> (std::time::Duration, u64) {
        self.projection.take_lag()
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
        Ok(Session::new(meta, ontology, state))
    }

    /// The storage (for the query layer and tests). Its session graphs
    /// are a projection: [`Hub::settle`] first to read the latest steps.
    pub fn storage(&self) -> &Storage {
        &self.storage
    }
}

fn lagging(lag: Lagging) -> HubError {
    match lag {
        Lagging::Failed(why) => HubError::Unavailable(format!(
            "storage failure: the maps' RDF projection cannot be written ({why}); steps are kept in the step \
             log and the projection catches up after a restart"
        )),
        Lagging::Timeout { behind, waited } => HubError::Unavailable(format!(
            "the maps' RDF projection is {behind} steps behind after waiting {} ms (projection_wait); retry",
            waited.as_millis()
        )),
    }
}

pub(crate) fn lang_opt(lang: &str) -> Option<&str> {
    if lang.is_empty() { None } else { Some(lang) }
}

pub(crate) fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

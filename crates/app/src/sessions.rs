//! Sessions: create, describe, list, delete, and the localization step
//! with its commit.

use std::sync::Arc;

use semmap_core::geo::GeoOrigin;
use semmap_core::mapping::{
    EngineParams, MapState, ObservedLabel, Odometry, RebindError, StateSnapshot, StepChanges, StepError, StepInput,
    StepOutcome, StepRecord, rebind_classes, undo_step,
};
use semmap_core::semantics::ClassId;
use semmap_store::rdf::{self, SessionMeta};

use crate::{
    Caller, Hub, HubError, LoadedOntology, MAX_LABELS_PER_STEP, Session, SessionSlot, check_label, invalid, lock, log,
    now_rfc3339, panic_text, public_id, shown, slot, tenant_of,
};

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

impl SessionSummary {
    /// The summary of a session with this metadata and state.
    pub(crate) fn of(meta: &SessionMeta, state: &MapState) -> SessionSummary {
        SessionSummary { meta: meta.clone(), steps: state.steps, places: state.map.len() }
    }

    /// The IRI of the named graph the session's map is stored (and
    /// queried) in.
    pub fn graph_iri(&self) -> String {
        rdf::session_iri(&self.meta.id).as_str().to_string()
    }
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
    /// Where the step is in the step log, for a query to wait for (see
    /// [`crate::CommitToken`]); `None` for a hub without a log.
    pub commit: Option<crate::CommitToken>,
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
    /// Where the map frame lies on the Earth; `None`: not georeferenced.
    pub origin: Option<GeoOrigin>,
}

impl<'a> SessionSpec<'a> {
    /// A session on `ontology` with every other setting at its default: the
    /// default engine, a generated id, English, not georeferenced.
    pub fn on(ontology: &'a str) -> SessionSpec<'a> {
        SessionSpec { ontology, params: EngineParams::default(), id: "", language: "", origin: None }
    }
}

/// Bring a stale session (see [`crate::SessionSlot::stale`]) up to the log
/// in place: the records after its last one, replayed onto a copy of its
/// state, then taken. Whether it is now current. Not if it was never
/// replayed, was deleted, or the log has no longer the record it ended at
/// (a snapshot made elsewhere covers it, or the session was deleted and
/// made again), cannot be read now, or a record does not replay: then it
/// is read again whole, snapshot and tail. A session another localizer
/// stepped, or whose append went unanswered across a leader's election,
/// so costs one read from the stream's leader (the record it ended at,
/// the subject's last, and the records since), where reading it whole
/// needs the snapshot store's leader too and decodes every place.
fn catch_up(log: &dyn semmap_journal::StepLog, key: &str, slot: &Arc<SessionSlot>) -> bool {
    use std::sync::atomic::Ordering;
    let unrestored = lock(&slot.unrestored);
    if unrestored.is_some() {
        return false;
    }
    let mut s = slot.lock();
    if s.deleted {
        return false;
    }
    // Another call caught it up while this one waited for the lock.
    if !slot.stale.load(Ordering::Acquire) {
        return true;
    }
    let tail = match log.tail(key, s.lsn) {
        Ok(tail) => tail,
        Err(e) => {
            tracing::debug!(session = %key, error = %e, "a stale session is read again whole");
            return false;
        }
    };
    if !tail.is_empty() {
        let mut state = s.state.clone();
        let (params, ontology) = (s.meta.params.clone(), s.ontology.clone());
        match log::replay(&params, &ontology, &mut state, &tail) {
            Ok(last) => {
                s.state = state;
                s.lsn = last.unwrap_or(s.lsn);
                s.tail += tail.len() as u64;
                s.graph = None;
            }
            Err(why) => {
                tracing::warn!(session = %key, %why, "a stale session's new records do not replay onto it; it is read again whole");
                return false;
            }
        }
    }
    slot.stale.store(false, Ordering::Release);
    true
}

impl Hub {
    /// One of the caller's sessions, by the id the caller knows; another
    /// tenant's session is NOT_FOUND, exactly as a missing one.
    pub(crate) fn session(&self, caller: &Caller, id: &str) -> Result<(String, Arc<SessionSlot>), HubError> {
        let key = caller.session_key(id)?;
        let reg = self.registry.read().expect("registry lock");
        if let Some(why) = reg.quarantined.get(&key) {
            return Err(crate::quarantined_error(id, why));
        }
        let found = reg.sessions.get(&key).cloned();
        drop(reg);
        let s = match found {
            Some(s) if !s.stale.load(std::sync::atomic::Ordering::Acquire) => s,
            found => self
                .read_shared(&key, found)?
                .ok_or_else(|| HubError::NotFound { kind: "session", name: id.to_string() })?,
        };
        self.ready(&key, &s)?;
        Ok((key, s))
    }

    /// With a shared step log, a session this process does not have, or
    /// has stale (see [`crate::SessionSlot::stale`]), is read from the log:
    /// another process may have made or stepped it. `None`: it is not
    /// there (or the log is not shared). The new slot replaces the stale
    /// one and is replayed by [`Hub::ready`].
    pub(crate) fn read_shared(
        &self,
        key: &str,
        stale: Option<Arc<SessionSlot>>,
    ) -> Result<Option<Arc<SessionSlot>>, HubError> {
        let Some(log) = self.log.as_ref().filter(|l| l.shared()) else {
            return Ok(stale);
        };
        if let Some(slot) = &stale
            && catch_up(log.as_ref(), key, slot)
        {
            return Ok(stale);
        }
        // The placeholder is made before the registry is locked for
        // writing: making it reads the registry (the ontology version).
        let placeholder = match log.head(key)? {
            None => None,
            Some(r) => Some(self.placeholder(r, stale.as_ref().map(|s| s.instance)).map_err(|why| {
                HubError::Internal(format!("session {:?} in the step log: {why}", crate::public_id(key)))
            })?),
        };
        let mut reg = self.registry.write().expect("registry lock");
        // Another call may have read it meanwhile.
        if let Some(current) = reg.sessions.get(key)
            && !current.stale.load(std::sync::atomic::Ordering::Acquire)
            && stale.as_ref().is_none_or(|s| !Arc::ptr_eq(s, current))
        {
            return Ok(Some(current.clone()));
        }
        let Some(new) = placeholder else {
            // Deleted by another process.
            if let Some(s) = &stale
                && reg.sessions.get(key).is_some_and(|x| Arc::ptr_eq(x, s))
            {
                reg.sessions.remove(key);
            }
            return Ok(None);
        };
        reg.sessions.insert(key.to_string(), new.clone());
        Ok(Some(new))
    }

    /// [`Hub::session`], or `None` if the session is not yet replayed since
    /// start-up (replaying it is waiting: the caller decides where).
    fn session_if_ready(&self, caller: &Caller, id: &str) -> Result<Option<(String, Arc<SessionSlot>)>, HubError> {
        let key = caller.session_key(id)?;
        let slot = {
            let reg = self.registry.read().expect("registry lock");
            if let Some(why) = reg.quarantined.get(&key) {
                return Err(crate::quarantined_error(id, why));
            }
            match reg.sessions.get(&key) {
                Some(s) if !s.stale.load(std::sync::atomic::Ordering::Acquire) => s.clone(),
                // To be read from a shared log: the waiting way.
                _ if self.log.as_ref().is_some_and(|l| l.shared()) => return Ok(None),
                Some(s) => s.clone(),
                None => return Err(HubError::NotFound { kind: "session", name: id.to_string() }),
            }
        };
        let ready = slot.unrestored.try_lock().is_ok_and(|u| u.is_none());
        Ok(ready.then_some((key, slot)))
    }

    pub(crate) fn new_session_meta(
        &self,
        caller: &Caller,
        spec: SessionSpec<'_>,
    ) -> Result<(SessionMeta, Arc<LoadedOntology>), HubError> {
        let SessionSpec { ontology, params, id, language, origin } = spec;
        let o = self.ontology(ontology).map_err(|e| match e {
            HubError::NotFound { .. } => HubError::NotFound { kind: "ontology", name: ontology.to_string() },
            other => other,
        })?;
        params.validate().map_err(|e| invalid("params", e.to_string()))?;
        if let Some(o) = &origin {
            o.validate().map_err(|e| invalid("origin", e.to_string()))?;
        }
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
            origin,
        };
        Ok((meta, o))
    }

    pub(crate) fn insert_session(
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
        // holds; the registry is released before the session is made
        // durable, so only callers of this very id wait.
        let key = meta.id.clone();
        let summary = SessionSummary::of(&meta, &state);
        let new = slot(Session::new(meta, ontology, state));
        let mut guard = new.lock();
        reg.sessions.insert(key.clone(), new.clone());
        drop(reg);
        if let Some(log) = &self.log {
            // On a shared log another process may have made the session, or
            // be making it at this moment: the log's create settles which
            // of them has the id, atomically.
            let bytes = log::snapshot_bytes(&guard.meta, &StateSnapshot::from(&guard.state));
            let refused = match log.create(&key, &bytes) {
                Ok(true) => None,
                Ok(false) => Some(HubError::AlreadyExists { kind: "session", name: public_id(&key).to_string() }),
                Err(e) => Some(e.into()),
            };
            if let Some(e) = refused {
                guard.deleted = true;
                drop(guard);
                let mut reg = self.registry.write().expect("registry lock");
                if reg.sessions.get(&key).is_some_and(|s| Arc::ptr_eq(s, &new)) {
                    reg.sessions.remove(&key);
                }
                return Err(e);
            }
        }
        drop(guard);
        Ok(summary)
    }

    /// Create a session on the latest version of an ontology.
    pub fn create_session(&self, caller: &Caller, spec: SessionSpec<'_>) -> Result<SessionSummary, HubError> {
        self.writable()?;
        let (meta, o) = self.new_session_meta(caller, spec)?;
        self.insert_session(meta, o, MapState::new())
    }

    /// Describe a session.
    pub fn get_session(&self, caller: &Caller, id: &str) -> Result<SessionSummary, HubError> {
        let (_, s) = self.session(caller, id)?;
        let s = s.lock();
        Ok(SessionSummary::of(&s.meta, &s.state))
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
        let mut items: Vec<SessionSummary> = Vec::with_capacity(page.len().min(page_size));
        for (key, slot) in page.iter().take(page_size) {
            // A session that turns out quarantined is left out of the page.
            if self.ready(key, slot).is_ok() {
                let s = slot.lock();
                items.push(SessionSummary::of(&s.meta, &s.state));
            }
        }
        let next = if more { items.last().map(|s| public_id(&s.meta.id).to_string()) } else { None };
        Ok((items, next))
    }

    /// Move a session to another, newer version of its ontology (`version`;
    /// 0 for the latest): every class observed at its places is re-bound
    /// by IRI (any IRI of its equivalence group) to the new version's
    /// class, the map, belief and step count unchanged. Refused with
    /// FAILED_PRECONDITION, naming them, if a class observed is not in the
    /// new version, and for an older version; the same version changes
    /// nothing. Durable as a snapshot of the session's stream on the new
    /// version: replay after a restart starts from it. Not in cluster mode:
    /// other localizers would go on stepping on the old version's classes.
    /// Returns the session and the version it was on.
    pub fn migrate_session(&self, caller: &Caller, id: &str, version: u32) -> Result<(SessionSummary, u32), HubError> {
        self.writable()?;
        if self.log.as_ref().is_some_and(|l| l.shared()) {
            return Err(HubError::FailedPrecondition(
                "MigrateSession is not available in cluster mode (a shared step log): other localizers would go on \
                 stepping the session on its old ontology version"
                    .into(),
            ));
        }
        let (key, slot) = self.session(caller, id)?;
        let mut s = slot.lock();
        if s.deleted {
            return Err(HubError::NotFound { kind: "session", name: id.to_string() });
        }
        let name = s.meta.ontology_name.clone();
        let target = self.ontology_version(&name, version)?;
        let (from, to) = (s.meta.ontology_version, target.record.version);
        if to == from {
            return Ok((SessionSummary::of(&s.meta, &s.state), from));
        }
        if to < from {
            return Err(HubError::FailedPrecondition(format!(
                "ontology_version: {to} is older than session {:?}'s version {from} of {name:?}; a session moves \
                 only to a newer version",
                public_id(id)
            )));
        }
        let (old, new) = (&s.ontology.ontology, &target.ontology);
        let rename = |c: ClassId| old.classes()[c.index()].iris.iter().find_map(|iri| new.class_of_iri(iri));
        let state = match rebind_classes(&s.state, rename) {
            Ok(state) => state,
            Err(RebindError::Missing(classes)) => {
                const SHOWN: usize = 20;
                let iris: Vec<&str> = classes.iter().take(SHOWN).map(|c| old.class_iri(*c)).collect();
                let more = classes.len().saturating_sub(SHOWN);
                return Err(HubError::FailedPrecondition(format!(
                    "session {:?} cannot move to {name:?} version {to}: {} class(es) it observed are not in it: {}{}",
                    public_id(id),
                    classes.len(),
                    iris.join(", "),
                    if more > 0 { format!(" and {more} more") } else { String::new() }
                )));
            }
            Err(RebindError::Snapshot(e)) => return Err(HubError::Internal(format!("re-binding session {id:?}: {e}"))),
        };
        let meta = SessionMeta { ontology_version: to, ontology_hash: target.record.hash.clone(), ..s.meta.clone() };
        if let Some(log) = &self.log {
            // Covers every record so far: they name the old version's
            // classes, and are never replayed again.
            log.snapshot(&key, s.lsn, &log::snapshot_bytes(&meta, &StateSnapshot::from(&state)))?;
            s.tail = 0;
        }
        s.meta = meta;
        s.ontology = target;
        s.state = state;
        s.graph = None;
        let summary = SessionSummary::of(&s.meta, &s.state);
        drop(s);
        self.changed(&key);
        Ok((summary, from))
    }

    /// Delete a session and its map (a quarantined one too).
    pub fn delete_session(&self, caller: &Caller, id: &str) -> Result<(), HubError> {
        self.writable()?;
        let key = caller.session_key(id)?;
        // Not yet replayed since start-up: replayed now, so that one that
        // cannot be is deleted as a quarantined one.
        let waiting = self.registry.read().expect("registry lock").sessions.get(&key).cloned();
        if let Some(slot) = waiting {
            let _ = self.ready(&key, &slot);
        }
        if self.registry.read().expect("registry lock").quarantined.contains_key(&key) {
            if let Some(log) = &self.log {
                log.drop_stream(&key)?;
            }
            self.storage.delete_session(&key)?;
            self.registry.write().expect("registry lock").quarantined.remove(&key);
            return Ok(());
        }
        let (key, s_slot) = self.session(caller, id)?;
        let mut s = s_slot.lock();
        if s.deleted {
            return Err(HubError::NotFound { kind: "session", name: id.to_string() });
        }
        // The log is the truth: once the stream is dropped the session is
        // gone, also after a crash.
        if let Some(log) = &self.log {
            log.drop_stream(&key)?;
        }
        s.deleted = true;
        s.graph = None;
        self.deletions.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        // Never wait for the registry while holding a session (the lock
        // order is registry, then session). Only this slot is removed: a
        // session re-created under the same id since is another slot.
        drop(s);
        let mut reg = self.registry.write().expect("registry lock");
        if reg.sessions.get(&key).is_some_and(|x| Arc::ptr_eq(x, &s_slot)) {
            reg.sessions.remove(&key);
        }
        drop(reg);
        self.changed(&key);
        Ok(())
    }

    /// One localization step, durable in the step log (if the hub has one)
    /// before it returns.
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
        // A step fenced on a shared log (another localizer stepped the
        // session first) changed nothing and left the session stale: taken
        // again on the session read again, it follows that step, as in a
        // serial run. Bounded: each retry needs another writer to win.
        let mut attempts = 0;
        loop {
            let (tx, rx) = std::sync::mpsc::channel();
            let done: StepDone = Box::new(move |r| {
                let _ = tx.send(r);
            });
            let step = Step { caller, id, expected_instance, odometry: odometry.clone(), labels };
            if let Err(done) = self.step_then(step, true, done) {
                done(Err(HubError::Internal("a step that may wait was refused for waiting".into())));
            }
            let result =
                rx.recv().unwrap_or_else(|_| Err(HubError::Internal("the step log dropped a step unanswered".into())));
            attempts += 1;
            match result {
                Err(HubError::Journal(semmap_journal::JournalError::Fenced { .. }))
                    if attempts < MAX_FENCED_RETRIES => {}
                other => return other,
            }
        }
    }

    /// A step that never waits for the step log on this thread: `done` is
    /// called with its result once it is durable (on the log's thread) or
    /// refused. If the step would have to wait here first — its session is
    /// not yet replayed since start-up, or another step of it is waiting
    /// for the log — nothing is done and `done` is handed back, for the
    /// caller to take the waiting way ([`Hub::localize_instance`] on a
    /// thread that may block). What this thread does is the step's own
    /// work: validation, the engine, one record queued.
    pub fn try_localize_then(&self, step: Step<'_>, done: StepDone) -> Result<(), StepDone> {
        self.step_then(step, false, done)
    }

    fn step_then(&self, step: Step<'_>, may_wait: bool, done: StepDone) -> Result<(), StepDone> {
        match self.begin_step(&step, may_wait) {
            Err(e) => done(Err(e)),
            Ok(Begun::Busy) => return Err(done),
            Ok(Begun::Done { key, report }) => {
                self.changed(&key);
                done(Ok(report))
            }
            Ok(Begun::Logging { key, record, finish }) => {
                let log = self.log.as_ref().expect("logging without a log");
                let observer = self.observer();
                let changed = key.clone();
                log.append_then(
                    &key,
                    record,
                    Box::new(move |r| {
                        let result = finish.finish(r);
                        // Watchers are told once the step is taken (durable and
                        // visible), before the caller hears of it.
                        if let (Ok(_), Some(observe)) = (&result, observer) {
                            observe(&changed);
                        }
                        done(result)
                    }),
                );
            }
        }
        Ok(())
    }

    fn begin_step(&self, step: &Step<'_>, may_wait: bool) -> Result<Begun, HubError> {
        let Step { caller, id, expected_instance, odometry, labels } = step;
        self.writable()?;
        if labels.len() > MAX_LABELS_PER_STEP {
            return Err(invalid("labels", format!("has {} labels; at most {MAX_LABELS_PER_STEP}", labels.len())));
        }
        let (key, slot) = if may_wait {
            self.session(caller, id)?
        } else {
            match self.session_if_ready(caller, id)? {
                Some(found) => found,
                None => return Ok(Begun::Busy),
            }
        };
        if expected_instance.is_some_and(|i| i != slot.instance) {
            return Err(HubError::NotFound {
                kind: "session",
                name: format!("{id} (deleted since this stream's first step; the new one needs a new stream)"),
            });
        }
        let mut s = if may_wait {
            slot.lock()
        } else {
            match slot.try_lock_idle() {
                Some(s) => s,
                None => return Ok(Begun::Busy),
            }
        };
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
        let input = StepInput { odometry: odometry.clone(), labels: observed };
        let session = &mut *s;
        // The engine checks everything before it changes the state, so it
        // should never panic; if it does anyway (a bug), the state may be
        // half-changed: it is put back as stored, and the call fails.
        let stepped = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.step_locked(id, session, &input)));
        let taken = match stepped {
            Ok(result) => result?,
            Err(payload) => {
                // Memory cannot be trusted: the session is quarantined until
                // a restart restores it from the step log as acknowledged.
                let why = panic_text(payload.as_ref());
                tracing::error!(session = %key, panic = %why, "a step panicked; the session is quarantined");
                session.deleted = true;
                drop(s);
                let mut reg = self.registry.write().expect("registry lock");
                if reg.sessions.get(&key).is_some_and(|x| Arc::ptr_eq(x, &slot)) {
                    reg.sessions.remove(&key);
                }
                reg.quarantined.insert(
                    key.clone(),
                    format!("a step panicked ({why}); a restart restores it from the step log as acknowledged"),
                );
                return Err(HubError::Internal(format!("the step failed ({why}); the session is quarantined")));
            }
        };
        let report = StepReport {
            outcome: taken.outcome.clone(),
            step: taken.steps,
            ontology: session.ontology.clone(),
            language: lang,
            instance: slot.instance,
            commit: None,
        };
        session.graph = None;
        let Some(record) = taken.record else {
            // No log: the step is taken as it is.
            if let Some(t) = taken.trial {
                session.state = t;
            }
            return Ok(Begun::Done { key, report });
        };
        // Until the log has it (or refuses it), nobody sees the session.
        session.stepping = true;
        drop(s);
        let finish = Box::new(Finish {
            key: key.clone(),
            slot,
            outcome: taken.outcome,
            changes: Some(taken.changes),
            trial: taken.trial,
            report: Some(report),
            snapshot_every: self.config.snapshot_every,
            snapshots: self.snapshots.clone(),
        });
        Ok(Begun::Logging { key, record, finish })
    }

    /// The step on the locked session: the engine on the state (or, at the
    /// place limit, on a copy), and the record for the log. On any error
    /// the state is as before the step.
    fn step_locked(&self, id: &str, session: &mut Session, input: &StepInput) -> Result<Taken, HubError> {
        if let Some(fault) = self.write_fault() {
            return Err(HubError::Unavailable(format!(
                "storage failure: {fault}; steps are refused until the server is restarted"
            )));
        }
        // At the place limit, step a copy: if the step would add a place it
        // is refused and nothing changes.
        let places_before = session.state.map.len();
        let at_limit = places_before >= self.config.max_places_per_session;
        let mut trial = at_limit.then(|| session.state.clone());
        let target = trial.as_mut().unwrap_or(&mut session.state);
        let (outcome, changes) = semmap_core::mapping::localize_recorded(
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
        let steps = target.steps;
        let record =
            self.log.as_ref().map(|_| log::step_bytes(&StepRecord::new(target.steps, input.clone(), &outcome)));
        Ok(Taken { outcome, changes, trial, steps, record })
    }
}

/// How many times [`Hub::localize`] takes a step that a shared log fenced
/// before it answers ABORTED.
pub const MAX_FENCED_RETRIES: u32 = 4;

/// A step's request, as [`Hub::try_localize_then`] takes it.
pub struct Step<'a> {
    /// Who asks.
    pub caller: &'a Caller,
    /// The session's id.
    pub id: &'a str,
    /// The session instance a Walk stream is on (see
    /// [`Hub::localize_instance`]).
    pub expected_instance: Option<u64>,
    /// The motion since the last step.
    pub odometry: Odometry,
    /// What was seen.
    pub labels: &'a [String],
}

/// Told, once, how a step ended.
pub type StepDone = Box<dyn FnOnce(Result<StepReport, HubError>) + Send>;

/// What the engine did, before the log has it.
struct Taken {
    outcome: StepOutcome,
    changes: StepChanges,
    /// At the place limit: the stepped copy, which becomes the state once
    /// the log has the step.
    trial: Option<MapState>,
    steps: u64,
    /// The step log's record; `None` without a log.
    record: Option<Vec<u8>>,
}

enum Begun {
    /// The step would have to wait for its session first.
    Busy,
    /// Taken (a hub without a log).
    Done { key: String, report: StepReport },
    /// Waiting for the log to make `record` durable; then `finish`.
    Logging { key: String, record: Vec<u8>, finish: Box<Finish> },
}

/// A step waiting for the log, and what to do when it has answered. Its
/// session is `stepping` until then: nobody else sees or steps it.
struct Finish {
    key: String,
    slot: Arc<SessionSlot>,
    outcome: StepOutcome,
    changes: Option<StepChanges>,
    trial: Option<MapState>,
    report: Option<StepReport>,
    snapshot_every: u64,
    snapshots: Arc<crate::SnapshotQueue>,
}

impl Finish {
    /// Take the step if the log made it durable, undo it if not; either way
    /// the session is released. Runs on the log's thread: quick, and any
    /// snapshot the step makes due is left to the snapshotter.
    fn finish(mut self: Box<Self>, logged: Result<u64, semmap_journal::JournalError>) -> Result<StepReport, HubError> {
        self.settle(logged)
    }

    fn settle(&mut self, logged: Result<u64, semmap_journal::JournalError>) -> Result<StepReport, HubError> {
        let Some(mut report) = self.report.take() else {
            return Err(HubError::Internal("a step settled twice".into()));
        };
        let result = {
            let mut s = lock(&self.slot.cell);
            let result = match logged {
                Ok(lsn) => {
                    s.lsn = lsn;
                    s.tail += 1;
                    report.commit = Some(crate::CommitToken { id: crate::public_id(&self.key).to_string(), lsn });
                    if let Some(t) = self.trial.take() {
                        s.state = t;
                    }
                    if s.tail >= self.snapshot_every.max(s.state.map.len() as u64) {
                        self.snapshots.push(self.key.clone(), &self.slot);
                    }
                    Ok(report)
                }
                Err(e) => {
                    // Another writer stepped the session on a shared log, or
                    // the append's outcome is unknown: memory may be behind
                    // the log, so the next call reads the session again.
                    if matches!(
                        e,
                        semmap_journal::JournalError::Fenced { .. } | semmap_journal::JournalError::Unavailable(_)
                    ) {
                        self.slot.stale.store(true, std::sync::atomic::Ordering::Release);
                    }
                    // Not durable, so not taken: the state goes back (a
                    // trial copy is simply dropped).
                    if self.trial.is_none()
                        && let Some(changes) = self.changes.take()
                    {
                        undo_step(&mut s.state, &self.outcome, changes);
                    }
                    Err(e.into())
                }
            };
            s.stepping = false;
            result
        };
        self.slot.idle.notify_all();
        result
    }
}

impl Drop for Finish {
    /// A log that drops a step without answering it (it should not) must
    /// not leave the session hidden for ever: the step is undone.
    fn drop(&mut self) {
        if self.report.is_some() {
            let _ = self.settle(Err(semmap_journal::JournalError::Poisoned(
                "the step log dropped the step without answering".into(),
            )));
        }
    }
}

/// Snapshot a session's stream once its tail has
/// [`crate::HubConfig::snapshot_every`] records or as many as the session
/// has places, whichever is more: so a restart replays a bounded tail, and
/// a snapshot (≈ 170 B per place) costs at most about one record's worth
/// per step. A failed snapshot loses nothing (the records stay); the log
/// refuses later writes itself if it is broken. The snapshotter thread
/// calls it, with the session locked.
pub(crate) fn snapshot_if_due(log: &dyn semmap_journal::StepLog, every: u64, key: &str, session: &mut Session) {
    if session.deleted || session.tail < every.max(session.state.map.len() as u64) {
        return;
    }
    let bytes = log::snapshot_bytes(&session.meta, &StateSnapshot::from(&session.state));
    match log.snapshot(key, session.lsn, &bytes) {
        Ok(()) => session.tail = 0,
        Err(e) => tracing::error!(session = %key, error = %e, "snapshotting a session's step log failed"),
    }
}

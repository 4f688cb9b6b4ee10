//! Reading across processes on a shared step log: commit tokens (a query
//! that sees a step another process answered) and the projector (a hub
//! that follows the log and holds every session of it, for reads only).
//!
//! A step's commit token names its session and the LSN of its record. A
//! query that carries it sees the session at that record or later: the
//! session here is caught up from the log (its records after the last one
//! held, checked as any replay) until it has it, within the query's time.
//! On a log only this process writes, every acknowledged step is already
//! in memory, so a token is either met at once or not of this server.

use std::collections::BTreeMap;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Weak};
use std::time::{Duration, Instant};

use crate::{Caller, Hub, HubError, invalid, public_id, shown};

/// Where a step is in the step log: its session (the id its caller knows)
/// and its record's LSN, as a Localize answer gives it and a query may
/// wait for. Written `<session id>@<lsn>`; clients treat it as opaque.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CommitToken {
    /// The session's id, as its caller knows it.
    pub id: String,
    /// The LSN of the step's record.
    pub lsn: u64,
}

impl std::fmt::Display for CommitToken {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}@{}", self.id, self.lsn)
    }
}

impl CommitToken {
    /// A token as a client sent it, in `field` (named in the error).
    pub fn parse(field: &str, text: &str) -> Result<CommitToken, HubError> {
        let bad = || {
            invalid(
                field,
                format!(
                    "{} is not a commit token: use one a Localize answer gave (commit_token, <session id>@<lsn>)",
                    shown(text)
                ),
            )
        };
        let (id, lsn) = text.rsplit_once('@').ok_or_else(bad)?;
        let lsn: u64 = lsn.parse().map_err(|_| bad())?;
        crate::validate_name(field, id).map_err(|_| bad())?;
        if lsn == 0 {
            return Err(bad());
        }
        Ok(CommitToken { id: id.to_string(), lsn })
    }
}

/// The most commit tokens one query may carry.
pub const MAX_COMMIT_TOKENS: usize = 256;

/// How often a query waiting for a commit token looks at the log again.
const WAIT_POLL: Duration = Duration::from_millis(20);

impl Hub {
    /// Refuse a write on a projector.
    pub(crate) fn writable(&self) -> Result<(), HubError> {
        if self.config.projector {
            return Err(HubError::FailedPrecondition(
                "this process is a projector (semmap project): it serves reads (queries, maps, sessions) of the \
                 cluster's sessions; send writes (CreateSession, Localize, Walk, ImportMap, MigrateSession, DeleteSession) to a \
                 localizer (semmap serve --cluster)"
                    .into(),
            ));
        }
        Ok(())
    }

    /// Wait, until `deadline`, for every step `tokens` (in `field`) names
    /// to be in the session as this process holds it, catching the session
    /// up from a shared log as needed. Each token's session must be one of
    /// `sessions` (what the query reads). A token ahead of a log only this
    /// process writes is FAILED_PRECONDITION (it is another server's, or of
    /// a session deleted and made again since); one not met by `deadline`,
    /// DEADLINE_EXCEEDED.
    pub fn await_commits(
        &self,
        caller: &Caller,
        sessions: &[String],
        field: &str,
        tokens: &[String],
        deadline: Instant,
    ) -> Result<(), HubError> {
        if tokens.len() > MAX_COMMIT_TOKENS {
            return Err(invalid(field, format!("has {} commit tokens; at most {MAX_COMMIT_TOKENS}", tokens.len())));
        }
        // The latest LSN wanted per session.
        let mut wanted: BTreeMap<String, u64> = BTreeMap::new();
        for (i, text) in tokens.iter().enumerate() {
            let token = CommitToken::parse(&format!("{field}[{i}]"), text)?;
            if !sessions.contains(&token.id) {
                return Err(invalid(
                    &format!("{field}[{i}]"),
                    format!(
                        "{} is a commit token of session {:?}, which the query does not name in sessions",
                        shown(text),
                        token.id
                    ),
                ));
            }
            let lsn = wanted.entry(token.id).or_default();
            *lsn = (*lsn).max(token.lsn);
        }
        let shared = self.log.as_ref().is_some_and(|l| l.shared());
        for (id, lsn) in wanted {
            let mut asked = false;
            loop {
                let (_, slot) = self.session(caller, &id)?;
                let at = slot.lock().lsn;
                if at >= lsn {
                    break;
                }
                if !shared {
                    return Err(HubError::FailedPrecondition(format!(
                        "commit token {id}@{lsn} is ahead of session {id:?} here (its last step is at {at}): the \
                         token is another server's, or the session was deleted and made again since"
                    )));
                }
                if Instant::now() >= deadline {
                    return Err(HubError::DeadlineExceeded(format!(
                        "the step of commit token {id}@{lsn} was not in session {id:?} within the query's timeout \
                         (this process has it up to {at}): the step log did not answer in time"
                    )));
                }
                // Caught up by the next `session` (its records after `at`);
                // polled, because a replica may answer a moment behind.
                if asked {
                    std::thread::sleep(WAIT_POLL.min(deadline.saturating_duration_since(Instant::now())));
                }
                asked = true;
                slot.stale.store(true, Ordering::Release);
            }
        }
        Ok(())
    }

    /// Follow the shared step log (a projector), once the ontologies its
    /// sessions use are loaded: every session in the log is registered and
    /// replayed in the background, and from now on every session another
    /// process steps is caught up here soon after (a thread reads its new
    /// records), one this process does not hold yet read, so that reads
    /// here see the cluster's sessions without waiting.
    /// Watchers of a session are told when it is caught up. `Ok(false)`:
    /// the log is not shared, there is nothing to follow.
    pub fn follow_log(self: &Arc<Hub>) -> Result<bool, HubError> {
        let Some(log) = self.log.clone() else { return Ok(false) };
        let (tx, rx) = std::sync::mpsc::channel::<(String, u64)>();
        let hub: Weak<Hub> = Arc::downgrade(self);
        std::thread::Builder::new()
            .name("semmap-follow".into())
            .spawn(move || follower(hub, rx))
            .map_err(|e| HubError::Internal(format!("starting the follower thread: {e}")))?;
        let appended: semmap_journal::Appended = Arc::new(move |stream: &str, lsn| {
            let _ = tx.send((stream.to_string(), lsn));
        });
        if !log.follow(appended)? {
            return Ok(false);
        }
        // Then every session already in the log: a record appended since
        // the follower started is told to it, so none falls in between.
        let started = Instant::now();
        let heads = log.heads()?;
        self.register_heads(heads, started.elapsed())?;
        Ok(true)
    }

    /// Bring session `key` here to record `lsn` or later: replayed if it
    /// is registered but not yet replayed, caught up if behind, read from
    /// the log if this process does not hold it.
    fn refresh(&self, key: &str, lsn: u64) -> Result<(), HubError> {
        let found = {
            let reg = self.registry.read().expect("registry lock");
            if reg.quarantined.contains_key(key) {
                return Ok(());
            }
            reg.sessions.get(key).cloned()
        };
        if let Some(slot) = &found {
            self.ready(key, slot)?;
            if slot.lock().lsn >= lsn {
                return Ok(());
            }
            slot.stale.store(true, Ordering::Release);
        }
        if let Some(slot) = self.read_shared(key, found)? {
            self.ready(key, &slot)?;
        }
        self.changed(key);
        Ok(())
    }
}

/// The projector's thread: the records told by the log, taken in batches
/// (all that queued while the last batch was caught up), each session
/// once per batch at its latest LSN, so a busy session costs one read of
/// its new records per batch, not one per step.
fn follower(hub: Weak<Hub>, rx: std::sync::mpsc::Receiver<(String, u64)>) {
    while let Ok(first) = rx.recv() {
        let mut batch: BTreeMap<String, u64> = BTreeMap::new();
        batch.insert(first.0, first.1);
        while let Ok((key, lsn)) = rx.try_recv() {
            let at = batch.entry(key).or_default();
            *at = (*at).max(lsn);
        }
        let Some(hub) = hub.upgrade() else { return };
        for (key, lsn) in batch {
            if let Err(e) = hub.refresh(&key, lsn) {
                // Left behind for now: a query with its commit token, or the
                // next record of the session, catches it up.
                tracing::warn!(session = %public_id(&key), error = %e, "following a session failed");
            }
        }
    }
}

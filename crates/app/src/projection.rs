//! The RDF projection: a background applier that keeps the sessions'
//! graphs in the store equal to the sessions in memory, in batches, off the
//! step's path.
//!
//! A step marks what it changed in its session ([`Pending`]: the place it
//! ended at, the transition it walked) and queues the session with a
//! sequence number. The applier takes the whole queue at once, gathers each
//! queued session's pending parts as they are *now* (under the session's
//! lock, so what it writes is one consistent state of the session, possibly
//! a few steps newer than the queue it took), writes every session of the
//! batch in one transaction, and publishes the highest sequence number it
//! took. So under load a batch coalesces many steps of many sessions, and a
//! session's belief and step count are written once per batch, not once
//! per step.
//!
//! Read-your-writes: a reader ([`Projection::wait`]) reads the newest
//! sequence number handed out and waits until the applier has published it:
//! every step acknowledged before the read began is then in the store.
//!
//! Lock order: the gate, then a session; the queue and the progress locks
//! are leaves (never held while taking another lock). A delete takes the
//! gate for its whole length, so a batch never writes a session's graph
//! back after its delete.

use std::collections::BTreeMap;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use semmap_core::mapping::{Place, PlaceId, StateSnapshot, StepChanges, Transition};
use semmap_journal::StepLog;
use semmap_store::{Projected, ProjectedSession, SessionState, Storage};

use crate::{LoadedOntology, SessionSlot, lock, log};

/// What changed in a session since the applier last wrote it, each part
/// as the store has it (the value before the first step that changed it
/// since): so a batch computes the triples to remove instead of reading
/// them back.
#[derive(Debug, Default)]
pub(crate) struct Pending {
    /// Write the whole graph again (the parts below are then moot).
    pub(crate) whole: bool,
    /// Places to write again, as stored (`None`: not stored yet).
    pub(crate) places: BTreeMap<PlaceId, Option<Place>>,
    /// Transitions to write again, as stored.
    pub(crate) transitions: BTreeMap<(PlaceId, PlaceId), Option<Transition>>,
    /// The session node's changing triples as stored, if they changed.
    pub(crate) state: Option<SessionState>,
}

impl Pending {
    fn is_empty(&self) -> bool {
        !self.whole && self.state.is_none() && self.places.is_empty() && self.transitions.is_empty()
    }

    /// Note a step: each part it changed keeps its first (stored) value.
    pub(crate) fn note(&mut self, place: PlaceId, changes: StepChanges) {
        let StepChanges {
            place_before,
            transition_before,
            transition,
            belief_before,
            current_before,
            steps_before,
            heading_offset_before,
        } = changes;
        self.state.get_or_insert(SessionState {
            steps: steps_before,
            heading_offset_rad: heading_offset_before,
            belief: belief_before,
            current: current_before,
        });
        self.places.entry(place).or_insert(place_before);
        if let Some(t) = transition {
            self.transitions.entry(t).or_insert(transition_before);
        }
    }
}

#[derive(Default)]
struct Queue {
    /// The last sequence number handed out.
    seq: u64,
    /// Queued sessions, by instance (a session deleted and made again under
    /// the same id is another instance).
    slots: BTreeMap<u64, (String, Arc<SessionSlot>)>,
    /// When the oldest queued step was queued.
    since: Option<Instant>,
    /// A reader waits: write now, do not wait for the interval.
    urgent: bool,
    stop: bool,
}

#[derive(Default)]
struct Progress {
    /// Every step queued up to this sequence number is in the store.
    applied: u64,
    /// The store refused a batch: the projection cannot go on until a
    /// restart (the step log still has every step).
    failed: Option<String>,
    /// How long the last batches took from queueing to written, for the
    /// lag figure; the largest since it was last read.
    max_lag: Duration,
    batches: u64,
}

/// The projection's shared state; the applier thread holds one `Arc`.
pub(crate) struct Projection {
    queue: Mutex<Queue>,
    work: Condvar,
    progress: Mutex<Progress>,
    advanced: Condvar,
    /// Held by a batch while it gathers and writes, and by a delete.
    pub(crate) gate: Mutex<()>,
}

/// Why a reader could not get a projection that has its writes.
#[derive(Debug)]
pub(crate) enum Lagging {
    /// The store refused a batch.
    Failed(String),
    /// Not there within the bound.
    Timeout { behind: u64, waited: Duration },
}

impl Projection {
    pub(crate) fn new() -> Arc<Projection> {
        Arc::new(Projection {
            queue: Mutex::new(Queue::default()),
            work: Condvar::new(),
            progress: Mutex::new(Progress::default()),
            advanced: Condvar::new(),
            gate: Mutex::new(()),
        })
    }

    /// Queue a session whose [`Pending`] the caller just added to (the
    /// caller holds the session's lock). Returns the step's sequence number.
    pub(crate) fn enqueue(&self, key: &str, slot: &Arc<SessionSlot>) -> u64 {
        let mut q = lock(&self.queue);
        q.seq += 1;
        let seq = q.seq;
        q.slots.entry(slot.instance).or_insert_with(|| (key.to_string(), slot.clone()));
        let first = q.since.is_none();
        q.since.get_or_insert_with(Instant::now);
        drop(q);
        if first {
            self.work.notify_one();
        }
        seq
    }

    /// Wait until every step queued before this call is in the store, at
    /// most `bound`.
    pub(crate) fn wait(&self, bound: Duration) -> Result<(), Lagging> {
        self.wait_within(0, bound)
    }

    /// Backpressure for writers: wait until at most `slack` queued steps
    /// are not in the store yet, at most `bound`. Steps are cheap and the
    /// store's writes are not: without it a flood of steps would starve
    /// the applier of CPU and the lag would grow without end.
    pub(crate) fn admit(&self, slack: u64, bound: Duration) -> Result<(), Lagging> {
        let behind = lock(&self.queue).seq.saturating_sub(lock(&self.progress).applied);
        if behind <= slack { Ok(()) } else { self.wait_within(slack, bound) }
    }

    fn wait_within(&self, slack: u64, bound: Duration) -> Result<(), Lagging> {
        let target = {
            let mut q = lock(&self.queue);
            if !q.slots.is_empty() {
                q.urgent = true;
                self.work.notify_one();
            }
            q.seq.saturating_sub(slack)
        };
        let start = Instant::now();
        let mut p = lock(&self.progress);
        loop {
            if let Some(why) = &p.failed {
                return Err(Lagging::Failed(why.clone()));
            }
            if p.applied >= target {
                return Ok(());
            }
            let waited = start.elapsed();
            if waited >= bound {
                return Err(Lagging::Timeout { behind: target - p.applied, waited });
            }
            p = self.advanced.wait_timeout(p, bound - waited).unwrap_or_else(|e| e.into_inner()).0;
        }
    }

    /// The store's refusal, if a batch failed.
    pub(crate) fn fault(&self) -> Option<String> {
        lock(&self.progress).failed.clone()
    }

    /// The largest time from queueing to written since the last call, and
    /// the batches written so far.
    pub(crate) fn take_lag(&self) -> (Duration, u64) {
        let mut p = lock(&self.progress);
        (std::mem::take(&mut p.max_lag), p.batches)
    }

    /// Ask the applier to finish what is queued and stop.
    pub(crate) fn stop(&self) {
        lock(&self.queue).stop = true;
        self.work.notify_all();
    }
}

/// What the applier needs besides the shared state.
pub(crate) struct Applier {
    pub(crate) projection: Arc<Projection>,
    pub(crate) storage: Storage,
    pub(crate) log: Option<Arc<dyn StepLog>>,
    /// A session's tail in the log is snapshotted once it has this many
    /// records or as many as the session has places, whichever is more.
    pub(crate) snapshot_every: u64,
    /// How long steps wait in the queue to be written together, unless a
    /// reader waits for them.
    pub(crate) interval: Duration,
}

impl Applier {
    /// The applier's loop; returns when stopped with nothing queued.
    pub(crate) fn run(self) {
        loop {
            let (seq, slots, since) = {
                let mut q = lock(&self.projection.queue);
                loop {
                    let age = q.since.map(|t| t.elapsed());
                    match age {
                        None if q.stop => return,
                        None => q = self.projection.work.wait(q).unwrap_or_else(|e| e.into_inner()),
                        Some(age) if q.urgent || q.stop || age >= self.interval => break,
                        Some(age) => {
                            q = self
                                .projection
                                .work
                                .wait_timeout(q, self.interval - age)
                                .unwrap_or_else(|e| e.into_inner())
                                .0
                        }
                    }
                }
                q.urgent = false;
                (q.seq, std::mem::take(&mut q.slots), q.since.take())
            };
            let failed = self.batch(slots.into_values());
            let mut p = lock(&self.projection.progress);
            match failed {
                Some(why) => {
                    tracing::error!(error = %why, "the map projection failed; queries wait for it in vain until a restart");
                    p.failed.get_or_insert(why);
                }
                None => {
                    p.applied = seq;
                    p.batches += 1;
                    if let Some(t) = since {
                        p.max_lag = p.max_lag.max(t.elapsed());
                    }
                }
            }
            drop(p);
            self.projection.advanced.notify_all();
        }
    }

    /// Gather and write one batch; the store's error, if it failed.
    fn batch(&self, slots: impl Iterator<Item = (String, Arc<SessionSlot>)>) -> Option<String> {
        let _gate = lock(&self.projection.gate);
        let started = Instant::now();
        let mut parts: Vec<(String, Arc<LoadedOntology>, Projected)> = Vec::new();
        let mut snapshots: Vec<(String, u64, Vec<u8>)> = Vec::new();
        for (key, slot) in slots {
            let mut s = lock(&slot);
            if s.deleted {
                continue;
            }
            let pending = std::mem::take(&mut s.pending);
            if pending.is_empty() {
                continue;
            }
            let state = &s.state;
            let change = match pending.state {
                Some(before) if !pending.whole => Projected::Parts {
                    before,
                    now: SessionState {
                        steps: state.steps,
                        heading_offset_rad: state.heading_offset_rad,
                        belief: state.belief.clone(),
                        current: state.current,
                    },
                    places: pending
                        .places
                        .into_iter()
                        .filter_map(|(p, was)| state.map.place(p).map(|now| (was, now.clone())))
                        .collect(),
                    transitions: pending
                        .transitions
                        .into_iter()
                        .filter_map(|((f, t), was)| state.map.transition(f, t).map(|now| (f, t, was, now.clone())))
                        .collect(),
                },
                _ => Projected::Whole { meta: Box::new(s.meta.clone()), state: Box::new(state.clone()) },
            };
            if self.log.is_some() && s.tail >= self.snapshot_every.max(state.map.len() as u64) {
                snapshots.push((key.clone(), s.lsn, log::snapshot_bytes(&s.meta, &StateSnapshot::from(state))));
                s.tail = 0;
            }
            parts.push((key, s.ontology.clone(), change));
        }
        let gathered = started.elapsed();
        let views: Vec<ProjectedSession<'_>> =
            parts.iter().map(|(key, o, change)| ProjectedSession { id: key, ontology: &o.ontology, change }).collect();
        if let Err(e) = self.storage.project(&views) {
            return Some(e.to_string());
        }
        let written = started.elapsed();
        if written > Duration::from_secs(1) {
            tracing::warn!(
                sessions = views.len(),
                gather_ms = gathered.as_millis() as u64,
                total_ms = written.as_millis() as u64,
                "a slow projection batch"
            );
        }
        if let Some(log) = &self.log {
            for (key, upto, bytes) in snapshots {
                // A failed snapshot loses nothing (the records stay); the
                // log refuses later writes itself if it is broken.
                if let Err(e) = log.snapshot(&key, upto, &bytes) {
                    tracing::error!(session = %key, error = %e, "snapshotting a session's step log failed");
                }
            }
        }
        None
    }
}

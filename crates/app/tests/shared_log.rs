//! With a step log shared by many processes (the cluster), a session is
//! read from the log when a call for it arrives. A log that cannot be read
//! just now (a cluster electing a stream leader answers UNAVAILABLE) fails
//! that call UNAVAILABLE and leaves the session to be read at the next
//! one; it never quarantines the session, which would refuse it for good.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use semmap_app::{Caller, Hub, HubConfig, HubError, JournalError, MemoryLog, Recovered, SessionSpec, StepLog};
use semmap_core::mapping::{Odometry, StateSnapshot};
use semmap_journal::Done;
use semmap_ontology::RdfFormat;
use semmap_store::Storage;

/// A log shared with other hubs, whose records cannot be read while
/// `unreadable` is set; with `lose_next_ack`, the next append is stored
/// but answered UNAVAILABLE (an acknowledgement lost with a stream
/// leader); with `fence_next`, the next append is refused as fenced and
/// not stored (what JetStream does to a writer behind another one; set
/// when another hub has appended). `whole_reads` counts the sessions read
/// whole (`head`).
#[derive(Default)]
struct Shared {
    inner: MemoryLog,
    unreadable: AtomicBool,
    lose_next_ack: AtomicBool,
    fence_next: AtomicBool,
    whole_reads: AtomicUsize,
}

impl StepLog for Shared {
    fn append(&self, stream: &str, record: &[u8]) -> Result<u64, JournalError> {
        self.inner.append(stream, record)
    }
    fn append_then(&self, stream: &str, record: Vec<u8>, done: Done) {
        if self.fence_next.swap(false, Ordering::SeqCst) {
            return done(Err(JournalError::Fenced { stream: stream.to_string(), expected: 0 }));
        }
        let stored = self.inner.append(stream, &record);
        if stored.is_ok() && self.lose_next_ack.swap(false, Ordering::SeqCst) {
            return done(Err(JournalError::Unavailable("appending a step: timed out".into())));
        }
        done(stored)
    }
    fn snapshot(&self, stream: &str, upto: u64, state: &[u8]) -> Result<(), JournalError> {
        self.inner.snapshot(stream, upto, state)
    }
    fn create(&self, stream: &str, state: &[u8]) -> Result<bool, JournalError> {
        // Shared: whether the stream exists is the log's to say.
        if self.head(stream)?.is_some() {
            return Ok(false);
        }
        self.inner.snapshot(stream, 0, state).map(|()| true)
    }
    fn drop_stream(&self, stream: &str) -> Result<(), JournalError> {
        self.inner.drop_stream(stream)
    }
    fn heads(&self) -> Result<Vec<Recovered>, JournalError> {
        self.inner.heads()
    }
    fn tail(&self, stream: &str, after: u64) -> Result<Vec<(u64, Vec<u8>)>, JournalError> {
        if self.unreadable.load(Ordering::SeqCst) {
            return Err(JournalError::Unavailable("reading a session's records: no stream leader".into()));
        }
        self.inner.tail(stream, after)
    }
    fn head(&self, stream: &str) -> Result<Option<Recovered>, JournalError> {
        self.whole_reads.fetch_add(1, Ordering::SeqCst);
        Ok(self.inner.heads()?.into_iter().find(|r| r.stream == stream))
    }
    fn shared(&self) -> bool {
        true
    }
    fn durable_lsn(&self) -> u64 {
        self.inner.durable_lsn()
    }
    fn fault(&self) -> Option<String> {
        None
    }
}

fn hub_on(log: Arc<Shared>) -> Hub {
    let hub = Hub::open_with_log(Storage::in_memory().unwrap(), Some(log), HubConfig::default()).unwrap();
    let ttl = semmap_ontology::bundled("urban").unwrap();
    hub.load_ontology(&Caller::local(), "urban", ttl.as_bytes(), RdfFormat::Turtle).unwrap();
    hub
}

fn step(hub: &Hub, dx: f64, word: &str) -> Result<u64, HubError> {
    let odometry = Odometry::Displacement { dx_m: dx, dy_m: 0.0 };
    hub.localize(&Caller::local(), "s", odometry, &[word.to_string()]).map(|r| r.step)
}

#[test]
fn a_log_that_cannot_be_read_now_fails_the_call_and_quarantines_nothing() {
    let log = Arc::new(Shared::default());
    let a = hub_on(log.clone());
    a.create_session(&Caller::local(), SessionSpec { id: "s", ..SessionSpec::on("urban") }).unwrap();
    assert_eq!(step(&a, 0.0, "bakery").unwrap(), 1);
    assert_eq!(step(&a, 80.0, "church").unwrap(), 2);

    // Another process takes the session over while the log cannot be read.
    let b = hub_on(log.clone());
    log.unreadable.store(true, Ordering::SeqCst);
    for _ in 0..2 {
        match step(&b, 80.0, "pharmacy") {
            Err(HubError::Journal(JournalError::Unavailable(_))) => {}
            other => panic!("expected the log's UNAVAILABLE, got {other:?}"),
        }
    }
    assert!(b.quarantined().is_empty(), "quarantined for a passing failure: {:?}", b.quarantined());

    // Readable again: the session is read and goes on from its last step.
    log.unreadable.store(false, Ordering::SeqCst);
    assert_eq!(step(&b, 80.0, "pharmacy").unwrap(), 3);
    assert_eq!(b.get_session(&Caller::local(), "s").unwrap().steps, 3);
}

/// A step stored but answered UNAVAILABLE (its acknowledgement lost with a
/// stream leader), and steps another process took: the session is caught
/// up from the records after its last one, in place, never read whole
/// again, and ends as the log has it.
#[test]
fn a_stale_session_is_caught_up_from_its_new_records_without_a_whole_read() {
    let log = Arc::new(Shared::default());
    let a = hub_on(log.clone());
    a.create_session(&Caller::local(), SessionSpec { id: "s", ..SessionSpec::on("urban") }).unwrap();
    assert_eq!(step(&a, 0.0, "bakery").unwrap(), 1);
    let whole = log.whole_reads.load(Ordering::SeqCst);

    log.lose_next_ack.store(true, Ordering::SeqCst);
    match step(&a, 80.0, "church") {
        Err(HubError::Journal(JournalError::Unavailable(_))) => {}
        other => panic!("expected the lost acknowledgement's UNAVAILABLE, got {other:?}"),
    }
    // The step is in the log: the next call finds it there.
    assert_eq!(a.get_session(&Caller::local(), "s").unwrap().steps, 2);
    assert_eq!(step(&a, 80.0, "pharmacy").unwrap(), 3);

    // Another hub (another localizer) steps it twice: `a`'s next append is
    // fenced, and `a` catches up on both and takes its step after them.
    let b = hub_on(log.clone());
    assert_eq!(step(&b, 80.0, "school").unwrap(), 4);
    assert_eq!(step(&b, 80.0, "bakery").unwrap(), 5);
    let whole_b = log.whole_reads.load(Ordering::SeqCst);
    log.fence_next.store(true, Ordering::SeqCst);
    assert_eq!(step(&a, 80.0, "church").unwrap(), 6, "taken after b's two steps");
    assert_eq!(a.get_session(&Caller::local(), "s").unwrap().steps, 6);
    assert_eq!(log.whole_reads.load(Ordering::SeqCst), whole_b, "a read nothing whole");
    assert_eq!(whole_b - whole, 1, "only b's first call read the session whole");
    let map_of = |hub: &Hub| StateSnapshot::from(&hub.get_map(&Caller::local(), "s").unwrap().state);
    assert_eq!(map_of(&a), map_of(&hub_on(log.clone())), "the caught-up map is the log's, read whole");
}

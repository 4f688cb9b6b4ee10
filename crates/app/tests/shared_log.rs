//! With a step log shared by many processes (the cluster), a session is
//! read from the log when a call for it arrives. A log that cannot be read
//! just now (a cluster electing a stream leader answers UNAVAILABLE) fails
//! that call UNAVAILABLE and leaves the session to be read at the next
//! one; it never quarantines the session, which would refuse it for good.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use semmap_app::{Caller, Hub, HubConfig, HubError, JournalError, MemoryLog, Recovered, SessionSpec, StepLog};
use semmap_core::mapping::Odometry;
use semmap_journal::Done;
use semmap_ontology::RdfFormat;
use semmap_store::Storage;

/// A log shared with other hubs, whose records cannot be read while
/// `unreadable` is set.
#[derive(Default)]
struct Shared {
    inner: MemoryLog,
    unreadable: AtomicBool,
}

impl StepLog for Shared {
    fn append(&self, stream: &str, record: &[u8]) -> Result<u64, JournalError> {
        self.inner.append(stream, record)
    }
    fn append_then(&self, stream: &str, record: Vec<u8>, done: Done) {
        done(self.inner.append(stream, &record))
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

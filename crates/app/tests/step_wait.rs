//! A step waiting for the step log: between queuing its record and the log
//! answering, nobody sees or steps its session; once the log has it the
//! step is taken, and if the log refuses it, it is undone as if never
//! tried. Driven with a log that holds every append until the test lets it
//! go (`Gated`), so the waits are exact, not timed.

use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use semmap_app::{
    Caller, Hub, HubConfig, HubError, JournalError, MemoryLog, Recovered, SessionSpec, Step, StepLog, StepReport,
};
use semmap_core::mapping::{Odometry, StateSnapshot};
use semmap_journal::Done;
use semmap_ontology::RdfFormat;
use semmap_store::Storage;

/// A log that keeps each queued append until [`Gated::release`].
#[derive(Default)]
struct Gated {
    inner: MemoryLog,
    held: Mutex<Vec<(String, Vec<u8>, Done)>>,
}

impl Gated {
    /// Let the held appends go: into the log (`ok`), or refused.
    fn release(&self, ok: bool) -> usize {
        let held = std::mem::take(&mut *self.held.lock().unwrap());
        let n = held.len();
        for (stream, record, done) in held {
            if ok {
                done(self.inner.append(&stream, &record));
            } else {
                done(Err(JournalError::Poisoned("No space left on device (os error 28)".into())));
            }
        }
        n
    }

    fn held(&self) -> usize {
        self.held.lock().unwrap().len()
    }
}

impl StepLog for Gated {
    fn append(&self, stream: &str, record: &[u8]) -> Result<u64, JournalError> {
        self.inner.append(stream, record)
    }
    fn append_then(&self, stream: &str, record: Vec<u8>, done: Done) {
        self.held.lock().unwrap().push((stream.to_string(), record, done));
    }
    fn snapshot(&self, stream: &str, upto: u64, state: &[u8]) -> Result<(), JournalError> {
        self.inner.snapshot(stream, upto, state)
    }
    fn drop_stream(&self, stream: &str) -> Result<(), JournalError> {
        self.inner.drop_stream(stream)
    }
    fn heads(&self) -> Result<Vec<Recovered>, JournalError> {
        self.inner.heads()
    }
    fn tail(&self, stream: &str, after: u64) -> Result<Vec<(u64, Vec<u8>)>, JournalError> {
        self.inner.tail(stream, after)
    }
    fn durable_lsn(&self) -> u64 {
        self.inner.durable_lsn()
    }
    fn fault(&self) -> Option<String> {
        None
    }
}

fn hub_with(log: Arc<Gated>) -> Arc<Hub> {
    let hub = Hub::open_with_log(Storage::in_memory().unwrap(), Some(log), HubConfig::default()).unwrap();
    let ttl = semmap_ontology::bundled("urban").unwrap();
    hub.load_ontology(&Caller::local(), "urban", ttl.as_bytes(), RdfFormat::Turtle).unwrap();
    hub.create_session(&Caller::local(), SessionSpec { id: "s", ..SessionSpec::on("urban") }).unwrap();
    Arc::new(hub)
}

fn state_json(hub: &Hub) -> String {
    serde_json::to_string(&StateSnapshot::from(&hub.get_map(&Caller::local(), "s").unwrap().state)).unwrap()
}

/// Queue a step of session "s" without waiting; its result arrives on the
/// receiver.
fn step(hub: &Hub, dx: f64, word: &str) -> mpsc::Receiver<Result<StepReport, HubError>> {
    let (tx, rx) = mpsc::channel();
    let labels = vec![word.to_string()];
    let step = Step {
        caller: &Caller::local(),
        id: "s",
        expected_instance: None,
        odometry: Odometry::Displacement { dx_m: dx, dy_m: 0.0 },
        labels: &labels,
    };
    let queued = hub.try_localize_then(
        step,
        Box::new(move |r| {
            let _ = tx.send(r);
        }),
    );
    assert!(queued.is_ok(), "an idle, restored session steps without waiting");
    rx
}

#[test]
fn a_step_waiting_for_the_log_hides_its_session_until_taken() {
    let log = Arc::new(Gated::default());
    let hub = hub_with(log.clone());
    let rx = step(&hub, 0.0, "bakery");
    assert_eq!(log.held(), 1);
    assert!(rx.try_recv().is_err(), "not answered before the log has it");
    // A second step of the same session would have to wait: it is handed
    // back, untouched.
    let labels = vec!["church".to_string()];
    let again = Step {
        caller: &Caller::local(),
        id: "s",
        expected_instance: None,
        odometry: Odometry::Displacement { dx_m: 50.0, dy_m: 0.0 },
        labels: &labels,
    };
    assert!(hub.try_localize_then(again, Box::new(|_| panic!("a handed-back step is not run"))).is_err());
    assert_eq!(log.held(), 1);
    // A reader waits for the step (on its own thread).
    let (seen_tx, seen_rx) = mpsc::channel();
    let reader = {
        let hub = hub.clone();
        std::thread::spawn(move || seen_tx.send(hub.get_session(&Caller::local(), "s").unwrap().steps).unwrap())
    };
    assert!(seen_rx.recv_timeout(Duration::from_millis(200)).is_err(), "a reader saw a step the log has not taken");
    assert_eq!(log.release(true), 1);
    let report = rx.recv().unwrap().unwrap();
    assert_eq!(report.step, 1);
    assert_eq!(seen_rx.recv().unwrap(), 1, "the reader sees the step once it is taken");
    reader.join().unwrap();
    // And the session steps on.
    let rx = step(&hub, 50.0, "church");
    log.release(true);
    assert_eq!(rx.recv().unwrap().unwrap().step, 2);
    assert_eq!(hub.get_session(&Caller::local(), "s").unwrap().steps, 2);
}

#[test]
fn a_step_the_log_refuses_later_is_undone() {
    let log = Arc::new(Gated::default());
    let hub = hub_with(log.clone());
    for (i, word) in ["bakery", "church", "pharmacy"].iter().enumerate() {
        let rx = step(&hub, 50.0 * i as f64, word);
        log.release(true);
        rx.recv().unwrap().unwrap();
    }
    let before = state_json(&hub);
    // One that revisits a place, one that makes a new one: each refused.
    for (dx, word) in [(-100.0, "bakery"), (400.0, "fountain")] {
        let rx = step(&hub, dx, word);
        assert_eq!(log.release(false), 1);
        let e = rx.recv().unwrap().unwrap_err();
        assert!(matches!(e, HubError::Journal(_)), "{e:?}");
        assert_eq!(state_json(&hub), before, "a refused step left a trace");
    }
    assert_eq!(hub.get_session(&Caller::local(), "s").unwrap().steps, 3);
}

#[test]
fn the_waiting_way_waits_for_a_busy_session_and_then_steps() {
    let log = Arc::new(Gated::default());
    let hub = hub_with(log.clone());
    let first = step(&hub, 0.0, "bakery");
    // The blocking form of a second step waits behind the first.
    let second = {
        let hub = hub.clone();
        std::thread::spawn(move || {
            hub.localize(&Caller::local(), "s", Odometry::Displacement { dx_m: 60.0, dy_m: 0.0 }, &["church".into()])
        })
    };
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(log.held(), 1, "the second step ran while the first waited for the log");
    log.release(true);
    assert_eq!(first.recv().unwrap().unwrap().step, 1);
    // Now the second is queued; let it go too.
    let t = std::time::Instant::now();
    while log.held() == 0 {
        assert!(t.elapsed() < Duration::from_secs(10), "the second step never reached the log");
        std::thread::sleep(Duration::from_millis(5));
    }
    log.release(true);
    assert_eq!(second.join().unwrap().unwrap().step, 2);
}

//! Session graphs against the step log, on random walks (proptest): the
//! graphs a live hub shows, read (and cached) at random points between
//! steps, are quad for quad the graphs of a hub restarted from the log
//! (snapshots + replayed records) on an empty store; a step the log
//! refuses changes nothing; a hub restarted on the log continues exactly.

use std::sync::Arc;

use proptest::prelude::*;
use semmap_app::{Caller, Durability, Hub, HubConfig, HubError, Journal, JournalError, SessionSpec, StepLog};
use semmap_core::mapping::{EngineParams, Odometry, StateSnapshot};
use semmap_ontology::RdfFormat;
use semmap_store::Storage;

const WORDS: [&str; 6] = ["bakery", "church", "pharmacy", "pizzeria", "fountain", "cinema"];

fn config(snapshot_every: u64) -> HubConfig {
    HubConfig { snapshot_every, ..HubConfig::default() }
}

fn load_urban(hub: &Hub) {
    let ttl = semmap_ontology::bundled("urban").unwrap();
    hub.load_ontology(&Caller::local(), "urban", ttl.as_bytes(), RdfFormat::Turtle).unwrap();
}

/// The quads of the sessions' graphs as the hub shows them (the
/// ontology's load time differs between two stores; nothing of the
/// sessions may).
fn session_quads(hub: &Hub) -> Vec<String> {
    hub.dump_rdf().unwrap().into_iter().filter(|q| q.contains("urn:semmap:session:")).collect()
}

/// Session `k`'s whole state as data (petgraph's internal indices aside).
fn state_json(hub: &Hub, k: usize) -> String {
    let state = hub.get_map(&Caller::local(), &format!("s{k}")).unwrap().state;
    serde_json::to_string(&StateSnapshot::from(&state)).unwrap()
}

/// One action of a random run.
#[derive(Clone, Debug)]
enum Action {
    /// Session `k` steps by (dx, dy) seeing `WORDS[w]`.
    Step { k: usize, dx: f64, dy: f64, w: usize },
    /// Read every session's graph (so cached graphs fall anywhere).
    Read,
    /// Delete session `k` and make it again, empty.
    Renew { k: usize },
}

fn action() -> impl Strategy<Value = Action> {
    prop_oneof![
        8 => (0..3usize, -80.0..80.0f64, -80.0..80.0f64, 0..WORDS.len()).prop_map(|(k, dx, dy, w)| Action::Step { k, dx, dy, w }),
        1 => Just(Action::Read),
        1 => (0..3usize).prop_map(|k| Action::Renew { k }),
    ]
}

fn create(hub: &Hub, k: usize) {
    let params = EngineParams { heading_gain: if k == 1 { 0.3 } else { 0.0 }, ..EngineParams::default() };
    hub.create_session(&Caller::local(), SessionSpec { params, id: &format!("s{k}"), ..SessionSpec::on("urban") })
        .unwrap();
}

fn apply(hub: &Hub, a: &Action) {
    match *a {
        Action::Step { k, dx, dy, w } => {
            hub.localize(
                &Caller::local(),
                &format!("s{k}"),
                Odometry::Displacement { dx_m: dx, dy_m: dy },
                &[WORDS[w].to_string()],
            )
            .unwrap();
        }
        Action::Read => {
            session_quads(hub);
        }
        Action::Renew { k } => {
            hub.delete_session(&Caller::local(), &format!("s{k}")).unwrap();
            create(hub, k);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn the_graphs_shown_live_are_the_ones_restored_from_the_log(
        actions in proptest::collection::vec(action(), 1..80),
        snapshot_every in 1..6u64,
    ) {
        let dir = tempfile::tempdir().unwrap();
        let journal: Arc<dyn StepLog> = Arc::new(Journal::open(dir.path(), Durability::Os).unwrap());
        let live = Storage::in_memory().unwrap();
        let incremental = {
            let hub = Hub::open_with_log(live.clone(), Some(journal.clone()), config(snapshot_every)).unwrap();
            load_urban(&hub);
            for k in 0..3 {
                create(&hub, k);
            }
            for a in &actions {
                apply(&hub, a);
            }
            let maps: Vec<String> = (0..3).map(|k| state_json(&hub, k)).collect();
            (session_quads(&hub), maps)
        };
        // From scratch: an empty store with the same ontology, the log.
        let fresh = Storage::in_memory().unwrap();
        load_urban(&Hub::open(fresh.clone(), config(snapshot_every)).unwrap());
        let hub = Hub::open_with_log(fresh.clone(), Some(journal.clone()), config(snapshot_every)).unwrap();
        prop_assert!(hub.quarantined().is_empty(), "{:?}", hub.quarantined());
        let maps: Vec<String> = (0..3).map(|k| state_json(&hub, k)).collect();
        prop_assert_eq!(&maps, &incremental.1);
        let rebuilt = session_quads(&hub);
        prop_assert!(rebuilt.len() > 3 * 9);
        prop_assert_eq!(rebuilt, incremental.0);
    }
}

/// A log that accepts a number of appends, then fails like a full disk.
struct Failing {
    inner: Journal,
    left: std::sync::Mutex<usize>,
}

impl StepLog for Failing {
    fn append(&self, stream: &str, record: &[u8]) -> Result<u64, JournalError> {
        let mut left = self.left.lock().unwrap();
        if *left == 0 {
            return Err(JournalError::Poisoned("No space left on device (os error 28)".into()));
        }
        *left -= 1;
        self.inner.append(stream, record)
    }
    fn snapshot(&self, stream: &str, upto: u64, state: &[u8]) -> Result<(), JournalError> {
        self.inner.snapshot(stream, upto, state)
    }
    fn drop_stream(&self, stream: &str) -> Result<(), JournalError> {
        self.inner.drop_stream(stream)
    }
    fn heads(&self) -> Result<Vec<semmap_app::Recovered>, JournalError> {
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

/// Each kind of step (one that creates a place, one that comes back to
/// one) refused by the log leaves the session exactly as it was, its state
/// and its graph, and the walk goes on from there.
#[test]
fn a_step_the_log_refuses_changes_nothing() {
    for fail_at in 0..12 {
        let dir = tempfile::tempdir().unwrap();
        let log = Arc::new(Failing {
            inner: Journal::open(dir.path(), Durability::Os).unwrap(),
            left: std::sync::Mutex::new(fail_at),
        });
        let storage = Storage::in_memory().unwrap();
        let hub = Hub::open_with_log(storage.clone(), Some(log.clone()), config(1_000)).unwrap();
        load_urban(&hub);
        create(&hub, 0);
        let walk = |i: usize| {
            let a = (i % 4) as f64 * std::f64::consts::FRAC_PI_2;
            (Odometry::Displacement { dx_m: 50.0 * a.cos(), dy_m: 50.0 * a.sin() }, vec![WORDS[i % 4].to_string()])
        };
        for i in 0..fail_at {
            let (o, l) = walk(i);
            hub.localize(&Caller::local(), "s0", o, &l).unwrap();
        }
        let before = (state_json(&hub, 0), session_quads(&hub));
        let (o, l) = walk(fail_at);
        let e = hub.localize(&Caller::local(), "s0", o.clone(), &l).unwrap_err();
        assert!(matches!(e, HubError::Journal(_)), "{e:?}");
        assert!(e.to_string().contains("storage failure"), "{e}");
        let after = (state_json(&hub, 0), session_quads(&hub));
        assert_eq!(after, before, "refused at step {fail_at}");
        // The log works again: the same step is taken as if never refused.
        *log.left.lock().unwrap() = usize::MAX;
        let r = hub.localize(&Caller::local(), "s0", o, &l).unwrap();
        assert_eq!(r.step, fail_at as u64 + 1);
    }
}

//! The step log: an append-only journal of opaque records grouped in
//! streams (one per session), made durable with group commit, with one
//! snapshot per stream that bounds what recovery replays.
//!
//! This is the seam the service's durability is meant to stand on (a step
//! is answered once its record is durable; the RDF view becomes a
//! projection of the log): [`StepLog`] is the interface, and [`Journal`]
//! the embedded implementation on [fjall](https://docs.rs/fjall), a
//! log-structured store with its own write-ahead journal. A replicated log
//! (the cluster) would be a second implementation. The records are bytes:
//! what a step holds is the caller's business.
//!
//! **Group commit.** An append queues its record under a short lock that
//! hands out log sequence numbers ([`Lsn`]) in order, then waits until the
//! journal is durable up to it. One committer thread takes everything
//! queued, writes it into fjall as one batch (memtable inserts and one
//! buffered journal write), calls `Database::persist` once (`fdatasync`
//! with [`Durability::Fsync`]; a flush to the OS with [`Durability::Os`])
//! and wakes the waiters it covered. Appends that arrive during that sync
//! make the next batch, so under load one sync serves many records, and
//! with one writer the cost is one sync per record, as it must be. Only the
//! committer writes to fjall: fjall holds its journal lock for the whole
//! `fdatasync`, and callers writing themselves queued on that lock (a
//! context switch per step; the load bench measured it).
//!
//! **Failure.** If a sync fails, fjall poisons the database and so does the
//! journal: that append and every later one fail with
//! [`JournalError::Poisoned`]; nothing is acknowledged after a failed sync.
//! A record whose sync failed may still be on disk after a restart (its
//! bytes may have reached the file before the error): a caller must treat
//! a failed append as "outcome unknown until recovery", not as "absent".

#![warn(missing_docs)]

mod memory;
pub use memory::MemoryLog;

use std::collections::HashMap;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};

use fjall::{Database, Keyspace, KeyspaceCreateOptions, PersistMode};

/// A log sequence number: records are numbered 1, 2, … across all streams,
/// in the order they were appended; never reused, also after a restart.
pub type Lsn = u64;

/// What an acknowledged append survives.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Durability {
    /// `fdatasync` before acknowledging: a power loss keeps it.
    #[default]
    Fsync,
    /// Written to the operating system before acknowledging: a crash of the
    /// process keeps it, a power loss or kernel crash may not.
    Os,
}

impl std::str::FromStr for Durability {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "fsync" => Ok(Durability::Fsync),
            "os" => Ok(Durability::Os),
            other => Err(format!("durability {other:?} is not one of: fsync, os")),
        }
    }
}

impl Durability {
    fn mode(self) -> PersistMode {
        match self {
            Durability::Fsync => PersistMode::SyncData,
            Durability::Os => PersistMode::Buffer,
        }
    }
}

/// A failure of the journal.
#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    /// fjall failed (I/O, a full disk, corruption found while reading).
    #[error("journal failure: {0}")]
    Store(#[from] fjall::Error),
    /// An earlier sync failed; the journal accepts nothing more until it is
    /// reopened (what was acknowledged before is safe).
    #[error("journal failure: an earlier sync failed ({0}); nothing more is accepted until a restart")]
    Poisoned(String),
    /// A stored key or value is not what this code writes.
    #[error("journal is corrupt: {0}")]
    Corrupt(String),
    /// A stream name that cannot be stored.
    #[error("stream name of {0} bytes: 1 to 1024 bytes allowed")]
    BadStreamName(usize),
    /// Another writer appended to the stream since this log last read it
    /// (a shared log: two processes serving one session). Nothing was
    /// appended; the stream must be read again before the next append.
    #[error(
        "stream {stream:?} was written by another writer since it was read (expected its last record at {expected})"
    )]
    Fenced {
        /// The stream.
        stream: String,
        /// Where this log believed the stream's last record was.
        expected: Lsn,
    },
    /// A shared log cannot be reached or did not answer in time. Unlike
    /// [`JournalError::Poisoned`] it may pass; the append's outcome is
    /// unknown until the stream is read again.
    #[error("step log unavailable: {0}")]
    Unavailable(String),
}

/// One stream as recovery finds it: its snapshot, if any, and the records
/// appended after it, in LSN order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Recovered {
    /// The stream's name.
    pub stream: String,
    /// The last snapshot: the LSN it covers and its bytes.
    pub snapshot: Option<(Lsn, Vec<u8>)>,
    /// The records after the snapshot, oldest first.
    pub tail: Vec<(Lsn, Vec<u8>)>,
}

/// What is told, once, how a queued append ended: its LSN once it is
/// durable, or why it cannot be.
pub type Done = Box<dyn FnOnce(Result<Lsn, JournalError>) + Send>;

/// The step log's interface: what the rest of the service may know about
/// where steps are kept.
pub trait StepLog: Send + Sync {
    /// Append a record to `stream` (created on first use); returns once the
    /// record is durable as configured, with its LSN.
    fn append(&self, stream: &str, record: &[u8]) -> Result<Lsn, JournalError>;
    /// Append a record without waiting: `done` is called once it is durable
    /// (or cannot be), on the log's own thread, or on this one before the
    /// call returns (this default, for logs without a thread of their own).
    /// So `done` must not need a lock the caller holds, and must be quick:
    /// a log's thread runs every `done` of a sync before the next sync.
    fn append_then(&self, stream: &str, record: Vec<u8>, done: Done) {
        done(self.append(stream, &record));
    }
    /// Replace `stream`'s snapshot with `state`, which covers every record
    /// of the stream up to `upto`; those records are dropped. Durable on
    /// return.
    fn snapshot(&self, stream: &str, upto: Lsn, state: &[u8]) -> Result<(), JournalError>;
    /// Make a new stream whose snapshot at LSN 0 is `state`, if no stream
    /// of that name exists: `Ok(true)` once durable, `Ok(false)` if one
    /// exists (then nothing is changed). On a shared log this is what keeps
    /// two processes creating the same session at the same moment from both
    /// succeeding. A log only this process writes is asked only for names
    /// its caller knows to be free (this default: the snapshot).
    fn create(&self, stream: &str, state: &[u8]) -> Result<bool, JournalError> {
        self.snapshot(stream, 0, state).map(|()| true)
    }
    /// Remove a stream, its records and its snapshot. Durable on return.
    fn drop_stream(&self, stream: &str) -> Result<(), JournalError>;
    /// Every stream with its snapshot, by name, its `tail` left empty:
    /// what a start needs before it serves (the records, the bulk of the
    /// log, are read per stream with [`StepLog::tail`] when the stream is
    /// replayed).
    fn heads(&self) -> Result<Vec<Recovered>, JournalError>;
    /// The records of `stream` after LSN `after`, oldest first (none for a
    /// stream that does not exist).
    fn tail(&self, stream: &str, after: Lsn) -> Result<Vec<(Lsn, Vec<u8>)>, JournalError>;
    /// One stream's head (as [`StepLog::heads`] gives it), if it exists,
    /// for a stream this process has not seen: with a log shared by many
    /// processes, another one may have made it since start-up. A log only
    /// this process writes knows every stream at start and finds nothing
    /// new here (this default).
    fn head(&self, _stream: &str) -> Result<Option<Recovered>, JournalError> {
        Ok(None)
    }
    /// Whether other processes write this log too (so a stream may change
    /// or appear behind this one's back: an append may be
    /// [`JournalError::Fenced`], and a stream unknown here may exist).
    fn shared(&self) -> bool {
        false
    }
    /// Every stream with its snapshot and tail, by name.
    fn recover(&self) -> Result<Vec<Recovered>, JournalError> {
        let mut streams = self.heads()?;
        for r in &mut streams {
            let after = r.snapshot.as_ref().map_or(0, |(l, _)| *l);
            r.tail = self.tail(&r.stream, after)?;
        }
        Ok(streams)
    }
    /// The highest LSN that is durable.
    fn durable_lsn(&self) -> Lsn;
    /// Why the log accepts no more writes (a sync failed), if it does not.
    fn fault(&self) -> Option<String>;
    /// Why the log cannot take writes just now, if it cannot, where that
    /// may pass without a restart (a shared log that has lost its quorum);
    /// unlike [`StepLog::fault`], it clears once the log is back. A log
    /// on this machine's disk has no such state (this default).
    fn outage(&self) -> Option<String> {
        None
    }
    /// Tell `appended` the stream and LSN of every record other processes
    /// append from now on, as the log learns of them (a projector follows
    /// a shared log so; records may be told more than once, and are told
    /// in LSN order per partition of the log). `Ok(false)`: this log has
    /// no other writers, so there is nothing to follow (this default).
    fn follow(&self, _appended: Appended) -> Result<bool, JournalError> {
        Ok(false)
    }
}

/// What [`StepLog::follow`] tells of each record appended: its stream and
/// LSN. It runs on the log's own thread: it must be quick and must not
/// call back into the log.
pub type Appended = std::sync::Arc<dyn Fn(&str, Lsn) + Send + Sync>;

/// One write for the committer, in the order the callers made them.
enum Op {
    /// A new stream's name → id.
    Stream { name: String, id: u64 },
    /// A record.
    Record { id: u64, lsn: Lsn, bytes: Vec<u8> },
    /// A stream's new snapshot (value: the LSN it covers, then the state);
    /// the records it covers go with it.
    Snapshot { id: u64, upto: Lsn, value: Vec<u8> },
    /// A stream, its records and its snapshot removed.
    Drop { id: u64, name: String },
}

/// What callers hand the committer, behind one short lock: LSNs and tickets
/// are given out in the order the writes are queued.
struct Order {
    next_lsn: Lsn,
    /// Every queued write has a ticket, 1, 2, …; a caller waits until the
    /// committer has made its ticket durable.
    next_ticket: u64,
    queue: Vec<Op>,
    /// Who is told when the queued records are durable: (LSN, whom).
    told: Vec<(Lsn, Done)>,
    /// The committer is waiting for work (so a caller must wake it).
    idle: bool,
    shutdown: bool,
    ids: HashMap<String, u64>,
    next_stream: u64,
}

/// Up to where the committer has made the journal durable.
struct SyncState {
    durable: Lsn,
    durable_ticket: u64,
    failed: Option<String>,
}

/// What the callers and the committer thread share.
struct Shared {
    db: Database,
    /// (stream id, LSN) → record.
    records: Keyspace,
    /// stream id → (LSN, state).
    snapshots: Keyspace,
    /// stream name → stream id.
    streams: Keyspace,
    /// The journal's own bookkeeping (see [`Shared::reclaim_now`]).
    meta: Keyspace,
    durability: Durability,
    order: Mutex<Order>,
    /// Signalled when the queue gains work while the committer is idle.
    work: Condvar,
    sync: Mutex<SyncState>,
    /// Signalled when `sync` moves on.
    synced: Condvar,
    syncs: AtomicU64,
    /// Records removed by drops since the last reclaim.
    dropped: AtomicU64,
    /// Streams dropped since the last reclaim.
    dropped_streams: AtomicU64,
    /// A reclaim is wanted (or, with `None`, the reclaimer is to stop).
    reclaim: Mutex<Option<bool>>,
    /// Signalled when `reclaim` changes.
    reclaim_wanted: Condvar,
    reclaims: AtomicU64,
    /// Test hook: extra time each sync takes (a slow disk), in µs.
    #[cfg(test)]
    sync_delay_us: AtomicU64,
}

/// The embedded step log on fjall (see the crate docs).
pub struct Journal {
    shared: Arc<Shared>,
    committer: Option<std::thread::JoinHandle<()>>,
    reclaimer: Option<std::thread::JoinHandle<()>>,
}

/// A drop of at least this many records, and of at least a quarter of the
/// records' keyspace (values and tombstones), sets off a reclaim.
const RECLAIM_MIN_RECORDS: u64 = 1_000;

/// So does a drop of at least this many streams, and of at least a quarter
/// of them (their records may be few, covered by snapshots, and still fill
/// fjall's memtable with what the snapshots removed).
const RECLAIM_MIN_STREAMS: u64 = 16;

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

fn record_key(stream: u64, lsn: Lsn) -> [u8; 16] {
    let mut k = [0u8; 16];
    k[..8].copy_from_slice(&stream.to_be_bytes());
    k[8..].copy_from_slice(&lsn.to_be_bytes());
    k
}

fn u64_at(bytes: &[u8], at: usize, what: &str) -> Result<u64, JournalError> {
    bytes
        .get(at..at + 8)
        .and_then(|b| <[u8; 8]>::try_from(b).ok())
        .map(u64::from_be_bytes)
        .ok_or_else(|| JournalError::Corrupt(format!("{what}: {} bytes", bytes.len())))
}

/// The most fjall's own write-ahead journal may hold before its memtables
/// are written out as tables (fjall's minimum).
const JOURNALING_BYTES: u64 = 64 << 20;

impl Journal {
    /// Open (or create) the journal in `dir`.
    pub fn open(dir: &Path, durability: Durability) -> Result<Journal, JournalError> {
        // fjall's journal (its write-ahead log) may grow to 512 MiB by
        // default before it makes the memtables it covers into tables: under
        // a steady walk that held ~1 GiB of RSS and disk, and a crash left
        // all of it to replay at the next start. 64 MiB, fjall's minimum,
        // bounds all three.
        let db = Database::builder(dir).max_journaling_size(JOURNALING_BYTES).open()?;
        // Manual journal persistence: a write only fills fjall's journal
        // buffer, and the committer's persist is what flushes (and syncs)
        // it, once for many writes.
        let options = || KeyspaceCreateOptions::default().manual_journal_persist(true);
        let records = db.keyspace("records", options)?;
        let snapshots = db.keyspace("snapshots", options)?;
        let streams = db.keyspace("streams", options)?;
        let meta = db.keyspace("meta", options)?;
        let mut ids = HashMap::new();
        let mut next_stream = 1;
        for kv in streams.iter() {
            let (name, id) = kv.into_inner()?;
            let id = u64_at(&id, 0, "stream id")?;
            let name = String::from_utf8(name.to_vec()).map_err(|_| JournalError::Corrupt("stream name".into()))?;
            next_stream = next_stream.max(id + 1);
            ids.insert(name, id);
        }
        // The next LSN follows the highest one stored anywhere (records, and
        // snapshots, which outlive the records they cover).
        // Keys are (stream, LSN) big-endian, so each stream's last key is
        // its highest LSN: one reverse seek per stream, not a scan.
        let mut last: Lsn = 0;
        for &id in ids.values() {
            if let Some(kv) = records.prefix(id.to_be_bytes()).next_back() {
                last = last.max(u64_at(&kv.key()?, 8, "record key")?);
            }
        }
        for kv in snapshots.iter() {
            last = last.max(u64_at(&kv.value()?, 0, "snapshot")?);
        }
        let shared = Arc::new(Shared {
            db,
            records,
            snapshots,
            streams,
            meta,
            durability,
            order: Mutex::new(Order {
                next_lsn: last + 1,
                next_ticket: 1,
                queue: Vec::new(),
                told: Vec::new(),
                idle: false,
                shutdown: false,
                ids,
                next_stream,
            }),
            work: Condvar::new(),
            sync: Mutex::new(SyncState { durable: last, durable_ticket: 0, failed: None }),
            synced: Condvar::new(),
            syncs: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            dropped_streams: AtomicU64::new(0),
            reclaim: Mutex::new(Some(false)),
            reclaim_wanted: Condvar::new(),
            reclaims: AtomicU64::new(0),
            #[cfg(test)]
            sync_delay_us: AtomicU64::new(0),
        });
        // Made before its threads, so that if the second cannot start, the
        // drop stops and joins the first.
        let mut journal = Journal { shared, committer: None, reclaimer: None };
        journal.committer = Some(journal.spawn("semmap-journal", Shared::commit_loop)?);
        journal.reclaimer = Some(journal.spawn("semmap-journal-reclaim", Shared::reclaim_loop)?);
        Ok(journal)
    }

    /// A named thread running `work` on the shared state.
    fn spawn(&self, name: &str, work: fn(&Shared)) -> Result<std::thread::JoinHandle<()>, JournalError> {
        let shared = self.shared.clone();
        std::thread::Builder::new()
            .name(name.into())
            .spawn(move || work(&shared))
            .map_err(|e| JournalError::Store(fjall::Error::Io(e)))
    }

    /// Give the space of dropped streams back now, on this thread (the
    /// journal does it by itself after large drops; see
    /// [`Journal::reclaim_count`]).
    pub fn reclaim(&self) -> Result<(), JournalError> {
        self.shared.reclaim_now()
    }

    /// How many reclaims have run (after large drops, or asked for).
    pub fn reclaim_count(&self) -> u64 {
        self.shared.reclaims.load(Ordering::Relaxed)
    }

    /// How many syncs (`persist` calls) this journal has made: with group
    /// commit, fewer than its appends under concurrency.
    pub fn sync_count(&self) -> u64 {
        self.shared.syncs.load(Ordering::Relaxed)
    }

    /// Bytes on disk (fjall's accounting: tables, blobs, journals).
    pub fn disk_space(&self) -> Result<u64, JournalError> {
        Ok(self.shared.db.disk_space()?)
    }

    /// Test hook: make every sync take `delay` longer (a slow disk).
    #[cfg(test)]
    fn set_sync_delay(&self, delay: std::time::Duration) {
        self.shared.sync_delay_us.store(delay.as_micros() as u64, Ordering::Relaxed);
    }

    fn check_name(stream: &str) -> Result<(), JournalError> {
        if stream.is_empty() || stream.len() > 1024 { Err(JournalError::BadStreamName(stream.len())) } else { Ok(()) }
    }

    fn poisoned(&self) -> Result<(), JournalError> {
        match &lock(&self.shared.sync).failed {
            Some(why) => Err(JournalError::Poisoned(why.clone())),
            None => Ok(()),
        }
    }

    /// Queue `op` (made under the order lock, with the stream ids and LSNs
    /// as they stand) and wait until the committer has made it durable.
    fn submit<T>(&self, make: impl FnOnce(&mut Order) -> (Option<Op>, T)) -> Result<T, JournalError> {
        self.poisoned()?;
        let s = &self.shared;
        let (ticket, out) = {
            let mut o = lock(&s.order);
            let (op, out) = make(&mut o);
            let Some(op) = op else { return Ok(out) };
            (Self::enqueue(s, &mut o, op), out)
        };
        let mut sync = lock(&s.sync);
        loop {
            if sync.durable_ticket >= ticket {
                return Ok(out);
            }
            if let Some(why) = &sync.failed {
                return Err(JournalError::Poisoned(why.clone()));
            }
            sync = s.synced.wait(sync).unwrap_or_else(|p| p.into_inner());
        }
    }

    /// Put `op` on the queue, waking the committer if it is idle; its ticket.
    fn enqueue(s: &Shared, o: &mut Order, op: Op) -> u64 {
        o.queue.push(op);
        let ticket = o.next_ticket;
        o.next_ticket += 1;
        if o.idle {
            o.idle = false;
            s.work.notify_one();
        }
        ticket
    }

    /// The stream's id, queuing its creation if `create` and it is new.
    fn stream_id(order: &mut Order, stream: &str, create: bool) -> Option<u64> {
        if let Some(&id) = order.ids.get(stream) {
            return Some(id);
        }
        if !create {
            return None;
        }
        let id = order.next_stream;
        order.next_stream += 1;
        order.ids.insert(stream.to_string(), id);
        order.queue.push(Op::Stream { name: stream.to_string(), id });
        order.next_ticket += 1;
        Some(id)
    }
}

impl Shared {
    /// The committer: take everything queued, write it into fjall as one
    /// batch, make it durable with one persist, tell the waiters; repeat.
    /// Writes that are queued while a persist runs make the next batch, so
    /// under load one sync serves many records — and no caller ever holds
    /// fjall's journal lock, which fjall keeps for the whole `fdatasync`.
    fn commit_loop(&self) {
        loop {
            let (ops, told, ticket, lsn) = {
                let mut o = lock(&self.order);
                while o.queue.is_empty() {
                    if o.shutdown {
                        return;
                    }
                    o.idle = true;
                    o = self.work.wait(o).unwrap_or_else(|p| p.into_inner());
                }
                (std::mem::take(&mut o.queue), std::mem::take(&mut o.told), o.next_ticket - 1, o.next_lsn - 1)
            };
            if let Some(why) = lock(&self.sync).failed.clone() {
                // Nothing more is written after a failure; the waiters
                // already know, and whoever is to be told is told now.
                for (_, done) in told {
                    done(Err(JournalError::Poisoned(why.clone())));
                }
                continue;
            }
            let result = self.write(ops).and_then(|()| {
                #[cfg(test)]
                std::thread::sleep(std::time::Duration::from_micros(self.sync_delay_us.load(Ordering::Relaxed)));
                self.syncs.fetch_add(1, Ordering::Relaxed);
                self.db.persist(self.durability.mode()).map_err(JournalError::from)
            });
            let failed = {
                let mut s = lock(&self.sync);
                match result {
                    Ok(()) => {
                        s.durable = s.durable.max(lsn);
                        s.durable_ticket = ticket;
                    }
                    Err(e) => s.failed = Some(e.to_string()),
                }
                self.synced.notify_all();
                s.failed.clone()
            };
            let ok = failed.is_none();
            for (lsn, done) in told {
                done(match &failed {
                    None => Ok(lsn),
                    Some(why) => Err(JournalError::Poisoned(why.clone())),
                });
            }
            if ok && self.reclaim_due() {
                let mut r = lock(&self.reclaim);
                if *r == Some(false) {
                    *r = Some(true);
                    self.reclaim_wanted.notify_one();
                }
            }
        }
    }

    /// Whether drops since the last reclaim are large enough for another.
    fn reclaim_due(&self) -> bool {
        let dropped = self.dropped.load(Ordering::Relaxed);
        if dropped >= RECLAIM_MIN_RECORDS && dropped * 4 >= self.records.approximate_len() as u64 {
            return true;
        }
        let streams = self.dropped_streams.load(Ordering::Relaxed);
        streams >= RECLAIM_MIN_STREAMS && streams * 3 >= lock(&self.order).ids.len() as u64
    }

    /// The reclaimer: after large drops, give their space back (see
    /// [`Shared::reclaim_now`]), off the committer's thread, so steps go on
    /// meanwhile.
    fn reclaim_loop(&self) {
        loop {
            {
                let mut r = lock(&self.reclaim);
                loop {
                    match *r {
                        None => return,
                        Some(true) => break,
                        Some(false) => r = self.reclaim_wanted.wait(r).unwrap_or_else(|p| p.into_inner()),
                    }
                }
                *r = Some(false);
            }
            if let Err(e) = self.reclaim_now() {
                // Nothing is lost: the space stays used until the next try.
                tracing::warn!(error = %e, "reclaiming the step log's dropped streams failed");
            }
        }
    }

    /// A dropped stream's records are tombstoned, and fjall frees their
    /// bytes only when a compaction meets both: its write-ahead journal
    /// (up to 64 MiB) holds them until the memtables it covers are written
    /// out, and a table keeps them until it is compacted with the
    /// tombstones' level. A small log never reaches fjall's own compaction
    /// thresholds, so the space would stay taken indefinitely. Here: write
    /// every memtable out (so the journal files go), then compact each
    /// keyspace into its last level, where tombstones and what they cover
    /// vanish. (`rotate_memtable` and `major_compact` are fjall 3.1's
    /// hidden API; Cargo.lock pins the version.) Costs one rewrite of the
    /// live records, so it runs only after drops of at least a quarter of
    /// them.
    fn reclaim_now(&self) -> Result<(), JournalError> {
        self.dropped.store(0, Ordering::Relaxed);
        self.dropped_streams.store(0, Ordering::Relaxed);
        for k in [&self.records, &self.snapshots, &self.streams] {
            if !self.write_out(k)? {
                return Ok(());
            }
        }
        for k in [&self.records, &self.snapshots, &self.streams] {
            k.major_compact()?;
        }
        // The tables compacted away are deleted when fjall next collects
        // old versions of its manifests, which it does when a memtable is
        // written out, up to the oldest read it saw still open the time
        // before: write one out twice (the count of reclaims, kept for
        // nothing else).
        let n = self.reclaims.load(Ordering::Relaxed) + 1;
        for _ in 0..2 {
            self.meta.insert("reclaims", n.to_be_bytes())?;
            if !self.write_out(&self.meta)? {
                return Ok(());
            }
        }
        self.reclaims.store(n, Ordering::Relaxed);
        Ok(())
    }

    /// Write a keyspace's memtable out as a table and wait (bounded) for
    /// fjall's flush worker to finish it; `false` if the journal is closing
    /// or the flush did not finish in 30 s (a failing disk: the reclaim is
    /// given up). fjall's own `rotate_memtable_and_wait` waits without
    /// bound, and once hung a hub's shutdown here.
    fn write_out(&self, k: &Keyspace) -> Result<bool, JournalError> {
        k.rotate_memtable()?;
        let started = std::time::Instant::now();
        while k.sealed_memtable_count() > 0 {
            if lock(&self.reclaim).is_none() || started.elapsed() > std::time::Duration::from_secs(30) {
                tracing::warn!("reclaiming the step log's dropped streams was given up: a flush did not finish");
                return Ok(false);
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        Ok(true)
    }

    /// Write `ops` into fjall in order: consecutive records and stream names
    /// as one batch; a snapshot or a drop, which reads the records it
    /// covers, after everything before it is in.
    fn write(&self, ops: Vec<Op>) -> Result<(), JournalError> {
        let mut batch = self.db.batch();
        let mut pending = 0usize;
        for op in ops {
            match op {
                Op::Stream { name, id } => {
                    batch.insert(&self.streams, name.into_bytes(), id.to_be_bytes());
                    pending += 1;
                }
                Op::Record { id, lsn, bytes } => {
                    batch.insert(&self.records, record_key(id, lsn), bytes);
                    pending += 1;
                }
                Op::Snapshot { id, upto, value } => {
                    if pending > 0 {
                        std::mem::replace(&mut batch, self.db.batch()).commit()?;
                        pending = 0;
                    }
                    // One atomic batch: the new snapshot and the removal of
                    // the records it covers, so recovery never sees one
                    // without the other.
                    let mut b = self.db.batch();
                    b.insert(&self.snapshots, id.to_be_bytes(), value);
                    for kv in self.records.range(record_key(id, 0)..=record_key(id, upto)) {
                        b.remove(&self.records, kv.key()?);
                    }
                    b.commit()?;
                }
                Op::Drop { id, name } => {
                    if pending > 0 {
                        std::mem::replace(&mut batch, self.db.batch()).commit()?;
                        pending = 0;
                    }
                    let mut b = self.db.batch();
                    let mut removed = 0;
                    for kv in self.records.prefix(id.to_be_bytes()) {
                        b.remove(&self.records, kv.key()?);
                        removed += 1;
                    }
                    self.dropped.fetch_add(removed, Ordering::Relaxed);
                    self.dropped_streams.fetch_add(1, Ordering::Relaxed);
                    b.remove(&self.snapshots, id.to_be_bytes());
                    b.remove(&self.streams, name.into_bytes());
                    b.commit()?;
                }
            }
        }
        if pending > 0 {
            batch.commit()?;
        }
        Ok(())
    }
}

impl Drop for Journal {
    fn drop(&mut self) {
        // The committer finishes what is queued (every caller of a queued
        // write is still waiting for it) and stops.
        lock(&self.shared.order).shutdown = true;
        self.shared.work.notify_one();
        if let Some(t) = self.committer.take() {
            let _ = t.join();
        }
        *lock(&self.shared.reclaim) = None;
        self.shared.reclaim_wanted.notify_one();
        if let Some(t) = self.reclaimer.take() {
            let _ = t.join();
        }
    }
}

impl StepLog for Journal {
    fn append_then(&self, stream: &str, record: Vec<u8>, done: Done) {
        if let Err(e) = Self::check_name(stream).and_then(|()| self.poisoned()) {
            return done(Err(e));
        }
        let s = &self.shared;
        let mut o = lock(&s.order);
        let id = Self::stream_id(&mut o, stream, true).expect("created");
        let lsn = o.next_lsn;
        o.next_lsn += 1;
        o.told.push((lsn, done));
        Self::enqueue(s, &mut o, Op::Record { id, lsn, bytes: record });
    }

    fn append(&self, stream: &str, record: &[u8]) -> Result<Lsn, JournalError> {
        Self::check_name(stream)?;
        self.submit(|o| {
            let id = Self::stream_id(o, stream, true).expect("created");
            let lsn = o.next_lsn;
            o.next_lsn += 1;
            (Some(Op::Record { id, lsn, bytes: record.to_vec() }), lsn)
        })
    }

    fn snapshot(&self, stream: &str, upto: Lsn, state: &[u8]) -> Result<(), JournalError> {
        Self::check_name(stream)?;
        self.submit(|o| {
            let id = Self::stream_id(o, stream, true).expect("created");
            let mut value = Vec::with_capacity(8 + state.len());
            value.extend_from_slice(&upto.to_be_bytes());
            value.extend_from_slice(state);
            (Some(Op::Snapshot { id, upto, value }), ())
        })
    }

    fn drop_stream(&self, stream: &str) -> Result<(), JournalError> {
        Self::check_name(stream)?;
        self.submit(|o| {
            let Some(id) = Self::stream_id(o, stream, false) else { return (None, ()) };
            // A stream made again under the same name is a new stream.
            o.ids.remove(stream);
            (Some(Op::Drop { id, name: stream.to_string() }), ())
        })
    }

    fn heads(&self) -> Result<Vec<Recovered>, JournalError> {
        let s = &self.shared;
        let ids: Vec<(String, u64)> = {
            let o = lock(&s.order);
            let mut v: Vec<(String, u64)> = o.ids.iter().map(|(n, &i)| (n.clone(), i)).collect();
            v.sort();
            v
        };
        let mut out = Vec::with_capacity(ids.len());
        for (stream, id) in ids {
            let snapshot = match s.snapshots.get(id.to_be_bytes())? {
                Some(v) => Some((u64_at(&v, 0, "snapshot")?, v[8..].to_vec())),
                None => None,
            };
            out.push(Recovered { stream, snapshot, tail: Vec::new() });
        }
        Ok(out)
    }

    fn tail(&self, stream: &str, after: Lsn) -> Result<Vec<(Lsn, Vec<u8>)>, JournalError> {
        let s = &self.shared;
        let Some(id) = lock(&s.order).ids.get(stream).copied() else { return Ok(Vec::new()) };
        // Keys are (stream, LSN) big-endian: the tail is one range.
        let mut tail = Vec::new();
        for kv in s.records.range(record_key(id, after.saturating_add(1))..=record_key(id, Lsn::MAX)) {
            let (k, v) = kv.into_inner()?;
            tail.push((u64_at(&k, 8, "record key")?, v.to_vec()));
        }
        Ok(tail)
    }

    fn durable_lsn(&self) -> Lsn {
        lock(&self.shared.sync).durable
    }

    fn fault(&self) -> Option<String> {
        lock(&self.shared.sync).failed.clone()
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Barrier;
    use std::time::Duration;

    use super::*;

    fn open(dir: &Path) -> Journal {
        Journal::open(dir, Durability::Fsync).unwrap()
    }

    #[test]
    fn records_survive_a_reopen_in_order_per_stream() {
        let dir = tempfile::tempdir().unwrap();
        {
            let j = open(dir.path());
            assert_eq!(j.append("a", b"a1").unwrap(), 1);
            assert_eq!(j.append("b", b"b1").unwrap(), 2);
            assert_eq!(j.append("a", b"a2").unwrap(), 3);
            assert_eq!(j.durable_lsn(), 3);
        }
        let j = open(dir.path());
        let r = j.recover().unwrap();
        assert_eq!(r.len(), 2);
        assert_eq!(r[0].stream, "a");
        assert_eq!(r[0].tail, vec![(1, b"a1".to_vec()), (3, b"a2".to_vec())]);
        assert_eq!(r[1].tail, vec![(2, b"b1".to_vec())]);
        // Numbering goes on after the highest stored LSN.
        assert_eq!(j.append("b", b"b2").unwrap(), 4);
    }

    #[test]
    fn a_snapshot_replaces_the_records_it_covers() {
        let dir = tempfile::tempdir().unwrap();
        {
            let j = open(dir.path());
            for i in 1..=5u8 {
                j.append("s", &[i]).unwrap();
            }
            j.snapshot("s", 3, b"state@3").unwrap();
            let r = j.recover().unwrap();
            assert_eq!(r[0].snapshot, Some((3, b"state@3".to_vec())));
            assert_eq!(r[0].tail, vec![(4, vec![4]), (5, vec![5])]);
        }
        let j = open(dir.path());
        let r = j.recover().unwrap();
        assert_eq!(r[0].snapshot, Some((3, b"state@3".to_vec())));
        assert_eq!(r[0].tail.iter().map(|(l, _)| *l).collect::<Vec<_>>(), vec![4, 5]);
        // A snapshot of everything leaves an empty tail, and LSNs still go on.
        j.snapshot("s", 5, b"state@5").unwrap();
        drop(j);
        let j = open(dir.path());
        assert_eq!(j.recover().unwrap()[0].tail, vec![]);
        assert_eq!(j.append("s", b"x").unwrap(), 6);
    }

    #[test]
    fn heads_carry_snapshots_and_tails_are_read_per_stream() {
        let dir = tempfile::tempdir().unwrap();
        let j = open(dir.path());
        for i in 1..=4u8 {
            j.append("s", &[i]).unwrap();
        }
        j.append("t", b"t").unwrap();
        j.snapshot("s", 2, b"state@2").unwrap();
        let heads = j.heads().unwrap();
        assert_eq!(
            heads.iter().map(|h| (h.stream.as_str(), h.tail.len())).collect::<Vec<_>>(),
            vec![("s", 0), ("t", 0)]
        );
        assert_eq!(heads[0].snapshot, Some((2, b"state@2".to_vec())));
        assert_eq!(j.tail("s", 2).unwrap(), vec![(3, vec![3]), (4, vec![4])]);
        assert_eq!(j.tail("s", 3).unwrap(), vec![(4, vec![4])]);
        assert_eq!(j.tail("t", 0).unwrap(), vec![(5, b"t".to_vec())]);
        assert_eq!(j.tail("nobody", 0).unwrap(), vec![]);
        // recover() is heads with their tails.
        let all = j.recover().unwrap();
        assert_eq!(all[0].tail, j.tail("s", 2).unwrap());
        assert_eq!(all[1].tail, j.tail("t", 0).unwrap());
    }

    #[test]
    fn a_dropped_stream_is_gone_and_its_name_starts_afresh() {
        let dir = tempfile::tempdir().unwrap();
        {
            let j = open(dir.path());
            j.append("gone", b"1").unwrap();
            j.snapshot("gone", 1, b"s").unwrap();
            j.append("gone", b"2").unwrap();
            j.append("kept", b"k").unwrap();
            j.drop_stream("gone").unwrap();
            j.drop_stream("never-there").unwrap();
        }
        let j = open(dir.path());
        let r = j.recover().unwrap();
        assert_eq!(r.iter().map(|s| s.stream.as_str()).collect::<Vec<_>>(), vec!["kept"]);
        j.append("gone", b"new").unwrap();
        let r = j.recover().unwrap();
        let gone = r.iter().find(|s| s.stream == "gone").unwrap();
        assert_eq!((gone.snapshot.clone(), gone.tail.len()), (None, 1));
    }

    #[test]
    fn dropping_most_of_the_log_gives_its_space_back() {
        let dir = tempfile::tempdir().unwrap();
        // Allocated blocks of the tables: fjall's write-ahead journal
        // (`*.jnl`, preallocated) keeps its bytes until it has 64 MB and is
        // rotated, whatever is dropped; that is its bound, not reclaimed here.
        fn disk(p: &Path) -> u64 {
            use std::os::unix::fs::MetadataExt;
            std::fs::read_dir(p)
                .unwrap()
                .map(|e| {
                    let e = e.unwrap();
                    let m = e.metadata().unwrap();
                    if m.is_dir() {
                        disk(&e.path())
                    } else if e.path().extension().is_some_and(|x| x == "jnl") {
                        0
                    } else {
                        m.blocks() * 512
                    }
                })
                .sum()
        }
        let j = open(dir.path());
        let empty = disk(dir.path());
        let record = [7u8; 400];
        for i in 0..5_000 {
            j.append(if i % 10 == 0 { "kept" } else { "gone" }, &record).unwrap();
        }
        // Written out as tables (as 64 MiB of journal, or fjall's memtable
        // limit, would do by themselves).
        for k in [&j.shared.records, &j.shared.streams] {
            assert!(j.shared.write_out(k).unwrap());
        }
        let full = disk(dir.path());
        assert!(full > empty + 100_000, "5,000 records of 400 B take {full} B in tables (empty: {empty} B)");
        j.drop_stream("gone").unwrap();
        // The drop (4,500 of 5,000 records) sets off a reclaim by itself.
        let t = std::time::Instant::now();
        while j.reclaim_count() == 0 {
            assert!(t.elapsed() < Duration::from_secs(30), "no reclaim after a drop of 90% of the log");
            std::thread::sleep(Duration::from_millis(10));
        }
        let after = disk(dir.path());
        assert!(
            after < empty + (full - empty) / 4,
            "after the drop and reclaim: {after} B (full: {full}, empty: {empty})"
        );
        // What was kept is intact, and writing goes on.
        assert_eq!(j.tail("kept", 0).unwrap().len(), 500);
        j.append("kept", b"more").unwrap();
        drop(j);
        let j = open(dir.path());
        assert_eq!(
            j.recover().unwrap().iter().map(|r| (r.stream.clone(), r.tail.len())).collect::<Vec<_>>(),
            vec![("kept".to_string(), 501)]
        );
    }

    #[test]
    fn dropping_many_small_streams_sets_off_a_reclaim() {
        let dir = tempfile::tempdir().unwrap();
        let j = open(dir.path());
        for k in 0..20 {
            j.append(&format!("s{k}"), b"x").unwrap();
        }
        for k in 0..15 {
            j.drop_stream(&format!("s{k}")).unwrap();
        }
        assert!(!j.shared.reclaim_due(), "15 streams of one record each are below both thresholds");
        j.drop_stream("s15").unwrap();
        let t = std::time::Instant::now();
        while j.reclaim_count() == 0 {
            assert!(t.elapsed() < Duration::from_secs(30), "no reclaim after 16 of 20 streams were dropped");
            std::thread::sleep(Duration::from_millis(10));
        }
        assert_eq!(j.recover().unwrap().len(), 4);
    }

    #[test]
    fn concurrent_appends_share_syncs() {
        let dir = tempfile::tempdir().unwrap();
        let j = open(dir.path());
        // A slow disk: each sync takes 20 ms, so appends that arrive during
        // one wait for the next and are covered by it.
        j.set_sync_delay(Duration::from_millis(20));
        let j = Arc::new(j);
        let threads = 16;
        let barrier = Arc::new(Barrier::new(threads));
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let (j, barrier) = (j.clone(), barrier.clone());
                std::thread::spawn(move || {
                    barrier.wait();
                    (0..4).map(|i| j.append(&format!("s{t}"), &[i]).unwrap()).collect::<Vec<_>>()
                })
            })
            .collect();
        let mut lsns: Vec<Lsn> = handles.into_iter().flat_map(|h| h.join().unwrap()).collect();
        lsns.sort();
        assert_eq!(lsns, (1..=64).collect::<Vec<_>>(), "every append has its own LSN");
        let syncs = j.sync_count();
        assert!(syncs <= 16, "64 appends from 16 threads took {syncs} syncs");
        assert_eq!(j.durable_lsn(), 64);
        assert_eq!(j.recover().unwrap().iter().map(|r| r.tail.len()).sum::<usize>(), 64);
    }

    #[test]
    fn one_writer_syncs_every_record() {
        let dir = tempfile::tempdir().unwrap();
        let j = open(dir.path());
        for i in 0..10u8 {
            j.append("one", &[i]).unwrap();
        }
        assert_eq!(j.sync_count(), 10);
    }

    /// The child of `acknowledged_appends_survive_a_killed_process`: appends
    /// to the journal in `SEMMAP_JOURNAL_CHILD` and prints each
    /// acknowledged LSN, until it is killed. Does nothing in a normal run.
    #[test]
    fn child_appender() {
        let Some(dir) = std::env::var_os("SEMMAP_JOURNAL_CHILD") else { return };
        let durability = std::env::var("SEMMAP_JOURNAL_DURABILITY").unwrap().parse().unwrap();
        let j = Journal::open(Path::new(&dir), durability).unwrap();
        use std::io::Write;
        let mut out = std::io::stdout().lock();
        for i in 0u64.. {
            let lsn = j.append(&format!("s{}", i % 3), &i.to_be_bytes()).unwrap();
            writeln!(out, "acked {lsn}").unwrap();
            out.flush().unwrap();
        }
    }

    /// SIGKILL a process that is appending: every LSN it acknowledged is
    /// there after reopening, with each durability (`os` promises exactly
    /// this much).
    #[test]
    fn acknowledged_appends_survive_a_killed_process() {
        use std::io::BufRead;
        for durability in ["os", "fsync"] {
            let dir = tempfile::tempdir().unwrap();
            let mut child = std::process::Command::new(std::env::current_exe().unwrap())
                .args(["--exact", "tests::child_appender", "--nocapture", "--test-threads", "1"])
                .env("SEMMAP_JOURNAL_CHILD", dir.path())
                .env("SEMMAP_JOURNAL_DURABILITY", durability)
                .stdout(std::process::Stdio::piped())
                .spawn()
                .unwrap();
            let mut acked = Vec::new();
            for line in std::io::BufReader::new(child.stdout.take().unwrap()).lines() {
                let line = line.unwrap();
                if let Some(lsn) = line.strip_prefix("acked ") {
                    acked.push(lsn.parse::<Lsn>().unwrap());
                    if acked.len() == 300 {
                        child.kill().unwrap();
                        break;
                    }
                }
            }
            child.wait().unwrap();
            let j = open(dir.path());
            let found: std::collections::BTreeSet<Lsn> =
                j.recover().unwrap().into_iter().flat_map(|r| r.tail.into_iter().map(|(l, _)| l)).collect();
            let lost: Vec<&Lsn> = acked.iter().filter(|l| !found.contains(l)).collect();
            assert!(lost.is_empty(), "{durability}: acknowledged and lost: {lost:?}");
            // And numbering goes on past everything the child wrote.
            assert!(j.append("after", b"x").unwrap() > *acked.last().unwrap());
        }
    }

    #[test]
    fn durability_names_parse_and_bad_ones_are_named() {
        assert_eq!("fsync".parse::<Durability>().unwrap(), Durability::Fsync);
        assert_eq!("os".parse::<Durability>().unwrap(), Durability::Os);
        let e = "always".parse::<Durability>().unwrap_err();
        assert!(e.contains("\"always\"") && e.contains("fsync, os"), "{e}");
    }

    #[test]
    fn stream_names_are_bounded() {
        let dir = tempfile::tempdir().unwrap();
        let j = open(dir.path());
        assert!(matches!(j.append("", b"x"), Err(JournalError::BadStreamName(0))));
        assert!(matches!(j.append(&"x".repeat(1025), b"x"), Err(JournalError::BadStreamName(1025))));
        assert_eq!(j.recover().unwrap(), vec![]);
    }
}

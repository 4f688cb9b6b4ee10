//! semmap's step log on NATS JetStream: the [`StepLog`] many localizer
//! processes share, so that any of them can serve any session and a
//! session that moves (its localizer died, the router rebalanced) is
//! reloaded, never forked.
//!
//! **Layout.** One JetStream stream per partition of tenants (this version:
//! one partition, `p0`), replicated (`num_replicas`, 3 in production);
//! each session's records on its own subject `semmap.<partition>.r.<hex of
//! the session key>`, so the stream's sequence numbers are the LSNs and a
//! session's records are read with a subject filter. Snapshots go into a
//! JetStream object store (`semmap-<partition>-snapshots`, one object per
//! session), because a snapshot outgrows a message (≈ 170 B per place).
//!
//! **One writer per session, by the log itself.** Every record is
//! published with `Nats-Expected-Last-Subject-Sequence`: the sequence of
//! the session's last record as this process read or wrote it. If another
//! process has appended since, JetStream refuses the publish (error 10071)
//! and nothing is written: the append is [`JournalError::Fenced`] and the
//! caller reloads the session before it tries again. So two localizers
//! serving one session at once interleave whole steps and never fork it.
//!
//! **Whole or absent.** Every record also carries `Nats-Msg-Id`, derived
//! from the session's hash chain (below) and so from its position and
//! content: a publish retried after a lost acknowledgement is deduplicated
//! by the server (same position, same bytes), never stored twice.
//!
//! **A hash chain per session.** Record *n* carries the header
//! `Semmap-Chain: hex(hₙ)` with hₙ = SHA-256(hₙ₋₁ ‖ record), h₀ =
//! SHA-256("semmap-chain\0" ‖ session key), and each snapshot stores the
//! chain value of the record it covers. Reading a tail checks every link:
//! a lost, reordered, replaced or bit-flipped record is
//! [`JournalError::Corrupt`], never replayed into a different map.
//!
//! **Durability** is JetStream's: an append is acknowledged once a quorum
//! of the stream's replicas has it; with `jetstream { sync_interval:
//! always }` in every server's configuration (required, see
//! docs/cluster.md) each of them has fsync'd it first.

#![warn(missing_docs)]

use std::collections::HashMap;
use std::future::Future;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use async_nats::jetstream::{
    self,
    context::{PublishError, PublishErrorKind},
    message::PublishMessage,
    object_store, stream,
};
use futures_util::StreamExt;
use semmap_journal::{Done, JournalError, Lsn, Recovered, StepLog};
use sha2::{Digest, Sha256};
use tokio::io::AsyncReadExt;

/// The header that carries a record's link of its session's hash chain.
pub const CHAIN_HEADER: &str = "Semmap-Chain";

/// Where the cluster is and how the log is laid out in it.
#[derive(Clone, Debug)]
pub struct ClusterConfig {
    /// The NATS servers (`nats://host:port`), any of which the client may
    /// use.
    pub servers: Vec<String>,
    /// The partition this process serves (`p0`): names the stream, its
    /// subjects and the snapshot store.
    pub partition: String,
    /// Replicas of the stream and the snapshot store when this process
    /// creates them (3 in production; at most the cluster's size).
    pub replicas: usize,
    /// How long a request to the cluster may take before it counts as
    /// unavailable.
    pub timeout: Duration,
}

impl ClusterConfig {
    /// The servers of a `--cluster` argument: URLs separated by commas.
    pub fn from_urls(urls: &str) -> ClusterConfig {
        ClusterConfig {
            servers: urls.split(',').map(|u| u.trim().to_string()).filter(|u| !u.is_empty()).collect(),
            partition: "p0".into(),
            replicas: 3,
            timeout: Duration::from_secs(5),
        }
    }
}

/// What this process knows of one session's subject: where its last
/// record is and the chain value there.
#[derive(Clone, Copy, Debug)]
struct Head {
    last: Lsn,
    chain: [u8; 32],
}

/// The step log on a NATS JetStream cluster.
pub struct NatsLog {
    /// `None` only while dropping (see `Drop`).
    runtime: Option<tokio::runtime::Runtime>,
    js: jetstream::Context,
    stream: stream::Stream,
    snapshots: object_store::ObjectStore,
    prefix: String,
    heads: Arc<Mutex<HashMap<String, Head>>>,
    durable: Arc<AtomicU64>,
    timeout: Duration,
}

fn unavailable(what: &str, e: impl std::fmt::Display) -> JournalError {
    JournalError::Unavailable(format!("{what}: {e}"))
}

/// The chain's start for `stream`: h₀ = SHA-256("semmap-chain\0" ‖ name).
pub fn chain_start(stream: &str) -> [u8; 32] {
    let mut h = Sha256::new();
    h.update(b"semmap-chain\0");
    h.update(stream.as_bytes());
    h.finalize().into()
}

/// The next link: hₙ = SHA-256(hₙ₋₁ ‖ record).
pub fn chain_next(prev: &[u8; 32], record: &[u8]) -> [u8; 32] {
    let mut h = Sha256::new();
    h.update(prev);
    h.update(record);
    h.finalize().into()
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(s: &str) -> Option<Vec<u8>> {
    if !s.len().is_multiple_of(2) {
        return None;
    }
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(s.get(i..i + 2)?, 16).ok()).collect()
}

fn chain_of(hex_value: &str) -> Option<[u8; 32]> {
    unhex(hex_value)?.try_into().ok()
}

/// A snapshot object: the LSN it covers (8 bytes, little-endian), the chain
/// value there (32 bytes), then the state.
fn snapshot_object(upto: Lsn, chain: &[u8; 32], state: &[u8]) -> Vec<u8> {
    let mut v = Vec::with_capacity(40 + state.len());
    v.extend_from_slice(&upto.to_le_bytes());
    v.extend_from_slice(chain);
    v.extend_from_slice(state);
    v
}

fn parse_snapshot(name: &str, bytes: &[u8]) -> Result<(Lsn, [u8; 32], Vec<u8>), JournalError> {
    if bytes.len() < 40 {
        return Err(JournalError::Corrupt(format!(
            "snapshot of {name:?}: {} bytes, fewer than its header",
            bytes.len()
        )));
    }
    let upto = Lsn::from_le_bytes(bytes[..8].try_into().expect("8 bytes"));
    let chain: [u8; 32] = bytes[8..40].try_into().expect("32 bytes");
    Ok((upto, chain, bytes[40..].to_vec()))
}

impl NatsLog {
    /// Connect to the cluster and make (or find) the partition's stream and
    /// snapshot store.
    pub fn connect(config: &ClusterConfig) -> Result<NatsLog, JournalError> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("semmap-nats")
            .enable_all()
            .build()
            .map_err(|e| unavailable("starting the NATS client's runtime", e))?;
        let timeout = config.timeout;
        let servers: Vec<async_nats::ServerAddr> = config
            .servers
            .iter()
            .map(|u| {
                u.parse().map_err(|e| JournalError::Unavailable(format!("--cluster: {u:?} is not a NATS URL: {e}")))
            })
            .collect::<Result<_, _>>()?;
        if servers.is_empty() {
            return Err(JournalError::Unavailable("--cluster names no NATS server".into()));
        }
        let partition = config.partition.clone();
        let replicas = config.replicas;
        let (js, stream, snapshots) = runtime.block_on(async move {
            let client = tokio::time::timeout(
                timeout,
                async_nats::ConnectOptions::new().request_timeout(Some(timeout)).connect(servers),
            )
            .await
            .map_err(|_| unavailable("connecting to the NATS cluster", "timed out"))?
            .map_err(|e| unavailable("connecting to the NATS cluster", e))?;
            let mut js = jetstream::new(client);
            js.set_timeout(timeout);
            let name = format!("SEMMAP_{}", partition.to_uppercase());
            let stream_config = stream::Config {
                name: name.clone(),
                subjects: vec![format!("semmap.{partition}.r.>")],
                num_replicas: replicas,
                storage: stream::StorageType::File,
                // Deduplication of retried publishes for two minutes.
                duplicate_window: Duration::from_secs(120),
                allow_direct: true,
                ..Default::default()
            };
            // A cluster that is still forming (electing its meta leader,
            // placing the stream's replicas: seconds on a loaded machine,
            // where a test run's localizer once gave up after one 5 s try)
            // is waited for, up to STARTUP.
            let started = std::time::Instant::now();
            let deadline = timeout.max(STARTUP);
            let stream = loop {
                match js.get_or_create_stream(stream_config.clone()).await {
                    Ok(s) => break s,
                    Err(e) if started.elapsed() < deadline => {
                        tracing::warn!(error = %e, "the step log's stream is not ready yet; trying again");
                        tokio::time::sleep(Duration::from_millis(250)).await;
                    }
                    Err(e) => return Err(unavailable("creating the step log's stream", e)),
                }
            };
            let bucket = format!("semmap-{partition}-snapshots");
            let snapshots = loop {
                let made = match js.get_object_store(&bucket).await {
                    Ok(s) => Ok(s),
                    Err(_) => js
                        .create_object_store(object_store::Config {
                            bucket: bucket.clone(),
                            num_replicas: replicas,
                            storage: stream::StorageType::File,
                            ..Default::default()
                        })
                        .await
                        .map_err(|e| e.to_string()),
                };
                match made {
                    Ok(s) => break s,
                    Err(e) if started.elapsed() < deadline => {
                        tracing::warn!(error = %e, "the snapshot store is not ready yet; trying again");
                        tokio::time::sleep(Duration::from_millis(250)).await;
                    }
                    Err(e) => return Err(unavailable("creating the snapshot store", e)),
                }
            };
            Ok::<_, JournalError>((js, stream, snapshots))
        })?;
        Ok(NatsLog {
            runtime: Some(runtime),
            js,
            stream,
            snapshots,
            prefix: format!("semmap.{}.r.", config.partition),
            heads: Arc::new(Mutex::new(HashMap::new())),
            durable: Arc::new(AtomicU64::new(0)),
            timeout,
        })
    }

    fn rt(&self) -> &tokio::runtime::Runtime {
        self.runtime.as_ref().expect("the runtime lives as long as the log")
    }

    fn subject(&self, stream: &str) -> String {
        format!("{}{}", self.prefix, hex(stream.as_bytes()))
    }

    /// Run `f` on the client's runtime and wait for it here (callers are
    /// the hub's threads, which may block; never this runtime's own).
    fn wait<T: Send + 'static>(
        &self,
        f: impl Future<Output = Result<T, JournalError>> + Send + 'static,
    ) -> Result<T, JournalError> {
        let (tx, rx) = std::sync::mpsc::channel();
        self.rt().spawn(async move {
            let _ = tx.send(f.await);
        });
        rx.recv().unwrap_or_else(|_| Err(JournalError::Unavailable("the NATS client stopped".into())))
    }

    fn forget(&self, stream: &str) {
        self.heads.lock().unwrap_or_else(|p| p.into_inner()).remove(stream);
    }

    /// Where `stream`'s subject ends, read from the cluster: the last
    /// record's sequence and chain value, or the snapshot's when it has no
    /// record after it (or the chain's start for a new stream).
    async fn read_head(
        stream_handle: stream::Stream,
        snapshots: object_store::ObjectStore,
        subject: String,
        name: String,
        timeout: Duration,
    ) -> Result<Head, JournalError> {
        let last = patiently(timeout, "reading a session's last record", || async {
            match stream_handle.get_last_raw_message_by_subject(&subject).await {
                Ok(m) => Ok(Some(m)),
                Err(e) if e.kind() == jetstream::stream::LastRawMessageErrorKind::NoMessageFound => Ok(None),
                Err(e) => Err(unavailable("reading a session's last record", e)),
            }
        })
        .await?;
        match last {
            Some(m) => {
                let chain = m.headers.get(CHAIN_HEADER).and_then(|v| chain_of(v.as_str())).ok_or_else(|| {
                    JournalError::Corrupt(format!("record {} of {name:?} has no chain header", m.sequence))
                })?;
                Ok(Head { last: m.sequence, chain })
            }
            None => match read_snapshot(&snapshots, &name, timeout).await? {
                Some((upto, chain, _)) => Ok(Head { last: upto, chain }),
                None => Ok(Head { last: 0, chain: chain_start(&name) }),
            },
        }
    }
}

impl Drop for NatsLog {
    /// The hub may be dropped on an async thread (the server's runtime),
    /// where dropping a runtime that waits for its tasks panics: the
    /// client's tasks are abandoned instead (what was acknowledged is in
    /// the cluster; what was not has an unknown outcome either way).
    fn drop(&mut self) {
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_background();
        }
    }
}

/// The longest one try of a request may take before it is sent again
/// (within the log's timeout). A request to a stream leader that has just
/// died is never answered: waiting the whole timeout for it, then again for
/// the next request, made a leader loss cost walkers 10 s where the
/// election takes 2-3; tried again each second, the first try after the
/// election is answered.
const ATTEMPT: Duration = Duration::from_secs(1);

/// How long a localizer starting waits for the cluster to have its stream
/// and snapshot store (at least the log's timeout).
const STARTUP: Duration = Duration::from_secs(30);

/// `attempt()` until it is answered, each try cut after [`ATTEMPT`] and a
/// try refused as unavailable made again, until `timeout` has passed; the
/// last try's outcome (or a time-out naming `what`). For reads, which may
/// be sent any number of times.
async fn patiently<T, E, Fut>(
    timeout: Duration,
    what: &str,
    mut attempt: impl FnMut() -> Fut,
) -> Result<T, JournalError>
where
    Fut: Future<Output = Result<T, E>>,
    E: Into<JournalError>,
{
    let started = std::time::Instant::now();
    loop {
        let left = timeout.saturating_sub(started.elapsed());
        match tokio::time::timeout(ATTEMPT.min(left), attempt()).await {
            Ok(Ok(answer)) => return Ok(answer),
            // Refused for now (no responders, a request timed out inside
            // the client): asked again while there is time.
            Ok(Err(e)) => match e.into() {
                JournalError::Unavailable(_) if started.elapsed() < timeout => {
                    tokio::time::sleep(Duration::from_millis(20)).await;
                }
                e => return Err(e),
            },
            Err(_) if started.elapsed() < timeout => {}
            Err(_) => return Err(unavailable(what, "timed out")),
        }
    }
}

async fn read_snapshot(
    snapshots: &object_store::ObjectStore,
    name: &str,
    timeout: Duration,
) -> Result<Option<(Lsn, [u8; 32], Vec<u8>)>, JournalError> {
    let got = patiently(timeout, "reading a snapshot", || async {
        match snapshots.get(hex(name.as_bytes())).await {
            Ok(o) => Ok(Some(o)),
            Err(e) if e.kind() == object_store::GetErrorKind::NotFound => Ok(None),
            Err(e) => Err(unavailable("reading a snapshot", e)),
        }
    })
    .await?;
    let Some(mut object) = got else { return Ok(None) };
    let mut bytes = Vec::new();
    object.read_to_end(&mut bytes).await.map_err(|e| unavailable("reading a snapshot", e))?;
    parse_snapshot(name, &bytes).map(Some)
}

/// Whether a refused publish stored nothing and may succeed if sent again
/// unchanged:
/// - "no responders" (async-nats's StreamNotFound): no server took the
///   message into the stream — right after the stream is made, or while
///   its leader is being elected, its subjects have no interest yet;
/// - JetStream 10163 (expected last sequence per subject not ready: a new
///   leader cannot check the expected sequence until it has caught up) and
///   10164 (wrong last sequence, without a number: another message on the
///   subject is still being replicated, so its last sequence is not known
///   yet; a benchmark at 64 walkers met it). Sent again once the other is
///   stored, the message is refused as fenced (10071) if the other was
///   another writer's, or deduplicated by its id if it was this one.
fn nothing_stored_yet(e: &async_nats::jetstream::context::PublishError) -> bool {
    use async_nats::jetstream::ErrorCode;
    if e.kind() == PublishErrorKind::StreamNotFound {
        return true;
    }
    let api = std::error::Error::source(e).and_then(|s| s.downcast_ref::<async_nats::jetstream::Error>());
    matches!(
        api.map(async_nats::jetstream::Error::error_code),
        Some(
            ErrorCode::STREAM_EXPECTED_LAST_SEQ_PER_SUBJECT_NOT_READY | ErrorCode::STREAM_WRONG_LAST_SEQUENCE_CONSTANT
        )
    )
}

impl StepLog for NatsLog {
    fn append(&self, stream: &str, record: &[u8]) -> Result<Lsn, JournalError> {
        let (tx, rx) = std::sync::mpsc::channel();
        self.append_then(
            stream,
            record.to_vec(),
            Box::new(move |r| {
                let _ = tx.send(r);
            }),
        );
        rx.recv().unwrap_or_else(|_| Err(JournalError::Unavailable("the NATS client stopped".into())))
    }

    fn append_then(&self, stream: &str, record: Vec<u8>, done: Done) {
        let known = self.heads.lock().unwrap_or_else(|p| p.into_inner()).get(stream).copied();
        // The stream's handle holds its whole `Info` (config and state):
        // cloned only when the head must be read (a profile of a localizer
        // at 64 walkers spent 1 % of its CPU cloning and dropping it).
        let js = self.js.clone();
        let reader = known.is_none().then(|| (self.stream.clone(), self.snapshots.clone()));
        let (subject, name) = (self.subject(stream), stream.to_string());
        let heads = self.heads.clone();
        let durable = self.durable.clone();
        let timeout = self.timeout;
        self.rt().spawn(async move {
            let head = match known {
                Some(h) => h,
                None => {
                    let (handle, snapshots) = reader.expect("cloned when the head is not known");
                    match NatsLog::read_head(handle, snapshots, subject.clone(), name.clone(), timeout).await {
                        Ok(h) => h,
                        Err(e) => return done(Err(e)),
                    }
                }
            };
            let chain = chain_next(&head.chain, &record);
            let link = hex(&chain);
            // Some refusals store nothing and pass (`nothing_stored_yet`):
            // sending the message again (same message id, same expected
            // sequence) is safe, until the log's timeout; any other outcome
            // is final.
            let started = std::time::Instant::now();
            let acked = loop {
                let publish = PublishMessage::build()
                    .payload(record.clone().into())
                    .message_id(&link)
                    .expected_last_subject_sequence(head.last)
                    .header(CHAIN_HEADER, link.as_str());
                let attempt = async {
                    match js.send_publish(subject.clone(), publish).await {
                        Ok(ack) => ack.await,
                        Err(e) => Err(e),
                    }
                };
                // Unanswered after ATTEMPT (a leader that died with it):
                // sent again, its message id making a stored first copy a
                // duplicate, so the step is stored once either way.
                let left = timeout.saturating_sub(started.elapsed());
                let acked = tokio::time::timeout(ATTEMPT.min(left), attempt)
                    .await
                    .unwrap_or_else(|_| Err(PublishError::new(PublishErrorKind::TimedOut)));
                match acked {
                    Err(e) if nothing_stored_yet(&e) && started.elapsed() < timeout => {
                        tokio::time::sleep(Duration::from_millis(20)).await;
                    }
                    Err(e) if e.kind() == PublishErrorKind::TimedOut && started.elapsed() < timeout => {}
                    other => break other,
                }
            };
            let mut heads = heads.lock().unwrap_or_else(|p| p.into_inner());
            match acked {
                Ok(ack) => {
                    heads.insert(name, Head { last: ack.sequence, chain });
                    durable.fetch_max(ack.sequence, Ordering::AcqRel);
                    drop(heads);
                    done(Ok(ack.sequence))
                }
                Err(e) if e.kind() == PublishErrorKind::WrongLastSequence => {
                    heads.remove(&name);
                    drop(heads);
                    done(Err(JournalError::Fenced { stream: name, expected: head.last }))
                }
                Err(e) => {
                    // The outcome is unknown (the record may be stored):
                    // read the subject again before the next append.
                    heads.remove(&name);
                    drop(heads);
                    done(Err(unavailable("appending a step", e)))
                }
            }
        });
    }

    fn snapshot(&self, stream: &str, upto: Lsn, state: &[u8]) -> Result<(), JournalError> {
        let known = self.heads.lock().unwrap_or_else(|p| p.into_inner()).get(stream).copied();
        let (handle, snapshots) = (self.stream.clone(), self.snapshots.clone());
        let (subject, name, state) = (self.subject(stream), stream.to_string(), state.to_vec());
        let result = self.wait(async move {
            // The chain value at `upto`: this process's own head, the record
            // at `upto`, or the chain's start for a new stream.
            let chain = match known {
                Some(h) if h.last == upto => h.chain,
                _ if upto == 0 => chain_start(&name),
                _ => {
                    let m = handle.get_raw_message(upto).await.map_err(|e| unavailable("reading a record", e))?;
                    if m.subject.as_str() != subject {
                        return Err(JournalError::Corrupt(format!("record {upto} is not one of {name:?}'s")));
                    }
                    m.headers.get(CHAIN_HEADER).and_then(|v| chain_of(v.as_str())).ok_or_else(|| {
                        JournalError::Corrupt(format!("record {upto} of {name:?} has no chain header"))
                    })?
                }
            };
            if upto == 0 {
                // A new stream: nothing of an earlier one under this name may
                // be left to be taken for its records.
                handle
                    .purge()
                    .filter(subject.clone())
                    .await
                    .map_err(|e| unavailable("clearing a new session's subject", e))?;
            }
            let object = snapshot_object(upto, &chain, &state);
            snapshots
                .put(hex(name.as_bytes()).as_str(), &mut object.as_slice())
                .await
                .map_err(|e| unavailable("writing a snapshot", e))?;
            if upto > 0 {
                // Records before the snapshot's go; the one at `upto` stays,
                // so the subject's last sequence (what fences the next
                // append) is unchanged.
                handle
                    .purge()
                    .filter(subject)
                    .sequence(upto)
                    .await
                    .map_err(|e| unavailable("dropping records a snapshot covers", e))?;
            }
            Ok((upto, chain))
        });
        let mut heads = self.heads.lock().unwrap_or_else(|p| p.into_inner());
        match result {
            Ok((0, chain)) => {
                heads.insert(stream.to_string(), Head { last: 0, chain });
                Ok(())
            }
            Ok(_) => Ok(()),
            Err(e) => {
                heads.remove(stream);
                Err(e)
            }
        }
    }

    fn drop_stream(&self, stream: &str) -> Result<(), JournalError> {
        self.forget(stream);
        let (handle, snapshots) = (self.stream.clone(), self.snapshots.clone());
        let (subject, object) = (self.subject(stream), hex(stream.as_bytes()));
        self.wait(async move {
            match snapshots.delete(&object).await {
                Ok(()) => {}
                Err(e) if e.kind() == object_store::DeleteErrorKind::NotFound => {}
                Err(e) => return Err(unavailable("deleting a snapshot", e)),
            }
            handle.purge().filter(subject).await.map_err(|e| unavailable("purging a session's records", e))?;
            Ok(())
        })
    }

    fn heads(&self) -> Result<Vec<Recovered>, JournalError> {
        let snapshots = self.snapshots.clone();
        let timeout = self.timeout;
        self.wait(async move {
            let mut list = snapshots.list().await.map_err(|e| unavailable("listing snapshots", e))?;
            let mut names = Vec::new();
            while let Some(info) = list.next().await {
                let info = info.map_err(|e| unavailable("listing snapshots", e))?;
                if info.deleted {
                    continue;
                }
                let name = unhex(&info.name)
                    .and_then(|b| String::from_utf8(b).ok())
                    .ok_or_else(|| JournalError::Corrupt(format!("snapshot object {:?}", info.name)))?;
                names.push(name);
            }
            let mut out = Vec::with_capacity(names.len());
            for name in names {
                if let Some((upto, _, state)) = read_snapshot(&snapshots, &name, timeout).await? {
                    out.push(Recovered { stream: name, snapshot: Some((upto, state)), tail: Vec::new() });
                }
            }
            out.sort_by(|a, b| a.stream.cmp(&b.stream));
            Ok(out)
        })
    }

    fn head(&self, stream: &str) -> Result<Option<Recovered>, JournalError> {
        let snapshots = self.snapshots.clone();
        let name = stream.to_string();
        let timeout = self.timeout;
        self.wait(async move {
            Ok(read_snapshot(&snapshots, &name, timeout).await?.map(|(upto, _, state)| Recovered {
                stream: name,
                snapshot: Some((upto, state)),
                tail: Vec::new(),
            }))
        })
    }

    fn tail(&self, stream: &str, after: Lsn) -> Result<Vec<(Lsn, Vec<u8>)>, JournalError> {
        let (handle, snapshots) = (self.stream.clone(), self.snapshots.clone());
        let (subject, name) = (self.subject(stream), stream.to_string());
        let timeout = self.timeout;
        let (records, head) = self.wait(async move {
            // The chain's value at `after`: the snapshot's, the record's at
            // `after`, or the start.
            let anchor = match read_snapshot(&snapshots, &name, timeout).await? {
                Some((upto, chain, _)) if upto == after => chain,
                _ if after == 0 => chain_start(&name),
                _ => {
                    let m = handle.get_raw_message(after).await.map_err(|e| unavailable("reading a record", e))?;
                    m.headers.get(CHAIN_HEADER).and_then(|v| chain_of(v.as_str())).ok_or_else(|| {
                        JournalError::Corrupt(format!("record {after} of {name:?} has no chain header"))
                    })?
                }
            };
            let last = match handle.get_last_raw_message_by_subject(&subject).await {
                Ok(m) => m.sequence,
                Err(e) if e.kind() == jetstream::stream::LastRawMessageErrorKind::NoMessageFound => 0,
                Err(e) => return Err(unavailable("reading a session's last record", e)),
            };
            let mut records = Vec::new();
            let mut chain = anchor;
            if last > after {
                let consumer = handle
                    .create_consumer(jetstream::consumer::pull::OrderedConfig {
                        filter_subject: subject.clone(),
                        deliver_policy: jetstream::consumer::DeliverPolicy::ByStartSequence {
                            start_sequence: after + 1,
                        },
                        ..Default::default()
                    })
                    .await
                    .map_err(|e| unavailable("reading a session's records", e))?;
                let mut messages =
                    consumer.messages().await.map_err(|e| unavailable("reading a session's records", e))?;
                loop {
                    let next = tokio::time::timeout(timeout, messages.next())
                        .await
                        .map_err(|_| unavailable("reading a session's records", "timed out"))?;
                    let Some(m) = next else { break };
                    let m = m.map_err(|e| unavailable("reading a session's records", e))?;
                    let seq = m.info().map_err(|e| unavailable("reading a record's sequence", e))?.stream_sequence;
                    // An ordered consumer that is reset (missed heartbeats
                    // on a loaded machine) is re-created by async-nats, and
                    // one reset before its first delivery starts over with
                    // DeliverPolicy::All (recreate_consumer_stream: sequence
                    // 0), from the subject's first record, here the one kept
                    // at the snapshot (a fresh-machine run read record 2
                    // after 2 so). What was read or lies at or before
                    // `after` is not the tail: skipped, never chained.
                    if seq <= records.last().map_or(after, |(s, _): &(u64, Vec<u8>)| *s) {
                        continue;
                    }
                    let expected = chain_next(&chain, &m.payload);
                    let stated =
                        m.headers.as_ref().and_then(|h| h.get(CHAIN_HEADER)).and_then(|v| chain_of(v.as_str()));
                    if stated != Some(expected) {
                        return Err(JournalError::Corrupt(format!(
                            "record {seq} of {name:?} does not follow its predecessor in the session's hash chain \
                             (a record lost, reordered or changed)"
                        )));
                    }
                    chain = expected;
                    records.push((seq, m.payload.to_vec()));
                    if seq >= last {
                        break;
                    }
                }
            }
            let end = records.last().map_or(last, |(s, _)| *s);
            Ok((records, Head { last: end, chain }))
        })?;
        self.heads.lock().unwrap_or_else(|p| p.into_inner()).insert(stream.to_string(), head);
        Ok(records)
    }

    fn durable_lsn(&self) -> Lsn {
        self.durable.load(Ordering::Acquire)
    }

    fn fault(&self) -> Option<String> {
        // A cluster that cannot be reached may come back: its failures are
        // per call (UNAVAILABLE), not a fault that needs a restart.
        None
    }

    fn shared(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A publish refused by the server with JetStream error `code`.
    fn refused(code: u64) -> PublishError {
        let api: async_nats::jetstream::Error =
            serde_json::from_str(&format!(r#"{{"code":400,"err_code":{code},"description":"refused"}}"#)).unwrap();
        let kind = if code == 10071 { PublishErrorKind::WrongLastSequence } else { PublishErrorKind::Other };
        PublishError::with_source(kind, api)
    }

    #[test]
    fn only_refusals_that_stored_nothing_are_sent_again() {
        assert!(nothing_stored_yet(&PublishError::new(PublishErrorKind::StreamNotFound)));
        assert!(nothing_stored_yet(&refused(10163)), "a new leader not ready to check the expected sequence");
        assert!(nothing_stored_yet(&refused(10164)), "another message on the subject still being replicated");
        // Fenced: another writer's record is stored; final.
        assert!(!nothing_stored_yet(&refused(10071)));
        // Unknown outcome (the record may be stored) and other refusals.
        assert!(!nothing_stored_yet(&PublishError::new(PublishErrorKind::TimedOut)));
        assert!(!nothing_stored_yet(&refused(10077)));
    }
}

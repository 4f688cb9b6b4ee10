//! semmap's step log on NATS JetStream: the [`StepLog`] many localizer
//! processes share, so that any of them can serve any session and a
//! session that moves (its localizer died, the router rebalanced) is
//! reloaded, never forked.
//!
//! **Layout.** One JetStream stream per partition of tenants (`p0`, `p1`,
//! …: a tenant's partition is a jump consistent hash of its name, see
//! [`partition_of`]), replicated (`num_replicas`, 3 in production);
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
    kv,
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
    /// The partitions of tenants, in order (`p0`, `p1`, …; see
    /// [`partition_names`]): each names a stream, its subjects, its
    /// snapshot store and its claims' bucket. Every process of a cluster
    /// must have the same list: the first to start records it (KV bucket
    /// `semmap-layout`) and a process started with another is refused.
    pub partitions: Vec<String>,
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
            partitions: partition_names(1),
            replicas: 3,
            timeout: Duration::from_secs(5),
        }
    }
}

/// The names of `count` partitions: `p0` … `p{count-1}`.
pub fn partition_names(count: usize) -> Vec<String> {
    (0..count).map(|i| format!("p{i}")).collect()
}

/// The partition (0 ≤ p < `count`) of `tenant`: Lamping and Veach's jump
/// consistent hash of the first 8 bytes of SHA-256(tenant). Going from n
/// to n + 1 partitions moves a tenant only to the new partition, and only
/// 1/(n + 1) of them; a hash rather than a table, so every process finds
/// the same partition without asking anyone.
pub fn partition_of(tenant: &str, count: usize) -> usize {
    let digest = Sha256::digest(tenant.as_bytes());
    jump_hash(u64::from_le_bytes(digest[..8].try_into().expect("8 bytes")), count)
}

/// Jump consistent hash (Lamping and Veach 2014, their code): `key`'s
/// bucket of `count` (at least one).
fn jump_hash(mut key: u64, count: usize) -> usize {
    let (mut b, mut j) = (-1i64, 0i64);
    while j < count.max(1) as i64 {
        b = j;
        key = key.wrapping_mul(2_862_933_555_777_941_757).wrapping_add(1);
        j = ((b + 1) as f64 * ((1u64 << 31) as f64 / ((key >> 33) + 1) as f64)) as i64;
    }
    b as usize
}

/// The tenant of a session key (`tenant:id`; "" for a key without one):
/// what picks its partition.
fn tenant_of(stream: &str) -> &str {
    stream.split_once(':').map_or("", |(t, _)| t)
}

/// One partition's stream and buckets.
struct Partition {
    stream: stream::Stream,
    snapshots: object_store::ObjectStore,
    /// The claims on session ids (`semmap-<partition>-sessions`): which
    /// creation has an id (see `claim`).
    claims: kv::Store,
    /// `semmap.<partition>.r.`: a session's subject is this and the hex of
    /// its key.
    prefix: String,
    /// Why the stream cannot take appends just now, as the probe last
    /// found (see `probe`).
    outage: Arc<Mutex<Option<String>>>,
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
    /// In [`ClusterConfig::partitions`]' order: a session's is
    /// `partitions[partition_of(its tenant, partitions.len())]`.
    partitions: Vec<Partition>,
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
        if config.partitions.is_empty() {
            return Err(JournalError::Unavailable("the step log needs at least one partition".into()));
        }
        let names = config.partitions.clone();
        let replicas = config.replicas;
        let (js, partitions) = runtime.block_on(async move {
            let client = tokio::time::timeout(
                timeout,
                async_nats::ConnectOptions::new().request_timeout(Some(timeout)).connect(servers),
            )
            .await
            .map_err(|_| unavailable("connecting to the NATS cluster", "timed out"))?
            .map_err(|e| unavailable("connecting to the NATS cluster", e))?;
            let mut js = jetstream::new(client);
            js.set_timeout(timeout);
            // A cluster that is still forming (electing its meta leader,
            // placing the stream's replicas: seconds on a loaded machine,
            // where a test run's localizer once gave up after one 5 s try)
            // is waited for, up to STARTUP.
            let made_by = std::time::Instant::now() + timeout.max(STARTUP);
            check_layout(&js, &names, replicas, made_by).await?;
            let mut partitions = Vec::with_capacity(names.len());
            for name in &names {
                partitions.push(open_partition(&js, name, replicas, made_by).await?);
            }
            Ok::<_, JournalError>((js, partitions))
        })?;
        for p in &partitions {
            runtime.spawn(probe(p.stream.clone(), p.claims.clone(), p.outage.clone()));
        }
        Ok(NatsLog {
            runtime: Some(runtime),
            js,
            partitions,
            heads: Arc::new(Mutex::new(HashMap::new())),
            durable: Arc::new(AtomicU64::new(0)),
            timeout,
        })
    }

    /// The partition `stream` (a session key) is in.
    fn part(&self, stream: &str) -> &Partition {
        &self.partitions[partition_of(tenant_of(stream), self.partitions.len())]
    }

    fn rt(&self) -> &tokio::runtime::Runtime {
        self.runtime.as_ref().expect("the runtime lives as long as the log")
    }

    fn subject(&self, stream: &str) -> String {
        format!("{}{}", self.part(stream).prefix, hex(stream.as_bytes()))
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

/// The KV bucket `bucket` (one value per key, `replicas` copies), made if
/// it is not there yet.
async fn kv_bucket(
    js: &jetstream::Context,
    bucket: &str,
    replicas: usize,
    made_by: std::time::Instant,
) -> Result<kv::Store, JournalError> {
    until_made(made_by, &format!("the KV bucket {bucket}"), || async {
        match js.get_key_value(bucket).await {
            Ok(s) => Ok(s),
            Err(_) => js
                .create_key_value(kv::Config {
                    bucket: bucket.to_string(),
                    history: 1,
                    num_replicas: replicas,
                    storage: stream::StorageType::File,
                    ..Default::default()
                })
                .await
                .map_err(|e| e.to_string()),
        }
    })
    .await
}

/// Partition `name`'s stream (`SEMMAP_<NAME>`, subjects
/// `semmap.<name>.r.>`), snapshot store and claims' bucket, each made if
/// it is not there yet.
async fn open_partition(
    js: &jetstream::Context,
    name: &str,
    replicas: usize,
    made_by: std::time::Instant,
) -> Result<Partition, JournalError> {
    let stream_config = stream::Config {
        name: format!("SEMMAP_{}", name.to_uppercase()),
        subjects: vec![format!("semmap.{name}.r.>")],
        num_replicas: replicas,
        storage: stream::StorageType::File,
        // Deduplication of retried publishes for two minutes.
        duplicate_window: Duration::from_secs(120),
        allow_direct: true,
        ..Default::default()
    };
    let stream = until_made(made_by, &format!("the step log's stream of partition {name}"), || async {
        js.get_or_create_stream(stream_config.clone()).await.map_err(|e| e.to_string())
    })
    .await?;
    let bucket = format!("semmap-{name}-snapshots");
    let snapshots = until_made(made_by, &format!("the snapshot store {bucket}"), || async {
        match js.get_object_store(&bucket).await {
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
        }
    })
    .await?;
    let claims = kv_bucket(js, &format!("semmap-{name}-sessions"), replicas, made_by).await?;
    Ok(Partition { stream, snapshots, claims, prefix: format!("semmap.{name}.r."), outage: Arc::new(Mutex::new(None)) })
}

/// The KV bucket that records each partition's place in the cluster's
/// layout.
pub const LAYOUT_BUCKET: &str = "semmap-layout";

/// Record (the first process to start) or check (every other) each
/// partition's place, `i of n`, in [`LAYOUT_BUCKET`]: a process started
/// with another list of partitions would look for tenants in the wrong
/// streams, so it is refused, naming what the cluster has.
async fn check_layout(
    js: &jetstream::Context,
    names: &[String],
    replicas: usize,
    made_by: std::time::Instant,
) -> Result<(), JournalError> {
    let layout = kv_bucket(js, LAYOUT_BUCKET, replicas, made_by).await?;
    let n = names.len();
    for (i, name) in names.iter().enumerate() {
        let place = format!("{i} of {n}");
        let found = until_made(made_by, &format!("partition {name}'s place in {LAYOUT_BUCKET}"), || async {
            match layout.create(name, place.clone().into()).await {
                Ok(_) => Ok(place.clone()),
                Err(refused) => match layout.get(name).await {
                    Ok(Some(v)) => Ok(String::from_utf8_lossy(&v).into_owned()),
                    Ok(None) => Err(refused.to_string()),
                    Err(e) => Err(e.to_string()),
                },
            }
        })
        .await?;
        if found != place {
            return Err(JournalError::Unavailable(format!(
                "partition {name:?} is partition {found} in the cluster's layout ({LAYOUT_BUCKET}), not {place} as \
                 this process was started (--cluster-partitions {n}): every process of a cluster must have the \
                 same partitions, or tenants are looked for in the wrong streams"
            )));
        }
    }
    Ok(())
}

/// `make()` until it succeeds, every 250 ms until `by`: what a localizer
/// starting does for each of the cluster's streams and buckets (`what`),
/// which a cluster still forming cannot make at once.
async fn until_made<T, Fut>(
    by: std::time::Instant,
    what: &str,
    mut make: impl FnMut() -> Fut,
) -> Result<T, JournalError>
where
    Fut: Future<Output = Result<T, String>>,
{
    loop {
        match make().await {
            Ok(made) => return Ok(made),
            Err(e) if std::time::Instant::now() < by => {
                tracing::warn!(error = %e, "{what} is not ready yet; trying again");
                tokio::time::sleep(Duration::from_millis(250)).await;
            }
            Err(e) => return Err(unavailable(&format!("creating {what}"), e)),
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

/// How often the probe asks the stream how it stands.
const PROBE_EVERY: Duration = Duration::from_secs(1);

/// How many probes in a row must find the stream unable to commit before
/// the log reports an outage: one slow answer on a loaded machine is not.
const PROBES_TO_REPORT: u32 = 2;

/// A replica the stream's leader has not heard from for this long counts
/// as down (Raft heartbeats come every second or so).
const PEER_SILENT: Duration = Duration::from_secs(4);

/// Every [`PROBE_EVERY`], ask the stream (its leader answers) whether it
/// can commit an append now, and keep in `outage` why not: what health
/// reports (NOT_SERVING) while a cluster has lost its quorum or elects a
/// leader. Appends do not wait for it: they are tried, and fail
/// UNAVAILABLE after the log's timeout if the cluster does not take them.
///
/// The stream's state can be stale: a node left alone may answer from what
/// it last knew (a leader, replicas heard from a moment ago) for as long as
/// it stays alone (a clean-clone CI run saw no outage for 20 s with two of
/// three nodes down). So the probe also writes: a put of key
/// [`PROBE_KEY`] in the partition's claims' bucket, which only a quorum of
/// that bucket's replicas can acknowledge (one small write a second; the
/// bucket keeps one value per key, so nothing accumulates).
async fn probe(stream: stream::Stream, claims: kv::Store, outage: Arc<Mutex<Option<String>>>) {
    let name = stream.cached_info().config.name.clone();
    let mut failed = 0u32;
    loop {
        let mut found = match tokio::time::timeout(ATTEMPT, stream.get_info()).await {
            Ok(Ok(info)) => quorum_lost(&info),
            Ok(Err(e)) => Some(format!("the step log's stream {name} does not answer: {e}")),
            Err(_) => Some(format!("the step log's stream {name} did not answer within {ATTEMPT:?}")),
        };
        if found.is_none() {
            found = match tokio::time::timeout(ATTEMPT, claims.put(PROBE_KEY, unix_ms().to_string().into())).await {
                Ok(Ok(_)) => None,
                Ok(Err(e)) => Some(format!("a write beside the step log's stream {name} is refused: {e}")),
                Err(_) => {
                    Some(format!("a write beside the step log's stream {name} is not acknowledged within {ATTEMPT:?}"))
                }
            };
        }
        failed = if found.is_some() { failed + 1 } else { 0 };
        if found.is_none() || failed >= PROBES_TO_REPORT {
            let mut now = outage.lock().unwrap_or_else(|p| p.into_inner());
            if found != *now {
                match &found {
                    Some(why) => tracing::warn!(%why, "the step log cannot take steps"),
                    None => tracing::info!("the step log takes steps again"),
                }
                *now = found;
            }
        }
        tokio::time::sleep(PROBE_EVERY).await;
    }
}

/// The key the probe writes in a partition's claims' bucket: not the hex of
/// any session key (it has letters past `f`), so no claim is ever it.
const PROBE_KEY: &str = "probe";

/// Why a stream as its `info` describes it cannot commit, if it cannot: no
/// leader, or fewer than a quorum of its replicas (the leader and those it
/// heard from within [`PEER_SILENT`]) up.
fn quorum_lost(info: &stream::Info) -> Option<String> {
    // A stream on a single server (no cluster) has no replicas to lose.
    let cluster = info.cluster.as_ref()?;
    let name = &info.config.name;
    let Some(leader) = &cluster.leader else {
        return Some(format!("stream {name} has no leader (an election under way, or its quorum lost)"));
    };
    let replicas = info.config.num_replicas.max(1);
    let up = 1 + cluster.replicas.iter().filter(|p| !p.offline && p.active < PEER_SILENT).count();
    (2 * up <= replicas)
        .then(|| format!("stream {name} has {up} of its {replicas} replicas up (leader {leader}), fewer than a quorum"))
}

/// A claim on a session id whose session never got its snapshot is taken
/// over by another creation after this long: the creation that made it
/// died (a creation gives up after the log's timeout, and then releases
/// its claim if it still can).
const CLAIM_ABANDONED: Duration = Duration::from_secs(30);

fn unix_ms() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64)
}

/// A claim's value: when it was made (milliseconds since the epoch, by the
/// claimant's clock) and 64 random bits, so that a claim is known as one's
/// own (a first try stored but not acknowledged) and never as another's.
fn claim_value() -> String {
    use std::hash::{BuildHasher, Hasher};
    let nonce = std::collections::hash_map::RandomState::new().build_hasher().finish();
    format!("{} {nonce:016x} {}", unix_ms(), std::process::id())
}

/// When a claim was made, from its value (0 if it is not one of ours: then
/// it counts as old).
fn claimed_at(value: &[u8]) -> u64 {
    std::str::from_utf8(value).ok().and_then(|v| v.split(' ').next()?.parse().ok()).unwrap_or(0)
}

/// Claim the session id `key` (hex of the session key) in the claims'
/// bucket: its revision if this creation has it now, `None` if another
/// has it. A KV `create` is atomic (a publish expecting the key's subject
/// to be empty, or to end in a delete), so of creations racing for one id
/// exactly one gets it. A claim older than `abandoned` is taken over by an
/// update expecting its revision, atomic too.
///
/// A try that neither got the claim nor found it held (the create refused
/// while another creation's claim is still being replicated, JetStream
/// 10164; no responders during an election; a try cut after [`ATTEMPT`])
/// is made again until `within` has passed: the value is this creation's
/// own, so a first try stored but not acknowledged is found as ours.
async fn claim(
    claims: &kv::Store,
    key: &str,
    value: String,
    abandoned: Duration,
    within: Duration,
) -> Result<Option<u64>, JournalError> {
    let started = std::time::Instant::now();
    loop {
        let why = match claim_once(claims, key, &value, abandoned).await {
            Ok(Some(answer)) => return Ok(answer),
            Ok(None) => "neither made nor found held".to_string(),
            Err(e) => e,
        };
        if started.elapsed() >= within {
            return Err(unavailable("claiming a session id", why));
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// One try of [`claim`]: `Some(answer)` if it settled who has the id,
/// `None` or an error if it must be tried again.
async fn claim_once(
    claims: &kv::Store,
    key: &str,
    value: &str,
    abandoned: Duration,
) -> Result<Option<Option<u64>>, String> {
    let cut = |what: &str| format!("{what} did not answer within {ATTEMPT:?}");
    let refused = match tokio::time::timeout(ATTEMPT, claims.create(key, value.to_string().into())).await {
        Ok(Ok(revision)) => return Ok(Some(Some(revision))),
        Ok(Err(e)) => e.to_string(),
        Err(_) => cut("creating the claim"),
    };
    // Held (by a session, a creation under way or one that died), or the
    // create itself failed: the entry tells which.
    let entry = match tokio::time::timeout(ATTEMPT, claims.entry(key)).await {
        Ok(Ok(entry)) => entry,
        Ok(Err(e)) => return Err(format!("{refused}; reading the claim: {e}")),
        Err(_) => return Err(format!("{refused}; {}", cut("reading the claim"))),
    };
    let Some(e) = entry.filter(|e| e.operation == kv::Operation::Put) else {
        return Err(refused);
    };
    if e.value.as_ref() == value.as_bytes() {
        return Ok(Some(Some(e.revision)));
    }
    let age = unix_ms().saturating_sub(claimed_at(&e.value));
    if u128::from(age) < abandoned.as_millis() {
        return Ok(Some(None));
    }
    match tokio::time::timeout(ATTEMPT, claims.update(key, value.to_string().into(), e.revision)).await {
        Ok(Ok(revision)) => Ok(Some(Some(revision))),
        // Another creation took it over first (or this one did, on a try
        // stored but not acknowledged: the next try finds its value).
        Ok(Err(x)) if x.kind() == kv::UpdateErrorKind::WrongLastRevision => Ok(None),
        Ok(Err(x)) => Err(format!("taking over an abandoned claim: {x}")),
        Err(_) => Err(cut("taking over an abandoned claim")),
    }
}

/// Whether a refused publish may be sent again unchanged (it stored nothing,
/// or what it stored is deduplicated by its id):
/// - "no responders" (async-nats's StreamNotFound): no server took the
///   message into the stream — right after the stream is made, or while
///   its leader is being elected, its subjects have no interest yet;
/// - JetStream 10163 (expected last sequence per subject not ready: a new
///   leader cannot check the expected sequence until it has caught up) and
///   10164 (wrong last sequence, without a number: another message on the
///   subject is still being replicated, so its last sequence is not known
///   yet; a benchmark at 64 walkers met it). Sent again once the other is
///   stored, the message is refused as fenced (10071) if the other was
///   another writer's, or deduplicated by its id if it was this one;
/// - JetStream 10158 (duplicate message id in process: a first try of this
///   very message, cut off, is still being replicated). Sent again with
///   the same id it is acknowledged once that one is stored (as a
///   duplicate), or stored if that one was lost: stored once either way.
fn nothing_stored_yet(e: &async_nats::jetstream::context::PublishError) -> bool {
    use async_nats::jetstream::ErrorCode;
    if e.kind() == PublishErrorKind::StreamNotFound {
        return true;
    }
    let api = std::error::Error::source(e).and_then(|s| s.downcast_ref::<async_nats::jetstream::Error>());
    matches!(
        api.map(async_nats::jetstream::Error::error_code),
        Some(
            ErrorCode::STREAM_EXPECTED_LAST_SEQ_PER_SUBJECT_NOT_READY
                | ErrorCode::STREAM_WRONG_LAST_SEQUENCE_CONSTANT
                | ErrorCode::STREAM_DUPLICATE_MESSAGE_CONFLICT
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
        let reader = known.is_none().then(|| (self.part(stream).stream.clone(), self.part(stream).snapshots.clone()));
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
        let p = self.part(stream);
        let (handle, snapshots) = (p.stream.clone(), p.snapshots.clone());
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

    /// Claim the id (`claim`), then make the stream as a snapshot at 0
    /// does. A session made before ids were claimed has a snapshot and no
    /// claim: found after claiming, it is there (and keeps the claim).
    fn create(&self, stream: &str, state: &[u8]) -> Result<bool, JournalError> {
        let p = self.part(stream);
        let (handle, snapshots, claims) = (p.stream.clone(), p.snapshots.clone(), p.claims.clone());
        let (subject, name, state) = (self.subject(stream), stream.to_string(), state.to_vec());
        let timeout = self.timeout;
        let abandoned = CLAIM_ABANDONED.max(3 * timeout);
        let made = self.wait(async move {
            let key = hex(name.as_bytes());
            let claimed = claim(&claims, &key, claim_value(), abandoned, timeout).await?;
            let Some(revision) = claimed else { return Ok(false) };
            if read_snapshot(&snapshots, &name, timeout).await?.is_some() {
                return Ok(false);
            }
            let write = async {
                // Nothing of an earlier stream under this name may be left
                // to be taken for the new one's records.
                handle
                    .purge()
                    .filter(subject.clone())
                    .await
                    .map_err(|e| unavailable("clearing a new session's subject", e))?;
                let object = snapshot_object(0, &chain_start(&name), &state);
                snapshots
                    .put(key.as_str(), &mut object.as_slice())
                    .await
                    .map_err(|e| unavailable("writing a snapshot", e))?;
                Ok::<_, JournalError>(())
            };
            // Bounded, so that a claim is never older than its creation's
            // last write when it counts as abandoned.
            let failed = match tokio::time::timeout(timeout, write).await {
                Ok(Ok(())) => return Ok(true),
                Ok(Err(e)) => e,
                Err(_) => unavailable("writing a new session's snapshot", "timed out"),
            };
            // The id is freed at once if the cluster still answers; if not,
            // the claim is taken over once abandoned.
            let _ = claims.delete_expect_revision(&key, Some(revision)).await;
            Err(failed)
        });
        let mut heads = self.heads.lock().unwrap_or_else(|p| p.into_inner());
        match made {
            Ok(true) => {
                heads.insert(stream.to_string(), Head { last: 0, chain: chain_start(stream) });
                Ok(true)
            }
            other => {
                heads.remove(stream);
                other
            }
        }
    }

    /// The snapshot, then the records, then the claim on the id: a delete
    /// cut off half-way leaves at worst a claim with no session, which a
    /// creation takes over once abandoned.
    fn drop_stream(&self, stream: &str) -> Result<(), JournalError> {
        self.forget(stream);
        let p = self.part(stream);
        let (handle, snapshots, claims) = (p.stream.clone(), p.snapshots.clone(), p.claims.clone());
        let (subject, object) = (self.subject(stream), hex(stream.as_bytes()));
        self.wait(async move {
            match snapshots.delete(&object).await {
                Ok(()) => {}
                Err(e) if e.kind() == object_store::DeleteErrorKind::NotFound => {}
                Err(e) => return Err(unavailable("deleting a snapshot", e)),
            }
            handle.purge().filter(subject).await.map_err(|e| unavailable("purging a session's records", e))?;
            claims.purge(&object).await.map_err(|e| unavailable("releasing a session id's claim", e))?;
            Ok(())
        })
    }

    fn heads(&self) -> Result<Vec<Recovered>, JournalError> {
        let stores: Vec<object_store::ObjectStore> = self.partitions.iter().map(|p| p.snapshots.clone()).collect();
        let timeout = self.timeout;
        self.wait(async move {
            let mut out = Vec::new();
            for snapshots in stores {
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
                for name in names {
                    if let Some((upto, _, state)) = read_snapshot(&snapshots, &name, timeout).await? {
                        out.push(Recovered { stream: name, snapshot: Some((upto, state)), tail: Vec::new() });
                    }
                }
            }
            out.sort_by(|a, b| a.stream.cmp(&b.stream));
            Ok(out)
        })
    }

    fn head(&self, stream: &str) -> Result<Option<Recovered>, JournalError> {
        let snapshots = self.part(stream).snapshots.clone();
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
        let p = self.part(stream);
        let (handle, snapshots) = (p.stream.clone(), p.snapshots.clone());
        let (subject, name) = (self.subject(stream), stream.to_string());
        let timeout = self.timeout;
        let (records, head) = self.wait(async move {
            // The chain's value at `after`: the start, the record's at
            // `after` (kept by every purge, so a session caught up from its
            // last record needs only the stream's leader, not the snapshot
            // store's), or, that record gone, the snapshot's if it covers
            // exactly `after`.
            let anchor = if after == 0 {
                chain_start(&name)
            } else {
                let at = patiently(timeout, "reading a record", || async {
                    match handle.get_raw_message(after).await {
                        Ok(m) => Ok(Some(m)),
                        Err(e) if e.kind() == jetstream::stream::LastRawMessageErrorKind::NoMessageFound => Ok(None),
                        Err(e) => Err(unavailable("reading a record", e)),
                    }
                })
                .await?;
                match at {
                    Some(m) if m.subject.as_str() == subject => {
                        m.headers.get(CHAIN_HEADER).and_then(|v| chain_of(v.as_str())).ok_or_else(|| {
                            JournalError::Corrupt(format!("record {after} of {name:?} has no chain header"))
                        })?
                    }
                    Some(m) => {
                        return Err(JournalError::Corrupt(format!(
                            "record {after} is on subject {}, not {name:?}'s",
                            m.subject
                        )));
                    }
                    None => match read_snapshot(&snapshots, &name, timeout).await? {
                        Some((upto, chain, _)) if upto == after => chain,
                        _ => {
                            return Err(JournalError::Unavailable(format!(
                                "record {after} of {name:?} is no longer in the log (a snapshot covers it, or the \
                                 session was deleted): read it from its snapshot"
                            )));
                        }
                    },
                }
            };
            let last = patiently(timeout, "reading a session's last record", || async {
                match handle.get_last_raw_message_by_subject(&subject).await {
                    Ok(m) => Ok(m.sequence),
                    Err(e) if e.kind() == jetstream::stream::LastRawMessageErrorKind::NoMessageFound => Ok(0),
                    Err(e) => Err(unavailable("reading a session's last record", e)),
                }
            })
            .await?;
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

    /// Every partition's outage, joined: the log cannot take the steps of
    /// some tenants (health does not say which, the message does).
    fn outage(&self) -> Option<String> {
        let found: Vec<String> =
            self.partitions.iter().filter_map(|p| p.outage.lock().unwrap_or_else(|e| e.into_inner()).clone()).collect();
        (!found.is_empty()).then(|| found.join("; "))
    }

    fn shared(&self) -> bool {
        true
    }

    /// One follower per partition: an ordered push consumer of the
    /// stream's records after its last at this call, headers only (the
    /// subject and sequence are what is told; a follower reads the records
    /// it needs with [`StepLog::tail`], which checks their chain). If the
    /// consumer fails for good (the stream gone, the cluster away longer
    /// than the client's retries) it is made again from the record after
    /// the last one told.
    fn follow(&self, appended: semmap_journal::Appended) -> Result<bool, JournalError> {
        let client = self.js.client();
        for p in &self.partitions {
            let (handle, prefix, client) = (p.stream.clone(), p.prefix.clone(), client.clone());
            let timeout = self.timeout;
            let start = self.wait({
                let handle = handle.clone();
                async move {
                    let info = patiently(timeout, "reading the step log's stream", || async {
                        handle.get_info().await.map_err(|e| unavailable("reading the step log's stream", e))
                    })
                    .await?;
                    Ok(info.state.last_sequence + 1)
                }
            })?;
            let first = self.wait({
                let (handle, prefix, client) = (handle.clone(), prefix.clone(), client.clone());
                async move { follower(&handle, &client, &prefix, start).await }
            })?;
            self.rt().spawn(follow_partition(handle, client, prefix, first, start, appended.clone()));
        }
        Ok(true)
    }
}

/// An ordered push consumer of the records of `prefix`'s subjects from
/// `start` on, headers only.
async fn follower(
    handle: &stream::Stream,
    client: &async_nats::Client,
    prefix: &str,
    start: Lsn,
) -> Result<jetstream::consumer::push::Ordered, JournalError> {
    let consumer = handle
        .create_consumer(jetstream::consumer::push::OrderedConfig {
            deliver_subject: client.new_inbox(),
            filter_subject: format!("{prefix}>"),
            headers_only: true,
            deliver_policy: jetstream::consumer::DeliverPolicy::ByStartSequence { start_sequence: start },
            ..Default::default()
        })
        .await
        .map_err(|e| unavailable("following the step log", e))?;
    consumer.messages().await.map_err(|e| unavailable("following the step log", e))
}

/// Tell `appended` of every record the follower delivers, in order, each
/// once per follower (a consumer made again starts after the last told).
async fn follow_partition(
    handle: stream::Stream,
    client: async_nats::Client,
    prefix: String,
    first: jetstream::consumer::push::Ordered,
    start: Lsn,
    appended: semmap_journal::Appended,
) {
    let mut told = start.saturating_sub(1);
    let mut messages = Some(first);
    loop {
        let mut current = match messages.take() {
            Some(m) => m,
            None => match follower(&handle, &client, &prefix, told + 1).await {
                Ok(m) => m,
                Err(e) => {
                    tracing::warn!(error = %e, "following the step log failed; trying again in 1 s");
                    tokio::time::sleep(Duration::from_secs(1)).await;
                    continue;
                }
            },
        };
        while let Some(next) = current.next().await {
            let m = match next {
                Ok(m) => m,
                Err(e) => {
                    tracing::warn!(error = %e, "the step log's follower failed; it is made again");
                    break;
                }
            };
            let Ok(info) = m.info() else { continue };
            let seq = info.stream_sequence;
            if seq <= told {
                continue;
            }
            told = seq;
            let stream = m
                .subject
                .as_str()
                .strip_prefix(prefix.as_str())
                .and_then(unhex)
                .and_then(|b| String::from_utf8(b).ok());
            match stream {
                Some(stream) => appended(&stream, seq),
                None => tracing::warn!(subject = %m.subject, "a record on a subject that names no session"),
            }
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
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
    fn a_tenant_stays_in_its_partition_or_moves_to_a_new_one_and_partitions_fill_evenly() {
        let tenants: Vec<String> = (0..10_000).map(|i| format!("tenant-{i}")).collect();
        assert!(tenants.iter().all(|t| partition_of(t, 1) == 0 && partition_of(t, 0) == 0));
        for n in 1..12 {
            for t in &tenants {
                let (before, after) = (partition_of(t, n), partition_of(t, n + 1));
                assert!(before < n && after <= n);
                assert!(after == before || after == n, "{t}: {before} of {n} moved to {after} of {}", n + 1);
            }
        }
        let mut counts = [0usize; 4];
        for t in &tenants {
            counts[partition_of(t, 4)] += 1;
        }
        // 2,500 expected each; a binomial's standard deviation is 43.
        assert!(counts.iter().all(|&c| (2_300..=2_700).contains(&c)), "{counts:?}");
    }

    /// The partitions of a few tenants as this version computes them:
    /// every process of a cluster must agree, across versions too, or a
    /// tenant's sessions are looked for in the wrong stream.
    #[test]
    fn partitions_of_tenants_are_the_ones_recorded() {
        let found: Vec<usize> =
            ["", "default", "acme", "tenant-1", "tenant-2"].iter().map(|t| partition_of(t, 8)).collect();
        assert_eq!(found, GOLDEN_PARTITIONS);
        assert_eq!(tenant_of("acme:walk-1"), "acme");
        assert_eq!(tenant_of("walk-1"), "");
    }

    const GOLDEN_PARTITIONS: [usize; 5] = [2, 6, 2, 1, 0];

    /// The published algorithm's answers, as ClickHouse's
    /// `jumpConsistentHash` tests state them.
    #[test]
    fn the_jump_hash_is_lamping_and_veachs() {
        let cases = [(1, 1, 0), (42, 57, 43), (256, 1024, 520), (3735883980, 1, 0), (3735883980, 666, 361)];
        for (key, count, bucket) in cases {
            assert_eq!(jump_hash(key, count), bucket, "key {key} of {count}");
        }
        assert_eq!(jump_hash(16045690984833335023, 255), 237);
    }

    #[test]
    fn only_refusals_that_stored_nothing_are_sent_again() {
        assert!(nothing_stored_yet(&PublishError::new(PublishErrorKind::StreamNotFound)));
        assert!(nothing_stored_yet(&refused(10163)), "a new leader not ready to check the expected sequence");
        assert!(nothing_stored_yet(&refused(10164)), "another message on the subject still being replicated");
        assert!(nothing_stored_yet(&refused(10158)), "a first try of the same message id still in process");
        // Fenced: another writer's record is stored; final.
        assert!(!nothing_stored_yet(&refused(10071)));
        // Unknown outcome (the record may be stored) and other refusals.
        assert!(!nothing_stored_yet(&PublishError::new(PublishErrorKind::TimedOut)));
        assert!(!nothing_stored_yet(&refused(10077)));
    }
}

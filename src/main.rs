//! The `semmap` command line.

use std::path::PathBuf;
use std::time::Instant;

mod simulate;

/// The server's Rust allocations go to mimalloc instead of glibc's malloc.
/// Why: a committed step allocates and frees many small buffers on the
/// tokio workers (h2 frames, the decoded request, the record, the reply)
/// while the step log's committer frees others; glibc's arenas pay for that
/// in locking and free-list walks. In benches/load.rs (K = 16, fsync,
/// 2026-12-22, four interleaved pairs of runs) the server's CPU per
/// Localize was 76-88 µs against glibc's 84-95 µs, the health check's
/// 31-33 µs with either.
/// RocksDB's C++ allocations still use glibc (hence `trim_after_deletes`).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};
use semmap_core::semantics::{ClassId, ClassRelations, HopDecay, LikelihoodModel, Likelihoods, PaperTable};
use semmap_ontology::{Ontology, format_from_name};

#[derive(Parser)]
#[command(name = "semmap", version, about = "Semantic topological localization and mapping")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Work with ontology files.
    Ontology {
        #[command(subcommand)]
        command: OntologyCommand,
    },
    /// Run the gRPC service.
    Serve(ServeArgs),
    /// Run a projector of a cluster (needs --cluster): it follows the
    /// cluster's step log, holds every session of it in memory as the
    /// localizers step them, and serves reads (Query, /sparql, GetMap,
    /// ExportMap, GetSession, ListSessions, WatchSession); writes are
    /// refused FAILED_PRECONDITION (docs/cluster.md, "Projectors").
    Project(ServeArgs),
    /// Run the paper's simulation (Table 1) or your own worlds.
    Simulate(Box<simulate::SimulateArgs>),
}

#[derive(Clone, Copy, ValueEnum)]
enum LogFormat {
    /// Human-readable lines.
    Human,
    /// One JSON object per line.
    Json,
}

/// The hub's defaults, written once in [`semmap_app::HubConfig::default`]:
/// the flags below take theirs from it.
fn hub_default() -> semmap_app::HubConfig {
    semmap_app::HubConfig::default()
}

/// The server's defaults, written once in
/// [`semmap_grpc::ServiceConfig::default`].
fn service_default() -> semmap_grpc::ServiceConfig {
    semmap_grpc::ServiceConfig::default()
}

/// `semmap serve`: every flag also reads a SEMMAP_* environment variable,
/// and every default comes from the config structs (one place each).
#[derive(clap::Args)]
struct ServeArgs {
    /// Address to listen on (loopback by default).
    #[arg(long, env = "SEMMAP_LISTEN", default_value = "127.0.0.1:50051")]
    listen: std::net::SocketAddr,
    /// Directory of the store: the step log in `journal/`, the RDF store
    /// (RocksDB) beside it.
    #[arg(long, env = "SEMMAP_DATA_DIR", default_value = "./semmap-data")]
    data_dir: PathBuf,
    /// What an answered step survives: `fsync` (each step's record is
    /// fdatasync'd before the answer, shared by concurrent steps: a power
    /// loss keeps it) or `os` (written to the operating system: a crash of
    /// the process keeps it, a power loss may not).
    #[arg(long, env = "SEMMAP_DURABILITY", default_value = "fsync")]
    durability: semmap_app::Durability,
    /// Keep the step log on a NATS JetStream cluster instead of DATA_DIR
    /// (NATS URLs separated by commas, e.g.
    /// nats://127.0.0.1:4222,nats://127.0.0.1:4223): many `semmap serve`
    /// processes then serve the same sessions, each reading a session when
    /// a call for it first arrives, and JetStream lets only one of them
    /// append each step (docs/cluster.md). --durability does not apply:
    /// a step is answered once a quorum of the stream's replicas has it.
    #[arg(long, env = "SEMMAP_CLUSTER")]
    cluster: Option<String>,
    /// With --cluster: replicas of the step log's stream and snapshot
    /// store, when this process creates them (3 in production).
    #[arg(long, env = "SEMMAP_CLUSTER_REPLICAS", default_value_t = 3)]
    cluster_replicas: usize,
    /// With --cluster: the partitions of tenants (streams p0 … pN-1; a
    /// tenant's is a consistent hash of its name). Fixed when the cluster's
    /// first process starts: a process with another number is refused
    /// (docs/cluster.md, "Partitions").
    #[arg(long, env = "SEMMAP_CLUSTER_PARTITIONS", default_value_t = 1,
          value_parser = clap::value_parser!(u16).range(1..=1024))]
    cluster_partitions: u16,
    /// Ontologies to load at start, as NAME=FILE (repeatable). The bundled
    /// `urban` and `indoor` are always available unless --no-bundled.
    #[arg(long = "preload", env = "SEMMAP_PRELOAD", value_delimiter = ',')]
    preload: Vec<String>,
    /// Do not load the bundled ontologies.
    #[arg(long, env = "SEMMAP_NO_BUNDLED")]
    no_bundled: bool,
    /// Default and maximum SPARQL timeout, milliseconds.
    #[arg(long, env = "SEMMAP_QUERY_TIMEOUT_MS", default_value_t = hub_default().query_timeout.as_millis() as u64)]
    query_timeout_ms: u64,
    /// Default and maximum rows of a SPARQL result.
    #[arg(long, env = "SEMMAP_ROW_LIMIT", default_value_t = hub_default().row_limit)]
    row_limit: usize,
    /// Largest serialised SPARQL result, bytes.
    #[arg(long, env = "SEMMAP_QUERY_MAX_BYTES", default_value_t = hub_default().query_max_bytes)]
    query_max_bytes: usize,
    /// Largest gRPC message, bytes.
    #[arg(long, env = "SEMMAP_MAX_MESSAGE_BYTES", default_value_t = service_default().max_message_bytes)]
    max_message_bytes: usize,
    /// Places one session's map may hold.
    #[arg(long, env = "SEMMAP_MAX_PLACES_PER_SESSION", default_value_t = hub_default().max_places_per_session)]
    max_places_per_session: usize,
    /// Sessions the server holds.
    #[arg(long, env = "SEMMAP_MAX_SESSIONS", default_value_t = hub_default().max_sessions)]
    max_sessions: usize,
    /// Sessions one tenant holds.
    #[arg(long, env = "SEMMAP_MAX_SESSIONS_PER_TENANT", default_value_t = hub_default().max_sessions_per_tenant)]
    max_sessions_per_tenant: usize,
    /// Deepest nesting of an uploaded RDF document (ontology or map: JSON-LD
    /// objects/arrays, Turtle brackets, RDF/XML elements), checked before
    /// parsing; deeper is INVALID_ARGUMENT. At most 1,000.
    #[arg(long, env = "SEMMAP_RDF_MAX_DEPTH", default_value_t = hub_default().rdf_max_depth)]
    rdf_max_depth: usize,
    /// Deepest bracket nesting of a SPARQL query, checked before parsing;
    /// deeper is INVALID_ARGUMENT. At most 64 (the query thread's stack is
    /// sized for it).
    #[arg(long, env = "SEMMAP_QUERY_MAX_DEPTH", default_value_t = hub_default().query_max_depth)]
    query_max_depth: usize,
    /// Longest chain (UNION, &&, ||, path steps) in one group of a SPARQL
    /// query; longer is INVALID_ARGUMENT. At most 512.
    #[arg(long, env = "SEMMAP_QUERY_MAX_CHAIN", default_value_t = hub_default().query_max_chain)]
    query_max_chain: usize,
    /// Links of all chains of a SPARQL query together; more is
    /// INVALID_ARGUMENT. At most 4,096.
    #[arg(long, env = "SEMMAP_QUERY_MAX_TOTAL", default_value_t = hub_default().query_max_total)]
    query_max_total: usize,
    /// Parser re-reads a SPARQL query may cost (nested REGEX, SUBSTR,
    /// REPLACE, GROUP_CONCAT, `!` are read twice per level); more is
    /// INVALID_ARGUMENT. At most 262,144.
    #[arg(long, env = "SEMMAP_QUERY_MAX_PARSE_WORK", default_value_t = hub_default().query_max_parse_work)]
    query_max_parse_work: usize,
    /// Calls doing work at once; more are shed with RESOURCE_EXHAUSTED.
    #[arg(long, env = "SEMMAP_MAX_INFLIGHT", default_value_t = service_default().max_inflight)]
    max_inflight: usize,
    /// Calls in progress on one connection; more are shed with RESOURCE_EXHAUSTED.
    #[arg(long, env = "SEMMAP_MAX_INFLIGHT_PER_CONNECTION", default_value_t = service_default().max_inflight_per_connection)]
    max_inflight_per_connection: usize,
    /// WatchSession streams open at once (the web console holds one per
    /// open session view); more are refused with RESOURCE_EXHAUSTED.
    #[arg(long, env = "SEMMAP_MAX_WATCHERS", default_value_t = service_default().max_watchers)]
    max_watchers: usize,
    /// TLS certificate chain (PEM); with --tls-key, serve over TLS.
    #[arg(long, env = "SEMMAP_TLS_CERT", requires = "tls_key")]
    tls_cert: Option<PathBuf>,
    /// TLS private key (PEM).
    #[arg(long, env = "SEMMAP_TLS_KEY", requires = "tls_cert")]
    tls_key: Option<PathBuf>,
    /// API tokens file: lines `TOKEN TENANT [admin]` (`#` comments). With
    /// tokens, every call needs `authorization: Bearer TOKEN`; tokens are
    /// never logged.
    #[arg(long, env = "SEMMAP_TOKENS_FILE")]
    tokens_file: Option<PathBuf>,
    /// Listen on a non-loopback address without tokens (anyone who can
    /// reach the port can read and write every session).
    #[arg(long, env = "SEMMAP_INSECURE_ALLOW_REMOTE")]
    insecure_allow_remote: bool,
    /// After SIGINT/SIGTERM, how long in-flight calls may take to finish,
    /// milliseconds; then the process exits (code 1) whatever is running.
    /// Every answered step is already committed, so nothing acknowledged is
    /// lost by that exit.
    #[arg(long, env = "SEMMAP_SHUTDOWN_GRACE_MS", default_value_t = 10_000)]
    shutdown_grace_ms: u64,
    /// Log format.
    #[arg(long, env = "SEMMAP_LOG_FORMAT", value_enum, default_value_t = LogFormat::Human)]
    log_format: LogFormat,
}

#[derive(Clone, Copy, ValueEnum)]
enum Model {
    /// The paper's table: same 1.0, parent/child 0.5, sibling 0.25, else 0.05.
    Paper,
    /// Graded by hops: 0.5^hops for ancestors/descendants, floor 0.05.
    HopDecay,
}

#[derive(Subcommand)]
enum OntologyCommand {
    /// Load and validate an ontology; report classes, depth, labels, warnings.
    Check {
        /// Ontology file (.ttl, .rdf/.owl, .nt, .jsonld).
        file: PathBuf,
        /// Format, if not given by the file name (turtle, rdfxml, ntriples, jsonld).
        #[arg(long)]
        format: Option<String>,
    },
    /// The relation and likelihood between two labels or class IRIs.
    Relate {
        /// Ontology file.
        file: PathBuf,
        /// First label or IRI (the observed one).
        a: String,
        /// Second label or IRI (the one seen at the place).
        b: String,
        /// Format, if not given by the file name.
        #[arg(long)]
        format: Option<String>,
        /// Preferred language for labels.
        #[arg(long, default_value = "en")]
        lang: String,
        /// Likelihood model.
        #[arg(long, value_enum, default_value_t = Model::Paper)]
        model: Model,
    },
}

fn load(file: &std::path::Path, format: Option<&str>) -> anyhow::Result<(Ontology, f64)> {
    let format = format.map(format_from_name).transpose()?;
    let started = Instant::now();
    let ontology = Ontology::read_file(file, format).with_context(|| format!("loading {}", file.display()))?;
    Ok((ontology, started.elapsed().as_secs_f64()))
}

/// mimalloc's number for its `purge_delay` option (`mi_option_e` in the v3
/// `mimalloc.h` that libmimalloc-sys 0.1.49 builds by default; its Rust
/// bindings name only the options v2 and v3 share).
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

/// Make mimalloc give freed memory back to the OS at once. By default it
/// delays a purge by 1 s and runs it only when a thread next calls into the
/// allocator, so an idle server never purges after deletes
/// (benches/reclaim.rs, 100 sessions of 1,000 steps deleted: RSS 231 MiB at
/// once, still 188 MiB 30 s later; with purging at once 139 and 86 MiB).
/// `MIMALLOC_PURGE_DELAY` in the environment still wins. mimalloc reads its
/// options in its own constructor, before main, so the value is set
/// outright rather than as a default (which would be ignored by then).
fn allocator_options() {
    if std::env::var_os("MIMALLOC_PURGE_DELAY").is_none() {
        // SAFETY: mi_option_set stores a value in mimalloc's option table;
        // it is not thread-safe, and it runs first thing in main, before
        // any other thread exists. The purge delay is read at each purge.
        unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, 0) };
    }
}

fn main() -> std::process::ExitCode {
    allocator_options();
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Simulate(args) => simulate::run(*args)?,
        Command::Serve(args) => serve(args, false)?,
        Command::Project(args) => serve(args, true)?,
        Command::Ontology { command: OntologyCommand::Check { file, format } } => {
            let (o, secs) = load(&file, format.as_deref())?;
            let n = o.class_count();
            let t = o.relations();
            let roots: Vec<&str> =
                (0..n).map(|i| ClassId(i as u32)).filter(|&c| t.is_root(c)).map(|c| o.class_iri(c)).collect();
            let multi: Vec<&str> =
                (0..n).map(|i| ClassId(i as u32)).filter(|&c| t.parents(c).len() > 1).map(|c| o.class_iri(c)).collect();
            let equivalent: Vec<String> =
                o.classes().iter().filter(|c| c.iris.len() > 1).map(|c| c.iris.join(" = ")).collect();
            println!("file:        {}", file.display());
            println!("ontology:    {}", o.iri().unwrap_or("(no owl:Ontology)"));
            println!("version:     {}", o.version().unwrap_or("(no owl:versionInfo)"));
            println!("triples:     {}", o.triple_count());
            println!("classes:     {n}");
            println!("labels:      {} distinct (normalised)", o.labels().len());
            println!("max depth:   {}", o.max_depth());
            println!("roots:       {}", roots.join(", "));
            println!("multiple inheritance: {}", if multi.is_empty() { "none".to_string() } else { multi.join(", ") });
            println!(
                "equivalent classes:   {}",
                if equivalent.is_empty() { "none".to_string() } else { equivalent.join("; ") }
            );
            println!("cycles:      none");
            println!("warnings:    {}", o.warnings().len());
            for w in o.warnings() {
                println!("  warning: {w}");
            }
            println!("load time:   {:.1} ms", secs * 1e3);
        }
        Command::Ontology { command: OntologyCommand::Relate { file, a, b, format, lang, model } } => {
            let (o, _) = load(&file, format.as_deref())?;
            let ca = o.resolve_one(&a, Some(&lang))?;
            let cb = o.resolve_one(&b, Some(&lang))?;
            let relation = o.relate(ca, cb);
            let model = match model {
                Model::Paper => Likelihoods::Paper(PaperTable::default()),
                Model::HopDecay => Likelihoods::HopDecay(HopDecay::default()),
            };
            println!("{a:?} -> {} ({})", o.class_iri(ca), o.display_label(ca, Some(&lang)));
            println!("{b:?} -> {} ({})", o.class_iri(cb), o.display_label(cb, Some(&lang)));
            println!(
                "relation:   {} is {} of {}",
                o.display_label(ca, Some(&lang)),
                relation,
                o.display_label(cb, Some(&lang))
            );
            println!("likelihood: {}", model.likelihood(relation));
        }
    }
    Ok(())
}

/// Give freed memory back to the operating system after sessions are
/// deleted. The Rust side's mimalloc purges at once (`allocator_options`);
/// what C++ code (RocksDB) allocates goes to glibc's malloc, which keeps
/// what is freed in its arenas: before mimalloc, when every allocation went
/// there, the server held 103 MiB of RSS after 100 sessions of 1,000 steps
/// were deleted, and 37 MiB after one `malloc_trim(0)` (benches/reclaim.rs). A thread
/// checks every 5 s whether sessions were deleted since it last looked,
/// and trims then and once more on the next tick (the step log's reclaim,
/// which frees its memtables, follows the deletes by a moment). Trimming
/// walks the heap, so it is not done while nothing was deleted.
fn trim_after_deletes(hub: &std::sync::Arc<semmap_app::Hub>) {
    let hub = std::sync::Arc::downgrade(hub);
    let spawned = std::thread::Builder::new().name("semmap-trim".into()).spawn(move || {
        let (mut seen, mut again) = (0, false);
        loop {
            std::thread::sleep(std::time::Duration::from_secs(5));
            let Some(hub) = hub.upgrade() else { return };
            let now = hub.deletions();
            drop(hub);
            if now != seen || again {
                again = now != seen;
                seen = now;
                // SAFETY: malloc_trim only returns free memory of glibc's
                // arenas to the OS; it has no preconditions.
                #[cfg(all(target_os = "linux", target_env = "gnu"))]
                unsafe {
                    libc::malloc_trim(0);
                }
            }
        }
    });
    if let Err(e) = spawned {
        tracing::warn!(error = %e, "no memory-trimming thread: freed memory stays with the allocator");
    }
}

/// `semmap serve`, or with `projector` `semmap project`.
fn serve(args: ServeArgs, projector: bool) -> anyhow::Result<()> {
    use std::sync::Arc;
    use tracing_subscriber::EnvFilter;

    if projector && args.cluster.is_none() {
        anyhow::bail!(
            "semmap project follows a cluster's step log: give --cluster NATS_URLS (a lone server's reads are \
             served by semmap serve itself)"
        );
    }

    let filter = EnvFilter::try_from_env("SEMMAP_LOG").unwrap_or_else(|_| EnvFilter::new("info"));
    match args.log_format {
        LogFormat::Human => tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).init(),
        LogFormat::Json => tracing_subscriber::fmt().json().with_env_filter(filter).with_writer(std::io::stderr).init(),
    }
    // Tokens come from --tokens-file or, inline, from SEMMAP_TOKENS (lines
    // or `;`-separated entries); neither means authentication is off.
    let tokens_text = match (&args.tokens_file, std::env::var("SEMMAP_TOKENS").ok()) {
        (Some(f), _) => {
            Some(std::fs::read_to_string(f).with_context(|| format!("reading --tokens-file {}", f.display()))?)
        }
        (None, Some(inline)) => Some(inline),
        (None, None) => None,
    };
    let tokens = tokens_text.map(|t| semmap_grpc::Tokens::parse(&t)).transpose()?;
    if tokens.is_none() && !args.listen.ip().is_loopback() && !args.insecure_allow_remote {
        anyhow::bail!(
            "refusing to listen on {} without API tokens (--tokens-file or SEMMAP_TOKENS): only loopback \
             addresses may be served unauthenticated (--insecure-allow-remote overrides)",
            args.listen
        );
    }
    let tls = match (&args.tls_cert, &args.tls_key) {
        (Some(c), Some(k)) => Some((
            std::fs::read(c).with_context(|| format!("reading --tls-cert {}", c.display()))?,
            std::fs::read(k).with_context(|| format!("reading --tls-key {}", k.display()))?,
        )),
        _ => None,
    };
    let storage = semmap_store::Storage::open(&args.data_dir)
        .with_context(|| format!("opening the store in {}", args.data_dir.display()))?;
    let config = semmap_app::HubConfig {
        query_timeout: std::time::Duration::from_millis(args.query_timeout_ms),
        row_limit: args.row_limit,
        query_max_bytes: args.query_max_bytes,
        max_places_per_session: args.max_places_per_session,
        max_sessions: args.max_sessions,
        max_sessions_per_tenant: args.max_sessions_per_tenant,
        rdf_max_depth: args.rdf_max_depth,
        query_max_depth: args.query_max_depth,
        query_max_chain: args.query_max_chain,
        query_max_total: args.query_max_total,
        query_max_parse_work: args.query_max_parse_work,
        projector,
        ..semmap_app::HubConfig::default()
    };
    let log: Arc<dyn semmap_app::StepLog> = match &args.cluster {
        Some(urls) => {
            let cluster = semmap_cluster::ClusterConfig {
                replicas: args.cluster_replicas,
                partitions: semmap_cluster::partition_names(usize::from(args.cluster_partitions)),
                ..semmap_cluster::ClusterConfig::from_urls(urls)
            };
            Arc::new(
                semmap_cluster::NatsLog::connect(&cluster)
                    .with_context(|| format!("opening the step log on the NATS cluster {urls}"))?,
            )
        }
        None => {
            let journal_dir = args.data_dir.join("journal");
            Arc::new(
                semmap_app::Journal::open(&journal_dir, args.durability)
                    .with_context(|| format!("opening the step log in {}", journal_dir.display()))?,
            )
        }
    };
    let hub = Arc::new(semmap_app::Hub::open_with_log(storage, Some(log), config)?);
    if !args.no_bundled {
        semmap_grpc::preload_bundled(&hub)?;
    }
    for spec in &args.preload {
        let (name, file) = spec.split_once('=').with_context(|| format!("--preload {spec:?}: expected NAME=FILE"))?;
        let format = format_from_name(file)?;
        let bytes = std::fs::read(file).with_context(|| format!("reading {file}"))?;
        hub.load_ontology(&semmap_app::Caller::local(), name, &bytes, format)
            .with_context(|| format!("loading {file} as {name}"))?;
    }
    if projector {
        hub.follow_log().context("following the cluster's step log")?;
    }
    trim_after_deletes(&hub);
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let served = runtime.block_on(async move {
        let listener = semmap_grpc::bind(args.listen).await.with_context(|| format!("binding {}", args.listen))?;
        let addr = listener.local_addr()?;
        // The handlers are installed before "listening on" is printed: a
        // future installs nothing until first polled, and tonic polls its
        // shutdown future only between accepts, so a client quick enough
        // (or an accept loop preempted on a loaded machine) could be served
        // and send SIGTERM while the default action, death, still held.
        use tokio::signal::unix::{SignalKind, signal};
        let mut term = signal(SignalKind::terminate()).context("installing the SIGTERM handler")?;
        let mut interrupt = signal(SignalKind::interrupt()).context("installing the SIGINT handler")?;
        tracing::info!(%addr, data_dir = %args.data_dir.display(), projector, "semmap serving");
        // Printed for scripts and tests that start the server on port 0.
        println!("listening on {addr}");
        let grace = std::time::Duration::from_millis(args.shutdown_grace_ms);
        let shutdown = async move {
            tokio::select! {
                _ = interrupt.recv() => {},
                _ = term.recv() => {},
            }
            tracing::info!(grace_ms = grace.as_millis() as u64, "shutting down: finishing in-flight calls");
            // The graceful shutdown waits for every in-flight call, and a
            // call stuck in blocking work (a query that does not notice its
            // cancellation, a huge import) would hold it forever: a plain
            // thread, outside the runtime, ends the process at the deadline.
            std::thread::spawn(move || {
                std::thread::sleep(grace);
                tracing::error!(
                    grace_ms = grace.as_millis() as u64,
                    "shutdown grace period over: exiting with calls still running"
                );
                std::process::exit(1);
            });
        };
        let config = semmap_grpc::ServiceConfig {
            max_message_bytes: args.max_message_bytes,
            max_inflight: args.max_inflight,
            max_inflight_per_connection: args.max_inflight_per_connection,
            max_watchers: args.max_watchers,
            tls,
            tokens,
        };
        semmap_grpc::serve(hub, listener, config, shutdown).await?;
        tracing::info!("stopped");
        anyhow::Ok(())
    });
    // Dropping a runtime waits for every blocking task; one still busy with
    // work whose call has already ended (a query past its deadline winding
    // down) must not keep the process alive. Answered steps are committed.
    runtime.shutdown_timeout(std::time::Duration::from_secs(1));
    served
}

#[cfg(test)]
mod tests {
    /// The number `allocator_options` sets is mimalloc's purge delay: before
    /// anything sets it, that number reads the purge delay's default in the
    /// v3 sources (1,000 ms; options.c), which no option beside it shares.
    /// A libmimalloc-sys that renumbered its options would fail here.
    #[test]
    fn purge_delay_is_the_option_set() {
        if std::env::var_os("MIMALLOC_PURGE_DELAY").is_some() {
            return;
        }
        // SAFETY: mi_option_get only reads mimalloc's option table.
        let value = unsafe { libmimalloc_sys::mi_option_get(super::MI_OPTION_PURGE_DELAY) };
        assert_eq!(value, 1000, "option {} is not mimalloc's purge_delay", super::MI_OPTION_PURGE_DELAY);
    }
}

//! Durable state on one oxigraph store (RocksDB under `--data-dir`):
//! ontology versions and the registry; session maps as RDF made on demand
//! ([`graph`]); and read-only SPARQL over both.
//!
//! Layout (named graphs):
//! * `urn:semmap:registry`: one node per ontology version;
//! * `urn:semmap:ontology:NAME:vN`: an ontology version, as loaded;
//! * `urn:semmap:vocabulary`: `ontologies/semmap.ttl`;
//! * `urn:semmap:session:ID`: a session's node and its map (see [`rdf`]),
//!   not stored: made from the session's state by [`graph::SessionGraph`]
//!   and queried beside the store's graphs ([`graph::QueryDataset`]). A
//!   store written by an earlier version holds such graphs (and registry
//!   nodes for them): [`Storage::session_ids`] and
//!   [`Storage::stored_session`] read them once, to adopt them into the
//!   step log, and [`Storage::delete_session`] removes them.
//!
//! Every write is one transaction. RocksDB transactions do not detect
//! write-write conflicts: the hub serialises ontology writes.

#![warn(missing_docs)]

/// Fuzz harness (see `fuzz/`).
pub mod fuzz;
pub mod graph;
pub mod query;
pub mod rdf;

use oxigraph::io::{RdfFormat, RdfParser};
use oxigraph::model::vocab::rdf as rdf_vocab;
use oxigraph::model::{GraphNameRef, Literal, NamedNode, Quad, QuadRef, Term};
use oxigraph::store::{Store, Transaction};

use rdf::{REGISTRY_GRAPH, SMM, SessionMeta, Subjects, VOCABULARY_GRAPH, smm};
use semmap_core::mapping::MapState;
use semmap_ontology::{Ontology, Reasoning};

/// The vocabulary, bundled.
pub const VOCABULARY_TTL: &str = include_str!("../../../ontologies/semmap.ttl");

/// A failure of the store itself, with the error that caused it as its
/// [`source`](std::error::Error::source).
#[derive(Debug, thiserror::Error)]
pub enum StorageError {
    /// RocksDB or oxigraph failed (disk full, read-only, I/O).
    #[error("storage failure: {0}")]
    Store(#[from] oxigraph::store::StorageError),
    /// Writing a graph out failed.
    #[error("storage failure: {0}")]
    Serialize(#[from] oxigraph::store::SerializerError),
    /// The data directory could not be created.
    #[error("storage failure: {}: {source}", path.display())]
    Dir {
        /// The directory.
        path: std::path::PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A stored ontology version cannot be indexed again.
    #[error("stored data is corrupt: ontology {name} v{version}: {source}")]
    Ontology {
        /// Its name.
        name: String,
        /// Its version.
        version: u32,
        /// Why.
        #[source]
        source: semmap_ontology::OntologyError,
    },
    /// What is stored cannot be read back.
    #[error("stored data is corrupt: {0}")]
    Corrupt(String),
}

/// An ontology version as registered.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OntologyRecord {
    /// Name.
    pub name: String,
    /// Version, from 1.
    pub version: u32,
    /// Its identity: the SHA-256 of the RDFC-1.0 canonical N-Quads of its
    /// triples (versions stored before canonical identity hold the SHA-256
    /// of their bytes).
    pub hash: String,
    /// RFC 3339 load time.
    pub loaded_at: String,
    /// The reasoning it was loaded with (the graph holds what it entailed).
    pub reasoning: Reasoning,
    /// How many of the graph's triples reasoning added.
    pub entailed: u64,
    /// The namespaces preferred when a label names classes of several, in
    /// order (empty: the ontology's own; see
    /// [`Ontology::preferred_namespaces`]).
    pub preferred_namespaces: Vec<String>,
}

/// A session's graph as stored, with the ontology version it was mapped on.
#[derive(Clone, Debug)]
pub struct StoredSession {
    id: String,
    /// The ontology's name.
    pub ontology_name: String,
    /// The ontology's version.
    pub ontology_version: u32,
    subjects: Subjects,
}

impl StoredSession {
    /// The metadata and whole state, read with the session's ontology.
    pub fn decode(&self, ontology: &Ontology) -> Result<(SessionMeta, MapState), rdf::MapReadError> {
        rdf::read_session(&self.id, &self.subjects, ontology)
    }
}

/// The named graphs a query may read: always the vocabulary, plus the
/// sessions and ontology versions a caller was allowed to name. The
/// vocabulary and the ontologies are the store's; the session graphs are
/// made from the sessions' state ([`graph::SessionGraph`]).
#[derive(Clone, Debug)]
pub struct QueryGraphs {
    stored: Vec<NamedNode>,
    sessions: Vec<std::sync::Arc<graph::SessionGraph>>,
}

impl Default for QueryGraphs {
    fn default() -> Self {
        QueryGraphs { stored: vec![g(VOCABULARY_GRAPH)], sessions: Vec::new() }
    }
}

impl QueryGraphs {
    /// Add a session's graph.
    pub fn add_session(&mut self, graph: std::sync::Arc<graph::SessionGraph>) {
        self.sessions.push(graph);
    }

    /// Add an ontology version's graph.
    pub fn add_ontology(&mut self, name: &str, version: u32) {
        self.stored.push(rdf::ontology_iri(name, version));
    }
}

/// Every quad of a session's graph (not its registry entry).
pub(crate) fn session_graph_quads(meta: &SessionMeta, state: &MapState, ontology: &Ontology) -> Vec<Quad> {
    let mut quads = rdf::session_fixed_quads(meta);
    quads.extend(rdf::session_state_quads(
        &meta.id,
        state.steps,
        &state.belief,
        state.current,
        state.heading_offset_rad,
    ));
    for p in state.map.places() {
        quads.extend(rdf::place_quads(&meta.id, p, ontology, meta.origin.as_ref()));
    }
    for (from, to, t) in state.map.transitions() {
        quads.extend(rdf::transition_quads(&meta.id, from, to, t));
    }
    quads
}

/// The store and the layout on it.
#[derive(Clone)]
pub struct Storage {
    store: Store,
    /// The first failed write, if any. RocksDB does not recover from a
    /// failed write (a full disk, a read-only file system) by itself: later
    /// writes fail too until the store is reopened, so the service reports
    /// itself unhealthy from then on.
    fault: std::sync::Arc<std::sync::Mutex<Option<String>>>,
}

fn g(iri: &str) -> NamedNode {
    NamedNode::new_unchecked(iri)
}

impl Storage {
    /// Open (or create) the RocksDB store in `dir`.
    #[cfg(feature = "rocksdb")]
    pub fn open(dir: &std::path::Path) -> Result<Storage, StorageError> {
        std::fs::create_dir_all(dir).map_err(|source| StorageError::Dir { path: dir.to_path_buf(), source })?;
        let s = Storage { store: Store::open(dir)?, fault: Default::default() };
        s.write_vocabulary()?;
        s.clear_unregistered_ontologies()?;
        Ok(s)
    }

    /// An in-memory store (tests, throwaway servers).
    pub fn in_memory() -> Result<Storage, StorageError> {
        let s = Storage { store: Store::new()?, fault: Default::default() };
        s.write_vocabulary()?;
        Ok(s)
    }

    /// Run a read-only query on the graphs of `graphs` (blocking; cancel
    /// through `cancel`): see [`query::run`].
    pub fn query(
        &self,
        text: &str,
        graphs: &QueryGraphs,
        formats: impl Into<query::Formats>,
        limits: query::Limits,
        cancel: query::CancellationToken,
    ) -> Result<query::QueryOutput, query::QueryError> {
        let dataset = graph::QueryDataset::new(&self.store, &graphs.stored, &graphs.sessions);
        query::run(dataset, text, formats.into(), limits, cancel)
    }

    fn write_vocabulary(&self) -> Result<(), StorageError> {
        let graph = g(VOCABULARY_GRAPH);
        let quads: Vec<Quad> = RdfParser::from_format(RdfFormat::Turtle)
            .with_default_graph(graph.clone())
            .for_slice(VOCABULARY_TTL.as_bytes())
            .collect::<Result<_, _>>()
            .map_err(|e| StorageError::Corrupt(format!("bundled vocabulary: {e}")))?;
        self.transaction(|tx| {
            tx.clear_graph(GraphNameRef::NamedNode(graph.as_ref()))?;
            tx.extend(quads.iter());
            Ok(())
        })
    }

    fn transaction(
        &self,
        f: impl FnOnce(&mut Transaction<'_>) -> Result<(), oxigraph::store::StorageError>,
    ) -> Result<(), StorageError> {
        let result = (|| {
            let mut tx = self.store.start_transaction()?;
            f(&mut tx)?;
            tx.commit()
        })();
        if let Err(e) = &result {
            let mut fault = self.fault.lock().unwrap_or_else(|p| p.into_inner());
            fault.get_or_insert_with(|| e.to_string());
        }
        Ok(result?)
    }

    /// Every quad of the store as N-Quads text, sorted: a snapshot to
    /// compare (tests, fuzzing), not for big stores.
    pub fn dump(&self) -> Result<Vec<String>, StorageError> {
        let mut quads = self.store.iter().map(|q| q.map(|q| q.to_string())).collect::<Result<Vec<_>, _>>()?;
        quads.sort();
        Ok(quads)
    }

    /// The first write that failed since the store was opened, if any.
    pub fn write_fault(&self) -> Option<String> {
        self.fault.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }

    fn subjects_of(&self, graph: &NamedNode) -> Result<Subjects, StorageError> {
        let quads: Vec<Quad> = self
            .store
            .quads_for_pattern(None, None, None, Some(GraphNameRef::NamedNode(graph.as_ref())))
            .collect::<Result<_, _>>()?;
        Ok(rdf::group_by_subject(quads))
    }

    /// Every registered ontology version, sorted by (name, version).
    pub fn ontology_records(&self) -> Result<Vec<OntologyRecord>, StorageError> {
        let subjects = self.subjects_of(&g(REGISTRY_GRAPH))?;
        let mut out = Vec::new();
        for (s, props) in &subjects {
            let is = props.iter().any(|(p, o)| {
                p == rdf_vocab::TYPE.as_str()
                    && matches!(o, Term::NamedNode(n) if n.as_str() == format!("{SMM}OntologyVersion"))
            });
            if !is {
                continue;
            }
            let lit = |local: &str| {
                props.iter().find(|(p, _)| *p == format!("{SMM}{local}")).and_then(|(_, o)| match o {
                    Term::Literal(l) => Some(l.value().to_string()),
                    _ => None,
                })
            };
            let corrupt = || StorageError::Corrupt(format!("registry entry <{s}>"));
            out.push(OntologyRecord {
                name: lit("ontologyName").ok_or_else(corrupt)?,
                version: lit("ontologyVersion").and_then(|v| v.parse().ok()).ok_or_else(corrupt)?,
                hash: lit("ontologyHash").ok_or_else(corrupt)?,
                loaded_at: lit("createdAt").ok_or_else(corrupt)?,
                // Absent from versions stored before reasoning at load.
                reasoning: match lit("reasoning") {
                    None => Reasoning::None,
                    Some(r) => Reasoning::from_name(&r).ok_or_else(corrupt)?,
                },
                entailed: match lit("entailedTriples") {
                    None => 0,
                    Some(n) => n.parse().map_err(|_| corrupt())?,
                },
                // One literal, the IRIs in order, separated by spaces (an IRI
                // has none); absent when none were given.
                preferred_namespaces: lit("preferredNamespaces")
                    .map(|l| l.split(' ').filter(|n| !n.is_empty()).map(str::to_string).collect())
                    .unwrap_or_default(),
            });
        }
        out.sort_by(|a, b| (&a.name, a.version).cmp(&(&b.name, b.version)));
        Ok(out)
    }

    /// Store an ontology version's quads (already in its graph) and register
    /// it. The graph is written by oxigraph's bulk loader (sorted files
    /// ingested into RocksDB: 3.0 s for 400,000 triples, where one
    /// transaction, which buffers and indexes every quad, took 14.3 s), then
    /// the registry entry by a transaction. The version exists once that
    /// commits: nothing reads an ontology graph without its registry entry,
    /// so a save that fails or dies half-way leaves at most an unregistered
    /// graph, which the next save of that version clears first, and
    /// [`Storage::open`] clears.
    pub fn save_ontology(&self, record: &OntologyRecord, quads: &[Quad]) -> Result<(), StorageError> {
        let node = rdf::ontology_iri(&record.name, record.version);
        self.transaction(|tx| tx.clear_graph(GraphNameRef::NamedNode(node.as_ref())))?;
        let loaded = (|| {
            let mut loader = self.store.bulk_loader().with_num_threads(2).with_max_memory_size_in_megabytes(512);
            loader.load_quads(quads.iter().cloned())?;
            loader.commit()
        })();
        if let Err(e) = &loaded {
            self.fault.lock().unwrap_or_else(|p| p.into_inner()).get_or_insert_with(|| e.to_string());
        }
        loaded?;
        let reg = g(REGISTRY_GRAPH);
        let rq = |p: NamedNode, o: Term| Quad::new(node.clone(), p, o, reg.clone());
        let registry = [
            rq(rdf_vocab::TYPE.into_owned(), smm("OntologyVersion").into()),
            rq(smm("ontologyName"), Literal::from(record.name.as_str()).into()),
            rq(smm("ontologyVersion"), Literal::from(record.version).into()),
            rq(smm("ontologyHash"), Literal::from(record.hash.as_str()).into()),
            rq(
                smm("createdAt"),
                Literal::new_typed_literal(record.loaded_at.as_str(), oxigraph::model::vocab::xsd::DATE_TIME).into(),
            ),
            rq(smm("reasoning"), Literal::from(record.reasoning.name()).into()),
            rq(smm("entailedTriples"), Literal::from(record.entailed).into()),
        ];
        let namespaces = (!record.preferred_namespaces.is_empty())
            .then(|| rq(smm("preferredNamespaces"), Literal::from(record.preferred_namespaces.join(" ")).into()));
        self.transaction(|tx| {
            tx.extend(registry.iter().chain(namespaces.iter()));
            Ok(())
        })
    }

    /// Clear every ontology graph that has no registry entry: what a save
    /// that failed or died between its graph and its entry left.
    fn clear_unregistered_ontologies(&self) -> Result<(), StorageError> {
        let registered: std::collections::HashSet<String> = self
            .ontology_records()?
            .iter()
            .map(|r| rdf::ontology_iri(&r.name, r.version).as_str().to_string())
            .collect();
        let mut orphans = Vec::new();
        for graph in self.store.named_graphs() {
            if let oxigraph::model::NamedOrBlankNode::NamedNode(n) = graph?
                && n.as_str().starts_with("urn:semmap:ontology:")
                && !registered.contains(n.as_str())
            {
                orphans.push(n);
            }
        }
        for n in &orphans {
            self.transaction(|tx| tx.remove_named_graph(n.as_ref()).map(|_| ()))?;
        }
        Ok(())
    }

    /// Remove ontology versions and their registry entries.
    pub fn delete_ontology(&self, name: &str, versions: &[u32]) -> Result<(), StorageError> {
        let reg = g(REGISTRY_GRAPH);
        self.transaction(|tx| {
            for &v in versions {
                let node = rdf::ontology_iri(name, v);
                tx.remove_named_graph(node.as_ref())?;
                let quads: Vec<Quad> = tx
                    .quads_for_pattern(
                        Some(node.as_ref().into()),
                        None,
                        None,
                        Some(GraphNameRef::NamedNode(reg.as_ref())),
                    )
                    .collect::<Result<_, _>>()?;
                for q in &quads {
                    tx.remove(q);
                }
            }
            Ok(())
        })
    }

    /// Load a stored ontology version's index (its graph holds what the
    /// record's reasoning entailed: see [`Ontology::from_store_reasoned`]).
    pub fn read_ontology(&self, record: &OntologyRecord) -> Result<Ontology, StorageError> {
        let graph = rdf::ontology_iri(&record.name, record.version);
        Ontology::from_store_reasoned(&self.store, graph, record.reasoning)
            .map(|o| o.with_preferred_namespaces(record.preferred_namespaces.clone()))
            .map_err(|source| StorageError::Ontology { name: record.name.clone(), version: record.version, source })
    }

    /// Ids of every registered session, sorted.
    pub fn session_ids(&self) -> Result<Vec<String>, StorageError> {
        let subjects = self.subjects_of(&g(REGISTRY_GRAPH))?;
        let prefix = "urn:semmap:session:";
        Ok(subjects.keys().filter_map(|s| s.strip_prefix(prefix).map(str::to_string)).collect())
    }

    /// A stored session's graph, read but not yet decoded: its ontology
    /// tells which index [`StoredSession::decode`] needs.
    pub fn stored_session(&self, id: &str) -> Result<StoredSession, StorageError> {
        let subjects = self.subjects_of(&rdf::session_iri(id))?;
        let (ontology_name, ontology_version) = rdf::session_ontology(id, &subjects)?;
        Ok(StoredSession { id: id.to_string(), ontology_name, ontology_version, subjects })
    }

    /// Compact the store, so that the space of removed graphs (deleted
    /// sessions) is given back (blocking; RocksDB compacts every index). A
    /// no-op in memory.
    pub fn compact(&self) -> Result<(), StorageError> {
        #[cfg(feature = "rocksdb")]
        self.store.optimize()?;
        Ok(())
    }

    /// Make every write so far durable (RocksDB's memtables flushed to
    /// files); without it a write survives a crash of the process, not a
    /// power loss. For the rare writes that are not in the step log
    /// (ontology versions). A no-op in memory.
    pub fn sync(&self) -> Result<(), StorageError> {
        #[cfg(feature = "rocksdb")]
        {
            let result = self.store.flush();
            if let Err(e) = &result {
                self.fault.lock().unwrap_or_else(|p| p.into_inner()).get_or_insert_with(|| e.to_string());
            }
            result?;
        }
        Ok(())
    }

    /// Remove a session's graph and registry entry.
    pub fn delete_session(&self, id: &str) -> Result<(), StorageError> {
        let node = rdf::session_iri(id);
        let reg = g(REGISTRY_GRAPH);
        self.transaction(|tx| {
            tx.remove_named_graph(node.as_ref())?;
            tx.remove(QuadRef::new(node.as_ref(), rdf_vocab::TYPE, smm("Session").as_ref(), reg.as_ref()));
            Ok(())
        })
    }
}

//! Durable state on one oxigraph store (RocksDB under `--data-dir`):
//! ontologies, sessions and their maps, and read-only SPARQL over them.
//!
//! Layout (named graphs):
//! * `urn:semmap:registry`: one node per ontology version and per session;
//! * `urn:semmap:ontology:NAME:vN`: an ontology version, as loaded;
//! * `urn:semmap:session:ID`: a session's node and its map (see [`rdf`]);
//! * `urn:semmap:vocabulary`: `ontologies/semmap.ttl`.
//!
//! With the hub's step log, the session graphs are a projection of it,
//! written in batches ([`Storage::project`]); ontology versions and the
//! registry are the store's own. Every write is one transaction per
//! session, so a crash leaves a session's graph as of one batch or the
//! next, never between. RocksDB transactions do not detect write-write
//! conflicts: callers serialise writes per session (the hub's applier is
//! the only writer of session graphs besides a delete, which excludes it).

#![warn(missing_docs)]

/// Fuzz harness (see `fuzz/`).
pub mod fuzz;
pub mod query;
pub mod rdf;

use oxigraph::io::{RdfFormat, RdfParser};
use oxigraph::model::vocab::rdf as rdf_vocab;
use oxigraph::model::{GraphNameRef, Literal, NamedNode, Quad, QuadRef, Term};
use oxigraph::store::{Store, Transaction};

use rdf::{REGISTRY_GRAPH, SMM, SessionMeta, Subjects, VOCABULARY_GRAPH, smm};
use semmap_core::mapping::{Belief, MapState, Place, PlaceId, Transition};
use semmap_ontology::Ontology;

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
    /// SHA-256 of the loaded bytes.
    pub hash: String,
    /// RFC 3339 load time.
    pub loaded_at: String,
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
/// sessions and ontology versions a caller was allowed to name.
#[derive(Clone, Debug)]
pub struct QueryGraphs(Vec<NamedNode>);

impl Default for QueryGraphs {
    fn default() -> Self {
        QueryGraphs(vec![g(VOCABULARY_GRAPH)])
    }
}

impl QueryGraphs {
    /// Add a session's graph (by its key).
    pub fn add_session(&mut self, key: &str) {
        self.0.push(rdf::session_iri(key));
    }

    /// Add an ontology version's graph.
    pub fn add_ontology(&mut self, name: &str, version: u32) {
        self.0.push(rdf::ontology_iri(name, version));
    }
}

/// One session's part of a projection batch ([`Storage::project`]).
#[derive(Clone, Debug)]
pub struct ProjectedSession<'a> {
    /// The session's key.
    pub id: &'a str,
    /// Its ontology (class IRIs).
    pub ontology: &'a Ontology,
    /// What to write.
    pub change: &'a Projected,
}

/// What a projection batch writes for one session.
#[derive(Clone, Debug)]
pub enum Projected {
    /// The whole graph, replaced (a session restored from the step log
    /// whose stored graph is behind, or one made anew).
    Whole {
        /// Its metadata.
        meta: Box<SessionMeta>,
        /// Its whole state.
        state: Box<MapState>,
    },
    /// The parts that changed since the last batch, each as the store
    /// has it (`before`, from the last batch: nothing is read back) and as
    /// it is now; only the difference is written.
    Parts {
        /// The session node's changing triples as stored.
        before: SessionState,
        /// ... and as they are now.
        now: SessionState,
        /// The places that changed: as stored (`None`: not stored yet) and
        /// now.
        places: Vec<(Option<Place>, Place)>,
        /// The transitions that changed, as stored and now.
        transitions: Vec<(PlaceId, PlaceId, Option<Transition>, Transition)>,
    },
}

/// A session node's changing triples: step count, heading offset, current
/// place, belief.
#[derive(Clone, Debug)]
pub struct SessionState {
    /// Steps taken.
    pub steps: u64,
    /// The heading offset estimate.
    pub heading_offset_rad: f64,
    /// The belief.
    pub belief: Belief,
    /// The current place.
    pub current: Option<PlaceId>,
}

/// Every quad of a session: its registry entry and its whole graph.
fn whole_session_quads(meta: &SessionMeta, state: &MapState, ontology: &Ontology) -> Vec<Quad> {
    let node = rdf::session_iri(&meta.id);
    let mut quads = vec![Quad::new(node, rdf_vocab::TYPE.into_owned(), smm("Session"), g(REGISTRY_GRAPH))];
    quads.extend(rdf::session_fixed_quads(meta));
    quads.extend(rdf::session_state_quads(
        &meta.id,
        state.steps,
        &state.belief,
        state.current,
        state.heading_offset_rad,
    ));
    for p in state.map.places() {
        quads.extend(rdf::place_quads(&meta.id, p, ontology));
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
        format: Option<query::ResultFormat>,
        limits: query::Limits,
        cancel: query::CancellationToken,
    ) -> Result<query::QueryOutput, query::QueryError> {
        query::run(&self.store, text, &graphs.0, format, limits, cancel)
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
            });
        }
        out.sort_by(|a, b| (&a.name, a.version).cmp(&(&b.name, b.version)));
        Ok(out)
    }

    /// Store an ontology version's quads (already in its graph) and register
    /// it, in one transaction.
    pub fn save_ontology(&self, record: &OntologyRecord, quads: &[Quad]) -> Result<(), StorageError> {
        let node = rdf::ontology_iri(&record.name, record.version);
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
        ];
        self.transaction(|tx| {
            tx.clear_graph(GraphNameRef::NamedNode(node.as_ref()))?;
            tx.extend(quads.iter());
            tx.extend(registry.iter());
            Ok(())
        })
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

    /// Load a stored ontology version's index.
    pub fn read_ontology(&self, name: &str, version: u32) -> Result<Ontology, StorageError> {
        Ontology::from_store(&self.store, rdf::ontology_iri(name, version)).map_err(|source| StorageError::Ontology {
            name: name.to_string(),
            version,
            source,
        })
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

    /// Register a session and write its whole state (new, or imported).
    pub fn create_session(
        &self,
        meta: &SessionMeta,
        state: &MapState,
        ontology: &Ontology,
    ) -> Result<(), StorageError> {
        let node = rdf::session_iri(&meta.id);
        let quads = whole_session_quads(meta, state, ontology);
        self.transaction(|tx| {
            tx.clear_graph(GraphNameRef::NamedNode(node.as_ref()))?;
            tx.extend(quads.iter());
            Ok(())
        })
    }

    /// Write a batch of the projection in one transaction: for each session
    /// either its whole graph again or the parts that changed since the
    /// last batch (see [`Projected`]). The old triples of a changed part are
    /// computed from what the last batch wrote, not read back, and only the
    /// difference is written (a triple that stays costs no tombstone).
    pub fn project(&self, batch: &[ProjectedSession<'_>]) -> Result<(), StorageError> {
        if batch.is_empty() {
            return Ok(());
        }
        // One transaction per session: its graph is consistent on its own,
        // and oxigraph's RocksDB transactions cost more per quad the larger
        // they grow (measured: ≈ 50 µs per quad in a step-sized one, 160 µs
        // in one of 10^5 places), so one per batch would slow a large batch
        // further behind.
        for s in batch {
            self.transaction(|tx| {
                let g = rdf::session_iri(s.id);
                let graph = GraphNameRef::NamedNode(g.as_ref());
                match s.change {
                    Projected::Whole { meta, state } => {
                        tx.clear_graph(graph)?;
                        tx.extend(whole_session_quads(meta, state, s.ontology).iter());
                    }
                    Projected::Parts { before, now, places, transitions } => {
                        let state = |v: &SessionState| {
                            rdf::session_state_quads(s.id, v.steps, &v.belief, v.current, v.heading_offset_rad)
                        };
                        let (mut old, mut new) = (state(before), state(now));
                        for (was, is) in places {
                            if let Some(was) = was {
                                old.extend(rdf::place_quads(s.id, was, s.ontology));
                            }
                            new.extend(rdf::place_quads(s.id, is, s.ontology));
                        }
                        for (from, to, was, is) in transitions {
                            if let Some(was) = was {
                                old.extend(rdf::transition_quads(s.id, *from, *to, was));
                            }
                            new.extend(rdf::transition_quads(s.id, *from, *to, is));
                        }
                        let old_set: std::collections::HashSet<&Quad> = old.iter().collect();
                        let new_set: std::collections::HashSet<&Quad> = new.iter().collect();
                        for q in old.iter().filter(|q| !new_set.contains(q)) {
                            tx.remove(q);
                        }
                        for q in new.iter().filter(|q| !old_set.contains(q)) {
                            tx.insert(q);
                        }
                    }
                }
                Ok(())
            })?;
        }
        Ok(())
    }

    /// Compact the store, so that the space of removed graphs (deleted
    /// sessions) is given back (blocking; RocksDB compacts every index). A
    /// no-op in memory.
    pub fn compact(&self) -> Result<(), StorageError> {
        #[cfg(feature = "rocksdb")]
        self.store.optimize()?;
        Ok(())
    }

    /// The step count a session's stored graph says (its projection has
    /// reached that step), or `None` if it has no graph.
    pub fn stored_steps(&self, id: &str) -> Result<Option<u64>, StorageError> {
        let g = rdf::session_iri(id);
        let steps = smm("steps");
        let found = self
            .store
            .quads_for_pattern(
                Some(g.as_ref().into()),
                Some(steps.as_ref()),
                None,
                Some(GraphNameRef::NamedNode(g.as_ref())),
            )
            .next()
            .transpose()?;
        Ok(found.and_then(|q| match q.object {
            Term::Literal(l) => l.value().parse().ok(),
            _ => None,
        }))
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

    /// A session's graph serialised (Turtle, JSON-LD, ...).
    pub fn dump_session(&self, id: &str, format: RdfFormat) -> Result<Vec<u8>, StorageError> {
        let mut out = Vec::new();
        self.store.dump_graph_to_writer(rdf::session_iri(id).as_ref(), format, &mut out)?;
        Ok(out)
    }
}

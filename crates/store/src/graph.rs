//! Session graphs made on demand from the engine's state, and the dataset
//! a query runs on: the store's graphs (vocabulary, ontology versions)
//! beside the session graphs a caller named.
//!
//! Why on demand: a session lives in memory as the engine's `MapState`
//! and in the step log; its RDF graph is a view of that state. Writing the
//! view into the store on every step cost ≈ 1 ms of CPU per changed place
//! on RocksDB (and oxigraph's in-memory store never frees a removed quad,
//! so a rewritten belief would grow it without end). Made when a query or
//! an export asks for it, from the state under the session's lock, the
//! graph always has every step acknowledged before the read, and steps pay
//! nothing for it.

use std::collections::HashMap;
use std::hash::{Hash, Hasher};
use std::sync::Arc;

use oxigraph::io::RdfFormat;
use oxigraph::model::{Dataset, GraphNameRef, NamedNode, NamedNodeRef, NamedOrBlankNodeRef, QuadRef, Term, TermRef};
use oxigraph::store::Store;
use semmap_core::mapping::MapState;
use semmap_ontology::Ontology;
use spareval::{InternalQuad, QueryableDataset};

use crate::StorageError;
use crate::rdf::{self, SessionMeta};

/// One session's graph (`urn:semmap:session:ID`), made from its state.
#[derive(Clone, Debug)]
pub struct SessionGraph {
    iri: NamedNode,
    quads: Dataset,
}

impl SessionGraph {
    /// The graph of a session: its node (metadata, step count, heading
    /// offset, current place, belief), its places and its transitions, in
    /// the vocabulary of `ontologies/semmap.ttl`.
    pub fn new(meta: &SessionMeta, state: &MapState, ontology: &Ontology) -> SessionGraph {
        let iri = rdf::session_iri(&meta.id);
        let mut quads = Dataset::new();
        for q in crate::session_graph_quads(meta, state, ontology) {
            quads.insert(&q);
        }
        SessionGraph { iri, quads }
    }

    /// The graph's name.
    pub fn iri(&self) -> &NamedNode {
        &self.iri
    }

    /// How many triples it has.
    pub fn len(&self) -> usize {
        self.quads.len()
    }

    /// Whether it has none (never: a session has its node).
    pub fn is_empty(&self) -> bool {
        self.quads.is_empty()
    }

    /// Its triples serialised (Turtle, JSON-LD, ...).
    pub fn serialize(&self, format: RdfFormat) -> Result<Vec<u8>, StorageError> {
        let mut out = oxigraph::io::RdfSerializer::from_format(format).for_writer(Vec::new());
        for q in self.quads.iter() {
            out.serialize_triple(q).map_err(|e| StorageError::Corrupt(format!("serialising a map: {e}")))?;
        }
        out.finish().map_err(|e| StorageError::Corrupt(format!("serialising a map: {e}")))
    }

    /// Every quad, as N-Quads lines, sorted (tests).
    pub fn dump(&self) -> Vec<String> {
        let mut out: Vec<String> = self.quads.iter().map(|q| q.to_string()).collect();
        out.sort();
        out
    }
}

/// A term of a query over [`QueryDataset`]: borrowed from a session graph,
/// or owned (read from the store, or made by the query).
#[derive(Clone, Debug)]
pub enum QueryTerm<'a> {
    /// Made by the query or read from the store.
    Owned(Term),
    /// In a session graph.
    Borrowed(TermRef<'a>),
}

impl<'a> QueryTerm<'a> {
    fn as_ref(&self) -> TermRef<'_> {
        match self {
            QueryTerm::Owned(t) => t.as_ref(),
            QueryTerm::Borrowed(t) => *t,
        }
    }
}

impl PartialEq for QueryTerm<'_> {
    fn eq(&self, other: &Self) -> bool {
        self.as_ref() == other.as_ref()
    }
}

impl Eq for QueryTerm<'_> {}

impl Hash for QueryTerm<'_> {
    fn hash<H: Hasher>(&self, state: &mut H) {
        self.as_ref().hash(state)
    }
}

/// The dataset of one query: named graphs of the store (read through
/// oxigraph) and session graphs (in memory), each graph in one of them.
pub struct QueryDataset<'a> {
    store: &'a Store,
    stored: Vec<NamedNode>,
    sessions: HashMap<NamedNode, &'a Dataset>,
}

impl<'a> QueryDataset<'a> {
    /// The store's graphs `stored` and the session graphs `sessions`.
    pub fn new(store: &'a Store, stored: &[NamedNode], sessions: &'a [Arc<SessionGraph>]) -> QueryDataset<'a> {
        QueryDataset {
            store,
            stored: stored.to_vec(),
            sessions: sessions.iter().map(|s| (s.iri.clone(), &s.quads)).collect(),
        }
    }

    /// Every graph's name: the dataset a query may read.
    pub fn graph_names(&self) -> Vec<NamedNode> {
        let mut names = self.stored.clone();
        names.extend(self.sessions.keys().cloned());
        names
    }

    fn stored_quads(
        &self,
        s: Option<&QueryTerm<'a>>,
        p: Option<&QueryTerm<'a>>,
        o: Option<&QueryTerm<'a>>,
        g: &NamedNode,
    ) -> Box<dyn Iterator<Item = Result<InternalQuad<QueryTerm<'a>>, StorageError>> + 'a> {
        let Some(s) = subject(s) else { return Box::new(std::iter::empty()) };
        let Some(p) = predicate(p) else { return Box::new(std::iter::empty()) };
        let quads =
            self.store.quads_for_pattern(s, p, o.map(|o| o.as_ref()), Some(GraphNameRef::NamedNode(g.as_ref())));
        Box::new(quads.map(|q| {
            let q = q?;
            Ok(InternalQuad {
                subject: QueryTerm::Owned(q.subject.into()),
                predicate: QueryTerm::Owned(q.predicate.into()),
                object: QueryTerm::Owned(q.object),
                graph_name: Some(match q.graph_name {
                    oxigraph::model::GraphName::NamedNode(n) => QueryTerm::Owned(n.into()),
                    oxigraph::model::GraphName::BlankNode(b) => QueryTerm::Owned(b.into()),
                    oxigraph::model::GraphName::DefaultGraph => {
                        return Err(StorageError::Corrupt(
                            "a quad of a named graph came back in the default graph".into(),
                        ));
                    }
                }),
            })
        }))
    }

    fn session_quads(
        graph: &'a Dataset,
        s: Option<&QueryTerm<'a>>,
        p: Option<&QueryTerm<'a>>,
        o: Option<&QueryTerm<'a>>,
    ) -> Box<dyn Iterator<Item = Result<InternalQuad<QueryTerm<'a>>, StorageError>> + 'a> {
        let Some(s) = subject(s) else { return Box::new(std::iter::empty()) };
        let Some(p) = predicate(p) else { return Box::new(std::iter::empty()) };
        // The pattern's terms are the query's, the quads borrow the graph:
        // look up by the most selective bound term, filter by the others.
        let s = s.map(|s| s.into_owned());
        let p = p.map(|p| p.into_owned());
        let o = o.map(|o| o.as_ref().into_owned());
        let quads: Box<dyn Iterator<Item = QuadRef<'a>> + 'a> = match (&s, &o, &p) {
            (Some(s), _, _) => Box::new(graph.quads_for_subject(s.as_ref())),
            (None, Some(o), _) => Box::new(graph.quads_for_object(o.as_ref())),
            (None, None, Some(p)) => Box::new(graph.quads_for_predicate(p.as_ref())),
            (None, None, None) => Box::new(graph.iter()),
        };
        let quads = quads.filter(move |q| {
            s.as_ref().is_none_or(|s| s.as_ref() == q.subject)
                && p.as_ref().is_none_or(|p| p.as_ref() == q.predicate)
                && o.as_ref().is_none_or(|o| o.as_ref() == q.object)
        });
        Box::new(quads.map(|q| {
            Ok(InternalQuad {
                subject: QueryTerm::Borrowed(q.subject.into()),
                predicate: QueryTerm::Borrowed(q.predicate.into()),
                object: QueryTerm::Borrowed(q.object),
                graph_name: Some(QueryTerm::Borrowed(match q.graph_name {
                    GraphNameRef::NamedNode(n) => n.into(),
                    GraphNameRef::BlankNode(b) => b.into(),
                    GraphNameRef::DefaultGraph => {
                        return Err(StorageError::Corrupt("a session graph holds a triple outside its graph".into()));
                    }
                })),
            })
        }))
    }
}

/// The subject a pattern term can match: `None` inside when unbound, and
/// `None` outside when no quad can match (a literal).
fn subject<'t>(t: Option<&'t QueryTerm<'_>>) -> Option<Option<NamedOrBlankNodeRef<'t>>> {
    match t.map(|t| t.as_ref()) {
        None => Some(None),
        Some(TermRef::NamedNode(n)) => Some(Some(n.into())),
        Some(TermRef::BlankNode(b)) => Some(Some(b.into())),
        Some(_) => None,
    }
}

/// The predicate a pattern term can match (as [`subject`]).
fn predicate<'t>(t: Option<&'t QueryTerm<'_>>) -> Option<Option<NamedNodeRef<'t>>> {
    match t.map(|t| t.as_ref()) {
        None => Some(None),
        Some(TermRef::NamedNode(n)) => Some(Some(n)),
        Some(_) => None,
    }
}

impl<'a> QueryableDataset<'a> for QueryDataset<'a> {
    type InternalTerm = QueryTerm<'a>;
    type Error = StorageError;

    fn internal_quads_for_pattern(
        &self,
        subject: Option<&QueryTerm<'a>>,
        predicate: Option<&QueryTerm<'a>>,
        object: Option<&QueryTerm<'a>>,
        graph_name: Option<Option<&QueryTerm<'a>>>,
    ) -> impl Iterator<Item = Result<InternalQuad<QueryTerm<'a>>, StorageError>> + use<'a> {
        let graphs: Vec<NamedNode> = match graph_name {
            // The query's dataset (set by `query::prepare`) names every
            // graph, so the evaluator asks graph by graph; the default
            // graph of the store itself is never part of it.
            Some(None) => Vec::new(),
            Some(Some(g)) => match g.as_ref() {
                TermRef::NamedNode(n) => vec![n.into_owned()],
                _ => Vec::new(),
            },
            None => self.graph_names(),
        };
        let mut iters: Vec<Box<dyn Iterator<Item = Result<InternalQuad<QueryTerm<'a>>, StorageError>> + 'a>> =
            Vec::new();
        for g in &graphs {
            if let Some(graph) = self.sessions.get(g) {
                iters.push(Self::session_quads(graph, subject, predicate, object));
            } else if self.stored.contains(g) {
                iters.push(self.stored_quads(subject, predicate, object, g));
            }
        }
        iters.into_iter().flatten()
    }

    fn internal_named_graphs(&self) -> impl Iterator<Item = Result<QueryTerm<'a>, StorageError>> + use<'a> {
        self.graph_names().into_iter().map(|g| Ok(QueryTerm::Owned(g.into())))
    }

    fn contains_internal_graph_name(&self, graph_name: &QueryTerm<'a>) -> Result<bool, StorageError> {
        Ok(match graph_name.as_ref() {
            TermRef::NamedNode(n) => {
                let n = n.into_owned();
                self.sessions.contains_key(&n) || self.stored.contains(&n)
            }
            _ => false,
        })
    }

    fn internalize_term(&self, term: Term) -> Result<QueryTerm<'a>, StorageError> {
        Ok(QueryTerm::Owned(term))
    }

    fn externalize_term(&self, term: QueryTerm<'a>) -> Result<Term, StorageError> {
        Ok(match term {
            QueryTerm::Owned(t) => t,
            QueryTerm::Borrowed(t) => t.into_owned(),
        })
    }
}

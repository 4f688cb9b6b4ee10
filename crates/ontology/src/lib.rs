//! Environment ontologies for semmap: loading, validation, label resolution
//! and the relation index.
//!
//! oxigraph is used here only as an in-memory SPARQL engine over one
//! ontology (no RocksDB: `tests/architecture.rs` checks the tree); the
//! durable store is `semmap-store`'s. Each ontology lives in its own named
//! graph; every question about classes is defined by a SPARQL query of
//! [`sparql`]. The index ([`RelationTable`], [`LabelIndex`]) is built from
//! those queries' answers, so localization never queries the store. A
//! stored ontology (a restart) gets them by running the queries; a document
//! being loaded gets the same answers in one pass over its parsed quads
//! (`facts.rs`), because staging it in a scratch store and querying cost
//! most of a load; the tests and the fuzz target check that the two give
//! the same index. The closure (`ancestor.rq`) is computed by breadth-first
//! search over the direct-parent answers on both paths, because the
//! property-path query costs about the cube of the depth; the tests check
//! the two agree for every pair.

#![warn(missing_docs)]

pub mod canonical;
mod depth;
pub mod entail;
mod error;
mod facts;
/// Fuzz harness (see `fuzz/`).
pub mod fuzz;
mod labels;
pub mod sparql;
mod split;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use oxigraph::io::{JsonLdProfileSet, RdfParser};
use oxigraph::model::{GraphName, GraphNameRef, NamedNode, Quad, Term};
use oxigraph::store::Store;

pub use canonical::{canonical_hash, canonical_hash_of_document, isomorphic};
pub use depth::{
    DEFAULT_RDF_MAX_DEPTH, MAX_RDF_MAX_DEPTH, RDF_MAX_DEPTH_SETTING, check_depth, jsonld_buffer_budget,
    jsonld_buffered_bytes, jsonld_stack_bytes, nesting_depth, nesting_kind,
};
pub use entail::{MAX_REASONING_TRIPLES, Reasoning, entailed_class_structure};
pub use error::{MAX_WARNING_BYTES, MAX_WARNING_CLASSES, MAX_WARNINGS, OntologyError, OntologyWarning};
pub use labels::{LabelEntry, LabelIndex, LabelKind, normalize};
/// The RDF syntaxes documents arrive in, re-exported so that callers name
/// a format without depending on oxigraph themselves.
pub use oxigraph::io::RdfFormat;

/// The ontologies built into the binary, as (name, file name, Turtle): the
/// server preloads them, and the simulator uses `urban` unless given a file,
/// so neither needs the repository's `ontologies/` at run time.
pub const BUNDLED: &[(&str, &str, &str)] = &[
    ("urban", "urban.ttl", include_str!("../../../ontologies/urban.ttl")),
    ("indoor", "indoor.ttl", include_str!("../../../ontologies/indoor.ttl")),
];

/// A bundled ontology's Turtle by name.
pub fn bundled(name: &str) -> Option<&'static str> {
    BUNDLED.iter().find(|(n, _, _)| *n == name).map(|(_, _, ttl)| *ttl)
}

/// JSON-LD as semmap reads and writes it: plain JSON-LD 1.1, no profile.
pub fn json_ld() -> RdfFormat {
    RdfFormat::JsonLd { profile: JsonLdProfileSet::empty() }
}

use facts::Facts;
use semmap_core::semantics::{ClassId, ClassRelations, Relation, RelationFacts, RelationTable, find_cycles};

/// Most (class, ancestor) pairs an ontology's index may hold: 8 bytes each,
/// so at most 80 MB. A tree of 10⁵ classes of depth 10 needs 10⁶; a single
/// chain of 4,473 classes exceeds the limit.
pub const MAX_ANCESTOR_PAIRS: usize = 10_000_000;

/// One class: an equivalence group of IRIs (the canonical, smallest, first).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ClassInfo {
    /// IRIs of the group, canonical first, the rest sorted.
    pub iris: Vec<String>,
    /// `(text, language)` of its `rdfs:label`s, sorted.
    pub labels: Vec<(String, String)>,
    /// `(text, language)` of its `skos:prefLabel`s and `skos:altLabel`s
    /// (synonyms), sorted.
    pub synonyms: Vec<(String, String)>,
}

/// A loaded, validated ontology: its classes, labels and relation index.
#[derive(Clone, Debug, PartialEq)]
pub struct Ontology {
    graph: NamedNode,
    iri: Option<String>,
    version: Option<String>,
    classes: Vec<ClassInfo>,
    by_iri: foldhash::HashMap<String, ClassId>,
    labels: LabelIndex,
    relations: RelationTable,
    warnings: Vec<OntologyWarning>,
    triples: usize,
    reasoning: Reasoning,
    /// The namespace most of its classes' IRIs are in.
    own_namespace: Option<String>,
    /// Namespaces preferred when a label names classes of several, in
    /// order; empty: the own namespace.
    preferred_namespaces: Vec<String>,
}

/// What a label names under the ambiguity rule ([`Ontology::resolve_label`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Resolved {
    /// Every class the label names, the rule's pick first when it made one,
    /// then best first.
    pub classes: Vec<ClassId>,
    /// The classes the label names equally, when the rule picks none of
    /// them (more than one); empty when `classes[0]` is the answer.
    pub ambiguous: Vec<ClassId>,
}

/// Whether `text` is an absolute IRI (RFC 3987, as oxigraph checks it).
pub fn is_absolute_iri(text: &str) -> bool {
    NamedNode::new(text).is_ok()
}

/// The namespace of an IRI: up to and including its last `#`, else its
/// last `/` (the IRI itself when it has neither).
pub fn namespace_of(iri: &str) -> &str {
    match iri.rfind('#').or_else(|| iri.rfind('/')) {
        Some(i) => &iri[..=i],
        None => iri,
    }
}

/// What [`Ontology::prepare_reasoned`] makes of a document: the index, the
/// quads to store (asserted, then entailed), and the version's identity.
#[derive(Clone, Debug)]
pub struct Prepared {
    /// The index.
    pub ontology: Ontology,
    /// The quads to store, in the graph asked for: the document's, then
    /// `entailed` more from reasoning.
    pub quads: Vec<Quad>,
    /// How many of `quads` reasoning added (0 for [`Reasoning::None`]).
    pub entailed: usize,
    /// [`canonical_hash`] of `quads`: the same graph, however serialised,
    /// has the same hash.
    pub canonical_hash: String,
}

/// The RDF format for a format name (`turtle`, `rdfxml`, `ntriples`,
/// `jsonld`, `nquads`, `trig`, or a media type) or a file name (by its extension; `.owl` is
/// RDF/XML).
pub fn format_from_name(name: &str) -> Result<RdfFormat, OntologyError> {
    let lower = name.to_ascii_lowercase();
    let ext = Path::new(&lower).extension().and_then(|e| e.to_str()).unwrap_or(&lower).to_string();
    let format = match ext.as_str() {
        "turtle" | "ttl" => Some(RdfFormat::Turtle),
        "rdfxml" | "rdf/xml" | "rdf" | "owl" | "xml" => Some(RdfFormat::RdfXml),
        "ntriples" | "n-triples" | "nt" => Some(RdfFormat::NTriples),
        "jsonld" | "json-ld" | "json" => Some(RdfFormat::JsonLd { profile: JsonLdProfileSet::empty() }),
        "nquads" | "n-quads" | "nq" => Some(RdfFormat::NQuads),
        "trig" => Some(RdfFormat::TriG),
        _ => RdfFormat::from_media_type(&lower),
    };
    format.ok_or(OntologyError::UnknownFormat { name: name.to_string() })
}

/// IRIs that are never classes of an ontology: the top and bottom of OWL,
/// RDFS's everything, and the meta-classes. `classes.rq` and `same.rq`
/// exclude the same list.
pub const NOT_CLASSES: [&str; 5] = [
    "http://www.w3.org/2002/07/owl#Thing",
    "http://www.w3.org/2002/07/owl#Nothing",
    "http://www.w3.org/2000/01/rdf-schema#Resource",
    "http://www.w3.org/2002/07/owl#Class",
    "http://www.w3.org/2000/01/rdf-schema#Class",
];

/// Parse `data` into quads of `graph`, nested at most
/// [`DEFAULT_RDF_MAX_DEPTH`] levels: [`parse_with_limit`] with the default.
pub fn parse(data: &[u8], format: RdfFormat, graph: &NamedNode) -> Result<Vec<Quad>, OntologyError> {
    parse_with_limit(data, format, graph, DEFAULT_RDF_MAX_DEPTH)
}

/// Parse `data` into quads of `graph`. Nothing is stored; a syntax error
/// names the line and column (1-based). Content nested deeper than
/// `max_depth` levels (lowered to [`MAX_RDF_MAX_DEPTH`]; what a level is
/// depends on the format, see [`nesting_kind`]) is refused with
/// [`OntologyError::TooDeep`] before any parser runs. JSON-LD is parsed on a
/// thread of its own whose stack is sized for the limit, because oxjsonld
/// recurses once per level.
pub fn parse_with_limit(
    data: &[u8],
    format: RdfFormat,
    graph: &NamedNode,
    max_depth: usize,
) -> Result<Vec<Quad>, OntologyError> {
    parse_selected(data, format, graph, max_depth, &[])
}

/// [`parse_with_limit`] for any format, N-Quads and TriG included: their
/// quads are taken from the graphs named in `graphs` (IRIs; `""` for the
/// default graph), or from every graph when it is empty, and all put in
/// `graph` (one ontology, however the document split it). A graph named
/// that the document does not have is refused, with the ones it has;
/// `graphs` for a triples format is refused. Typed literals come out in the
/// form the store keeps (`"01"^^xsd:integer` as `"1"`): see `as_stored`.
pub fn parse_selected(
    data: &[u8],
    format: RdfFormat,
    graph: &NamedNode,
    max_depth: usize,
    graphs: &[String],
) -> Result<Vec<Quad>, OntologyError> {
    if !graphs.is_empty() && !format.supports_datasets() {
        return Err(OntologyError::GraphsOfTriples { format: format.name().to_string() });
    }
    // XML entity declarations are how "billion laughs" expansion and external
    // entities get in; RDF/XML has no need of them, so refuse them outright.
    if matches!(format, RdfFormat::RdfXml) && data.windows(8).any(|w| w == b"<!ENTITY") {
        return Err(OntologyError::Unsafe {
            reason: "RDF/XML with <!ENTITY> declarations (entity expansion, external entities) is not accepted".into(),
        });
    }
    check_depth(data, format, max_depth)?;
    let mut quads = if !matches!(format, RdfFormat::JsonLd { .. }) {
        // oxttl and oxrdfxml keep their state on the heap: no recursion.
        parse_here(data, format, graph, graphs)?
    } else {
        parse_jsonld(data, format, graph, max_depth, graphs)?
    };
    as_stored(&mut quads)?;
    Ok(quads)
}

/// Typed literals in the form oxigraph's store keeps them. The store holds
/// a literal of a datatype it knows (xsd:integer, boolean, double,
/// dateTime, ...) as its value, and gives back the value's canonical form:
/// `"01"^^xsd:integer` is stored as `"1"`, `"1"^^xsd:boolean` as `"true"`.
/// Parsed quads are put in that form here, by a round trip through a
/// scratch store of just those literals (usually none: labels are plain or
/// language-tagged strings), so that what a load indexes and hashes is
/// exactly what it stores and what a restart reads back.
fn as_stored(quads: &mut [Quad]) -> Result<(), OntologyError> {
    use oxigraph::model::vocab::{rdf, xsd};
    let typed: Vec<usize> = (0..quads.len())
        .filter(|&i| {
            matches!(&quads[i].object, Term::Literal(l)
                if l.datatype() != xsd::STRING && l.datatype() != rdf::LANG_STRING)
        })
        .collect();
    if typed.is_empty() {
        return Ok(());
    }
    let scratch = Store::new()?;
    let predicate = NamedNode::new_unchecked("urn:semmap:literal");
    let subject = |k: usize| NamedNode::new_unchecked(format!("urn:semmap:literal:{k}"));
    scratch.extend(
        typed
            .iter()
            .enumerate()
            .map(|(k, &i)| Quad::new(subject(k), predicate.clone(), quads[i].object.clone(), GraphName::DefaultGraph)),
    )?;
    for (k, &i) in typed.iter().enumerate() {
        let s = subject(k);
        if let Some(stored) = scratch.quads_for_pattern(Some(s.as_ref().into()), None, None, None).next() {
            quads[i].object = stored?.object;
        }
    }
    Ok(())
}

/// JSON-LD parsed on a thread of its own whose stack is sized for the
/// nesting limit.
fn parse_jsonld(
    data: &[u8],
    format: RdfFormat,
    graph: &NamedNode,
    max_depth: usize,
    graphs: &[String],
) -> Result<Vec<Quad>, OntologyError> {
    std::thread::scope(|scope| {
        let worker = std::thread::Builder::new()
            .name("semmap-jsonld".into())
            .stack_size(jsonld_stack_bytes(max_depth))
            .spawn_scoped(scope, || parse_here(data, format, graph, graphs))
            // Out of threads or memory: a transient shortage (UNAVAILABLE),
            // not a fault of the document.
            .map_err(OntologyError::Thread)?;
        // A panic in the parser stays a panic of the caller, as it would be
        // without the thread.
        worker.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))
    })
}

/// The parse itself: in pieces on several threads when the document is
/// large enough and can be cut (see `split`), else on the calling thread.
/// Either way the same quads, in the same order.
fn parse_here(
    data: &[u8],
    format: RdfFormat,
    graph: &NamedNode,
    graphs: &[String],
) -> Result<Vec<Quad>, OntologyError> {
    // available_parallelism reads the cgroup's CPU limit from files: only
    // for a document large enough to be cut.
    let threads = if data.len() >= split::MIN_PARALLEL_BYTES {
        std::thread::available_parallelism().map_or(1, |n| n.get()).min(MAX_PARSE_THREADS)
    } else {
        1
    };
    let mut quads = match split::parse_in_pieces(data, format, graph, threads, split::MIN_PARALLEL_BYTES) {
        Some(quads) => quads,
        None => parse_whole(data, format, graph)?,
    };
    if !format.supports_datasets() {
        return Ok(quads);
    }
    // The graphs the document has, for the message when one asked for is not.
    let mut found: BTreeSet<String> = BTreeSet::new();
    let into: GraphName = graph.clone().into();
    quads.retain_mut(|q| {
        let name = match &q.graph_name {
            GraphName::DefaultGraph => String::new(),
            GraphName::NamedNode(n) => n.as_str().to_string(),
            GraphName::BlankNode(b) => b.to_string(),
        };
        let take = graphs.is_empty() || graphs.contains(&name);
        found.insert(name);
        if take {
            q.graph_name = into.clone();
        }
        take
    });
    if let Some(missing) = graphs.iter().find(|g| !found.contains(*g)) {
        return Err(OntologyError::UnknownGraph {
            graph: missing.clone(),
            found: found.into_iter().take(10).collect(),
        });
    }
    Ok(quads)
}

/// Threads a parse in pieces takes at most: past a few, the document's
/// quads are collected faster than they are parsed.
const MAX_PARSE_THREADS: usize = 4;

/// The whole document parsed on the calling thread: triples in `graph`, a
/// dataset's quads in their own graphs; a syntax error with its line and
/// column (1-based).
fn parse_whole(data: &[u8], format: RdfFormat, graph: &NamedNode) -> Result<Vec<Quad>, OntologyError> {
    let parser = if format.supports_datasets() {
        RdfParser::from_format(format)
    } else {
        RdfParser::from_format(format).without_named_graphs().with_default_graph(graph.clone())
    };
    parser.for_slice(data).collect::<Result<Vec<Quad>, _>>().map_err(|e| {
        let (line, column) = e.location().map(|r| (r.start.line + 1, r.start.column + 1)).unwrap_or((0, 0));
        OntologyError::Syntax { format: format.name().to_string(), line, column, message: e.to_string() }
    })
}

fn iri_of(term: &Option<Term>) -> Option<&str> {
    match term {
        Some(Term::NamedNode(n)) => Some(n.as_str()),
        _ => None,
    }
}

/// A file's bytes and its RDF format (from its name unless given).
fn read_document(path: &Path, format: Option<RdfFormat>) -> Result<(Vec<u8>, RdfFormat), OntologyError> {
    let format = match format {
        Some(f) => f,
        None => format_from_name(&path.to_string_lossy())?,
    };
    let data = std::fs::read(path).map_err(|source| OntologyError::Io { path: path.display().to_string(), source })?;
    Ok((data, format))
}

/// The part of an IRI after `#`, else after the last `/`.
pub fn local_name(iri: &str) -> &str {
    iri.rsplit(['#', '/']).next().unwrap_or(iri)
}

/// The union-find's groups as classes (ids in order of their smallest
/// IRI's position) and each name's class.
fn equivalence_groups<S: AsRef<str>>(names: &[S], uf: &mut [usize]) -> (Vec<ClassInfo>, Vec<ClassId>) {
    let mut group_of_root: Vec<u32> = vec![u32::MAX; names.len()];
    let mut group_of = Vec::with_capacity(names.len());
    let mut classes: Vec<ClassInfo> = Vec::new();
    // Names are sorted and a root is its group's smallest index, so a group
    // is first met at its root: ids come in the order of smallest IRIs.
    for (i, n) in names.iter().enumerate() {
        let r = find(uf, i);
        if group_of_root[r] == u32::MAX {
            group_of_root[r] = classes.len() as u32;
            classes.push(ClassInfo { iris: Vec::new(), labels: Vec::new(), synonyms: Vec::new() });
        }
        let id = group_of_root[r];
        classes[id as usize].iris.push(n.as_ref().to_string());
        group_of.push(ClassId(id));
    }
    (classes, group_of)
}

/// The transitive reduction of a DAG's (child, parent) edges: (c, p) is
/// kept unless p is an ancestor of another parent of c. For each class, one
/// search upwards from its parents' parents marks what they reach, so the
/// cost is the (class, ancestor) pairs, bounded as the index bounds them.
fn transitive_reduction(
    class_count: usize,
    edges: &[(ClassId, ClassId)],
    max_pairs: usize,
) -> Result<Vec<(ClassId, ClassId)>, OntologyError> {
    let mut parents: Vec<Vec<ClassId>> = vec![Vec::new(); class_count];
    for &(c, p) in edges {
        parents[c.index()].push(p);
    }
    let mut mark = vec![usize::MAX; class_count];
    let mut kept = Vec::with_capacity(edges.len());
    let mut pairs = 0usize;
    for c in 0..class_count {
        let mut stack: Vec<ClassId> = parents[c].iter().flat_map(|p| parents[p.index()].iter().copied()).collect();
        while let Some(a) = stack.pop() {
            if mark[a.index()] == c {
                continue;
            }
            mark[a.index()] = c;
            pairs += 1;
            if pairs > max_pairs {
                return Err(semmap_core::semantics::TooManyAncestors { limit: max_pairs, class_count }.into());
            }
            stack.extend(parents[a.index()].iter().copied());
        }
        kept.extend(parents[c].iter().filter(|p| mark[p.index()] != c).map(|&p| (ClassId(c as u32), p)));
    }
    kept.sort_unstable();
    Ok(kept)
}

/// The representative of `x`'s group, halving the path on the way.
fn find(uf: &mut [usize], mut x: usize) -> usize {
    while uf[x] != x {
        uf[x] = uf[uf[x]];
        x = uf[x];
    }
    x
}

impl Ontology {
    /// Parse, validate and store an ontology in `graph` of `store`, replacing
    /// what the graph held. Validation and the index come first
    /// ([`Ontology::prepare`]), so a rejected ontology leaves `store`
    /// unchanged.
    pub fn load(store: &Store, graph: NamedNode, data: &[u8], format: RdfFormat) -> Result<Ontology, OntologyError> {
        let quads = parse_selected(data, format, &graph, DEFAULT_RDF_MAX_DEPTH, &[])?;
        // The index and the store's writes read the same parsed quads and
        // take about as long each (400,000 quads: about half a second), so
        // they run side by side: the writes go into a transaction on a
        // thread of its own, which commits only once the index has accepted
        // the ontology. A refused one drops the transaction, which rolls it
        // back: the store is left as it was.
        std::thread::scope(|scope| {
            let (verdict, accepted) = std::sync::mpsc::channel::<bool>();
            let graph_ref = GraphNameRef::NamedNode(graph.as_ref());
            let quads = &quads;
            let writer = std::thread::Builder::new()
                .name("semmap-store-write".into())
                .spawn_scoped(scope, move || -> Result<(), OntologyError> {
                    let mut tx = store.start_transaction()?;
                    tx.clear_graph(graph_ref)?;
                    tx.extend(quads.iter());
                    // A closed channel (the index panicked) is a refusal too.
                    if accepted.recv().unwrap_or(false) {
                        tx.commit()?;
                    }
                    Ok(())
                })
                .map_err(OntologyError::Thread)?;
            let ontology = Ontology::index_quads(quads, graph.clone(), Reasoning::None);
            // The writer may have stopped on a store error already: then
            // nobody receives, which is no fault of ours.
            let _ = verdict.send(ontology.is_ok());
            let written = writer.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic));
            let ontology = ontology?;
            written?;
            Ok(ontology)
        })
    }

    /// Parse and validate an ontology and build its index from the parsed
    /// quads, without storing it anywhere: the index and the quads (in
    /// `graph`) to store.
    /// Nested at most [`DEFAULT_RDF_MAX_DEPTH`] levels: see
    /// [`Ontology::prepare_with_limit`].
    pub fn prepare(data: &[u8], format: RdfFormat, graph: NamedNode) -> Result<(Ontology, Vec<Quad>), OntologyError> {
        Ontology::prepare_with_limit(data, format, graph, DEFAULT_RDF_MAX_DEPTH)
    }

    /// [`Ontology::prepare`] with the nesting limit of [`parse_with_limit`].
    pub fn prepare_with_limit(
        data: &[u8],
        format: RdfFormat,
        graph: NamedNode,
        max_depth: usize,
    ) -> Result<(Ontology, Vec<Quad>), OntologyError> {
        Ontology::prepare_selected(data, format, graph, max_depth, &[])
    }

    /// [`Ontology::prepare_with_limit`] taking a quad document's `graphs`
    /// as [`parse_selected`] does.
    pub fn prepare_selected(
        data: &[u8],
        format: RdfFormat,
        graph: NamedNode,
        max_depth: usize,
        graphs: &[String],
    ) -> Result<(Ontology, Vec<Quad>), OntologyError> {
        let quads = parse_selected(data, format, &graph, max_depth, graphs)?;
        let ontology = Ontology::index_quads(&quads, graph, Reasoning::None)?;
        Ok((ontology, quads))
    }

    /// [`Ontology::prepare_selected`] with reasoning at load: the document's
    /// quads plus what `reasoning` entails of its class structure
    /// ([`entailed_class_structure`]), indexed as
    /// [`Ontology::from_store_reasoned`] does, and their canonical hash
    /// (computed on a thread of its own, beside the index).
    pub fn prepare_reasoned(
        data: &[u8],
        format: RdfFormat,
        graph: NamedNode,
        max_depth: usize,
        graphs: &[String],
        reasoning: Reasoning,
    ) -> Result<Prepared, OntologyError> {
        let mut quads = parse_selected(data, format, &graph, max_depth, graphs)?;
        let mut added = 0;
        if reasoning != Reasoning::None {
            let classes: Vec<String> = Facts::from_quads(&quads).names.into_iter().map(str::to_string).collect();
            let entailed = entailed_class_structure(&quads, &classes, reasoning, &graph)?;
            added = entailed.len();
            quads.extend(entailed);
        }
        let (ontology, hash) = std::thread::scope(|scope| {
            // The hash does not depend on the index: on a 2-core machine the
            // two take about as long as the slower one.
            let hash = std::thread::Builder::new()
                .name("semmap-c14n".into())
                .spawn_scoped(scope, || canonical_hash(&quads))
                .map_err(OntologyError::Thread)?;
            let ontology = Ontology::index_quads(&quads, graph, reasoning);
            let hash = hash.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic));
            Ok::<_, OntologyError>((ontology?, hash?))
        })?;
        Ok(Prepared { ontology, quads, entailed: added, canonical_hash: hash })
    }

    /// The index of `quads` (all in `graph`), computed from the quads
    /// themselves ([`Facts::from_quads`]), no store.
    fn index_quads(quads: &[Quad], graph: NamedNode, reasoning: Reasoning) -> Result<Ontology, OntologyError> {
        Ontology::from_facts(Facts::from_quads(quads), graph, reasoning)
    }

    /// [`Ontology::load`] from a file; the format comes from its name unless
    /// given.
    pub fn load_file(
        store: &Store,
        graph: NamedNode,
        path: &Path,
        format: Option<RdfFormat>,
    ) -> Result<Ontology, OntologyError> {
        let (data, format) = read_document(path, format)?;
        Ontology::load(store, graph, &data, format)
    }

    /// Read, validate and index an ontology file without storing it (as
    /// [`Ontology::prepare`]); the format comes
    /// from its name unless given. For command-line tools and the simulator.
    pub fn read_file(path: &Path, format: Option<RdfFormat>) -> Result<Ontology, OntologyError> {
        let (data, format) = read_document(path, format)?;
        Ontology::read(&data, format)
    }

    /// [`Ontology::read_file`] from bytes already read (a bundled ontology).
    pub fn read(data: &[u8], format: RdfFormat) -> Result<Ontology, OntologyError> {
        Ok(Ontology::prepare(data, format, NamedNode::new_unchecked("urn:semmap:ontology:file"))?.0)
    }

    /// Build the index of an ontology already stored in `graph`.
    pub fn from_store(store: &Store, graph: NamedNode) -> Result<Ontology, OntologyError> {
        Ontology::from_store_reasoned(store, graph, Reasoning::None)
    }

    /// [`Ontology::from_store`] for a graph that holds what `reasoning`
    /// entailed as well ([`Ontology::prepare_reasoned`] stores it so). With
    /// reasoning, the graph's subclass edges include entailed shortcuts
    /// (`Room ⊑ Location` beside `Room ⊑ Space ⊑ Location`), so the direct
    /// parents are the transitive reduction of the class DAG: an edge c → p
    /// is dropped when p is also reached through another parent of c.
    /// Without, they are the asserted edges, as they always were.
    pub fn from_store_reasoned(
        store: &Store,
        graph: NamedNode,
        reasoning: Reasoning,
    ) -> Result<Ontology, OntologyError> {
        let facts = Facts::by_sparql(store, &graph)?;
        Ontology::from_facts(facts, graph, reasoning)
    }

    /// The index of an ontology from its queries' answers (however they
    /// were got: [`Facts`]).
    fn from_facts<S: AsRef<str>>(
        facts: Facts<S>,
        graph: NamedNode,
        reasoning: Reasoning,
    ) -> Result<Ontology, OntologyError> {
        let Facts { names, same, parents, labels: label_rows, expressions, header, triples } = facts;
        if names.is_empty() {
            return Err(OntologyError::NoClasses);
        }
        let pos: foldhash::HashMap<&str, usize> = names.iter().enumerate().map(|(i, n)| (n.as_ref(), i)).collect();
        let mut uf: Vec<usize> = (0..names.len()).collect();
        for (a, b) in &same {
            let (ra, rb) = (find(&mut uf, pos[a.as_ref()]), find(&mut uf, pos[b.as_ref()]));
            // The smaller index (the smaller IRI) stays the representative.
            uf[ra.max(rb)] = ra.min(rb);
        }
        // Groups of equivalent classes, then the direct-parent edges between
        // them. A subclass cycle means its classes are equivalent (A ⊑ B and
        // B ⊑ A give A ≡ B): its members are merged like owl:equivalentClass
        // ones and the edges made again, so published ontologies with such
        // cycles (DBpedia's) load. Contracting every strongly connected
        // component leaves a DAG, so one round does; the check stays.
        let mut cycle_warnings = Vec::new();
        let mut round = 0;
        let (classes, group_of, parent_edges) = loop {
            let (classes, group_of) = equivalence_groups(&names, &mut uf);
            let id_of = |iri: &S| pos.get(iri.as_ref()).map(|&i| group_of[i]);
            // Queries give (a, b) = (parent/ancestor, child/descendant).
            let mut edges: Vec<(ClassId, ClassId)> =
                parents.iter().filter_map(|(a, b)| Some((id_of(b)?, id_of(a)?))).filter(|(c, p)| c != p).collect();
            edges.sort_unstable();
            edges.dedup();
            let cycles = find_cycles(classes.len(), &edges);
            if cycles.is_empty() {
                break (classes, group_of, edges);
            }
            if round > 0 {
                return Err(OntologyError::Cycle {
                    classes: cycles[0].iter().map(|c| classes[c.index()].iris[0].clone()).collect(),
                });
            }
            round += 1;
            for cycle in &cycles {
                let mut members: Vec<&str> =
                    cycle.iter().flat_map(|c| classes[c.index()].iris.iter().map(String::as_str)).collect();
                members.sort_unstable();
                cycle_warnings.push(OntologyWarning::cycle_merged(members.iter().copied()));
                let first = pos[members[0]];
                for m in &members[1..] {
                    let (ra, rb) = (find(&mut uf, first), find(&mut uf, pos[*m]));
                    uf[ra.max(rb)] = ra.min(rb);
                }
            }
        };
        let mut classes = classes;
        let id_of = |iri: &str| pos.get(iri).map(|&i| group_of[i]);
        let by_iri: foldhash::HashMap<String, ClassId> =
            names.iter().zip(&group_of).map(|(n, &c)| (n.as_ref().to_string(), c)).collect();

        // The closure by breadth-first search over the parent edges, which is
        // what ancestor.rq defines; the property-path query itself costs about
        // the cube of the depth (2,000 levels: 28 s), the search O(pairs).
        let parent_edges = if reasoning == Reasoning::None {
            parent_edges
        } else {
            transitive_reduction(classes.len(), &parent_edges, MAX_ANCESTOR_PAIRS)?
        };
        let relations = RelationTable::from_parent_edges(classes.len(), &parent_edges, MAX_ANCESTOR_PAIRS)?;

        // Labels, plus each IRI's local name.
        let mut entries = Vec::new();
        for row in label_rows {
            let Some(class) = id_of(row.class.as_ref()) else { continue };
            let text = row.text.as_ref();
            // A label with nothing to match on ("   ", "--") could never be
            // resolved and would show as a blank name: ignore it.
            if !text.chars().any(|c| !c.is_whitespace() && c != '_' && c != '-') {
                continue;
            }
            let lang = row.lang.as_ref().to_ascii_lowercase();
            let pair = (text.to_string(), lang.clone());
            if row.kind == LabelKind::Label {
                classes[class.index()].labels.push(pair);
            } else {
                classes[class.index()].synonyms.push(pair);
            }
            entries.push(LabelEntry { class, text: text.to_string(), lang, kind: row.kind });
        }
        for (id, c) in classes.iter_mut().enumerate() {
            // The same text as two literals (`"1"^^xsd:integer` and
            // `"1"^^xsd:double`) is one label.
            c.labels.sort();
            c.labels.dedup();
            c.synonyms.sort();
            c.synonyms.dedup();
            for iri in &c.iris {
                let local = local_name(iri);
                entries.push(LabelEntry {
                    class: ClassId(id as u32),
                    text: local.to_string(),
                    lang: String::new(),
                    kind: LabelKind::LocalName,
                });
                for part in labels::or_alternatives(local) {
                    entries.push(LabelEntry {
                        class: ClassId(id as u32),
                        text: part,
                        lang: String::new(),
                        kind: LabelKind::LocalNamePart,
                    });
                }
            }
        }
        let labels = LabelIndex::new(entries);
        if !expressions.is_empty() {
            cycle_warnings.push(OntologyWarning::Expressions { kinds: expressions });
        }
        // Capped: one label shared by 10⁴ classes, or 10⁴ shared labels,
        // would otherwise make a list too large for every ListOntologies.
        let warnings = OntologyWarning::capped(cycle_warnings.into_iter().chain(labels.ambiguous().into_iter().map(
            |(label, ids)| {
                OntologyWarning::ambiguous_label(&label, ids.iter().map(|c| classes[c.index()].iris[0].as_str()))
            },
        )));

        let (iri, version) = header;
        // The own namespace: the one most class IRIs are in (the smallest of
        // equal counts), so Brick's is Brick's and not REC's it imports.
        let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
        for c in &classes {
            for iri in &c.iris {
                *counts.entry(namespace_of(iri)).or_default() += 1;
            }
        }
        let own_namespace = counts.iter().max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(a.0))).map(|(ns, _)| ns.to_string());
        Ok(Ontology {
            graph,
            iri,
            version,
            classes,
            by_iri,
            labels,
            relations,
            warnings,
            triples,
            reasoning,
            own_namespace,
            preferred_namespaces: Vec::new(),
        })
    }

    /// The reasoning its graph was loaded with.
    pub fn reasoning(&self) -> Reasoning {
        self.reasoning
    }

    /// The named graph holding it.
    pub fn graph(&self) -> &NamedNode {
        &self.graph
    }
    /// The `owl:Ontology` IRI, if declared.
    pub fn iri(&self) -> Option<&str> {
        self.iri.as_deref()
    }
    /// `owl:versionInfo`, if declared.
    pub fn version(&self) -> Option<&str> {
        self.version.as_deref()
    }
    /// Number of triples in its graph.
    pub fn triple_count(&self) -> usize {
        self.triples
    }
    /// All classes, indexed by [`ClassId`].
    pub fn classes(&self) -> &[ClassInfo] {
        &self.classes
    }
    /// Warnings found on load.
    pub fn warnings(&self) -> &[OntologyWarning] {
        &self.warnings
    }
    /// The relation index.
    pub fn relations(&self) -> &RelationTable {
        &self.relations
    }
    /// The label index.
    pub fn labels(&self) -> &LabelIndex {
        &self.labels
    }
    /// Canonical IRI of a class.
    pub fn class_iri(&self, class: ClassId) -> &str {
        &self.classes[class.index()].iris[0]
    }
    /// The class an IRI belongs to.
    pub fn class_of_iri(&self, iri: &str) -> Option<ClassId> {
        self.by_iri.get(iri).copied()
    }
    /// The longest chain from any class to a root.
    pub fn max_depth(&self) -> u32 {
        self.relations.max_depth()
    }

    /// A class's `rdfs:label` in `lang` (else English, else any, else its
    /// local name, else, when that is empty, its IRI). Labels with nothing
    /// but white space, `_` and `-` were dropped on load.
    pub fn display_label(&self, class: ClassId, lang: Option<&str>) -> &str {
        let c = &self.classes[class.index()];
        let pick = |l: &str| c.labels.iter().find(|(_, x)| x == l).map(|(t, _)| t.as_str());
        lang.and_then(pick)
            .or_else(|| pick("en"))
            .or_else(|| pick(""))
            .or_else(|| c.labels.first().map(|(t, _)| t.as_str()))
            .unwrap_or_else(|| match local_name(&c.iris[0]) {
                "" => &c.iris[0],
                name => name,
            })
    }

    /// The namespace most of its classes' IRIs are in.
    pub fn own_namespace(&self) -> Option<&str> {
        self.own_namespace.as_deref()
    }

    /// The namespaces whose class wins a label several classes share, in
    /// order: the ones it was given ([`Ontology::with_preferred_namespaces`]),
    /// else its own namespace.
    pub fn preferred_namespaces(&self) -> Vec<&str> {
        if self.preferred_namespaces.is_empty() {
            self.own_namespace.iter().map(String::as_str).collect()
        } else {
            self.preferred_namespaces.iter().map(String::as_str).collect()
        }
    }

    /// The same ontology with `namespaces` preferred (empty: its own).
    pub fn with_preferred_namespaces(mut self, namespaces: Vec<String>) -> Ontology {
        self.preferred_namespaces = namespaces;
        self
    }

    /// Classes that a label (or a full IRI) names, best first (the rule's
    /// pick first: see [`Ontology::resolve_label`]); an unknown label is an
    /// error with the closest known labels.
    pub fn resolve(&self, label: &str, preferred_lang: Option<&str>) -> Result<Vec<ClassId>, OntologyError> {
        Ok(self.resolve_label(label, preferred_lang)?.classes)
    }

    /// What a label names, under the ambiguity rule: the classes of the
    /// best rank (preferred language, then no language, then another; then
    /// `rdfs:label`, `skos:prefLabel`, local name, `skos:altLabel`, a local
    /// name's "Or" part) are the ones it names equally. Equivalent classes
    /// are one class already, so a label they share is no ambiguity. When
    /// several remain, the first preferred namespace
    /// ([`Ontology::preferred_namespaces`]) holding exactly one of them
    /// picks it; when none does, the label is ambiguous and
    /// [`Ontology::resolve_one`] refuses it, never picking silently. A full
    /// IRI names its class.
    pub fn resolve_label(&self, label: &str, preferred_lang: Option<&str>) -> Result<Resolved, OntologyError> {
        if normalize(label).is_empty() {
            return Err(OntologyError::EmptyLabel { label: label.to_string() });
        }
        if let Some(id) = self.class_of_iri(label.trim()) {
            return Ok(Resolved { classes: vec![id], ambiguous: Vec::new() });
        }
        let ranked = self.labels.lookup_ranked(label, preferred_lang);
        let Some(&(best, _)) = ranked.first() else {
            return Err(OntologyError::UnknownLabel {
                label: label.to_string(),
                suggestions: self.labels.suggest(label, 3),
            });
        };
        let mut classes: Vec<ClassId> = ranked.iter().map(|(_, c)| *c).collect();
        let tier: Vec<ClassId> = ranked.iter().take_while(|(r, _)| *r == best).map(|(_, c)| *c).collect();
        if tier.len() == 1 {
            return Ok(Resolved { classes, ambiguous: Vec::new() });
        }
        for ns in self.preferred_namespaces() {
            let inside: Vec<ClassId> = tier
                .iter()
                .copied()
                .filter(|c| self.classes[c.index()].iris.iter().any(|iri| iri.starts_with(ns)))
                .collect();
            if let [pick] = inside[..] {
                classes.retain(|c| *c != pick);
                classes.insert(0, pick);
                return Ok(Resolved { classes, ambiguous: Vec::new() });
            }
        }
        Ok(Resolved { classes, ambiguous: tier })
    }

    /// The one class a label names: [`Ontology::resolve_label`]'s pick, or
    /// [`OntologyError::AmbiguousLabel`] with the candidates when it makes
    /// none.
    pub fn resolve_one(&self, label: &str, preferred_lang: Option<&str>) -> Result<ClassId, OntologyError> {
        let resolved = self.resolve_label(label, preferred_lang)?;
        if resolved.ambiguous.is_empty() {
            return Ok(resolved.classes[0]);
        }
        Err(OntologyError::AmbiguousLabel {
            label: label.to_string(),
            candidates: resolved.ambiguous.iter().take(10).map(|c| self.class_iri(*c).to_string()).collect(),
            count: resolved.ambiguous.len(),
            preferred: self.preferred_namespaces().into_iter().map(str::to_string).collect(),
        })
    }
}

impl ClassRelations for Ontology {
    fn class_count(&self) -> usize {
        self.classes.len()
    }
    fn relate(&self, a: ClassId, b: ClassId) -> Relation {
        self.relations.relate(a, b)
    }
}

/// What `a` is to `b`, asked of the store pair by pair with the SPARQL
/// definitions (no index). Slow; the reference the index is tested against.
pub fn relation_by_sparql(store: &Store, graph: &NamedNode, a: &str, b: &str) -> Result<Relation, OntologyError> {
    let node = |iri: &str| NamedNode::new(iri).map(Term::NamedNode).map_err(|e| OntologyError::Query(e.to_string()));
    let (ta, tb) = (node(a)?, node(b)?);
    let ab = [("a", ta.clone()), ("b", tb.clone())];
    let ba = [("a", tb), ("b", ta)];
    let hops = |bind: &[(&str, Term)]| -> Result<Option<u32>, OntologyError> {
        if !sparql::ask(store, graph, sparql::ANCESTOR, bind)? {
            return Ok(None);
        }
        // The shortest chain is at most the number of classes long.
        for k in 1..=100_000u32 {
            if sparql::ask(store, graph, &sparql::ancestor_at_hops(k), bind)? {
                return Ok(Some(k));
            }
        }
        Ok(None)
    };
    let facts = RelationFacts {
        same: a == b || sparql::ask(store, graph, sparql::SAME, &ab)?,
        a_parent_of_b: sparql::ask(store, graph, sparql::PARENT, &ab)?,
        b_parent_of_a: sparql::ask(store, graph, sparql::PARENT, &ba)?,
        sibling: sparql::ask(store, graph, sparql::SIBLING, &ab)?,
        a_above_b_hops: hops(&ab)?,
        b_above_a_hops: hops(&ba)?,
    };
    Ok(facts.relation())
}

#[cfg(test)]
mod tests {
    use oxigraph::io::{JsonLdProfileSet, RdfFormat};
    use oxigraph::model::{BlankNode, GraphName, Literal, NamedNode, Quad};
    use oxigraph::store::Store;

    use super::*;

    const PREFIXES: &str = "@prefix owl: <http://www.w3.org/2002/07/owl#> .\n\
        @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n\
        @prefix skos: <http://www.w3.org/2004/02/skos/core#> .\n\
        @prefix x: <http://x/> .\n";

    fn graph() -> NamedNode {
        NamedNode::new_unchecked("urn:semmap:test:unit")
    }

    fn turtle(body: &str) -> Ontology {
        let text = format!("{PREFIXES}{body}");
        Ontology::prepare(text.as_bytes(), RdfFormat::Turtle, graph()).unwrap_or_else(|e| panic!("{e}")).0
    }

    /// The index from the quads and the one from SPARQL on a store holding
    /// them, for a document.
    fn both_ways(data: &[u8], format: RdfFormat) -> (Result<Ontology, String>, Result<Ontology, String>) {
        let quads = parse(data, format, &graph()).unwrap();
        let from_quads = Ontology::index_quads(&quads, graph(), Reasoning::None).map_err(|e| e.to_string());
        let store = Store::new().unwrap();
        store.extend(quads).unwrap();
        (from_quads, Ontology::from_store(&store, graph()).map_err(|e| e.to_string()))
    }

    /// Every document of a known format in `ontologies/` and `tests/data/`.
    fn shipped_documents() -> Vec<(std::path::PathBuf, Vec<u8>, RdfFormat)> {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let mut out = Vec::new();
        for dir in ["ontologies", "tests/data"] {
            for entry in std::fs::read_dir(root.join(dir)).unwrap() {
                let path = entry.unwrap().path();
                let Ok(format) = format_from_name(&path.to_string_lossy()) else { continue };
                let data = std::fs::read(&path).unwrap();
                out.push((path, data, format));
            }
        }
        out
    }

    #[test]
    fn the_index_from_quads_is_the_index_by_sparql_on_every_shipped_ontology() {
        let mut checked = 0;
        for (path, data, format) in shipped_documents() {
            if parse(&data, format, &graph()).is_err() {
                continue;
            }
            let (a, b) = both_ways(&data, format);
            assert_eq!(a, b, "{}", path.display());
            checked += 1;
        }
        assert!(checked >= 6, "only {checked} documents");
    }

    #[test]
    fn the_index_from_quads_is_the_index_by_sparql_on_the_corner_cases() {
        // Equivalence through owl:Thing and a blank node, a subclass cycle,
        // a class equivalent to its own parent, expressions of several kinds
        // (a restriction with a union too counts as a restriction), a
        // repeated triple, a self-subclass, two headers with two versions
        // each, a label on a non-class, labels with and without languages,
        // typed literals the store keeps as values (and one it cannot).
        let body = r#"
            <http://x/o2> a owl:Ontology ; owl:versionInfo "2" , "10" .
            <http://x/o1> a owl:Ontology ; owl:versionInfo "b" , "a" .
            _:o a owl:Ontology ; owl:versionInfo "0" .
            x:A owl:equivalentClass owl:Thing . x:B owl:equivalentClass owl:Thing .
            x:C owl:equivalentClass _:e . _:e owl:equivalentClass x:D .
            x:E rdfs:subClassOf x:A . x:E rdfs:subClassOf x:A . x:F rdfs:subClassOf owl:Thing .
            x:G rdfs:subClassOf x:H . x:H rdfs:subClassOf x:I . x:I rdfs:subClassOf x:G . x:I rdfs:subClassOf x:C .
            x:J rdfs:subClassOf x:J . x:K owl:equivalentClass x:L . x:K rdfs:subClassOf x:L .
            x:M rdfs:subClassOf [ a owl:Restriction ; owl:unionOf (x:A x:B) ] , [ owl:unionOf (x:C x:D) ] ,
                [ owl:intersectionOf (x:E x:F) ] , [ owl:complementOf x:E ] , [ owl:oneOf (x:n) ] , [ rdfs:label "odd" ] .
            x:N a rdfs:Class ; rdfs:label "Room"@en , "Room"@EN-gb , "stanza"@it , "  " ; skos:altLabel "chamber" .
            x:P skos:prefLabel "not a class" . _:q rdfs:subClassOf x:N . x:R rdfs:subClassOf _:q .
            x:S rdfs:subClassOf "literal" . x:T owl:equivalentClass "lit" .
            x:N rdfs:label "01"^^<http://www.w3.org/2001/XMLSchema#integer> , "1"^^<http://www.w3.org/2001/XMLSchema#integer> ,
                "1"^^<http://www.w3.org/2001/XMLSchema#boolean> , "1.0E0"^^<http://www.w3.org/2001/XMLSchema#double> ,
                "1e0"^^<http://www.w3.org/2001/XMLSchema#double> , "2020-01-01T00:00:00+00:00"^^<http://www.w3.org/2001/XMLSchema#dateTime> ,
                "2020-01-01T00:00:00Z"^^<http://www.w3.org/2001/XMLSchema#dateTime> , "abc"^^<http://www.w3.org/2001/XMLSchema#integer> .
            <http://x/o1> owl:versionInfo "01"^^<http://www.w3.org/2001/XMLSchema#integer> .
        "#;
        let text = format!("{PREFIXES}{body}");
        let (a, b) = both_ways(text.as_bytes(), RdfFormat::Turtle);
        let a = a.unwrap();
        assert_eq!(Ok(&a), b.as_ref());
        // The header is the smallest IRI with its smallest version, as
        // stored ("01"^^xsd:integer is kept as its value, "1").
        assert_eq!((a.iri(), a.version()), (Some("http://x/o1"), Some("1")));
        let n = a.class_of_iri("http://x/N").unwrap();
        assert!(a.classes()[n.index()].labels.contains(&("true".to_string(), String::new())));
        assert_eq!(a.class_of_iri("http://x/A"), a.class_of_iri("http://x/B"));
        assert_eq!(a.class_of_iri("http://x/C"), a.class_of_iri("http://x/D"));
        assert_eq!(a.class_of_iri("http://x/G"), a.class_of_iri("http://x/I"));
        assert!(a.warnings().iter().any(|w| matches!(w, OntologyWarning::Expressions { .. })), "{:?}", a.warnings());
        // No class at all, either way: the same refusal.
        let (a, b) = both_ways(format!("{PREFIXES}x:a rdfs:label \"a\" .").as_bytes(), RdfFormat::Turtle);
        assert!(a.is_err());
        assert_eq!(a, b);
    }

    #[test]
    fn the_index_from_quads_is_the_index_by_sparql_on_random_ontologies() {
        use rand::{Rng, SeedableRng};
        // Small random graphs over a few names, so that equivalences,
        // cycles, blank nodes, owl:Thing and shared labels collide often.
        let nodes = [
            "x:A",
            "x:B",
            "x:C",
            "x:D",
            "x:E",
            "x:F",
            "owl:Thing",
            "owl:Nothing",
            "rdfs:Resource",
            "_:b1",
            "_:b2",
            "[]",
        ];
        let predicates = [
            "rdfs:subClassOf",
            "rdfs:subClassOf",
            "rdfs:subClassOf",
            "owl:equivalentClass",
            "owl:equivalentClass",
            "a",
            "rdfs:label",
            "skos:altLabel",
            "skos:prefLabel",
            "owl:unionOf",
            "owl:versionInfo",
        ];
        let objects = [
            "owl:Class",
            "rdfs:Class",
            "owl:Restriction",
            "owl:Ontology",
            "\"room\"@en",
            "\"Room\"",
            "\"A\"",
            "\"01\"^^<http://www.w3.org/2001/XMLSchema#integer>",
            "\"1\"^^<http://www.w3.org/2001/XMLSchema#boolean>",
        ];
        let mut accepted = 0;
        for seed in 0..400u64 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let mut body = String::new();
            for _ in 0..rng.random_range(1..14) {
                let s = nodes[rng.random_range(0..nodes.len() - 1)];
                let p = predicates[rng.random_range(0..predicates.len())];
                let o = if rng.random_bool(0.7) {
                    nodes[rng.random_range(0..nodes.len())]
                } else {
                    objects[rng.random_range(0..objects.len())]
                };
                body.push_str(&format!("{s} {p} {o} .\n"));
            }
            let text = format!("{PREFIXES}{body}");
            let (a, b) = both_ways(text.as_bytes(), RdfFormat::Turtle);
            assert_eq!(a, b, "seed {seed}:\n{body}");
            accepted += usize::from(a.is_ok());
        }
        assert!(accepted > 100, "only {accepted} of 400 accepted");
    }

    #[test]
    fn a_label_shared_across_namespaces_goes_to_the_preferred_one_or_is_refused() {
        // Brick's case: "Room" in Brick's namespace (most classes) and in
        // REC's it imports; "Zone" twice in Brick's own; "Space" shared by
        // equivalent classes.
        let o = turtle(
            r#"
            @prefix b: <https://brickschema.org/schema/Brick#> .
            @prefix rec: <https://w3id.org/rec#> .
            b:Location a owl:Class . b:Room rdfs:subClassOf b:Location ; rdfs:label "Room" .
            b:Zone1 rdfs:subClassOf b:Location ; rdfs:label "Zone" . b:Zone2 rdfs:subClassOf b:Location ; rdfs:label "Zone" .
            rec:Room a owl:Class ; rdfs:label "Room" . rec:Space a owl:Class ; rdfs:label "Space" .
            b:Space owl:equivalentClass rec:Space ; rdfs:label "Space" .
            "#,
        );
        let id = |iri: &str| o.class_of_iri(iri).unwrap();
        assert_eq!(o.own_namespace(), Some("https://brickschema.org/schema/Brick#"));
        assert_eq!(o.resolve_one("room", None).unwrap(), id("https://brickschema.org/schema/Brick#Room"));
        assert_eq!(o.resolve("room", None).unwrap()[0], id("https://brickschema.org/schema/Brick#Room"));
        assert_eq!(o.resolve_one("space", None).unwrap(), id("https://w3id.org/rec#Space"));
        // Two classes of the own namespace: nothing to prefer, refused with both.
        let resolved = o.resolve_label("zone", None).unwrap();
        assert_eq!(resolved.ambiguous.len(), 2);
        match o.resolve_one("zone", None) {
            Err(OntologyError::AmbiguousLabel { candidates, count: 2, preferred, .. }) => {
                assert_eq!(
                    candidates,
                    ["https://brickschema.org/schema/Brick#Zone1", "https://brickschema.org/schema/Brick#Zone2"]
                );
                assert_eq!(preferred, ["https://brickschema.org/schema/Brick#"]);
            }
            other => panic!("{other:?}"),
        }
        // An IRI always names its class.
        assert_eq!(
            o.resolve_one("https://brickschema.org/schema/Brick#Zone2", None).unwrap(),
            id("https://brickschema.org/schema/Brick#Zone2")
        );
        // Preferring REC's namespace moves "Room" there; a namespace with
        // neither candidate is passed over.
        let rec = o
            .clone()
            .with_preferred_namespaces(vec!["https://example.org/none#".into(), "https://w3id.org/rec#".into()]);
        assert_eq!(rec.resolve_one("Room", None).unwrap(), id("https://w3id.org/rec#Room"));
        // With no namespace holding exactly one, refused.
        let none = o.with_preferred_namespaces(vec!["https://example.org/none#".into()]);
        assert!(matches!(none.resolve_one("Room", None), Err(OntologyError::AmbiguousLabel { count: 2, .. })));
    }

    #[test]
    fn owl_thing_never_becomes_a_class_through_equivalence() {
        let o = turtle(
            "x:A owl:equivalentClass owl:Thing .\n\
             owl:Thing owl:equivalentClass x:D ; rdfs:label \"thing\" .\n\
             x:B rdfs:subClassOf x:A ; owl:equivalentClass rdfs:Resource .\n\
             x:C rdfs:subClassOf x:B ; owl:equivalentClass owl:Nothing .\n",
        );
        for iri in NOT_CLASSES {
            assert_eq!(o.class_of_iri(iri), None, "{iri} became a class");
        }
        for class in o.classes() {
            assert!(class.iris.iter().all(|iri| !NOT_CLASSES.contains(&iri.as_str())), "{class:?}");
        }
        // A and D are both equivalent to owl:Thing, hence the same class;
        // B and C are classes of their own.
        let (a, b, c) = (o.class_of_iri("http://x/A"), o.class_of_iri("http://x/B"), o.class_of_iri("http://x/C"));
        assert!(a.is_some() && b.is_some() && c.is_some());
        assert_eq!(o.class_of_iri("http://x/D"), a);
        assert_eq!(o.classes().len(), 3);
        // owl:Thing's label names nothing.
        assert!(o.resolve("thing", None).is_err());
    }

    #[test]
    fn blank_labels_are_neither_indexed_nor_displayed() {
        let o = turtle(
            "x:Room a owl:Class ; rdfs:label \"   \" , \"\\t\\n\"@en ; skos:prefLabel \" \" ; skos:altLabel \"--\" .\n\
             x:Hall a owl:Class ; rdfs:label \"  \"@it , \"Hall way\" .\n",
        );
        let room = o.class_of_iri("http://x/Room").unwrap();
        let hall = o.class_of_iri("http://x/Hall").unwrap();
        assert!(o.classes()[room.index()].labels.is_empty(), "{:?}", o.classes()[room.index()]);
        assert!(o.classes()[room.index()].synonyms.is_empty());
        assert_eq!(o.display_label(room, None), "Room");
        assert_eq!(o.display_label(room, Some("en")), "Room");
        assert_eq!(o.display_label(hall, Some("it")), "Hall way");
        assert_eq!(o.classes()[hall.index()].labels, vec![("Hall way".to_string(), String::new())]);
        assert!(matches!(o.resolve("   ", None), Err(OntologyError::EmptyLabel { .. })));
    }

    #[test]
    fn a_class_whose_local_name_is_empty_displays_its_iri() {
        let o = turtle("<http://x/room/> a owl:Class .\n");
        assert_eq!(o.display_label(ClassId(0), None), "http://x/room/");
    }

    #[test]
    fn warnings_are_capped_in_number_and_size() {
        // One label shared by 1,000 classes with 2 KB IRIs, then 300 labels
        // shared by two classes each.
        const TYPE: &str = "<http://www.w3.org/1999/02/22-rdf-syntax-ns#type>";
        let long = "l".repeat(2_000);
        let mut doc = String::new();
        for i in 0..1_000 {
            doc.push_str(&format!(
                "<http://x/{long}{i}> <http://www.w3.org/2000/01/rdf-schema#label> \"aaa room\" .\n"
            ));
        }
        for i in 0..300 {
            for j in 0..2 {
                doc.push_str(&format!(
                    "<http://x/c{i}-{j}> <http://www.w3.org/2000/01/rdf-schema#label> \"label {i:03}\" .\n"
                ));
            }
        }
        doc.push_str("<http://x/c0-0> <http://www.w3.org/2000/01/rdf-schema#subClassOf> <http://x/c0-1> .\n");
        for i in 0..1_000 {
            doc.push_str(&format!("<http://x/{long}{i}> {TYPE} <http://www.w3.org/2002/07/owl#Class> .\n"));
        }
        for i in 0..300 {
            for j in 0..2 {
                doc.push_str(&format!("<http://x/c{i}-{j}> {TYPE} <http://www.w3.org/2002/07/owl#Class> .\n"));
            }
        }
        let (o, _) = Ontology::prepare(doc.as_bytes(), RdfFormat::NTriples, graph()).unwrap();
        let warnings = o.warnings();
        assert_eq!(warnings.len(), MAX_WARNINGS + 1);
        assert_eq!(warnings.last(), Some(&OntologyWarning::More { count: 301 - MAX_WARNINGS }));
        assert_eq!(warnings.last().unwrap().to_string(), format!("... and {} more warnings", 301 - MAX_WARNINGS));
        let OntologyWarning::AmbiguousLabel { label, classes, count } = &warnings[0] else { panic!("{warnings:?}") };
        assert_eq!((label.as_str(), classes.len(), *count), ("aaaroom", MAX_WARNING_CLASSES, 1_000));
        let text = warnings[0].to_string();
        assert!(text.starts_with("label \"aaaroom\" names 1000 classes: http://x/lll"), "{text}");
        assert!(text.ends_with(" and 997 more"), "{text}");
        let total: usize = warnings.iter().map(|w| w.to_string().len()).sum();
        assert!(warnings.iter().all(|w| w.to_string().len() <= MAX_WARNING_BYTES), "{warnings:?}");
        assert!(total <= (MAX_WARNINGS + 1) * MAX_WARNING_BYTES);
        assert_eq!(warnings[1].to_string(), "label \"label000\" names 2 classes: http://x/c0-0, http://x/c0-1");
    }

    #[test]
    fn a_long_label_is_cut_at_a_character_boundary() {
        let label = "é".repeat(500);
        let w = OntologyWarning::ambiguous_label(&label, ["http://x/a", "http://x/b"].into_iter());
        let OntologyWarning::AmbiguousLabel { label: cut, .. } = &w else { unreachable!() };
        assert!(cut.len() <= MAX_WARNING_BYTES / 5 && cut.ends_with('…'), "{cut}");
        assert!(w.to_string().len() <= MAX_WARNING_BYTES);
        assert!(w.to_string().ends_with("http://x/a, http://x/b"), "{w}");
    }

    #[test]
    fn too_deep_names_the_limit_and_its_setting() {
        let doc = format!("{}1{}", "[".repeat(65), "]".repeat(65));
        let e = parse(doc.as_bytes(), RdfFormat::JsonLd { profile: JsonLdProfileSet::empty() }, &graph()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "JSON-LD content nests 65 levels of JSON objects/arrays; the limit is 64 (rdf_max_depth)"
        );
        let e = parse_with_limit(b"<x:a> <x:b> ( ( ( 1 ) ) ) .", RdfFormat::Turtle, &graph(), 2).unwrap_err();
        assert!(matches!(e, OntologyError::TooDeep { depth: 3, limit: 2, .. }), "{e}");
        assert!(e.to_string().ends_with("the limit is 2 (rdf_max_depth)"), "{e}");
        // A limit above the largest honoured is lowered to it.
        let doc = "[".repeat(MAX_RDF_MAX_DEPTH + 1);
        let e = parse_with_limit(doc.as_bytes(), RdfFormat::Turtle, &graph(), usize::MAX).unwrap_err();
        assert!(matches!(e, OntologyError::TooDeep { limit: MAX_RDF_MAX_DEPTH, .. }), "{e}");
    }

    #[test]
    fn trig_and_n3_are_checked_ntriples_has_nothing_to_check() {
        let trig = "GRAPH <http://x/g> { <http://x/a> <http://x/b> [ <http://x/c> [ ] ] }";
        assert_eq!(nesting_depth(trig.as_bytes(), RdfFormat::TriG).unwrap(), 3);
        assert!(matches!(
            check_depth(trig.as_bytes(), RdfFormat::TriG, 2),
            Err(OntologyError::TooDeep { depth: 3, .. })
        ));
        let n3 = "{ <http://x/a> <http://x/b> ( { } ) } => { } .";
        assert_eq!(nesting_depth(n3.as_bytes(), RdfFormat::N3).unwrap(), 3);
        assert_eq!(nesting_depth(b"[[[[[[[[", RdfFormat::NTriples).unwrap(), 0);
        assert!(check_depth(b"[[[[[[[[", RdfFormat::NQuads, 1).is_ok());
    }

    /// Every ontology in `ontologies/` and `tests/data/` nests far below the
    /// default limit (this is what the default was chosen on).
    #[test]
    fn shipped_ontologies_nest_a_few_levels() {
        let documents = shipped_documents();
        for (path, data, format) in &documents {
            let depth = nesting_depth(data, *format).unwrap();
            assert!(depth <= 4, "{} nests {depth} levels", path.display());
        }
        assert!(documents.len() >= 3);
    }

    /// An exported map (oxigraph's JSON-LD of a graph with IRIs, blank
    /// nodes, typed and language-tagged literals), as ExportMap writes it
    /// and ImportMap reads it back, nests a few levels and buffers little.
    #[test]
    fn exported_json_ld_nests_a_few_levels() {
        let store = Store::new().unwrap();
        let g = GraphName::NamedNode(graph());
        let smm = |l: &str| NamedNode::new_unchecked(format!("https://w3id.org/semmap/vocab#{l}"));
        for i in 0..50 {
            let place = NamedNode::new_unchecked(format!("urn:semmap:session:s:place:{i}"));
            let pose = BlankNode::default();
            for q in [
                Quad::new(
                    place.clone(),
                    smm("label"),
                    Literal::new_language_tagged_literal_unchecked("bar", "en"),
                    g.clone(),
                ),
                Quad::new(
                    place.clone(),
                    smm("x"),
                    Literal::new_typed_literal("1.5", oxigraph::model::vocab::xsd::DOUBLE),
                    g.clone(),
                ),
                Quad::new(place.clone(), smm("pose"), pose.clone(), g.clone()),
                Quad::new(pose, smm("y"), Literal::from(2), g.clone()),
                Quad::new(place, oxigraph::model::vocab::rdf::TYPE, smm("Place"), g.clone()),
            ] {
                store.insert(&q).unwrap();
            }
        }
        let format = RdfFormat::JsonLd { profile: JsonLdProfileSet::empty() };
        let mut graph_dump = Vec::new();
        store.dump_graph_to_writer(graph().as_ref(), format, &mut graph_dump).unwrap();
        let mut dataset_dump = Vec::new();
        store.dump_to_writer(format, &mut dataset_dump).unwrap();
        for dump in [&graph_dump, &dataset_dump] {
            let depth = nesting_depth(dump, format).unwrap();
            assert!((2..=6).contains(&depth), "{depth}: {}", String::from_utf8_lossy(dump));
            assert!(jsonld_buffered_bytes(dump) <= dump.len() + 1_000);
        }
        // (The dataset has a named graph, which parse refuses as such.)
        assert_eq!(parse(&graph_dump, format, &graph()).unwrap().len(), 250);
    }
}

//! Errors of loading, validating and querying an ontology.

/// Everything that can go wrong with an ontology. Each variant names what is
/// wrong so that a caller (CLI, gRPC) can show it as it is.
#[derive(Debug, thiserror::Error)]
pub enum OntologyError {
    /// `graphs` were given for a format that has no graphs.
    #[error("graphs can be chosen only from an N-Quads or TriG document, not from {format}")]
    GraphsOfTriples {
        /// The document's format.
        format: String,
    },
    /// A graph to take is not in the document.
    #[error("graph {graph:?} is not in the document; it has {found:?} (\"\" is the default graph)")]
    UnknownGraph {
        /// The graph asked for.
        graph: String,
        /// The first graphs the document has.
        found: Vec<String>,
    },
    /// The bytes are not RDF in the given format.
    #[error("not valid {format}: {}{message}", position(*line, *column))]
    Syntax {
        /// Format the data was parsed as.
        format: String,
        /// 1-based line of the error (0 when the parser gives none).
        line: u64,
        /// 1-based column of the error (0 when the parser gives none).
        column: u64,
        /// The parser's message.
        message: String,
    },
    /// No RDF format is known for this file name or format name.
    #[error(
        "unknown RDF format {name:?}: use turtle, rdfxml, ntriples or jsonld (or a .ttl, .rdf, .owl, .nt, .jsonld file)"
    )]
    UnknownFormat {
        /// The name or file extension that was given.
        name: String,
    },
    /// The document is refused before parsing because parsing it is unsafe.
    #[error("refused: {reason}")]
    Unsafe {
        /// Why.
        reason: String,
    },
    /// The document nests deeper than the limit; refused by a scan of the
    /// bytes before any parser runs (see [`super::check_depth`]).
    #[error(
        "{format} content nests {depth} levels of {nesting}; the limit is {limit} ({setting})",
        setting = super::RDF_MAX_DEPTH_SETTING
    )]
    TooDeep {
        /// Format the data was to be parsed as.
        format: String,
        /// What nests in that format (e.g. "JSON objects/arrays").
        nesting: &'static str,
        /// The deepest nesting found.
        depth: usize,
        /// The limit in force.
        limit: usize,
    },
    /// The graph parsed but declares or uses no class.
    #[error("the ontology has no classes (no owl:Class, rdfs:Class or rdfs:subClassOf)")]
    NoClasses,
    /// rdfs:subClassOf goes round in a circle.
    #[error("rdfs:subClassOf cycle through {}", classes.join(" -> "))]
    Cycle {
        /// IRIs of the classes in the cycle.
        classes: Vec<String>,
    },
    /// The subclass hierarchy is too deep or too tangled to index: its
    /// closure would hold more (class, ancestor) pairs than allowed.
    #[error("too large to index: {0} (a chain of n classes has n(n-1)/2)")]
    TooLarge(#[from] semmap_core::semantics::TooManyAncestors),
    /// A label matches no class.
    #[error("unknown label {}{}", semmap_core::shown(label), suggest(suggestions))]
    UnknownLabel {
        /// What was asked for.
        label: String,
        /// The closest known labels, best first.
        suggestions: Vec<String>,
    },
    /// A label names several classes equally (same language rank and label
    /// kind) and the preferred namespaces pick none of them: the caller must
    /// say which (by IRI), or the ontology be loaded with
    /// `preferred_namespaces`.
    #[error(
        "label {} names {count} classes equally: {}{}; name one by its IRI, or load the ontology with \
         preferred_namespaces naming the namespace to prefer (now: {})",
        semmap_core::shown(label),
        candidates.join(", "),
        if *count > candidates.len() { ", ..." } else { "" },
        if preferred.is_empty() { "none".to_string() } else { preferred.join(" ") }
    )]
    AmbiguousLabel {
        /// What was asked for.
        label: String,
        /// The classes it names equally (canonical IRIs; at most 10).
        candidates: Vec<String>,
        /// How many classes it names equally.
        count: usize,
        /// The namespaces that were tried, in order.
        preferred: Vec<String>,
    },
    /// A label is empty or only white space.
    #[error("empty label {}", semmap_core::shown(label))]
    EmptyLabel {
        /// What was given.
        label: String,
    },
    /// Reading a file failed.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The store failed (disk, RocksDB).
    #[error("storage error: {0}")]
    Storage(#[from] oxigraph::store::StorageError),
    /// No thread could be started for a parser (out of threads or memory).
    #[error("no thread to parse JSON-LD on: {0}")]
    Thread(#[source] std::io::Error),
    /// The graph could not be canonicalised (RDFC-1.0): its blank nodes are
    /// too symmetric to label within the algorithm's limits.
    #[error("the content cannot be canonicalised (RDFC-1.0): {reason}")]
    Canonical {
        /// What the canonicalisation reported.
        reason: String,
    },
    /// Reasoning at load was refused or failed.
    #[error("reasoning {level} at load: {reason}")]
    Reasoning {
        /// The level asked for (`rdfs`, `owl-rl`).
        level: &'static str,
        /// Why.
        reason: String,
    },
    /// A built-in query failed to run; a bug or a storage fault.
    #[error("query error: {0}")]
    Query(String),
}

fn position(line: u64, column: u64) -> String {
    if line == 0 { String::new() } else { format!("line {line}, column {column}: ") }
}

fn suggest(s: &[String]) -> String {
    if s.is_empty() {
        String::new()
    } else {
        format!("; did you mean {}?", s.iter().map(|l| format!("{l:?}")).collect::<Vec<_>>().join(", "))
    }
}

/// Most warnings an ontology keeps: the rest are counted in one final
/// [`OntologyWarning::More`], so that the list (shown by every
/// ListOntologies) stays small whatever the ontology holds.
pub const MAX_WARNINGS: usize = 100;

/// Most bytes of one warning's text; longer ones end in "…".
pub const MAX_WARNING_BYTES: usize = 300;

/// Most classes one [`OntologyWarning::AmbiguousLabel`] lists by IRI.
pub const MAX_WARNING_CLASSES: usize = 3;

/// A problem that does not stop the ontology from loading.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub enum OntologyWarning {
    /// One label (normalised) names several classes; resolving it picks the
    /// first by language preference, then IRI.
    AmbiguousLabel {
        /// The normalised label, cut to a fifth of [`MAX_WARNING_BYTES`].
        label: String,
        /// IRIs of the first [`MAX_WARNING_CLASSES`] classes it names (by
        /// class id), each cut like the label.
        classes: Vec<String>,
        /// How many classes it names in all.
        count: usize,
    },
    /// Classes that are subclasses of each other (an `rdfs:subClassOf`
    /// cycle): in OWL they are equivalent, so they were taken as one class,
    /// as `owl:equivalentClass` makes them.
    CycleMerged {
        /// IRIs of the first [`MAX_WARNING_CLASSES`] of them (by IRI), each
        /// cut to a fifth of [`MAX_WARNING_BYTES`].
        classes: Vec<String>,
        /// How many classes the cycle has.
        count: usize,
    },
    /// Superclasses that are class expressions (blank nodes: restrictions,
    /// unions, ...): not classes of the index, so not relations either.
    Expressions {
        /// `(kind, how many)`: "owl:Restriction", "owl:unionOf", ...
        kinds: Vec<(String, usize)>,
    },
    /// Further warnings beyond [`MAX_WARNINGS`], not kept.
    More {
        /// How many.
        count: usize,
    },
}

impl OntologyWarning {
    /// An [`OntologyWarning::AmbiguousLabel`] for `label` naming the classes
    /// with these canonical IRIs, shortened as its fields say.
    pub fn ambiguous_label<'a>(label: &str, iris: impl ExactSizeIterator<Item = &'a str>) -> Self {
        let count = iris.len();
        // The label and each IRI get a fifth of the text, so that the whole
        // (with "label … names N classes: …, … and M more") fits.
        let part = MAX_WARNING_BYTES / (MAX_WARNING_CLASSES + 2);
        let classes = iris.take(MAX_WARNING_CLASSES).map(|iri| shorten(iri, part)).collect();
        OntologyWarning::AmbiguousLabel { label: shorten(label, part), classes, count }
    }

    /// An [`OntologyWarning::CycleMerged`] for the classes with these IRIs.
    pub fn cycle_merged<'a>(iris: impl ExactSizeIterator<Item = &'a str>) -> Self {
        let count = iris.len();
        let part = MAX_WARNING_BYTES / (MAX_WARNING_CLASSES + 2);
        let classes = iris.take(MAX_WARNING_CLASSES).map(|iri| shorten(iri, part)).collect();
        OntologyWarning::CycleMerged { classes, count }
    }

    /// Keep the first [`MAX_WARNINGS`] of `warnings`, then one
    /// [`OntologyWarning::More`] counting the rest.
    pub fn capped(warnings: impl IntoIterator<Item = OntologyWarning>) -> Vec<OntologyWarning> {
        let mut kept = Vec::new();
        let mut more = 0;
        for w in warnings {
            if kept.len() < MAX_WARNINGS {
                kept.push(w);
            } else {
                more += 1;
            }
        }
        if more > 0 {
            kept.push(OntologyWarning::More { count: more });
        }
        kept
    }
}

/// `text` cut to at most `max` bytes at a character boundary, ending in "…"
/// when cut.
fn shorten(text: &str, max: usize) -> String {
    if text.len() <= max {
        return text.to_string();
    }
    let ellipsis = "…";
    let mut end = max.saturating_sub(ellipsis.len());
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}{ellipsis}", &text[..end])
}

impl std::fmt::Display for OntologyWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let text = match self {
            OntologyWarning::AmbiguousLabel { label, classes, count } => {
                let rest = count.saturating_sub(classes.len());
                let more = if rest > 0 { format!(" and {rest} more") } else { String::new() };
                format!("label {label:?} names {count} classes: {}{more}", classes.join(", "))
            }
            OntologyWarning::CycleMerged { classes, count } => {
                let rest = count.saturating_sub(classes.len());
                let more = if rest > 0 { format!(" and {rest} more") } else { String::new() };
                format!(
                    "rdfs:subClassOf cycle through {}{more}: taken as one class (in OWL, classes that are \
                     subclasses of each other are equivalent)",
                    classes.join(", ")
                )
            }
            OntologyWarning::Expressions { kinds } => {
                let total: usize = kinds.iter().map(|(_, n)| n).sum();
                let each: Vec<String> = kinds.iter().map(|(k, n)| format!("{n} {k}")).collect();
                format!(
                    "{total} superclasses are class expressions ({}), not named classes: they are not in the \
                     relation index",
                    each.join(", ")
                )
            }
            OntologyWarning::More { count } => format!("... and {count} more warnings"),
        };
        // The fields are short already; this bounds the quoting too (the
        // count comes first, so a cut loses only the end of the list).
        f.write_str(&shorten(&text, MAX_WARNING_BYTES))
    }
}

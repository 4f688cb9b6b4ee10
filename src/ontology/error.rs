//! Errors of loading, validating and querying an ontology.

/// Everything that can go wrong with an ontology. Each variant names what is
/// wrong so that a caller (CLI, gRPC) can show it as it is.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum OntologyError {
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
    TooLarge(#[from] crate::semantics::TooManyAncestors),
    /// A label matches no class.
    #[error("unknown label {}{}", crate::hub::shown(label), suggest(suggestions))]
    UnknownLabel {
        /// What was asked for.
        label: String,
        /// The closest known labels, best first.
        suggestions: Vec<String>,
    },
    /// A label is empty or only white space.
    #[error("empty label {}", crate::hub::shown(label))]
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
    Storage(String),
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

/// A problem that does not stop the ontology from loading.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
#[non_exhaustive]
pub enum OntologyWarning {
    /// One label (normalised) names several classes; resolving it picks the
    /// first by language preference, then IRI.
    AmbiguousLabel {
        /// The normalised label.
        label: String,
        /// IRIs of the classes it names.
        classes: Vec<String>,
    },
}

impl std::fmt::Display for OntologyWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            OntologyWarning::AmbiguousLabel { label, classes } => {
                write!(f, "label {label:?} names {} classes: {}", classes.len(), classes.join(", "))
            }
        }
    }
}

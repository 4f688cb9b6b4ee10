//! Read-only SPARQL over a chosen set of graphs.
//!
//! The dataset is set by the server after parsing: the default graph is the
//! union of the allowed graphs and only they are available as named graphs,
//! so `FROM`, `FROM NAMED` and `GRAPH` in the text cannot widen it. Updates
//! (including `LOAD`) and `SERVICE` are refused before evaluation.

use std::time::Duration;

use oxigraph::io::{JsonLdProfileSet, RdfFormat, RdfSerializer};
use oxigraph::model::{GraphName, NamedNode, NamedOrBlankNode};
use oxigraph::sparql::results::{QueryResultsFormat, QueryResultsSerializer};
use oxigraph::sparql::{CancellationToken, QueryEvaluationError, QueryResults, SparqlEvaluator};
use oxigraph::store::Store;
use spargebra::SparqlParser;

/// Output formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ResultFormat {
    /// SPARQL JSON (solutions, booleans).
    Json,
    /// SPARQL XML.
    Xml,
    /// CSV.
    Csv,
    /// TSV.
    Tsv,
    /// Turtle (graphs).
    Turtle,
    /// N-Triples (graphs).
    NTriples,
    /// JSON-LD (graphs).
    JsonLd,
}

/// Why a query was refused or failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum QueryError {
    /// Not valid SPARQL.
    #[error("query is not valid SPARQL: {0}")]
    Syntax(String),
    /// An update (INSERT, DELETE, LOAD, CLEAR, ...).
    #[error("query is an update (INSERT/DELETE/LOAD/CLEAR/...): the query service is read-only")]
    Update,
    /// Uses SERVICE.
    #[error("query uses SERVICE: federated queries are not allowed")]
    Service,
    /// The format does not fit the query form.
    #[error("result format {format:?} does not fit a {form} query")]
    Format {
        /// Requested format.
        format: ResultFormat,
        /// SELECT/ASK or CONSTRUCT/DESCRIBE.
        form: &'static str,
    },
    /// The timeout passed.
    #[error("query exceeded its timeout of {0:?} and was cancelled")]
    Timeout(Duration),
    /// A larger result document than allowed.
    #[error("query result exceeded the size limit of {0} bytes; narrow it (LIMIT, fewer variables) or ask for less")]
    TooLarge(usize),
    /// More rows than allowed.
    #[error("query returned more than the row limit of {0} rows; narrow it (LIMIT) or raise row_limit")]
    TooManyRows(usize),
    /// The query uses something this server does not provide (a custom
    /// function, a service): the caller's to change.
    #[error("query uses what this server does not support: {0}")]
    Unsupported(String),
    /// Evaluation failed.
    #[error("query evaluation failed: {0}")]
    Eval(String),
}

/// A serialised result.
#[derive(Debug)]
pub struct QueryOutput {
    /// The document.
    pub data: Vec<u8>,
    /// Its media type.
    pub media_type: &'static str,
    /// Solutions or triples in it (1 for a boolean).
    pub rows: u64,
}

/// Bounds on one query's evaluation and result.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Solutions or triples.
    pub rows: usize,
    /// Bytes of the serialised result.
    pub bytes: usize,
    /// Wall-clock time (enforced by the caller cancelling).
    pub timeout: Duration,
}

/// A `Vec` writer that refuses to grow past `cap` bytes, so that one huge
/// row (a GROUP_CONCAT over everything, say) cannot exhaust memory.
struct Capped {
    buf: Vec<u8>,
    cap: usize,
}

impl std::io::Write for Capped {
    fn write(&mut self, data: &[u8]) -> std::io::Result<usize> {
        if self.buf.len() + data.len() > self.cap {
            return Err(std::io::Error::new(std::io::ErrorKind::FileTooLarge, "result size limit"));
        }
        self.buf.extend_from_slice(data);
        Ok(data.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// Parse, gate and scope a query: returns the prepared query or why not.
/// `cancel` stops its evaluation when cancelled.
pub fn prepare(
    text: &str,
    graphs: &[NamedNode],
    cancel: CancellationToken,
) -> Result<oxigraph::sparql::PreparedSparqlQuery, QueryError> {
    let query = match SparqlParser::new().parse_query(text) {
        Ok(q) => q,
        Err(e) => {
            return Err(if SparqlParser::new().parse_update(text).is_ok() {
                QueryError::Update
            } else {
                QueryError::Syntax(e.to_string())
            });
        }
    };
    // The algebra printed back as SPARQL names every SERVICE clause.
    if query.to_string().contains("SERVICE ") {
        return Err(QueryError::Service);
    }
    let mut prepared = SparqlEvaluator::new().with_cancellation_token(cancel).for_query(query);
    let ds = prepared.dataset_mut();
    ds.set_default_graph(graphs.iter().cloned().map(GraphName::NamedNode).collect());
    ds.set_available_named_graphs(graphs.iter().cloned().map(NamedOrBlankNode::NamedNode).collect());
    Ok(prepared)
}

fn eval_err(e: QueryEvaluationError, timeout: Duration, cancel: &CancellationToken) -> QueryError {
    use QueryEvaluationError as E;
    if cancel.is_cancelled() {
        return QueryError::Timeout(timeout);
    }
    match e {
        // What the query asked for, not what went wrong in the server:
        // a function or service this server does not have.
        E::UnsupportedCustomFunction(_)
        | E::UnsupportedCustomFunctionArity { .. }
        | E::UnsupportedService(_)
        | E::UnboundService
        | E::InvalidServiceName(_)
        | E::Service(_) => QueryError::Unsupported(e.to_string()),
        e => QueryError::Eval(e.to_string()),
    }
}

/// Run a query over `graphs` within `limits`; `cancel` stops it (the
/// caller cancels it when the timeout passes or the client goes away).
pub fn run(
    store: &Store,
    text: &str,
    graphs: &[NamedNode],
    format: Option<ResultFormat>,
    limits: Limits,
    cancel: CancellationToken,
) -> Result<QueryOutput, QueryError> {
    let prepared = prepare(text, graphs, cancel.clone())?;
    let results = prepared.on_store(store).execute().map_err(|e| eval_err(e, limits.timeout, &cancel))?;
    serialise(results, format, limits, &cancel)
}

/// The SPARQL results format (and media type) for solutions and booleans.
fn results_format(
    format: Option<ResultFormat>,
    form: &'static str,
) -> Result<(QueryResultsFormat, &'static str), QueryError> {
    Ok(match format.unwrap_or(ResultFormat::Json) {
        ResultFormat::Json => (QueryResultsFormat::Json, "application/sparql-results+json"),
        ResultFormat::Xml => (QueryResultsFormat::Xml, "application/sparql-results+xml"),
        ResultFormat::Csv => (QueryResultsFormat::Csv, "text/csv"),
        ResultFormat::Tsv => (QueryResultsFormat::Tsv, "text/tab-separated-values"),
        f => return Err(QueryError::Format { format: f, form }),
    })
}

fn serialise(
    results: QueryResults<'_>,
    format: Option<ResultFormat>,
    limits: Limits,
    cancel: &CancellationToken,
) -> Result<QueryOutput, QueryError> {
    let (row_limit, timeout) = (limits.rows, limits.timeout);
    let io = |e: std::io::Error| {
        if e.kind() == std::io::ErrorKind::FileTooLarge {
            QueryError::TooLarge(limits.bytes)
        } else {
            QueryError::Eval(e.to_string())
        }
    };
    let out = || Capped { buf: Vec::new(), cap: limits.bytes };
    match results {
        QueryResults::Solutions(solutions) => {
            let (rf, media_type) = results_format(format, "SELECT")?;
            let mut ser = QueryResultsSerializer::from_format(rf)
                .serialize_solutions_to_writer(out(), solutions.variables().to_vec())
                .map_err(io)?;
            let mut rows = 0u64;
            for s in solutions {
                let s = s.map_err(|e| eval_err(e, timeout, cancel))?;
                rows += 1;
                if rows > row_limit as u64 {
                    return Err(QueryError::TooManyRows(row_limit));
                }
                ser.serialize(&s).map_err(io)?;
            }
            Ok(QueryOutput { data: ser.finish().map_err(io)?.buf, media_type, rows })
        }
        QueryResults::Boolean(b) => {
            let (rf, media_type) = results_format(format, "ASK")?;
            let data = QueryResultsSerializer::from_format(rf).serialize_boolean_to_writer(out(), b).map_err(io)?.buf;
            Ok(QueryOutput { data, media_type, rows: 1 })
        }
        QueryResults::Graph(triples) => {
            let (rf, media_type) = match format.unwrap_or(ResultFormat::Turtle) {
                ResultFormat::Turtle => (RdfFormat::Turtle, "text/turtle"),
                ResultFormat::NTriples => (RdfFormat::NTriples, "application/n-triples"),
                ResultFormat::JsonLd => {
                    (RdfFormat::JsonLd { profile: JsonLdProfileSet::empty() }, "application/ld+json")
                }
                f => return Err(QueryError::Format { format: f, form: "CONSTRUCT/DESCRIBE" }),
            };
            let mut ser = RdfSerializer::from_format(rf).for_writer(out());
            let mut rows = 0u64;
            for t in triples {
                let t = t.map_err(|e| eval_err(e, timeout, cancel))?;
                rows += 1;
                if rows > row_limit as u64 {
                    return Err(QueryError::TooManyRows(row_limit));
                }
                ser.serialize_triple(&t).map_err(io)?;
            }
            Ok(QueryOutput { data: ser.finish().map_err(io)?.buf, media_type, rows })
        }
    }
}

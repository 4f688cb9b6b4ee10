//! Fuzz harness for the SPARQL gate (`fuzz/fuzz_targets/sparql_gate.rs`,
//! and the corpus replay in `tests/fuzz_corpus.rs`): parsing, the
//! update/SERVICE refusal and dataset scoping of [`super::query`].
//!
//! Input: the query text (UTF-8). The oracle is differential: the query runs
//! on two in-memory stores whose allowed graphs hold the same quads; the
//! second also holds secret quads — another graph, and the store's own
//! default graph — over the same subjects and predicates. Since the dataset
//! is set by the server, nothing the text says (FROM, FROM NAMED, GRAPH ?g,
//! property paths, subqueries, ...) may make the answers differ: both runs
//! must fail the same way, or succeed with the same rows (compared as sorted
//! lines). Queries that use non-deterministic functions (RAND, NOW, UUID,
//! BNODE, blank nodes in templates) are run but not compared. Every run is
//! cancelled after [`BUDGET`], as the service cancels at its timeout.

use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use oxigraph::model::{GraphName, Literal, NamedNode, Quad};
use oxigraph::sparql::CancellationToken;
use oxigraph::store::Store;

use super::query::{Limits, QueryError, ResultFormat, run};

/// Wall-clock budget of one run.
pub const BUDGET: Duration = Duration::from_millis(200);

const PUBLIC: &str = "urn:semmap:fuzz:public";
const ONTOLOGY: &str = "urn:semmap:fuzz:ontology";
const SECRET: &str = "urn:semmap:fuzz:secret";

fn n(iri: &str) -> NamedNode {
    NamedNode::new_unchecked(iri)
}

/// The quads both stores hold, then the ones only the second holds.
fn data() -> (Vec<Quad>, Vec<Quad>) {
    let ex = |s: &str| n(&format!("http://example.org/{s}"));
    let q = |s: &str, p: &str, o: oxigraph::model::Term, g: GraphName| Quad::new(ex(s), ex(p), o, g);
    let public = vec![
        q("place1", "label", Literal::new_simple_literal("bakery").into(), GraphName::NamedNode(n(PUBLIC))),
        q("place1", "next", ex("place2").into(), GraphName::NamedNode(n(PUBLIC))),
        q("place2", "label", Literal::new_language_tagged_literal_unchecked("chiesa", "it").into(), n(PUBLIC).into()),
        q("place2", "x", Literal::from(12.5).into(), n(PUBLIC).into()),
        q("Bakery", "subClassOf", ex("Shop").into(), n(ONTOLOGY).into()),
        q("Shop", "label", Literal::new_simple_literal("shop").into(), n(ONTOLOGY).into()),
    ];
    let secret = vec![
        q("place1", "label", Literal::new_simple_literal("s3cret-home").into(), n(SECRET).into()),
        q("place2", "next", ex("place3").into(), n(SECRET).into()),
        q("place3", "x", Literal::from(99).into(), n(SECRET).into()),
        q("Shop", "subClassOf", ex("Secret").into(), GraphName::DefaultGraph),
        q("place1", "label", Literal::new_simple_literal("s3cret-default").into(), GraphName::DefaultGraph),
    ];
    (public, secret)
}

fn stores() -> &'static (Store, Store) {
    static STORES: OnceLock<(Store, Store)> = OnceLock::new();
    STORES.get_or_init(|| {
        let (public, secret) = data();
        let plain = Store::new().expect("in-memory store");
        let with_secret = Store::new().expect("in-memory store");
        for q in &public {
            plain.insert(q).expect("insert");
            with_secret.insert(q).expect("insert");
        }
        for q in &secret {
            with_secret.insert(q).expect("insert");
        }
        (plain, with_secret)
    })
}

/// One watchdog thread cancels the run in progress once its budget passes
/// (a thread per run would pile up sleeping threads at thousands of runs/s).
fn watch(token: CancellationToken) -> impl Drop {
    type Slot = Mutex<Option<(Instant, CancellationToken)>>;
    static SLOT: OnceLock<&'static Slot> = OnceLock::new();
    let slot = *SLOT.get_or_init(|| {
        let slot: &'static Slot = Box::leak(Box::new(Mutex::new(None)));
        std::thread::spawn(move || {
            loop {
                std::thread::sleep(Duration::from_millis(10));
                let guard = slot.lock().unwrap_or_else(|e| e.into_inner());
                if let Some((deadline, token)) = guard.as_ref()
                    && Instant::now() >= *deadline
                {
                    token.cancel();
                }
            }
        });
        slot
    });
    *slot.lock().unwrap_or_else(|e| e.into_inner()) = Some((Instant::now() + BUDGET, token));
    struct Clear(&'static Slot);
    impl Drop for Clear {
        fn drop(&mut self) {
            *self.0.lock().unwrap_or_else(|e| e.into_inner()) = None;
        }
    }
    Clear(slot)
}

/// A run's outcome in comparable form: sorted lines, or the error's kind.
#[derive(Debug, PartialEq)]
enum Outcome {
    Rows(Vec<String>),
    Refused(&'static str),
    TimedOut,
}

fn outcome(store: &Store, text: &str, format: Option<ResultFormat>) -> Outcome {
    let graphs = [n(PUBLIC), n(ONTOLOGY)];
    let token = CancellationToken::new();
    let _watch = watch(token.clone());
    let limits = Limits {
        rows: 1_000,
        bytes: 1 << 20,
        timeout: BUDGET,
        max_depth: super::query::DEFAULT_MAX_DEPTH,
        max_chain: super::query::DEFAULT_MAX_CHAIN,
        max_total: super::query::DEFAULT_MAX_TOTAL,
        max_parse_work: super::query::DEFAULT_MAX_PARSE_WORK,
    };
    match run(crate::graph::QueryDataset::new(store, &graphs, &[]), text, format.into(), limits, token) {
        Ok(out) => {
            let text = String::from_utf8(out.data).expect("results are UTF-8");
            let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
            lines.sort();
            Outcome::Rows(lines)
        }
        Err(QueryError::Timeout(_)) => Outcome::TimedOut,
        Err(e) => Outcome::Refused(match e {
            QueryError::Syntax(_) => "syntax",
            QueryError::Update => "update",
            QueryError::Service => "service",
            QueryError::Format { .. } => "format",
            QueryError::TooManyRows(_) => "rows",
            QueryError::TooLarge(_) => "bytes",
            QueryError::Unsupported(_) => "unsupported",
            QueryError::Eval(_) => "eval",
            _ => "other",
        }),
    }
}

/// Words after which two runs of the same query may differ.
const NONDETERMINISTIC: &[&str] = &["rand", "now", "uuid", "bnode", "_:", "["];

/// Run `data` as described in the module docs and check the oracle;
/// panics on a violation.
pub fn sparql_gate(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let (plain, with_secret) = stores();
    // TSV for solutions (one line a row), N-Triples for graphs: both sort.
    let lower = text.to_ascii_lowercase();
    let graph_form = ["construct", "describe"].iter().any(|w| lower.contains(w));
    let format = Some(if graph_form { ResultFormat::NTriples } else { ResultFormat::Tsv });
    let a = outcome(plain, text, format);
    let b = outcome(with_secret, text, format);
    if a == Outcome::TimedOut || b == Outcome::TimedOut || NONDETERMINISTIC.iter().any(|w| lower.contains(w)) {
        return;
    }
    assert_eq!(a, b, "graphs outside the dataset changed the answer to {text:?}");
}

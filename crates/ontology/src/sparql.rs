//! The ontology's SPARQL: the `.rq` texts (the single definition of each
//! relation) and the few lines that run them on an oxigraph [`Store`].

use oxigraph::model::{GraphName, NamedNode, Term, Variable};
use oxigraph::sparql::{QueryResults, SparqlEvaluator};
use oxigraph::store::Store;

use super::OntologyError;

/// Every named class of the graph.
pub const CLASSES: &str = include_str!("queries/classes.rq");
/// `?a` and `?b` are equivalent classes.
pub const SAME: &str = include_str!("queries/same.rq");
/// `?a` is a direct parent of `?b`.
pub const PARENT: &str = include_str!("queries/parent.rq");
/// `?a` and `?b` share a direct, non-root parent.
pub const SIBLING: &str = include_str!("queries/sibling.rq");
/// `?a` is an ancestor of `?b` (the transitive closure of [`PARENT`]).
pub const ANCESTOR: &str = include_str!("queries/ancestor.rq");
/// Template: `?a` is reached from `?b` in exactly `{HOPS}` steps.
pub const ANCESTOR_AT_HOPS: &str = include_str!("queries/ancestor_at_hops.rq");
/// Labels of classes.
pub const LABELS: &str = include_str!("queries/labels.rq");
/// Blank-node superclasses (class expressions), counted by kind.
pub const EXPRESSIONS: &str = include_str!("queries/expressions.rq");
/// The ontology header.
pub const HEADER: &str = include_str!("queries/header.rq");

/// One direct-parent step of [`PARENT`], as a property path.
pub const STEP: &str =
    "(owl:equivalentClass|^owl:equivalentClass)*/rdfs:subClassOf/(owl:equivalentClass|^owl:equivalentClass)*";

/// [`ANCESTOR_AT_HOPS`] for a given number of hops.
pub fn ancestor_at_hops(hops: u32) -> String {
    let path = vec![STEP; hops as usize].join("/");
    ANCESTOR_AT_HOPS.replace("{PATH}", &path).replace("{HOPS}", &hops.to_string())
}

fn query_err(e: impl std::fmt::Display) -> OntologyError {
    OntologyError::Query(e.to_string())
}

/// Run a SELECT with the graph as default graph and the given variables
/// bound; each row is the listed variables' values (None when unbound).
pub fn select(
    store: &Store,
    graph: &NamedNode,
    text: &str,
    bindings: &[(&str, Term)],
    columns: &[&str],
) -> Result<Vec<Vec<Option<Term>>>, OntologyError> {
    let mut prepared = SparqlEvaluator::new().parse_query(text).map_err(query_err)?;
    prepared.dataset_mut().set_default_graph(vec![GraphName::NamedNode(graph.clone())]);
    for (name, term) in bindings {
        prepared = prepared.substitute_variable(Variable::new_unchecked(*name), term.clone());
    }
    match prepared.on_store(store).execute().map_err(query_err)? {
        QueryResults::Solutions(solutions) => {
            let mut rows = Vec::new();
            for s in solutions {
                let s = s.map_err(query_err)?;
                rows.push(columns.iter().map(|c| s.get(*c).cloned()).collect());
            }
            Ok(rows)
        }
        QueryResults::Boolean(b) => Ok(if b { vec![vec![]] } else { vec![] }),
        QueryResults::Graph(_) => Err(OntologyError::Query("unexpected graph result".into())),
    }
}

/// Run an ASK (or a SELECT, true when it has a row) with variables bound.
pub fn ask(store: &Store, graph: &NamedNode, text: &str, bindings: &[(&str, Term)]) -> Result<bool, OntologyError> {
    Ok(!select(store, graph, text, bindings, &[])?.is_empty())
}

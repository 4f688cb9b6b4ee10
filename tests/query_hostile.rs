//! Hostile SPARQL through `query::run`, on an in-memory store.
//!
//! Deep nesting and long chains overflow the stack of spargebra's parser and
//! of oxigraph's optimiser and evaluator. For every construct, a query at
//! the limit (`DEFAULT_MAX_DEPTH`, `DEFAULT_MAX_CHAIN`, `DEFAULT_MAX_TOTAL`)
//! must evaluate and one just above it must be refused before parsing. A
//! query that overflowed would abort this test binary: that is the check.
//! Calls the parser reads twice (`REGEX`, `!`, ...) are exponential when
//! nested: at `DEFAULT_MAX_PARSE_WORK` the parse must still end quickly.
//!
//! Also: SERVICE found in the algebra, not in the text; in-memory work
//! (joins of VALUES) stopped at the deadline; texts made to fool the
//! lexer (brackets hidden in what looks like a literal, an IRI or a
//! comment) refused rather than parsed.

use std::sync::OnceLock;
use std::time::{Duration, Instant};

use oxigraph::model::{GraphNameRef, NamedNode, QuadRef};
use oxigraph::sparql::CancellationToken;
use oxigraph::store::Store;
use semmap_app::HubError;
use semmap_grpc::status::to_status;
use semmap_store::query::{
    self, Complexity, DEFAULT_MAX_CHAIN, DEFAULT_MAX_DEPTH, DEFAULT_MAX_PARSE_WORK, DEFAULT_MAX_TOTAL, Limits,
    QueryError, QueryOutput, complexity,
};

const GRAPH: &str = "urn:test:graph";
const P: &str = "<http://e/p>";

/// A cycle of 20 nodes linked by `<http://e/p>` in [`GRAPH`].
fn store() -> &'static Store {
    static STORE: OnceLock<Store> = OnceLock::new();
    STORE.get_or_init(|| {
        let store = Store::new().unwrap();
        let p = NamedNode::new("http://e/p").unwrap();
        let g = NamedNode::new(GRAPH).unwrap();
        for i in 0..20 {
            let a = NamedNode::new(format!("http://e/n{i}")).unwrap();
            let b = NamedNode::new(format!("http://e/n{}", (i + 1) % 20)).unwrap();
            store.insert(QuadRef::new(&a, &p, &b, GraphNameRef::NamedNode(g.as_ref()))).unwrap();
        }
        store
    })
}

fn limits(timeout: Duration) -> Limits {
    Limits::new(1_000_000, 256 << 20, timeout)
}

fn run_with(text: &str, limits: Limits, cancel: CancellationToken) -> Result<QueryOutput, QueryError> {
    let graphs = [NamedNode::new(GRAPH).unwrap()];
    query::run(semmap_store::graph::QueryDataset::new(store(), &graphs, &[]), text, None.into(), limits, cancel)
}

fn run(text: &str) -> Result<QueryOutput, QueryError> {
    run_with(text, limits(Duration::from_secs(60)), CancellationToken::new())
}

#[derive(Clone, Copy, Debug)]
enum Measure {
    Depth,
    Chain,
    Total,
    ParseWork,
}

impl Measure {
    fn of(self, c: Complexity) -> usize {
        match self {
            Measure::Depth => c.depth,
            Measure::Chain => c.chain,
            Measure::Total => c.total,
            Measure::ParseWork => c.parse_work,
        }
    }
    fn limit(self) -> usize {
        match self {
            Measure::Depth => DEFAULT_MAX_DEPTH,
            Measure::Chain => DEFAULT_MAX_CHAIN,
            Measure::Total => DEFAULT_MAX_TOTAL,
            Measure::ParseWork => DEFAULT_MAX_PARSE_WORK,
        }
    }
    fn setting(self) -> &'static str {
        match self {
            Measure::Depth => "query_max_depth",
            Measure::Chain => "query_max_chain",
            Measure::Total => "query_max_total",
            Measure::ParseWork => "query_max_parse_work",
        }
    }
}

fn within(c: Complexity) -> bool {
    c.depth <= DEFAULT_MAX_DEPTH
        && c.chain <= DEFAULT_MAX_CHAIN
        && c.total <= DEFAULT_MAX_TOTAL
        && c.parse_work <= DEFAULT_MAX_PARSE_WORK
}

/// The largest `n` for which `make(n)` is within all limits (the measures
/// grow with `n`).
fn largest_within(make: &dyn Fn(usize) -> String) -> usize {
    let ok = |n: usize| within(complexity(&make(n)));
    assert!(ok(1), "{} is already above the limits", make(1));
    let mut hi = 2;
    while ok(hi) {
        hi *= 2;
    }
    let mut lo = hi / 2;
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if ok(mid) { lo = mid } else { hi = mid }
    }
    lo
}

/// `make(n)` at the limit of `measure` evaluates; `make(n + 1)` is refused
/// for that limit. Returns what the query at the limit gave.
fn at_and_above(name: &str, measure: Measure, make: &dyn Fn(usize) -> String) -> QueryOutput {
    match at_and_above_result(name, measure, make) {
        Ok(out) => out,
        Err(e) => panic!("{name} at the limit failed: {e}"),
    }
}

/// [`at_and_above`], returning how the query at the limit ended.
fn at_and_above_result(
    name: &str,
    measure: Measure,
    make: &dyn Fn(usize) -> String,
) -> Result<QueryOutput, QueryError> {
    let n = largest_within(make);
    let at = make(n);
    let value = measure.of(complexity(&at));
    let step = measure.of(complexity(&make(n + 1))) - value;
    assert!(value + step > measure.limit(), "{name}: at n={n} the {measure:?} is only {value}");
    let out = run(&at);
    assert!(!matches!(out, Err(QueryError::TooComplex { .. })), "{name} at the limit: {out:?}");
    let above = make(n + 1);
    match run(&above) {
        Err(QueryError::TooComplex { setting, value, limit, .. }) => {
            assert_eq!(setting, measure.setting(), "{name}: refused for another limit");
            assert!(value > limit, "{name}");
        }
        other => panic!("{name} above the limit ({:?}) was not refused: {other:?}", complexity(&above)),
    }
    out
}

fn rep(s: &str, n: usize) -> String {
    s.repeat(n)
}

// Nesting, at the depth limit.

#[test]
fn parentheses_in_expressions() {
    at_and_above("parentheses", Measure::Depth, &|n| format!("SELECT ({}1{} AS ?x) {{}}", rep("(", n), rep(")", n)));
}

#[test]
fn braces() {
    at_and_above("braces", Measure::Depth, &|n| format!("SELECT * WHERE {}{}", rep("{", n), rep("}", n)));
}

#[test]
fn subqueries() {
    at_and_above("subqueries", Measure::Depth, &|n| {
        format!("SELECT * WHERE {}{{}}{}", rep("{ SELECT * WHERE ", n), rep(" }", n))
    });
}

#[test]
fn optional() {
    let out = at_and_above("OPTIONAL", Measure::Depth, &|n| {
        format!("SELECT * {{ ?s {P} ?o {}{}}}", rep(&format!("OPTIONAL {{ ?s {P} ?o "), n), rep("} ", n))
    });
    assert_eq!(out.rows, 20);
}

#[test]
fn filter_not_exists() {
    at_and_above("FILTER NOT EXISTS", Measure::Depth, &|n| {
        format!("SELECT * {{ {}{}}}", rep("FILTER NOT EXISTS { ", n), rep("} ", n))
    });
}

#[test]
fn exists_in_expressions() {
    at_and_above("EXISTS", Measure::Depth, &|n| {
        format!("SELECT * {{ FILTER({}true{}) }}", rep("EXISTS { FILTER(", n), rep(") }", n))
    });
}

#[test]
fn function_calls() {
    at_and_above("function calls", Measure::Depth, &|n| {
        format!("SELECT ({}1{} AS ?x) {{}}", rep("STR(", n), rep(")", n))
    });
}

#[test]
fn blank_node_property_lists() {
    let out = at_and_above("[ ]", Measure::Depth, &|n| {
        format!("SELECT * {{ ?s {P} {} ?o {} }}", rep(&format!("[ {P} "), n), rep("] ", n))
    });
    assert_eq!(out.rows, 20);
}

#[test]
fn collections() {
    at_and_above("( )", Measure::Depth, &|n| format!("SELECT * {{ ?s {P} {}1{} }}", rep("( ", n), rep(" )", n)));
}

#[test]
fn property_path_groups() {
    let out = at_and_above("path ( )", Measure::Depth, &|n| {
        format!("SELECT * {{ ?s {}{P}{} ?o }}", rep("(", n), rep(")", n))
    });
    assert_eq!(out.rows, 20);
}

#[test]
fn graph_patterns() {
    at_and_above("GRAPH", Measure::Depth, &|n| format!("SELECT * {{ {}{}}}", rep("GRAPH ?g { ", n), rep("} ", n)));
}

// Flat chains, at the chain limit.

#[test]
fn union_chain() {
    let out = at_and_above("UNION", Measure::Chain, &|n| format!("SELECT * {{ {{}}{} }}", rep(" UNION {}", n)));
    assert!(out.rows > 200);
}

#[test]
fn and_chain() {
    at_and_above("&&", Measure::Chain, &|n| format!("SELECT (true{} AS ?x) {{}}", rep(" && true", n)));
}

#[test]
fn or_chain() {
    at_and_above("||", Measure::Chain, &|n| format!("SELECT (false{} AS ?x) {{}}", rep(" || false", n)));
}

#[test]
fn arithmetic_chain() {
    at_and_above("+", Measure::Chain, &|n| format!("SELECT (1{} AS ?x) {{}}", rep(" + 1", n)));
}

#[test]
fn path_sequence() {
    let out =
        at_and_above("path /", Measure::Chain, &|n| format!("SELECT * {{ ?s {P}{} ?o }}", rep(&format!("/{P}"), n)));
    assert_eq!(out.rows, 20);
}

#[test]
fn path_alternative() {
    let out =
        at_and_above("path |", Measure::Chain, &|n| format!("SELECT * {{ ?s {P}{} ?o }}", rep(&format!("|{P}"), n)));
    assert_eq!(out.rows, 20);
}

#[test]
fn triples_in_one_group() {
    // Without the optimiser switch this takes minutes (join reordering is
    // quartic in the number of patterns) and cannot be cancelled.
    let t = Instant::now();
    let out = at_and_above("triples", Measure::Chain, &|n| {
        format!("SELECT * {{ {} }}", (0..n).map(|i| format!("?s {P} ?o{i} . ")).collect::<String>())
    });
    assert_eq!(out.rows, 20);
    assert!(t.elapsed() < Duration::from_secs(30), "took {:?}", t.elapsed());
}

#[test]
fn binds_in_one_group() {
    at_and_above("BIND", Measure::Chain, &|n| {
        format!("SELECT * {{ {} }}", (0..n).map(|i| format!("BIND(1 AS ?v{i}) ")).collect::<String>())
    });
}

#[test]
fn optional_chain() {
    at_and_above("OPTIONAL chain", Measure::Chain, &|n| {
        format!("SELECT * {{ ?s {P} ?o {} }}", rep(&format!("OPTIONAL {{ ?s {P} ?x }} "), n))
    });
}

#[test]
fn collection_items() {
    at_and_above("collection items", Measure::Chain, &|n| format!("SELECT * {{ ?s {P} ({}) }}", rep(" 1", n)));
}

// Chains nested in chains: the whole query is bounded.

#[test]
fn nested_unions_at_the_total_limit() {
    // Each level's chain starts with the next level, the deepest place in a
    // left-deep tree: the algebra is as deep as all chains together.
    let make = |levels: usize, m: usize| {
        let mut g = "{}".to_string();
        for _ in 0..levels {
            g = format!("{{ {g}{} }}", rep(" UNION {}", m));
        }
        format!("SELECT * WHERE {g}")
    };
    at_and_above("9 levels of UNION", Measure::Total, &|m| make(9, m));
    at_and_above("63 levels of UNION", Measure::Total, &|m| make(63, m));
}

#[test]
fn nested_binds_at_the_total_limit() {
    let make = |levels: usize, m: usize| {
        let mut g = "{}".to_string();
        for i in 0..levels {
            g = format!("{{ {g}{} }}", (0..m).map(|j| format!(" BIND(1 AS ?v{i}_{j})")).collect::<String>());
        }
        format!("SELECT * WHERE {g}")
    };
    at_and_above("8 levels of BIND", Measure::Total, &|m| make(8, m));
}

#[test]
fn nested_collections_at_the_total_limit() {
    let make = |levels: usize, m: usize| {
        let mut g = format!("{{ ?s {P} ?o }}");
        for _ in 0..levels {
            g = format!("{{ {g} ?s {P} ({}) }}", rep(" 1", m));
        }
        format!("SELECT * WHERE {g}")
    };
    at_and_above("8 levels of collections", Measure::Total, &|m| make(8, m));
}

#[test]
fn nested_or_chains_at_the_total_limit() {
    let make = |levels: usize, m: usize| {
        let mut e = "false".to_string();
        for _ in 0..levels {
            e = format!("({e}{})", rep(" || false", m));
        }
        format!("SELECT ({e} AS ?x) {{}}")
    };
    at_and_above("8 levels of ||", Measure::Total, &|m| make(8, m));
    at_and_above("63 levels of ||", Measure::Total, &|m| make(63, m));
}

// Calls the parser reads twice: nesting them doubles its (uncancellable)
// work per level. At the limit the parse ends in about a second at most.

/// `at_and_above` for parser work, padding `make(n)` to reach the limit
/// exactly: the nesting level `n` alone jumps by factors of two.
fn parse_work_at_and_above(name: &str, make: &dyn Fn(usize) -> String) -> Result<QueryOutput, QueryError> {
    let n = largest_within(&|n| make(n));
    // Pad the innermost operand with a comment: read as often as it.
    let padded = |pad: usize| {
        if pad == 1 { make(n) } else { make(n).replacen("\"a\"", &format!("\"a\" #{}\n", "x".repeat(pad)), 1) }
    };
    let pad = largest_within(&padded);
    let t = Instant::now();
    let out = at_and_above_result(name, Measure::ParseWork, &|p| padded(pad + p - 1));
    eprintln!("{name}: {n} levels, at and above the limit in {:?}", t.elapsed());
    assert!(t.elapsed() < Duration::from_secs(30), "{name}: {:?}", t.elapsed());
    out
}

#[test]
fn nested_regex() {
    parse_work_at_and_above("REGEX", &|n| {
        format!("SELECT ({}\"a\"{} AS ?x) {{}}", rep("STR(REGEX(", n), rep(", \"a\"))", n))
    })
    .unwrap();
}

#[test]
fn nested_substr() {
    parse_work_at_and_above("SUBSTR", &|n| format!("SELECT ({}\"a\"{} AS ?x) {{}}", rep("SUBSTR(", n), rep(", 1)", n)))
        .unwrap();
}

#[test]
fn nested_replace() {
    parse_work_at_and_above("REPLACE", &|n| {
        format!("SELECT ({}\"a\"{} AS ?x) {{}}", rep("REPLACE(", n), rep(", \"a\", \"b\")", n))
    })
    .unwrap();
}

#[test]
fn nested_negation() {
    parse_work_at_and_above("!", &|n| format!("SELECT ({}\"a\" = \"a\"{} AS ?x) {{}}", rep("!(", n), rep(")", n)))
        .unwrap();
}

#[test]
fn nested_group_concat() {
    parse_work_at_and_above("GROUP_CONCAT", &|n| {
        format!("SELECT ({}\"a\"{} AS ?x) {{}}", rep("GROUP_CONCAT(STR(", n), rep("))", n))
    })
    .unwrap();
}

#[test]
fn nested_group_by_calls() {
    // The function is unknown here: evaluation says so, after parsing.
    let out = parse_work_at_and_above("GROUP BY <f>()", &|n| {
        let mut q = "\"a\"".to_string();
        for _ in 0..n {
            q = format!("EXISTS {{ SELECT (COUNT(*) AS ?c) {{}} GROUP BY <http://e/f>({q}) }}");
        }
        format!("SELECT * {{ FILTER({q}) }}")
    });
    assert!(matches!(out, Err(QueryError::Unsupported(_))), "{out:?}");
}

#[test]
fn sixty_nested_doubled_calls_are_refused_quickly() {
    let n = 60;
    let work = "query_max_parse_work";
    refused_quickly("REGEX", &format!("SELECT ({}'a'{} AS ?x) {{}}", rep("STR(REGEX(", 30), rep(", 'a'))", 30)), work);
    refused_quickly("SUBSTR", &format!("SELECT ({}'a'{} AS ?x) {{}}", rep("SUBSTR(", n), rep(", 1)", n)), work);
    refused_quickly(
        "REPLACE",
        &format!("SELECT ({}'a'{} AS ?x) {{}}", rep("REPLACE(", n), rep(", 'a', 'b')", n)),
        work,
    );
    refused_quickly("!", &format!("SELECT ({}true{} AS ?x) {{}}", rep("!(", n), rep(")", n)), work);
    refused_quickly(
        "GROUP_CONCAT",
        &format!("SELECT ({}'a'{} AS ?x) {{}}", rep("GROUP_CONCAT(", n), rep(")", n)),
        work,
    );
    refused_quickly(
        "FILTERregex",
        &format!("SELECT * {{ FILTER{}'a'{} }}", rep("REGEX(STR(", 30), rep("), 'a')", 30)),
        work,
    );
}

// Far above the limits: refused at once.

fn refused_quickly(name: &str, text: &str, setting: &str) {
    let t = Instant::now();
    match run(text) {
        Err(e @ QueryError::TooComplex { .. }) => {
            let QueryError::TooComplex { setting: s, .. } = &e else { unreachable!() };
            assert_eq!(*s, setting, "{name}: {e}");
            assert!(e.to_string().contains(setting), "{name}: {e}");
        }
        other => panic!("{name} was not refused: {other:?}"),
    }
    assert!(t.elapsed() < Duration::from_secs(10), "{name} took {:?}", t.elapsed());
}

#[test]
fn ten_thousand_levels_are_refused_quickly() {
    let n = 10_000;
    refused_quickly("parentheses", &format!("SELECT ({}1{} AS ?x) {{}}", rep("(", n), rep(")", n)), "query_max_depth");
    refused_quickly("braces", &format!("SELECT * WHERE {}{}", rep("{", n), rep("}", n)), "query_max_depth");
    refused_quickly(
        "subqueries",
        &format!("SELECT * WHERE {}{{}}{}", rep("{ SELECT * WHERE ", n), rep(" }", n)),
        "query_max_depth",
    );
    refused_quickly(
        "OPTIONAL",
        &format!("SELECT * {{ ?s ?p ?o {}{}}}", rep("OPTIONAL { ?s ?p ?o ", n), rep("} ", n)),
        "query_max_depth",
    );
    refused_quickly(
        "FILTER NOT EXISTS",
        &format!("SELECT * {{ {}{}}}", rep("FILTER NOT EXISTS { ", n), rep("} ", n)),
        "query_max_depth",
    );
    refused_quickly("calls", &format!("SELECT ({}1{} AS ?x) {{}}", rep("STR(", n), rep(")", n)), "query_max_depth");
    refused_quickly(
        "[ ]",
        &format!("SELECT * {{ ?s {P} {} ?o {} }}", rep(&format!("[ {P} "), n), rep("] ", n)),
        "query_max_depth",
    );
    refused_quickly("( )", &format!("SELECT * {{ ?s {P} {}1{} }}", rep("( ", n), rep(" )", n)), "query_max_depth");
    refused_quickly(
        "<<( )>>",
        &format!("SELECT * {{ ?s {P} {}?s {P} ?o{} }}", rep(&format!("<<( ?s {P} "), n), rep(" )>>", n)),
        "query_max_depth",
    );
    refused_quickly(
        "<< >>",
        &format!("SELECT * {{ {}?s {P} ?o{} }}", rep("<< ", n), rep(&format!(" {P} ?o >>"), n)),
        "query_max_depth",
    );
}

#[test]
fn five_thousand_element_chains_are_refused_quickly() {
    let n = 5_000;
    let chain = "query_max_chain";
    refused_quickly("UNION", &format!("SELECT * {{ {{}}{} }}", rep(" UNION {}", n)), chain);
    refused_quickly("&&", &format!("SELECT (true{} AS ?x) {{}}", rep(" && true", n)), chain);
    refused_quickly("||", &format!("SELECT (false{} AS ?x) {{}}", rep(" || false", n)), chain);
    refused_quickly("+", &format!("SELECT (1{} AS ?x) {{}}", rep(" + 1", n)), chain);
    refused_quickly("*", &format!("SELECT (1{} AS ?x) {{}}", rep(" * 1", n)), chain);
    refused_quickly("-", &format!("SELECT (1{} AS ?x) {{}}", rep(" - 1", n)), chain);
    refused_quickly("!", &format!("SELECT ({}true AS ?x) {{}}", rep("!", n)), chain);
    refused_quickly("path /", &format!("SELECT * {{ ?s {P}{} ?o }}", rep(&format!("/{P}"), n)), chain);
    refused_quickly("path |", &format!("SELECT * {{ ?s {P}{} ?o }}", rep(&format!("|{P}"), n)), chain);
    refused_quickly("triples", &format!("SELECT * {{ {} }}", rep("?s ?p ?o . ", n)), chain);
    refused_quickly("objects", &format!("SELECT * {{ ?s ?p ?o{} }}", rep(", ?o", n)), chain);
    refused_quickly("predicates", &format!("SELECT * {{ ?s ?p ?o{} }}", rep("; ?p ?o", n)), chain);
    refused_quickly("OPTIONAL", &format!("SELECT * {{ {} }}", rep("OPTIONAL { ?s ?p ?o } ", n)), chain);
    refused_quickly("MINUS", &format!("SELECT * {{ ?s ?p ?o {} }}", rep("MINUS { ?s ?p ?x } ", n)), chain);
    refused_quickly(
        "BIND",
        &format!("SELECT * {{ {} }}", (0..n).map(|i| format!("BIND(1 AS ?v{i}) ")).collect::<String>()),
        chain,
    );
    refused_quickly("FILTER", &format!("SELECT * {{ {} }}", rep("FILTER(true) ", n)), chain);
    refused_quickly("groups", &format!("SELECT * {{ {} }}", rep("{} ", n)), chain);
    refused_quickly("VALUES", &format!("SELECT * {{ {} }}", rep("VALUES ?x { 1 } ", n)), chain);
    refused_quickly(
        "SELECT ( AS )",
        &format!("SELECT {} {{}}", (0..n).map(|i| format!("(1 AS ?v{i}) ")).collect::<String>()),
        chain,
    );
    refused_quickly("collection", &format!("SELECT * {{ ?s ?p ({}) }}", rep(" 1", n)), chain);
    // `.5`: a number, or the separator of a triple whose subject is 5.
    refused_quickly("'.5' triples", &format!("SELECT * {{ ?s ?p ?o{} }}", rep(" .5 ?p ?o", n)), chain);
}

// Texts made to hide brackets from the lexer: refused, never parsed.

fn not_parsed(name: &str, text: &str) {
    match run(text) {
        Err(QueryError::TooComplex { .. }) => {}
        Err(QueryError::Syntax(e)) if e.contains("may be an IRI") => {}
        other => panic!("{name} was not refused before parsing: {other:?}"),
    }
}

#[test]
fn brackets_the_parser_reads_are_always_counted() {
    let deep = |n: usize| format!("{}1{}", rep("(", n), rep(")", n));
    let d = deep(10_000);
    // `<` after an operand in an expression compares; the `>` further on
    // does not make an IRI of what is between.
    not_parsed("less than", &format!("SELECT * {{ FILTER(1 <{d}> 0) }}"));
    not_parsed("less than, no space", &format!("SELECT * {{ FILTER(1<{d}>0) }}"));
    not_parsed("after 1.e5", &format!("SELECT * {{ FILTER(1.e5 <{d}> 0) }}"));
    not_parsed("after true-1", &format!("SELECT * {{ FILTER(true-1 <{d}> 0) }}"));
    not_parsed("after a string", &format!("SELECT * {{ FILTER('a' <{d}> 0) }}"));
    not_parsed("after a tagged string", &format!("SELECT * {{ FILTER('a'@en-GB <{d}> 0) }}"));
    not_parsed("after a call", &format!("SELECT * {{ FILTER(STR(1) <{d}> 0) }}"));
    // An unterminated long string is `""` and a short string: the rest is
    // code.
    not_parsed("unterminated \"\"\"", &format!("SELECT * {{ VALUES (?a ?b) {{ (\"\"\"x\" ) }} FILTER({d}) }}"));
    not_parsed("unterminated '''", &format!("SELECT * {{ VALUES (?a ?b) {{ ('''x' ) }} FILTER({d}) }}"));
    // A long string with a bad escape after the brackets is not one.
    not_parsed("bad escape", &format!("SELECT * {{ VALUES (?a ?b) {{ (\"\"\"x\" ) }} FILTER({d}) \"\\q\"\"\" }}"));
    // A `#` in an IRI is not a comment.
    not_parsed("# in an IRI", &format!("SELECT * {{ ?s <http://x/#> ?o FILTER({d}) }}"));
    // Escaped quotes do not end strings.
    not_parsed("escaped quote", &format!("SELECT * {{ ?s ?p 'a\\'' FILTER({d}) }}"));
    // FILTER run into a function name: expression or collection, the
    // lexer cannot tell, and refuses what it cannot measure.
    not_parsed("FILTERregex", &format!("SELECT * {{ FILTERregex(?a <a:b,'> ({d}) ', ({d})) }}"));
    not_parsed("filter: prefix", &format!("PREFIX : <http://x/> SELECT * {{ filter:x(?a <a:b,'> ({d}) ', ({d})) }}"));
}

#[test]
fn lexing_is_linear() {
    // Shapes that make a naive lexer rescan: unterminated strings and IRIs.
    let pieces = [
        "\"\"\"x\\q",
        "'a\n",
        "<a:b ",
        "'''",
        "\"",
        "<",
        "?a<b",
        "#\n",
        "1.e",
        ".5.",
        "a.",
        "a-",
        "ex:a.",
        "a\\",
        "ex:a\\",
        "FILTERx(",
        "filter:x(?a <b:c>",
        "\"\"\"\"",
        "<<",
        ">>",
        "@en-",
        "^^",
        "a.b:",
    ];
    let wraps: [fn(&str) -> String; 3] = [
        |body| format!("SELECT * {{ FILTER({body}) }}"),
        |body| format!("SELECT * {{ {body} }}"),
        |body| format!("SELECT * {{ ?s ?p ({body}) }}"),
    ];
    for p in pieces {
        for (w, wrap) in wraps.iter().enumerate() {
            let text = wrap(&p.repeat((1 << 20) / p.len()));
            let t = Instant::now();
            let _ = complexity(&text);
            assert!(t.elapsed() < Duration::from_secs(10), "{p:?} in form {w} took {:?}", t.elapsed());
        }
    }
}

// SERVICE, in the algebra.

#[test]
fn service_in_a_literal_or_iri_is_not_service() {
    let out = run("SELECT (\"SERVICE <http://x>\" AS ?s) {}").unwrap();
    assert!(String::from_utf8(out.data).unwrap().contains("SERVICE <http://x>"));
    run("SELECT * { ?s <http://x/SERVICE> ?o }").unwrap();
    run("SELECT * { ?s ?p ?o FILTER(?o != 'SERVICE ') }").unwrap();
    run("SELECT * { ?s ?p ?o } # SERVICE <http://x> { }").unwrap();
}

#[test]
fn service_anywhere_is_refused() {
    for text in [
        "SELECT * { SERVICE <http://x> { ?s ?p ?o } }",
        "SELECT * { SERVICE SILENT <http://x> { ?s ?p ?o } }",
        "SELECT * { ?s ?p ?o FILTER EXISTS { SERVICE <http://x> { ?s ?p ?o } } }",
        "SELECT * { ?s ?p ?o FILTER NOT EXISTS { SERVICE <http://x> { ?s ?p ?o } } }",
        "SELECT * { { SELECT * { SERVICE ?x { ?s ?p ?o } } } }",
        "SELECT * { OPTIONAL { GRAPH ?g { SERVICE <http://x> {} } } }",
        "SELECT (EXISTS { SERVICE <http://x> {} } AS ?b) {}",
        "ASK { MINUS { SERVICE <http://x> {} } }",
        "CONSTRUCT { ?s ?p ?o } WHERE { SERVICE <http://x> { ?s ?p ?o } }",
    ] {
        assert!(matches!(run(text), Err(QueryError::Service)), "{text}");
    }
}

#[test]
fn too_complex_is_invalid_argument_naming_the_setting() {
    let e = run(&format!("SELECT * WHERE {}{}", rep("{", 10_000), rep("}", 10_000))).unwrap_err();
    assert_eq!(e.to_string(), "query has 10000 levels of nested brackets; the limit is 64 (query_max_depth)");
    let status = to_status(HubError::Query(e));
    assert_eq!(status.code(), tonic::Code::InvalidArgument);
    assert!(status.message().contains("query_max_depth"));
}

// Cancellation of work done in memory.

/// `VALUES ?v { 1 ... 1000 }`.
fn values(var: &str) -> String {
    format!("VALUES ?{var} {{ {} }}", (1..=1000).map(|i| i.to_string()).collect::<Vec<_>>().join(" "))
}

/// Run with `timeout`, the token cancelled by another thread at that time
/// as the service does; the error, and how long it took.
fn cancelled_at(text: &str, timeout: Duration) -> (Result<QueryOutput, QueryError>, Duration) {
    let token = CancellationToken::new();
    let canceller = {
        let token = token.clone();
        std::thread::spawn(move || {
            std::thread::sleep(timeout);
            token.cancel();
        })
    };
    let t = Instant::now();
    let r = run_with(text, limits(timeout), token);
    let elapsed = t.elapsed();
    canceller.join().unwrap();
    (r, elapsed)
}

fn stops(name: &str, text: &str) {
    let (r, elapsed) = cancelled_at(text, Duration::from_millis(500));
    assert!(matches!(r, Err(QueryError::Timeout(_))), "{name}: {:?}", r.map(|o| o.rows));
    // Timing goals belong in benches: this proves it stops at all.
    assert!(elapsed < Duration::from_secs(10), "{name} stopped only after {elapsed:?}");
}

#[test]
fn values_cross_product_count_stops_at_the_deadline() {
    // One row, after 10^9 combinations made in memory: the store is never
    // read, so only the deadline filter on each VALUES row can stop it.
    stops(
        "COUNT over 1000^3",
        &format!("SELECT (COUNT(*) AS ?n) {{ {} {} {} }}", values("a"), values("b"), values("c")),
    );
}

#[test]
fn values_cross_product_rows_stop_at_the_deadline() {
    stops("rows of 1000^3", &format!("SELECT * {{ {} {} {} }}", values("a"), values("b"), values("c")));
}

#[test]
fn values_filtered_to_nothing_stops_at_the_deadline() {
    stops(
        "a filter that drops every row",
        &format!("SELECT * {{ {} {} {} FILTER(?a + ?b + ?c < 0) }}", values("a"), values("b"), values("c")),
    );
}

#[test]
fn values_in_exists_stops_at_the_deadline() {
    stops(
        "NOT EXISTS over VALUES",
        &format!(
            "SELECT (COUNT(*) AS ?n) {{ {} {} FILTER NOT EXISTS {{ {} FILTER(?c = 0) }} }}",
            values("a"),
            values("b"),
            values("c")
        ),
    );
}

#[test]
fn run_stops_at_its_own_deadline() {
    // The token is never cancelled by the caller.
    let t = Instant::now();
    let text = format!("SELECT (COUNT(*) AS ?n) {{ {} {} {} }}", values("a"), values("b"), values("c"));
    let r = run_with(&text, limits(Duration::from_millis(300)), CancellationToken::new());
    assert!(matches!(r, Err(QueryError::Timeout(_))), "{:?}", r.map(|o| o.rows));
    assert!(t.elapsed() < Duration::from_secs(10), "{:?}", t.elapsed());
}

#[test]
fn long_property_paths_stop_at_the_deadline() {
    // Each step of `<p>*` over the cycle reaches all 20 nodes, and a
    // sequence does not deduplicate: 20^12 paths.
    stops("sequence of *", &format!("SELECT (COUNT(*) AS ?n) {{ ?a {}{P}* ?b }}", rep(&format!("{P}*/"), 11)));
    stops("nested *", &format!("SELECT (COUNT(*) AS ?n) {{ ?a {}{P}{} ?b }}", rep("(", 24), rep(")*", 24)));
    stops(
        "sequence of alternatives",
        &format!("SELECT (COUNT(*) AS ?n) {{ ?a {}({P}|^{P})* ?b }}", rep(&format!("({P}|^{P})*/"), 11)),
    );
}

#[test]
fn store_cross_products_stop_at_the_deadline() {
    // 20^6 combinations of the store's 20 triples (9 s in all). With a
    // seventh pattern one store read fans out to 20^5 combinations, made
    // before the next check: that stops only some 10 s late (see `run`).
    let text = format!(
        "SELECT (COUNT(*) AS ?n) {{ {} }}",
        (0..6).map(|i| format!("?s{i} ?p{i} ?o{i} . ")).collect::<String>()
    );
    stops("6 patterns", &text);
}

// Real queries are far from the limits.

#[test]
fn golden_queries_are_within_the_limits() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/queries");
    let mut seen = 0;
    for e in std::fs::read_dir(dir).unwrap() {
        let path = e.unwrap().path();
        if path.extension().is_some_and(|x| x == "rq") {
            let text = std::fs::read_to_string(&path).unwrap();
            let c = complexity(&text);
            assert!(c.depth <= 8 && c.chain <= 32 && c.total <= 64, "{}: {c:?}", path.display());
            run(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            seen += 1;
        }
    }
    assert!(seen >= 5);
}

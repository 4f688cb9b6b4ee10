//! Read-only SPARQL over a chosen set of graphs.
//!
//! The dataset is set by the server after parsing: the default graph is the
//! union of the allowed graphs and only they are available as named graphs,
//! so `FROM`, `FROM NAMED` and `GRAPH` in the text cannot widen it. Updates
//! (including `LOAD`) and `SERVICE` are refused before evaluation.
//!
//! Any tenant can send any text, so the text is treated as hostile:
//!
//! * The parser (spargebra, a recursive-descent PEG), the optimiser and the
//!   evaluator (sparopt, spareval) recurse once per level of nesting and,
//!   for left-deep operator chains (`a || b || c`, `{} UNION {}`, `p/q/r`,
//!   the triples of one group, ...), once per element. Before any parsing,
//!   [`complexity`] measures the text in one linear pass and queries deeper
//!   than [`Limits::max_depth`], with a longer chain than
//!   [`Limits::max_chain`] or more links in all than [`Limits::max_total`]
//!   are refused ([`QueryError::TooComplex`]), and so are queries that would
//!   make the parser backtrack too much ([`Limits::max_parse_work`]: it
//!   reads the arguments of some calls twice, so nesting them is
//!   exponential, and parsing cannot be cancelled). Parsing and evaluation then
//!   run on a thread of [`QUERY_STACK_BYTES`], which the tests in
//!   `tests/query_hostile.rs` show is enough for any query within the
//!   default limits.
//! * `SERVICE` is found in the parsed algebra, wherever it is (inside
//!   `EXISTS`, subqueries, ...), not in the text.
//! * oxigraph checks its cancellation token only when the store yields a
//!   quad. Work done in memory (joins of `VALUES`, aggregates over them)
//!   never looks at it, so every `VALUES` table is wrapped in a filter that
//!   calls a function of this module, which checks the deadline; results are
//!   also checked for the deadline row by row. See [`run`] for what can and
//!   cannot be stopped.
//! * sparopt's join reordering takes time growing with the fourth power of
//!   the number of patterns joined in one group (128 patterns: ~2 s, 512:
//!   minutes) and cannot be cancelled, so large queries are evaluated
//!   without it ([`OPTIMISE_MAX_PATTERNS`], [`OPTIMISE_MAX_JOIN`],
//!   [`OPTIMISE_MAX_EXPRESSIONS`]): they still run, in the order written,
//!   and stay cancellable.

use std::time::{Duration, Instant};

use oxigraph::io::{JsonLdProfileSet, RdfFormat, RdfSerializer};
use oxigraph::model::{GraphName, Literal, NamedNode, NamedOrBlankNode, Term};
pub use oxigraph::sparql::CancellationToken;
use oxigraph::sparql::results::{QueryResultsFormat, QueryResultsSerializer};
use oxigraph::sparql::{QueryEvaluationError, QueryResults, SparqlEvaluator};
use spargebra::algebra::{AggregateExpression, Expression, Function, GraphPattern, OrderExpression};
use spargebra::{Query, SparqlParser};

/// Default for [`Limits::max_depth`]: brackets (`(`, `{`, `[`, `<<`) nested
/// in one another. Hand-written queries rarely go past 15 (a subquery costs
/// two: its `{` and its `WHERE {`); 64 leaves room for generated ones while
/// the parser's stack (about 5 KiB per level at most) stays well under
/// [`QUERY_STACK_BYTES`].
pub const DEFAULT_MAX_DEPTH: usize = 64;

/// Default for [`Limits::max_chain`]: operators and separators in one
/// group (see [`Complexity::chain`]): 512 triples in one group, a UNION of
/// about 250 branches, 512 `&&` in one bracket. Each costs one level of
/// recursion in the optimiser and evaluator (1 to 4 KiB of stack).
pub const DEFAULT_MAX_CHAIN: usize = 512;

/// Default for [`Limits::max_total`]: operators, separators and
/// sub-patterns in the whole query (the sum of all chains). Chains nested
/// in one another multiply: 64 levels of 512-element chains make an algebra
/// 32,000 levels deep, and evaluation work that is quadratic in it (each
/// `BIND` copies a row as wide as the query's variables) then takes minutes
/// that cannot be cancelled. 4096 is some 40 KiB of dense query text.
pub const DEFAULT_MAX_TOTAL: usize = 4096;

/// Default for [`Limits::max_parse_work`] ([`Complexity::parse_work`]).
/// spargebra tries two alternatives for `REGEX`, `SUBSTR`, `REPLACE`,
/// `GROUP_CONCAT`, the operand of `!` and a function call in `GROUP BY`,
/// `HAVING`, `ORDER BY` or `FILTER`, reading their arguments twice, so
/// nesting them doubles the work at each level (20 nested `REGEX` take 5 s;
/// the 64 levels the depth limit allows, longer than the universe has
/// existed), and parsing cannot be cancelled. The costliest shape measured
/// (`GROUP_CONCAT(DISTINCT` nested around a syntax error) takes 2.7 µs per
/// unit, so this bounds the extra parsing to about 0.7 s; 14 nested
/// `REGEX` stay within it, a query with a handful is far from it.
pub const DEFAULT_MAX_PARSE_WORK: usize = 1 << 18;

/// Stack of the thread that parses and evaluates a query. The worst
/// queries within the default limits found by `tests/query_hostile.rs` and
/// a stack probe (chains nested in chains up to [`DEFAULT_MAX_TOTAL`], each
/// level's chain starting with the next level, and 64 levels of the
/// costliest brackets) need about 14 MiB with the dependencies optimised as
/// in every profile of this crate; this leaves nine times that for other
/// shapes and less optimised builds. It is reserved address space: only the
/// pages a query touches are backed by memory, a few hundred KiB for
/// ordinary queries.
pub const QUERY_STACK_BYTES: usize = 128 << 20;

/// Queries with more expression nodes than this are evaluated without the
/// optimiser (its handling of arithmetic is quadratic: 512 nested `+` take
/// 11 ms, 32,000 take 30 s).
pub const OPTIMISE_MAX_EXPRESSIONS: usize = 1024;

/// Queries with more graph patterns than this (triples, property paths,
/// joins, unions, ... counted in the parsed algebra) are evaluated without
/// oxigraph's optimiser, whose time grows with a power of this number and
/// cannot be cancelled. At this size the optimiser takes at most ~0.1 s.
pub const OPTIMISE_MAX_PATTERNS: usize = 96;

/// Queries joining more patterns than this in one group are evaluated
/// without the optimiser (its join reordering is quartic in this number:
/// 48 patterns take ~35 ms, 128 about 2 s).
pub const OPTIMISE_MAX_JOIN: usize = 48;

/// The custom function the deadline filter calls; not for use in queries
/// (a query that calls it gets `true` until the deadline).
const ALIVE: &str = "urn:semmap:internal:alive";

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
    /// RDF/XML (graphs).
    RdfXml,
}

/// The result format for each form of query: solutions and booleans
/// (SELECT, ASK) in `solutions`, graphs (CONSTRUCT, DESCRIBE) in `graph`;
/// `None` for that form's default (SPARQL JSON, Turtle). The query's form
/// is known only once it is parsed, so a caller that negotiates (HTTP
/// `Accept`) says what it wants for both.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Formats {
    /// For SELECT and ASK.
    pub solutions: Option<ResultFormat>,
    /// For CONSTRUCT and DESCRIBE.
    pub graph: Option<ResultFormat>,
}

impl From<Option<ResultFormat>> for Formats {
    /// One format asked for whatever the form: a form it does not fit is
    /// refused ([`QueryError::Format`]).
    fn from(format: Option<ResultFormat>) -> Formats {
        Formats { solutions: format, graph: format }
    }
}

/// Why a query was refused or failed.
#[derive(Debug, thiserror::Error)]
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
    /// The text nests or chains more than the limits allow (refused before
    /// parsing, see [`complexity`]).
    #[error("query has {value} {what}; the limit is {limit} ({setting})")]
    TooComplex {
        /// What was measured, e.g. "levels of nested brackets".
        what: &'static str,
        /// The query's value.
        value: usize,
        /// The limit it exceeds.
        limit: usize,
        /// The server setting holding the limit.
        setting: &'static str,
    },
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
    /// Wall-clock time from the start of [`run`]. The caller cancels the
    /// token when it passes; [`run`] also stops at it by itself.
    pub timeout: Duration,
    /// Deepest bracket nesting of the text ([`Complexity::depth`]); at most
    /// [`DEFAULT_MAX_DEPTH`] for the stack of [`QUERY_STACK_BYTES`].
    pub max_depth: usize,
    /// Longest chain in one group ([`Complexity::chain`]); at most
    /// [`DEFAULT_MAX_CHAIN`] for the stack of [`QUERY_STACK_BYTES`].
    pub max_chain: usize,
    /// All chains together ([`Complexity::total`]); at most
    /// [`DEFAULT_MAX_TOTAL`] for the stack and for bounded evaluation time.
    pub max_total: usize,
    /// How much the parser may read again ([`Complexity::parse_work`]),
    /// which bounds its time: parsing cannot be cancelled.
    pub max_parse_work: usize,
}

impl Limits {
    /// Limits with the given row, size and time bounds and the default
    /// complexity limits.
    pub const fn new(rows: usize, bytes: usize, timeout: Duration) -> Limits {
        Limits {
            rows,
            bytes,
            timeout,
            max_depth: DEFAULT_MAX_DEPTH,
            max_chain: DEFAULT_MAX_CHAIN,
            max_total: DEFAULT_MAX_TOTAL,
            max_parse_work: DEFAULT_MAX_PARSE_WORK,
        }
    }
}

/// The shape of a query's text, measured by [`complexity`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Complexity {
    /// Deepest nesting of brackets: `(`, `{`, `[` and `<<`.
    pub depth: usize,
    /// Most links in one chain: within one group (`{ }`) the separators
    /// `.` `;` `,`, the path operators `/` `|` `*` `+` `?` `!`, `UNION`, the
    /// brackets opened directly in it (sub-groups, `OPTIONAL {}`,
    /// `FILTER()`, `BIND()`, `VALUES {}`, blank nodes `[ ]`) and the items
    /// of its collections `( )`; within one expression bracket the
    /// operators `||` `&&` `+` `-` `*` `/` `!`. Everything that spargebra
    /// folds into a left-deep tree (or sparopt into a join) is one of these.
    /// Argument lists, `IN` lists, `VALUES` data, `GROUP BY` and `ORDER BY`
    /// lists are flat vectors and are not counted.
    pub chain: usize,
    /// Links of all chains together.
    pub total: usize,
    /// What the parser reads again, beyond one pass over the text: each
    /// token (a string or comment counting one more per 32 bytes) inside
    /// the arguments of a construct read twice (see
    /// [`DEFAULT_MAX_PARSE_WORK`]) counts once more, three times more when
    /// nested in two, and so on. An over-estimate: `REGEX` with three
    /// arguments, for one, is in fact read once.
    pub parse_work: usize,
    /// The byte offset of a `<` that the parser could read either as an
    /// IRI or as "less than" with different brackets in each reading (only
    /// possible after `FILTER` or `SELECT` run together with the word that
    /// follows, or a prefix whose name starts with `filter`). Such a query
    /// is refused: its depth cannot be known without parsing it.
    pub ambiguous: Option<usize>,
}

/// Measure the nesting depth and the chains of a query's text, in one pass
/// over it and without parsing.
///
/// It skips string literals (all four quote forms, with their escapes),
/// IRIs and `#` comments exactly where the parser does, so that nothing the
/// parser would read as brackets or operators is hidden from the count; in
/// particular `<` is read as an IRI only where the parser can read one (not
/// after an operand inside an expression, where it is "less than"). Where
/// the parser would stop on an error, the lexer reads on, so text the
/// parser rejects may be over-counted; text it accepts is counted as it
/// reads it.
pub fn complexity(text: &str) -> Complexity {
    Lexer::new(text.as_bytes()).run()
}

/// Refuse text above the limits, naming the limit and its setting.
fn check_complexity(text: &str, limits: &Limits) -> Result<(), QueryError> {
    let c = complexity(text);
    if c.depth > limits.max_depth {
        return Err(QueryError::TooComplex {
            what: "levels of nested brackets",
            value: c.depth,
            limit: limits.max_depth,
            setting: "query_max_depth",
        });
    }
    if let Some(at) = c.ambiguous {
        return Err(QueryError::Syntax(format!(
            "the `<` at byte {at} may be an IRI or \"less than\" (after FILTER or SELECT run together \
             with the next word, or a prefix named filter...): separate the keyword from that word"
        )));
    }
    if c.chain > limits.max_chain {
        return Err(QueryError::TooComplex {
            what: "operators or separators in one group",
            value: c.chain,
            limit: limits.max_chain,
            setting: "query_max_chain",
        });
    }
    if c.parse_work > limits.max_parse_work {
        return Err(QueryError::TooComplex {
            what: "tokens the parser reads again (the arguments of nested REGEX, SUBSTR, REPLACE, GROUP_CONCAT, \
                   ! and function calls in FILTER, GROUP BY, HAVING, ORDER BY are read twice per level)",
            value: c.parse_work,
            limit: limits.max_parse_work,
            setting: "query_max_parse_work",
        });
    }
    if c.total > limits.max_total {
        return Err(QueryError::TooComplex {
            what: "operators, separators and sub-patterns in all",
            value: c.total,
            limit: limits.max_total,
            setting: "query_max_total",
        });
    }
    Ok(())
}

/// What a bracket opened, as far as the lexer needs to know.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    /// Outside any bracket.
    Root,
    /// `{ }`: a group graph pattern (or template, or `EXISTS` body).
    Group,
    /// `{ }` after `VALUES`: data rows, a flat table.
    Data,
    /// `( )` of a `VALUES` variable list or data row: flat.
    Row,
    /// `( )` in an expression: `FILTER(...)`, `BIND(...)`, function calls,
    /// `SELECT (... AS ?x)`, `GROUP BY (...)`, ...
    Expr,
    /// `( )` in a triple: a collection or a property path group.
    Term,
    /// `( )` that the parser may read as either: after a word that begins
    /// with FILTER or SELECT without being that keyword (`FILTERregex(`,
    /// `SELECTDISTINCT`, `filter:x`), which the parser can split. Counted
    /// as a collection (every token is a link); a `<` after an operand,
    /// which would be an IRI in one reading and "less than" in the other,
    /// is accepted only where both readings see the same brackets.
    Either,
    /// `[ ]`: a blank node property list.
    Bnode,
    /// `<< >>`: a reified triple (`<<(` opens this and a [`Kind::Term`]).
    Reified,
}

/// What a keyword seen in a group announces for its next `(`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Pending {
    None,
    /// `FILTER` or `BIND`: an expression.
    Expr,
    /// A word that starts with `FILTER`: maybe an expression.
    Either,
}

struct Frame {
    kind: Kind,
    /// The index of the frame whose chain this frame's links lengthen:
    /// itself for groups and expressions, the enclosing one for blank nodes,
    /// collections and paths (their triples join the group's), none for
    /// `VALUES` data.
    counter: Option<usize>,
    /// Links counted for this frame (when it is its own counter).
    links: usize,
    /// `SELECT` was seen in this frame: its `( )` are expressions.
    select: bool,
    /// A word starting with `SELECT` was seen: its `( )` may be.
    maybe_select: bool,
    /// What the next `(` opens, after `FILTER` or `BIND`.
    pending: Pending,
    /// `VALUES` was seen and its data `{` not yet opened.
    values_pending: bool,
    /// How many times the parser reads this frame's text (saturating).
    reads: usize,
}

struct Lexer<'a> {
    s: &'a [u8],
    i: usize,
    stack: Vec<Frame>,
    /// The previous token ends an operand (a variable, term, literal, or a
    /// closing bracket): in an expression, a `<` now is "less than".
    operand: bool,
    max_depth: usize,
    max_chain: usize,
    total: usize,
    ambiguous: Option<usize>,
    /// The end of the last run of name characters found to hold no `:`: a
    /// word starting before it needs no rescan (which would be quadratic on
    /// `a.a.a.a...`).
    no_colon_until: usize,
    /// Parser work so far ([`Complexity::parse_work`]).
    work: usize,
    /// The factor by which the next bracket's text is read more often than
    /// its parent's: 2 after `REGEX`, `!`, ..., 4 after `! REGEX`.
    rereads: usize,
    /// The current token leaves [`Lexer::rereads`] for the next one.
    keep_rereads: bool,
    /// The previous token was `!` (`!!x` reads `x` twice, not four times).
    after_bang: bool,
    /// What was just read was blank or a comment, not a token.
    keep_blank: bool,
}

/// Bytes of a name (prefixed name, keyword, blank node label) besides
/// ASCII letters and digits: `_`, and everything non-ASCII (the parser
/// refuses the few non-ASCII characters it does not allow).
fn is_name_byte(c: u8) -> bool {
    c.is_ascii_alphanumeric() || c == b'_' || c >= 0x80
}

impl<'a> Lexer<'a> {
    fn new(s: &'a [u8]) -> Self {
        let root = Frame {
            kind: Kind::Root,
            counter: Some(0),
            links: 0,
            select: false,
            maybe_select: false,
            pending: Pending::None,
            values_pending: false,
            reads: 1,
        };
        Lexer {
            s,
            i: 0,
            stack: vec![root],
            operand: false,
            max_depth: 0,
            max_chain: 0,
            total: 0,
            ambiguous: None,
            no_colon_until: 0,
            work: 0,
            rereads: 1,
            keep_rereads: false,
            after_bang: false,
            keep_blank: false,
        }
    }

    fn at(&self, k: usize) -> u8 {
        self.s.get(k).copied().unwrap_or(0)
    }

    fn top(&mut self) -> &mut Frame {
        let n = self.stack.len() - 1;
        &mut self.stack[n]
    }

    fn kind(&self) -> Kind {
        self.stack[self.stack.len() - 1].kind
    }

    /// Count `n` links in the current frame's chain.
    fn links(&mut self, n: usize) {
        if let Some(c) = self.stack[self.stack.len() - 1].counter {
            let f = &mut self.stack[c];
            f.links += n;
            self.max_chain = self.max_chain.max(f.links);
            self.total += n;
        }
    }

    /// A term (variable, IRI, literal, name) was read: an item of a
    /// collection, and an operand.
    fn term(&mut self) {
        if matches!(self.kind(), Kind::Term | Kind::Either) {
            self.links(1);
        }
        self.operand = true;
    }

    fn open(&mut self, kind: Kind) {
        let n = self.stack.len();
        let parent = self.stack[n - 1].kind;
        let counter = match kind {
            Kind::Root | Kind::Group | Kind::Expr => Some(n),
            Kind::Data | Kind::Row => None,
            Kind::Term | Kind::Either | Kind::Bnode | Kind::Reified => self.stack[n - 1].counter,
        };
        // An opening bracket is an item of the chain it opens in (a
        // sub-group of a group, a FILTER, a blank node, a collection member)
        // except inside expressions, where arguments are flat lists, and the
        // variable list of VALUES, which belongs to its data block.
        if parent != Kind::Expr && kind != Kind::Row {
            self.links(1);
        }
        let reads = self.stack[n - 1].reads.saturating_mul(self.rereads);
        self.stack.push(Frame {
            kind,
            counter,
            links: 0,
            select: false,
            maybe_select: false,
            pending: Pending::None,
            values_pending: false,
            reads,
        });
        self.max_depth = self.max_depth.max(n);
        self.operand = false;
    }

    fn close(&mut self) {
        // A closer without an opener is a syntax error where it stands; the
        // parser reads nothing after it.
        if self.stack.len() > 1 {
            self.stack.pop();
        }
        self.operand = true;
    }

    /// What a `(` opens here.
    fn paren_kind(&mut self) -> Kind {
        let top = self.top();
        let pending = std::mem::replace(&mut top.pending, Pending::None);
        match top.kind {
            Kind::Expr => Kind::Expr,
            Kind::Either => Kind::Either,
            Kind::Data => Kind::Row,
            Kind::Row | Kind::Term | Kind::Bnode | Kind::Reified => Kind::Term,
            Kind::Root | Kind::Group => {
                if top.values_pending {
                    Kind::Row
                } else if pending == Pending::Expr || top.select || top.kind == Kind::Root {
                    Kind::Expr
                } else if pending == Pending::Either || top.maybe_select {
                    Kind::Either
                } else {
                    Kind::Term
                }
            }
        }
    }

    /// The end of a string literal starting at `self.i` with quote `q`, as
    /// the parser reads it, or `None` where the parser cannot read one.
    fn string_end(&self, q: u8) -> Option<usize> {
        let long = self.at(self.i + 1) == q && self.at(self.i + 2) == q;
        if long {
            let mut k = self.i + 3;
            while k < self.s.len() {
                if self.s[k] == q && self.at(k + 1) == q && self.at(k + 2) == q {
                    return Some(k + 3);
                }
                if self.s[k] == b'\\' {
                    match self.escape_end(k) {
                        Some(e) => k = e,
                        None => break,
                    }
                } else {
                    k += 1;
                }
            }
            // No valid long string (unterminated, or a bad escape): the
            // parser reads the empty short string `""` and goes on from the
            // third quote.
            return Some(self.i + 2);
        }
        let mut k = self.i + 1;
        while k < self.s.len() {
            match self.s[k] {
                c if c == q => return Some(k + 1),
                b'\\' => k = self.escape_end(k)?,
                b'\n' | b'\r' => return None,
                _ => k += 1,
            }
        }
        None
    }

    /// The end of the escape sequence at `k` (`\t`, `\u0041`, ...), if valid.
    fn escape_end(&self, k: usize) -> Option<usize> {
        let hex = |from: usize, n: usize| (from..from + n).all(|j| self.at(j).is_ascii_hexdigit());
        match self.at(k + 1) {
            b't' | b'b' | b'n' | b'r' | b'f' | b'"' | b'\'' | b'\\' => Some(k + 2),
            b'u' if hex(k + 2, 4) => Some(k + 6),
            b'U' if hex(k + 2, 8) => Some(k + 10),
            _ => None,
        }
    }

    /// The end of an IRI `<...>` starting at `self.i`, if the text there has
    /// the shape of one (no space, `<`, `"`, `{`, `}`, `|`, `^` or backtick
    /// before the `>`: the parser refuses those in IRIs). Otherwise the `<`
    /// is read as an operator and what follows is lexed, hiding nothing.
    fn iri_end(&self) -> Option<usize> {
        let mut k = self.i + 1;
        while k < self.s.len() {
            match self.s[k] {
                b'>' => return Some(k + 1),
                c if c <= b' ' => return None,
                b'<' | b'"' | b'{' | b'}' | b'|' | b'^' | b'`' => return None,
                _ => k += 1,
            }
        }
        None
    }

    /// A `<` after an operand in a bracket that may be an expression or a
    /// collection ([`Kind::Either`]).
    fn ambiguous_less(&mut self) {
        if self.at(self.i + 1) != b'<' {
            match self.iri_end() {
                // Not an IRI: both readings have "less than" here.
                None => {
                    self.i += 1;
                    self.operand = false;
                    return;
                }
                Some(end) => {
                    let inner = &self.s[self.i + 1..end - 1];
                    // Skipped as an IRI, nothing in it can open, close or
                    // hide anything in the other reading; its operators
                    // are counted for that reading.
                    if !inner.iter().any(|c| matches!(c, b'(' | b')' | b'[' | b']' | b'\'' | b'#' | b'\\')) {
                        let ops = inner.iter().filter(|c| b"/|*+-!&,;.".contains(c)).count();
                        self.links(ops);
                        self.i = end;
                        self.term();
                        return;
                    }
                }
            }
        }
        // `<<`, or an IRI-shaped text holding brackets, quotes or `#`: the
        // two readings see different code. Refuse the query.
        self.ambiguous.get_or_insert(self.i);
        self.i = self.s.len();
    }

    /// A numeric literal as the parser reads it (`1`, `1.5`, `.5`, `1.e5`,
    /// `1e5`): its end.
    fn number_end(&self) -> usize {
        let digits = |mut k: usize| {
            while self.at(k).is_ascii_digit() {
                k += 1;
            }
            k
        };
        let exponent = |k: usize| {
            if matches!(self.at(k), b'e' | b'E') {
                let j = if matches!(self.at(k + 1), b'+' | b'-') { k + 2 } else { k + 1 };
                if self.at(j).is_ascii_digit() {
                    return Some(digits(j));
                }
            }
            None
        };
        let int_end = digits(self.i);
        let had_int = int_end > self.i;
        if self.at(int_end) == b'.' {
            let frac_end = digits(int_end + 1);
            let had_frac = frac_end > int_end + 1;
            if let Some(e) = exponent(frac_end).filter(|_| had_int || had_frac) {
                return e;
            }
            if had_frac {
                return frac_end;
            }
        }
        exponent(int_end).unwrap_or(int_end)
    }

    /// A name: a prefixed name or blank node label (with a `:`, read as
    /// the parser reads PN_PREFIX and PN_LOCAL: `-` and `.` inside, `\`
    /// escapes, no `.` at the end), or else a keyword or function name
    /// (letters, digits and `_` only, as the parser matches keywords).
    fn word(&mut self) {
        let start = self.i;
        let mut k = start;
        let mut colon = false;
        while start >= self.no_colon_until && k < self.s.len() {
            let c = self.s[k];
            if c == b'\\' && colon {
                // Escapes (`ex:a\,b`) are only valid in the local part.
                k += 2;
            } else if is_name_byte(c) || matches!(c, b'-' | b'.' | b'%') {
                k += 1;
            } else if c == b':' {
                colon = true;
                k += 1;
            } else {
                break;
            }
        }
        let k = k.min(self.s.len());
        if !colon {
            self.no_colon_until = self.no_colon_until.max(k);
        }
        if colon {
            let mut k = k;
            while k > start + 1 && self.s[k - 1] == b'.' {
                k -= 1;
            }
            self.i = k;
            self.call_name();
            if self.s[start..k].len() >= 6 && self.s[start..start + 6].eq_ignore_ascii_case(b"FILTER") {
                self.top().pending = Pending::Either;
            }
            self.term();
            return;
        }
        let mut k = start;
        while k < self.s.len() && is_name_byte(self.s[k]) {
            k += 1;
        }
        let k = k.max(start + 1);
        self.i = k;
        let w = &self.s[start..k];
        let is = |kw: &str| w.eq_ignore_ascii_case(kw.as_bytes());
        let starts = |kw: &str| w.len() > kw.len() && w[..kw.len()].eq_ignore_ascii_case(kw.as_bytes());
        if is("SELECT") {
            self.top().select = true;
        } else if starts("SELECT") {
            self.top().maybe_select = true;
        } else if is("FILTER") || is("BIND") {
            self.top().pending = Pending::Expr;
        } else if starts("FILTER") {
            self.top().pending = Pending::Either;
        } else if is("VALUES") {
            self.top().values_pending = true;
        } else if is("UNION") {
            self.links(1);
        }
        // A function the parser reads twice; a word ending with its name may
        // be a keyword run into it (`FILTERregex(`).
        let ends = |kw: &str| w.len() >= kw.len() && w[w.len() - kw.len()..].eq_ignore_ascii_case(kw.as_bytes());
        if ends("REGEX") || ends("SUBSTR") || ends("REPLACE") || ends("GROUP_CONCAT") {
            self.rereads = self.rereads.saturating_mul(2);
        }
        if w == b"true" || w == b"false" {
            self.term();
        } else {
            self.keep_rereads = true;
            self.operand = false;
            if self.kind() == Kind::Term || self.kind() == Kind::Either {
                self.links(1);
            }
        }
    }

    /// A name or IRI was read: outside expressions, a function called by it
    /// (`GROUP BY ex:f(...)`, `FILTER <f>(...)`) is read twice.
    fn call_name(&mut self) {
        if matches!(self.kind(), Kind::Root | Kind::Group) {
            self.rereads = self.rereads.saturating_mul(2);
        }
        self.keep_rereads = true;
    }

    /// A language tag after a literal, as the parser reads it:
    /// `@` letters, then `-` letters-or-digits groups.
    fn lang_tag(&mut self) {
        let mut k = self.i + 1;
        while self.at(k).is_ascii_alphabetic() {
            k += 1;
        }
        if k == self.i + 1 {
            self.i += 1;
            self.operand = false;
            return;
        }
        while self.at(k) == b'-' && self.at(k + 1).is_ascii_alphanumeric() {
            k += 2;
            while self.at(k).is_ascii_alphanumeric() {
                k += 1;
            }
        }
        self.i = k;
        self.operand = true;
    }

    fn run(mut self) -> Complexity {
        while self.i < self.s.len() {
            let before = self.i;
            let reads = self.stack[self.stack.len() - 1].reads;
            let bang = std::mem::replace(&mut self.after_bang, false);
            self.keep_rereads = false;
            self.keep_blank = false;
            self.lex_one(bang);
            // A token costs the parser a descent through its rules, much more
            // than the bytes in it; long literals and comments cost per byte.
            // Counted: what is read again, beyond the first (linear) pass.
            let cost = (self.i - before) / 32 + usize::from(!self.keep_blank);
            self.work = self.work.saturating_add(cost.saturating_mul(reads - 1));
            if !self.keep_rereads {
                self.rereads = 1;
            }
        }
        Complexity {
            depth: self.max_depth,
            chain: self.max_chain,
            total: self.total,
            parse_work: self.work,
            ambiguous: self.ambiguous,
        }
    }

    /// Read one token (or blank, or comment) at `self.i`.
    fn lex_one(&mut self, bang: bool) {
        {
            let c = self.s[self.i];
            let next = self.at(self.i + 1);
            let kind = self.kind();
            // Links: none in VALUES data; in expressions only operators.
            let counts = !matches!(kind, Kind::Data | Kind::Row);
            match c {
                b' ' | b'\t' | b'\n' | b'\r' => {
                    self.i += 1;
                    self.keep_rereads = true;
                    self.keep_blank = true;
                    self.after_bang = bang;
                }
                b'#' => {
                    while self.i < self.s.len() && !matches!(self.s[self.i], b'\n' | b'\r') {
                        self.i += 1;
                    }
                    self.keep_rereads = true;
                    self.keep_blank = true;
                    self.after_bang = bang;
                }
                b'"' | b'\'' => match self.string_end(c) {
                    Some(end) => {
                        self.i = end;
                        self.term();
                    }
                    // Not a string the parser can read: it stops here. Read
                    // on as if the quote were an operator, hiding nothing.
                    None => {
                        self.i += 1;
                        self.operand = false;
                    }
                },
                b'<' if kind == Kind::Expr && self.operand => {
                    // "less than" (or "<="): what follows is an operand.
                    self.i += if next == b'=' { 2 } else { 1 };
                    self.operand = false;
                }
                b'<' if kind == Kind::Either && self.operand => self.ambiguous_less(),
                b'<' if next == b'<' => {
                    self.i += 2;
                    self.open(Kind::Reified);
                }
                b'<' => match self.iri_end() {
                    Some(end) => {
                        self.i = end;
                        self.term();
                        self.call_name();
                    }
                    None => {
                        self.i += 1;
                        self.operand = false;
                    }
                },
                b'>' if next == b'>' && kind == Kind::Reified => {
                    self.i += 2;
                    self.close();
                }
                b'>' => {
                    self.i += if next == b'=' { 2 } else { 1 };
                    self.operand = false;
                }
                b'(' => {
                    self.i += 1;
                    let k = self.paren_kind();
                    self.open(k);
                }
                b'{' => {
                    self.i += 1;
                    let top = self.top();
                    top.pending = Pending::None;
                    let k = if top.values_pending { Kind::Data } else { Kind::Group };
                    top.values_pending = false;
                    self.open(k);
                }
                b'[' => {
                    self.i += 1;
                    self.open(Kind::Bnode);
                }
                b')' | b'}' | b']' => {
                    self.i += 1;
                    self.close();
                }
                b'?' | b'$' if is_name_byte(next) => {
                    self.i += 1;
                    while self.i < self.s.len() && is_name_byte(self.s[self.i]) {
                        self.i += 1;
                    }
                    self.term();
                }
                b'0'..=b'9' => {
                    self.i = self.number_end();
                    self.term();
                }
                b'.' if next.is_ascii_digit() => {
                    // `.5` is a number, but in a group after a triple the
                    // parser reads `.` as the separator and `5` as the next
                    // subject: count the separator in case.
                    if counts && kind != Kind::Expr {
                        self.links(1);
                    }
                    self.i = self.number_end();
                    self.term();
                }
                b'|' | b'&' if next == c => {
                    self.i += 2;
                    self.operand = false;
                    if counts {
                        self.links(1);
                    }
                }
                b'!' if next == b'=' => {
                    self.i += 2;
                    self.operand = false;
                }
                b'^' if next == b'^' => {
                    // `"1"^^xsd:int`: the datatype follows.
                    self.i += 2;
                    self.operand = false;
                }
                b'!' => {
                    // The parser reads the operand of `!` twice (a `!!`
                    // alternative that fails, then the plain one).
                    self.i += 1;
                    self.operand = false;
                    if counts {
                        self.links(1);
                    }
                    if !bang {
                        self.rereads = self.rereads.saturating_mul(2);
                    }
                    self.keep_rereads = true;
                    self.after_bang = true;
                }
                b'|' | b'/' | b'*' | b'+' | b'-' | b'?' => {
                    self.i += 1;
                    self.operand = false;
                    if counts {
                        self.links(1);
                    }
                }
                b'.' | b';' | b',' => {
                    self.i += 1;
                    self.operand = false;
                    // In expressions these separate flat argument lists.
                    if counts && kind != Kind::Expr {
                        self.links(1);
                    }
                }
                b'@' => self.lang_tag(),
                _ if is_name_byte(c) || c == b':' => self.word(),
                _ => {
                    // `=`, `^`, `~`, a stray `\`, ...: no chain, no operand.
                    self.i += 1;
                    self.operand = false;
                }
            }
        }
    }
}

/// A deadline: the caller's token, and the time after which this module
/// cancels it itself.
#[derive(Clone)]
struct Deadline {
    token: CancellationToken,
    at: Option<Instant>,
}

impl Deadline {
    /// Whether the query must stop (cancelled, or past its time, in which
    /// case the token is cancelled so that oxigraph stops too).
    fn expired(&self) -> bool {
        if self.token.is_cancelled() {
            return true;
        }
        if self.at.is_some_and(|at| Instant::now() >= at) {
            self.token.cancel();
            return true;
        }
        false
    }
}

/// What the algebra walk found.
#[derive(Default)]
struct Survey {
    service: bool,
    /// Graph patterns (each triple counted).
    patterns: usize,
    /// Most patterns joined in one group.
    widest_join: usize,
    /// Expression nodes.
    expressions: usize,
}

/// Walk the whole algebra (expressions and subqueries included): find
/// SERVICE, size it for the optimiser, and wrap every VALUES table in the
/// deadline filter, so that joins and aggregates over inline data, which
/// never touch the store and so never see the cancellation token, look at
/// the deadline once per row they take from a table.
fn survey(pattern: &mut GraphPattern, s: &mut Survey) {
    s.patterns += 1;
    match pattern {
        GraphPattern::Bgp { patterns } => {
            s.patterns += patterns.len();
            s.widest_join = s.widest_join.max(patterns.len());
        }
        // spargebra splits sequences into patterns of their own; what is left
        // inside a path (alternatives, repetitions) costs the optimiser
        // little (512 alternatives: 5 ms).
        GraphPattern::Path { .. } => {}
        GraphPattern::Join { .. } => {
            let width = join_width(pattern);
            s.widest_join = s.widest_join.max(width);
            if let GraphPattern::Join { left, right } = pattern {
                survey(left, s);
                survey(right, s);
            }
        }
        GraphPattern::LeftJoin { left, right, expression } => {
            survey(left, s);
            survey(right, s);
            if let Some(e) = expression {
                survey_expr(e, s);
            }
        }
        GraphPattern::Lateral { left, right }
        | GraphPattern::Union { left, right }
        | GraphPattern::Minus { left, right } => {
            survey(left, s);
            survey(right, s);
        }
        GraphPattern::Filter { expr, inner } => {
            survey_expr(expr, s);
            survey(inner, s);
        }
        GraphPattern::Extend { inner, expression, .. } => {
            survey_expr(expression, s);
            survey(inner, s);
        }
        GraphPattern::OrderBy { inner, expression } => {
            for e in expression {
                match e {
                    OrderExpression::Asc(e) | OrderExpression::Desc(e) => survey_expr(e, s),
                }
            }
            survey(inner, s);
        }
        GraphPattern::Group { inner, aggregates, .. } => {
            for (_, a) in aggregates {
                if let AggregateExpression::FunctionCall { expr, .. } = a {
                    survey_expr(expr, s);
                }
            }
            survey(inner, s);
        }
        GraphPattern::Graph { inner, .. }
        | GraphPattern::Project { inner, .. }
        | GraphPattern::Distinct { inner }
        | GraphPattern::Reduced { inner }
        | GraphPattern::Slice { inner, .. } => survey(inner, s),
        GraphPattern::Service { inner, .. } => {
            s.service = true;
            survey(inner, s);
        }
        GraphPattern::Values { .. } => {
            let values = std::mem::replace(pattern, GraphPattern::Bgp { patterns: Vec::new() });
            *pattern = GraphPattern::Filter {
                expr: Expression::FunctionCall(Function::Custom(NamedNode::new_unchecked(ALIVE)), Vec::new()),
                inner: Box::new(values),
            };
        }
    }
}

/// Operands of the join tree at `pattern`, as sparopt flattens it (each
/// triple of a basic graph pattern is one).
fn join_width(pattern: &GraphPattern) -> usize {
    let mut width = 0;
    let mut todo = vec![pattern];
    while let Some(p) = todo.pop() {
        match p {
            GraphPattern::Join { left, right } => {
                todo.push(left);
                todo.push(right);
            }
            GraphPattern::Bgp { patterns } => width += patterns.len(),
            _ => width += 1,
        }
    }
    width
}

fn survey_expr(e: &mut Expression, s: &mut Survey) {
    s.expressions += 1;
    match e {
        Expression::NamedNode(_) | Expression::Literal(_) | Expression::Variable(_) | Expression::Bound(_) => {}
        Expression::Or(a, b)
        | Expression::And(a, b)
        | Expression::Equal(a, b)
        | Expression::SameTerm(a, b)
        | Expression::Greater(a, b)
        | Expression::GreaterOrEqual(a, b)
        | Expression::Less(a, b)
        | Expression::LessOrEqual(a, b)
        | Expression::Add(a, b)
        | Expression::Subtract(a, b)
        | Expression::Multiply(a, b)
        | Expression::Divide(a, b) => {
            survey_expr(a, s);
            survey_expr(b, s);
        }
        Expression::In(a, list) => {
            survey_expr(a, s);
            list.iter_mut().for_each(|e| survey_expr(e, s));
        }
        Expression::UnaryPlus(a) | Expression::UnaryMinus(a) | Expression::Not(a) => survey_expr(a, s),
        Expression::Exists(p) => survey(p, s),
        Expression::If(a, b, c) => {
            survey_expr(a, s);
            survey_expr(b, s);
            survey_expr(c, s);
        }
        Expression::Coalesce(list) | Expression::FunctionCall(_, list) => {
            list.iter_mut().for_each(|e| survey_expr(e, s));
        }
    }
}

/// Parse, gate and scope a query: returns the prepared query or why not.
/// `cancel` stops its evaluation when cancelled.
///
/// The text is measured against the default limits ([`DEFAULT_MAX_DEPTH`],
/// [`DEFAULT_MAX_CHAIN`], [`DEFAULT_MAX_TOTAL`], [`DEFAULT_MAX_PARSE_WORK`])
/// first and parsed on a thread of
/// [`QUERY_STACK_BYTES`]. Evaluating (and dropping) the prepared query
/// recurses as deep as its algebra: do it on such a thread too, as [`run`]
/// does; a thread of the default size (2 MiB for tokio's blocking pool)
/// overflows on queries well within the limits.
pub fn prepare(
    text: &str,
    graphs: &[NamedNode],
    cancel: CancellationToken,
) -> Result<oxigraph::sparql::PreparedSparqlQuery, QueryError> {
    let limits = Limits::new(0, 0, Duration::MAX);
    let deadline = Deadline { token: cancel, at: None };
    on_query_stack(|| prepare_here(text, graphs, &limits, &deadline))?
}

/// [`prepare`] on the current thread, which must have [`QUERY_STACK_BYTES`].
fn prepare_here(
    text: &str,
    graphs: &[NamedNode],
    limits: &Limits,
    deadline: &Deadline,
) -> Result<oxigraph::sparql::PreparedSparqlQuery, QueryError> {
    check_complexity(text, limits)?;
    let mut query = match SparqlParser::new().parse_query(text) {
        Ok(q) => q,
        Err(e) => {
            return Err(if SparqlParser::new().parse_update(text).is_ok() {
                QueryError::Update
            } else {
                QueryError::Syntax(e.to_string())
            });
        }
    };
    let mut found = Survey::default();
    match &mut query {
        Query::Select { pattern, .. }
        | Query::Construct { pattern, .. }
        | Query::Describe { pattern, .. }
        | Query::Ask { pattern, .. } => survey(pattern, &mut found),
    }
    if found.service {
        return Err(QueryError::Service);
    }
    let alive = deadline.clone();
    let mut evaluator = SparqlEvaluator::new()
        .with_cancellation_token(deadline.token.clone())
        // `None` (an error: the filter drops the row) once the deadline has
        // passed, so the in-memory work dries up; the caller then sees the
        // cancelled token and reports a timeout, not the truncated result.
        .with_custom_function(NamedNode::new_unchecked(ALIVE), move |_| {
            (!alive.expired()).then(|| Term::from(Literal::from(true)))
        });
    // GeoSPARQL's functions (geof:sfWithin, geof:sfIntersects, ...; spargeo,
    // oxigraph's own implementation, CRS84 WKT and GeoJSON literals): the
    // places of georeferenced sessions carry geo:asWKT points. A function
    // that panics on a strange geometry is caught with the query's other
    // panics (QueryError::Eval), never the server's.
    for (name, function) in spargeo::GEOSPARQL_EXTENSION_FUNCTIONS {
        evaluator = evaluator.with_custom_function(name.into_owned(), function);
    }
    if found.patterns > OPTIMISE_MAX_PATTERNS
        || found.widest_join > OPTIMISE_MAX_JOIN
        || found.expressions > OPTIMISE_MAX_EXPRESSIONS
    {
        evaluator = evaluator.without_optimizations();
    }
    let mut prepared = evaluator.for_query(query);
    let ds = prepared.dataset_mut();
    ds.set_default_graph(graphs.iter().cloned().map(GraphName::NamedNode).collect());
    ds.set_available_named_graphs(graphs.iter().cloned().map(NamedOrBlankNode::NamedNode).collect());
    Ok(prepared)
}

/// Run `f` on a thread of [`QUERY_STACK_BYTES`] and wait for it. A panic
/// there becomes [`QueryError::Eval`].
fn on_query_stack<T: Send>(f: impl FnOnce() -> T + Send) -> Result<T, QueryError> {
    std::thread::scope(|scope| {
        let worker = std::thread::Builder::new()
            .name("semmap-query".into())
            .stack_size(QUERY_STACK_BYTES)
            .spawn_scoped(scope, f)
            .map_err(|e| QueryError::Eval(format!("cannot start the query thread: {e}")))?;
        worker.join().map_err(|_| QueryError::Eval("the query thread panicked".into()))
    })
}

fn eval_err(e: QueryEvaluationError, timeout: Duration, deadline: &Deadline) -> QueryError {
    use QueryEvaluationError as E;
    if deadline.expired() {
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
/// caller cancels it when the timeout passes or the client goes away, and
/// `run` cancels it itself when `limits.timeout` has passed since it began).
///
/// The text is measured first ([`complexity`]), then parsed, evaluated and
/// serialised on a thread of [`QUERY_STACK_BYTES`] that this call waits for.
///
/// What stops at the deadline, and how soon:
/// * reading the store: oxigraph checks the token for every quad the store
///   yields (scans, joins, property paths, `GRAPH`);
/// * work on inline data: every `VALUES` table checks the deadline for each
///   row taken from it, so joins, filters and aggregates over tables stop
///   too (a `COUNT` over a 1000³ product of tables, which runs 80 s
///   without this, stops within milliseconds of the deadline);
/// * producing results: checked before each row or triple is serialised.
///
/// What does not stop until it ends by itself:
/// * parsing and oxigraph's optimiser: bounded instead, by the limits on
///   the text and by evaluating large queries without the optimiser
///   ([`OPTIMISE_MAX_PATTERNS`], [`OPTIMISE_MAX_JOIN`],
///   [`OPTIMISE_MAX_EXPRESSIONS`]);
/// * the combinations that one row read from the store or a table makes in
///   the joins above it, before the next read: the product of the other
///   sides of those joins. Seven unrelated patterns over 20 triples make
///   20⁵ per read and stop about 10 s late;
/// * one call of a function on one row (`REGEX` or `REPLACE` over a long
///   string), and sorting an `ORDER BY` input already collected.
///
/// Memory is not bounded except by the result size: a join's collected
/// side, an `ORDER BY`, or a string doubled by each of a chain of
/// `BIND(CONCAT(?v, ?v) AS ?w)` can grow as far as it gets before the
/// deadline (the last within one row, so not even to the deadline).
pub fn run(
    dataset: crate::graph::QueryDataset<'_>,
    text: &str,
    formats: Formats,
    limits: Limits,
    cancel: CancellationToken,
) -> Result<QueryOutput, QueryError> {
    let deadline = Deadline { at: Instant::now().checked_add(limits.timeout), token: cancel };
    let graphs = dataset.graph_names();
    on_query_stack(|| {
        let prepared = prepare_here(text, &graphs, &limits, &deadline)?;
        let results =
            prepared.on_queryable_dataset(dataset).execute().map_err(|e| eval_err(e, limits.timeout, &deadline))?;
        let out = serialise(results, formats, limits, &deadline)?;
        // Past the deadline the VALUES filters drop every row, so a result
        // completed after it may be truncated: report the timeout instead.
        if deadline.expired() {
            return Err(QueryError::Timeout(limits.timeout));
        }
        Ok(out)
    })?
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

fn serialise(
    results: QueryResults<'_>,
    formats: Formats,
    limits: Limits,
    deadline: &Deadline,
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
            let (rf, media_type) = results_format(formats.solutions, "SELECT")?;
            let mut ser = QueryResultsSerializer::from_format(rf)
                .serialize_solutions_to_writer(out(), solutions.variables().to_vec())
                .map_err(io)?;
            let mut rows = 0u64;
            for s in solutions {
                let s = s.map_err(|e| eval_err(e, timeout, deadline))?;
                // Rows that come fast (a cross product of VALUES, say) never
                // reach the store's check: stop here at the deadline.
                if deadline.expired() {
                    return Err(QueryError::Timeout(timeout));
                }
                rows += 1;
                if rows > row_limit as u64 {
                    return Err(QueryError::TooManyRows(row_limit));
                }
                ser.serialize(&s).map_err(io)?;
            }
            Ok(QueryOutput { data: ser.finish().map_err(io)?.buf, media_type, rows })
        }
        QueryResults::Boolean(b) => {
            let (rf, media_type) = results_format(formats.solutions, "ASK")?;
            let data = QueryResultsSerializer::from_format(rf).serialize_boolean_to_writer(out(), b).map_err(io)?.buf;
            Ok(QueryOutput { data, media_type, rows: 1 })
        }
        QueryResults::Graph(triples) => {
            let (rf, media_type) = match formats.graph.unwrap_or(ResultFormat::Turtle) {
                ResultFormat::Turtle => (RdfFormat::Turtle, "text/turtle"),
                ResultFormat::NTriples => (RdfFormat::NTriples, "application/n-triples"),
                ResultFormat::JsonLd => {
                    (RdfFormat::JsonLd { profile: JsonLdProfileSet::empty() }, "application/ld+json")
                }
                ResultFormat::RdfXml => (RdfFormat::RdfXml, "application/rdf+xml"),
                f => return Err(QueryError::Format { format: f, form: "CONSTRUCT/DESCRIBE" }),
            };
            let mut ser = RdfSerializer::from_format(rf).for_writer(out());
            let mut rows = 0u64;
            for t in triples {
                let t = t.map_err(|e| eval_err(e, timeout, deadline))?;
                if deadline.expired() {
                    return Err(QueryError::Timeout(timeout));
                }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn c(text: &str) -> (usize, usize) {
        let c = complexity(text);
        (c.depth, c.chain)
    }

    #[test]
    fn brackets_in_literals_iris_and_comments_are_not_counted() {
        assert_eq!(c(r#"SELECT * { ?s ?p "((({{{[[[" }"#).0, 1);
        assert_eq!(c(r#"SELECT * { ?s ?p '((\'((' }"#).0, 1);
        assert_eq!(c("SELECT * { ?s ?p \"\"\"((\n\"((\"\"((\\\"\"\"\" }").0, 1);
        assert_eq!(c("SELECT * { ?s ?p '''(('(''(('''  }").0, 1);
        assert_eq!(c("SELECT * { ?s <http://x/a(b(c> ?o }").0, 1);
        assert_eq!(c("SELECT * { ?s ?p ?o # ((((((\n }").0, 1);
        assert_eq!(c("SELECT * { ?s ?p ?o . ?s ?p ?o . ?s ?p ?o }").1, 2);
    }

    #[test]
    fn less_than_after_an_operand_is_not_an_iri() {
        // In an expression `<` after an operand compares: the parens after
        // it are read by the parser and so must be counted.
        assert_eq!(c("SELECT * { FILTER(1 <(((1)))> 0) }").0, 5);
        assert_eq!(c("SELECT * { FILTER(?a <a:b/a:b/a:b>0) }").1, 2);
        // At an operand it is an IRI.
        assert_eq!(c("SELECT * { FILTER(?a = <a:(((>) }").0, 2);
        // In a VALUES row, after a term, still an IRI.
        assert_eq!(c("SELECT * { VALUES (?a ?b) { (<a:x> <a:(((>) } }").0, 3);
    }

    #[test]
    fn string_forms_follow_the_parser() {
        // An unterminated long string is the empty string `""` followed by
        // a short one: the brackets after it are code.
        assert_eq!(c("SELECT * { VALUES (?a ?b) { (\"\"\"x\" ) } FILTER((((1)))) }").0, 5);
        // A long string with a bad escape is not one either.
        assert_eq!(c("SELECT * { VALUES (?a ?b) { (\"\"\"x\" ) } FILTER((((1)))) \"\\q\"\"\" }").0, 5);
        // A short string that runs into a newline is not a string: the
        // parser stops there; the lexer reads on and hides nothing.
        assert_eq!(c("SELECT * { FILTER(\"((\n)) }").0, 4);
    }

    #[test]
    fn numbers_and_names_end_where_the_parser_ends_them() {
        // `1.e5` is one number (an operand): the `<` after it compares.
        assert_eq!(c("SELECT * { FILTER(1.e5 <((1))>0) }").0, 4);
        // `ex:a.` ends before the dot, which separates triples.
        assert_eq!(c("SELECT * { ?s ?p ex:a. ?s ?p ex:b. }").1, 2);
    }

    #[test]
    fn flat_lists_are_not_chains() {
        assert_eq!(c("SELECT ?x { FILTER(?x IN (1, 2, 3, 4, 5)) }").1, 1);
        assert_eq!(c("SELECT ?x { VALUES ?x { 1 2 3 -4 -5 } }").1, 1);
        assert_eq!(c("SELECT ?x { VALUES (?x ?y) { (1 2) (3 4) (5 6) } }").1, 1);
    }

    #[test]
    fn rereading_is_counted() {
        let w = |text: &str| complexity(text).parse_work;
        assert_eq!(w("SELECT (STR(STR(?x)) AS ?y) {}"), 0);
        let one = w("SELECT (REGEX(?x, 'a') AS ?y) {}");
        let two = w("SELECT (REGEX(REGEX(?x, 'a'), 'a') AS ?y) {}");
        assert!(one > 0 && two > 2 * one, "{one} {two}");
        // `!!x` reads x twice, `!(!x)` four times.
        assert!(w("SELECT (!!(?x) AS ?y) {}") < w("SELECT (!(!(?x)) AS ?y) {}"));
        // Calls by IRI outside expressions, and keywords run into names.
        assert!(w("SELECT * {} GROUP BY <f>(?x)") > 0);
        assert!(w("SELECT * { FILTERREGEX(?x, 'a') }") > 0);
    }

    #[test]
    fn chains_are_counted() {
        assert_eq!(c("SELECT (1 || 2 || 3 && 4 AS ?x) {}").1, 3);
        assert_eq!(c("SELECT * { {} UNION {} UNION {} }").1, 5);
        assert_eq!(c("SELECT * { ?s <p>/<q>/<r>|<t> ?o }").1, 3);
        assert_eq!(c("SELECT * { ?s ?p (1 2 3 4) }").1, 5);
        assert_eq!(c("SELECT * { ?s ?p [ ?p ?o ; ?p ?o ; ?p ?o ] }").1, 3);
    }
}

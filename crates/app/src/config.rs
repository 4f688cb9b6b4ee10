//! [`HubConfig`]: the hub's limits and defaults, written once here (the
//! server's flags take their defaults from [`HubConfig::default`]).

use std::time::Duration;

use semmap_store::query;

/// Limits and defaults of the hub.
#[derive(Clone, Debug)]
pub struct HubConfig {
    /// Default and maximum SPARQL timeout.
    pub query_timeout: Duration,
    /// Default and maximum rows of a query result.
    pub row_limit: usize,
    /// Largest serialised query result, bytes.
    pub query_max_bytes: usize,
    /// Places a session's map may hold; a step that would add one more is
    /// refused with RESOURCE_EXHAUSTED (recognising known places goes on).
    pub max_places_per_session: usize,
    /// Sessions the server holds.
    pub max_sessions: usize,
    /// Sessions one tenant holds, so that one tenant cannot take the whole
    /// of `max_sessions`.
    pub max_sessions_per_tenant: usize,
    /// Deepest nesting an RDF document may have (JSON-LD objects/arrays,
    /// Turtle `[ ]`/`( )`, RDF/XML elements), checked by a linear scan before
    /// parsing (LoadOntology, ImportMap); at most
    /// [`semmap_ontology::MAX_RDF_MAX_DEPTH`].
    pub rdf_max_depth: usize,
    /// Deepest bracket nesting of a SPARQL query, checked before parsing; at
    /// most [`query::DEFAULT_MAX_DEPTH`], which the query thread's stack is
    /// sized for (a larger value is lowered to it).
    pub query_max_depth: usize,
    /// Longest chain (UNION, `&&`, `||`, path steps, ...) in one group of a
    /// SPARQL query; at most [`query::DEFAULT_MAX_CHAIN`] (lowered to it).
    pub query_max_chain: usize,
    /// Links of all chains of a SPARQL query together; at most
    /// [`query::DEFAULT_MAX_TOTAL`] (lowered to it).
    pub query_max_total: usize,
    /// Re-reading spargebra's parser does for a query (it reads some
    /// arguments twice, so nesting them is exponential); at most
    /// [`query::DEFAULT_MAX_PARSE_WORK`] (lowered to it).
    pub query_max_parse_work: usize,
    /// A session's step log is snapshotted once it has this many records
    /// since the last snapshot, or as many as the session has places if
    /// that is more (so a snapshot costs at most one place's bytes per
    /// step, and a restart replays at most that many steps per session).
    pub snapshot_every: u64,
    /// A projector (`semmap project`): the hub follows a shared step log,
    /// holding every session of it as other processes step them, and
    /// serves reads; every write to a session (create, step, import,
    /// migrate, delete) is refused FAILED_PRECONDITION and it never writes
    /// to the log (see [`crate::Hub::follow_log`]).
    pub projector: bool,
}

impl Default for HubConfig {
    fn default() -> Self {
        HubConfig {
            query_timeout: Duration::from_secs(10),
            row_limit: 10_000,
            query_max_bytes: 64 << 20,
            max_places_per_session: 100_000,
            max_sessions: 10_000,
            max_sessions_per_tenant: 1_000,
            rdf_max_depth: semmap_ontology::DEFAULT_RDF_MAX_DEPTH,
            query_max_depth: query::DEFAULT_MAX_DEPTH,
            query_max_chain: query::DEFAULT_MAX_CHAIN,
            query_max_total: query::DEFAULT_MAX_TOTAL,
            query_max_parse_work: query::DEFAULT_MAX_PARSE_WORK,
            snapshot_every: 1_000,
            projector: false,
        }
    }
}

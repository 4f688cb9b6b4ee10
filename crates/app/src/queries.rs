//! Queries: the graphs a caller may read, the effective limits, and the
//! read-only SPARQL run on the store.

use std::time::Duration;

use semmap_store::QueryGraphs;
use semmap_store::query::{self, CancellationToken, Formats, QueryOutput};

use crate::{Caller, Hub, HubError, MAX_QUERY_GRAPHS, invalid};

impl Hub {
    /// The graphs a query may see: the named sessions (the caller's own
    /// only) and ontologies (latest versions), and the vocabulary.
    pub fn query_graphs(
        &self,
        caller: &Caller,
        sessions: &[String],
        ontologies: &[String],
    ) -> Result<QueryGraphs, HubError> {
        self.query_graphs_named(caller, sessions, ontologies, "graphs", &[])
    }

    /// [`Hub::query_graphs`], with graphs also named by IRI (as the SPARQL
    /// protocol's `default-graph-uri` and `named-graph-uri` do, `field`
    /// naming them in errors): `urn:semmap:session:<id>` for one of the
    /// caller's sessions (its graph IRI as `GetSession` shows it),
    /// `urn:semmap:ontology:<name>` for an ontology's latest version,
    /// `urn:semmap:ontology:<name>:v<n>` for one version, and the
    /// vocabulary's (always there). Any other IRI, or another tenant's
    /// session, is refused: a caller can narrow the dataset, never widen it.
    pub fn query_graphs_named(
        &self,
        caller: &Caller,
        sessions: &[String],
        ontologies: &[String],
        field: &str,
        iris: &[String],
    ) -> Result<QueryGraphs, HubError> {
        if iris.len() > 4 * MAX_QUERY_GRAPHS {
            return Err(invalid(field, format!("names {} graphs; at most {MAX_QUERY_GRAPHS}", iris.len())));
        }
        let mut sessions = sessions.to_vec();
        let mut versions: Vec<(String, u32)> = Vec::new();
        for iri in iris {
            if iri == semmap_store::rdf::VOCABULARY_GRAPH {
                continue;
            }
            if let Some(key) = iri.strip_prefix("urn:semmap:session:") {
                let id = crate::public_id(key);
                // Another tenant's graph is as unknown as a missing one.
                if caller.session_key(id).ok().as_deref() != Some(key) {
                    return Err(HubError::NotFound { kind: "session", name: key.to_string() });
                }
                sessions.push(id.to_string());
            } else if let Some(rest) = iri.strip_prefix("urn:semmap:ontology:") {
                match rest.rsplit_once(":v").and_then(|(n, v)| Some((n, v.parse::<u32>().ok()?))) {
                    Some((name, version)) if version > 0 => versions.push((name.to_string(), version)),
                    _ => versions.push((rest.to_string(), 0)),
                }
            } else {
                return Err(invalid(
                    field,
                    format!(
                        "{iri:?} is not a graph of this server: name urn:semmap:session:<id>, \
                         urn:semmap:ontology:<name> or urn:semmap:ontology:<name>:v<n>"
                    ),
                ));
            }
        }
        let mut graphs = self.graphs_of(caller, &sessions, ontologies, !versions.is_empty())?;
        let mut seen = std::collections::BTreeSet::new();
        for (name, version) in versions {
            let o = self.ontology_version(&name, version)?;
            if seen.insert((name.clone(), o.record.version)) {
                graphs.add_ontology(&name, o.record.version);
            }
        }
        Ok(graphs)
    }

    fn graphs_of(
        &self,
        caller: &Caller,
        sessions: &[String],
        ontologies: &[String],
        more: bool,
    ) -> Result<QueryGraphs, HubError> {
        // A name given twice is one graph; the lists are capped, raw and
        // without repeats, so a huge list is refused before any lookup.
        let unique = |field: &str, list: &[String]| -> Result<std::collections::BTreeSet<String>, HubError> {
            let too_many =
                |n: usize| invalid(field, format!("names {n} graphs; at most {MAX_QUERY_GRAPHS} (without repeats)"));
            if list.len() > 4 * MAX_QUERY_GRAPHS {
                return Err(too_many(list.len()));
            }
            let set: std::collections::BTreeSet<String> = list.iter().cloned().collect();
            if set.len() > MAX_QUERY_GRAPHS {
                return Err(too_many(set.len()));
            }
            Ok(set)
        };
        let (sessions, ontologies) = (unique("sessions", sessions)?, unique("ontologies", ontologies)?);
        // Naming nothing would run over the vocabulary alone and answer an
        // empty result that looks like "no data": say what to name instead.
        if sessions.is_empty() && ontologies.is_empty() && !more {
            return Err(invalid(
                "sessions",
                "and ontologies are both empty: a query sees only the graphs it names, so name at least one \
                 session (its map) or ontology (its latest version)",
            ));
        }
        let mut graphs = QueryGraphs::default();
        for id in &sessions {
            let (_, slot) = self.session(caller, id)?;
            graphs.add_session(self.session_graph(&slot));
        }
        for name in &ontologies {
            let o = self.ontology(name)?;
            graphs.add_ontology(name, o.record.version);
        }
        Ok(graphs)
    }

    /// Effective limits for a request's timeout and row limit (0 = the
    /// server's; never above it) and the server's size limit.
    pub fn query_limits(&self, timeout_ms: u32, row_limit: u32) -> query::Limits {
        let t = if timeout_ms == 0 {
            self.config.query_timeout
        } else {
            Duration::from_millis(timeout_ms.into()).min(self.config.query_timeout)
        };
        let r = if row_limit == 0 { self.config.row_limit } else { (row_limit as usize).min(self.config.row_limit) };
        query::Limits {
            rows: r,
            bytes: self.config.query_max_bytes,
            timeout: t,
            max_depth: self.config.query_max_depth.min(query::DEFAULT_MAX_DEPTH),
            max_chain: self.config.query_max_chain.min(query::DEFAULT_MAX_CHAIN),
            max_total: self.config.query_max_total.min(query::DEFAULT_MAX_TOTAL),
            max_parse_work: self.config.query_max_parse_work.min(query::DEFAULT_MAX_PARSE_WORK),
        }
    }

    /// Run a read-only query (blocking; cancel through `cancel`).
    pub fn query(
        &self,
        text: &str,
        graphs: &QueryGraphs,
        formats: impl Into<Formats>,
        limits: query::Limits,
        cancel: CancellationToken,
    ) -> Result<QueryOutput, HubError> {
        Ok(self.storage.query(text, graphs, formats.into(), limits, cancel)?)
    }
}

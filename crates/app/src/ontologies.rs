//! Ontologies: load (a new version per content), list, get, delete, and
//! the label and relation questions asked of one.

use std::sync::Arc;

use semmap_core::semantics::{ClassId, ClassRelations, LikelihoodModel, PaperTable, Relation};
use semmap_ontology::{Ontology, RdfFormat, Reasoning, Resolved};
use semmap_store::OntologyRecord;
use semmap_store::rdf;

use crate::{Caller, Hub, HubError, check_label, invalid, lang_opt, lock, now_rfc3339, validate_name};

/// A loaded ontology version.
#[derive(Debug)]
pub struct LoadedOntology {
    /// The registry record.
    pub record: OntologyRecord,
    /// The index.
    pub ontology: Ontology,
}

impl LoadedOntology {
    /// The IRI of the named graph this version is stored (and queried) in.
    pub fn graph_iri(&self) -> String {
        rdf::ontology_iri(&self.record.name, self.record.version).as_str().to_string()
    }
}

/// Summary of an ontology version for callers.
#[derive(Clone, Debug)]
pub struct OntologySummary {
    /// The loaded version.
    pub loaded: Arc<LoadedOntology>,
    /// Sessions using any version of the name.
    pub session_count: usize,
    /// For a load: the latest version already had this content (the same
    /// canonical hash), so no version was made and this is that one.
    pub unchanged: bool,
}

/// How [`Hub::load_ontology_with`] reads a document.
#[derive(Clone, Debug, Default)]
pub struct LoadOptions {
    /// For N-Quads and TriG: the graphs to take (IRIs, `""` for the default
    /// graph); every graph when empty.
    pub graphs: Vec<String>,
    /// What to materialise of the entailed class structure.
    pub reasoning: Reasoning,
    /// Namespaces whose class wins a label several classes share, in order
    /// (empty: the ontology's own; see `Ontology::resolve_label`).
    pub preferred_namespaces: Vec<String>,
}

/// Most preferred namespaces a load may name.
pub const MAX_PREFERRED_NAMESPACES: usize = 16;

/// How two classes are related, and the paper's likelihood for it.
#[derive(Clone, Debug)]
pub struct Relatedness {
    /// The ontology version asked.
    pub ontology: Arc<LoadedOntology>,
    /// The first class (the observed one).
    pub a: ClassId,
    /// The second class (the one seen at the place).
    pub b: ClassId,
    /// `relate(a, b)`.
    pub relation: Relation,
    /// Its likelihood in the paper's table.
    pub likelihood: f64,
}

/// The class seen at a place that explains an observation best.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BestMatch {
    /// The class seen.
    pub class: ClassId,
    /// The observed class's relation to it.
    pub relation: Relation,
    /// Its likelihood (the observation factor).
    pub likelihood: f64,
}

/// The observation factor of one label at a place: the best match among
/// the classes seen there, and each one's likelihood.
#[derive(Clone, Debug)]
pub struct ObservationFactor {
    /// The ontology version asked.
    pub ontology: Arc<LoadedOntology>,
    /// The best match (none only if nothing was seen).
    pub best: Option<BestMatch>,
    /// The likelihood against each seen class, in order.
    pub each: Vec<f64>,
}

/// Most graphs one LoadOntology may choose from a quad document.
pub const MAX_LOAD_GRAPHS: usize = 100;

impl Hub {
    pub(crate) fn ontology_version(&self, name: &str, version: u32) -> Result<Arc<LoadedOntology>, HubError> {
        validate_name("ontology", name)?;
        let reg = self.registry.read().expect("registry lock");
        let versions =
            reg.ontologies.get(name).ok_or_else(|| HubError::NotFound { kind: "ontology", name: name.into() })?;
        let found = if version == 0 { versions.last() } else { versions.iter().find(|o| o.record.version == version) };
        found.cloned().ok_or_else(|| HubError::NotFound { kind: "ontology", name: format!("{name} v{version}") })
    }

    /// The latest version of an ontology.
    pub fn ontology(&self, name: &str) -> Result<Arc<LoadedOntology>, HubError> {
        self.ontology_version(name, 0)
    }

    /// Load an ontology under `name` as a new version. If the latest version
    /// has the same content (canonical hash), nothing is loaded and it is
    /// returned, marked `unchanged`.
    pub fn load_ontology(
        &self,
        caller: &Caller,
        name: &str,
        content: &[u8],
        format: RdfFormat,
    ) -> Result<OntologySummary, HubError> {
        self.load_ontology_graphs(caller, name, content, format, &[])
    }

    /// [`Hub::load_ontology`] from an N-Quads or TriG document, taking the
    /// quads of `graphs` (IRIs, `""` for the default graph; every graph
    /// when empty) as one ontology.
    pub fn load_ontology_graphs(
        &self,
        caller: &Caller,
        name: &str,
        content: &[u8],
        format: RdfFormat,
        graphs: &[String],
    ) -> Result<OntologySummary, HubError> {
        let options = LoadOptions { graphs: graphs.to_vec(), ..LoadOptions::default() };
        self.load_ontology_with(caller, name, content, format, &options)
    }

    /// [`Hub::load_ontology`] with every option. The version's identity is
    /// the canonical hash of what is stored: the triples taken (whatever
    /// graphs of the document held them, in whatever syntax and order) plus
    /// what reasoning added, so the same document loaded with another
    /// reasoning level is another version.
    pub fn load_ontology_with(
        &self,
        caller: &Caller,
        name: &str,
        content: &[u8],
        format: RdfFormat,
        options: &LoadOptions,
    ) -> Result<OntologySummary, HubError> {
        let graphs = &options.graphs[..];
        caller.require_admin("LoadOntology")?;
        validate_name("name", name)?;
        if graphs.len() > MAX_LOAD_GRAPHS {
            return Err(crate::invalid("graphs", format!("names {} graphs; at most {MAX_LOAD_GRAPHS}", graphs.len())));
        }
        if let Some(long) = graphs.iter().find(|g| g.len() > 4096) {
            return Err(crate::invalid("graphs", format!("an IRI of {} bytes; at most 4096", long.len())));
        }
        let namespaces = &options.preferred_namespaces;
        if namespaces.len() > MAX_PREFERRED_NAMESPACES {
            return Err(crate::invalid(
                "preferred_namespaces",
                format!("names {} namespaces; at most {MAX_PREFERRED_NAMESPACES}", namespaces.len()),
            ));
        }
        for (i, ns) in namespaces.iter().enumerate() {
            // A namespace is an IRI prefix: an absolute IRI itself (so
            // it has no space, which the stored list separates by).
            if ns.len() > 4096 || !semmap_ontology::is_absolute_iri(ns) {
                return Err(crate::invalid(
                    &format!("preferred_namespaces[{i}]"),
                    format!("{} is not an absolute IRI of at most 4096 bytes", semmap_core::shown(ns)),
                ));
            }
        }
        // Loads are serialised by `loading` (so versions are numbered in
        // order); the registry is locked only to read the latest version and
        // to publish the new one, never while parsing or storing, so a large
        // load does not stall other tenants' calls.
        let _loading = lock(&self.loading);
        let latest = self.ontology(name).ok();
        let version = latest.as_ref().map(|o| o.record.version + 1).unwrap_or(1);
        let graph = rdf::ontology_iri(name, version);
        let prepared =
            Ontology::prepare_reasoned(content, format, graph, self.config.rdf_max_depth, graphs, options.reasoning)
                .map_err(|source| {
                    use semmap_ontology::OntologyError as E;
                    let field = match source {
                        E::UnknownGraph { .. } | E::GraphsOfTriples { .. } => "graphs",
                        E::Reasoning { .. } => "reasoning",
                        _ => "content",
                    };
                    HubError::Ontology { field: field.into(), source }
                })?;
        if let Some(last) = latest
            && last.record.hash == prepared.canonical_hash
        {
            let mut summary = self.summary(caller, last);
            summary.unchanged = true;
            return Ok(summary);
        }
        let ontology = prepared.ontology.with_preferred_namespaces(namespaces.clone());
        let quads = prepared.quads;
        let hash = prepared.canonical_hash;
        let record = OntologyRecord {
            name: name.to_string(),
            version,
            hash,
            loaded_at: now_rfc3339(),
            reasoning: options.reasoning,
            entailed: prepared.entailed as u64,
            preferred_namespaces: namespaces.clone(),
        };
        self.storage.save_ontology(&record, &quads)?;
        if self.log.is_some() {
            // Sessions in the step log name this version: it must survive
            // what they survive.
            self.storage.sync()?;
        }
        let loaded = Arc::new(LoadedOntology { record, ontology });
        self.registry
            .write()
            .expect("registry lock")
            .ontologies
            .entry(name.to_string())
            .or_default()
            .push(loaded.clone());
        Ok(self.summary(caller, loaded))
    }

    pub(crate) fn summary(&self, caller: &Caller, loaded: Arc<LoadedOntology>) -> OntologySummary {
        let session_count = self.sessions_using(caller, &loaded.record.name);
        OntologySummary { loaded, session_count, unchanged: false }
    }

    /// The caller's sessions on any version of `name` (other tenants'
    /// sessions are not theirs to count). Takes no session lock.
    pub(crate) fn sessions_using(&self, caller: &Caller, name: &str) -> usize {
        let reg = self.registry.read().expect("registry lock");
        reg.sessions.iter().filter(|(k, s)| s.ontology_name == name && caller.owns(k)).count()
    }

    /// Latest version of every ontology, by name.
    pub fn list_ontologies(&self, caller: &Caller) -> Vec<OntologySummary> {
        let latest: Vec<Arc<LoadedOntology>> = self
            .registry
            .read()
            .expect("registry lock")
            .ontologies
            .values()
            .filter_map(|v| v.last().cloned())
            .collect();
        latest.into_iter().map(|l| self.summary(caller, l)).collect()
    }

    /// One ontology version (0 = latest).
    pub fn get_ontology(&self, caller: &Caller, name: &str, version: u32) -> Result<OntologySummary, HubError> {
        Ok(self.summary(caller, self.ontology_version(name, version)?))
    }

    /// Delete every version of an ontology; refused while a session uses it.
    pub fn delete_ontology(&self, caller: &Caller, name: &str) -> Result<usize, HubError> {
        caller.require_admin("DeleteOntology")?;
        validate_name("name", name)?;
        let _loading = lock(&self.loading);
        let mut reg = self.registry.write().expect("registry lock");
        if !reg.ontologies.contains_key(name) {
            return Err(HubError::NotFound { kind: "ontology", name: name.into() });
        }
        // The slots know their ontology without their locks: no session
        // lock is taken while the registry is held.
        let users: Vec<String> =
            reg.sessions.iter().filter(|(_, s)| s.ontology_name == name).map(|(id, _)| id.clone()).collect();
        if !users.is_empty() {
            return Err(HubError::FailedPrecondition(format!(
                "ontology {name:?} is used by {} session(s) ({}); delete them first",
                users.len(),
                users.iter().take(5).cloned().collect::<Vec<_>>().join(", ")
            )));
        }
        // Unpublished first (no new session can pick it), stored outside the
        // registry lock, put back if the store fails.
        let versions = reg.ontologies.remove(name).expect("checked above");
        drop(reg);
        let vs: Vec<u32> = versions.iter().map(|o| o.record.version).collect();
        if let Err(e) = self.storage.delete_ontology(name, &vs) {
            self.registry.write().expect("registry lock").ontologies.insert(name.to_string(), versions);
            return Err(e.into());
        }
        Ok(vs.len())
    }

    /// Resolve a label in the latest version of an ontology.
    pub fn resolve(
        &self,
        ontology: &str,
        label: &str,
        lang: &str,
    ) -> Result<(Arc<LoadedOntology>, Resolved), HubError> {
        check_label("label", label)?;
        let o = self.ontology(ontology)?;
        let resolved = o
            .ontology
            .resolve_label(label, lang_opt(lang))
            .map_err(|source| HubError::Ontology { field: "label".into(), source })?;
        Ok((o, resolved))
    }

    /// Relation and paper likelihood between two labels.
    pub fn relate(&self, ontology: &str, a: &str, b: &str, lang: &str) -> Result<Relatedness, HubError> {
        check_label("a", a)?;
        check_label("b", b)?;
        let o = self.ontology(ontology)?;
        let r = |field: &str, l: &str| {
            o.ontology
                .resolve_one(l, lang_opt(lang))
                .map_err(|source| HubError::Ontology { field: field.into(), source })
        };
        let (ca, cb) = (r("a", a)?, r("b", b)?);
        let relation = o.ontology.relate(ca, cb);
        let likelihood = PaperTable::default().likelihood(relation);
        Ok(Relatedness { ontology: o.clone(), a: ca, b: cb, relation, likelihood })
    }

    /// The observation factor of one label against the classes seen at a
    /// place (paper table): best likelihood, the class giving it, and each.
    pub fn likelihood(
        &self,
        ontology: &str,
        observed: &str,
        seen: &[String],
        lang: &str,
    ) -> Result<ObservationFactor, HubError> {
        if seen.is_empty() {
            return Err(invalid("seen", "is empty: give at least one class seen at the place"));
        }
        check_label("observed", observed)?;
        if seen.len() > 1000 {
            return Err(invalid("seen", format!("has {} entries; at most 1000", seen.len())));
        }
        for (i, l) in seen.iter().enumerate() {
            check_label(&format!("seen[{i}]"), l)?;
        }
        let o = self.ontology(ontology)?;
        let obs = o
            .ontology
            .resolve_one(observed, lang_opt(lang))
            .map_err(|source| HubError::Ontology { field: "observed".into(), source })?;
        let table = PaperTable::default();
        let mut best: Option<BestMatch> = None;
        let mut each = Vec::with_capacity(seen.len());
        for (i, s) in seen.iter().enumerate() {
            let c = o
                .ontology
                .resolve_one(s, lang_opt(lang))
                .map_err(|source| HubError::Ontology { field: format!("seen[{i}]"), source })?;
            let rel = o.ontology.relate(obs, c);
            let l = table.likelihood(rel);
            each.push(l);
            if best.is_none_or(|b| l > b.likelihood) {
                best = Some(BestMatch { class: c, relation: rel, likelihood: l });
            }
        }
        Ok(ObservationFactor { ontology: o.clone(), best, each })
    }
}

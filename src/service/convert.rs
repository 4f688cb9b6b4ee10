//! Conversions between protobuf messages and the core's types. Requests are
//! checked here (`TryFrom`), so handlers only call the hub.

use tonic::Status;

use super::pb;
use super::status::invalid;
use crate::hub::{LoadedOntology, MapFormat, MapSnapshot, OntologySummary, SessionSummary, StepReport};
use crate::mapping::{DecisionRule, EngineParams, LabelMatch, Leg, Odometry};
use crate::semantics::{ClassId, HopDecay, Likelihoods, PaperTable, Relation};
use crate::storage::query::ResultFormat;
use crate::storage::rdf;

impl From<Relation> for pb::Relation {
    fn from(r: Relation) -> Self {
        use pb::RelationKind as K;
        let (kind, hops) = match r {
            Relation::Same => (K::Same, 0),
            Relation::Parent => (K::Parent, 1),
            Relation::Child => (K::Child, 1),
            Relation::Sibling => (K::Sibling, 0),
            Relation::Ancestor { hops } => (K::Ancestor, hops),
            Relation::Descendant { hops } => (K::Descendant, hops),
            Relation::Unrelated => (K::Unrelated, 0),
        };
        pb::Relation { kind: kind as i32, hops }
    }
}

impl TryFrom<Option<pb::Odometry>> for Odometry {
    type Error = Status;
    fn try_from(o: Option<pb::Odometry>) -> Result<Self, Status> {
        Ok(match o.and_then(|o| o.motion) {
            None => Odometry::Legs(Vec::new()),
            Some(pb::odometry::Motion::Displacement(d)) => Odometry::Displacement { dx_m: d.dx_m, dy_m: d.dy_m },
            Some(pb::odometry::Motion::Legs(l)) => {
                if l.legs.len() > 10_000 {
                    return Err(invalid("odometry.legs", format!("has {} legs; at most 10000", l.legs.len())));
                }
                Odometry::Legs(
                    l.legs.iter().map(|l| Leg { heading_rad: l.heading_rad, distance_m: l.distance_m }).collect(),
                )
            }
        })
    }
}

impl TryFrom<Option<pb::EngineParams>> for EngineParams {
    type Error = Status;
    /// Unset fields take the defaults; validation happens in the core.
    fn try_from(p: Option<pb::EngineParams>) -> Result<Self, Status> {
        let mut e = EngineParams::default();
        let Some(p) = p else { return Ok(e) };
        if let Some(v) = p.semantic {
            e.semantic = v;
        }
        macro_rules! set {
            ($($f:ident),*) => { $( if let Some(v) = p.$f { e.$f = v; } )* };
        }
        set!(sigma0_m, sigma_per_m, gate_sigmas, threshold, heading_gain);
        e.rule = match pb::DecisionRule::try_from(p.rule) {
            Ok(pb::DecisionRule::Unspecified | pb::DecisionRule::BestPlace) => DecisionRule::BestPlace,
            Ok(pb::DecisionRule::ExistingMass) => DecisionRule::ExistingMass,
            Err(_) => return Err(invalid("params.rule", format!("{} is not a DecisionRule", p.rule))),
        };
        e.likelihoods = match pb::LikelihoodModel::try_from(p.likelihood_model) {
            Ok(pb::LikelihoodModel::Unspecified | pb::LikelihoodModel::Paper) => {
                let d = PaperTable::default();
                Likelihoods::Paper(PaperTable {
                    same: p.same.unwrap_or(d.same),
                    parent_child: p.parent_child.unwrap_or(d.parent_child),
                    sibling: p.sibling.unwrap_or(d.sibling),
                    unrelated: p.unrelated.unwrap_or(d.unrelated),
                })
            }
            Ok(pb::LikelihoodModel::HopDecay) => {
                let d = HopDecay::default();
                Likelihoods::HopDecay(HopDecay {
                    same: p.same.unwrap_or(d.same),
                    decay: p.parent_child.unwrap_or(d.decay),
                    sibling: p.sibling.unwrap_or(d.sibling),
                    unrelated: p.unrelated.unwrap_or(d.unrelated),
                })
            }
            Err(_) => {
                return Err(invalid(
                    "params.likelihood_model",
                    format!("{} is not a LikelihoodModel", p.likelihood_model),
                ));
            }
        };
        e.new_place_likelihood = p.new_place_likelihood;
        if let Some(k) = p.top_k {
            e.top_k = k as usize;
        }
        Ok(e)
    }
}

/// The RDF format of a request, from the enum or a file name.
pub fn rdf_format(format: i32, file_name: &str) -> Result<oxigraph::io::RdfFormat, Status> {
    use oxigraph::io::{JsonLdProfileSet, RdfFormat};
    match pb::RdfFormat::try_from(format) {
        Ok(pb::RdfFormat::Turtle) => Ok(RdfFormat::Turtle),
        Ok(pb::RdfFormat::RdfXml) => Ok(RdfFormat::RdfXml),
        Ok(pb::RdfFormat::NTriples) => Ok(RdfFormat::NTriples),
        Ok(pb::RdfFormat::JsonLd) => Ok(RdfFormat::JsonLd { profile: JsonLdProfileSet::empty() }),
        Ok(pb::RdfFormat::Unspecified) if !file_name.is_empty() => {
            crate::ontology::format_from_name(file_name).map_err(|e| invalid("file_name", e))
        }
        Ok(pb::RdfFormat::Unspecified) => Err(invalid("format", "is unspecified and no file_name was given")),
        Err(_) => Err(invalid("format", format!("{format} is not an RdfFormat"))),
    }
}

/// A map format from the enum.
pub fn map_format(format: i32) -> Result<MapFormat, Status> {
    match pb::MapFormat::try_from(format) {
        Ok(pb::MapFormat::Unspecified | pb::MapFormat::Turtle) => Ok(MapFormat::Turtle),
        Ok(pb::MapFormat::JsonLd) => Ok(MapFormat::JsonLd),
        Ok(pb::MapFormat::Geojson) => Ok(MapFormat::GeoJson),
        Err(_) => Err(invalid("format", format!("{format} is not a MapFormat"))),
    }
}

/// A result format from the enum (None: the default for the query form).
pub fn result_format(format: i32) -> Result<Option<ResultFormat>, Status> {
    Ok(Some(match pb::ResultFormat::try_from(format) {
        Ok(pb::ResultFormat::Unspecified) => return Ok(None),
        Ok(pb::ResultFormat::Json) => ResultFormat::Json,
        Ok(pb::ResultFormat::Xml) => ResultFormat::Xml,
        Ok(pb::ResultFormat::Csv) => ResultFormat::Csv,
        Ok(pb::ResultFormat::Tsv) => ResultFormat::Tsv,
        Ok(pb::ResultFormat::Turtle) => ResultFormat::Turtle,
        Ok(pb::ResultFormat::NTriples) => ResultFormat::NTriples,
        Ok(pb::ResultFormat::JsonLd) => ResultFormat::JsonLd,
        Err(_) => return Err(invalid("format", format!("{format} is not a ResultFormat"))),
    }))
}

/// A class as the API shows it.
pub fn class(o: &LoadedOntology, c: ClassId, lang: &str) -> pb::OntologyClass {
    pb::OntologyClass {
        iri: o.ontology.class_iri(c).to_string(),
        label: o.ontology.display_label(c, if lang.is_empty() { None } else { Some(lang) }).to_string(),
    }
}

impl From<&OntologySummary> for pb::OntologyInfo {
    fn from(s: &OntologySummary) -> Self {
        let o = &s.loaded;
        pb::OntologyInfo {
            name: o.record.name.clone(),
            version: o.record.version,
            ontology_iri: o.ontology.iri().unwrap_or_default().to_string(),
            version_info: o.ontology.version().unwrap_or_default().to_string(),
            class_count: o.ontology.classes().len() as u32,
            triple_count: o.ontology.triple_count() as u64,
            max_depth: o.ontology.max_depth(),
            content_hash: o.record.hash.clone(),
            warnings: o.ontology.warnings().iter().map(|w| w.to_string()).collect(),
            graph_iri: rdf::ontology_iri(&o.record.name, o.record.version).as_str().to_string(),
            session_count: s.session_count as u32,
        }
    }
}

impl From<&SessionSummary> for pb::SessionInfo {
    fn from(s: &SessionSummary) -> Self {
        pb::SessionInfo {
            id: crate::hub::public_id(&s.meta.id).to_string(),
            ontology: s.meta.ontology_name.clone(),
            ontology_version: s.meta.ontology_version,
            ontology_hash: s.meta.ontology_hash.clone(),
            params_json: serde_json::to_string(&s.meta.params).unwrap_or_default(),
            created_at: s.meta.created_at.clone(),
            steps: s.steps,
            place_count: s.places as u32,
            graph_iri: rdf::session_iri(&s.meta.id).as_str().to_string(),
            language: s.meta.language.clone(),
        }
    }
}

fn label_match(o: &LoadedOntology, m: &LabelMatch, lang: &str) -> pb::LabelMatch {
    pb::LabelMatch {
        observed: Some(class(o, m.observed, lang)),
        matched: m.matched.map(|c| class(o, c, lang)),
        relation: Some(m.relation.into()),
        likelihood: m.likelihood,
    }
}

impl From<&StepReport> for pb::LocalizeResponse {
    fn from(r: &StepReport) -> Self {
        let o = &r.outcome;
        pb::LocalizeResponse {
            place_id: o.place.0,
            position: Some(pb::Point { x_m: o.position_in_map.x, y_m: o.position_in_map.y }),
            created: o.created,
            loop_closed: o.loop_closed,
            new_place_probability: o.new_place_probability,
            top: o
                .top
                .iter()
                .map(|h| pb::Hypothesis {
                    place_id: h.place.0,
                    posterior: h.posterior,
                    motion_factor: h.motion_factor,
                    observation_factor: h.observation_factor,
                    matches: h.matches.iter().map(|m| label_match(&r.ontology, m, &r.language)).collect(),
                })
                .collect(),
            step: r.step,
        }
    }
}

impl From<&MapSnapshot> for pb::GetMapResponse {
    fn from(m: &MapSnapshot) -> Self {
        let s = &m.state;
        pb::GetMapResponse {
            places: s
                .map
                .places()
                .map(|p| pb::Place {
                    id: p.id.0,
                    position: Some(pb::Point { x_m: p.position_in_map.x, y_m: p.position_in_map.y }),
                    classes: p
                        .classes
                        .iter()
                        .map(|(c, n)| pb::ObservedClass {
                            ontology_class: Some(class(&m.ontology, *c, &m.language)),
                            count: *n,
                        })
                        .collect(),
                    words: p.words.iter().map(|(w, n)| pb::SaidWord { word: w.clone(), count: *n }).collect(),
                    visits: p.visits,
                    belief: s.belief.probability(p.id),
                })
                .collect(),
            transitions: s
                .map
                .transitions()
                .into_iter()
                .map(|(f, t, tr)| pb::Transition {
                    from_place_id: f.0,
                    to_place_id: t.0,
                    displacement: Some(pb::Displacement {
                        dx_m: tr.displacement_in_map.x,
                        dy_m: tr.displacement_in_map.y,
                    }),
                    count: tr.count,
                })
                .collect(),
            current_place_id: s.current.map(|c| c.0).unwrap_or(0),
            steps: s.steps,
        }
    }
}

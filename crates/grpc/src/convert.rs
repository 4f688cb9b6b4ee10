//! Conversions between protobuf messages and the core's types. Requests are
//! checked here (`odometry`, `engine_params`, the format functions), so
//! handlers only call the hub.

use tonic::Status;

use super::pb;
use super::status::invalid;
use semmap_app::{LoadedOntology, MapFormat, MapSnapshot, OntologySummary, SessionSummary, StepReport};
use semmap_core::geo::GeoOrigin;
use semmap_core::mapping::{DecisionRule, EngineParams, LabelMatch, Leg, Odometry};
use semmap_core::semantics::{ClassId, HopDecay, Likelihoods, PaperTable, Relation};
use semmap_ontology::{RdfFormat, Reasoning, json_ld};
use semmap_store::query::ResultFormat;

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

/// A request's odometry (none: no motion).
pub fn odometry(o: Option<pb::Odometry>) -> Result<Odometry, Status> {
    {
        Ok(match o.and_then(|o| o.motion) {
            None => Odometry::Legs(Vec::new()),
            Some(pb::odometry::Motion::Displacement(d)) => Odometry::Displacement { dx_m: d.dx_m, dy_m: d.dy_m },
            Some(pb::odometry::Motion::Legs(l)) => {
                if l.legs.len() > 10_000 {
                    return Err(invalid("odometry.legs", format!("has {} legs; at most 10000", l.legs.len())));
                }
                Odometry::Legs(
                    l.legs
                        .iter()
                        .map(|l| Leg {
                            heading_rad: l.heading_rad,
                            distance_m: l.distance_m,
                            heading_sd_rad: l.heading_sd_rad,
                            distance_sd_m: l.distance_sd_m,
                        })
                        .collect(),
                )
            }
        })
    }
}

/// A request's origin (none: not georeferenced). Validation happens in the
/// core, when the session is made.
pub fn geo_origin(o: Option<pb::GeoOrigin>) -> Option<GeoOrigin> {
    o.map(|pb::GeoOrigin { latitude_deg, longitude_deg, altitude_m, y_axis_bearing_deg }| GeoOrigin {
        latitude_deg,
        longitude_deg,
        altitude_m,
        y_axis_bearing_deg,
    })
}

impl From<&GeoOrigin> for pb::GeoOrigin {
    fn from(o: &GeoOrigin) -> Self {
        pb::GeoOrigin {
            latitude_deg: o.latitude_deg,
            longitude_deg: o.longitude_deg,
            altitude_m: o.altitude_m,
            y_axis_bearing_deg: o.y_axis_bearing_deg,
        }
    }
}

/// A request's engine parameters. Unset fields take the defaults
/// ([`EngineParams::default`], the one place they are written); validation
/// happens in the core. The message is destructured without `..`, so a
/// field added to the proto does not compile until it is converted here.
pub fn engine_params(p: Option<pb::EngineParams>) -> Result<EngineParams, Status> {
    {
        let d = EngineParams::default();
        let Some(pb::EngineParams {
            semantic,
            sigma0_m,
            sigma_per_m,
            gate_sigmas,
            threshold,
            rule,
            likelihood_model,
            same,
            parent_child,
            sibling,
            unrelated,
            new_place_likelihood,
            top_k,
            heading_gain,
            prune_below,
            heading_sd_rad,
            run_sigma_scale,
            keep_belief_on_create,
            new_place_sigmas,
            map_optimisation,
            heading_drift_sd_rad,
            length_sd,
        }) = p
        else {
            return Ok(d);
        };
        let rule = match pb::DecisionRule::try_from(rule) {
            Ok(pb::DecisionRule::Unspecified) => d.rule,
            Ok(pb::DecisionRule::BestPlace) => DecisionRule::BestPlace,
            Ok(pb::DecisionRule::ExistingMass) => DecisionRule::ExistingMass,
            Err(_) => return Err(invalid("params.rule", format!("{rule} is not a DecisionRule"))),
        };
        let likelihoods = match pb::LikelihoodModel::try_from(likelihood_model) {
            Ok(pb::LikelihoodModel::Unspecified | pb::LikelihoodModel::Paper) => {
                let t = PaperTable::default();
                Likelihoods::Paper(PaperTable {
                    same: same.unwrap_or(t.same),
                    parent_child: parent_child.unwrap_or(t.parent_child),
                    sibling: sibling.unwrap_or(t.sibling),
                    unrelated: unrelated.unwrap_or(t.unrelated),
                })
            }
            Ok(pb::LikelihoodModel::HopDecay) => {
                let h = HopDecay::default();
                Likelihoods::HopDecay(HopDecay {
                    same: same.unwrap_or(h.same),
                    decay: parent_child.unwrap_or(h.decay),
                    sibling: sibling.unwrap_or(h.sibling),
                    unrelated: unrelated.unwrap_or(h.unrelated),
                })
            }
            Err(_) => {
                return Err(invalid("params.likelihood_model", format!("{likelihood_model} is not a LikelihoodModel")));
            }
        };
        // A u32 always fits a usize here; the range is checked by validate().
        let top_k = top_k.map_or(d.top_k, |k| k as usize);
        Ok(EngineParams {
            semantic: semantic.unwrap_or(d.semantic),
            sigma0_m: sigma0_m.unwrap_or(d.sigma0_m),
            sigma_per_m: sigma_per_m.unwrap_or(d.sigma_per_m),
            gate_sigmas: gate_sigmas.unwrap_or(d.gate_sigmas),
            new_place_sigmas: new_place_sigmas.or(d.new_place_sigmas),
            threshold: threshold.unwrap_or(d.threshold),
            rule,
            likelihoods,
            new_place_likelihood: new_place_likelihood.or(d.new_place_likelihood),
            top_k,
            prune_below: prune_below.unwrap_or(d.prune_below),
            heading_sd_rad: heading_sd_rad.unwrap_or(d.heading_sd_rad),
            run_sigma_scale: run_sigma_scale.unwrap_or(d.run_sigma_scale),
            keep_belief_on_create: keep_belief_on_create.unwrap_or(d.keep_belief_on_create),
            heading_gain: heading_gain.unwrap_or(d.heading_gain),
            map_optimisation: map_optimisation.unwrap_or(d.map_optimisation),
            heading_drift_sd_rad: heading_drift_sd_rad.unwrap_or(d.heading_drift_sd_rad),
            length_sd: length_sd.unwrap_or(d.length_sd),
        })
    }
}

impl From<&EngineParams> for pb::EngineParams {
    /// Every field set, so the server runs exactly these parameters. The
    /// struct is destructured without `..`: a field added to the engine does
    /// not compile until it has a place in the API.
    fn from(p: &EngineParams) -> Self {
        let EngineParams {
            semantic,
            sigma0_m,
            sigma_per_m,
            gate_sigmas,
            new_place_sigmas,
            threshold,
            rule,
            likelihoods,
            new_place_likelihood,
            top_k,
            prune_below,
            heading_sd_rad,
            run_sigma_scale,
            keep_belief_on_create,
            heading_gain,
            map_optimisation,
            heading_drift_sd_rad,
            length_sd,
        } = *p;
        let (model, same, parent_child, sibling, unrelated) = match likelihoods {
            Likelihoods::Paper(t) => (pb::LikelihoodModel::Paper, t.same, t.parent_child, t.sibling, t.unrelated),
            Likelihoods::HopDecay(h) => (pb::LikelihoodModel::HopDecay, h.same, h.decay, h.sibling, h.unrelated),
        };
        pb::EngineParams {
            semantic: Some(semantic),
            sigma0_m: Some(sigma0_m),
            sigma_per_m: Some(sigma_per_m),
            gate_sigmas: Some(gate_sigmas),
            threshold: Some(threshold),
            rule: match rule {
                DecisionRule::BestPlace => pb::DecisionRule::BestPlace,
                DecisionRule::ExistingMass => pb::DecisionRule::ExistingMass,
            } as i32,
            likelihood_model: model as i32,
            same: Some(same),
            parent_child: Some(parent_child),
            sibling: Some(sibling),
            unrelated: Some(unrelated),
            new_place_likelihood,
            // top_k is validated to 1..=100, so it fits; saturate rather than wrap otherwise.
            top_k: Some(u32::try_from(top_k).unwrap_or(u32::MAX)),
            heading_gain: Some(heading_gain),
            prune_below: Some(prune_below),
            heading_sd_rad: Some(heading_sd_rad),
            run_sigma_scale: Some(run_sigma_scale),
            keep_belief_on_create: Some(keep_belief_on_create),
            new_place_sigmas,
            map_optimisation: Some(map_optimisation),
            heading_drift_sd_rad: Some(heading_drift_sd_rad),
            length_sd: Some(length_sd),
        }
    }
}

/// The RDF format of a request, from the enum or a file name.
pub fn rdf_format(format: i32, file_name: &str) -> Result<RdfFormat, Status> {
    match pb::RdfFormat::try_from(format) {
        Ok(pb::RdfFormat::Turtle) => Ok(RdfFormat::Turtle),
        Ok(pb::RdfFormat::RdfXml) => Ok(RdfFormat::RdfXml),
        Ok(pb::RdfFormat::NTriples) => Ok(RdfFormat::NTriples),
        Ok(pb::RdfFormat::JsonLd) => Ok(json_ld()),
        Ok(pb::RdfFormat::NQuads) => Ok(RdfFormat::NQuads),
        Ok(pb::RdfFormat::Trig) => Ok(RdfFormat::TriG),
        Ok(pb::RdfFormat::Unspecified) if !file_name.is_empty() => {
            semmap_ontology::format_from_name(file_name).map_err(|e| invalid("file_name", e))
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
        Ok(pb::ResultFormat::RdfXml) => ResultFormat::RdfXml,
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
            graph_iri: o.graph_iri(),
            session_count: s.session_count as u32,
            reasoning: pb::Reasoning::from(o.record.reasoning) as i32,
            entailed_triples: o.record.entailed,
            preferred_namespaces: o.ontology.preferred_namespaces().into_iter().map(str::to_string).collect(),
        }
    }
}

impl From<Reasoning> for pb::Reasoning {
    fn from(r: Reasoning) -> Self {
        match r {
            Reasoning::None => pb::Reasoning::None,
            Reasoning::Rdfs => pb::Reasoning::Rdfs,
            Reasoning::OwlRl => pb::Reasoning::OwlRl,
        }
    }
}

/// The reasoning level of a LoadOntologyRequest (UNSPECIFIED is none).
pub fn reasoning(value: i32) -> Result<Reasoning, Status> {
    match pb::Reasoning::try_from(value) {
        Ok(pb::Reasoning::Unspecified | pb::Reasoning::None) => Ok(Reasoning::None),
        Ok(pb::Reasoning::Rdfs) => Ok(Reasoning::Rdfs),
        Ok(pb::Reasoning::OwlRl) => Ok(Reasoning::OwlRl),
        Err(_) => {
            Err(invalid("reasoning", format!("{value} is not a Reasoning (0 unspecified, 1 none, 2 rdfs, 3 owl-rl)")))
        }
    }
}

impl From<&SessionSummary> for pb::SessionInfo {
    fn from(s: &SessionSummary) -> Self {
        pb::SessionInfo {
            id: semmap_app::public_id(&s.meta.id).to_string(),
            ontology: s.meta.ontology_name.clone(),
            ontology_version: s.meta.ontology_version,
            ontology_hash: s.meta.ontology_hash.clone(),
            params_json: serde_json::to_string(&s.meta.params).unwrap_or_default(),
            created_at: s.meta.created_at.clone(),
            steps: s.steps,
            place_count: s.places as u32,
            graph_iri: s.graph_iri(),
            language: s.meta.language.clone(),
            origin: s.meta.origin.as_ref().map(Into::into),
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
            moved: o
                .moved
                .iter()
                .map(|(id, at)| pb::MovedPlace { place_id: id.0, position: Some(pb::Point { x_m: at.x, y_m: at.y }) })
                .collect(),
            closure: o.closure.as_ref().map(|c| pb::ClosureCheck { delta_chi2: c.delta_chi2, accepted: c.accepted }),
            commit_token: r.commit.as_ref().map(ToString::to_string).unwrap_or_default(),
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

#[cfg(test)]
mod tests {
    use proptest::prelude::*;
    use prost::Message;

    use super::*;

    /// The fields of `semmap.v1.EngineParams`, from the compiled descriptor.
    fn proto_fields() -> Vec<String> {
        let set = prost_types::FileDescriptorSet::decode(pb::FILE_DESCRIPTOR_SET).expect("descriptor set");
        let message = set
            .file
            .iter()
            .flat_map(|f| f.message_type.iter())
            .find(|m| m.name() == "EngineParams")
            .expect("EngineParams in the descriptor");
        message.field.iter().map(|f| f.name().to_string()).collect()
    }

    /// The engine's parameters by the names the API gives them: the serde
    /// fields, with the likelihood model spread over the proto's fields.
    fn engine_fields() -> Vec<String> {
        let json = serde_json::to_value(EngineParams::default()).expect("serialises");
        let mut names: Vec<String> = json.as_object().expect("an object").keys().cloned().collect();
        names.retain(|n| n != "likelihoods");
        names.extend(["likelihood_model", "same", "parent_child", "sibling", "unrelated"].map(String::from));
        names
    }

    /// A field added to the engine or to the proto alone fails here (and
    /// the exhaustive destructuring in the conversions fails to compile).
    #[test]
    fn the_proto_carries_every_engine_parameter() {
        let mut proto = proto_fields();
        let mut engine = engine_fields();
        proto.sort();
        engine.sort();
        assert_eq!(proto, engine, "semmap.v1.EngineParams and mapping::EngineParams differ");
    }

    #[test]
    fn unset_fields_are_the_engine_defaults() {
        assert_eq!(engine_params(None).unwrap(), EngineParams::default());
        assert_eq!(engine_params(Some(pb::EngineParams::default())).unwrap(), EngineParams::default());
        let d = EngineParams::default();
        assert_eq!(engine_params(Some(pb::EngineParams::from(&d))).unwrap(), d);
    }

    #[test]
    fn bad_enums_name_the_field() {
        let e = engine_params(Some(pb::EngineParams { rule: 9, ..Default::default() })).unwrap_err();
        assert_eq!(e.code(), tonic::Code::InvalidArgument);
        assert!(e.message().contains("params.rule") && e.message().contains('9'), "{}", e.message());
        let e = engine_params(Some(pb::EngineParams { likelihood_model: -1, ..Default::default() })).unwrap_err();
        assert!(e.message().contains("params.likelihood_model"), "{}", e.message());
    }

    fn any_params() -> impl Strategy<Value = EngineParams> {
        let likelihoods = (any::<bool>(), any::<f64>(), any::<f64>(), any::<f64>(), any::<f64>()).prop_map(
            |(paper, same, pc, sibling, unrelated)| {
                if paper {
                    Likelihoods::Paper(PaperTable { same, parent_child: pc, sibling, unrelated })
                } else {
                    Likelihoods::HopDecay(HopDecay { same, decay: pc, sibling, unrelated })
                }
            },
        );
        (
            (any::<bool>(), any::<f64>(), any::<f64>(), any::<f64>(), any::<f64>(), any::<bool>()),
            likelihoods,
            (proptest::option::of(any::<f64>()), 0..=u32::MAX as usize, any::<f64>(), any::<f64>()),
            (any::<f64>(), any::<bool>(), any::<f64>(), proptest::option::of(any::<f64>())),
            (any::<bool>(), any::<f64>(), any::<f64>()),
        )
            .prop_map(
                |(
                    (semantic, s0, spm, gate, tau, mass),
                    likelihoods,
                    (npl, top_k, prune, hsd),
                    (run, keep, gain, nps),
                    (optimise, drift, length),
                )| {
                    EngineParams {
                        semantic,
                        sigma0_m: s0,
                        sigma_per_m: spm,
                        gate_sigmas: gate,
                        new_place_sigmas: nps,
                        threshold: tau,
                        rule: if mass { DecisionRule::ExistingMass } else { DecisionRule::BestPlace },
                        likelihoods,
                        new_place_likelihood: npl,
                        top_k,
                        prune_below: prune,
                        heading_sd_rad: hsd,
                        run_sigma_scale: run,
                        keep_belief_on_create: keep,
                        heading_gain: gain,
                        map_optimisation: optimise,
                        heading_drift_sd_rad: drift,
                        length_sd: length,
                    }
                },
            )
    }

    proptest! {
        /// Every parameter crosses the API unchanged, bit for bit (the
        /// remote simulator depends on it): engine → proto → engine, and
        /// through the wire bytes.
        #[test]
        fn every_parameter_round_trips(p in any_params()) {
            let message = pb::EngineParams::from(&p);
            let wire = pb::EngineParams::decode(message.encode_to_vec().as_slice()).unwrap();
            let back = engine_params(Some(wire)).unwrap();
            // NaN != NaN: compare the Debug text, which shows every value
            // (NaN, -0.0, ...) as it is.
            prop_assert_eq!(format!("{back:?}"), format!("{p:?}"));
        }
    }
}

//! The map vocabulary (`ontologies/semmap.ttl`): sessions, places and
//! transitions as quads, and back.
//!
//! Numbers that the engine needs exactly (positions, displacements) are
//! `xsd:double` literals written with Rust's shortest round-trip formatting,
//! so reading them back gives the same bits (the belief too: one
//! `smm:belief` double per place with mass). That is what makes a restarted
//! session continue exactly as an uninterrupted one.

use std::collections::BTreeMap;

use nalgebra::{Point2, Vector2};
use oxigraph::model::vocab::{rdf, xsd};
use oxigraph::model::{GraphName, Literal, NamedNode, NamedOrBlankNode, Quad, Term};

use semmap_core::geo::GeoOrigin;
use semmap_core::mapping::{Belief, EngineParams, MapState, Place, PlaceId, TopoMap, Transition};
use semmap_ontology::Ontology;

/// The vocabulary namespace.
pub const SMM: &str = "https://w3id.org/semmap/vocab#";
/// The graph listing ontologies and sessions.
pub const REGISTRY_GRAPH: &str = "urn:semmap:registry";
/// The graph holding the vocabulary itself (visible to every query).
pub const VOCABULARY_GRAPH: &str = "urn:semmap:vocabulary";

/// A term of the vocabulary.
pub fn smm(local: &str) -> NamedNode {
    NamedNode::new_unchecked(format!("{SMM}{local}"))
}

/// The GeoSPARQL ontology namespace (`geo:`).
pub const GEO: &str = "http://www.opengis.net/ont/geosparql#";

/// A term of GeoSPARQL.
pub fn geo(local: &str) -> NamedNode {
    NamedNode::new_unchecked(format!("{GEO}{local}"))
}

/// The graph (and node) of a session.
pub fn session_iri(id: &str) -> NamedNode {
    NamedNode::new_unchecked(format!("urn:semmap:session:{id}"))
}

/// The graph (and registry node) of an ontology version.
pub fn ontology_iri(name: &str, version: u32) -> NamedNode {
    NamedNode::new_unchecked(format!("urn:semmap:ontology:{name}:v{version}"))
}

/// A place of a session.
pub fn place_iri(session: &str, place: PlaceId) -> NamedNode {
    NamedNode::new_unchecked(format!("urn:semmap:session:{session}:place:{}", place.0))
}

/// A transition of a session.
pub fn transition_iri(session: &str, from: PlaceId, to: PlaceId) -> NamedNode {
    NamedNode::new_unchecked(format!("urn:semmap:session:{session}:transition:{}-{}", from.0, to.0))
}

/// What is stored about a session besides its map (also in the step log's
/// snapshot of the session, as JSON).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SessionMeta {
    /// Session id.
    pub id: String,
    /// Ontology name.
    pub ontology_name: String,
    /// Ontology version.
    pub ontology_version: u32,
    /// SHA-256 of the ontology version, hex.
    pub ontology_hash: String,
    /// Engine parameters.
    pub params: EngineParams,
    /// Preferred label language.
    pub language: String,
    /// RFC 3339 creation time.
    pub created_at: String,
    /// Where the map frame lies on the Earth; `None`: not georeferenced
    /// (positions are local metres only). Absent in snapshots written
    /// before sessions could have one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin: Option<GeoOrigin>,
}

fn double(v: f64) -> Literal {
    Literal::new_typed_literal(v.to_string(), xsd::DOUBLE)
}

fn quad(s: &NamedNode, p: NamedNode, o: impl Into<Term>, g: &NamedNode) -> Quad {
    Quad::new(s.clone(), p, o.into(), GraphName::NamedNode(g.clone()))
}

/// The session node's fixed triples (written once).
pub fn session_fixed_quads(meta: &SessionMeta) -> Vec<Quad> {
    let g = session_iri(&meta.id);
    let params = serde_json::to_string(&meta.params).expect("params serialise");
    let mut v = vec![
        quad(&g, rdf::TYPE.into_owned(), smm("Session"), &g),
        quad(&g, smm("sessionId"), Literal::from(meta.id.as_str()), &g),
        quad(&g, smm("ontologyName"), Literal::from(meta.ontology_name.as_str()), &g),
        quad(&g, smm("ontologyVersion"), Literal::from(meta.ontology_version), &g),
        quad(&g, smm("ontologyHash"), Literal::from(meta.ontology_hash.as_str()), &g),
        quad(&g, smm("usesOntology"), ontology_iri(&meta.ontology_name, meta.ontology_version), &g),
        quad(&g, smm("params"), Literal::from(params), &g),
        quad(&g, smm("language"), Literal::from(meta.language.as_str()), &g),
        quad(&g, smm("createdAt"), Literal::new_typed_literal(meta.created_at.as_str(), xsd::DATE_TIME), &g),
    ];
    if let Some(o) = &meta.origin {
        v.extend([
            quad(&g, smm("originLatitude"), double(o.latitude_deg), &g),
            quad(&g, smm("originLongitude"), double(o.longitude_deg), &g),
            quad(&g, smm("originAltitude"), double(o.altitude_m), &g),
            quad(&g, smm("yAxisBearing"), double(o.y_axis_bearing_deg), &g),
        ]);
    }
    v
}

/// A place's GeoSPARQL geometry: the place is a `geo:Feature` whose
/// `geo:hasGeometry` node carries `geo:asWKT "POINT(lon lat)"` (WGS 84
/// longitude first, as CRS84, the default CRS of `geo:wktLiteral`).
fn place_geometry_quads(id: &str, place: &Place, origin: &GeoOrigin, g: &NamedNode) -> Vec<Quad> {
    let p = place_iri(id, place.id);
    let geometry = NamedNode::new_unchecked(format!("{}:geometry", p.as_str()));
    let w = origin.wgs84_of(place.position_in_map).rounded();
    let wkt = format!("POINT({} {})", w.longitude_deg, w.latitude_deg);
    vec![
        quad(&p, rdf::TYPE.into_owned(), geo("Feature"), g),
        quad(&p, geo("hasGeometry"), geometry.clone(), g),
        quad(&geometry, rdf::TYPE.into_owned(), geo("Geometry"), g),
        quad(&geometry, geo("asWKT"), Literal::new_typed_literal(wkt, geo("wktLiteral")), g),
    ]
}

/// The session node's triples that change every step (the heading offset
/// is written always, 0 included, so a step's old and new triples are
/// computed the same way).
pub fn session_state_quads(
    id: &str,
    steps: u64,
    belief: &Belief,
    current: Option<PlaceId>,
    heading_offset_rad: f64,
) -> Vec<Quad> {
    let g = session_iri(id);
    // The belief is one xsd:double per place with mass: doubles are stored
    // inline by oxigraph (no string to intern per step), and read back
    // bit-exact.
    let mut v = vec![
        quad(&g, smm("steps"), Literal::from(steps), &g),
        quad(&g, smm("headingOffset"), double(heading_offset_rad), &g),
    ];
    for &(place, p) in belief.entries() {
        v.push(quad(&place_iri(id, place), smm("belief"), double(p), &g));
    }
    if let Some(c) = current {
        v.push(quad(&g, smm("currentPlace"), place_iri(id, c), &g));
    }
    v
}

/// A place's triples: its node (typed with every class observed), its
/// observations and its utterances, and in a georeferenced session its
/// GeoSPARQL geometry.
pub fn place_quads(id: &str, place: &Place, ontology: &Ontology, origin: Option<&GeoOrigin>) -> Vec<Quad> {
    let g = session_iri(id);
    let p = place_iri(id, place.id);
    let mut v = vec![
        quad(&p, rdf::TYPE.into_owned(), smm("Place"), &g),
        quad(&p, smm("inSession"), g.clone(), &g),
        quad(&p, smm("placeId"), Literal::from(place.id.0), &g),
        quad(&p, smm("x"), double(place.position_in_map.x), &g),
        quad(&p, smm("y"), double(place.position_in_map.y), &g),
        quad(&p, smm("visits"), Literal::from(place.visits), &g),
    ];
    for (&class, &count) in &place.classes {
        let class_iri = NamedNode::new_unchecked(ontology.class_iri(class));
        v.push(quad(&p, rdf::TYPE.into_owned(), class_iri.clone(), &g));
        let o = NamedNode::new_unchecked(format!("{}:class:{}", p.as_str(), class.0));
        v.push(quad(&p, smm("observation"), o.clone(), &g));
        v.push(quad(&o, rdf::TYPE.into_owned(), smm("Observation"), &g));
        v.push(quad(&o, smm("observedClass"), class_iri, &g));
        v.push(quad(&o, smm("count"), Literal::from(count), &g));
    }
    for (i, (word, &count)) in place.words.iter().enumerate() {
        let u = NamedNode::new_unchecked(format!("{}:word:{i}", p.as_str()));
        v.push(quad(&p, smm("utterance"), u.clone(), &g));
        v.push(quad(&u, rdf::TYPE.into_owned(), smm("Utterance"), &g));
        v.push(quad(&u, smm("said"), Literal::from(word.as_str()), &g));
        v.push(quad(&u, smm("count"), Literal::from(count), &g));
    }
    if let Some(origin) = origin {
        v.extend(place_geometry_quads(id, place, origin, &g));
    }
    v
}

/// A transition's triples.
pub fn transition_quads(id: &str, from: PlaceId, to: PlaceId, t: &Transition) -> Vec<Quad> {
    let g = session_iri(id);
    let e = transition_iri(id, from, to);
    vec![
        quad(&e, rdf::TYPE.into_owned(), smm("Transition"), &g),
        quad(&e, smm("from"), place_iri(id, from), &g),
        quad(&e, smm("to"), place_iri(id, to), &g),
        quad(&e, smm("dx"), double(t.displacement_in_map.x), &g),
        quad(&e, smm("dy"), double(t.displacement_in_map.y), &g),
        quad(&e, smm("count"), Literal::from(t.count), &g),
    ]
}

/// Subjects grouped with their `(predicate, object)` pairs.
pub type Subjects = BTreeMap<String, Vec<(String, Term)>>;

/// Group quads by subject IRI.
pub fn group_by_subject(quads: impl IntoIterator<Item = Quad>) -> Subjects {
    let mut subjects: Subjects = BTreeMap::new();
    for q in quads {
        if let NamedOrBlankNode::NamedNode(s) = q.subject {
            subjects.entry(s.into_string()).or_default().push((q.predicate.into_string(), q.object));
        }
    }
    subjects
}

/// Why a stored map could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapReadError {
    /// A required value is missing or malformed.
    #[error("stored map is malformed at <{subject}> {property}: {problem}")]
    Malformed {
        /// The subject.
        subject: String,
        /// The property.
        property: String,
        /// What is wrong.
        problem: String,
    },
    /// A place or transition the map cannot hold (id out of range or used
    /// twice, a position or displacement that is not finite or too far).
    #[error("stored map is invalid at <{subject}>: {source}")]
    Invalid {
        /// The subject.
        subject: String,
        /// What is wrong.
        #[source]
        source: semmap_core::mapping::MapError,
    },
    /// A class is not in the session's ontology.
    #[error("class <{iri}> observed at <{subject}> is not in the ontology")]
    UnknownClass {
        /// The class IRI.
        iri: String,
        /// Where it was observed.
        subject: String,
    },
}

fn get<'a>(props: &'a [(String, Term)], local: &str) -> Option<&'a Term> {
    let full = format!("{SMM}{local}");
    props.iter().find(|(p, _)| *p == full).map(|(_, o)| o)
}

fn literal<T: std::str::FromStr>(subject: &str, props: &[(String, Term)], local: &str) -> Result<T, MapReadError> {
    let bad = |problem: &str| MapReadError::Malformed {
        subject: subject.to_string(),
        property: local.to_string(),
        problem: problem.to_string(),
    };
    match get(props, local) {
        Some(Term::Literal(l)) => l.value().parse().map_err(|_| bad("not a number of the right kind")),
        Some(_) => Err(bad("not a literal")),
        None => Err(bad("missing")),
    }
}

fn string(subject: &str, props: &[(String, Term)], local: &str) -> Result<String, MapReadError> {
    match get(props, local) {
        Some(Term::Literal(l)) => Ok(l.value().to_string()),
        _ => Err(MapReadError::Malformed {
            subject: subject.to_string(),
            property: local.to_string(),
            problem: "missing".into(),
        }),
    }
}

fn object_iri<'a>(props: &'a [(String, Term)], local: &str) -> Option<&'a str> {
    match get(props, local) {
        Some(Term::NamedNode(n)) => Some(n.as_str()),
        _ => None,
    }
}

fn has_type(props: &[(String, Term)], local: &str) -> bool {
    let t = format!("{SMM}{local}");
    props.iter().any(|(p, o)| p == rdf::TYPE.as_str() && matches!(o, Term::NamedNode(n) if n.as_str() == t))
}

/// A session node's origin, if it has one: all four numbers or none, each
/// in range.
fn read_origin(subject: &str, props: &[(String, Term)]) -> Result<Option<GeoOrigin>, MapReadError> {
    if get(props, "originLatitude").is_none() {
        return Ok(None);
    }
    let o = GeoOrigin {
        latitude_deg: literal(subject, props, "originLatitude")?,
        longitude_deg: literal(subject, props, "originLongitude")?,
        altitude_m: literal(subject, props, "originAltitude")?,
        y_axis_bearing_deg: literal(subject, props, "yAxisBearing")?,
    };
    o.validate().map_err(|e| MapReadError::Malformed {
        subject: subject.to_string(),
        property: e.field().into(),
        problem: e.to_string(),
    })?;
    Ok(Some(o))
}

/// The origin an exported map document carries on its `smm:Session` node,
/// if any (a document with several session nodes must agree on it).
pub fn document_origin(subjects: &Subjects) -> Result<Option<GeoOrigin>, MapReadError> {
    let mut found: Option<(String, Option<GeoOrigin>)> = None;
    for (subject, props) in subjects.iter().filter(|(_, props)| has_type(props, "Session")) {
        let origin = read_origin(subject, props)?;
        match &found {
            Some((first, o)) if *o != origin => {
                return Err(MapReadError::Malformed {
                    subject: subject.clone(),
                    property: "originLatitude".into(),
                    problem: format!("the document's sessions <{first}> and <{subject}> have different origins"),
                });
            }
            Some(_) => {}
            None => found = Some((subject.clone(), origin)),
        }
    }
    Ok(found.and_then(|(_, o)| o))
}

/// How many subjects are typed `smm:Place`: what [`read_map`] would build,
/// counted without building it (so a limit is checked first).
pub fn count_places(subjects: &Subjects) -> usize {
    subjects.values().filter(|props| has_type(props, "Place")).count()
}

/// Rebuild places and transitions from a map's subjects (a session graph,
/// or an exported map). Places are found by type, whatever their IRIs, so an
/// exported map can be imported under a new session id. Returns the map and,
/// for each place IRI, its id.
pub fn read_map(
    subjects: &Subjects,
    ontology: &Ontology,
) -> Result<(TopoMap, BTreeMap<String, PlaceId>), MapReadError> {
    let mut map = TopoMap::new();
    let mut ids = BTreeMap::new();
    for (s, props) in subjects {
        if !has_type(props, "Place") {
            continue;
        }
        let id = PlaceId(literal(s, props, "placeId")?);
        let x: f64 = literal(s, props, "x")?;
        let y: f64 = literal(s, props, "y")?;
        let mut place = Place {
            id,
            position_in_map: Point2::new(x, y),
            classes: BTreeMap::new(),
            words: BTreeMap::new(),
            visits: literal(s, props, "visits")?,
        };
        for (p, o) in props {
            let Term::NamedNode(child) = o else { continue };
            let Some(cprops) = subjects.get(child.as_str()) else { continue };
            if *p == format!("{SMM}observation") {
                let iri = object_iri(cprops, "observedClass").ok_or_else(|| MapReadError::Malformed {
                    subject: child.to_string(),
                    property: "observedClass".into(),
                    problem: "missing".into(),
                })?;
                let class = ontology
                    .class_of_iri(iri)
                    .ok_or_else(|| MapReadError::UnknownClass { iri: iri.to_string(), subject: s.clone() })?;
                place.classes.insert(class, literal(child.as_str(), cprops, "count")?);
            } else if *p == format!("{SMM}utterance") {
                place.words.insert(string(child.as_str(), cprops, "said")?, literal(child.as_str(), cprops, "count")?);
            }
        }
        ids.insert(s.clone(), id);
        map.try_insert_place(place).map_err(|source| MapReadError::Invalid { subject: s.clone(), source })?;
    }
    for (s, props) in subjects {
        if !has_type(props, "Transition") {
            continue;
        }
        let end = |local: &str| -> Result<PlaceId, MapReadError> {
            object_iri(props, local).and_then(|iri| ids.get(iri).copied()).ok_or_else(|| MapReadError::Malformed {
                subject: s.clone(),
                property: local.to_string(),
                problem: "not a place of this map".into(),
            })
        };
        let (from, to) = (end("from")?, end("to")?);
        let t = Transition {
            displacement_in_map: Vector2::new(literal(s, props, "dx")?, literal(s, props, "dy")?),
            count: literal(s, props, "count")?,
        };
        map.try_insert_transition(from, to, t)
            .map_err(|source| MapReadError::Invalid { subject: s.clone(), source })?;
    }
    Ok((map, ids))
}

/// The ontology (name, version) a stored session was mapped on: read first,
/// to find the index [`read_session`] needs.
pub fn session_ontology(id: &str, subjects: &Subjects) -> Result<(String, u32), crate::StorageError> {
    let node = session_iri(id);
    let props = subjects.get(node.as_str());
    let value = |local: &str| {
        props.and_then(|p| p.iter().find(|(k, _)| k.strip_prefix(SMM) == Some(local))).map(|(_, o)| match o {
            Term::Literal(l) => l.value().to_string(),
            other => other.to_string(),
        })
    };
    let corrupt = |what: &str| crate::StorageError::Corrupt(format!("session {id} has no {what}"));
    let name = value("ontologyName").ok_or_else(|| corrupt("ontology"))?;
    let version =
        value("ontologyVersion").and_then(|v| v.parse::<u32>().ok()).ok_or_else(|| corrupt("ontology version"))?;
    Ok((name, version))
}

/// Parse an exported map document (Turtle or JSON-LD) into its subjects,
/// nested at most `max_depth` levels (see
/// [`semmap_ontology::parse_with_limit`]), for [`count_places`] and
/// [`read_map`].
pub fn parse_map_document(
    content: &[u8],
    format: oxigraph::io::RdfFormat,
    max_depth: usize,
) -> Result<Subjects, semmap_ontology::OntologyError> {
    let scratch = NamedNode::new_unchecked("urn:semmap:import");
    Ok(group_by_subject(semmap_ontology::parse_with_limit(content, format, &scratch, max_depth)?))
}

/// Read a stored session: its metadata and its whole state.
pub fn read_session(
    id: &str,
    subjects: &Subjects,
    ontology: &Ontology,
) -> Result<(SessionMeta, MapState), MapReadError> {
    let node = session_iri(id);
    let s = node.as_str();
    let empty = Vec::new();
    let props = subjects.get(s).unwrap_or(&empty);
    let params_json = string(s, props, "params")?;
    let params: EngineParams = serde_json::from_str(&params_json).map_err(|e| MapReadError::Malformed {
        subject: s.to_string(),
        property: "params".into(),
        problem: e.to_string(),
    })?;
    let meta = SessionMeta {
        id: id.to_string(),
        ontology_name: string(s, props, "ontologyName")?,
        ontology_version: literal(s, props, "ontologyVersion")?,
        ontology_hash: string(s, props, "ontologyHash")?,
        params,
        language: string(s, props, "language")?,
        created_at: string(s, props, "createdAt")?,
        origin: read_origin(s, props)?,
    };
    let (map, ids) = read_map(subjects, ontology)?;
    let mut entries = Vec::new();
    for (place_iri, &place) in &ids {
        let pprops = &subjects[place_iri];
        if get(pprops, "belief").is_some() {
            let b = literal::<f64>(place_iri, pprops, "belief")?;
            // A share of the belief: anything else would make every later
            // step's prediction NaN.
            if !(0.0..=1.0).contains(&b) {
                return Err(MapReadError::Malformed {
                    subject: place_iri.clone(),
                    property: "belief".into(),
                    problem: format!("{b} is not a probability in [0, 1]"),
                });
            }
            entries.push((place, b));
        }
    }
    let belief = Belief::from_stored(entries);
    let current = object_iri(props, "currentPlace").and_then(|iri| ids.get(iri).copied());
    // Sessions stored before the heading offset existed have none: 0.
    let heading_offset_rad =
        if get(props, "headingOffset").is_some() { literal::<f64>(s, props, "headingOffset")? } else { 0.0 };
    if !heading_offset_rad.is_finite() || heading_offset_rad.abs() > std::f64::consts::PI {
        return Err(MapReadError::Malformed {
            subject: s.to_string(),
            property: "headingOffset".into(),
            problem: format!("{heading_offset_rad} is not an angle in [-π, π]"),
        });
    }
    let state = MapState {
        map,
        belief,
        current,
        steps: literal(s, props, "steps")?,
        heading_offset_rad,
        trajectory: Vec::new(),
    };
    Ok((meta, state))
}

#[cfg(test)]
mod tests {
    use super::*;
    use oxigraph::store::Store;

    /// The heading offset goes through the store and back bit for bit, and
    /// a session node without it (stored before it existed) reads as 0.
    #[test]
    fn heading_offset_round_trips_through_the_store() {
        let values = [0.0, -0.0, 0.1 + 0.2, -std::f64::consts::PI, std::f64::consts::PI, 1e-300, -0.17453292519943295];
        for v in values {
            let store = Store::new().unwrap();
            for q in session_state_quads("s", 3, &Belief::certain(PlaceId(1)), Some(PlaceId(1)), v) {
                store.insert(&q).unwrap();
            }
            let subjects = group_by_subject(store.quads_for_pattern(None, None, None, None).map(|q| q.unwrap()));
            let node = session_iri("s");
            let props = &subjects[node.as_str()];
            let back: f64 = literal(node.as_str(), props, "headingOffset").unwrap();
            assert_eq!(back.to_bits(), v.to_bits(), "{v} read back as {back}");
        }
    }

    #[test]
    fn a_session_stored_without_a_heading_offset_reads_as_zero() {
        let store = Store::new().unwrap();
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/small.ttl");
        let ontology =
            Ontology::load_file(&store, NamedNode::new_unchecked("urn:semmap:test:small"), &path, None).unwrap();
        let meta = SessionMeta {
            id: "s".into(),
            ontology_name: "small".into(),
            ontology_version: 1,
            ontology_hash: "0".into(),
            params: EngineParams::default(),
            language: "en".into(),
            created_at: "2026-01-01T00:00:00Z".into(),
            origin: None,
        };
        let mut quads = session_fixed_quads(&meta);
        quads.extend(session_state_quads("s", 0, &Belief::default(), None, 0.25));
        let (_, state) = read_session("s", &group_by_subject(quads.clone()), &ontology).unwrap();
        assert_eq!(state.heading_offset_rad, 0.25);
        quads.retain(|q| q.predicate != smm("headingOffset"));
        let (_, state) = read_session("s", &group_by_subject(quads), &ontology).unwrap();
        assert_eq!(state.heading_offset_rad.to_bits(), 0.0f64.to_bits());
    }

    /// An origin goes through the session node and back exactly; a place of
    /// a georeferenced session is a geo:Feature with a CRS84 WKT point; an
    /// exported document's origin is found; a half-written one is refused.
    #[test]
    fn an_origin_round_trips_and_places_get_wkt_points() {
        let store = Store::new().unwrap();
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/small.ttl");
        let ontology =
            Ontology::load_file(&store, NamedNode::new_unchecked("urn:semmap:test:small"), &path, None).unwrap();
        let origin =
            GeoOrigin { latitude_deg: 0.1 + 0.2, longitude_deg: -179.5, altitude_m: 12.25, y_axis_bearing_deg: 359.75 };
        let meta = SessionMeta {
            id: "s".into(),
            ontology_name: "small".into(),
            ontology_version: 1,
            ontology_hash: "0".into(),
            params: EngineParams::default(),
            language: "en".into(),
            created_at: "2026-01-01T00:00:00Z".into(),
            origin: Some(origin),
        };
        let mut quads = session_fixed_quads(&meta);
        quads.extend(session_state_quads("s", 0, &Belief::default(), None, 0.0));
        let subjects = group_by_subject(quads.clone());
        let (back, _) = read_session("s", &subjects, &ontology).unwrap();
        assert_eq!(back, meta, "bit for bit");
        assert_eq!(document_origin(&subjects), Ok(Some(origin)));

        let mut map = TopoMap::new();
        let id = map.add_place(Point2::new(0.0, 1000.0));
        let place = map.place(id).unwrap();
        let with = place_quads("s", place, &ontology, Some(&origin));
        let without = place_quads("s", place, &ontology, None);
        assert_eq!(with.len(), without.len() + 4);
        let wkt = with.iter().find(|q| q.predicate == geo("asWKT")).expect("a WKT point");
        let Term::Literal(l) = &wkt.object else { panic!("{wkt}") };
        assert_eq!(l.datatype().as_str(), "http://www.opengis.net/ont/geosparql#wktLiteral");
        let w = origin.wgs84_of(Point2::new(0.0, 1000.0)).rounded();
        assert_eq!(l.value(), format!("POINT({} {})", w.longitude_deg, w.latitude_deg));
        assert!(with.iter().any(|q| q.predicate == rdf::TYPE && q.object == Term::from(geo("Feature"))));

        // All four numbers or none.
        let partial: Vec<Quad> = quads.into_iter().filter(|q| q.predicate != smm("yAxisBearing")).collect();
        let e = read_session("s", &group_by_subject(partial), &ontology).unwrap_err();
        assert!(e.to_string().contains("yAxisBearing: missing"), "{e}");
    }
}

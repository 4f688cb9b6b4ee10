//! Maps: copy out, export (Turtle, JSON-LD, GeoJSON) and import.

use std::sync::Arc;

use semmap_core::mapping::{Belief, MapState, PlaceId};
use semmap_ontology::{Ontology, RdfFormat, json_ld};
use semmap_store::rdf::{self, SessionMeta};

use crate::{Caller, Hub, HubError, LoadedOntology, SessionSpec, SessionSummary, check_label, invalid, public_id};

/// A session's map, copied out.
#[derive(Clone, Debug)]
pub struct MapSnapshot {
    /// The state.
    pub state: MapState,
    /// The ontology.
    pub ontology: Arc<LoadedOntology>,
    /// The session's language.
    pub language: String,
}

/// Map export formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapFormat {
    /// Turtle.
    Turtle,
    /// JSON-LD.
    JsonLd,
    /// GeoJSON: WGS 84 (RFC 7946) for a georeferenced session, local
    /// metres otherwise.
    GeoJson,
}

impl Hub {
    /// A copy of a session's map and belief.
    pub fn get_map(&self, caller: &Caller, id: &str) -> Result<MapSnapshot, HubError> {
        let (_, s) = self.session(caller, id)?;
        let s = s.lock();
        Ok(MapSnapshot { state: s.state.clone(), ontology: s.ontology.clone(), language: s.meta.language.clone() })
    }

    /// Export a session's map: its graph as Turtle or JSON-LD, or GeoJSON.
    pub fn export_map(
        &self,
        caller: &Caller,
        id: &str,
        format: MapFormat,
    ) -> Result<(Vec<u8>, &'static str), HubError> {
        let (_, slot) = self.session(caller, id)?;
        Ok(match format {
            MapFormat::Turtle => (self.session_graph(&slot).serialize(RdfFormat::Turtle)?, "text/turtle"),
            MapFormat::JsonLd => (self.session_graph(&slot).serialize(json_ld())?, "application/ld+json"),
            MapFormat::GeoJson => {
                let s = slot.lock();
                (geojson(&s.meta, &s.state, &s.ontology.ontology).into_bytes(), "application/geo+json")
            }
        })
    }

    /// Create a session from an exported map (Turtle or JSON-LD). The walker
    /// starts at `start` or, if none, anywhere (uniform belief). The new
    /// session's origin is `spec.origin` if given, else the one the
    /// document's `smm:Session` node carries (an exported georeferenced map
    /// stays georeferenced), else none.
    pub fn import_map(
        &self,
        caller: &Caller,
        content: &[u8],
        format: MapFormat,
        spec: SessionSpec<'_>,
        start: Option<PlaceId>,
    ) -> Result<SessionSummary, HubError> {
        self.writable()?;
        let rdf_format = match format {
            MapFormat::Turtle => RdfFormat::Turtle,
            MapFormat::JsonLd => json_ld(),
            MapFormat::GeoJson => return Err(invalid("format", "GeoJSON cannot be imported: use Turtle or JSON-LD")),
        };
        // The request first (cheap checks, the request's origin too), then
        // the document.
        let (mut meta, o) = self.new_session_meta(caller, spec)?;
        let subjects = rdf::parse_map_document(content, rdf_format, self.config.rdf_max_depth)
            .map_err(|source| HubError::Ontology { field: "content".into(), source })?;
        if meta.origin.is_none() {
            // Checked as it is read (rdf::read_origin validates it).
            meta.origin = rdf::document_origin(&subjects)?;
        }
        // The limits a walk obeys, checked before anything is built or
        // stored: the place count, then (in read_map) ids, positions and
        // counts, then the words.
        let places = rdf::count_places(&subjects);
        if places > self.config.max_places_per_session {
            return Err(HubError::ResourceExhausted(format!(
                "content holds {places} places; a session may hold {} (max_places_per_session)",
                self.config.max_places_per_session
            )));
        }
        let (map, _) = rdf::read_map(&subjects, &o.ontology)?;
        if map.is_empty() {
            return Err(invalid("content", "holds no smm:Place"));
        }
        for p in map.places() {
            for word in p.words.keys() {
                check_label(&format!("content: place {} word", p.id.0), word)?;
            }
        }
        let belief = match start {
            Some(p) => {
                if map.place(p).is_none() {
                    return Err(invalid("start_place_id", format!("{} is not a place of the map", p.0)));
                }
                Belief::certain(p)
            }
            None => Belief::from_weights(map.places().map(|p| (p.id, 1.0)).collect(), 0.0),
        };
        let state = MapState { current: start, map, belief, steps: 0, heading_offset_rad: 0.0, trajectory: Vec::new() };
        self.insert_session(meta, o, state)
    }
}

/// GeoJSON of a map: places as Points, transitions as LineStrings.
///
/// A georeferenced session is exported as RFC 7946 GeoJSON: coordinates are
/// WGS 84 `[longitude, latitude]` (rounded to 1e-8°, about a millimetre),
/// through the local tangent plane at the session's origin, with the local
/// metres kept as properties (`x_m`, `y_m`; `dx_m`, `dy_m` on transitions)
/// and a `bbox`. A session without an origin keeps local metres (x east, y
/// north) as coordinates, which GIS tools would misread as degrees: the
/// collection's `properties.frame` says so.
fn geojson(meta: &SessionMeta, state: &MapState, ontology: &Ontology) -> String {
    use serde_json::json;
    let coordinates = |p: nalgebra::Point2<f64>| match &meta.origin {
        Some(o) => {
            let w = o.wgs84_of(p).rounded();
            [w.longitude_deg, w.latitude_deg]
        }
        None => [p.x, p.y],
    };
    let mut features = Vec::new();
    let mut bbox = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
    for p in state.map.places() {
        let classes: Vec<_> = p
            .classes
            .iter()
            .map(|(c, n)| json!({"iri": ontology.class_iri(*c), "label": ontology.display_label(*c, Some(&meta.language)), "count": n}))
            .collect();
        let [lon, lat] = coordinates(p.position_in_map);
        bbox = [bbox[0].min(lon), bbox[1].min(lat), bbox[2].max(lon), bbox[3].max(lat)];
        features.push(json!({
            "type": "Feature",
            "id": p.id.0,
            "geometry": {"type": "Point", "coordinates": [lon, lat]},
            "properties": {"kind": "place", "classes": classes, "words": p.words, "visits": p.visits,
                           "belief": state.belief.probability(p.id),
                           "x_m": p.position_in_map.x, "y_m": p.position_in_map.y},
        }));
    }
    for (f, t, tr) in state.map.transitions() {
        let (a, b) = (state.map.place(f).expect("edge end"), state.map.place(t).expect("edge end"));
        features.push(json!({
            "type": "Feature",
            "geometry": {"type": "LineString", "coordinates": [coordinates(a.position_in_map), coordinates(b.position_in_map)]},
            "properties": {"kind": "transition", "from": f.0, "to": t.0, "count": tr.count,
                           "dx_m": tr.displacement_in_map.x, "dy_m": tr.displacement_in_map.y},
        }));
    }
    let frame = match &meta.origin {
        Some(_) => "WGS 84 longitude, latitude (RFC 7946) from the session's origin; x_m, y_m: local metres",
        None => {
            "local metres: x, y in the odometry's frame, origin at the session start; not georeferenced (no origin), not WGS 84"
        }
    };
    let mut collection = json!({
        "type": "FeatureCollection",
        "properties": {"session": public_id(&meta.id), "frame": frame, "current_place": state.current.map(|c| c.0)},
        "features": features,
    });
    if let Some(o) = &meta.origin {
        collection["properties"]["origin"] = json!({"latitude_deg": o.latitude_deg, "longitude_deg": o.longitude_deg,
                                                    "altitude_m": o.altitude_m, "y_axis_bearing_deg": o.y_axis_bearing_deg});
        if bbox[0].is_finite() {
            collection["bbox"] = json!(bbox);
        }
    }
    collection.to_string()
}

//! Georeferenced sessions against a real server on 127.0.0.1:0: an origin
//! given at CreateSession (or carried by an imported map) makes the GeoJSON
//! export WGS 84 (RFC 7946) with the local metres kept as properties, gives
//! every place a GeoSPARQL geometry in the RDF graph, survives a restart,
//! and leaves a session without an origin exactly as it was. (GDAL reading
//! the export: clients/python/tests/test_geo.py.)

use semmap_core::geo::{GeoOrigin, Wgs84};
use semmap_grpc::pb;
use semmap_grpc::pb::query_service_client::QueryServiceClient;
use semmap_grpc::pb::session_service_client::SessionServiceClient;
use tonic::transport::Channel;

mod common;
use common::Server;

/// Genoa's Piazza De Ferrari, the map's +y axis pointing 30° east of north.
const GENOA: pb::GeoOrigin =
    pb::GeoOrigin { latitude_deg: 44.40725, longitude_deg: 8.93389, altitude_m: 20.0, y_axis_bearing_deg: 30.0 };

fn core_origin(o: &pb::GeoOrigin) -> GeoOrigin {
    GeoOrigin {
        latitude_deg: o.latitude_deg,
        longitude_deg: o.longitude_deg,
        altitude_m: o.altitude_m,
        y_axis_bearing_deg: o.y_axis_bearing_deg,
    }
}

fn create(id: &str, origin: Option<pb::GeoOrigin>) -> pb::CreateSessionRequest {
    pb::CreateSessionRequest {
        ontology: "urban".into(),
        params: None,
        session_id: id.into(),
        language: String::new(),
        origin,
    }
}

/// A square of ~100 m sides (tests/service.rs): four places, the traffic
/// lights seen at the bakery's, then the church again.
fn square_walk(session: &str) -> Vec<pb::LocalizeRequest> {
    let steps: [(&[(f64, f64)], &str); 6] = [
        (&[], "bakery"),
        (&[(0.02, 100.0)], "church"),
        (&[(1.60, 101.0)], "chemist"),
        (&[(3.16, 99.0)], "pizzeria"),
        (&[(4.70, 98.0)], "traffic lights"),
        (&[(0.03, 103.0)], "church"),
    ];
    steps
        .iter()
        .map(|(legs, label)| pb::LocalizeRequest {
            session_id: session.into(),
            odometry: Some(pb::Odometry {
                motion: Some(pb::odometry::Motion::Legs(pb::Legs {
                    legs: legs
                        .iter()
                        .map(|&(h, d)| pb::Leg { heading_rad: h, distance_m: d, ..Default::default() })
                        .collect(),
                })),
            }),
            labels: vec![label.to_string()],
        })
        .collect()
}

async fn walk(c: &mut SessionServiceClient<Channel>, id: &str, origin: Option<pb::GeoOrigin>) -> pb::SessionInfo {
    let info = c.create_session(create(id, origin)).await.unwrap().into_inner().session.unwrap();
    for step in square_walk(id) {
        c.localize(step).await.unwrap();
    }
    info
}

async fn export(c: &mut SessionServiceClient<Channel>, id: &str, format: pb::MapFormat) -> Vec<u8> {
    c.export_map(pb::ExportMapRequest { session_id: id.into(), format: format as i32 })
        .await
        .unwrap()
        .into_inner()
        .content
}

async fn geojson(c: &mut SessionServiceClient<Channel>, id: &str) -> serde_json::Value {
    serde_json::from_slice(&export(c, id, pb::MapFormat::Geojson).await).unwrap()
}

async fn select(q: &mut QueryServiceClient<Channel>, text: &str, session: &str) -> Vec<serde_json::Value> {
    let mut stream = q
        .query(pb::QueryRequest {
            query: text.into(),
            sessions: vec![session.into()],
            format: pb::ResultFormat::Json as i32,
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    let mut data = Vec::new();
    while let Some(chunk) = stream.message().await.unwrap() {
        data.extend(chunk.data);
    }
    let v: serde_json::Value = serde_json::from_slice(&data).unwrap();
    v["results"]["bindings"].as_array().unwrap().clone()
}

const PLACES_WKT: &str = "PREFIX smm: <https://w3id.org/semmap/vocab#>
PREFIX geo: <http://www.opengis.net/ont/geosparql#>
SELECT ?id ?wkt WHERE { ?p a smm:Place, geo:Feature ; smm:placeId ?id ; geo:hasGeometry/geo:asWKT ?wkt } ORDER BY ?id";

/// `POINT(lon lat)` as (lon, lat).
fn wkt_point(wkt: &str) -> (f64, f64) {
    let inner = wkt.strip_prefix("POINT(").and_then(|s| s.strip_suffix(')')).unwrap_or_else(|| panic!("{wkt}"));
    let mut it = inner.split(' ').map(|n| n.parse::<f64>().unwrap());
    (it.next().unwrap(), it.next().unwrap())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_georeferenced_walk_exports_wgs84_and_geosparql() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path()).await;
    let ch = server.channel().await;
    let (mut c, mut q) = (SessionServiceClient::new(ch.clone()), QueryServiceClient::new(ch));

    let info = walk(&mut c, "genoa", Some(GENOA)).await;
    assert_eq!(info.origin, Some(GENOA), "CreateSession echoes the origin");
    walk(&mut c, "plain", None).await;
    let map = c.get_map(pb::GetMapRequest { session_id: "genoa".into() }).await.unwrap().into_inner();
    assert_eq!(map.places.len(), 4, "the walk came back to the bakery and the church");
    let origin = core_origin(&GENOA);

    // GeoJSON: [lon, lat] from the origin, the metres kept as properties.
    let g = geojson(&mut c, "genoa").await;
    assert!(g["properties"]["frame"].as_str().unwrap().contains("WGS 84"), "{}", g["properties"]);
    assert_eq!(g["properties"]["origin"]["y_axis_bearing_deg"], 30.0);
    let points: Vec<_> =
        g["features"].as_array().unwrap().iter().filter(|f| f["geometry"]["type"] == "Point").collect();
    assert_eq!(points.len(), 4);
    let bbox: Vec<f64> = g["bbox"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    for f in &points {
        let place = map.places.iter().find(|p| serde_json::json!(p.id) == f["id"]).unwrap();
        let pos = place.position.unwrap();
        assert_eq!((f["properties"]["x_m"].as_f64(), f["properties"]["y_m"].as_f64()), (Some(pos.x_m), Some(pos.y_m)));
        let (lon, lat) =
            (f["geometry"]["coordinates"][0].as_f64().unwrap(), f["geometry"]["coordinates"][1].as_f64().unwrap());
        // The coordinates are where the core puts the place, to 1e-8°.
        let w = origin.wgs84_of(nalgebra::Point2::new(pos.x_m, pos.y_m));
        assert!((lon - w.longitude_deg).abs() < 1e-8 && (lat - w.latitude_deg).abs() < 1e-8, "{lon} {lat} vs {w:?}");
        // And back in metres, within a centimetre of the map.
        let back = origin.position_in_map_of(Wgs84 { latitude_deg: lat, longitude_deg: lon });
        assert!((back.x - pos.x_m).hypot(back.y - pos.y_m) < 0.01, "{back} vs {pos:?}");
        // A ~100 m square lies within 200 m of the origin: 0.0018° of
        // latitude, 0.0026° of longitude at 44°N.
        assert!((lat - GENOA.latitude_deg).abs() < 0.0018 && (lon - GENOA.longitude_deg).abs() < 0.0026, "{lon} {lat}");
        assert!(bbox[0] <= lon && lon <= bbox[2] && bbox[1] <= lat && lat <= bbox[3], "{bbox:?}");
    }
    // The bearing turns the map: the walk's first leg (heading ~0, along
    // the map's +x, 100 m) goes to bearing 30° + 90° = 120°, east-south-east.
    let p2 = map.places.iter().find(|p| p.id == 2).unwrap().position.unwrap();
    let (east, north) = origin.east_north_of(nalgebra::Point2::new(p2.x_m, p2.y_m));
    assert!(east > 80.0 && north < -40.0, "place 2 at {east:.1} m east, {north:.1} m north");
    let lines = g["features"].as_array().unwrap().iter().filter(|f| f["geometry"]["type"] == "LineString").count();
    assert_eq!(lines, map.transitions.len());

    // GeoSPARQL: one geo:asWKT point per place, the same numbers.
    let rows = select(&mut q, PLACES_WKT, "genoa").await;
    assert_eq!(rows.len(), 4);
    for row in &rows {
        assert_eq!(row["wkt"]["datatype"], "http://www.opengis.net/ont/geosparql#wktLiteral");
        let (lon, lat) = wkt_point(row["wkt"]["value"].as_str().unwrap());
        let id: u64 = row["id"]["value"].as_str().unwrap().parse().unwrap();
        let f = points.iter().find(|f| f["id"] == id).unwrap();
        assert_eq!(
            (Some(lon), Some(lat)),
            (f["geometry"]["coordinates"][0].as_f64(), f["geometry"]["coordinates"][1].as_f64())
        );
    }
    // GeoSPARQL's functions (spargeo): a ~40 m square around the origin
    // holds the first place only, one around all of Genoa holds them all.
    let within = |half_deg: f64| {
        let (x, y) = (GENOA.longitude_deg, GENOA.latitude_deg);
        let ring = [
            (x - half_deg, y - half_deg),
            (x + half_deg, y - half_deg),
            (x + half_deg, y + half_deg),
            (x - half_deg, y + half_deg),
            (x - half_deg, y - half_deg),
        ];
        let ring: Vec<String> = ring.iter().map(|(a, b)| format!("{a} {b}")).collect();
        format!(
            "PREFIX smm: <https://w3id.org/semmap/vocab#>
PREFIX geo: <http://www.opengis.net/ont/geosparql#>
PREFIX geof: <http://www.opengis.net/def/function/geosparql/>
SELECT ?id WHERE {{ ?p smm:placeId ?id ; geo:hasGeometry/geo:asWKT ?wkt .
  FILTER(geof:sfWithin(?wkt, \"POLYGON(({}))\"^^geo:wktLiteral)) }} ORDER BY ?id",
            ring.join(", ")
        )
    };
    let ids = |rows: Vec<serde_json::Value>| -> Vec<String> {
        rows.iter().map(|r| r["id"]["value"].as_str().unwrap().to_string()).collect()
    };
    assert_eq!(ids(select(&mut q, &within(0.0002), "genoa").await), ["1"]);
    assert_eq!(ids(select(&mut q, &within(0.05), "genoa").await), ["1", "2", "3", "4"]);

    let origin_rows = select(
        &mut q,
        "PREFIX smm: <https://w3id.org/semmap/vocab#> SELECT ?lat ?lon ?b WHERE { ?s a smm:Session ; smm:originLatitude ?lat ; smm:originLongitude ?lon ; smm:yAxisBearing ?b }",
        "genoa",
    )
    .await;
    assert_eq!(origin_rows.len(), 1);
    assert_eq!(origin_rows[0]["lat"]["value"].as_str().unwrap().parse::<f64>().unwrap(), GENOA.latitude_deg);

    // Without an origin: no geometry, local metres as before, said so.
    assert!(select(&mut q, PLACES_WKT, "plain").await.is_empty());
    let plain = geojson(&mut c, "plain").await;
    assert!(plain["properties"]["frame"].as_str().unwrap().contains("not georeferenced"));
    assert!(plain.get("bbox").is_none() && plain["properties"].get("origin").is_none());
    let plain_map = c.get_map(pb::GetMapRequest { session_id: "plain".into() }).await.unwrap().into_inner();
    for f in plain["features"].as_array().unwrap().iter().filter(|f| f["geometry"]["type"] == "Point") {
        let pos = plain_map.places.iter().find(|p| serde_json::json!(p.id) == f["id"]).unwrap().position.unwrap();
        assert_eq!(f["geometry"]["coordinates"], serde_json::json!([pos.x_m, pos.y_m]));
    }
    let plain_info = c.get_session(pb::GetSessionRequest { session_id: "plain".into() }).await.unwrap().into_inner();
    assert_eq!(plain_info.session.unwrap().origin, None);
    server.stop().await;

    // The origin is part of the session: a restart keeps it.
    let server = Server::start(dir.path()).await;
    let mut c = SessionServiceClient::new(server.channel().await);
    let info = c.get_session(pb::GetSessionRequest { session_id: "genoa".into() }).await.unwrap().into_inner();
    assert_eq!(info.session.unwrap().origin, Some(GENOA));
    assert_eq!(geojson(&mut c, "genoa").await, g, "the same export after a restart");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_exported_map_keeps_its_origin_unless_the_import_names_another() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path()).await;
    let mut c = SessionServiceClient::new(server.channel().await);
    walk(&mut c, "genoa", Some(GENOA)).await;
    let ttl = export(&mut c, "genoa", pb::MapFormat::Turtle).await;
    let text = String::from_utf8(ttl.clone()).unwrap();
    assert!(text.contains("geosparql#asWKT") && text.contains("POINT("), "the Turtle export carries the geometries");

    let import = |id: &str, origin: Option<pb::GeoOrigin>| pb::ImportMapRequest {
        content: ttl.clone(),
        format: pb::MapFormat::Turtle as i32,
        session: Some(create(id, origin)),
        start_place_id: 1,
    };
    // No origin in the request: the document's.
    let kept = c.import_map(import("kept", None)).await.unwrap().into_inner().session.unwrap();
    assert_eq!(kept.origin, Some(GENOA));
    let g = geojson(&mut c, "genoa").await;
    let mut k = geojson(&mut c, "kept").await;
    k["properties"]["session"] = g["properties"]["session"].clone();
    k["properties"]["current_place"] = g["properties"]["current_place"].clone();
    let beliefs = |v: &mut serde_json::Value| {
        for f in v["features"].as_array_mut().unwrap() {
            f["properties"].as_object_mut().unwrap().remove("belief");
        }
    };
    let (mut g, mut k) = (g, k);
    beliefs(&mut g);
    beliefs(&mut k);
    assert_eq!(k, g, "the imported map lies where the exported one did");

    // An origin in the request wins: the same metres, elsewhere on Earth.
    let lisbon = pb::GeoOrigin { latitude_deg: 38.7075, longitude_deg: -9.1365, ..Default::default() };
    let moved = c.import_map(import("moved", Some(lisbon))).await.unwrap().into_inner().session.unwrap();
    assert_eq!(moved.origin, Some(lisbon));
    let m = geojson(&mut c, "moved").await;
    for f in m["features"].as_array().unwrap().iter().filter(|f| f["geometry"]["type"] == "Point") {
        let lat = f["geometry"]["coordinates"][1].as_f64().unwrap();
        assert!((lat - 38.7075).abs() < 0.002, "{lat}");
    }

    // A document whose origin is out of range is refused, naming it.
    let bad = text.replace("44.40725", "94.40725");
    assert_ne!(bad, text);
    let e = c.import_map(pb::ImportMapRequest { content: bad.into_bytes(), ..import("bad", None) }).await.unwrap_err();
    assert_eq!(e.code(), tonic::Code::InvalidArgument, "{e:?}");
    assert!(e.message().contains("latitude_deg = 94.40725"), "{}", e.message());
    server.stop().await;
}

/// GeoSPARQL's functions on geometries a caller makes up (a self-crossing
/// "bow tie", unparsable WKT, a point with NaN, a huge ring) end the query
/// with an answer or an error status, never the server: the next query is
/// answered.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn strange_geometries_cannot_take_the_server_down() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path()).await;
    let ch = server.channel().await;
    let (mut c, mut q) = (SessionServiceClient::new(ch.clone()), QueryServiceClient::new(ch));
    walk(&mut c, "genoa", Some(GENOA)).await;
    let ring: Vec<String> = (0..=20_000)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 20_000.0;
            format!("{} {}", 8.9 + 0.1 * a.cos(), 44.4 + 0.1 * a.sin())
        })
        .collect();
    let huge = format!("POLYGON(({}))", ring.join(", "));
    let odd = [
        "POLYGON((0 0, 1 1, 1 0, 0 1, 0 0))",
        "POLYGON((",
        "POINT(NaN NaN)",
        "LINESTRING(0 0)",
        "GEOMETRYCOLLECTION(POINT(1 1), POLYGON EMPTY)",
        huge.as_str(),
    ];
    for wkt in odd {
        for function in ["sfIntersects", "sfWithin", "relate", "intersection", "convexHull", "area"] {
            let call = if function == "relate" {
                format!("geof:relate(?wkt, \"{wkt}\"^^geo:wktLiteral, \"T*F**FFF*\")")
            } else if function == "convexHull" || function == "area" {
                format!("geof:{function}(\"{wkt}\"^^geo:wktLiteral)")
            } else {
                format!("geof:{function}(?wkt, \"{wkt}\"^^geo:wktLiteral)")
            };
            let text = format!(
                "PREFIX geo: <http://www.opengis.net/ont/geosparql#>
PREFIX geof: <http://www.opengis.net/def/function/geosparql/>
SELECT ?x WHERE {{ ?p geo:hasGeometry/geo:asWKT ?wkt . BIND({call} AS ?x) }}"
            );
            let r = q
                .query(pb::QueryRequest {
                    query: text,
                    sessions: vec!["genoa".into()],
                    format: pb::ResultFormat::Json as i32,
                    ..Default::default()
                })
                .await;
            if let Ok(stream) = r {
                let mut stream = stream.into_inner();
                while let Ok(Some(_)) = stream.message().await {}
            }
        }
    }
    // Still serving: the places are where they were.
    let rows = select(&mut q, PLACES_WKT, "genoa").await;
    assert_eq!(rows.len(), 4);
    server.stop().await;
}

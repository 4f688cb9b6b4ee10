"""Georeferenced sessions as GIS users meet them: the GeoJSON export opened with GDAL's ``ogrinfo``
(Debian's gdal-bin, which clients/test.sh installs) lies where the session's origin says, in WGS 84.

The expected extent is computed here independently of the server's ellipsoidal conversion, on a
sphere with WGS 84's radii of curvature at the origin's latitude: for a walk of ~100 m the two agree
far below a centimetre, so a tolerance of 0.5 m catches any swapped axis, sign, unit or bearing.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
from pathlib import Path

import grpc
import pytest
from rdflib import Graph, URIRef

from semmap_client import Client, GeoOrigin, MapFormat, SemmapError

from .conftest import walk_square

# WGS 84
A = 6378137.0
E2 = 6.69437999014e-3


def metres_per_degree(lat_deg: float) -> tuple[float, float]:
    """Metres per degree of latitude and of longitude at ``lat_deg`` (meridian and prime-vertical radii)."""
    s = math.sin(math.radians(lat_deg))
    w = math.sqrt(1 - E2 * s * s)
    meridian = A * (1 - E2) / w**3
    prime_vertical = A / w
    return math.radians(1) * meridian, math.radians(1) * prime_vertical * math.cos(math.radians(lat_deg))


def expected_lon_lat(origin: GeoOrigin, x: float, y: float) -> tuple[float, float]:
    b = math.radians(origin.y_axis_bearing_deg)
    east = x * math.cos(b) + y * math.sin(b)
    north = -x * math.sin(b) + y * math.cos(b)
    m_lat, m_lon = metres_per_degree(origin.latitude_deg)
    return origin.longitude_deg + east / m_lon, origin.latitude_deg + north / m_lat


def ogrinfo_summary(path: Path) -> str:
    ogrinfo = shutil.which("ogrinfo")
    if ogrinfo is None:
        pytest.fail("ogrinfo not found: clients/test.sh installs Debian's gdal-bin (.ci/setup.sh)")
    done = subprocess.run([ogrinfo, "-ro", "-so", "-al", str(path)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return done.stdout


def extent(summary: str) -> tuple[float, float, float, float]:
    m = re.search(r"Extent: \(([-\d.]+), ([-\d.]+)\) - \(([-\d.]+), ([-\d.]+)\)", summary)
    assert m, summary
    return (float(m[1]), float(m[2]), float(m[3]), float(m[4]))


@pytest.mark.parametrize("bearing", [0.0, 250.0])
def test_gdal_reads_the_geojson_where_the_origin_says(client: Client, session_id: str, tmp_path: Path, bearing: float) -> None:
    origin = GeoOrigin(latitude_deg=44.40725, longitude_deg=8.93389, altitude_m=20.0, y_axis_bearing_deg=bearing)
    walk_square(client, session_id, origin=origin)
    assert client.get_session(session_id).origin == origin

    m = client.get_map(session_id)
    exported = client.export_map(session_id, MapFormat.GEOJSON)
    path = tmp_path / "walk.geojson"
    path.write_bytes(exported.content)
    summary = ogrinfo_summary(path)
    assert "WGS 84" in summary, summary  # GeoJSON's CRS (RFC 7946) as GDAL reports it
    features = json.loads(exported.content)["features"]
    assert f"Feature Count: {len(features)}" in summary

    expected = [expected_lon_lat(origin, p.position.x_m, p.position.y_m) for p in m.places]
    lon_min, lat_min, lon_max, lat_max = extent(summary)
    m_lat, m_lon = metres_per_degree(origin.latitude_deg)
    # ogrinfo prints six decimals (0.1 m); half a metre of slack besides.
    for got, want, per_degree in [
        (lon_min, min(e[0] for e in expected), m_lon),
        (lat_min, min(e[1] for e in expected), m_lat),
        (lon_max, max(e[0] for e in expected), m_lon),
        (lat_max, max(e[1] for e in expected), m_lat),
    ]:
        assert abs(got - want) * per_degree < 0.5, (summary, expected)
    # And the extent is the walk's size: a ~100 m square, not 100 degrees.
    assert 80 < (lon_max - lon_min) * m_lon < 200 and 80 < (lat_max - lat_min) * m_lat < 200


def test_the_rdf_map_has_geosparql_points_and_survives_import(client: Client, session_id: str) -> None:
    origin = GeoOrigin(latitude_deg=-33.8568, longitude_deg=151.2153)
    walk_square(client, session_id, origin=origin)
    ttl = client.export_map(session_id).content
    g = Graph().parse(data=ttl, format="turtle")
    geo = "http://www.opengis.net/ont/geosparql#"
    wkts = [str(o) for o in g.objects(None, URIRef(geo + "asWKT"))]
    assert len(wkts) == 5 and all(w.startswith("POINT(151.21") for w in wkts), wkts
    rows = list(
        client.select(
            "PREFIX geo: <http://www.opengis.net/ont/geosparql#> SELECT ?wkt WHERE { ?p geo:hasGeometry/geo:asWKT ?wkt }",
            sessions=[session_id],
        )
    )
    assert sorted(str(r["wkt"]) for r in rows) == sorted(wkts)
    saved = client.import_map(ttl, "urban", session_id=session_id + "-saved", start_place_id=1)
    assert saved.origin == origin
    moved = client.import_map(ttl, "urban", session_id=session_id + "-moved", origin=GeoOrigin(48.8584, 2.2945))
    assert moved.origin == GeoOrigin(48.8584, 2.2945)


def test_a_session_without_origin_is_not_georeferenced(client: Client, session_id: str) -> None:
    walk_square(client, session_id)
    assert client.get_session(session_id).origin is None
    geo = json.loads(client.export_map(session_id, MapFormat.GEOJSON).content)
    assert "not georeferenced" in geo["properties"]["frame"]
    assert "bbox" not in geo


def test_a_bad_origin_names_the_field(client: Client, session_id: str) -> None:
    with pytest.raises(SemmapError) as e:
        client.create_session("urban", session_id=session_id, origin=GeoOrigin(91.0, 0.0))
    assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT and "origin: latitude_deg = 91" in e.value.message

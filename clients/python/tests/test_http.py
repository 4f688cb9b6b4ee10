"""The HTTP face of a real ``semmap serve`` (with API tokens) through the RDF world's own clients.

rdflib's ``SPARQLStore`` and SPARQLWrapper speak the SPARQL 1.1 Protocol at
``/sparql`` on the gRPC port; the Graph Store Protocol GET is read with
rdflib; WatchSession and the token are checked through this package's
``Client``. Alice and Bob are two tenants: neither sees the other's maps.
"""

from __future__ import annotations

import json
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Iterator

import grpc
import pytest
from rdflib import Graph, Literal, URIRef
from rdflib.compare import isomorphic
from rdflib.plugins.stores.sparqlstore import SPARQLStore
from SPARQLWrapper import CSV, JSON, N3, TSV, TURTLE, XML, SPARQLWrapper
from SPARQLWrapper.SPARQLExceptions import QueryBadFormed, Unauthorized

from semmap_client import Client, SemmapError

from .conftest import ALICE_TOKEN, BOB_TOKEN, SQUARE_WALK, Server

SMM = "https://w3id.org/semmap/vocab#"
PLACES = f"PREFIX smm: <{SMM}> SELECT ?id WHERE {{ ?p a smm:Place ; smm:placeId ?id }} ORDER BY ?id"
SESSION = "walked"


@pytest.fixture(scope="module")
def alice(secured_server: Server) -> Iterator[Client]:
    """Alice's client, with her session walked round the square once (4 places)."""
    with Client(secured_server.address, token=ALICE_TOKEN) as c:
        c.create_session("urban", session_id=SESSION)
        for o in SQUARE_WALK[:5]:
            c.localize(SESSION, o.labels, legs=o.legs)
        yield c


def endpoint(server: Server) -> str:
    return f"http://{server.address}/sparql"


def wrapper(server: Server, token: str | None, *, session: str = SESSION) -> SPARQLWrapper:
    w = SPARQLWrapper(endpoint(server))
    w.addParameter("session", session)
    if token:
        w.addCustomHttpHeader("Authorization", f"Bearer {token}")
    return w


def test_sparqlwrapper_select_in_every_results_format(secured_server: Server, alice: Client) -> None:
    w = wrapper(secured_server, ALICE_TOKEN)
    w.setQuery(PLACES)
    w.setReturnFormat(JSON)
    rows = w.query().convert()["results"]["bindings"]  # type: ignore[index]
    assert [int(r["id"]["value"]) for r in rows] == [1, 2, 3, 4]
    w.setReturnFormat(XML)
    xml = w.query().convert()
    assert len(xml.getElementsByTagName("result")) == 4  # type: ignore[union-attr]
    w.setReturnFormat(CSV)
    assert w.query().convert().decode().split() == ["id", "1", "2", "3", "4"]  # type: ignore[union-attr]
    w.setReturnFormat(TSV)
    tsv = w.query().convert().decode().split()  # type: ignore[union-attr]
    assert tsv[0] == "?id" and len(tsv) == 5, tsv


def test_sparqlwrapper_ask_construct_and_post(secured_server: Server, alice: Client) -> None:
    w = wrapper(secured_server, ALICE_TOKEN)
    w.setQuery(f"PREFIX smm: <{SMM}> ASK {{ ?p smm:placeId 4 }}")
    w.setReturnFormat(JSON)
    assert w.query().convert()["boolean"] is True  # type: ignore[index]
    w.setQuery(f"PREFIX smm: <{SMM}> CONSTRUCT {{ ?p a smm:Place }} WHERE {{ ?p a smm:Place }}")
    for fmt in (TURTLE, N3, XML):  # N3: SPARQLWrapper asks for Turtle/N-Triples; XML: RDF/XML
        w.setReturnFormat(fmt)
        g = w.query().convert()
        if isinstance(g, bytes):
            g = Graph().parse(data=g, format="turtle")
        assert len(g) == 4, fmt  # type: ignore[arg-type]
    w.setMethod("POST")
    w.setQuery(PLACES)
    w.setReturnFormat(JSON)
    assert len(w.query().convert()["results"]["bindings"]) == 4  # type: ignore[index]


def test_sparqlwrapper_errors_bad_query_is_400_no_token_is_401(secured_server: Server, alice: Client) -> None:
    w = wrapper(secured_server, ALICE_TOKEN)
    w.setQuery("SELEKT ?x WHERE {}")
    with pytest.raises(QueryBadFormed) as bad:
        w.query()
    assert "not valid SPARQL" in str(bad.value)
    w = wrapper(secured_server, None)
    w.setQuery(PLACES)
    with pytest.raises(Unauthorized):
        w.query()


def test_rdflib_sparqlstore_reads_the_map_with_a_token(secured_server: Server, alice: Client) -> None:
    headers = {"Authorization": f"Bearer {ALICE_TOKEN}"}
    for method in ("GET", "POST"):
        store = SPARQLStore(endpoint(secured_server), method=method, headers=headers, params={"session": SESSION})
        rows = list(store.query(PLACES))
        assert [int(r[0]) for r in rows] == [1, 2, 3, 4], method  # type: ignore[index, arg-type]
        assert store.query(f"PREFIX smm: <{SMM}> ASK {{ ?p smm:visits 2 }}").askAnswer is True
        g = store.query(f"PREFIX smm: <{SMM}> CONSTRUCT {{ ?p smm:visits ?v }} WHERE {{ ?p smm:visits ?v }}").graph
        assert g is not None and len(g) == 4
        assert Literal(2) in set(g.objects())


def test_another_tenants_map_is_invisible(secured_server: Server, alice: Client) -> None:
    # Bob names Alice's session: it is not his, so it is not found.
    w = wrapper(secured_server, BOB_TOKEN)
    w.setQuery(PLACES)
    with pytest.raises(QueryBadFormed) as e:
        w.query()
    assert "not found" in str(e.value)
    # Nor can he reach it with FROM, or by its graph IRI.
    info = alice.get_session(SESSION)
    store = SPARQLStore(
        endpoint(secured_server), headers={"Authorization": f"Bearer {BOB_TOKEN}"}, params={"ontology": "urban"}
    )
    rows = list(store.query(f"SELECT (COUNT(*) AS ?n) FROM <{info.graph_iri}> WHERE {{ ?s a <{SMM}Place> }}"))
    assert int(rows[0][0]) == 0  # type: ignore[index, arg-type]
    req = urllib.request.Request(
        f"http://{secured_server.address}/rdf-graph-store?graph={info.graph_iri}",
        headers={"Authorization": f"Bearer {BOB_TOKEN}"},
    )
    with pytest.raises(urllib.error.HTTPError) as http:
        urllib.request.urlopen(req, timeout=10)
    assert http.value.code == 404


def test_graph_store_get_is_the_exported_map(secured_server: Server, alice: Client) -> None:
    info = alice.get_session(SESSION)
    url = f"http://{secured_server.address}/rdf-graph-store?graph={info.graph_iri}"
    got = {}
    for media, fmt in (("text/turtle", "turtle"), ("application/ld+json", "json-ld"), ("application/rdf+xml", "xml")):
        req = urllib.request.Request(url, headers={"Authorization": f"Bearer {ALICE_TOKEN}", "Accept": media})
        with urllib.request.urlopen(req, timeout=10) as r:
            assert r.headers.get_content_type() == media
            got[fmt] = Graph().parse(data=r.read(), format=fmt)
    exported = Graph().parse(data=alice.export_map(SESSION).content, format="turtle")
    for fmt, g in got.items():
        assert isomorphic(g, exported), f"{fmt}: the graph store's map is ExportMap's"
    assert (URIRef(f"{info.graph_iri}:place:1"), URIRef(f"{SMM}visits"), Literal(2)) in got["turtle"]


def test_watch_sees_each_step_and_ends_on_delete(secured_server: Server, alice: Client) -> None:
    alice.create_session("urban", session_id="watched")
    with alice.watch("watched", min_interval_ms=1) as watch:
        maps = iter(watch)
        assert next(maps).steps == 0
        for i, o in enumerate(SQUARE_WALK[:3]):
            step = alice.localize("watched", o.labels, legs=o.legs)
            m = next(maps)
            assert (m.steps, len(m.places), m.current_place_id) == (i + 1, i + 1, step.place_id)
        alice.delete_session("watched")
        with pytest.raises(SemmapError) as gone:
            next(maps)
        assert gone.value.code == grpc.StatusCode.NOT_FOUND


def test_a_wrong_or_missing_token_is_unauthenticated(secured_server: Server) -> None:
    for token in (None, "not-a-token-0123456789"):
        with Client(secured_server.address, token=token) as c, pytest.raises(SemmapError) as e:
            c.list_ontologies()
        assert e.value.code == grpc.StatusCode.UNAUTHENTICATED


def test_the_console_page_is_served(secured_server: Server, alice: Client) -> None:
    with urllib.request.urlopen(f"http://{secured_server.address}/", timeout=10) as r:
        page = r.read().decode()
    assert "/console/app.js" in page and "/console/yasgui.min.js" in page
    with urllib.request.urlopen(f"http://{secured_server.address}/console/app.js", timeout=10) as r:
        assert r.headers.get_content_type() == "text/javascript"
    # The SPARQL JSON media type is what a notebook's plain HTTP call gets by default.
    req = urllib.request.Request(
        f"{endpoint(secured_server)}?session={SESSION}&query={urllib.parse.quote(PLACES)}",
        headers={"Authorization": f"Bearer {ALICE_TOKEN}"},
    )
    with urllib.request.urlopen(req, timeout=10) as r:
        assert r.headers.get_content_type() == "application/sparql-results+json"
        assert len(json.load(r)["results"]["bindings"]) == 4


def test_tls_with_a_token_and_the_servers_certificate(tls_server: Server) -> None:
    from .conftest import TESTDATA

    cert = (TESTDATA / "server.crt").read_bytes()
    with Client(tls_server.address, token=ALICE_TOKEN, root_certificates=cert) as c:
        assert "urban" in [o.name for o in c.list_ontologies()]
    # The certificate names localhost too: reached by that name.
    port = tls_server.address.rsplit(":", 1)[1]
    with Client(f"localhost:{port}", token=ALICE_TOKEN, root_certificates=cert, server_name="localhost") as c:
        c.create_session("urban", session_id="over-tls")
        assert c.localize("over-tls", ["bakery"]).created
    # Without trusting it, the handshake fails: UNAVAILABLE, not a hang.
    with Client(tls_server.address, token=ALICE_TOKEN, credentials=grpc.ssl_channel_credentials(), timeout=5) as c:
        with pytest.raises(SemmapError) as e:
            c.list_ontologies()
        assert e.value.code == grpc.StatusCode.UNAVAILABLE
    # /sparql is served over the same TLS.
    import ssl

    ctx = ssl.create_default_context(cadata=cert.decode())
    req = urllib.request.Request(
        f"https://{tls_server.address}/sparql?session=over-tls&query={urllib.parse.quote(PLACES)}",
        headers={"Authorization": f"Bearer {ALICE_TOKEN}", "Accept": "text/csv"},
    )
    with urllib.request.urlopen(req, timeout=10, context=ctx) as r:
        assert r.read().decode().split() == ["id", "1"]

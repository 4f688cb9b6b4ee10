"""Every wrapper call of ``semmap_client.Client`` against the real server."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from typing import cast

import grpc
import pytest
from rdflib import Graph, Literal, URIRef

from semmap_client import (
    Client,
    DecisionRule,
    EngineParams,
    Leg,
    LikelihoodModel,
    MapFormat,
    Observation,
    RdfFormat,
    Reasoning,
    RelationKind,
    ResultFormat,
    SemmapError,
    Step,
)
from semmap_client.pb import session_pb2, types_pb2

from .conftest import SQUARE_WALK, walk_square

SMM = "PREFIX smm: <https://w3id.org/semmap/vocab#>\n"

# A small ontology of our own, so loading is tested on data the test controls.
GARDEN_TTL = b"""
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
@prefix owl: <http://www.w3.org/2002/07/owl#> .
@prefix g: <https://example.org/garden#> .
<https://example.org/garden> a owl:Ontology ; owl:versionInfo "0.1" .
g:Plant a owl:Class ; rdfs:label "plant"@en .
g:Tree a owl:Class ; rdfs:subClassOf g:Plant ; rdfs:label "tree"@en .
g:Oak a owl:Class ; rdfs:subClassOf g:Tree ; rdfs:label "oak"@en , "quercia"@it .
g:Pine a owl:Class ; rdfs:subClassOf g:Tree ; rdfs:label "pine"@en .
g:Bench a owl:Class ; rdfs:label "bench"@en .
"""


def test_relation_kinds_mirror_the_generated_enum() -> None:
    generated = {
        name.removeprefix("RELATION_KIND_"): value for name, value in types_pb2.RelationKind.items()
    }
    assert {k.name: k.value for k in RelationKind} == generated


def test_ontologies_are_listed_and_described(client: Client) -> None:
    names = [o.name for o in client.list_ontologies()]
    assert {"indoor", "urban"} <= set(names)
    assert names == sorted(names)
    urban = client.get_ontology("urban")
    assert urban.version >= 1
    assert urban.class_count > 10
    assert urban.graph_iri.startswith("urn:semmap:ontology:urban")
    assert len(urban.content_hash) == 64


def test_load_ontology_versions_relate_and_delete(client: Client) -> None:
    first = client.load_ontology("garden", GARDEN_TTL, file_name="garden.ttl")
    assert (first.name, first.version, first.class_count) == ("garden", 1, 5)
    assert first.version_info == "0.1"
    assert not first.unchanged and first.reasoning is Reasoning.NONE
    # The same graph again, as rdflib writes it in N-Triples, is recognised
    # by its canonical hash: no new version.
    import rdflib

    ntriples = rdflib.Graph().parse(data=GARDEN_TTL, format="turtle").serialize(format="nt", encoding="utf-8")
    again = client.load_ontology("garden", ntriples, format=RdfFormat.N_TRIPLES)
    assert (again.version, again.content_hash, again.unchanged) == (1, first.content_hash, True)
    grown = GARDEN_TTL + b'g:Rose a owl:Class ; rdfs:subClassOf g:Plant ; rdfs:label "rose"@en .\n'
    second = client.load_ontology("garden", grown, format=RdfFormat.TURTLE)
    assert (second.version, second.class_count) == (2, 6)
    assert second.content_hash != first.content_hash
    assert client.get_ontology("garden", version=1).version == 1

    oak_pine = client.relate("garden", "oak", "pine")
    assert oak_pine.relation.kind is RelationKind.SIBLING
    assert oak_pine.a.iri == "https://example.org/garden#Oak"
    oak_plant = client.relate("garden", "quercia", "plant", language="it")
    assert (oak_plant.relation.kind, oak_plant.relation.hops) == (RelationKind.DESCENDANT, 2)

    assert client.delete_ontology("garden") == 2
    with pytest.raises(SemmapError) as err:
        client.get_ontology("garden")
    assert err.value.code is grpc.StatusCode.NOT_FOUND


def test_load_ontology_rejects_broken_turtle(client: Client) -> None:
    with pytest.raises(SemmapError) as err:
        client.load_ontology("broken", b"@prefix ex: <http://e/> .\nex:a ex:b .\n", format=RdfFormat.TURTLE)
    assert err.value.code is grpc.StatusCode.INVALID_ARGUMENT
    assert "line 2" in err.value.message


def test_relate_and_likelihood_follow_the_paper_table(client: Client) -> None:
    r = client.relate("urban", "supermarket", "bakery")
    assert (r.a.label, r.b.label) == ("Supermarket", "Bakery")
    assert r.relation.kind is RelationKind.SIBLING
    assert r.likelihood == 0.25
    same = client.relate("urban", "Chiesa", "church")
    assert same.relation.kind is RelationKind.SAME and same.likelihood == 1.0

    lk = client.likelihood("urban", "supermarket", ["church", "bakery"])
    assert lk.per_class == (0.05, 0.25)
    assert lk.likelihood == 0.25
    assert lk.matched.label == "Bakery"


def test_a_query_with_a_step_s_commit_token_sees_the_step(client: Client, session_id: str) -> None:
    steps = walk_square(client, session_id)
    token = steps[-1].commit_token
    assert token.startswith(f"{session_id}@"), token
    q = "PREFIX smm: <https://w3id.org/semmap/vocab#> SELECT ?n WHERE { ?m smm:steps ?n }"
    rows = client.select(q, sessions=[session_id], commit_tokens=[s.commit_token for s in steps])
    assert [int(r["n"]) for r in rows] == [len(steps)]
    with pytest.raises(SemmapError) as err:
        client.select(q, sessions=[session_id], commit_tokens=["not a token"])
    assert err.value.code is grpc.StatusCode.INVALID_ARGUMENT
    assert "commit_tokens[0]" in err.value.message


def test_resolve_label(client: Client) -> None:
    classes = client.resolve_label("urban", "chemist")
    assert classes and classes[0].label == "Pharmacy"


def test_localize_the_square_walk(client: Client, session_id: str) -> None:
    steps = walk_square(client, session_id)
    assert [s.step for s in steps] == list(range(1, 11))
    assert [s.created for s in steps] == [True, True, True, True, False, False, False, False, False, True]
    assert sum(s.loop_closed for s in steps) == 5
    # Back at the bakery after a lap: recognised, with the posterior mostly on it.
    back = steps[4]
    assert back.place_id == 1 and back.loop_closed
    assert back.top[0].place_id == 1 and back.top[0].posterior > 0.5
    assert sum(h.posterior for h in back.top) + back.new_place_probability == pytest.approx(1.0, abs=1e-6)
    # "Chiesa" is the same class as "church"; "shop" matched the pharmacy as its parent.
    assert steps[5].top[0].matches[0].relation.kind is RelationKind.SAME
    assert steps[6].top[0].matches[0].matched is not None
    assert steps[6].top[0].matches[0].matched.label == "Pharmacy"
    assert math.isclose(steps[1].position.x_m, 100 * math.cos(0.02), rel_tol=1e-9)


def test_displacement_odometry_and_no_motion(client: Client, session_id: str) -> None:
    client.create_session("urban", session_id=session_id)
    first = client.localize(session_id, ["bakery"])
    second = client.localize(session_id, ["church"], displacement=(0.0, 100.0))
    assert (first.created, second.created) == (True, True)
    assert (second.position.x_m, second.position.y_m) == pytest.approx((0.0, 100.0))
    with pytest.raises(ValueError):
        client.localize(session_id, ["church"], legs=[Leg(0, 1)], displacement=(1.0, 1.0))


def test_walk_stream_gives_what_localize_gives(client: Client, session_id: str) -> None:
    expected = walk_square(client, session_id)
    twin = session_id + "-twin"
    client.create_session("urban", session_id=twin, language="en")
    walked = list(client.walk(twin, SQUARE_WALK))
    assert walked == expected


def test_walker_steps_interactively_over_one_stream(client: Client, session_id: str) -> None:
    """A walker decides each next step from the last result, all over a single Walk stream."""
    client.create_session("urban", session_id=session_id)
    expected = walk_square(client, session_id + "-ref")
    with client.walker(session_id) as w:
        got = [w.step(o.labels, legs=o.legs) for o in SQUARE_WALK[:5]]
        assert got[-1].loop_closed  # back at the start: the next leg could depend on this
        got += [w.step(o.labels, legs=o.legs) for o in SQUARE_WALK[5:]]
    assert got == expected
    assert client.get_session(session_id).steps == 10
    with pytest.raises(RuntimeError):
        w.step(["bakery"])


def test_walker_raises_the_servers_error_and_walks_on(client: Client, session_id: str) -> None:
    client.create_session("urban", session_id=session_id)
    with client.walker(session_id) as w:
        assert w.step(["bakery"]).created
        with pytest.raises(SemmapError) as err:
            w.step(["bakrey"], legs=[(0.0, 10.0)])
        # The same stream takes the corrected step.
        assert w.step(["church"], legs=[(0.0, 100.0)]).step == 2
    assert err.value.code is grpc.StatusCode.INVALID_ARGUMENT
    assert client.get_session(session_id).steps == 2


def test_get_map_after_the_walk(client: Client, session_id: str) -> None:
    walk_square(client, session_id)
    m = client.get_map(session_id)
    assert len(m.places) == 5
    assert (m.current_place_id, m.steps) == (5, 10)
    assert sorted(m.place(1).labels) == ["Bakery", "Traffic lights"]
    assert m.place(1).visits == 3
    assert {w.word for w in m.place(1).words} >= {"bakery", "traffic lights", "stoplight", "panetteria"}
    assert sum(p.belief for p in m.places) == pytest.approx(1.0, abs=1e-6)
    assert any(t.from_place_id == 1 and t.to_place_id == 2 and t.count == 2 for t in m.transitions)
    with pytest.raises(KeyError):
        m.place(99)


def test_export_in_every_format_and_import(client: Client, session_id: str) -> None:
    walk_square(client, session_id)
    ttl = client.export_map(session_id)
    assert ttl.media_type == "text/turtle"
    assert len(Graph().parse(data=ttl.content, format="turtle")) > 20
    jsonld = client.export_map(session_id, MapFormat.JSON_LD)
    assert jsonld.media_type == "application/ld+json"
    json.loads(jsonld.content)
    geo = client.export_map(session_id, MapFormat.GEOJSON)
    assert geo.media_type == "application/geo+json"
    points = [f for f in json.loads(geo.content)["features"] if f["geometry"]["type"] == "Point"]
    assert len(points) == 5

    saved = client.import_map(ttl.content, "urban", session_id=session_id + "-saved", start_place_id=1)
    assert saved.place_count == 5
    r = client.localize(saved.id, ["church"], legs=[(0.0, 101.0)])
    assert (r.place_id, r.created, r.loop_closed) == (2, False, True)


def test_sessions_get_list_page_and_delete(client: Client, session_id: str) -> None:
    params = EngineParams(threshold=0.3, top_k=2, semantic=True)
    info = client.create_session("urban", session_id=session_id, params=params, language="it")
    assert (info.id, info.ontology, info.language, info.steps) == (session_id, "urban", "it", 0)
    assert info.params["threshold"] == 0.3 and info.params["top_k"] == 2
    assert info.graph_iri == f"urn:semmap:session:{session_id}"
    others = [client.create_session("urban").id for _ in range(3)]
    assert all(others) and len(set(others)) == 3

    assert client.get_session(session_id).params == info.params
    ids = [s.id for s in client.list_sessions(page_size=2)]  # several pages
    assert ids == sorted(ids)
    assert {session_id, *others} <= set(ids)

    client.delete_session(session_id)
    with pytest.raises(SemmapError) as err:
        client.get_session(session_id)
    assert err.value.code is grpc.StatusCode.NOT_FOUND
    assert session_id not in {s.id for s in client.list_sessions()}


def test_heading_and_belief_params_reach_the_engine(client: Client, session_id: str) -> None:
    params = EngineParams(
        heading_gain=0.25, prune_below=1e-6, heading_sd_rad=0.1, run_sigma_scale=0.5, keep_belief_on_create=True
    )
    info = client.create_session("urban", session_id=session_id, params=params)
    given = {
        "heading_gain": 0.25,
        "prune_below": 1e-6,
        "heading_sd_rad": 0.1,
        "run_sigma_scale": 0.5,
        "keep_belief_on_create": True,
    }
    # params is the server's JSON of the engine struct: exactly these values
    # (floats survive exactly), and they persist with the session.
    assert {k: info.params[k] for k in given} == given
    assert client.get_session(session_id).params == info.params


# Every EngineParams field set to a valid value other than its default, and
# the server's JSON of the engine struct it must produce (the likelihood
# fields nest under "likelihoods", parent_child is the hop model's decay).
EVERY_FIELD = EngineParams(
    semantic=False,
    sigma0_m=2.5,
    sigma_per_m=0.2,
    gate_sigmas=2.5,
    threshold=0.4,
    rule=DecisionRule.EXISTING_MASS,
    likelihood_model=LikelihoodModel.HOP_DECAY,
    same=0.9,
    parent_child=0.6,
    sibling=0.3,
    unrelated=0.04,
    new_place_likelihood=0.03,
    top_k=3,
    heading_gain=0.25,
    prune_below=1e-6,
    heading_sd_rad=0.1,
    run_sigma_scale=0.5,
    keep_belief_on_create=True,
    new_place_sigmas=2.0,
    map_optimisation=True,
    heading_drift_sd_rad=0.03,
    length_sd=0.05,
)
EVERY_FIELD_JSON = {
    "semantic": False,
    "sigma0_m": 2.5,
    "sigma_per_m": 0.2,
    "gate_sigmas": 2.5,
    "threshold": 0.4,
    "rule": "existing_mass",
    "likelihoods": {"model": "hop_decay", "same": 0.9, "decay": 0.6, "sibling": 0.3, "unrelated": 0.04},
    "new_place_likelihood": 0.03,
    "top_k": 3,
    "heading_gain": 0.25,
    "prune_below": 1e-6,
    "heading_sd_rad": 0.1,
    "run_sigma_scale": 0.5,
    "keep_belief_on_create": True,
    "new_place_sigmas": 2.0,
    "map_optimisation": True,
    "heading_drift_sd_rad": 0.03,
    "length_sd": 0.05,
}


def test_every_engine_field_is_settable(client: Client, session_id: str) -> None:
    # EVERY_FIELD must give every proto field (a field added to the proto
    # fails here until it is given a value above and its JSON checked).
    default = EngineParams()
    unset = [
        f.name
        for f in session_pb2.EngineParams.DESCRIPTOR.fields
        if getattr(EVERY_FIELD, f.name) == getattr(default, f.name)
    ]
    assert not unset, f"EVERY_FIELD leaves {unset} at the default"
    info = client.create_session("urban", session_id=session_id, params=EVERY_FIELD)
    # Equality of the whole document: no field was dropped on the way, and
    # the engine has no field the API cannot set.
    assert info.params == EVERY_FIELD_JSON


@pytest.mark.parametrize(
    ("name", "value"),
    [("heading_gain", 1.5), ("heading_gain", -0.1), ("prune_below", 0.1), ("heading_sd_rad", 4.0), ("run_sigma_scale", 11.0),
     ("new_place_sigmas", 0.0), ("new_place_sigmas", 10.5)],
)
def test_out_of_range_engine_params_are_invalid_and_named(client: Client, name: str, value: float) -> None:
    with pytest.raises(SemmapError) as err:
        client.create_session("urban", params=EngineParams(**{name: value}))  # type: ignore[arg-type]
    assert err.value.code is grpc.StatusCode.INVALID_ARGUMENT
    assert name in err.value.message, err.value.message


def test_query_select_ask_construct(client: Client, session_id: str) -> None:
    walk_square(client, session_id)
    rows = client.query(
        SMM + "SELECT ?id ?label WHERE { ?p a smm:Place ; smm:placeId ?id . OPTIONAL { ?p smm:label ?label } } ORDER BY ?id",
        sessions=[session_id],
    )
    assert isinstance(rows, list)
    assert [r["id"] for r in rows] == [Literal(i) for i in range(1, 6)]
    assert all("label" not in r for r in rows)  # unbound variables are left out

    health = client.select(
        SMM
        + """PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>
        PREFIX urban: <https://w3id.org/semmap/ontology/urban#>
        SELECT DISTINCT ?id WHERE { ?p a smm:Place ; smm:placeId ?id ; a ?c . ?c rdfs:subClassOf* urban:HealthFacility }""",
        sessions=[session_id],
        ontologies=["urban"],
    )
    assert [cast(Literal, r["id"]).toPython() for r in health] == [3]

    assert client.query("ASK { ?s ?p ?o }", sessions=[session_id]) is True
    assert client.ask("ASK { <urn:a> <urn:b> <urn:c> }", sessions=[session_id]) is False

    g = client.construct(SMM + "CONSTRUCT { ?p smm:x ?x } WHERE { ?p smm:x ?x }", sessions=[session_id])
    assert len(g) == 5
    assert (URIRef(f"urn:semmap:session:{session_id}:place:1"), URIRef("https://w3id.org/semmap/vocab#x"), None) in g
    with pytest.raises(TypeError):
        client.ask(SMM + "SELECT ?p WHERE { ?p a smm:Place }", sessions=[session_id])


def test_query_raw_formats_and_isolation(client: Client, session_id: str) -> None:
    walk_square(client, session_id, SQUARE_WALK[:3])
    other = session_id + "-other"
    walk_square(client, other, SQUARE_WALK[:2])
    tsv = client.query_raw(SMM + "SELECT ?id WHERE { ?s smm:sessionId ?id }", sessions=[other], format=ResultFormat.TSV)
    assert tsv.media_type.startswith("text/tab-separated-values")
    assert tsv.text() == f'?id\n"{other}"\n'
    csv = client.query_raw(SMM + "SELECT ?p WHERE { ?p a smm:Place }", sessions=[session_id], format=ResultFormat.CSV)
    assert csv.row_count == 3
    nt = client.query_raw(
        SMM + "CONSTRUCT { ?p smm:x ?x } WHERE { ?p smm:x ?x }", sessions=[session_id], format=ResultFormat.N_TRIPLES
    )
    assert nt.row_count == 3 and nt.text().count(" .\n") == 3


# -- errors ---------------------------------------------------------------------


def test_unknown_session_is_not_found(client: Client) -> None:
    for call in (
        lambda: client.localize("ghost", ["bakery"]),
        lambda: client.get_map("ghost"),
        lambda: client.export_map("ghost"),
        lambda: client.get_session("ghost"),
        lambda: client.query("ASK {}", sessions=["ghost"]),
    ):
        with pytest.raises(SemmapError) as err:
            call()
        assert err.value.code is grpc.StatusCode.NOT_FOUND
        assert "ghost" in err.value.message


def test_unknown_label_is_invalid_with_suggestions(client: Client, session_id: str) -> None:
    client.create_session("urban", session_id=session_id)
    with pytest.raises(SemmapError) as err:
        client.localize(session_id, ["bakrey"])
    assert err.value.code is grpc.StatusCode.INVALID_ARGUMENT
    assert 'did you mean "Bakery"' in err.value.message
    assert err.value.method == "Localize"
    assert "INVALID_ARGUMENT" in str(err.value)
    with pytest.raises(SemmapError) as err:
        client.relate("urban", "bakrey", "church")
    assert err.value.code is grpc.StatusCode.INVALID_ARGUMENT
    assert client.get_session(session_id).steps == 0  # the rejected step changed nothing


def test_unknown_label_mid_walk_is_answered_and_the_walk_goes_on(client: Client, session_id: str) -> None:
    client.create_session("urban", session_id=session_id)
    expected = walk_square(client, session_id + "-ref")
    typo = Observation(labels=("bakrey",), legs=(Leg(0, 10),))
    steps = [*SQUARE_WALK[:3], typo, *SQUARE_WALK[3:]]
    got = list(client.walk(session_id, steps))
    refused = got[3]
    assert isinstance(refused, SemmapError)
    assert refused.code is grpc.StatusCode.INVALID_ARGUMENT
    assert "bakrey" in refused.message and refused.method == "Walk"
    # The refused step changed nothing: the rest is the walk without it.
    assert got[:3] + got[4:] == expected
    assert client.get_session(session_id).steps == len(SQUARE_WALK)


def test_bad_sparql_is_invalid_and_updates_are_refused(client: Client, session_id: str) -> None:
    client.create_session("urban", session_id=session_id)
    with pytest.raises(SemmapError) as err:
        client.query("SELECT * WHERE { ?s ?p ?o }")
    assert err.value.code is grpc.StatusCode.INVALID_ARGUMENT
    assert "name at least one" in err.value.message
    with pytest.raises(SemmapError) as err:
        client.query("SELEKT * WHERE {}", sessions=[session_id])
    assert err.value.code is grpc.StatusCode.INVALID_ARGUMENT
    assert "SPARQL" in err.value.message
    with pytest.raises(SemmapError) as err:
        client.query("INSERT DATA { <urn:a> <urn:b> <urn:c> }", sessions=[session_id])
    assert err.value.code is grpc.StatusCode.FAILED_PRECONDITION
    assert client.ask("ASK { <urn:a> <urn:b> <urn:c> }", sessions=[session_id]) is False


def test_bad_parameters_and_unknown_ontology(client: Client) -> None:
    with pytest.raises(SemmapError) as err:
        client.create_session("urban", params=EngineParams(threshold=1.5))
    assert err.value.code is grpc.StatusCode.INVALID_ARGUMENT and "threshold" in err.value.message
    with pytest.raises(SemmapError) as err:
        client.create_session("mars")
    assert err.value.code is grpc.StatusCode.NOT_FOUND


def test_unreachable_server_raises_unavailable() -> None:
    # Port 9 (discard) on loopback: nothing listens there in the test environment.
    with Client("127.0.0.1:9", timeout=2.0) as c:
        with pytest.raises(SemmapError) as err:
            c.list_ontologies()
    assert err.value.code in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED)


def test_map_optimisation_moves_places_and_the_stored_map_follows(client: Client, session_id: str) -> None:
    # A 100 m square walked twice whose dead-reckoned heading drifts 4 degrees
    # further anticlockwise on every leg; each corner says what it is.
    corners = ["bakery", "church", "pharmacy", "supermarket"]
    params = EngineParams(map_optimisation=True, gate_sigmas=4.0)
    client.create_session("urban", session_id=session_id, params=params, language="en")
    steps = []
    for k in range(9):
        heading = (k - 1) * math.pi / 2 + math.radians(4.0) * k
        legs = [Leg(heading, 100.0)] if k else []
        steps.append(client.localize(session_id, [corners[k % 4]], legs=legs))
    assert [s.created for s in steps[:5]] == [True, True, True, True, False]
    closing = steps[4]
    assert closing.place_id == 1 and closing.loop_closed
    assert closing.closure is not None and closing.closure.accepted and closing.closure.delta_chi2 > 0
    assert closing.moved and all(place_id > 1 for place_id, _ in closing.moved)
    # Steps that optimised nothing say so.
    assert steps[1].closure is None and steps[1].moved == ()
    # The stored map holds the positions the answers said last.
    said = {}
    for s in steps:
        said.update(dict(s.moved))
    stored = client.get_map(session_id)
    for place_id, at in said.items():
        p = stored.place(place_id)
        assert (p.position.x_m, p.position.y_m) == (at.x_m, at.y_m)


def test_a_reported_odometry_accuracy_sets_the_motion_spread(client: Client, session_id: str) -> None:
    # Back to the bakery, dead reckoning 20 m short. The session's fixed
    # slope (sigma = 3 + 0.1 * 80 = 11 m) recognises it; a walker reporting a
    # tight odometry (1 mrad, 0.5 m: sigma about 3.2 m) puts it beyond the
    # 3-sigma gate, so a new place is laid down.
    def walk(sid: str, sd: tuple[float, float] | None) -> list:
        client.create_session("urban", session_id=sid, language="en")
        kw = {} if sd is None else {"heading_sd_rad": sd[0], "distance_sd_m": sd[1]}
        return [
            client.localize(sid, ["bakery"]),
            client.localize(sid, ["church"], legs=[Leg(0.0, 100.0, **kw)]),
            client.localize(sid, ["bakery"], legs=[Leg(math.pi, 80.0, **kw)]),
        ]

    fixed = walk(session_id, None)
    assert not fixed[2].created and fixed[2].place_id == 1
    tight = walk(session_id + "-tight", (0.001, 0.5))
    assert tight[2].created and tight[2].place_id == 3 and tight[2].top == ()
    with pytest.raises(SemmapError) as bad:
        client.localize(session_id, ["bakery"], legs=[Leg(0.0, 10.0, heading_sd_rad=-0.1)])
    assert bad.value.code is grpc.StatusCode.INVALID_ARGUMENT
    assert "legs[0].heading_sd_rad = -0.1" in str(bad.value)
    assert client.get_session(session_id).steps == 3


def test_migrate_session_rebinds_by_iri_or_names_what_is_missing(client: Client) -> None:
    orchard = GARDEN_TTL.replace(b"garden", b"orchard")
    client.load_ontology("orchard", orchard, format=RdfFormat.TURTLE)
    s = client.create_session("orchard", session_id="orchard-walk")
    client.localize(s.id, ["oak"])
    client.localize(s.id, ["bench"], displacement=(50.0, 0.0))
    # A new version with a class that sorts first: every class id changes.
    grown = orchard + b'g:Apple a owl:Class ; rdfs:subClassOf g:Tree ; rdfs:label "apple"@en .\n'
    assert client.load_ontology("orchard", grown, format=RdfFormat.TURTLE).version == 2
    moved = client.migrate_session(s.id)
    assert (moved.ontology_version, moved.place_count, moved.steps) == (2, 2, 2)
    back = client.localize(s.id, ["oak"], displacement=(-50.0, 0.0))
    assert not back.created and back.place_id == 1
    # Without the bench: refused, naming it, and the session stays on 2.
    shrunk = grown.replace(b'g:Bench a owl:Class ; rdfs:label "bench"@en .\n', b"")
    assert client.load_ontology("orchard", shrunk, format=RdfFormat.TURTLE).version == 3
    with pytest.raises(SemmapError) as err:
        client.migrate_session(s.id, 3)
    assert err.value.code == grpc.StatusCode.FAILED_PRECONDITION
    assert "https://example.org/orchard#Bench" in err.value.message
    assert client.get_session(s.id).ontology_version == 2
    client.delete_session(s.id)


SHARED_TTL = b"""@prefix b: <https://example.org/building#> .
@prefix rec: <https://example.org/rec#> .
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
@prefix owl: <http://www.w3.org/2002/07/owl#> .
b:Location a owl:Class ; rdfs:label "location"@en .
b:Room rdfs:subClassOf b:Location ; rdfs:label "room"@en .
b:Zone1 rdfs:subClassOf b:Location ; rdfs:label "zone"@en .
b:Zone2 rdfs:subClassOf b:Location ; rdfs:label "zone"@en .
rec:Space a owl:Class ; rdfs:label "space"@en .
rec:Room rdfs:subClassOf rec:Space ; rdfs:label "room"@en .
"""


def test_a_word_of_several_namespaces_is_the_preferred_ones_or_refused(client: Client) -> None:
    own = client.load_ontology("shared-own", SHARED_TTL, format=RdfFormat.TURTLE)
    assert own.preferred_namespaces == ("https://example.org/building#",)
    room = client.resolve_label("shared-own", "room")
    assert (room[0].iri, room.ambiguous) == ("https://example.org/building#Room", 0)
    assert client.relate("shared-own", "room", "location").relation.kind == RelationKind.CHILD
    zone = client.resolve_label("shared-own", "zone")
    assert (len(zone), zone.ambiguous) == (2, 2)
    with pytest.raises(SemmapError) as err:
        client.relate("shared-own", "zone", "location")
    assert err.value.code == grpc.StatusCode.FAILED_PRECONDITION
    assert "https://example.org/building#Zone1" in err.value.message
    rec = client.load_ontology(
        "shared-rec", SHARED_TTL, format=RdfFormat.TURTLE, preferred_namespaces=["https://example.org/rec#"]
    )
    assert rec.preferred_namespaces == ("https://example.org/rec#",)
    assert client.resolve_label("shared-rec", "room")[0].iri == "https://example.org/rec#Room"
    assert client.relate("shared-rec", "room", "space").relation.kind == RelationKind.CHILD
    client.delete_ontology("shared-own")
    client.delete_ontology("shared-rec")

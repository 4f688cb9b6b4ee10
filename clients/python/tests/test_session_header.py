"""The session header (``SESSION_HEADER``) as the clients send it to a real server.

A router keeps a session on one localizer by hashing ``semmap-session-id``
(``docs/haproxy.cfg``), so every call about one session must carry it, with
that session's id, and calls about no single session must not. A recording
interceptor on the channel sees each call's metadata as it goes to the wire
(inside the client's own token interceptor, so the token is seen too).
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

import grpc
import grpc.aio
import pytest

from semmap_client import SESSION_HEADER, Client, SemmapError
from semmap_client.aio import AsyncClient

from .conftest import ALICE_TOKEN, SQUARE_WALK, Server

GARDEN_TTL = b"""
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
@prefix owl: <http://www.w3.org/2002/07/owl#> .
@prefix g: <https://example.org/garden#> .
g:Plant a owl:Class ; rdfs:label "plant"@en .
"""
SMM = "PREFIX smm: <https://w3id.org/semmap/vocab#>\n"
STEPS = SQUARE_WALK[:2]

Call = tuple[str, dict[str, str]]
"""One call as sent: the method's name (``GetMap``) and its metadata."""


def _call(details: grpc.ClientCallDetails) -> Call:
    name = details.method.decode() if isinstance(details.method, bytes) else details.method
    metadata = {k: v.decode() if isinstance(v, bytes) else v for k, v in details.metadata or ()}
    return name.rsplit("/", 1)[-1], metadata


class Recorder(
    grpc.UnaryUnaryClientInterceptor,
    grpc.UnaryStreamClientInterceptor,
    grpc.StreamUnaryClientInterceptor,
    grpc.StreamStreamClientInterceptor,
):
    """Records the method and metadata of every call of a (sync) channel."""

    def __init__(self) -> None:
        self.calls: list[Call] = []

    def intercept_unary_unary(self, cont: Any, details: grpc.ClientCallDetails, request: Any) -> Any:
        self.calls.append(_call(details))
        return cont(details, request)

    def intercept_unary_stream(self, cont: Any, details: grpc.ClientCallDetails, request: Any) -> Any:
        self.calls.append(_call(details))
        return cont(details, request)

    def intercept_stream_unary(self, cont: Any, details: grpc.ClientCallDetails, requests: Any) -> Any:
        self.calls.append(_call(details))
        return cont(details, requests)

    def intercept_stream_stream(self, cont: Any, details: grpc.ClientCallDetails, requests: Any) -> Any:
        self.calls.append(_call(details))
        return cont(details, requests)


class _AsyncUnaryUnary(grpc.aio.UnaryUnaryClientInterceptor):
    def __init__(self, calls: list[Call]) -> None:
        self.calls = calls

    async def intercept_unary_unary(self, cont: Any, details: Any, request: Any) -> Any:
        self.calls.append(_call(details))
        return await cont(details, request)


class _AsyncUnaryStream(grpc.aio.UnaryStreamClientInterceptor):
    def __init__(self, calls: list[Call]) -> None:
        self.calls = calls

    async def intercept_unary_stream(self, cont: Any, details: Any, request: Any) -> Any:
        self.calls.append(_call(details))
        return await cont(details, request)


class _AsyncStreamStream(grpc.aio.StreamStreamClientInterceptor):
    def __init__(self, calls: list[Call]) -> None:
        self.calls = calls

    async def intercept_stream_stream(self, cont: Any, details: Any, requests: Any) -> Any:
        self.calls.append(_call(details))
        return await cont(details, requests)


def async_recorders(calls: list[Call]) -> list[grpc.aio.ClientInterceptor]:
    """Interceptors recording every call of a ``grpc.aio`` channel into ``calls``.

    One per kind of call: grpc.aio files an interceptor under the first kind
    it implements only. (semmap has no client-streaming call.)
    """
    return [_AsyncUnaryUnary(calls), _AsyncUnaryStream(calls), _AsyncStreamStream(calls)]


class Expect:
    """Checks the calls recorded since the last check: their methods, and the header each carried."""

    def __init__(self, calls: list[Call], token: str | None) -> None:
        self._calls = calls
        self._seen = 0
        self._token = token
        self.checked: set[str] = set()

    def __call__(self, method: str, session: str | None) -> None:
        """Every new call was ``method``, with ``SESSION_HEADER`` = ``session`` (None: without one)."""
        new = self._calls[self._seen :]
        self._seen = len(self._calls)
        assert new and {m for m, _ in new} == {method}, f"expected {method} calls, got {[m for m, _ in new]}"
        for _, metadata in new:
            assert metadata.get(SESSION_HEADER) == session, f"{method}: {metadata}"
            # The token interceptor still adds its header beside it.
            bearer = f"Bearer {self._token}" if self._token else None
            assert metadata.get("authorization") == bearer, f"{method}: {metadata}"
        self.checked.add(method)


# Every call about one session, then the calls about none.
SESSION_CALLS = {
    "CreateSession", "GetSession", "MigrateSession", "DeleteSession", "Localize", "Walk",
    "GetMap", "WatchSession", "ExportMap", "ImportMap",
}
OTHER_CALLS = {
    "ListOntologies", "GetOntology", "LoadOntology", "DeleteOntology", "ResolveLabel",
    "Relate", "Likelihood", "ListSessions", "Query",
}


@pytest.fixture(params=["plain", "token"])
def target(request: pytest.FixtureRequest, server: Server, secured_server: Server) -> tuple[Server, str | None]:
    """The plain server without a token, and the secured one with alice's."""
    return (server, None) if request.param == "plain" else (secured_server, ALICE_TOKEN)


def admin(token: str | None, call: Callable[[], object]) -> None:
    """Make an admin-only call: alice (the token) is no admin, so it is refused her, after it was sent as any call."""
    try:
        call()
    except SemmapError as e:
        assert token and e.code is grpc.StatusCode.PERMISSION_DENIED, e


def _sync_client(address: str, token: str | None) -> tuple[Client, Recorder]:
    recorder = Recorder()
    channel = grpc.intercept_channel(grpc.insecure_channel(address), recorder)
    return Client(address, channel=channel, token=token), recorder


def test_every_call_about_a_session_names_it_and_no_other_does(
    target: tuple[Server, str | None], session_id: str
) -> None:
    server, token = target
    sid, copy = session_id, session_id + "-copy"
    c, recorder = _sync_client(server.address, token)
    with c:
        expect = Expect(recorder.calls, token)
        c.create_session("urban", session_id=sid, language="en")
        expect("CreateSession", sid)
        c.get_session(sid)
        expect("GetSession", sid)
        c.localize(sid, ["bakery"])
        expect("Localize", sid)
        assert all(isinstance(r, SemmapError) or r.step for r in c.walk(sid, STEPS))
        expect("Walk", sid)
        with c.walker(sid) as w:
            w.step(["church"], legs=[(0.0, 100.0)])
        expect("Walk", sid)
        c.get_map(sid)
        expect("GetMap", sid)
        with c.watch(sid) as watch:
            assert next(iter(watch)).steps > 0
        expect("WatchSession", sid)
        ttl = c.export_map(sid)
        expect("ExportMap", sid)
        c.import_map(ttl.content, "urban", session_id=copy)
        expect("ImportMap", copy)
        c.migrate_session(sid)
        expect("MigrateSession", sid)
        c.delete_session(copy)
        expect("DeleteSession", copy)
        # A session id the server makes up is not known yet: no header.
        made = c.create_session("urban")
        expect("CreateSession", None)
        c.import_map(ttl.content, "urban")
        expect("ImportMap", None)
        c.delete_session(made.id)
        expect("DeleteSession", made.id)

        c.list_ontologies()
        expect("ListOntologies", None)
        c.get_ontology("urban")
        expect("GetOntology", None)
        garden = f"garden-{sid}"
        admin(token, lambda: c.load_ontology(garden, GARDEN_TTL, file_name="garden.ttl"))
        expect("LoadOntology", None)
        c.resolve_label("urban", "bakery")
        expect("ResolveLabel", None)
        c.relate("urban", "bakery", "shop")
        expect("Relate", None)
        c.likelihood("urban", "bakery", ["shop"])
        expect("Likelihood", None)
        admin(token, lambda: c.delete_ontology(garden))
        expect("DeleteOntology", None)
        assert sid in [s.id for s in c.list_sessions()]
        expect("ListSessions", None)
        # A query about this one session still goes round robin: Query names none.
        assert c.select(SMM + "SELECT ?p WHERE { ?p a smm:Place }", sessions=[sid])
        expect("Query", None)
        assert expect.checked == SESSION_CALLS | OTHER_CALLS


@pytest.mark.parametrize("bad", ["café", "tab\there", "line\nbreak", "del\x7f"])
def test_an_id_that_is_no_header_value_is_sent_without_one_and_refused_by_the_server(
    server: Server, bad: str
) -> None:
    c, recorder = _sync_client(server.address, None)
    with c:
        expect = Expect(recorder.calls, None)
        # grpcio would refuse such a header itself; without it the server's
        # own message names the id.
        calls: list[tuple[Callable[[], object], str]] = [
            (lambda: c.create_session("urban", session_id=bad), "CreateSession"),
            (lambda: c.get_session(bad), "GetSession"),
            (lambda: c.localize(bad, ["bakery"]), "Localize"),
        ]
        for call, method in calls:
            with pytest.raises(SemmapError) as e:
                call()
            assert e.value.code is grpc.StatusCode.INVALID_ARGUMENT, e.value
            assert "session_id" in e.value.message, e.value.message
            expect(method, None)


def test_the_async_client_names_the_session_as_the_sync_one(
    target: tuple[Server, str | None], session_id: str
) -> None:
    server, token = target
    sid, copy = session_id, session_id + "-copy"
    calls: list[Call] = []

    async def main() -> set[str]:
        channel = grpc.aio.insecure_channel(server.address, interceptors=async_recorders(calls))
        async with AsyncClient(server.address, channel=channel, token=token) as c:
            expect = Expect(calls, token)
            await c.create_session("urban", session_id=sid, language="en")
            expect("CreateSession", sid)
            await c.get_session(sid)
            expect("GetSession", sid)
            await c.localize(sid, ["bakery"])
            expect("Localize", sid)
            assert len([r async for r in c.walk(sid, STEPS)]) == len(STEPS)
            expect("Walk", sid)
            async with c.walker(sid) as w:
                await w.step(["church"], legs=[(0.0, 100.0)])
            expect("Walk", sid)
            await c.get_map(sid)
            expect("GetMap", sid)
            async with c.watch(sid) as watch:
                async for m in watch:
                    assert m.steps > 0
                    break
            expect("WatchSession", sid)
            ttl = await c.export_map(sid)
            expect("ExportMap", sid)
            await c.import_map(ttl.content, "urban", session_id=copy)
            expect("ImportMap", copy)
            await c.migrate_session(sid)
            expect("MigrateSession", sid)
            await c.delete_session(copy)
            expect("DeleteSession", copy)
            made = await c.create_session("urban")
            expect("CreateSession", None)
            await c.import_map(ttl.content, "urban")
            expect("ImportMap", None)
            await c.delete_session(made.id)
            expect("DeleteSession", made.id)

            others: list[tuple[Callable[[], Any], str]] = [
                (lambda: c.list_ontologies(), "ListOntologies"),
                (lambda: c.get_ontology("urban"), "GetOntology"),
                (lambda: c.load_ontology(f"garden-{sid}", GARDEN_TTL, file_name="garden.ttl"), "LoadOntology"),
                (lambda: c.resolve_label("urban", "bakery"), "ResolveLabel"),
                (lambda: c.relate("urban", "bakery", "shop"), "Relate"),
                (lambda: c.likelihood("urban", "bakery", ["shop"]), "Likelihood"),
                (lambda: c.delete_ontology(f"garden-{sid}"), "DeleteOntology"),
                (lambda: c.select(SMM + "SELECT ?p WHERE { ?p a smm:Place }", sessions=[sid]), "Query"),
            ]
            for call, method in others:
                try:
                    await call()
                except SemmapError as e:
                    # alice is no admin: an ontology is refused her, after it was sent as any call.
                    assert token and e.code is grpc.StatusCode.PERMISSION_DENIED, e
                expect(method, None)
            assert sid in [s.id async for s in c.list_sessions()]
            expect("ListSessions", None)
            # And an id that is no header value goes without one, refused by the server.
            with pytest.raises(SemmapError) as refused:
                await c.get_session("café")
            assert refused.value.code is grpc.StatusCode.INVALID_ARGUMENT and "session_id" in refused.value.message
            expect("GetSession", None)
            return expect.checked

    assert asyncio.run(main()) == SESSION_CALLS | OTHER_CALLS

"""An asyncio client for the semmap gRPC service, on ``grpc.aio``.

``AsyncClient`` has the surface of ``semmap_client.Client`` with every call
a coroutine (``await c.localize(...)``), the streams as async iterators
(``list_sessions``, ``walk``, ``watch``) and ``AsyncWalker`` for an
interactive walk over one stream. Results are the same dataclasses
(``semmap_client.models``) and failures the same ``SemmapError``:

>>> import asyncio
>>> from semmap_client.aio import AsyncClient
>>> async def main() -> None:                      # doctest: +SKIP
...     async with AsyncClient("127.0.0.1:50051") as c:
...         s = await c.create_session("urban")
...         step = await c.localize(s.id, ["bakery"])
>>> asyncio.run(main())                            # doctest: +SKIP

A ``grpc.aio`` channel belongs to the event loop it was created on: create
the client inside the loop that uses it.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterable, AsyncIterator, Awaitable, Callable, Iterable, Sequence
from types import TracebackType
from typing import Any, TypeVar

import grpc
import grpc.aio
from rdflib import Graph

from . import _requests as rq
from .client import QueryAnswer, Row, _answer, _boolean, _graph, _rows, _walk_result
from .errors import SemmapError
from .models import (
    EngineParams,
    ExportedMap,
    GeoOrigin,
    Leg,
    LikelihoodResult,
    Map,
    MapFormat,
    Observation,
    OntologyClass,
    ResolvedClasses,
    OntologyInfo,
    RawResult,
    RdfFormat,
    Reasoning,
    Relatedness,
    ResultFormat,
    SessionInfo,
    Step,
    pb_enum,
)
from .pb import (
    ontology_pb2,
    ontology_pb2_grpc,
    query_pb2,
    query_pb2_grpc,
    session_pb2,
    session_pb2_grpc,
)

T = TypeVar("T")
Metadata = rq.Metadata


class AsyncWalker:
    """One open Walk stream: each ``await step()`` sends a request and returns its response.

    The caller decides each step from the previous result while the walk
    stays on one stream. Use as an async context manager so the stream is
    closed when the walk ends.
    """

    def __init__(self, call: Any, session_id: str) -> None:
        self._call = call
        self._session_id = session_id
        self._closed = False

    async def step(
        self,
        labels: Sequence[str],
        *,
        legs: Sequence[Leg | tuple[float, float]] | None = None,
        displacement: tuple[float, float] | None = None,
    ) -> Step:
        """Send one step (as ``AsyncClient.localize``) and wait for where the walker is.

        A step the server refuses raises ``SemmapError`` as ``localize``
        would; it changed nothing and the walk stays open for the next step.
        """
        if self._closed:
            raise RuntimeError("this walk is closed")
        request = rq.walk_step(self._session_id, labels, legs, displacement)
        try:
            await self._call.write(request)
            response = await self._call.read()
        except grpc.RpcError as err:
            self._closed = True
            raise SemmapError.from_rpc_error(err, "Walk") from None
        if response is grpc.aio.EOF:
            self._closed = True
            raise SemmapError(grpc.StatusCode.UNKNOWN, "the walk stream ended early", "Walk")
        result = _walk_result(response)
        # A refused step is raised here, and the walk stays open for the next.
        if isinstance(result, SemmapError):
            raise result
        return result

    async def close(self) -> None:
        """Half-close the stream and wait for the server to finish it."""
        if self._closed:
            return
        self._closed = True
        try:
            await self._call.done_writing()
            while await self._call.read() is not grpc.aio.EOF:
                pass
        except grpc.RpcError as err:
            raise SemmapError.from_rpc_error(err, "Walk") from None

    async def __aenter__(self) -> AsyncWalker:
        return self

    async def __aexit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc is None:
            await self.close()
        else:
            # Leave the error as it is; cancel the call instead of draining it.
            self._closed = True
            self._call.cancel()


class AsyncMapWatch:
    """The maps of a watched session (``AsyncClient.watch``): ``async for`` each ``Map`` as it comes.

    Iteration ends when ``cancel()`` is called or the server shuts down; it
    raises ``SemmapError`` (NOT_FOUND) once the session is deleted. Use as an
    async context manager so the stream is cancelled when the block ends.
    """

    def __init__(self, call: Any) -> None:
        self._call = call
        self._cancelled = False

    async def __aiter__(self) -> AsyncIterator[Map]:
        try:
            async for response in self._call:
                if response.HasField("map"):
                    yield Map.from_pb(response.map)
        except asyncio.CancelledError:
            # grpc.aio ends a locally cancelled call so; a cancellation of
            # the task itself (not ours) goes on up.
            if self._cancelled:
                return
            raise
        except grpc.RpcError as err:
            if isinstance(err, grpc.aio.AioRpcError) and err.code() == grpc.StatusCode.CANCELLED:
                return
            raise SemmapError.from_rpc_error(err, "WatchSession") from None

    def cancel(self) -> None:
        """End the watch (a pending iteration returns)."""
        self._cancelled = True
        self._call.cancel()

    async def __aenter__(self) -> AsyncMapWatch:
        return self

    async def __aexit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.cancel()


class AsyncClient:
    """A connection to ``semmap serve`` for asyncio programs.

    The options are ``Client``'s: ``target`` is ``host:port``; ``token``
    the API token of a server started with ``--tokens-file`` (sent as
    ``authorization: Bearer`` on every call); ``root_certificates`` (PEM
    bytes to trust) or ``credentials`` for TLS, ``server_name`` when the
    certificate names another host than ``target``'s; ``timeout`` (seconds)
    for every call but the streams that last as long as the walk or watch.
    ``channel`` takes a ready ``grpc.aio.Channel`` instead. Every call about
    one session carries its id in the ``semmap-session-id`` header
    (``SESSION_HEADER``), as ``Client``'s do. Use as an async context
    manager, or ``await close()``.
    """

    def __init__(
        self,
        target: str,
        *,
        token: str | None = None,
        root_certificates: bytes | None = None,
        server_name: str | None = None,
        credentials: grpc.ChannelCredentials | None = None,
        timeout: float | None = 30.0,
        channel: grpc.aio.Channel | None = None,
    ) -> None:
        if root_certificates is not None:
            if credentials is not None:
                raise ValueError("give root_certificates or credentials, not both")
            credentials = grpc.ssl_channel_credentials(root_certificates=root_certificates)
        if channel is None:
            options = [("grpc.ssl_target_name_override", server_name)] if server_name else []
            channel = (
                grpc.aio.secure_channel(target, credentials, options=options)
                if credentials is not None
                else grpc.aio.insecure_channel(target)
            )
        self._channel = channel
        self._timeout = timeout
        # The token goes with every call as metadata (grpc.aio's interceptors
        # would do the same with more machinery).
        self._token: Metadata = (("authorization", f"Bearer {token}"),) if token else ()
        # grpcio-tools generates untyped *_grpc.py; the message types are typed (.pyi).
        self._sessions = session_pb2_grpc.SessionServiceStub(channel)  # type: ignore[no-untyped-call]
        self._ontologies = ontology_pb2_grpc.OntologyServiceStub(channel)  # type: ignore[no-untyped-call]
        self._query = query_pb2_grpc.QueryServiceStub(channel)  # type: ignore[no-untyped-call]

    # -- lifecycle -----------------------------------------------------------

    async def close(self) -> None:
        """Close the channel; calls after this fail."""
        await self._channel.close()

    async def __aenter__(self) -> AsyncClient:
        return self

    async def __aexit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        await self.close()

    async def wait_ready(self, timeout: float = 10.0) -> None:
        """Wait until the channel is connected (``SemmapError(UNAVAILABLE)`` after ``timeout``)."""
        try:
            await asyncio.wait_for(self._channel.channel_ready(), timeout)
        except asyncio.TimeoutError:
            raise SemmapError(grpc.StatusCode.UNAVAILABLE, f"not connected after {timeout} s", "wait_ready") from None

    def _metadata(self, about: str = "") -> Metadata | None:
        """A call's metadata: the token, and ``SESSION_HEADER`` for a call about session ``about``."""
        return (*self._token, *rq.about(about)) or None

    async def _call(self, method: str, fn: Callable[..., Awaitable[T]], request: object, about: str = "") -> T:
        """Await ``fn``; ``about``: the id of the session the call is about, sent as ``SESSION_HEADER``."""
        try:
            return await fn(request, timeout=self._timeout, metadata=self._metadata(about))
        except grpc.RpcError as err:
            raise SemmapError.from_rpc_error(err, method) from None

    # -- sessions ------------------------------------------------------------

    async def create_session(
        self,
        ontology: str,
        *,
        session_id: str = "",
        language: str = "",
        params: EngineParams | None = None,
        origin: GeoOrigin | None = None,
    ) -> SessionInfo:
        """Create a session on the latest version of ``ontology``; an empty ``session_id`` is generated.

        With ``origin`` the session is georeferenced: its GeoJSON export is WGS 84
        and its places get GeoSPARQL geometries; without, positions are local metres.
        """
        req = rq.create_session(ontology, session_id, language, params, origin)
        return SessionInfo.from_pb((await self._call("CreateSession", self._sessions.CreateSession, req, session_id)).session)

    async def get_session(self, session_id: str) -> SessionInfo:
        """Describe one session."""
        req = session_pb2.GetSessionRequest(session_id=session_id)
        return SessionInfo.from_pb((await self._call("GetSession", self._sessions.GetSession, req, session_id)).session)

    async def migrate_session(self, session_id: str, ontology_version: int = 0) -> SessionInfo:
        """Move a session to a newer version of its ontology (as ``Client.migrate_session``)."""
        req = session_pb2.MigrateSessionRequest(session_id=session_id, ontology_version=ontology_version)
        return SessionInfo.from_pb((await self._call("MigrateSession", self._sessions.MigrateSession, req, session_id)).session)

    async def list_sessions(self, *, page_size: int = 0) -> AsyncIterator[SessionInfo]:
        """Every session, sorted by id; pages are fetched as the iteration advances."""
        token = ""
        while True:
            req = session_pb2.ListSessionsRequest(page_size=page_size, page_token=token)
            page = await self._call("ListSessions", self._sessions.ListSessions, req)
            for s in page.sessions:
                yield SessionInfo.from_pb(s)
            token = page.next_page_token
            if not token:
                return

    async def delete_session(self, session_id: str) -> None:
        """Delete a session and its map."""
        req = session_pb2.DeleteSessionRequest(session_id=session_id)
        await self._call("DeleteSession", self._sessions.DeleteSession, req, session_id)

    async def localize(
        self,
        session_id: str,
        labels: Sequence[str],
        *,
        legs: Sequence[Leg | tuple[float, float]] | None = None,
        displacement: tuple[float, float] | None = None,
    ) -> Step:
        """One step: the legs walked (or a displacement) since the last place and what is seen here.

        ``legs`` items are ``Leg`` or ``(heading_rad, distance_m)`` pairs
        (a ``Leg`` may carry its accuracy: ``heading_sd_rad``, ``distance_sd_m``).
        """
        req = rq.localize(session_id, labels, legs, displacement)
        return Step.from_pb(await self._call("Localize", self._sessions.Localize, req, session_id))

    async def walk(
        self, session_id: str, steps: Iterable[Observation] | AsyncIterable[Observation]
    ) -> AsyncIterator[Step | SemmapError]:
        """Send steps over the bidirectional Walk stream, yielding each step's result as it comes.

        One result per step, in order: a ``Step``, or for a step the server
        refused the ``SemmapError`` that ``localize`` would have raised,
        yielded rather than raised (the walk goes on). An error of the stream
        itself is raised. ``steps`` may be a plain or an async iterable; for a
        walk that decides each step from the last result, use ``walker()``.
        """

        async def requests() -> AsyncIterator[session_pb2.WalkRequest]:
            if isinstance(steps, AsyncIterable):
                async for obs in steps:
                    yield rq.walk_observation(session_id, obs)
            else:
                for obs in steps:
                    yield rq.walk_observation(session_id, obs)

        # No per-call timeout: a walk lasts as long as the walker walks.
        call = self._sessions.Walk(requests(), metadata=self._metadata(session_id))
        try:
            async for response in call:
                yield _walk_result(response)
        except grpc.RpcError as err:
            raise SemmapError.from_rpc_error(err, "Walk") from None

    def walker(self, session_id: str) -> AsyncWalker:
        """An interactive walk over one Walk stream: ``await step()`` sends a step and waits for its result."""
        return AsyncWalker(self._sessions.Walk(metadata=self._metadata(session_id)), session_id)

    async def get_map(self, session_id: str) -> Map:
        """The whole map of a session and the current belief."""
        req = session_pb2.GetMapRequest(session_id=session_id)
        return Map.from_pb(await self._call("GetMap", self._sessions.GetMap, req, session_id))

    def watch(self, session_id: str, *, min_interval_ms: int = 0) -> AsyncMapWatch:
        """Watch a session (WatchSession): its map at once, then again after each step.

        At most one map per ``min_interval_ms`` (0: the server's 100 ms); a
        watcher that falls behind gets the latest map. No timeout: it lasts
        until cancelled.
        """
        req = session_pb2.WatchSessionRequest(session_id=session_id, min_interval_ms=min_interval_ms)
        return AsyncMapWatch(self._sessions.WatchSession(req, metadata=self._metadata(session_id)))

    async def export_map(self, session_id: str, format: MapFormat = MapFormat.TURTLE) -> ExportedMap:
        """The map as Turtle, JSON-LD or GeoJSON (WGS 84 if the session has an origin, else local metres)."""
        req = session_pb2.ExportMapRequest(session_id=session_id, format=pb_enum(format))
        r = await self._call("ExportMap", self._sessions.ExportMap, req, session_id)
        return ExportedMap(r.content, r.media_type)

    async def import_map(
        self,
        content: bytes,
        ontology: str,
        *,
        format: MapFormat = MapFormat.TURTLE,
        session_id: str = "",
        language: str = "",
        params: EngineParams | None = None,
        start_place_id: int = 0,
        origin: GeoOrigin | None = None,
    ) -> SessionInfo:
        """A new session from an exported Turtle or JSON-LD map; ``start_place_id`` 0 means anywhere.

        ``origin`` None keeps the origin the document carries (if any).
        """
        req = rq.import_map(content, ontology, format, session_id, language, params, start_place_id, origin)
        return SessionInfo.from_pb((await self._call("ImportMap", self._sessions.ImportMap, req, session_id)).session)

    # -- ontologies ----------------------------------------------------------

    async def load_ontology(
        self,
        name: str,
        content: bytes,
        *,
        format: RdfFormat = RdfFormat.UNSPECIFIED,
        file_name: str = "",
        graphs: Sequence[str] = (),
        reasoning: Reasoning = Reasoning.UNSPECIFIED,
        preferred_namespaces: Sequence[str] = (),
    ) -> OntologyInfo:
        """Load an ontology document under ``name`` (as ``Client.load_ontology``)."""
        req = rq.load_ontology(name, content, format, file_name, graphs, reasoning, preferred_namespaces)
        r = await self._call("LoadOntology", self._ontologies.LoadOntology, req)
        return OntologyInfo.from_pb(r.ontology, unchanged=r.unchanged)

    async def list_ontologies(self) -> list[OntologyInfo]:
        """Latest version of each loaded ontology, sorted by name."""
        req = ontology_pb2.ListOntologiesRequest()
        r = await self._call("ListOntologies", self._ontologies.ListOntologies, req)
        return [OntologyInfo.from_pb(o) for o in r.ontologies]

    async def get_ontology(self, name: str, version: int = 0) -> OntologyInfo:
        """One ontology version; 0 for the latest."""
        req = ontology_pb2.GetOntologyRequest(name=name, version=version)
        return OntologyInfo.from_pb((await self._call("GetOntology", self._ontologies.GetOntology, req)).ontology)

    async def delete_ontology(self, name: str) -> int:
        """Delete every version of an ontology; returns how many. Refused while a session uses it."""
        req = ontology_pb2.DeleteOntologyRequest(name=name)
        return int((await self._call("DeleteOntology", self._ontologies.DeleteOntology, req)).versions_deleted)

    async def resolve_label(self, ontology: str, label: str, *, language: str = "") -> ResolvedClasses:
        """The classes a word (or IRI) may mean, best first (as ``Client.resolve_label``)."""
        req = ontology_pb2.ResolveLabelRequest(ontology=ontology, label=label, language=language)
        return ResolvedClasses.from_pb(await self._call("ResolveLabel", self._ontologies.ResolveLabel, req))

    async def relate(self, ontology: str, a: str, b: str, *, language: str = "") -> Relatedness:
        """What ``a`` (observed) is to ``b`` (seen at a place) and its likelihood."""
        req = ontology_pb2.RelateRequest(ontology=ontology, a=a, b=b, language=language)
        return rq.relatedness(await self._call("Relate", self._ontologies.Relate, req))

    async def likelihood(
        self, ontology: str, observed: str, seen: Sequence[str], *, language: str = ""
    ) -> LikelihoodResult:
        """The likelihood of ``observed`` at a place where ``seen`` were observed."""
        req = ontology_pb2.LikelihoodRequest(ontology=ontology, observed=observed, seen=list(seen), language=language)
        return rq.likelihood_result(await self._call("Likelihood", self._ontologies.Likelihood, req))

    # -- SPARQL --------------------------------------------------------------

    async def query_raw(
        self,
        query: str,
        *,
        sessions: Sequence[str] = (),
        ontologies: Sequence[str] = (),
        format: ResultFormat = ResultFormat.UNSPECIFIED,
        timeout_ms: int = 0,
        row_limit: int = 0,
        commit_tokens: Sequence[str] = (),
    ) -> RawResult:
        """Run a read-only SPARQL query and return the serialised result, chunks joined."""
        req = rq.query(query, sessions, ontologies, format, timeout_ms, row_limit, commit_tokens)
        data = bytearray()
        media_type = ""
        rows = 0
        try:
            async for chunk in self._query.Query(req, timeout=self._timeout, metadata=self._metadata()):
                data += chunk.data
                media_type = chunk.media_type
                if chunk.last:
                    rows = chunk.row_count
        except grpc.RpcError as err:
            raise SemmapError.from_rpc_error(err, "Query") from None
        return RawResult(bytes(data), media_type, rows)

    async def query(
        self,
        query: str,
        *,
        sessions: Sequence[str] = (),
        ontologies: Sequence[str] = (),
        timeout_ms: int = 0,
        row_limit: int = 0,
        commit_tokens: Sequence[str] = (),
    ) -> QueryAnswer:
        """Run a SPARQL query and parse the answer by its form (as ``Client.query``)."""
        raw = await self.query_raw(
            query,
            sessions=sessions,
            ontologies=ontologies,
            timeout_ms=timeout_ms,
            row_limit=row_limit,
            commit_tokens=commit_tokens,
        )
        return _answer(raw)

    async def select(
        self,
        query: str,
        *,
        sessions: Sequence[str] = (),
        ontologies: Sequence[str] = (),
        timeout_ms: int = 0,
        row_limit: int = 0,
        commit_tokens: Sequence[str] = (),
    ) -> list[Row]:
        """``query`` for a SELECT: the rows (``TypeError`` if the query is of another form)."""
        return _rows(
            await self.query(
                query,
                sessions=sessions,
                ontologies=ontologies,
                timeout_ms=timeout_ms,
                row_limit=row_limit,
                commit_tokens=commit_tokens,
            )
        )

    async def ask(
        self,
        query: str,
        *,
        sessions: Sequence[str] = (),
        ontologies: Sequence[str] = (),
        timeout_ms: int = 0,
        row_limit: int = 0,
        commit_tokens: Sequence[str] = (),
    ) -> bool:
        """``query`` for an ASK: the answer."""
        return _boolean(
            await self.query(
                query,
                sessions=sessions,
                ontologies=ontologies,
                timeout_ms=timeout_ms,
                row_limit=row_limit,
                commit_tokens=commit_tokens,
            )
        )

    async def construct(
        self,
        query: str,
        *,
        sessions: Sequence[str] = (),
        ontologies: Sequence[str] = (),
        timeout_ms: int = 0,
        row_limit: int = 0,
        commit_tokens: Sequence[str] = (),
    ) -> Graph:
        """``query`` for a CONSTRUCT or DESCRIBE: the graph."""
        return _graph(
            await self.query(
                query,
                sessions=sessions,
                ontologies=ontologies,
                timeout_ms=timeout_ms,
                row_limit=row_limit,
                commit_tokens=commit_tokens,
            )
        )

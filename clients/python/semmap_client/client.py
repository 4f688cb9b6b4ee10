"""A typed, synchronous client for the semmap gRPC service.

It wraps the generated stubs of ``semmap_client.pb`` so callers deal in
dataclasses (``semmap_client.models``) and a single exception type
(``SemmapError``) instead of protobuf messages and ``grpc.RpcError``.
"""

from __future__ import annotations

import io
import queue
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from types import TracebackType
from typing import Any, TypeVar, Union

import grpc
from rdflib import Graph
from rdflib.query import Result
from rdflib.term import Identifier

from . import _requests as rq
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
Row = dict[str, Identifier]
"""One SELECT solution: variable name (without ``?``) to an rdflib term; unbound variables are absent."""
QueryAnswer = Union[list[Row], Graph, bool]

# Media types of the default serialisations the wrapper parses.
_SPARQL_JSON = "application/sparql-results+json"
_TURTLE = "text/turtle"


@contextmanager
def _translated(method: str) -> Iterator[None]:
    """Turn grpcio's errors into ``SemmapError`` with the method's name."""
    try:
        yield
    except grpc.RpcError as err:
        raise SemmapError.from_rpc_error(err, method) from None


_STATUS_BY_NUMBER = {code.value[0]: code for code in grpc.StatusCode}


def _answer(raw: RawResult) -> QueryAnswer:
    """A query's serialised result parsed by its media type (shared with ``semmap_client.aio``)."""
    media = raw.media_type.split(";")[0].strip()
    if media == _TURTLE:
        graph = Graph()
        graph.parse(data=raw.data, format="turtle")
        return graph
    if media == _SPARQL_JSON:
        result = Result.parse(io.BytesIO(raw.data), format="json")
        if result.type == "ASK":
            return bool(result.askAnswer)
        return [{str(var): term for var, term in binding.items()} for binding in result.bindings]
    raise SemmapError(grpc.StatusCode.INTERNAL, f"unexpected result media type {raw.media_type!r}", "Query")


def _rows(answer: QueryAnswer) -> list[Row]:
    if not isinstance(answer, list):
        raise TypeError(f"not a SELECT query: got {type(answer).__name__}")
    return answer


def _boolean(answer: QueryAnswer) -> bool:
    if not isinstance(answer, bool):
        raise TypeError(f"not an ASK query: got {type(answer).__name__}")
    return answer


def _graph(answer: QueryAnswer) -> Graph:
    if not isinstance(answer, Graph):
        raise TypeError(f"not a CONSTRUCT/DESCRIBE query: got {type(answer).__name__}")
    return answer


def _walk_result(response: session_pb2.WalkResponse) -> Step | SemmapError:
    """A Walk response as a step, or as the error of the refused step it answers."""
    if response.HasField("error"):
        code = _STATUS_BY_NUMBER.get(response.error.code, grpc.StatusCode.UNKNOWN)
        return SemmapError(code, response.error.message, "Walk")
    return Step.from_pb(response.step)


class Walker:
    """One open Walk stream: each ``step()`` sends a request and returns its response.

    Requests go through a queue that grpcio's sending thread drains, so the
    caller can decide each step from the previous result (as a phone app
    does) while the walk stays on one stream.
    """

    def __init__(self, stub: session_pb2_grpc.SessionServiceStub, session_id: str) -> None:
        self._session_id = session_id
        self._queue: queue.Queue[session_pb2.WalkRequest | None] = queue.Queue()
        # The stream is opened here, naming its session (SESSION_HEADER).
        self._responses: Iterator[session_pb2.WalkResponse] = stub.Walk(
            iter(self._queue.get, None), metadata=rq.about(session_id) or None
        )
        self._closed = False

    def step(
        self,
        labels: Sequence[str],
        *,
        legs: Sequence[Leg | tuple[float, float]] | None = None,
        displacement: tuple[float, float] | None = None,
    ) -> Step:
        """Send one step (as ``Client.localize``) and wait for where the walker is.

        A step the server refuses raises ``SemmapError`` as ``localize``
        would; it changed nothing and the walk stays open for the next step.
        """
        if self._closed:
            raise RuntimeError("this walk is closed")
        self._queue.put(rq.walk_step(self._session_id, labels, legs, displacement))
        with _translated("Walk"):
            try:
                result = _walk_result(next(self._responses))
            except StopIteration:
                raise SemmapError(grpc.StatusCode.UNKNOWN, "the walk stream ended early", "Walk") from None
            except grpc.RpcError:
                self._closed = True
                raise
        # A refused step is raised here, and the walk stays open for the next.
        if isinstance(result, SemmapError):
            raise result
        return result

    def close(self) -> None:
        """Half-close the stream and wait for the server to finish it."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(None)
        with _translated("Walk"):
            for _ in self._responses:
                pass

    def __enter__(self) -> Walker:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc is None:
            self.close()
        else:
            # Leave the error as it is; cancel the call instead of draining it.
            self._closed = True
            self._queue.put(None)
            cancel = getattr(self._responses, "cancel", None)
            if cancel is not None:
                cancel()


class _Bearer(
    grpc.UnaryUnaryClientInterceptor,
    grpc.UnaryStreamClientInterceptor,
    grpc.StreamUnaryClientInterceptor,
    grpc.StreamStreamClientInterceptor,
):
    """Adds ``authorization: Bearer TOKEN`` to every call of a channel."""

    def __init__(self, token: str) -> None:
        self._header = ("authorization", f"Bearer {token}")

    def _details(self, d: grpc.ClientCallDetails) -> grpc.ClientCallDetails:
        metadata: list[tuple[str, str | bytes]] = [*(d.metadata or ()), self._header]
        return _CallDetails(d.method, d.timeout, metadata, d.credentials, d.wait_for_ready, d.compression)

    def intercept_unary_unary(self, cont: Any, details: grpc.ClientCallDetails, request: Any) -> Any:
        return cont(self._details(details), request)

    def intercept_unary_stream(self, cont: Any, details: grpc.ClientCallDetails, request: Any) -> Any:
        return cont(self._details(details), request)

    def intercept_stream_unary(self, cont: Any, details: grpc.ClientCallDetails, requests: Any) -> Any:
        return cont(self._details(details), requests)

    def intercept_stream_stream(self, cont: Any, details: grpc.ClientCallDetails, requests: Any) -> Any:
        return cont(self._details(details), requests)


class _CallDetails(grpc.ClientCallDetails):
    def __init__(
        self,
        method: str,
        timeout: float | None,
        metadata: Sequence[tuple[str, str | bytes]],
        credentials: grpc.CallCredentials | None,
        wait_for_ready: bool | None,
        compression: grpc.Compression | None,
    ) -> None:
        self.method = method
        self.timeout = timeout
        self.metadata = tuple(metadata)
        self.credentials = credentials
        self.wait_for_ready = wait_for_ready
        self.compression = compression


class MapWatch:
    """The maps of a watched session (``Client.watch``): iterate to get each ``Map`` as it comes.

    Iteration ends when ``cancel()`` is called or the server shuts down; it
    raises ``SemmapError`` (NOT_FOUND) once the session is deleted. Use as a
    context manager so the stream is cancelled when the block ends.
    """

    def __init__(self, call: Any) -> None:
        self._call = call

    def __iter__(self) -> Iterator[Map]:
        try:
            for response in self._call:
                if response.HasField("map"):
                    yield Map.from_pb(response.map)
        except grpc.RpcError as err:
            if err.code() == grpc.StatusCode.CANCELLED:
                return
            raise SemmapError.from_rpc_error(err, "WatchSession") from None

    def cancel(self) -> None:
        """End the watch (a blocked iteration returns)."""
        self._call.cancel()

    def __enter__(self) -> MapWatch:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.cancel()


class Client:
    """A connection to ``semmap serve``.

    ``target`` is ``host:port`` (e.g. ``"127.0.0.1:50051"``). ``token`` is
    the API token of a server started with tokens (``--tokens-file``), sent
    as ``authorization: Bearer`` on every call. TLS (a server started with
    ``--tls-cert``): ``root_certificates`` (PEM bytes of the CA or the
    self-signed certificate to trust; the system's roots with
    ``credentials=grpc.ssl_channel_credentials()``), and ``server_name``
    when the certificate names a host other than ``target``'s. Without
    either the channel is plaintext, as ``semmap serve`` listens by default.
    ``timeout`` (seconds) applies to every call so a dead server fails a call
    instead of hanging it. ``channel`` takes a ready ``grpc.Channel`` instead
    (one with interceptors, say). Every call about one session carries its id
    in the ``semmap-session-id`` header (``SESSION_HEADER``), by which a router
    keeps a session on one localizer. Use as a context manager, or call ``close()``.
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
        channel: grpc.Channel | None = None,
    ) -> None:
        if root_certificates is not None:
            if credentials is not None:
                raise ValueError("give root_certificates or credentials, not both")
            credentials = grpc.ssl_channel_credentials(root_certificates=root_certificates)
        if channel is None:
            # server_name: the name the certificate was issued for, when the
            # target is an address (a certificate for "localhost" reached at
            # 127.0.0.1, say).
            options = [("grpc.ssl_target_name_override", server_name)] if server_name else []
            channel = (
                grpc.secure_channel(target, credentials, options=options)
                if credentials is not None
                else grpc.insecure_channel(target)
            )
        self._raw_channel = channel
        if token:
            channel = grpc.intercept_channel(channel, _Bearer(token))
        self._channel = channel
        self._timeout = timeout
        # grpcio-tools generates untyped *_grpc.py; the message types are typed (.pyi).
        self._sessions = session_pb2_grpc.SessionServiceStub(channel)  # type: ignore[no-untyped-call]
        self._ontologies = ontology_pb2_grpc.OntologyServiceStub(channel)  # type: ignore[no-untyped-call]
        self._query = query_pb2_grpc.QueryServiceStub(channel)  # type: ignore[no-untyped-call]

    # -- lifecycle -----------------------------------------------------------

    def close(self) -> None:
        """Close the channel; calls after this fail."""
        self._raw_channel.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def wait_ready(self, timeout: float = 10.0) -> None:
        """Block until the channel is connected (``SemmapError(UNAVAILABLE)`` after ``timeout``)."""
        try:
            grpc.channel_ready_future(self._raw_channel).result(timeout=timeout)
        except grpc.FutureTimeoutError:
            raise SemmapError(grpc.StatusCode.UNAVAILABLE, f"not connected after {timeout} s", "wait_ready") from None

    def _call(self, method: str, fn: Callable[..., T], request: object, about: str = "") -> T:
        """Call ``fn``; ``about``: the id of the session the call is about, sent as ``SESSION_HEADER``."""
        with _translated(method):
            return fn(request, timeout=self._timeout, metadata=rq.about(about) or None)

    # -- sessions ------------------------------------------------------------

    def create_session(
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
        return SessionInfo.from_pb(self._call("CreateSession", self._sessions.CreateSession, req, session_id).session)

    def get_session(self, session_id: str) -> SessionInfo:
        """Describe one session."""
        req = session_pb2.GetSessionRequest(session_id=session_id)
        return SessionInfo.from_pb(self._call("GetSession", self._sessions.GetSession, req, session_id).session)

    def migrate_session(self, session_id: str, ontology_version: int = 0) -> SessionInfo:
        """Move a session to a newer version of its ontology (0: the latest).

        Every class observed at its places is re-bound by IRI; the map, belief
        and steps stay. ``FailedPrecondition`` (naming them) if a class it
        observed is not in that version, or for an older version.
        """
        req = session_pb2.MigrateSessionRequest(session_id=session_id, ontology_version=ontology_version)
        return SessionInfo.from_pb(self._call("MigrateSession", self._sessions.MigrateSession, req, session_id).session)

    def list_sessions(self, *, page_size: int = 0) -> Iterator[SessionInfo]:
        """Every session, sorted by id; pages are fetched lazily as the iterator advances."""
        token = ""
        while True:
            req = session_pb2.ListSessionsRequest(page_size=page_size, page_token=token)
            page = self._call("ListSessions", self._sessions.ListSessions, req)
            yield from (SessionInfo.from_pb(s) for s in page.sessions)
            token = page.next_page_token
            if not token:
                return

    def delete_session(self, session_id: str) -> None:
        """Delete a session and its map."""
        req = session_pb2.DeleteSessionRequest(session_id=session_id)
        self._call("DeleteSession", self._sessions.DeleteSession, req, session_id)

    def localize(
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
        return Step.from_pb(self._call("Localize", self._sessions.Localize, req, session_id))

    def walk(self, session_id: str, steps: Iterable[Observation]) -> Iterator[Step | SemmapError]:
        """Send steps over the bidirectional Walk stream, yielding each step's result as it comes.

        One result per step, in order: a ``Step``, or for a step the server
        refused (a mistyped label, bad odometry, the server busy) the
        ``SemmapError`` that ``localize`` would have raised, yielded rather
        than raised. A refused step changed nothing and the walk goes on.
        An error of the stream itself (another session id, the connection
        lost) is raised. One stream costs one call's set-up instead of one
        per step. grpcio sends requests from ``steps`` on its own thread as
        fast as it can, so a step cannot wait for the previous result here:
        for that, use ``walker()``.
        """

        def requests() -> Iterator[session_pb2.WalkRequest]:
            for obs in steps:
                yield rq.walk_observation(session_id, obs)

        # No per-call timeout: a walk lasts as long as the walker walks.
        with _translated("Walk"):
            for response in self._sessions.Walk(requests(), metadata=rq.about(session_id) or None):
                yield _walk_result(response)

    def walker(self, session_id: str) -> Walker:
        """An interactive walk over one Walk stream: ``step()`` sends a step and waits for its result.

        Use as a context manager so the stream is closed when the walk ends.
        """
        return Walker(self._sessions, session_id)

    def get_map(self, session_id: str) -> Map:
        """The whole map of a session and the current belief."""
        req = session_pb2.GetMapRequest(session_id=session_id)
        return Map.from_pb(self._call("GetMap", self._sessions.GetMap, req, session_id))

    def watch(self, session_id: str, *, min_interval_ms: int = 0) -> MapWatch:
        """Watch a session (WatchSession): its map at once, then again after each step.

        At most one map per ``min_interval_ms`` (0: the server's 100 ms); a
        watcher that falls behind gets the latest map, not every step. The
        call has no timeout: it lasts until cancelled.
        """
        req = session_pb2.WatchSessionRequest(session_id=session_id, min_interval_ms=min_interval_ms)
        return MapWatch(self._sessions.WatchSession(req, metadata=rq.about(session_id) or None))

    def export_map(self, session_id: str, format: MapFormat = MapFormat.TURTLE) -> ExportedMap:
        """The map as Turtle, JSON-LD or GeoJSON (WGS 84 if the session has an origin, else local metres)."""
        req = session_pb2.ExportMapRequest(session_id=session_id, format=pb_enum(format))
        r = self._call("ExportMap", self._sessions.ExportMap, req, session_id)
        return ExportedMap(r.content, r.media_type)

    def import_map(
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
        return SessionInfo.from_pb(self._call("ImportMap", self._sessions.ImportMap, req, session_id).session)

    # -- ontologies ----------------------------------------------------------

    def load_ontology(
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
        """Load an ontology document under ``name`` (a new version if the name exists).

        With ``format`` unspecified the server takes it from ``file_name``'s
        extension. From N-Quads or TriG, ``graphs`` chooses the graphs to take
        (IRIs, ``""`` for the default graph; every graph when empty), as one
        ontology. A subclass cycle loads as an equivalence, with a warning.
        ``reasoning`` materialises the entailed class structure (RDFS or OWL 2
        RL) before the relation index is built. The same graph again (in any
        syntax or order: the same canonical hash) makes no version and comes
        back with ``unchanged`` set. A label that names several classes
        equally means the class of the first of ``preferred_namespaces``
        holding exactly one of them (none given: the ontology's own
        namespace, the one most of its classes are in); one no namespace
        decides is refused (``FailedPrecondition``) by ``relate``,
        ``likelihood`` and ``localize`` until said by IRI.
        """
        req = rq.load_ontology(name, content, format, file_name, graphs, reasoning, preferred_namespaces)
        r = self._call("LoadOntology", self._ontologies.LoadOntology, req)
        return OntologyInfo.from_pb(r.ontology, unchanged=r.unchanged)

    def list_ontologies(self) -> list[OntologyInfo]:
        """Latest version of each loaded ontology, sorted by name."""
        r = self._call("ListOntologies", self._ontologies.ListOntologies, ontology_pb2.ListOntologiesRequest())
        return [OntologyInfo.from_pb(o) for o in r.ontologies]

    def get_ontology(self, name: str, version: int = 0) -> OntologyInfo:
        """One ontology version; 0 for the latest."""
        req = ontology_pb2.GetOntologyRequest(name=name, version=version)
        return OntologyInfo.from_pb(self._call("GetOntology", self._ontologies.GetOntology, req).ontology)

    def delete_ontology(self, name: str) -> int:
        """Delete every version of an ontology; returns how many. Refused while a session uses it."""
        req = ontology_pb2.DeleteOntologyRequest(name=name)
        return int(self._call("DeleteOntology", self._ontologies.DeleteOntology, req).versions_deleted)

    def resolve_label(self, ontology: str, label: str, *, language: str = "") -> ResolvedClasses:
        """The classes a word (or IRI) may mean, best first (the one ``relate`` takes first).

        ``ambiguous`` on the list counts the first classes the word names
        equally when no preferred namespace decides (0 when none).
        """
        req = ontology_pb2.ResolveLabelRequest(ontology=ontology, label=label, language=language)
        return ResolvedClasses.from_pb(self._call("ResolveLabel", self._ontologies.ResolveLabel, req))

    def relate(self, ontology: str, a: str, b: str, *, language: str = "") -> Relatedness:
        """What ``a`` (observed) is to ``b`` (seen at a place) and its likelihood."""
        req = ontology_pb2.RelateRequest(ontology=ontology, a=a, b=b, language=language)
        return rq.relatedness(self._call("Relate", self._ontologies.Relate, req))

    def likelihood(self, ontology: str, observed: str, seen: Sequence[str], *, language: str = "") -> LikelihoodResult:
        """The likelihood of ``observed`` at a place where ``seen`` were observed."""
        req = ontology_pb2.LikelihoodRequest(ontology=ontology, observed=observed, seen=list(seen), language=language)
        return rq.likelihood_result(self._call("Likelihood", self._ontologies.Likelihood, req))

    # -- SPARQL --------------------------------------------------------------

    def query_raw(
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
        """Run a read-only SPARQL query and return the serialised result, chunks joined.

        Only the named ``sessions`` (maps) and ``ontologies`` are visible to the query.
        """
        req = rq.query(query, sessions, ontologies, format, timeout_ms, row_limit, commit_tokens)
        data = bytearray()
        media_type = ""
        rows = 0
        with _translated("Query"):
            for chunk in self._query.Query(req, timeout=self._timeout):
                data += chunk.data
                media_type = chunk.media_type
                if chunk.last:
                    rows = chunk.row_count
        return RawResult(bytes(data), media_type, rows)

    def query(
        self,
        query: str,
        *,
        sessions: Sequence[str] = (),
        ontologies: Sequence[str] = (),
        timeout_ms: int = 0,
        row_limit: int = 0,
        commit_tokens: Sequence[str] = (),
    ) -> QueryAnswer:
        """Run a SPARQL query and parse the answer by its form.

        The query sees only the graphs it names: give at least one of
        ``sessions`` and ``ontologies`` (naming neither is INVALID_ARGUMENT).
        SELECT gives a list of rows (dicts of rdflib terms), ASK a bool,
        CONSTRUCT / DESCRIBE an rdflib ``Graph``. The server picks the form's
        default serialisation (SPARQL JSON or Turtle), which tells them apart.
        ``commit_tokens`` (``Step.commit_token`` of steps of the named sessions)
        make the query see those steps, on any process of a cluster.
        """
        return _answer(
            self.query_raw(
                query,
                sessions=sessions,
                ontologies=ontologies,
                timeout_ms=timeout_ms,
                row_limit=row_limit,
                commit_tokens=commit_tokens,
            )
        )

    def select(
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
        return _rows(self.query(
            query,
            sessions=sessions,
            ontologies=ontologies,
            timeout_ms=timeout_ms,
            row_limit=row_limit,
            commit_tokens=commit_tokens,
        ))

    def ask(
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
        return _boolean(self.query(
            query,
            sessions=sessions,
            ontologies=ontologies,
            timeout_ms=timeout_ms,
            row_limit=row_limit,
            commit_tokens=commit_tokens,
        ))

    def construct(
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
        return _graph(self.query(
            query,
            sessions=sessions,
            ontologies=ontologies,
            timeout_ms=timeout_ms,
            row_limit=row_limit,
            commit_tokens=commit_tokens,
        ))

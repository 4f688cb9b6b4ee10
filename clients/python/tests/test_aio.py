"""The asyncio client (``semmap_client.aio``) against a real server: the same
answers as the synchronous client, streams that survive a typo, tokens and
TLS, many walkers on one event loop."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Awaitable, Callable
from typing import TypeVar

import grpc
import pytest

from semmap_client import Client, Observation, SemmapError, Step
from semmap_client.aio import AsyncClient

from .conftest import ALICE_TOKEN, SQUARE_WALK, TESTDATA, Server, walk_square

T = TypeVar("T")


def run(server: Server, body: Callable[[AsyncClient], Awaitable[T]], **options: object) -> T:
    """Run ``body`` with an ``AsyncClient`` created inside its own event loop."""

    async def main() -> T:
        async with AsyncClient(server.address, **options) as c:  # type: ignore[arg-type]
            await c.wait_ready()
            return await body(c)

    return asyncio.run(main())


def test_the_square_walk_answers_as_the_sync_client_does(server: Server, client: Client, session_id: str) -> None:
    expected = walk_square(client, session_id)

    async def body(c: AsyncClient) -> list[Step]:
        await c.create_session("urban", session_id=session_id + "-aio", language="en")
        return [await c.localize(session_id + "-aio", o.labels, legs=o.legs, displacement=o.displacement) for o in SQUARE_WALK]

    got = run(server, body)
    assert [(s.place_id, s.created, s.loop_closed) for s in got] == [(s.place_id, s.created, s.loop_closed) for s in expected]
    assert [s.position for s in got] == [s.position for s in expected]
    assert [[h.posterior for h in s.top] for s in got] == [[h.posterior for h in s.top] for s in expected]


def test_sessions_maps_exports_and_queries(server: Server, session_id: str) -> None:
    async def body(c: AsyncClient) -> None:
        info = await c.create_session("urban", session_id=session_id, language="en")
        assert info.id == session_id and (await c.get_session(session_id)).ontology == "urban"
        await c.localize(session_id, ["bakery"])
        await c.localize(session_id, ["church"], legs=[(0.0, 100.0)])
        m = await c.get_map(session_id)
        assert len(m.places) == 2
        ids = [s.id async for s in c.list_sessions(page_size=1)]
        assert session_id in ids and ids == sorted(ids)
        ttl = await c.export_map(session_id)
        assert ttl.media_type == "text/turtle"
        copy = await c.import_map(ttl.content, "urban", session_id=session_id + "-copy")
        assert (await c.get_map(copy.id)).places[0].position == m.places[0].position
        rows = await c.select(
            "PREFIX smm: <https://w3id.org/semmap/vocab#> SELECT ?p WHERE { ?p a smm:Place }", sessions=[session_id]
        )
        assert len(rows) == 2
        assert await c.ask("ASK { ?s ?p ?o }", sessions=[session_id])
        with pytest.raises(TypeError):
            await c.ask("SELECT * WHERE { ?s ?p ?o } LIMIT 1", sessions=[session_id])
        assert "urban" in [o.name for o in await c.list_ontologies()]
        assert (await c.relate("urban", "bakery", "shop")).likelihood == 0.5
        await c.delete_session(copy.id)
        with pytest.raises(SemmapError) as e:
            await c.get_session(copy.id)
        assert e.value.code is grpc.StatusCode.NOT_FOUND and copy.id in e.value.message

    run(server, body)


def test_a_walk_stream_survives_a_typo(server: Server, session_id: str) -> None:
    steps = [
        Observation(labels=("bakery",)),
        Observation(labels=("bakrey",), legs=SQUARE_WALK[1].legs),
        Observation(labels=("church",), legs=SQUARE_WALK[1].legs),
    ]

    async def observations() -> AsyncIterator[Observation]:
        for o in steps:
            yield o

    async def body(c: AsyncClient) -> list[Step | SemmapError]:
        await c.create_session("urban", session_id=session_id, language="en")
        return [r async for r in c.walk(session_id, observations())]

    results = run(server, body)
    assert isinstance(results[0], Step) and results[0].created
    assert isinstance(results[1], SemmapError) and results[1].code is grpc.StatusCode.INVALID_ARGUMENT
    assert "bakrey" in results[1].message
    # The refused step changed nothing: the next one is step 2.
    assert isinstance(results[2], Step) and results[2].step == 2


def test_an_interactive_walker_decides_each_step_from_the_last(server: Server, session_id: str) -> None:
    async def body(c: AsyncClient) -> list[Step]:
        await c.create_session("urban", session_id=session_id, language="en")
        out: list[Step] = []
        async with c.walker(session_id) as w:
            out.append(await w.step(["bakery"]))
            with pytest.raises(SemmapError) as e:
                await w.step(["bakrey"], legs=[(0.0, 100.0)])
            assert e.value.code is grpc.StatusCode.INVALID_ARGUMENT
            # Back where it started: the answer decides the next step.
            heading = 0.0 if out[-1].created else 1.0
            out.append(await w.step(["church"], legs=[(heading, 100.0)]))
            out.append(await w.step(["bakery"], legs=[(heading + 3.141592653589793, 100.0)]))
        return out

    out = run(server, body)
    assert [s.step for s in out] == [1, 2, 3]
    assert out[2].place_id == out[0].place_id and out[2].loop_closed


def test_watch_sees_a_step_and_ends_on_cancel(server: Server, session_id: str) -> None:
    async def body(c: AsyncClient) -> list[int]:
        await c.create_session("urban", session_id=session_id, language="en")
        await c.localize(session_id, ["bakery"])
        sizes: list[int] = []
        async with c.watch(session_id, min_interval_ms=10) as watch:
            async for m in watch:
                sizes.append(len(m.places))
                if len(sizes) == 1:
                    await c.localize(session_id, ["church"], legs=[(0.0, 100.0)])
                if len(m.places) == 2:
                    watch.cancel()
        return sizes

    sizes = run(server, body)
    assert sizes[0] == 1 and sizes[-1] == 2


def test_many_walkers_share_one_event_loop(server: Server, session_id: str) -> None:
    # Eight sessions walked concurrently by tasks of one loop over one
    # channel: each gets the answers a lone walk gets.
    async def one(c: AsyncClient, k: int) -> list[tuple[int, bool]]:
        sid = f"{session_id}-{k}"
        await c.create_session("urban", session_id=sid, language="en")
        return [
            (s.place_id, s.created)
            for s in [await c.localize(sid, o.labels, legs=o.legs, displacement=o.displacement) for o in SQUARE_WALK]
        ]

    async def body(c: AsyncClient) -> list[list[tuple[int, bool]]]:
        return list(await asyncio.gather(*(one(c, k) for k in range(8))))

    walks = run(server, body)
    assert all(w == walks[0] for w in walks) and len(walks[0]) == len(SQUARE_WALK)


def test_tokens_and_tls(secured_server: Server, tls_server: Server) -> None:
    async def ontologies(c: AsyncClient) -> list[str]:
        return [o.name for o in await c.list_ontologies()]

    assert "urban" in run(secured_server, ontologies, token=ALICE_TOKEN)
    with pytest.raises(SemmapError) as e:
        run(secured_server, ontologies, token="not-a-token-at-all-0123456")
    assert e.value.code is grpc.StatusCode.UNAUTHENTICATED
    cert = (TESTDATA / "server.crt").read_bytes()
    assert "urban" in run(tls_server, ontologies, token=ALICE_TOKEN, root_certificates=cert)


def test_an_unreachable_server_is_unavailable() -> None:
    async def main() -> None:
        async with AsyncClient("127.0.0.1:1", timeout=2.0) as c:
            with pytest.raises(SemmapError) as e:
                await c.list_ontologies()
            assert e.value.code is grpc.StatusCode.UNAVAILABLE
            with pytest.raises(SemmapError) as e:
                await c.wait_ready(timeout=0.5)
            assert e.value.code is grpc.StatusCode.UNAVAILABLE

    asyncio.run(main())


def test_the_async_surface_is_the_sync_one() -> None:
    # Every public method of Client exists on AsyncClient with the same
    # parameters (names, kinds, defaults), so a method added to one and not
    # the other fails here. The async ones are coroutines or async
    # iterators, but for walker() and watch(), which return their stream.
    import inspect

    def public(cls: type) -> dict[str, inspect.Signature]:
        return {n: inspect.signature(f) for n, f in vars(cls).items() if callable(f) and not n.startswith("_")}

    sync, aio = public(Client), public(AsyncClient)
    assert sorted(sync) == sorted(aio)
    for name, sig in sync.items():
        params = [(p.name, p.kind, p.default) for p in sig.parameters.values()]
        assert params == [(p.name, p.kind, p.default) for p in aio[name].parameters.values()], name
        f = getattr(AsyncClient, name)
        streams = name in ("walker", "watch")
        assert streams or inspect.iscoroutinefunction(f) or inspect.isasyncgenfunction(f), name

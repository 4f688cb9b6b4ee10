"""Fixtures: the real ``semmap serve`` binary on a free loopback port with a temporary data dir.

The binary is ``$SEMMAP_BIN``, else ``$CARGO_TARGET_DIR/debug/semmap`` (with
``CARGO_TARGET_DIR`` defaulting to ``~/.cache/semmap-target``), as
``clients/test.sh`` builds it. Listening on port 0 lets the OS pick a free
port; the server prints ``listening on ADDR`` once it accepts connections,
so the fixture waits for that line rather than sleeping.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from semmap_client import Client, GeoOrigin, Leg, Observation, Step

STARTUP_TIMEOUT_S = 60.0


def semmap_bin() -> Path:
    explicit = os.environ.get("SEMMAP_BIN")
    if explicit:
        return Path(explicit)
    target = os.environ.get("CARGO_TARGET_DIR") or str(Path.home() / ".cache" / "semmap-target")
    return Path(target) / "debug" / "semmap"


@dataclass
class Server:
    """A running server: its ``host:port`` and its process."""

    address: str
    process: subprocess.Popen[str]


@pytest.fixture(scope="session")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    yield from _serve(tmp_path_factory, None)


# Two tenants' tokens for the secured server (`TOKEN TENANT` lines, as
# SEMMAP_TOKENS takes them).
ALICE_TOKEN = "alice-python-token-0123456789"
BOB_TOKEN = "bob-python-token-0123456789ab"


@pytest.fixture(scope="session")
def secured_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """A server with API tokens: alice and bob are two tenants."""
    yield from _serve(tmp_path_factory, f"{ALICE_TOKEN} alice\n{BOB_TOKEN} bob\n")


TESTDATA = Path(__file__).resolve().parents[2] / "testdata"


@pytest.fixture(scope="session")
def tls_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """A server over TLS with clients/testdata's certificate (for localhost and 127.0.0.1), and tokens."""
    tls = ["--tls-cert", str(TESTDATA / "server.crt"), "--tls-key", str(TESTDATA / "server.key")]
    yield from _serve(tmp_path_factory, f"{ALICE_TOKEN} alice\n", tls)


def _serve(tmp_path_factory: pytest.TempPathFactory, tokens: str | None, extra: list[str] | None = None) -> Iterator[Server]:
    binary = semmap_bin()
    if not binary.is_file():
        pytest.fail(f"semmap binary not found at {binary}: build it (cargo build --bin semmap) or set SEMMAP_BIN")
    data_dir = tmp_path_factory.mktemp("semmap-data")
    proc = subprocess.Popen(
        [str(binary), "serve", "--listen", "127.0.0.1:0", "--data-dir", str(data_dir), *(extra or [])],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env={**os.environ, "SEMMAP_TOKENS": tokens} if tokens else None,
    )
    assert proc.stdout is not None
    # Read the first line on a thread so a server that never prints it fails
    # the fixture after a timeout instead of hanging the run.
    first: list[str] = []
    reader = threading.Thread(target=lambda: first.append(proc.stdout.readline() if proc.stdout else ""), daemon=True)
    reader.start()
    reader.join(STARTUP_TIMEOUT_S)
    line = first[0].strip() if first else ""
    if not line.startswith("listening on "):
        proc.kill()
        proc.wait()
        pytest.fail(f"semmap serve did not start (first line {line!r}, exit {proc.poll()})")
    try:
        yield Server(line.removeprefix("listening on "), proc)
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture
def client(server: Server) -> Iterator[Client]:
    with Client(server.address, timeout=30.0) as c:
        c.wait_ready()
        yield c


_counter = iter(range(1_000_000))


@pytest.fixture
def session_id(request: pytest.FixtureRequest) -> str:
    """A session id unique across the test run (the server is shared)."""
    return f"t{next(_counter)}-{request.node.name[:40]}".replace("[", "-").replace("]", "")


# The square walk of the Rust service tests (tests/service.rs): four corners,
# a second lap with synonyms, Italian words and parent classes, and a new
# place (the fountain) off the loop.
SQUARE_WALK: list[Observation] = [
    Observation(labels=("bakery",)),
    Observation(labels=("church",), legs=(Leg(0.02, 100.0),)),
    Observation(labels=("chemist",), legs=(Leg(1.60, 101.0),)),
    Observation(labels=("pizzeria",), legs=(Leg(3.16, 99.0),)),
    Observation(labels=("traffic lights",), legs=(Leg(4.70, 98.0),)),
    Observation(labels=("Chiesa",), legs=(Leg(0.03, 103.0),)),
    Observation(labels=("shop",), legs=(Leg(1.58, 100.0),)),
    Observation(labels=("restaurant",), legs=(Leg(3.12, 100.0),)),
    Observation(labels=("stoplight", "panetteria"), legs=(Leg(4.72, 101.0),)),
    Observation(labels=("fountain",), legs=(Leg(0.0, 50.0), Leg(1.5707963267948966, 50.0))),
]


def walk_square(
    client: Client, session_id: str, steps: list[Observation] = SQUARE_WALK, origin: GeoOrigin | None = None
) -> list[Step]:
    """Create an urban session (georeferenced at ``origin`` if given) and localize every step; the ``Step`` results."""
    client.create_session("urban", session_id=session_id, language="en", origin=origin)
    return [client.localize(session_id, o.labels, legs=o.legs, displacement=o.displacement) for o in steps]

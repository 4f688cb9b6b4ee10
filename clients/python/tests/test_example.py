"""examples/walk.py runs against the server and prints what its docstring promises."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from .conftest import Server

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "walk.py"


def test_walk_example(server: Server) -> None:
    out = subprocess.run(
        [sys.executable, str(EXAMPLE), server.address], capture_output=True, text=True, timeout=60, check=True
    ).stdout
    assert "step 5: said 'traffic lights' -> place 1 at (0, 0) m, loop closed" in out
    assert "the walker is at place 2: Church" in out
    assert "posterior: p2=" in out
    assert "place 3: Pharmacy" in out and "Place\n" not in out


def test_walk_async_example(server: Server) -> None:
    out = subprocess.run(
        [sys.executable, str(EXAMPLE.with_name("walk_async.py")), server.address],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    ).stdout
    assert "said 'pizzzeria': refused, INVALID_ARGUMENT" in out
    assert "step 4: said 'pizzeria' -> place 4, new place" in out
    assert "step 5: said 'traffic lights' -> place 1, loop closed" in out
    assert "back at place 1 after 5 steps" in out and "4 places mapped" in out

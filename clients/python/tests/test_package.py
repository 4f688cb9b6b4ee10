"""The package as users get it: an sdist and a wheel built from this directory
(PEP 517, setuptools), the wheel installed into a fresh venv of its own (its
dependencies from PyPI), and the walk example run with that venv's Python
from outside the source tree, so it imports the installed package, not this
checkout. The sdist must hold the stubs and typing marker the wheel has.
"""

from __future__ import annotations

import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest

from .conftest import Server

HERE = Path(__file__).resolve().parents[1]


def test_the_built_wheel_installs_and_runs_the_example(server: Server, tmp_path: Path) -> None:
    dist = tmp_path / "dist"
    subprocess.run(
        [sys.executable, "-m", "build", "--sdist", "--wheel", "--outdir", str(dist), str(HERE)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    wheels = list(dist.glob("semmap_client-*.whl"))
    sdists = list(dist.glob("semmap_client-*.tar.gz"))
    assert len(wheels) == 1 and len(sdists) == 1, list(dist.iterdir())
    with zipfile.ZipFile(wheels[0]) as w:
        names = set(w.namelist())
    for needed in ("semmap_client/py.typed", "semmap_client/pb/session_pb2.py", "semmap_client/pb/session_pb2.pyi"):
        assert needed in names, needed
    metadata = next(n for n in names if n.endswith(".dist-info/METADATA"))
    with zipfile.ZipFile(wheels[0]) as w:
        meta = w.read(metadata).decode()
    assert "License: Apache-2.0" in meta or "License-Expression: Apache-2.0" in meta, meta[:600]
    with tarfile.open(sdists[0]) as t:
        in_sdist = {m.name.split("/", 1)[1] for m in t.getmembers() if "/" in m.name}
    assert "semmap_client/pb/session_pb2.pyi" in in_sdist and "pyproject.toml" in in_sdist

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    subprocess.run(
        [str(py), "-m", "pip", "install", "-q", "--disable-pip-version-check", str(wheels[0])],
        check=True,
        capture_output=True,
        timeout=600,
    )
    example = tmp_path / "walk.py"
    example.write_text((HERE / "examples" / "walk.py").read_text())
    out = subprocess.run(
        [str(py), str(example), server.address], cwd=tmp_path, capture_output=True, text=True, timeout=60, check=True
    )
    assert "loop closed" in out.stdout, out.stdout + out.stderr
    where = subprocess.run(
        [str(py), "-c", "import semmap_client, sys; print(semmap_client.__file__)"],
        cwd=tmp_path, capture_output=True, text=True, check=True,
    ).stdout
    assert str(venv) in where and str(HERE) not in where, where


@pytest.fixture(autouse=True)
def _build_available() -> None:
    # `build` is a pinned dev dependency (pyproject.toml): its absence is a set-up error, not a skip.
    import build  # noqa: F401

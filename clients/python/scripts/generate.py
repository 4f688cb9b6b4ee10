#!/usr/bin/env python3
"""Generate the gRPC stubs of ``semmap_client.pb`` from ``../../proto``.

protoc writes ``from semmap.v1 import types_pb2``: absolute imports of a
top-level ``semmap`` package that would clash with anything else called
``semmap`` and would need ``sys.path`` tricks. The stubs are vendored into
this package instead, so those imports are rewritten to relative ones
(``from . import types_pb2``). The descriptors keep their proto file names
(``semmap/v1/*.proto``), so they match the server's reflection.

Usage::

    python scripts/generate.py            # regenerate semmap_client/pb in place
    python scripts/generate.py --out DIR  # write into DIR (the tests diff it)
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
import tempfile
from pathlib import Path

from grpc_tools import protoc  # type: ignore[import-untyped]

HERE = Path(__file__).resolve().parent
PROTO_ROOT = HERE.parent.parent.parent / "proto"
PACKAGE_OUT = HERE.parent / "semmap_client" / "pb"
IMPORT = re.compile(r"^from semmap\.v1 import (\w+)", re.MULTILINE)
INIT = '"""Generated protobuf and gRPC stubs of semmap.v1 (scripts/generate.py; do not edit)."""\n'


def generate(out: Path) -> list[Path]:
    """Run protoc into ``out`` (flat, with relative imports); return the files written."""
    protos = sorted(str(p.relative_to(PROTO_ROOT)) for p in (PROTO_ROOT / "semmap" / "v1").glob("*.proto"))
    if not protos:
        raise SystemExit(f"no .proto files under {PROTO_ROOT}")
    with tempfile.TemporaryDirectory() as tmp:
        args = [
            "grpc_tools.protoc",
            f"-I{PROTO_ROOT}",
            f"--python_out={tmp}",
            f"--pyi_out={tmp}",
            f"--grpc_python_out={tmp}",
            *protos,
        ]
        if protoc.main(args) != 0:
            raise SystemExit("protoc failed")
        if out.exists():
            shutil.rmtree(out)
        out.mkdir(parents=True)
        written = []
        for src in sorted((Path(tmp) / "semmap" / "v1").iterdir()):
            text = IMPORT.sub(r"from . import \1", src.read_text())
            dst = out / src.name
            dst.write_text(text)
            written.append(dst)
    init = out / "__init__.py"
    init.write_text(INIT)
    return [init, *written]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=PACKAGE_OUT, help="output directory (default: %(default)s)")
    args = parser.parse_args(argv)
    for path in generate(args.out):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())

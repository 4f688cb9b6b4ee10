#!/usr/bin/env python3
"""Run every shell command of every README as written, top to bottom, one shell per README.

Each ```sh block of README.md, clients/*/README.md and fuzz/README.md carries a marker on one of
the three lines above its fence, saying how a reader runs it:

    <!-- readme-check: run -->           in this README's shell, in order (cd, venvs and variables
                                         carry over to the next block, as in one terminal)
    <!-- readme-check: serve PORT -->    a server the reader leaves running in another terminal:
                                         started from this README's shell at this point, and the
                                         next block waits until it answers HTTP GET / on
                                         127.0.0.1:PORT (200); stopped when the README is done
    <!-- readme-check: skip REASON -->   not run here; REASON says what runs it instead

A block without a marker fails the check, so a new command cannot be left out by accident. Each
README's shell starts at the repository root with `set -euo pipefail`, the built `semmap` first
on PATH (the READMEs' "the server from this repository"), and a fresh /tmp/semmap-data; a failing
command fails the run naming its README and line. Everything started is killed at the end (the
shell runs in its own process group).

Usage: python3 .ci/readme.py [README ...]   (from anywhere; default: all of them)
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
READMES = ["README.md", "clients/python/README.md", "clients/typescript/README.md", "clients/web/README.md", "fuzz/README.md"]
MARKER = re.compile(r"<!--\s*readme-check:\s*(run|serve\s+(\d+)|skip\s+(.+?))\s*-->")
TIMEOUT_S = 1800


@dataclass
class Block:
    readme: str
    line: int  # of the opening fence, 1-based
    text: str
    kind: str  # run | serve | skip
    port: int = 0
    reason: str = ""


def blocks(readme: str) -> list[Block]:
    lines = (ROOT / readme).read_text().splitlines()
    out: list[Block] = []
    i = 0
    while i < len(lines):
        if lines[i].strip() != "```sh":
            i += 1
            continue
        start = i
        body: list[str] = []
        i += 1
        while i < len(lines) and lines[i].strip() != "```":
            body.append(lines[i])
            i += 1
        i += 1
        marker = None
        for above in lines[max(0, start - 3) : start]:
            marker = MARKER.search(above) or marker
        if marker is None:
            raise SystemExit(
                f"{readme}:{start + 1}: a ```sh block without a <!-- readme-check: run|serve PORT|skip REASON --> marker"
            )
        kind = marker[1].split()[0]
        out.append(
            Block(readme, start + 1, "\n".join(body), kind, int(marker[2] or 0), (marker[3] or "").strip())
        )
    return out


def script(readme: str, bs: list[Block], log_dir: Path) -> str:
    """The README's shell: its blocks in order, servers in the background with a wait after."""
    parts = [
        "set -euo pipefail",
        f"cd {sh_quote(str(ROOT))}",
        # Waits until 127.0.0.1:$1 answers GET / with 200, or fails after $2 s naming the log.
        'readme_wait() { local i; for ((i = 0; i < $2; i++)); do '
        'if curl -sf -o /dev/null "http://127.0.0.1:$1/"; then return 0; fi; '
        'if ! kill -0 "$3" 2>/dev/null; then echo "readme: the server of $4 exited; its output:" >&2; cat "$5" >&2; return 1; fi; '
        'sleep 1; done; echo "readme: nothing answered on 127.0.0.1:$1 after $2 s ($4); its output:" >&2; cat "$5" >&2; return 1; }',
    ]
    for b in bs:
        where = f"{b.readme}:{b.line}"
        if b.kind == "skip":
            parts.append(f"echo {sh_quote(f'-- {where}: not run here: {b.reason}')}")
            continue
        parts.append(f"echo {sh_quote(f'-- {where}')}")
        if b.kind == "run":
            parts.append(b.text)
        else:
            log = log_dir / f"{Path(b.readme).parent.name or 'root'}-{b.line}.log"
            parts.append(f"( {b.text}\n) > {sh_quote(str(log))} 2>&1 &")
            parts.append(f"readme_wait {b.port} {TIMEOUT_S} $! {sh_quote(where)} {sh_quote(str(log))}")
    return "\n".join(parts) + "\n"


def sh_quote(s: str) -> str:
    return "'" + s.replace("'", "'\\''") + "'"


def run(readme: str) -> bool:
    bs = blocks(readme)
    ran = sum(b.kind != "skip" for b in bs)
    print(f"== {readme}: {ran} of {len(bs)} blocks run", flush=True)
    target = Path(os.environ.get("CARGO_TARGET_DIR") or Path.home() / ".cache" / "semmap-target")
    env = {**os.environ, "PATH": f"{target / 'debug'}{os.pathsep}{os.environ['PATH']}"}
    shutil.rmtree("/tmp/semmap-data", ignore_errors=True)
    with tempfile.TemporaryDirectory(prefix="semmap-readme-") as tmp:
        text = script(readme, bs, Path(tmp))
        started = time.monotonic()
        proc = subprocess.Popen(["bash", "-c", text], cwd=ROOT, env=env, start_new_session=True)
        try:
            rc = proc.wait(timeout=TIMEOUT_S)
        except subprocess.TimeoutExpired:
            rc = -1
            print(f"readme: {readme} did not finish in {TIMEOUT_S} s", file=sys.stderr)
        finally:
            # The servers the README started (and anything they started).
            try:
                os.killpg(proc.pid, signal.SIGTERM)
                time.sleep(2)
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait()
    elapsed = time.monotonic() - started
    if rc != 0:
        print(f"FAIL {readme}: a command exited {rc} (the last '-- README:line' above is the block) after {elapsed:.0f} s", file=sys.stderr)
        return False
    print(f"ok   {readme} in {elapsed:.0f} s", flush=True)
    return True


def main() -> int:
    if not shutil.which("curl"):
        print("readme: curl not found (.ci/setup.sh with SEMMAP_NEED_CONTAINER=1 installs it)", file=sys.stderr)
        return 1
    names = sys.argv[1:] or READMES
    results = [run(r) for r in names]
    return 0 if all(results) else 1


if __name__ == "__main__":
    sys.exit(main())

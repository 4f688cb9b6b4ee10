#!/usr/bin/env python3
"""Walk the same loop as walk.py with the asyncio client, one step at a time.

Start a server first::

    semmap serve --listen 127.0.0.1:50051 --data-dir /tmp/semmap-data

then run ``python examples/walk_async.py 127.0.0.1:50051``.

An ``AsyncWalker`` keeps one Walk stream open and waits for each answer
before the next step, as an app that reacts to where it is would: here it
watches for the loop closing, and a mistyped word on the way is answered
with its error while the walk goes on.
"""

from __future__ import annotations

import argparse
import asyncio
import math

from semmap_client import Leg, SemmapError
from semmap_client.aio import AsyncClient

ROUND = [
    (("bakery",), ()),
    (("church",), (Leg(0.0, 100.0),)),
    (("chemist",), (Leg(math.pi / 2, 100.0),)),
    (("pizzzeria",), (Leg(math.pi, 100.0),)),  # mistyped: refused, nothing changes
    (("pizzeria",), (Leg(math.pi, 100.0),)),
    (("traffic lights",), (Leg(3 * math.pi / 2, 100.0),)),
]


async def main(target: str) -> int:
    async with AsyncClient(target) as client:
        await client.wait_ready()
        session = await client.create_session("urban", language="en")
        print(f"session {session.id} on {session.ontology} v{session.ontology_version}")
        async with client.walker(session.id) as walker:
            for labels, legs in ROUND:
                try:
                    step = await walker.step(labels, legs=legs)
                except SemmapError as err:
                    print(f"said {', '.join(labels)!r}: refused, {err.code.name}")
                    continue
                what = "new place" if step.created else ("loop closed" if step.loop_closed else "same place")
                print(f"step {step.step}: said {', '.join(labels)!r} -> place {step.place_id}, {what}")
                if step.loop_closed:
                    print(f"back at place {step.place_id} after {step.step} steps")
                    break
        m = await client.get_map(session.id)
        print(f"{len(m.places)} places mapped")
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("target", nargs="?", default="127.0.0.1:50051", help="host:port of semmap serve")
    try:
        raise SystemExit(asyncio.run(main(parser.parse_args().target)))
    except SemmapError as err:
        raise SystemExit(f"semmap: {err}") from None

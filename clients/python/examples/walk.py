#!/usr/bin/env python3
"""Walk a short loop on the urban ontology and ask the map about it.

Start a server first::

    semmap serve --listen 127.0.0.1:50051 --data-dir /tmp/semmap-data

then run ``python examples/walk.py 127.0.0.1:50051``.

The walker goes round a block (bakery, church, chemist, pizzeria) and comes
back to the bakery, where it says "traffic lights": the server recognises the
place from the motion even though the words differ, and closes the loop.
"""

from __future__ import annotations

import argparse
import math

from semmap_client import Client, Leg, Observation, SemmapError

LOOP = [
    Observation(labels=("bakery",)),
    Observation(labels=("church",), legs=(Leg(0.0, 100.0),)),
    Observation(labels=("chemist",), legs=(Leg(math.pi / 2, 100.0),)),
    Observation(labels=("pizzeria",), legs=(Leg(math.pi, 100.0),)),
    Observation(labels=("traffic lights",), legs=(Leg(3 * math.pi / 2, 100.0),)),
    Observation(labels=("Chiesa",), legs=(Leg(0.0, 100.0),)),
]

QUERY = """
PREFIX smm: <https://w3id.org/semmap/vocab#>
PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>
SELECT ?id ?label WHERE {
  ?place a smm:Place ; smm:placeId ?id ; a ?class .
  FILTER(?class != smm:Place)
  ?class rdfs:label ?label . FILTER(lang(?label) = "en")
} ORDER BY ?id ?label
"""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("target", nargs="?", default="127.0.0.1:50051", help="host:port of semmap serve")
    args = parser.parse_args()

    with Client(args.target) as client:
        client.wait_ready()
        session = client.create_session("urban", language="en")
        print(f"session {session.id} on {session.ontology} v{session.ontology_version}")
        for obs, step in zip(LOOP, client.walk(session.id, LOOP)):
            if isinstance(step, SemmapError):
                # A refused step (say, a mistyped label) changed nothing; the walk goes on.
                print(f"said {', '.join(obs.labels)!r}: refused, {step.code.name}: {step.message}")
                continue
            what = "new place" if step.created else ("loop closed" if step.loop_closed else "same place")
            print(
                f"step {step.step}: said {', '.join(obs.labels)!r} -> place {step.place_id} "
                f"at ({step.position.x_m:.0f}, {step.position.y_m:.0f}) m, {what}"
            )
            posterior = ", ".join(f"p{h.place_id}={h.posterior:.3f}" for h in step.top)
            print(f"    posterior: {posterior or '-'}; not yet mapped={step.new_place_probability:.3f}")

        m = client.get_map(session.id)
        here = m.place(m.current_place_id)
        print(f"the walker is at place {here.id}: {', '.join(here.labels)} (belief {here.belief:.3f})")

        print("SPARQL: what is at each place")
        for row in client.select(QUERY, sessions=[session.id], ontologies=["urban"]):
            print(f"    place {row['id']}: {row['label']}")
    return 0


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except SemmapError as err:
        raise SystemExit(f"semmap: {err}") from None

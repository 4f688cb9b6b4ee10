/**
 * Walk a short loop on the urban ontology over gRPC from Node, then ask the
 * map with SPARQL. Start `semmap serve --listen 127.0.0.1:50051 --data-dir /tmp/semmap-data`,
 * then `npm run example -- http://127.0.0.1:50051`.
 */
import { SemmapError } from "../src/index.js";
import { connectNode } from "../src/node.js";

const baseUrl = process.argv[2] ?? "http://127.0.0.1:50051";
const client = connectNode(baseUrl);

const loop = [
  { labels: ["bakery"] },
  { labels: ["church"], legs: [{ headingRad: 0, distanceM: 100 }] },
  { labels: ["chemist"], legs: [{ headingRad: Math.PI / 2, distanceM: 100 }] },
  { labels: ["pizzeria"], legs: [{ headingRad: Math.PI, distanceM: 100 }] },
  { labels: ["traffic lights"], legs: [{ headingRad: (3 * Math.PI) / 2, distanceM: 100 }] },
];

try {
  const session = await client.createSession("urban", { language: "en" });
  console.log(`session ${session.id} on ${session.ontology} v${session.ontologyVersion}`);
  for await (const step of client.walk(session.id, loop)) {
    if (step instanceof SemmapError) {
      // A refused step (say, a mistyped label) changed nothing; the walk goes on.
      console.log(`refused: ${step.codeName}: ${step.reason}`);
      continue;
    }
    const what = step.created ? "new place" : step.loopClosed ? "loop closed" : "same place";
    const posterior = step.top.map((h) => `p${h.placeId}=${h.posterior.toFixed(3)}`).join(", ") || "-";
    console.log(`step ${step.step}: place ${step.placeId} at (${step.position.x.toFixed(0)}, ${step.position.y.toFixed(0)}) m, ${what}; posterior ${posterior}`);
  }
  const map = await client.getMap(session.id);
  const here = map.places.find((p) => p.id === map.currentPlaceId);
  console.log(`the walker is at place ${here?.id}: ${here?.classes.map((c) => c.class.label).join(", ")}`);
  const rows = await client.select(
    "PREFIX smm: <https://w3id.org/semmap/vocab#> SELECT ?id (COUNT(?u) AS ?words) WHERE { ?p smm:placeId ?id ; smm:utterance ?u } GROUP BY ?id ORDER BY ?id",
    { sessions: [session.id] },
  );
  for (const r of rows) console.log(`place ${r.id?.value}: ${r.words?.value} word(s) said`);
} catch (err) {
  if (err instanceof SemmapError) {
    console.error(`semmap: ${err.message}`);
    process.exit(1);
  }
  throw err;
}

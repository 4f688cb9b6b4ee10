/**
 * The wrapper against the real server, over both Node transports: gRPC
 * (HTTP/2) and gRPC-Web (HTTP/1.1). Every test runs on each.
 */
import assert from "node:assert/strict";
import { readFileSync } from "node:fs";
import { join } from "node:path";
import { after, before, describe, test } from "node:test";

import { create, fromBinary, isFieldSet, toBinary } from "@bufbuild/protobuf";
import { FeatureSet_FieldPresence } from "@bufbuild/protobuf/wkt";
import type { Interceptor, Transport } from "@connectrpc/connect";

import {
  Code,
  DecisionRule,
  LikelihoodModel,
  MapFormat,
  RelationKind,
  ResultFormat,
  SESSION_HEADER,
  SemmapClient,
  SemmapError,
  type EngineParams,
  type Observation,
  type Step,
} from "../src/index.js";
import { EngineParamsSchema } from "../src/gen/semmap/v1/session_pb.js";
import { grpcTransport, grpcWebTransport, type NodeConnectOptions } from "../src/node.js";
import { SQUARE_WALK, TESTDATA, startServer, type RunningServer } from "./server.js";

const SMM = "PREFIX smm: <https://w3id.org/semmap/vocab#>\n";

const GARDEN = `
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
@prefix owl: <http://www.w3.org/2002/07/owl#> .
@prefix g: <https://example.org/garden#> .
<https://example.org/garden> a owl:Ontology .
g:Plant a owl:Class ; rdfs:label "plant"@en .
g:Tree a owl:Class ; rdfs:subClassOf g:Plant ; rdfs:label "tree"@en .
g:Oak a owl:Class ; rdfs:subClassOf g:Tree ; rdfs:label "oak"@en .
g:Pine a owl:Class ; rdfs:subClassOf g:Tree ; rdfs:label "pine"@en .
`;

/**
 * For every field of semmap.v1.EngineParams (by proto name): a valid value
 * other than the server's default, and where the server's JSON of the engine
 * struct (SessionInfo.paramsJson) shows it when that is not `[name]` and the
 * value itself. The tests walk EngineParamsSchema.fields, the descriptor, so
 * a field added to the proto fails them until it has an entry here.
 */
const EVERY_FIELD: Record<string, { value: unknown; json?: [path: string[], value: unknown] }> = {
  semantic: { value: false },
  sigma0_m: { value: 2.5 },
  sigma_per_m: { value: 0.2 },
  gate_sigmas: { value: 2.5 },
  threshold: { value: 0.4 },
  rule: { value: DecisionRule.EXISTING_MASS, json: [["rule"], "existing_mass"] },
  // The likelihood table is one tagged object in the engine struct.
  likelihood_model: { value: LikelihoodModel.HOP_DECAY, json: [["likelihoods", "model"], "hop_decay"] },
  same: { value: 0.9, json: [["likelihoods", "same"], 0.9] },
  // parent_child is the per-hop decay under HOP_DECAY.
  parent_child: { value: 0.6, json: [["likelihoods", "decay"], 0.6] },
  sibling: { value: 0.3, json: [["likelihoods", "sibling"], 0.3] },
  unrelated: { value: 0.04, json: [["likelihoods", "unrelated"], 0.04] },
  new_place_likelihood: { value: 0.03 },
  top_k: { value: 3 },
  heading_gain: { value: 0.25 },
  prune_below: { value: 1e-6 },
  heading_sd_rad: { value: 0.1 },
  run_sigma_scale: { value: 0.5 },
  keep_belief_on_create: { value: true },
  new_place_sigmas: { value: 2.0 },
  map_optimisation: { value: true },
  heading_drift_sd_rad: { value: 0.03 },
  length_sd: { value: 0.05 },
};

/** EngineParams with every descriptor field set from EVERY_FIELD, under its generated (camelCase) name. */
function everyFieldParams(): EngineParams {
  const init: Record<string, unknown> = {};
  for (const f of EngineParamsSchema.fields) {
    const entry = EVERY_FIELD[f.name];
    assert.ok(entry, `EVERY_FIELD has no value for EngineParams.${f.name}: a new proto field needs one (and a test of its JSON)`);
    init[f.localName] = entry.value;
  }
  return init as EngineParams;
}

function dig(doc: unknown, path: string[]): unknown {
  return path.reduce<unknown>((o, k) => (o !== null && typeof o === "object" ? (o as Record<string, unknown>)[k] : undefined), doc);
}

test("EngineParams: every descriptor field can say 'server default' and survives the binary wire", () => {
  assert.deepEqual(Object.keys(EVERY_FIELD).sort(), EngineParamsSchema.fields.map((f) => f.name).sort(), "EVERY_FIELD is the proto's fields");
  for (const f of EngineParamsSchema.fields) {
    if (f.fieldKind === "enum") {
      // Enums default to their zero value, UNSPECIFIED, which the server reads as its default.
      assert.equal(f.enum.values[0]?.number, 0, f.name);
      assert.ok(f.enum.values[0]?.name.endsWith("_UNSPECIFIED"), f.name);
      assert.notEqual(EVERY_FIELD[f.name]?.value, 0, `${f.name}: the test value must not be the default`);
    } else {
      // A scalar must be `optional`: with implicit presence 0/false could not be sent.
      assert.equal(f.fieldKind, "scalar", `${f.name} is a ${f.fieldKind}: the wrapper handles scalars and enums`);
      assert.equal(f.presence, FeatureSet_FieldPresence.EXPLICIT, `${f.name} is not optional in the proto`);
    }
  }
  const params = everyFieldParams();
  const back = fromBinary(EngineParamsSchema, toBinary(EngineParamsSchema, create(EngineParamsSchema, params)));
  const init = params as Record<string, unknown>;
  for (const f of EngineParamsSchema.fields) {
    assert.ok(isFieldSet(back, f), `${f.name} was not sent`);
    assert.equal((back as unknown as Record<string, unknown>)[f.localName], init[f.localName], f.name);
  }
  // Nothing given, nothing sent: every field takes the server's default.
  assert.equal(toBinary(EngineParamsSchema, create(EngineParamsSchema, {})).length, 0);
});

let server: RunningServer;
before(async () => {
  server = await startServer();
});
after(async () => {
  await server?.stop();
});

async function rejectsWith(p: Promise<unknown>, code: Code, needle: string): Promise<SemmapError> {
  try {
    await p;
  } catch (err) {
    assert.ok(err instanceof SemmapError, `not a SemmapError: ${String(err)}`);
    assert.equal(err.codeName, Code[code], err.message);
    assert.ok(err.reason.includes(needle), `${JSON.stringify(err.reason)} does not mention ${needle}`);
    return err;
  }
  assert.fail(`expected ${Code[code]}`);
}

async function walkSquare(c: SemmapClient, id: string, steps = SQUARE_WALK): Promise<Step[]> {
  await c.createSession("urban", { sessionId: id, language: "en" });
  const out: Step[] = [];
  for (const s of steps) out.push(await c.localize(id, s));
  return out;
}

/** One call as a transport sent it: the method (`GetMap`) and the two headers that matter here. */
interface SentCall {
  method: string;
  session: string | null;
  authorization: string | null;
}

// Every call about one session, then the calls about none.
const SESSION_CALLS = [
  "CreateSession", "GetSession", "MigrateSession", "DeleteSession", "Localize", "Walk",
  "GetMap", "WatchSession", "ExportMap", "ImportMap",
];
const OTHER_CALLS = [
  "ListOntologies", "GetOntology", "LoadOntology", "DeleteOntology", "ResolveLabel",
  "Relate", "Likelihood", "ListSessions", "Query",
];

/**
 * Walks through every call of the wrapper over a transport with a recording
 * interceptor (given by the `interceptors` option, so it runs after the
 * token's and sees each header as sent), checking after each call that it
 * carried SESSION_HEADER with its session's id, or none for a call about
 * no single session, and the token's authorization when there is one.
 */
async function checkSessionHeaders(
  makeTransport: (baseUrl: string, opts?: NodeConnectOptions) => Transport,
  baseUrl: string,
  prefix: string,
  token?: string,
): Promise<void> {
  const sent: SentCall[] = [];
  const record: Interceptor = (next) => async (req) => {
    sent.push({ method: req.method.name, session: req.header.get(SESSION_HEADER), authorization: req.header.get("authorization") });
    return next(req);
  };
  const c = new SemmapClient(makeTransport(baseUrl, { token, interceptors: [record] }));
  let seen = 0;
  const checked = new Set<string>();
  const expect = (method: string, session: string | null) => {
    const fresh = sent.slice(seen);
    seen = sent.length;
    assert.ok(fresh.length > 0, `no ${method} call was sent`);
    for (const call of fresh) {
      assert.deepEqual(call, { method, session, authorization: token ? `Bearer ${token}` : null });
    }
    checked.add(method);
  };
  // alice-like tenants are no admins: an ontology is refused them, after it was sent as any call.
  const admin = async (call: Promise<unknown>) => {
    try {
      await call;
    } catch (err) {
      assert.ok(token && err instanceof SemmapError && err.code === Code.PermissionDenied, String(err));
    }
  };
  const sid = `${prefix}-hdr`;
  const copy = `${prefix}-hdr-copy`;
  await c.createSession("urban", { sessionId: sid, language: "en" });
  expect("CreateSession", sid);
  await c.getSession(sid);
  expect("GetSession", sid);
  await c.localize(sid, SQUARE_WALK[0]!);
  expect("Localize", sid);
  const walked: (Step | SemmapError)[] = [];
  for await (const s of c.walk(sid, SQUARE_WALK.slice(1, 3))) walked.push(s);
  assert.equal(walked.length, 2);
  expect("Walk", sid);
  await c.getMap(sid);
  expect("GetMap", sid);
  const stop = new AbortController();
  for await (const m of c.watch(sid, { signal: stop.signal })) {
    assert.equal(m.steps, 3);
    stop.abort();
  }
  expect("WatchSession", sid);
  const ttl = await c.exportMap(sid);
  expect("ExportMap", sid);
  await c.importMap(ttl.content, "urban", { sessionId: copy });
  expect("ImportMap", copy);
  await c.migrateSession(sid);
  expect("MigrateSession", sid);
  await c.deleteSession(copy);
  expect("DeleteSession", copy);
  // An id the server makes up is not known yet: no header.
  const made = await c.createSession("urban");
  expect("CreateSession", null);
  const imported = await c.importMap(ttl.content, "urban");
  expect("ImportMap", null);
  await c.deleteSession(made.id);
  expect("DeleteSession", made.id);
  await c.deleteSession(imported.id);
  expect("DeleteSession", imported.id);
  // An id that is no header value (not printable ASCII) goes without one, refused by the server.
  for (const bad of ["café", "tab\there", "del\x7f"]) {
    await rejectsWith(c.getSession(bad), Code.InvalidArgument, "session_id");
    expect("GetSession", null);
  }

  await c.listOntologies();
  expect("ListOntologies", null);
  await c.getOntology("urban");
  expect("GetOntology", null);
  await admin(c.loadOntology(`${prefix}-hdr-garden`, GARDEN, { fileName: "garden.ttl" }));
  expect("LoadOntology", null);
  await c.resolveLabel("urban", "bakery");
  expect("ResolveLabel", null);
  await c.relate("urban", "bakery", "shop");
  expect("Relate", null);
  await c.likelihood("urban", "bakery", ["shop"]);
  expect("Likelihood", null);
  await admin(c.deleteOntology(`${prefix}-hdr-garden`));
  expect("DeleteOntology", null);
  const ids: string[] = [];
  for await (const s of c.listSessions()) ids.push(s.id);
  assert.ok(ids.includes(sid));
  expect("ListSessions", null);
  // A query of this one session still goes round robin: Query names none.
  assert.equal((await c.select(SMM + "SELECT ?p WHERE { ?p a smm:Place }", { sessions: [sid] })).length, 3);
  expect("Query", null);
  assert.deepEqual([...checked].sort(), [...SESSION_CALLS, ...OTHER_CALLS].sort());
}

for (const [name, makeTransport] of [
  ["grpc", grpcTransport],
  ["grpc-web", grpcWebTransport],
] as const) {
  describe(`over ${name}`, () => {
    let c: SemmapClient;
    const id = (s: string) => `${name}-${s}`;
    before(() => {
      c = new SemmapClient(makeTransport(server.baseUrl));
    });

    test("ontologies: list, get, load, relate, likelihood, resolve, delete", async () => {
      const names = (await c.listOntologies()).map((o) => o.name);
      assert.ok(names.includes("urban") && names.includes("indoor"), names.join());
      assert.ok((await c.getOntology("urban")).classCount > 10);

      const garden = await c.loadOntology(id("garden"), GARDEN, { fileName: "garden.ttl" });
      assert.deepEqual([garden.version, garden.classCount], [1, 4]);
      const sib = await c.relate(id("garden"), "oak", "pine");
      assert.equal(sib.relation.kind, RelationKind.SIBLING);
      const desc = await c.relate(id("garden"), "oak", "plant");
      assert.deepEqual(desc.relation, { kind: RelationKind.DESCENDANT, hops: 2 });
      assert.equal(await c.deleteOntology(id("garden")), 1);
      await rejectsWith(c.getOntology(id("garden")), Code.NotFound, id("garden"));

      const r = await c.relate("urban", "supermarket", "bakery");
      assert.deepEqual([r.a.label, r.b.label, r.relation.kind, r.likelihood], ["Supermarket", "Bakery", RelationKind.SIBLING, 0.25]);
      const lk = await c.likelihood("urban", "supermarket", ["church", "bakery"]);
      assert.deepEqual(lk.perClass, [0.05, 0.25]);
      assert.equal(lk.matched.label, "Bakery");
      assert.equal((await c.resolveLabel("urban", "chemist"))[0]?.label, "Pharmacy");

      // A word two namespaces share: the preferred one's, or refused when none decides.
      const shared =
        "@prefix b: <https://example.org/building#> .\n@prefix rec: <https://example.org/rec#> .\n" +
        "@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n@prefix owl: <http://www.w3.org/2002/07/owl#> .\n" +
        'b:Location a owl:Class . b:Room rdfs:subClassOf b:Location ; rdfs:label "room"@en .\n' +
        'b:Zone1 rdfs:subClassOf b:Location ; rdfs:label "zone"@en . b:Zone2 rdfs:subClassOf b:Location ; rdfs:label "zone"@en .\n' +
        'rec:Space a owl:Class . rec:Room rdfs:subClassOf rec:Space ; rdfs:label "room"@en .\n';
      const own = await c.loadOntology(id("shared"), shared, { fileName: "s.ttl" });
      assert.deepEqual(own.preferredNamespaces, ["https://example.org/building#"]);
      const room = await c.resolveLabel(id("shared"), "room");
      assert.deepEqual([room[0]?.iri, room.ambiguous], ["https://example.org/building#Room", 0]);
      assert.equal((await c.resolveLabel(id("shared"), "zone")).ambiguous, 2);
      await rejectsWith(c.relate(id("shared"), "zone", "room"), Code.FailedPrecondition, "building#Zone1");
      const rec = await c.loadOntology(id("shared-rec"), shared, { fileName: "s.ttl", preferredNamespaces: ["https://example.org/rec#"] });
      assert.deepEqual(rec.preferredNamespaces, ["https://example.org/rec#"]);
      assert.equal((await c.resolveLabel(id("shared-rec"), "room"))[0]?.iri, "https://example.org/rec#Room");
      await c.deleteOntology(id("shared"));
      await c.deleteOntology(id("shared-rec"));
      await rejectsWith(c.loadOntology("broken", "@prefix ex: <http://e/> .\nex:a ex:b .\n", { fileName: "b.ttl" }), Code.InvalidArgument, "line 2");
    });

    test("localize the square walk, then the map", async () => {
      const steps = await walkSquare(c, id("square"));
      assert.deepEqual(
        steps.map((s) => s.created),
        [true, true, true, true, false, false, false, false, false, true],
      );
      assert.equal(steps.filter((s) => s.loopClosed).length, 5);
      assert.equal(steps[4]?.placeId, 1);
      assert.equal(steps[5]?.top[0]?.matches[0]?.relation.kind, RelationKind.SAME);
      assert.equal(steps[6]?.top[0]?.matches[0]?.matched?.label, "Pharmacy");
      assert.equal(steps.at(-1)?.step, 10);

      const m = await c.getMap(id("square"));
      assert.equal(m.places.length, 5);
      assert.deepEqual([m.currentPlaceId, m.steps], [5, 10]);
      const p1 = m.places.find((p) => p.id === 1)!;
      assert.deepEqual(p1.classes.map((x) => x.class.label).sort(), ["Bakery", "Traffic lights"]);
      assert.equal(p1.visits, 3);
      const total = m.places.reduce((s, p) => s + p.belief, 0);
      assert.ok(Math.abs(total - 1) < 1e-6, `beliefs sum to ${total}`);
    });

    test("displacement odometry", async () => {
      await c.createSession("urban", { sessionId: id("disp") });
      await c.localize(id("disp"), { labels: ["bakery"] });
      const s = await c.localize(id("disp"), { labels: ["church"], displacement: { dx: 0, dy: 100 } });
      assert.deepEqual([s.created, s.position.x, s.position.y], [true, 0, 100]);
      await assert.rejects(
        c.localize(id("disp"), { labels: ["x"], displacement: { dx: 1, dy: 1 }, legs: [{ headingRad: 0, distanceM: 1 }] }),
        TypeError,
      );
    });

    test("a query with a step's commit token sees the step; a bad token is INVALID_ARGUMENT", async () => {
      await c.createSession("urban", { sessionId: id("tok") });
      const steps = [await c.localize(id("tok"), { labels: ["bakery"] })];
      steps.push(await c.localize(id("tok"), { labels: ["church"], displacement: { dx: 0, dy: 100 } }));
      assert.ok(steps.every((s) => s.commitToken.startsWith(`${id("tok")}@`)), JSON.stringify(steps.map((s) => s.commitToken)));
      const q = SMM + "SELECT ?n WHERE { ?m smm:steps ?n }";
      const rows = await c.select(q, { sessions: [id("tok")], commitTokens: steps.map((s) => s.commitToken) });
      assert.deepEqual(rows.map((r) => Number(r.n?.value)), [2]);
      await rejectsWith(c.select(q, { sessions: [id("tok")], commitTokens: ["nope"] }), Code.InvalidArgument, "commit_tokens[0]");
    });

    test("map optimisation: a closing step says which places moved, and the stored map follows", async () => {
      // A 100 m square walked twice, the dead-reckoned heading drifting 4° further anticlockwise every leg.
      const corners = ["bakery", "church", "pharmacy", "supermarket"];
      await c.createSession("urban", { sessionId: id("opt"), params: { mapOptimisation: true, gateSigmas: 4 }, language: "en" });
      const steps = [];
      for (let k = 0; k < 9; k++) {
        const headingRad = ((k - 1) * Math.PI) / 2 + ((4 * Math.PI) / 180) * k;
        steps.push(await c.localize(id("opt"), { labels: [corners[k % 4]!], legs: k ? [{ headingRad, distanceM: 100 }] : [] }));
      }
      const closing = steps[4]!;
      assert.deepEqual([closing.placeId, closing.created, closing.loopClosed, closing.closure?.accepted], [1, false, true, true]);
      assert.ok(closing.moved.length > 0 && closing.moved.every((m) => m.placeId > 1), JSON.stringify(closing.moved));
      assert.deepEqual([steps[1]!.closure, steps[1]!.moved], [undefined, []]);
      const said = new Map<number, { x: number; y: number }>();
      for (const s of steps) for (const m of s.moved) said.set(m.placeId, m.position);
      const stored = await c.getMap(id("opt"));
      for (const [placeId, at] of said) {
        const p = stored.places.find((q) => q.id === placeId)!;
        assert.deepEqual(p.position, at, `place ${placeId}`);
      }
    });

    test("a reported odometry accuracy sets the motion spread", async () => {
      // Back to the bakery, dead reckoning 20 m short: the fixed slope (σ = 11 m) recognises it, a
      // walker reporting 1 mrad and 0.5 m (σ ≈ 3.2 m) puts it beyond the 3σ gate: a new place.
      const walk = async (sid: string, sd?: { headingSdRad: number; distanceSdM: number }) => {
        await c.createSession("urban", { sessionId: sid, language: "en" });
        return [
          await c.localize(sid, { labels: ["bakery"] }),
          await c.localize(sid, { labels: ["church"], legs: [{ headingRad: 0, distanceM: 100, ...sd }] }),
          await c.localize(sid, { labels: ["bakery"], legs: [{ headingRad: Math.PI, distanceM: 80, ...sd }] }),
        ];
      };
      const fixed = await walk(id("sd-fixed"));
      assert.deepEqual([fixed[2]!.created, fixed[2]!.placeId], [false, 1]);
      const tight = await walk(id("sd-tight"), { headingSdRad: 0.001, distanceSdM: 0.5 });
      assert.deepEqual([tight[2]!.created, tight[2]!.placeId, tight[2]!.top.length], [true, 3, 0]);
      await rejectsWith(
        c.localize(id("sd-fixed"), { labels: ["bakery"], legs: [{ headingRad: 0, distanceM: 10, headingSdRad: -0.1 }] }),
        Code.InvalidArgument,
        "legs[0].heading_sd_rad = -0.1",
      );
      assert.equal((await c.getSession(id("sd-fixed"))).steps, 3);
    });

    test("export in every format and import", async () => {
      await walkSquare(c, id("export"));
      const ttl = await c.exportMap(id("export"));
      assert.equal(ttl.mediaType, "text/turtle");
      assert.ok(ttl.text.includes("semmap"));
      assert.equal((await c.exportMap(id("export"), MapFormat.JSON_LD)).mediaType, "application/ld+json");
      const geo = JSON.parse((await c.exportMap(id("export"), MapFormat.GEOJSON)).text) as {
        features: { geometry: { type: string } }[];
      };
      assert.equal(geo.features.filter((f) => f.geometry.type === "Point").length, 5);
      const saved = await c.importMap(ttl.content, "urban", { sessionId: id("saved"), startPlaceId: 1 });
      assert.equal(saved.placeCount, 5);
      const r = await c.localize(id("saved"), { labels: ["church"], legs: [{ headingRad: 0, distanceM: 101 }] });
      assert.deepEqual([r.placeId, r.created, r.loopClosed], [2, false, true]);
    });

    test("a georeferenced session: WGS 84 GeoJSON, the origin kept by get and import", async () => {
      const origin = { latitudeDeg: 44.40725, longitudeDeg: 8.93389, yAxisBearingDeg: 30 };
      const info = await c.createSession("urban", { sessionId: id("geo"), origin });
      assert.deepEqual(info.origin, { ...origin, altitudeM: 0 });
      for (const o of [
        { labels: ["bakery"] },
        { labels: ["church"], legs: [{ headingRad: 0.02, distanceM: 100 }] },
        { labels: ["chemist"], legs: [{ headingRad: 1.6, distanceM: 101 }] },
      ])
        await c.localize(id("geo"), o);
      const geo = JSON.parse((await c.exportMap(id("geo"), MapFormat.GEOJSON)).text) as {
        bbox: number[];
        features: { geometry: { type: string; coordinates: number[] }; properties: { x_m?: number } }[];
      };
      const points = geo.features.filter((f) => f.geometry.type === "Point");
      assert.equal(points.length, 3);
      for (const p of points) {
        const [lon, lat] = p.geometry.coordinates as [number, number];
        // ~140 m from the origin at most: within 0.002 degrees.
        assert.ok(Math.abs(lat - 44.40725) < 0.002 && Math.abs(lon - 8.93389) < 0.003, `${lon} ${lat}`);
        assert.equal(typeof p.properties.x_m, "number");
      }
      assert.equal(geo.bbox.length, 4);
      const ttl = await c.exportMap(id("geo"));
      assert.ok(ttl.text.includes("asWKT"));
      const kept = await c.importMap(ttl.content, "urban", { sessionId: id("geo-kept") });
      assert.deepEqual(kept.origin, info.origin);
      assert.equal((await c.createSession("urban", { sessionId: id("geo-none") })).origin, undefined);
      await rejectsWith(
        c.createSession("urban", { origin: { latitudeDeg: 0, longitudeDeg: 200 } }),
        Code.InvalidArgument,
        "origin: longitude_deg = 200",
      );
    });

    test("sessions: params, get, list in pages, delete", async () => {
      const info = await c.createSession("urban", { sessionId: id("s"), params: { threshold: 0.3, topK: 2 }, language: "it" });
      assert.deepEqual([info.id, info.language, info.params.threshold, info.params.top_k], [id("s"), "it", 0.3, 2]);
      assert.equal((await c.getSession(id("s"))).graphIri, `urn:semmap:session:${id("s")}`);
      const ids: string[] = [];
      for await (const s of c.listSessions(2)) ids.push(s.id);
      assert.ok(ids.includes(id("s")));
      assert.deepEqual(ids, [...ids].sort());
      await c.deleteSession(id("s"));
      await rejectsWith(c.getSession(id("s")), Code.NotFound, id("s"));
      await rejectsWith(c.createSession("urban", { params: { threshold: 1.5 } }), Code.InvalidArgument, "threshold");
    });

    test("params: every EngineParams field reaches the engine", async () => {
      const info = await c.createSession("urban", { sessionId: id("every"), params: everyFieldParams() });
      const topLevel = new Set<string>();
      for (const f of EngineParamsSchema.fields) {
        const entry = EVERY_FIELD[f.name]!;
        const [path, expected] = entry.json ?? [[f.name], entry.value];
        assert.deepEqual(dig(info.params, path), expected, `${f.name} in ${JSON.stringify(info.params)}`);
        topLevel.add(path[0]!);
      }
      // And the engine has no parameter the API cannot set.
      assert.deepEqual(Object.keys(info.params).sort(), [...topLevel].sort());
    });

    test("params: heading and belief fields; an out-of-range heading_gain is refused", async () => {
      const params: EngineParams = { headingGain: 0.25, pruneBelow: 1e-6, headingSdRad: 0.1, runSigmaScale: 0.5, keepBeliefOnCreate: true };
      const info = await c.createSession("urban", { sessionId: id("heading"), params });
      const keys = ["heading_gain", "prune_below", "heading_sd_rad", "run_sigma_scale", "keep_belief_on_create"];
      assert.deepEqual(
        Object.fromEntries(keys.map((k) => [k, info.params[k]])),
        { heading_gain: 0.25, prune_below: 1e-6, heading_sd_rad: 0.1, run_sigma_scale: 0.5, keep_belief_on_create: true },
      );
      assert.deepEqual((await c.getSession(id("heading"))).params, info.params);
      await rejectsWith(c.createSession("urban", { params: { headingGain: 1.5 } }), Code.InvalidArgument, "heading_gain");
    });

    test("SPARQL: select, ask, construct, raw TSV", async () => {
      await walkSquare(c, id("q"));
      const rows = await c.select(SMM + "SELECT ?id WHERE { ?p a smm:Place ; smm:placeId ?id } ORDER BY ?id", { sessions: [id("q")] });
      assert.deepEqual(
        rows.map((r) => r.id?.value),
        ["1", "2", "3", "4", "5"],
      );
      assert.equal(await c.ask("ASK { ?s ?p ?o }", { sessions: [id("q")] }), true);
      const g = await c.construct(SMM + "CONSTRUCT { ?p smm:x ?x } WHERE { ?p smm:x ?x }", { sessions: [id("q")] });
      assert.equal(g.triples, 5);
      assert.ok(g.text.includes("vocab#x"));
      const tsv = await c.queryRaw(SMM + "SELECT ?id WHERE { ?s smm:sessionId ?id }", { sessions: [id("q")], format: ResultFormat.TSV });
      assert.equal(new TextDecoder().decode(tsv.data), `?id\n"${id("q")}"\n`);
    });

    test("errors: unknown session, bad label, bad SPARQL, update", async () => {
      await rejectsWith(c.localize("ghost", { labels: ["bakery"] }), Code.NotFound, "ghost");
      await rejectsWith(c.getMap("ghost"), Code.NotFound, "ghost");
      await c.createSession("urban", { sessionId: id("err") });
      const e = await rejectsWith(c.localize(id("err"), { labels: ["bakrey"] }), Code.InvalidArgument, 'did you mean "Bakery"');
      assert.equal(e.method, "Localize");
      await rejectsWith(c.select("SELEKT * WHERE {}", { sessions: [id("err")] }), Code.InvalidArgument, "SPARQL");
      await rejectsWith(c.select("INSERT DATA { <urn:a> <urn:b> <urn:c> }", { sessions: [id("err")] }), Code.FailedPrecondition, "read-only");
      assert.equal((await c.getSession(id("err"))).steps, 0);
    });

    // Over gRPC the stream is full duplex. Over gRPC-Web from Node it is half
    // duplex (every request is sent before the first response is read), which
    // tonic-web still serves; browsers' fetch cannot stream a request body, so
    // there the page uses localize.
    test("watch: the map at once, after each step, then NOT_FOUND once deleted", async () => {
      const sid = id("watched");
      await c.createSession("urban", { sessionId: sid });
      const seen = c.watch(sid, { minIntervalMs: 1 });
      const first = await seen.next();
      assert.deepEqual([first.value?.steps, first.value?.places.length], [0, 0]);
      for (const [i, obs] of SQUARE_WALK.slice(0, 3).entries()) {
        const s = await c.localize(sid, obs);
        const m = (await seen.next()).value;
        assert.deepEqual([m?.steps, m?.places.length, m?.currentPlaceId], [i + 1, i + 1, s.placeId]);
      }
      await c.deleteSession(sid);
      await rejectsWith(seen.next(), Code.NotFound, sid);
    });

    test("watch: aborting ends the iteration quietly", async () => {
      const sid = id("aborted");
      await c.createSession("urban", { sessionId: sid });
      const stop = new AbortController();
      const maps: number[] = [];
      for await (const m of c.watch(sid, { signal: stop.signal })) {
        maps.push(m.steps);
        stop.abort();
      }
      assert.deepEqual(maps, [0]);
    });

    test(`every call about a session sends ${SESSION_HEADER} with its id, and no other call does`, async () => {
      await checkSessionHeaders(makeTransport, server.baseUrl, id("plain"));
    });

    test("walk over the Walk stream gives what localize gives", async () => {
      const expected = await walkSquare(c, id("walk-ref"));
      await c.createSession("urban", { sessionId: id("walk"), language: "en" });
      const got: (Step | SemmapError)[] = [];
      for await (const s of c.walk(id("walk"), SQUARE_WALK)) got.push(s);
      // Equal but for where each step lies in the step log (another session's).
      const untokened = (steps: (Step | SemmapError)[]) =>
        steps.map((s) => (s instanceof SemmapError ? s : { ...s, commitToken: s.commitToken ? "<token>" : "" }));
      assert.deepEqual(untokened(got), untokened(expected));
      // A bad label mid-stream is answered with the server's status in its
      // place, changes nothing, and the walk goes on.
      await c.createSession("urban", { sessionId: id("walk-bad") });
      const typo: Observation = { labels: ["bakrey"], legs: [{ headingRad: 0, distanceM: 10 }] };
      const seen: (Step | SemmapError)[] = [];
      for await (const s of c.walk(id("walk-bad"), [...SQUARE_WALK.slice(0, 3), typo, ...SQUARE_WALK.slice(3)])) seen.push(s);
      const refused = seen[3];
      assert.ok(refused instanceof SemmapError, `step 4 is refused: ${String(refused)}`);
      assert.equal(refused.code, Code.InvalidArgument);
      assert.match(refused.reason, /bakrey/);
      assert.deepEqual(untokened([...seen.slice(0, 3), ...seen.slice(4)]), untokened(expected));
    });
  });
}

describe("with API tokens", () => {
  const TOKEN = "ts-client-token-0123456789";
  let secured: RunningServer;
  before(async () => {
    secured = await startServer({ tokens: `${TOKEN} tsuser` });
  });
  after(async () => {
    await secured?.stop();
  });
  for (const [name, makeTransport] of [
    ["grpc", grpcTransport],
    ["grpc-web", grpcWebTransport],
  ] as const) {
    test(`over ${name}: the token is sent as Bearer; none is UNAUTHENTICATED`, async () => {
      await rejectsWith(new SemmapClient(makeTransport(secured.baseUrl)).listOntologies(), Code.Unauthenticated, "Bearer");
      const c = new SemmapClient(makeTransport(secured.baseUrl, { token: TOKEN }));
      const s = await c.createSession("urban", { sessionId: `tok-${name}` });
      assert.equal(s.id, `tok-${name}`);
      await rejectsWith(new SemmapClient(makeTransport(secured.baseUrl, { token: "wrong-token-0123456789" })).listOntologies(), Code.Unauthenticated, "unknown API token");
    });
    test(`over ${name}: the token and ${SESSION_HEADER} go together`, async () => {
      await checkSessionHeaders(makeTransport, secured.baseUrl, `tok-${name}`, TOKEN);
    });
  }
});

describe("over TLS", () => {
  const TOKEN = "ts-tls-token-0123456789ab";
  let secure: RunningServer;
  before(async () => {
    secure = await startServer({ tokens: `${TOKEN} tlsuser`, tls: true });
  });
  after(async () => {
    await secure?.stop();
  });
  for (const [name, makeTransport] of [
    ["grpc", grpcTransport],
    ["grpc-web", grpcWebTransport],
  ] as const) {
    test(`over ${name}: trusting the server's certificate, with a token`, async () => {
      const ca = readFileSync(join(TESTDATA, "server.crt"), "utf8");
      const c = new SemmapClient(makeTransport(secure.baseUrl, { token: TOKEN, ca }));
      assert.ok((await c.listOntologies()).some((o) => o.name === "urban"));
      const byName = new SemmapClient(makeTransport(secure.baseUrl.replace("127.0.0.1", "localhost"), { token: TOKEN, ca, serverName: "localhost" }));
      await byName.createSession("urban", { sessionId: `tls-${name}` });
      // Not trusting it: the handshake fails, named (Connect reports Node's
      // TLS errors as INTERNAL), never silently plaintext.
      await rejectsWith(new SemmapClient(makeTransport(secure.baseUrl, { token: TOKEN })).listOntologies(), Code.Internal, "self-signed certificate");
    });
  }
});

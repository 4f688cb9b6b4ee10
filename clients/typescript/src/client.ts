/**
 * A small typed wrapper over the generated Connect-ES clients of semmap.v1.
 *
 * Why wrap at all: the generated messages carry `$typeName`, uint64 ids as
 * `bigint` and oneofs as `{ case, value }`; callers of a walking app want
 * plain objects with numbers, one error type, and SPARQL answers parsed.
 * The wrapper is transport-agnostic: give it a gRPC transport on Node
 * (`./node.js`) or a gRPC-Web transport in browsers and React Native
 * (`./web.js`).
 */
import { Code, createClient, type CallOptions, type Client as ConnectClient, type Transport } from "@connectrpc/connect";
import type { MessageInitShape } from "@bufbuild/protobuf";

import { SemmapError, translated } from "./errors.js";
import {
  OntologyService,
  RdfFormat,
  Reasoning,
  type OntologyInfo as PbOntologyInfo,
} from "./gen/semmap/v1/ontology_pb.js";
import { QueryService, ResultFormat } from "./gen/semmap/v1/query_pb.js";
import {
  DecisionRule,
  LikelihoodModel,
  MapFormat,
  SessionService,
  type EngineParamsSchema,
  type LocalizeResponse,
  type GetMapResponse,
  type SessionInfo as PbSessionInfo,
} from "./gen/semmap/v1/session_pb.js";
import {
  RelationKind,
  type OdometrySchema,
  type OntologyClass as PbOntologyClass,
  type Relation as PbRelation,
} from "./gen/semmap/v1/types_pb.js";

// DecisionRule and LikelihoodModel are the types of EngineParams.rule and
// .likelihoodModel: exported here because src/gen is not in the package's
// exports, so callers could not set those fields by name otherwise.
export { DecisionRule, LikelihoodModel, MapFormat, RdfFormat, Reasoning, RelationKind, ResultFormat };

/**
 * The header naming the session a call is about, sent by every call about
 * one session (CreateSession with a given id, GetSession, MigrateSession,
 * DeleteSession, Localize, Walk, GetMap, WatchSession, ExportMap, ImportMap
 * with a given id) with that session's id. The server does not read it: a
 * router in front of many localizers hashes it to send all of a session's
 * calls to the same one (docs/haproxy.cfg). Calls about no single session
 * (ontologies, ListSessions, Query) send none. The server allows it by CORS,
 * so browsers send it too.
 */
export const SESSION_HEADER = "semmap-session-id";

/**
 * Call options naming session `sessionId` in SESSION_HEADER. None for an
 * empty id (the server makes one up) or one that is no header value (not
 * printable ASCII): the server refuses such an id with its own message,
 * which a header the transport would refuse must not hide.
 */
function about(sessionId: string): CallOptions {
  return /^[\x20-\x7e]+$/.test(sessionId) ? { headers: { [SESSION_HEADER]: sessionId } } : {};
}

/**
 * Engine parameters: any field left out takes the server's default.
 *
 * The generated init shape of semmap.v1.EngineParams, so every proto field
 * (camelCase: headingGain, pruneBelow, headingSdRad, runSigmaScale,
 * keepBeliefOnCreate, ...) is settable by construction; the proto comments,
 * with ranges and defaults, are on the generated type. Out-of-range values
 * are refused with INVALID_ARGUMENT naming the field (snake_case).
 */
export type EngineParams = Omit<MessageInitShape<typeof EngineParamsSchema>, "$typeName">;

/** A class of an ontology. */
export interface OntologyClass {
  iri: string;
  label: string;
}

/** What one class is to another, with subclass hops for ancestor/descendant. */
export interface Relation {
  kind: RelationKind;
  hops: number;
}

/** A position in the session's local map frame, metres (x east, y north). */
export interface Point {
  x: number;
  y: number;
}

/**
 * One straight leg walked: heading in radians counter-clockwise from east, and metres.
 * `headingSdRad` and `distanceSdM` are the accuracy the odometry claims for the leg, when it
 * knows: the standard deviation of the heading error this leg adds (heading drift is a random
 * walk; in [0, π]) and of its length (metres, ≥ 0). A step that reports them gets a motion
 * spread from them instead of the session's fixed slope; left out, the session's priors
 * (`EngineParams.headingDriftSdRad`, `EngineParams.lengthSd`) stand.
 */
export interface Leg {
  headingRad: number;
  distanceM: number;
  headingSdRad?: number;
  distanceSdM?: number;
}

/** One step to send: what is seen here and how the walker moved since the last place. */
export interface Observation {
  labels: string[];
  /** The legs walked, in order. */
  legs?: Leg[];
  /** Or the displacement already integrated (metres). */
  displacement?: { dx: number; dy: number };
}

/**
 * Where a session's map frame lies on the Earth (WGS 84): the map origin's latitude and
 * longitude, degrees, and the compass bearing of the map's +y axis, degrees clockwise from true
 * north in [0, 360) (0 when the odometry is x east, y north). A georeferenced session exports
 * GeoJSON in WGS 84 and gives each place a GeoSPARQL `geo:asWKT` point.
 */
export interface GeoOrigin {
  latitudeDeg: number;
  longitudeDeg: number;
  /** Metres above the WGS 84 ellipsoid (default 0). */
  altitudeM?: number;
  /** Default 0: +y is north. */
  yAxisBearingDeg?: number;
}

export interface SessionInfo {
  id: string;
  ontology: string;
  ontologyVersion: number;
  ontologyHash: string;
  /** The effective engine parameters, defaults filled in. */
  params: Record<string, unknown>;
  createdAt: string;
  steps: number;
  placeCount: number;
  graphIri: string;
  language: string;
  /** Where the map lies on the Earth; absent: not georeferenced (local metres only). */
  origin?: Required<GeoOrigin>;
}

export interface LabelMatch {
  observed: OntologyClass;
  /** The class seen at the place that scored best, if any. */
  matched: OntologyClass | undefined;
  relation: Relation;
  likelihood: number;
}

export interface Hypothesis {
  placeId: number;
  posterior: number;
  motionFactor: number;
  observationFactor: number;
  matches: LabelMatch[];
}

/** The result of one localization step. */
export interface Step {
  step: number;
  placeId: number;
  position: Point;
  created: boolean;
  loopClosed: boolean;
  newPlaceProbability: number;
  /** Most probable existing places, best first. */
  top: Hypothesis[];
  /** The places this step's map optimisation moved, with their new positions (EngineParams.mapOptimisation). */
  moved: { placeId: number; position: Point }[];
  /** The chi-square test (2 dof) of the loop this step closed, when it optimised the map. */
  closure: { deltaChi2: number; accepted: boolean } | undefined;
  /** Where the step is in the server's step log: a query given it (QueryOptions.commitTokens) sees this step. */
  commitToken: string;
}

export interface Place {
  id: number;
  position: Point;
  classes: { class: OntologyClass; count: number }[];
  words: { word: string; count: number }[];
  visits: number;
  belief: number;
}

export interface Transition {
  from: number;
  to: number;
  dx: number;
  dy: number;
  count: number;
}

export interface SemMap {
  places: Place[];
  transitions: Transition[];
  /** 0 before the first step. */
  currentPlaceId: number;
  steps: number;
}

export interface OntologyInfo {
  name: string;
  version: number;
  ontologyIri: string;
  versionInfo: string;
  classCount: number;
  tripleCount: number;
  maxDepth: number;
  /** The graph's identity: SHA-256 of its RDFC-1.0 canonical N-Quads. */
  contentHash: string;
  warnings: string[];
  graphIri: string;
  sessionCount: number;
  /** The reasoning it was loaded with. */
  reasoning: Reasoning;
  /** How many of `tripleCount` reasoning added. */
  entailedTriples: number;
  /** Namespaces whose class wins a label several classes share, in order. */
  preferredNamespaces: string[];
  /** Set by `loadOntology` only: the latest version already had this content, no version was made. */
  unchanged: boolean;
}

/** What ResolveLabel found: the classes, best first, and how many of the first it names equally undecided. */
export type ResolvedClasses = OntologyClass[] & { ambiguous: number };

export interface Relatedness {
  a: OntologyClass;
  b: OntologyClass;
  relation: Relation;
  likelihood: number;
}

/** An RDF term of a SPARQL JSON result (W3C "SPARQL 1.1 Query Results JSON Format"). */
export interface RdfTerm {
  type: "uri" | "literal" | "bnode" | "triple";
  value: string;
  datatype?: string;
  "xml:lang"?: string;
}

/** One SELECT solution; unbound variables are absent. */
export type Row = Record<string, RdfTerm>;

export interface RawResult {
  data: Uint8Array;
  mediaType: string;
  rowCount: number;
}

export interface QueryOptions {
  /** Sessions whose maps the query may see. */
  sessions?: string[];
  /** Ontologies (latest versions) the query may see. */
  ontologies?: string[];
  timeoutMs?: number;
  rowLimit?: number;
  /** Commit tokens of steps (Step.commitToken) of the named sessions the query must see, on any process of a cluster. */
  commitTokens?: string[];
}

export interface CreateSessionOptions {
  sessionId?: string;
  language?: string;
  params?: EngineParams;
  /** Georeference the session; for importMap, left out keeps the document's origin. */
  origin?: GeoOrigin;
}

function originInit(o: GeoOrigin | undefined) {
  return o === undefined
    ? undefined
    : { latitudeDeg: o.latitudeDeg, longitudeDeg: o.longitudeDeg, altitudeM: o.altitudeM ?? 0, yAxisBearingDeg: o.yAxisBearingDeg ?? 0 };
}

const utf8 = new TextDecoder();

function ontologyClass(c: PbOntologyClass | undefined): OntologyClass {
  return { iri: c?.iri ?? "", label: c?.label ?? "" };
}

function relation(r: PbRelation | undefined): Relation {
  return { kind: r?.kind ?? RelationKind.UNSPECIFIED, hops: r?.hops ?? 0 };
}

function sessionInfo(s: PbSessionInfo | undefined): SessionInfo {
  if (!s) throw new SemmapError(Code.Internal, "response without a session", "session");
  return {
    id: s.id,
    ontology: s.ontology,
    ontologyVersion: s.ontologyVersion,
    ontologyHash: s.ontologyHash,
    params: s.paramsJson ? (JSON.parse(s.paramsJson) as Record<string, unknown>) : {},
    createdAt: s.createdAt,
    steps: Number(s.steps),
    placeCount: s.placeCount,
    graphIri: s.graphIri,
    language: s.language,
    ...(s.origin
      ? {
          origin: {
            latitudeDeg: s.origin.latitudeDeg,
            longitudeDeg: s.origin.longitudeDeg,
            altitudeM: s.origin.altitudeM,
            yAxisBearingDeg: s.origin.yAxisBearingDeg,
          },
        }
      : {}),
  };
}

function ontologyInfo(o: PbOntologyInfo | undefined): OntologyInfo {
  if (!o) throw new SemmapError(Code.Internal, "response without an ontology", "ontology");
  return {
    name: o.name,
    version: o.version,
    ontologyIri: o.ontologyIri,
    versionInfo: o.versionInfo,
    classCount: o.classCount,
    tripleCount: Number(o.tripleCount),
    maxDepth: o.maxDepth,
    contentHash: o.contentHash,
    warnings: [...o.warnings],
    graphIri: o.graphIri,
    sessionCount: o.sessionCount,
    reasoning: o.reasoning === Reasoning.UNSPECIFIED ? Reasoning.NONE : o.reasoning,
    entailedTriples: Number(o.entailedTriples),
    preferredNamespaces: [...o.preferredNamespaces],
    unchanged: false,
  };
}

/** Convert a LocalizeResponse; ids are small counters, so `Number` loses nothing. */
export function stepOf(r: LocalizeResponse): Step {
  return {
    step: Number(r.step),
    placeId: Number(r.placeId),
    position: { x: r.position?.xM ?? 0, y: r.position?.yM ?? 0 },
    created: r.created,
    loopClosed: r.loopClosed,
    newPlaceProbability: r.newPlaceProbability,
    moved: r.moved.map((m) => ({ placeId: Number(m.placeId), position: { x: m.position?.xM ?? 0, y: m.position?.yM ?? 0 } })),
    closure: r.closure ? { deltaChi2: r.closure.deltaChi2, accepted: r.closure.accepted } : undefined,
    commitToken: r.commitToken,
    top: r.top.map((h) => ({
      placeId: Number(h.placeId),
      posterior: h.posterior,
      motionFactor: h.motionFactor,
      observationFactor: h.observationFactor,
      matches: h.matches.map((m) => ({
        observed: ontologyClass(m.observed),
        matched: m.matched?.iri ? ontologyClass(m.matched) : undefined,
        relation: relation(m.relation),
        likelihood: m.likelihood,
      })),
    })),
  };
}

function mapOf(m: GetMapResponse): SemMap {
  return {
    places: m.places.map((p) => ({
      id: Number(p.id),
      position: { x: p.position?.xM ?? 0, y: p.position?.yM ?? 0 },
      classes: p.classes.map((c) => ({ class: ontologyClass(c.ontologyClass), count: c.count })),
      words: p.words.map((w) => ({ word: w.word, count: w.count })),
      visits: p.visits,
      belief: p.belief,
    })),
    transitions: m.transitions.map((t) => ({
      from: Number(t.fromPlaceId),
      to: Number(t.toPlaceId),
      dx: t.displacement?.dxM ?? 0,
      dy: t.displacement?.dyM ?? 0,
      count: t.count,
    })),
    currentPlaceId: Number(m.currentPlaceId),
    steps: Number(m.steps),
  };
}

function odometry(o: Observation): MessageInitShape<typeof OdometrySchema> {
  if (o.legs?.length && o.displacement) throw new TypeError("give legs or a displacement, not both");
  if (o.displacement) {
    return { motion: { case: "displacement", value: { dxM: o.displacement.dx, dyM: o.displacement.dy } } };
  }
  if (o.legs?.length) {
    const legs = o.legs.map((l) => ({
      headingRad: l.headingRad,
      distanceM: l.distanceM,
      headingSdRad: l.headingSdRad,
      distanceSdM: l.distanceSdM,
    }));
    return { motion: { case: "legs", value: { legs } } };
  }
  return {};
}

/**
 * The semmap API over one Connect transport. Every method throws
 * `SemmapError` on failure. Every call about one session names it in
 * SESSION_HEADER, by which a router keeps a session on one localizer.
 */
export class SemmapClient {
  readonly sessions: ConnectClient<typeof SessionService>;
  readonly ontologies: ConnectClient<typeof OntologyService>;
  readonly queries: ConnectClient<typeof QueryService>;

  constructor(transport: Transport) {
    // The raw generated clients stay public for what the wrapper leaves out.
    this.sessions = createClient(SessionService, transport);
    this.ontologies = createClient(OntologyService, transport);
    this.queries = createClient(QueryService, transport);
  }

  // -- sessions --------------------------------------------------------------

  /** Create a session on the latest version of `ontology`; the id is generated unless given. */
  async createSession(ontology: string, opts: CreateSessionOptions = {}): Promise<SessionInfo> {
    const sessionId = opts.sessionId ?? "";
    const r = await translated("CreateSession", () =>
      this.sessions.createSession(
        { ontology, sessionId, language: opts.language ?? "", params: opts.params, origin: originInit(opts.origin) },
        about(sessionId),
      ),
    );
    return sessionInfo(r.session);
  }

  async getSession(sessionId: string): Promise<SessionInfo> {
    return sessionInfo((await translated("GetSession", () => this.sessions.getSession({ sessionId }, about(sessionId)))).session);
  }

  /**
   * Move a session to a newer version of its ontology (0: the latest): every
   * class observed at its places is re-bound by IRI; the map, belief and steps
   * stay. FAILED_PRECONDITION, naming them, if a class it observed is not in
   * that version, or for an older version.
   */
  async migrateSession(sessionId: string, ontologyVersion = 0): Promise<SessionInfo> {
    return sessionInfo(
      (await translated("MigrateSession", () => this.sessions.migrateSession({ sessionId, ontologyVersion }, about(sessionId)))).session,
    );
  }

  /** Every session sorted by id, fetching pages as the iteration goes. */
  async *listSessions(pageSize = 0): AsyncGenerator<SessionInfo> {
    let pageToken = "";
    do {
      const page = await translated("ListSessions", () => this.sessions.listSessions({ pageSize, pageToken }));
      for (const s of page.sessions) yield sessionInfo(s);
      pageToken = page.nextPageToken;
    } while (pageToken);
  }

  async deleteSession(sessionId: string): Promise<void> {
    await translated("DeleteSession", () => this.sessions.deleteSession({ sessionId }, about(sessionId)));
  }

  /** One step: what is seen and the motion since the last place. Works over gRPC-Web too. */
  async localize(sessionId: string, obs: Observation): Promise<Step> {
    const odo = odometry(obs); // a caller's mistake stays a TypeError, not a server error
    const r = await translated("Localize", () => this.sessions.localize({ sessionId, labels: obs.labels, odometry: odo }, about(sessionId)));
    return stepOf(r);
  }

  /**
   * Steps over the bidirectional Walk stream, results yielded as they come:
   * one per step, in order, a `Step` or, for a step the server refused (a
   * mistyped label, bad odometry, the server busy), the `SemmapError` that
   * `localize` would have thrown, yielded rather than thrown (check with
   * `instanceof SemmapError`). A refused step changed nothing and the walk
   * goes on; an error of the stream itself is thrown.
   * Over gRPC (HTTP/2) it is full duplex. Over Node's gRPC-Web transport it
   * is half duplex: every step is sent before the first result arrives.
   * Browsers (fetch) cannot stream a request body at all, so there Connect
   * refuses it and a page uses `localize`.
   */
  async *walk(sessionId: string, steps: AsyncIterable<Observation> | Iterable<Observation>): AsyncGenerator<Step | SemmapError> {
    async function* requests() {
      for await (const obs of steps) yield { sessionId, labels: obs.labels, odometry: odometry(obs) };
    }
    try {
      for await (const r of this.sessions.walk(requests(), about(sessionId))) {
        if (r.error) yield new SemmapError(r.error.code as Code, r.error.message, "Walk");
        else if (r.step) yield stepOf(r.step);
      }
    } catch (err) {
      throw SemmapError.from(err, "Walk");
    }
  }

  async getMap(sessionId: string): Promise<SemMap> {
    return mapOf(await translated("GetMap", () => this.sessions.getMap({ sessionId }, about(sessionId))));
  }

  /**
   * Watch a session (WatchSession, server streaming: works over gRPC-Web in
   * browsers too): its map at once, then again after each step, at most
   * once per `minIntervalMs` (default 100; a watcher that falls behind gets
   * the latest map, not every step). Ends when `signal` aborts or the server
   * shuts down; throws `SemmapError` NOT_FOUND once the session is deleted.
   */
  async *watch(sessionId: string, opts: { minIntervalMs?: number; signal?: AbortSignal } = {}): AsyncGenerator<SemMap> {
    try {
      const stream = this.sessions.watchSession(
        { sessionId, minIntervalMs: opts.minIntervalMs ?? 0 },
        { ...about(sessionId), signal: opts.signal },
      );
      for await (const r of stream) if (r.map) yield mapOf(r.map);
    } catch (err) {
      // An abort the caller asked for is the end of the watch, not an error.
      if (opts.signal?.aborted) return;
      throw SemmapError.from(err, "WatchSession");
    }
  }

  /** The map as Turtle (default), JSON-LD or GeoJSON (WGS 84 if the session has an origin, else local metres). */
  async exportMap(sessionId: string, format: MapFormat = MapFormat.TURTLE): Promise<{ content: Uint8Array; mediaType: string; text: string }> {
    const r = await translated("ExportMap", () => this.sessions.exportMap({ sessionId, format }, about(sessionId)));
    return { content: r.content, mediaType: r.mediaType, text: utf8.decode(r.content) };
  }

  /** A new session from an exported Turtle or JSON-LD map; `startPlaceId` 0 means anywhere. */
  async importMap(
    content: Uint8Array,
    ontology: string,
    opts: CreateSessionOptions & { format?: MapFormat; startPlaceId?: number } = {},
  ): Promise<SessionInfo> {
    const sessionId = opts.sessionId ?? "";
    const r = await translated("ImportMap", () =>
      this.sessions.importMap(
        {
          content,
          format: opts.format ?? MapFormat.TURTLE,
          startPlaceId: BigInt(opts.startPlaceId ?? 0),
          session: { ontology, sessionId, language: opts.language ?? "", params: opts.params, origin: originInit(opts.origin) },
        },
        about(sessionId),
      ),
    );
    return sessionInfo(r.session);
  }

  // -- ontologies ------------------------------------------------------------

  /**
   * Load a document under `name`; with no `format` the server takes it from
   * `fileName`. From N-Quads or TriG, `graphs` chooses the graphs to take
   * ("" for the default graph; all when empty), as one ontology. `reasoning`
   * materialises the entailed class structure (RDFS or OWL 2 RL). The same
   * graph again (in any syntax or order) makes no version: `unchanged`. A
   * label that names several classes equally means the class of the first of
   * `preferredNamespaces` holding exactly one of them (none given: the
   * ontology's own namespace, the one most of its classes are in); one no
   * namespace decides is refused (FAILED_PRECONDITION) by relate, likelihood
   * and localize until said by IRI.
   */
  async loadOntology(
    name: string,
    content: Uint8Array | string,
    opts: {
      format?: RdfFormat;
      fileName?: string;
      graphs?: string[];
      reasoning?: Reasoning;
      preferredNamespaces?: string[];
    } = {},
  ): Promise<OntologyInfo> {
    const bytes = typeof content === "string" ? new TextEncoder().encode(content) : content;
    const r = await translated("LoadOntology", () =>
      this.ontologies.loadOntology({
        name,
        content: bytes,
        format: opts.format ?? RdfFormat.UNSPECIFIED,
        fileName: opts.fileName ?? "",
        graphs: opts.graphs ?? [],
        reasoning: opts.reasoning ?? Reasoning.UNSPECIFIED,
        preferredNamespaces: opts.preferredNamespaces ?? [],
      }),
    );
    return { ...ontologyInfo(r.ontology), unchanged: r.unchanged };
  }

  async listOntologies(): Promise<OntologyInfo[]> {
    const r = await translated("ListOntologies", () => this.ontologies.listOntologies({}));
    return r.ontologies.map(ontologyInfo);
  }

  async getOntology(name: string, version = 0): Promise<OntologyInfo> {
    return ontologyInfo((await translated("GetOntology", () => this.ontologies.getOntology({ name, version }))).ontology);
  }

  /** Delete every version; returns how many. Refused while a session uses it. */
  async deleteOntology(name: string): Promise<number> {
    return (await translated("DeleteOntology", () => this.ontologies.deleteOntology({ name }))).versionsDeleted;
  }

  /**
   * The classes a word (or IRI) may mean, best first (the one `relate` takes
   * first); `ambiguous` counts the first ones it names equally when no
   * preferred namespace decides (0 when none).
   */
  async resolveLabel(ontology: string, label: string, language = ""): Promise<ResolvedClasses> {
    const r = await translated("ResolveLabel", () => this.ontologies.resolveLabel({ ontology, label, language }));
    return Object.assign(r.classes.map(ontologyClass), { ambiguous: r.ambiguous });
  }

  /** What `a` (observed) is to `b` (seen at a place) and its likelihood. */
  async relate(ontology: string, a: string, b: string, language = ""): Promise<Relatedness> {
    const r = await translated("Relate", () => this.ontologies.relate({ ontology, a, b, language }));
    return { a: ontologyClass(r.a), b: ontologyClass(r.b), relation: relation(r.relation), likelihood: r.likelihood };
  }

  async likelihood(
    ontology: string,
    observed: string,
    seen: string[],
    language = "",
  ): Promise<{ likelihood: number; matched: OntologyClass; relation: Relation; perClass: number[] }> {
    const r = await translated("Likelihood", () => this.ontologies.likelihood({ ontology, observed, seen, language }));
    return { likelihood: r.likelihood, matched: ontologyClass(r.matched), relation: relation(r.relation), perClass: [...r.perClass] };
  }

  // -- SPARQL ----------------------------------------------------------------

  /** Run a read-only query; the serialised result with its chunks joined. */
  async queryRaw(query: string, opts: QueryOptions & { format?: ResultFormat } = {}): Promise<RawResult> {
    const chunks: Uint8Array[] = [];
    let mediaType = "";
    let rowCount = 0;
    try {
      for await (const c of this.queries.query({
        query,
        sessions: opts.sessions ?? [],
        ontologies: opts.ontologies ?? [],
        format: opts.format ?? ResultFormat.UNSPECIFIED,
        timeoutMs: opts.timeoutMs ?? 0,
        rowLimit: opts.rowLimit ?? 0,
        commitTokens: opts.commitTokens ?? [],
      })) {
        chunks.push(c.data);
        mediaType = c.mediaType;
        if (c.last) rowCount = Number(c.rowCount);
      }
    } catch (err) {
      throw SemmapError.from(err, "Query");
    }
    const data = new Uint8Array(chunks.reduce((n, c) => n + c.length, 0));
    let at = 0;
    for (const c of chunks) {
      data.set(c, at);
      at += c.length;
    }
    return { data, mediaType, rowCount };
  }

  private async sparqlJson(query: string, opts: QueryOptions): Promise<{ boolean?: boolean; results?: { bindings: Row[] } }> {
    const raw = await this.queryRaw(query, { ...opts, format: ResultFormat.JSON });
    return JSON.parse(utf8.decode(raw.data)) as { boolean?: boolean; results?: { bindings: Row[] } };
  }

  /** A SELECT query's rows. */
  async select(query: string, opts: QueryOptions = {}): Promise<Row[]> {
    const doc = await this.sparqlJson(query, opts);
    if (!doc.results) throw new TypeError("not a SELECT query");
    return doc.results.bindings;
  }

  /** An ASK query's answer. */
  async ask(query: string, opts: QueryOptions = {}): Promise<boolean> {
    const doc = await this.sparqlJson(query, opts);
    if (typeof doc.boolean !== "boolean") throw new TypeError("not an ASK query");
    return doc.boolean;
  }

  /** A CONSTRUCT or DESCRIBE query's graph as a document (Turtle unless another graph format is asked). */
  async construct(
    query: string,
    opts: QueryOptions & { format?: ResultFormat.TURTLE | ResultFormat.N_TRIPLES | ResultFormat.JSON_LD } = {},
  ): Promise<{ text: string; mediaType: string; triples: number }> {
    const raw = await this.queryRaw(query, { ...opts, format: opts.format ?? ResultFormat.TURTLE });
    return { text: utf8.decode(raw.data), mediaType: raw.mediaType, triples: raw.rowCount };
  }
}

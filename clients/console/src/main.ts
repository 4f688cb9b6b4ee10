/**
 * The console `semmap serve` serves at `/`: the sessions of the caller's
 * tenant, one watched live over WatchSession (gRPC-Web, the server's own
 * origin), a SPARQL editor (YASGUI) on `/sparql`, and the ontologies as
 * class trees. The API token, if the server wants one, is kept in this
 * tab's sessionStorage only and sent as `Authorization: Bearer`.
 */
import { Code, MapFormat, SemmapError, type SemMap } from "@semmap/client";
import { connectWeb } from "@semmap/client/web";

import { drawMap } from "./map.js";
import { classTree, renderTree, type ClassRow } from "./tree.js";

/** YASGUI's UMD global (yasgui.min.js, loaded before this script). */
declare const Yasgui: new (el: HTMLElement, config: Record<string, unknown>) => YasguiApp;
interface YasguiApp {
  getTab(): { setQuery(q: string): void; setRequestConfig(c: Record<string, unknown>): void };
}
/** tests/queries/*.rq, bundled by build.mjs. */
declare const __EXAMPLES__: { name: string; text: string }[];

const TOKEN_KEY = "semmap-token";
const PAGE = 50;

function $<T extends Element = HTMLElement>(selector: string): T {
  const e = document.querySelector<T>(selector);
  if (!e) throw new Error(`the page has no ${selector}`);
  return e;
}

let token = sessionStorage.getItem(TOKEN_KEY) ?? "";
let client = connectWeb(location.origin, { token });
let openSession: { id: string; ontology: string } | undefined;
let watching: AbortController | undefined;
let nextPage = "";
let yasgui: YasguiApp | undefined;
let ontologyNames: string[] = [];

function status(text: string, error = false): void {
  const s = $("#status");
  s.textContent = text;
  s.classList.toggle("error", error);
}

function explain(err: unknown): string {
  if (err instanceof SemmapError) {
    if (err.code === Code.Unauthenticated) return `${err.reason}: enter this server's API token above`;
    return `${err.codeName}: ${err.reason}`;
  }
  return String(err);
}

// -- tabs ----------------------------------------------------------------------

function showTab(name: string): void {
  for (const b of document.querySelectorAll<HTMLButtonElement>("nav [data-tab]")) {
    b.setAttribute("aria-selected", String(b.dataset.tab === name));
  }
  for (const s of document.querySelectorAll<HTMLElement>(".tab")) s.hidden = s.id !== `tab-${name}`;
  if (name === "query") openQuery();
  if (name === "ontologies") void loadOntologies();
}

// -- sessions ------------------------------------------------------------------

async function loadSessions(reset: boolean): Promise<void> {
  const list = $("#sessions");
  if (reset) {
    list.replaceChildren();
    nextPage = "";
  }
  try {
    const page = await client.sessions.listSessions({ pageSize: PAGE, pageToken: nextPage });
    for (const s of page.sessions) {
      const b = document.createElement("button");
      b.dataset.session = s.id;
      b.innerHTML = `<span class="id"></span><br /><span class="meta"></span>`;
      b.querySelector(".id")!.textContent = s.id;
      b.querySelector(".meta")!.textContent = `${s.ontology} · ${s.steps} steps · ${s.placeCount} places`;
      b.addEventListener("click", () => void watch(s.id, s.ontology));
      const li = document.createElement("li");
      li.append(b);
      list.append(li);
    }
    nextPage = page.nextPageToken;
    $<HTMLButtonElement>("#more").hidden = !nextPage;
    if (!list.childElementCount) status("no sessions yet: a client's CreateSession makes one");
    else status("");
  } catch (err) {
    status(explain(SemmapError.from(err, "ListSessions")), true);
  }
}

function renderMap(id: string, m: SemMap): void {
  drawMap($<SVGSVGElement>("#map"), m);
  const live = $("#live");
  live.textContent = `live · step ${m.steps} · ${m.places.length} places`;
  live.classList.add("on");
  document.body.dataset.steps = String(m.steps);
  const rows = [...m.places]
    .sort((a, b) => b.belief - a.belief || a.id - b.id)
    .map((p) => {
      const tr = document.createElement("tr");
      tr.dataset.placeId = String(p.id);
      if (p.id === m.currentPlaceId) tr.classList.add("current");
      const seen = p.classes.map((c) => `${c.class.label}${c.count > 1 ? ` ×${c.count}` : ""}`).join(", ");
      const cells = [String(p.id), seen, String(p.visits), ""];
      for (const text of cells) {
        const td = document.createElement("td");
        td.textContent = text;
        tr.append(td);
      }
      const bar = document.createElement("span");
      bar.className = "bar";
      bar.style.width = `${Math.round(60 * p.belief)}px`;
      tr.lastElementChild!.append(bar, p.belief.toFixed(3));
      return tr;
    });
  $("#places tbody").replaceChildren(...rows);
  const current = document.querySelector(`#sessions [data-session="${CSS.escape(id)}"] .meta`);
  if (current) current.textContent = `${openSession?.ontology ?? ""} · ${m.steps} steps · ${m.places.length} places`;
}

/** Watch one session until another is opened; the map updates as steps arrive. */
async function watch(id: string, ontology: string): Promise<void> {
  watching?.abort();
  const stop = new AbortController();
  watching = stop;
  openSession = { id, ontology };
  for (const b of document.querySelectorAll<HTMLButtonElement>("#sessions [data-session]")) {
    b.setAttribute("aria-current", String(b.dataset.session === id));
  }
  $("#session").hidden = false;
  $("#session-title").textContent = id;
  $("#live").textContent = "connecting…";
  $("#map").replaceChildren();
  updateDataset();
  document.body.dataset.state = "watching";
  try {
    for await (const m of client.watch(id, { minIntervalMs: 200, signal: stop.signal })) renderMap(id, m);
    if (!stop.signal.aborted) $("#live").textContent = "the server ended the watch (shutting down?)";
  } catch (err) {
    if (stop.signal.aborted) return;
    const e = SemmapError.from(err, "WatchSession");
    $("#live").classList.remove("on");
    $("#live").textContent = e.code === Code.NotFound ? "this session was deleted" : explain(e);
  }
}

const EXPORTS: Record<string, [MapFormat, string]> = {
  turtle: [MapFormat.TURTLE, "ttl"],
  jsonld: [MapFormat.JSON_LD, "jsonld"],
  geojson: [MapFormat.GEOJSON, "geojson"],
};

async function download(kind: string): Promise<void> {
  const spec = EXPORTS[kind];
  if (!openSession || !spec) return;
  try {
    const r = await client.exportMap(openSession.id, spec[0]);
    const a = document.createElement("a");
    a.href = URL.createObjectURL(new Blob([r.content.slice()], { type: r.mediaType }));
    a.download = `${openSession.id}.${spec[1]}`;
    a.click();
    setTimeout(() => URL.revokeObjectURL(a.href), 10_000);
  } catch (err) {
    status(explain(err), true);
  }
}

// -- SPARQL --------------------------------------------------------------------

/** The graphs a query sees: the open session and its ontology, else every ontology. */
function datasetArgs(): { name: string; value: string }[] {
  if (openSession) {
    return [
      { name: "session", value: openSession.id },
      { name: "ontology", value: openSession.ontology },
    ];
  }
  return ontologyNames.map((value) => ({ name: "ontology", value }));
}

function tokenHeaders(): Record<string, string> {
  return token ? { Authorization: `Bearer ${token}` } : {};
}

/**
 * Show the dataset, and give it and the token to YASGUI's tab. (YASGUI
 * merges its defaults into the config as arrays and objects, so functions
 * there break it: the values are set again whenever they change.)
 */
function updateDataset(): void {
  const args = datasetArgs();
  $("#dataset").textContent = args.length ? args.map((a) => `${a.name} ${a.value}`).join(" + ") : "(open a session or load an ontology)";
  yasgui?.getTab().setRequestConfig({ args, headers: tokenHeaders() });
}

const FIRST_QUERY = `PREFIX smm: <https://w3id.org/semmap/vocab#>
PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>
# The places of the open session, most believed first, with what was seen there.
SELECT ?id ?belief ?visits (GROUP_CONCAT(DISTINCT ?label; separator=", ") AS ?seen) WHERE {
  ?place a smm:Place ; smm:placeId ?id ; smm:visits ?visits .
  OPTIONAL { ?place smm:belief ?b }
  BIND(COALESCE(?b, 0.0) AS ?belief)
  OPTIONAL { ?place smm:observation/smm:observedClass/rdfs:label ?label FILTER(lang(?label) = "en") }
}
GROUP BY ?id ?belief ?visits
ORDER BY DESC(?belief) ?id`;

function openQuery(): void {
  if (yasgui) {
    updateDataset();
    return;
  }
  yasgui = new Yasgui($("#yasgui"), {
    requestConfig: {
      endpoint: `${location.origin}/sparql`,
      method: "POST",
      headers: tokenHeaders(),
      args: datasetArgs(),
    },
    copyEndpointOnNewTab: false,
    persistenceId: null,
    populateFromUrl: false,
    showCopyButton: false,
    endpointCatalogueOptions: { getData: () => [] },
  });
  yasgui.getTab().setQuery(FIRST_QUERY);
  updateDataset();
  const list = $("#examples ul");
  for (const ex of __EXAMPLES__) {
    const b = document.createElement("button");
    b.textContent = ex.name;
    b.addEventListener("click", () => yasgui?.getTab().setQuery(ex.text));
    const li = document.createElement("li");
    li.append(b);
    list.append(li);
  }
}

// -- ontologies ----------------------------------------------------------------

const CLASSES = `PREFIX owl: <http://www.w3.org/2002/07/owl#>
PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>
SELECT ?class ?label ?parent WHERE {
  GRAPH ?g {
    ?class a owl:Class .
    OPTIONAL { ?class rdfs:label ?label FILTER(langMatches(lang(?label), "en") || lang(?label) = "") }
    OPTIONAL { ?class rdfs:subClassOf ?parent FILTER(isIRI(?parent)) }
  }
  FILTER(?g != <urn:semmap:vocabulary>)
}`;

/** A SELECT over /sparql, parsed from SPARQL JSON. */
async function select(query: string, args: { name: string; value: string }[]): Promise<Record<string, string>[]> {
  const body = new URLSearchParams([["query", query], ...args.map((a): [string, string] => [a.name, a.value])]);
  const headers: Record<string, string> = { Accept: "application/sparql-results+json" };
  if (token) headers.Authorization = `Bearer ${token}`;
  const r = await fetch("/sparql", { method: "POST", body, headers });
  if (!r.ok) throw new Error(`/sparql answered ${r.status}: ${(await r.text()).trim()}`);
  const json = (await r.json()) as { results: { bindings: Record<string, { value: string }>[] } };
  return json.results.bindings.map((b) => Object.fromEntries(Object.entries(b).map(([k, v]) => [k, v.value])));
}

async function showOntology(name: string): Promise<void> {
  for (const b of document.querySelectorAll<HTMLButtonElement>("#ontologies button")) {
    b.setAttribute("aria-current", String(b.dataset.ontology === name));
  }
  try {
    const rows = (await select(CLASSES, [{ name: "ontology", value: name }])) as unknown as ClassRow[];
    renderTree($("#tree"), classTree(rows));
    $("#tree").dataset.ontology = name;
  } catch (err) {
    status(explain(err), true);
  }
}

async function loadOntologies(): Promise<void> {
  try {
    const all = await client.listOntologies();
    ontologyNames = all.map((o) => o.name);
    const buttons = all.map((o) => {
      const b = document.createElement("button");
      b.dataset.ontology = o.name;
      b.textContent = `${o.name} v${o.version} · ${o.classCount} classes`;
      b.addEventListener("click", () => void showOntology(o.name));
      const li = document.createElement("li");
      li.append(b);
      return li;
    });
    $("#ontologies").replaceChildren(...buttons);
    updateDataset();
    // The open session's ontology first, else the one shown before, else the first.
    const shown = $("#tree").dataset.ontology;
    const pick = [openSession?.ontology, shown, all[0]?.name].find((n) => n && ontologyNames.includes(n));
    if (pick) await showOntology(pick);
  } catch (err) {
    status(explain(err), true);
  }
}

// -- start ---------------------------------------------------------------------

function start(): void {
  $<HTMLInputElement>("#token").value = token;
  $("#auth").addEventListener("submit", (e) => {
    e.preventDefault();
    token = $<HTMLInputElement>("#token").value.trim();
    if (token) sessionStorage.setItem(TOKEN_KEY, token);
    else sessionStorage.removeItem(TOKEN_KEY);
    client = connectWeb(location.origin, { token });
    watching?.abort();
    openSession = undefined;
    $("#session").hidden = true;
    void loadSessions(true);
    void loadOntologies();
  });
  for (const b of document.querySelectorAll<HTMLButtonElement>("nav [data-tab]")) {
    b.addEventListener("click", () => showTab(b.dataset.tab ?? "sessions"));
  }
  $("#more").addEventListener("click", () => void loadSessions(false));
  for (const b of document.querySelectorAll<HTMLButtonElement>("[data-export]")) {
    b.addEventListener("click", () => void download(b.dataset.export ?? ""));
  }
  document.body.dataset.state = "ready";
  void loadSessions(true);
  void client.listOntologies().then(
    (all) => {
      ontologyNames = all.map((o) => o.name);
      updateDataset();
    },
    () => undefined,
  );
}

start();

/**
 * A phone-sized page: creates a session on the urban ontology, walks a loop
 * round a block step by step with Localize over gRPC-Web (the only RPC
 * shape a browser's fetch can carry for a walk), and after each step draws
 * the map as SVG: places, what was seen there, the walked transitions, and
 * the walker's belief over places.
 *
 * The server is `?server=http://host:port` (default: this page's origin).
 */
import { SemmapError, type Observation, type SemMap, type Step } from "@semmap/client";
import { connectWeb } from "@semmap/client/web";

const LOOP: Observation[] = [
  { labels: ["bakery"] },
  { labels: ["church"], legs: [{ headingRad: 0.02, distanceM: 100 }] },
  { labels: ["chemist"], legs: [{ headingRad: 1.6, distanceM: 101 }] },
  { labels: ["pizzeria"], legs: [{ headingRad: 3.16, distanceM: 99 }] },
  { labels: ["traffic lights"], legs: [{ headingRad: 4.7, distanceM: 98 }] },
  { labels: ["Chiesa"], legs: [{ headingRad: 0.03, distanceM: 103 }] },
];

const SVG_NS = "http://www.w3.org/2000/svg";
const SIZE = 360;
const PAD = 48;

function el<K extends keyof SVGElementTagNameMap>(name: K, attrs: Record<string, string | number>, text?: string): SVGElementTagNameMap[K] {
  const e = document.createElementNS(SVG_NS, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, String(v));
  if (text !== undefined) e.textContent = text;
  return e;
}

function placeName(p: SemMap["places"][number]): string {
  return p.classes.map((c) => c.class.label).join(" / ") || `place ${p.id}`;
}

/** Draw the map, fitted to the square view box with north up. */
export function draw(svg: SVGSVGElement, map: SemMap, last: Step | undefined): void {
  svg.replaceChildren();
  if (map.places.length === 0) return;
  const xs = map.places.map((p) => p.position.x);
  const ys = map.places.map((p) => p.position.y);
  const [minX, maxX, minY, maxY] = [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)];
  const span = Math.max(maxX - minX, maxY - minY, 1);
  const scale = (SIZE - 2 * PAD) / span;
  const sx = (x: number) => PAD + (x - minX) * scale + ((SIZE - 2 * PAD) - (maxX - minX) * scale) / 2;
  const sy = (y: number) => SIZE - PAD - (y - minY) * scale - ((SIZE - 2 * PAD) - (maxY - minY) * scale) / 2;
  const byId = new Map(map.places.map((p) => [p.id, p]));

  for (const t of map.transitions) {
    const a = byId.get(t.from);
    const b = byId.get(t.to);
    if (a && b && a !== b) {
      svg.append(el("line", { class: "edge", x1: sx(a.position.x), y1: sy(a.position.y), x2: sx(b.position.x), y2: sy(b.position.y) }));
    }
  }
  for (const p of map.places) {
    const cx = sx(p.position.x);
    const cy = sy(p.position.y);
    // Fill shows the belief: white for none, dark blue for certainty.
    const shade = Math.round(255 - 200 * p.belief);
    const g = el("g", { "data-place-id": p.id });
    g.append(el("circle", { class: "place", cx, cy, r: 10 + 8 * p.belief, fill: `rgb(${shade}, ${shade + 20 > 255 ? 255 : shade + 20}, 255)` }));
    // Labels go outside the square, anchored so they never leave the view box.
    const below = cy > SIZE / 2;
    const anchor = cx < SIZE / 3 ? "start" : cx > (2 * SIZE) / 3 ? "end" : "middle";
    const lx = anchor === "start" ? cx - 14 : anchor === "end" ? cx + 14 : cx;
    g.append(el("text", { class: "label", x: lx, y: below ? cy + 34 : cy - 26, "text-anchor": anchor }, placeName(p)));
    g.append(el("text", { class: "label", x: cx, y: cy + 4, "text-anchor": "middle", style: `fill: ${p.belief > 0.5 ? "#fff" : "#1d2733"}` }, String(p.id)));
    svg.append(g);
  }
  const here = byId.get(map.currentPlaceId);
  if (here) {
    svg.append(el("circle", { class: "here", cx: sx(here.position.x), cy: sy(here.position.y), r: 24, "data-current": here.id }));
  }
  if (last) {
    svg.append(el("text", { class: "label", x: SIZE / 2, y: SIZE / 2, "text-anchor": "middle", "data-step": last.step }, `step ${last.step}: ${last.created ? "new place" : last.loopClosed ? "loop closed" : "same place"}`));
  }
}

function list(ol: HTMLOListElement, map: SemMap): void {
  ol.replaceChildren(
    ...map.places.map((p) => {
      const li = document.createElement("li");
      li.dataset.placeId = String(p.id);
      if (p.id === map.currentPlaceId) li.className = "current";
      li.textContent = `${placeName(p)} — belief ${(100 * p.belief).toFixed(1)}%`;
      const bar = document.createElement("span");
      bar.className = "bar";
      bar.style.width = `${Math.max(1, Math.round(80 * p.belief))}px`;
      li.append(bar);
      return li;
    }),
  );
}

async function main(): Promise<void> {
  const status = document.getElementById("status")!;
  const svg = document.getElementById("map") as unknown as SVGSVGElement;
  const ol = document.getElementById("places") as HTMLOListElement;
  const server = new URLSearchParams(location.search).get("server") ?? location.origin;
  const client = connectWeb(server);
  try {
    const session = await client.createSession("urban", { language: "en" });
    let last: Step | undefined;
    for (const obs of LOOP) {
      status.textContent = `session ${session.id}: saying “${obs.labels.join(", ")}”…`;
      last = await client.localize(session.id, obs);
      const map = await client.getMap(session.id);
      draw(svg, map, last);
      list(ol, map);
    }
    const map = await client.getMap(session.id);
    const here = map.places.find((p) => p.id === map.currentPlaceId);
    status.textContent = `walked ${map.steps} steps, ${map.places.length} places; you are at ${here ? placeName(here) : "?"}`;
    document.body.dataset.state = "done";
  } catch (err) {
    status.className = "error";
    // Name the server that was tried: "Failed to fetch" alone does not say
    // which address, or how to point the page elsewhere.
    const why = err instanceof SemmapError ? `${err.codeName}: ${err.reason}` : String(err);
    status.textContent = `${why} (semmap server ${server}; is \`semmap serve\` running there? Choose another with ?server=http://host:port)`;
    document.body.dataset.state = "error";
  }
}

void main();

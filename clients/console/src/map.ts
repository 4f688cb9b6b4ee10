/**
 * The map as SVG, north up, fitted to the view box. Places are kept by id
 * between draws and moved with a CSS transform, so a place whose position
 * changes (the view refitted as the map grows, or the map optimised when a
 * loop closes) is seen moving rather than jumping.
 */
import type { SemMap } from "@semmap/client";

const SVG_NS = "http://www.w3.org/2000/svg";
const SIZE = 400;
const PAD = 40;

function el<K extends keyof SVGElementTagNameMap>(name: K, attrs: Record<string, string | number> = {}): SVGElementTagNameMap[K] {
  const e = document.createElementNS(SVG_NS, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, String(v));
  return e;
}

/** The name a place is shown with: its classes' labels, most seen first. */
export function placeName(p: SemMap["places"][number]): string {
  const names = [...p.classes].sort((a, b) => b.count - a.count).map((c) => c.class.label);
  return names.slice(0, 2).join(" / ") + (names.length > 2 ? " …" : "") || `place ${p.id}`;
}

/** Draw (or update) `m` in `svg`. */
export function drawMap(svg: SVGSVGElement, m: SemMap): void {
  const xs = m.places.map((p) => p.position.x);
  const ys = m.places.map((p) => p.position.y);
  const [minX, maxX, minY, maxY] = xs.length ? [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)] : [0, 1, 0, 1];
  const span = Math.max(maxX - minX, maxY - minY, 1);
  const scale = (SIZE - 2 * PAD) / span;
  // Centred in the square: x east, y north (SVG's y grows down).
  const sx = (x: number) => SIZE / 2 + (x - (minX + maxX) / 2) * scale;
  const sy = (y: number) => SIZE / 2 - (y - (minY + maxY) / 2) * scale;

  let edges = svg.querySelector<SVGGElement>("g.edges");
  let places = svg.querySelector<SVGGElement>("g.places");
  if (!edges || !places) {
    svg.replaceChildren();
    edges = el("g", { class: "edges" });
    places = el("g", { class: "places" });
    svg.append(edges, places);
  }
  const byId = new Map(m.places.map((p) => [p.id, p]));
  edges.replaceChildren(
    ...m.transitions
      .filter((t) => t.from !== t.to && byId.has(t.from) && byId.has(t.to))
      .map((t) => {
        const a = byId.get(t.from)!.position;
        const b = byId.get(t.to)!.position;
        return el("line", { class: "edge", x1: sx(a.x), y1: sy(a.y), x2: sx(b.x), y2: sy(b.y), "stroke-width": 1 + Math.min(t.count, 5) });
      }),
  );
  const kept = new Map<number, SVGGElement>();
  for (const g of places.querySelectorAll<SVGGElement>("g.place")) kept.set(Number(g.dataset.placeId), g);
  for (const [id, g] of kept) if (!byId.has(id)) g.remove();
  for (const p of m.places) {
    let g = kept.get(p.id);
    if (!g) {
      g = el("g", { class: "place" });
      g.dataset.placeId = String(p.id);
      g.append(el("circle", { r: 10 }), el("text", { class: "id", "text-anchor": "middle", y: 4 }), el("text", { class: "name", "text-anchor": "middle", y: -16 }));
      places.append(g);
    }
    g.style.transform = `translate(${sx(p.position.x).toFixed(1)}px, ${sy(p.position.y).toFixed(1)}px)`;
    g.classList.toggle("current", p.id === m.currentPlaceId);
    g.dataset.x = p.position.x.toFixed(2);
    g.dataset.y = p.position.y.toFixed(2);
    // Fill shows the belief: white for none, dark blue for certainty.
    const shade = Math.round(255 - 200 * p.belief);
    const circle = g.querySelector("circle")!;
    circle.setAttribute("r", String(9 + 9 * p.belief));
    circle.setAttribute("fill", `rgb(${shade}, ${Math.min(255, shade + 20)}, 255)`);
    const [idText, nameText] = [g.querySelector("text.id")!, g.querySelector("text.name")!];
    idText.textContent = String(p.id);
    idText.setAttribute("fill", p.belief > 0.5 ? "#fff" : "#1d2733");
    nameText.textContent = placeName(p);
    nameText.setAttribute("y", String(-(13 + 9 * p.belief)));
  }
}

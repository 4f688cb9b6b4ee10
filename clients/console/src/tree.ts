/**
 * An ontology's classes as a tree from SELECT ?class ?label ?parent rows:
 * a class with several parents is shown under each; a class without a
 * parent in the ontology is a root. Cycles (which a loaded ontology does
 * not have) are cut where a class would contain itself.
 */

/** One row of the class query (?parent and ?label may be unbound). */
export interface ClassRow {
  class: string;
  label?: string;
  parent?: string;
}

/** Classes with their labels and children, and the roots. */
export interface ClassTree {
  label: Map<string, string>;
  children: Map<string, string[]>;
  roots: string[];
}

function localName(iri: string): string {
  return iri.split(/[#/]/).pop() || iri;
}

export function classTree(rows: ClassRow[]): ClassTree {
  const label = new Map<string, string>();
  const parents = new Map<string, Set<string>>();
  for (const r of rows) {
    if (!label.has(r.class) || r.label) label.set(r.class, r.label ?? label.get(r.class) ?? localName(r.class));
    if (!parents.has(r.class)) parents.set(r.class, new Set());
    if (r.parent && r.parent !== r.class) parents.get(r.class)!.add(r.parent);
  }
  const children = new Map<string, string[]>();
  const roots: string[] = [];
  for (const [c, ps] of parents) {
    const known = [...ps].filter((p) => parents.has(p));
    if (!known.length) roots.push(c);
    for (const p of known) children.set(p, [...(children.get(p) ?? []), c]);
  }
  const byLabel = (a: string, b: string) => (label.get(a) ?? a).localeCompare(label.get(b) ?? b);
  roots.sort(byLabel);
  for (const list of children.values()) list.sort(byLabel);
  return { label, children, roots };
}

export function renderTree(into: HTMLElement, t: ClassTree): void {
  const node = (c: string, path: Set<string>, depth: number): HTMLLIElement => {
    const li = document.createElement("li");
    li.dataset.class = c;
    const kids = (t.children.get(c) ?? []).filter((k) => !path.has(k));
    const name = document.createElement("span");
    name.textContent = t.label.get(c) ?? c;
    const iri = document.createElement("span");
    iri.className = "iri";
    iri.textContent = c;
    if (!kids.length) {
      const leaf = document.createElement("div");
      leaf.className = "leaf";
      leaf.append(name, iri);
      li.append(leaf);
      return li;
    }
    const details = document.createElement("details");
    details.open = depth < 2;
    const summary = document.createElement("summary");
    summary.append(name, iri);
    const ul = document.createElement("ul");
    const inner = new Set(path).add(c);
    ul.append(...kids.map((k) => node(k, inner, depth + 1)));
    details.append(summary, ul);
    li.append(details);
    return li;
  };
  const ul = document.createElement("ul");
  ul.append(...t.roots.map((r) => node(r, new Set(), 0)));
  into.replaceChildren(ul);
}

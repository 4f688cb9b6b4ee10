//! The invariants of ARCHITECTURE.md, checked against the house as Cargo
//! and the sources have it, so that a change that breaks one fails the
//! test command:
//!
//! * the crate graph is the layering (each crate depends on the layers
//!   below it only), and the heavy or outward-facing crates stay where
//!   they belong (`cargo metadata`: direct dependencies);
//! * the pure core and the ontology crate build without tonic, tokio,
//!   prost or RocksDB, and the core without oxigraph (`cargo tree`: the
//!   whole resolved tree, build dependencies included);
//! * no module circle inside any crate (the `crate::` paths of each
//!   top-level module, re-exports resolved to the module that defines the
//!   item).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn cargo(args: &[&str]) -> String {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo).args(args).current_dir(root()).output().expect("run cargo");
    assert!(out.status.success(), "cargo {args:?} failed:\n{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).expect("utf-8")
}

/// Each workspace package's direct normal (non-dev, non-build)
/// dependencies, by name.
fn direct_dependencies() -> BTreeMap<String, BTreeSet<String>> {
    let meta: serde_json::Value =
        serde_json::from_str(&cargo(&["metadata", "--format-version", "1", "--no-deps", "--offline", "--locked"]))
            .expect("cargo metadata is JSON");
    let mut out = BTreeMap::new();
    for p in meta["packages"].as_array().expect("packages") {
        let deps = p["dependencies"]
            .as_array()
            .expect("dependencies")
            .iter()
            .filter(|d| d["kind"].is_null())
            .map(|d| d["name"].as_str().expect("name").to_string())
            .collect();
        out.insert(p["name"].as_str().expect("name").to_string(), deps);
    }
    out
}

/// Every package in `package`'s resolved tree (normal and build edges, the
/// features this package alone turns on), by name.
fn tree(package: &str) -> BTreeSet<String> {
    cargo(&[
        "tree",
        "-p",
        package,
        "-e",
        "normal,build",
        "--prefix",
        "none",
        "--format",
        "{p}",
        "--offline",
        "--locked",
    ])
    .lines()
    .filter_map(|l| l.split_whitespace().next())
    .map(str::to_string)
    .collect()
}

/// Layers, bottom up: a crate may depend only on crates of lower layers.
const LAYERS: &[&[&str]] = &[
    &["semmap-core", "semmap-journal", "semmap-testkit"],
    &["semmap-ontology", "semmap-cluster"],
    &["semmap-store", "semmap-sim"],
    &["semmap-app"],
    &["semmap-http"],
    &["semmap-grpc"],
    &["semmap"],
];

fn layer(name: &str) -> usize {
    LAYERS.iter().position(|l| l.contains(&name)).unwrap_or_else(|| panic!("{name} has no layer in LAYERS"))
}

#[test]
fn the_crate_graph_is_the_layering() {
    let deps = direct_dependencies();
    let ours: BTreeSet<&str> = LAYERS.iter().flat_map(|l| l.iter().copied()).collect();
    let found: BTreeSet<&str> = deps.keys().map(String::as_str).collect();
    assert_eq!(found, ours, "the workspace's packages are the ones LAYERS places");
    for (package, ds) in &deps {
        for d in ds.iter().filter(|d| ours.contains(d.as_str())) {
            // The simulator's optional remote mapper drives the API from
            // the client side: the one sanctioned upward edge.
            let sanctioned = package == "semmap-sim" && d == "semmap-grpc";
            assert!(
                sanctioned || layer(d) < layer(package),
                "{package} depends on {d}, which is not below it (ARCHITECTURE.md, the crate map)"
            );
        }
    }
}

#[test]
fn outward_facing_crates_are_used_only_where_they_belong() {
    let deps = direct_dependencies();
    let users = |dep: &str| -> BTreeSet<String> {
        deps.iter().filter(|(_, ds)| ds.contains(dep)).map(|(p, _)| p.clone()).collect()
    };
    let set = |names: &[&str]| -> BTreeSet<String> { names.iter().map(|s| s.to_string()).collect() };
    // Only the ontology and store crates name oxigraph.
    assert_eq!(users("oxigraph"), set(&["semmap-ontology", "semmap-store"]), "oxigraph");
    // Only the binary parses arguments and reports errors with anyhow.
    assert_eq!(users("clap"), set(&["semmap"]), "clap");
    assert_eq!(users("anyhow"), set(&["semmap"]), "anyhow");
    // Protobuf and RPC: the gRPC crate, the simulator's remote mapper and the binary.
    for rpc in ["tonic", "prost"] {
        let u = users(rpc);
        assert!(u.is_subset(&set(&["semmap-grpc", "semmap-sim", "semmap"])), "{rpc} is used by {u:?}");
    }
    let u = users("tokio");
    assert!(
        u.is_subset(&set(&["semmap-http", "semmap-grpc", "semmap-sim", "semmap-cluster", "semmap"])),
        "tokio is used by {u:?}"
    );
    // The NATS client: the cluster's step log only (and the tests that
    // tamper with its streams).
    assert_eq!(users("async-nats"), set(&["semmap-cluster"]), "async-nats");
    // RDF canonicalisation, isomorphism and reasoning: the ontology layer's
    // (the rest of the house asks it for hashes and entailments).
    for rdf_tool in ["sophia_api", "sophia_c14n", "sophia_isomorphism", "reasonable"] {
        assert_eq!(users(rdf_tool), set(&["semmap-ontology"]), "{rdf_tool}");
    }
    // HTTP routing: the HTTP face, and nothing else names axum.
    assert_eq!(users("axum"), set(&["semmap-http"]), "axum");
}

#[test]
fn the_core_and_the_ontology_build_without_rpc_async_or_rocksdb() {
    let forbidden = ["tonic", "tokio", "prost", "oxrocksdb-sys", "rocksdb", "librocksdb-sys"];
    for (package, extra) in [("semmap-core", &["oxigraph", "spargebra"][..]), ("semmap-ontology", &[][..])] {
        let t = tree(package);
        assert!(t.contains(package), "cargo tree -p {package} lists the package itself: {t:?}");
        for f in forbidden.iter().chain(extra) {
            assert!(!t.contains(*f), "{package}'s dependency tree holds {f}");
        }
    }
    // The application core is synchronous and knows no RPC.
    let t = tree("semmap-app");
    for f in ["tonic", "tokio", "prost"] {
        assert!(!t.contains(f), "semmap-app's dependency tree holds {f}");
    }
    // The HTTP face knows no protobuf and no gRPC.
    let t = tree("semmap-http");
    for f in ["tonic", "prost"] {
        assert!(!t.contains(f), "semmap-http's dependency tree holds {f}");
    }
    // And the check can see what it looks for: the server has them all.
    let t = tree("semmap-grpc");
    assert!(t.contains("tonic") && t.contains("tokio") && t.contains("prost"), "{t:?}");
}

/// A crate's top-level modules and the text of each (a directory module is
/// all of its files).
fn modules_of(src: &Path) -> (String, BTreeMap<String, String>) {
    let mut root_text = String::new();
    let mut modules = BTreeMap::new();
    for entry in std::fs::read_dir(src).expect("src dir") {
        let path = entry.expect("entry").path();
        let name = path.file_stem().and_then(|s| s.to_str()).unwrap_or_default().to_string();
        if path.is_dir() {
            let mut text = String::new();
            for f in std::fs::read_dir(&path).expect("module dir") {
                let f = f.expect("entry").path();
                if f.extension().is_some_and(|e| e == "rs") {
                    text.push_str(&std::fs::read_to_string(&f).expect("read"));
                }
            }
            modules.insert(name, text);
        } else if path.extension().is_some_and(|e| e == "rs") {
            let text = std::fs::read_to_string(&path).expect("read");
            if name == "lib" || name == "main" {
                root_text = text;
            } else {
                modules.insert(name, text);
            }
        }
    }
    (root_text, modules)
}

/// The first segments of the paths after each `prefix` (e.g. `crate::`):
/// `crate::a::b` gives `a`; `crate::{a, b::c}` gives `a` and `b`.
fn paths_after(text: &str, prefix: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let ident = |s: &str| -> String { s.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect() };
    let mut rest = text;
    while let Some(i) = rest.find(prefix) {
        let after = &rest[i + prefix.len()..];
        if let Some(group) = after.strip_prefix('{') {
            // A group: its top-level elements, up to the matching brace.
            let mut depth = 1;
            let mut element = String::new();
            for c in group.chars() {
                match c {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    _ => {}
                }
                if depth == 0 || (c == ',' && depth == 1) {
                    let e = element.trim().to_string();
                    let first = ident(&e);
                    let second = e.strip_prefix(&first).and_then(|r| r.strip_prefix("::")).map(ident);
                    out.push((first, second.unwrap_or_default()));
                    element.clear();
                    if depth == 0 {
                        break;
                    }
                } else {
                    element.push(c);
                }
            }
        } else {
            let first = ident(after);
            let second = after[first.len()..].strip_prefix("::").map(ident).unwrap_or_default();
            out.push((first, second));
        }
        rest = &rest[i + prefix.len()..];
    }
    out
}

/// Module → the modules it takes names from. A `crate::X` path counts when
/// X is a module, or an item the root re-exports from module X.
fn module_edges(root_text: &str, modules: &BTreeMap<String, String>) -> BTreeMap<String, BTreeSet<String>> {
    // The root's `use m::{A, B}` / `pub use m::A` lines: item → module.
    let mut defined_in: BTreeMap<String, String> = BTreeMap::new();
    for stmt in root_text.split(';') {
        let code: Vec<&str> =
            stmt.lines().filter(|l| !l.trim_start().starts_with("//") && !l.trim_start().starts_with('#')).collect();
        let joined = code.join("\n");
        let s = joined.trim_start();
        let Some(body) = ["pub use ", "pub(crate) use ", "use "].iter().find_map(|p| s.strip_prefix(p)) else {
            continue;
        };
        for (m, item) in paths_after(&format!("::{body}"), "::").into_iter().take(1) {
            if !modules.contains_key(&m) {
                continue;
            }
            let names = if body.contains('{') {
                paths_after(&format!("x::{}", &body[body.find('{').unwrap()..]), "x::")
                    .into_iter()
                    .map(|(n, _)| n)
                    .collect()
            } else {
                vec![item]
            };
            for n in names {
                defined_in.insert(n, m.clone());
            }
        }
    }
    let mut edges = BTreeMap::new();
    for (name, text) in modules {
        let mut to = BTreeSet::new();
        for (first, _) in paths_after(text, "crate::") {
            let target = if modules.contains_key(&first) { Some(first) } else { defined_in.get(&first).cloned() };
            if let Some(t) = target.filter(|t| t != name) {
                to.insert(t);
            }
        }
        edges.insert(name.clone(), to);
    }
    edges
}

/// A circle of modules, if any (as the path that closes it).
fn find_circle(edges: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        edges: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        path: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(n.to_string(), 1);
        path.push(n.to_string());
        for m in edges.get(n).into_iter().flatten() {
            match state.get(m.as_str()).copied().unwrap_or(0) {
                1 => {
                    let start = path.iter().position(|p| p == m).expect("on the path");
                    let mut circle = path[start..].to_vec();
                    circle.push(m.clone());
                    return Some(circle);
                }
                0 => {
                    if let Some(c) = visit(m, edges, state, path) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        path.pop();
        state.insert(n.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for n in edges.keys() {
        if state.get(n.as_str()).copied().unwrap_or(0) == 0
            && let Some(c) = visit(n, edges, &mut state, &mut Vec::new())
        {
            return Some(c);
        }
    }
    None
}

#[test]
fn no_crate_has_a_module_circle() {
    let mut srcs = vec![root().join("src")];
    for entry in std::fs::read_dir(root().join("crates")).expect("crates/") {
        srcs.push(entry.expect("entry").path().join("src"));
    }
    let mut checked = 0;
    for src in srcs {
        let (root_text, modules) = modules_of(&src);
        let edges = module_edges(&root_text, &modules);
        if let Some(c) = find_circle(&edges) {
            panic!("module circle in {}: {}", src.display(), c.join(" -> "));
        }
        checked += modules.len();
    }
    assert!(checked >= 20, "only {checked} modules were found");
}

/// The checker sees a circle through a re-exported item, and none where
/// the same modules only point one way.
#[test]
fn the_circle_check_sees_circles() {
    let root_text = "mod a;\nmod b;\npub use a::{Alpha, helper};\npub use b::Beta;\n";
    let modules: BTreeMap<String, String> = [
        ("a".to_string(), "use crate::Beta;\nfn f() {}".to_string()),
        ("b".to_string(), "use crate::{Alpha, c::x};\n".to_string()),
        ("c".to_string(), "pub fn x() {}".to_string()),
    ]
    .into();
    let edges = module_edges(root_text, &modules);
    assert_eq!(edges["b"], ["a".to_string(), "c".to_string()].into());
    let circle = find_circle(&edges).expect("a -> b -> a");
    assert_eq!(circle.first(), circle.last());
    assert_eq!(circle.len(), 3);

    let one_way: BTreeMap<String, String> =
        [("a".to_string(), "use crate::Beta;".to_string()), ("b".to_string(), "fn g() {}".to_string())].into();
    assert_eq!(find_circle(&module_edges(root_text, &one_way)), None);
}

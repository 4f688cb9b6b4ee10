// Builds the console into crates/http/console/, the files `semmap serve`
// compiles in (include_bytes!): app.js (src/ and @semmap/client bundled by
// esbuild, with the example queries of tests/queries/), app.css,
// index.html, and YASGUI's own published build, copied from the npm
// package as it is. Everything is bundled here, at build time: the page
// loads nothing from anywhere but the server.
//
//   node build.mjs          write crates/http/console/
//   node build.mjs --check  build elsewhere and fail if the committed files differ
//   node build.mjs --test   bundle the browser test for Node (dist-test/)
import { build } from "esbuild";
import { copyFileSync, mkdirSync, mkdtempSync, readFileSync, readdirSync, rmSync, writeFileSync } from "node:fs";
import { createRequire } from "node:module";
import { tmpdir } from "node:os";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";

const here = dirname(fileURLToPath(import.meta.url));
const root = join(here, "..", "..");
const committed = join(root, "crates", "http", "console");
const mode = process.argv[2] ?? "";

if (mode === "--test") {
  await build({
    entryPoints: [join(here, "test", "console.test.ts")],
    bundle: true,
    format: "esm",
    platform: "node",
    target: "node20",
    packages: "external",
    outfile: join(here, "dist-test", "console.test.mjs"),
    logLevel: "warning",
  });
  process.exit(0);
}

/** The golden queries as examples: name (the file's stem) and text. */
function examples() {
  const dir = join(root, "tests", "queries");
  return readdirSync(dir)
    .filter((f) => f.endsWith(".rq"))
    .sort()
    .map((f) => ({ name: f.slice(0, -3).replaceAll("_", " "), text: readFileSync(join(dir, f), "utf8") }));
}

async function buildInto(out) {
  mkdirSync(out, { recursive: true });
  await build({
    entryPoints: [join(here, "src", "main.ts")],
    bundle: true,
    format: "iife",
    platform: "browser",
    target: "es2022",
    minify: true,
    legalComments: "none",
    define: { __EXAMPLES__: JSON.stringify(examples()) },
    outfile: join(out, "app.js"),
    logLevel: "warning",
  });
  copyFileSync(join(here, "index.html"), join(out, "index.html"));
  copyFileSync(join(here, "app.css"), join(out, "app.css"));
  const yasgui = dirname(createRequire(import.meta.url).resolve("@zazuko/yasgui/package.json"));
  for (const f of ["yasgui.min.js", "yasgui.min.css"]) copyFileSync(join(yasgui, "build", f), join(out, f));
}

const FILES = ["index.html", "app.js", "app.css", "yasgui.min.js", "yasgui.min.css"];

if (mode === "--check") {
  const scratch = mkdtempSync(join(tmpdir(), "semmap-console-"));
  await buildInto(scratch);
  const stale = FILES.filter((f) => !readFileSync(join(scratch, f)).equals(readFileSync(join(committed, f))));
  rmSync(scratch, { recursive: true, force: true });
  if (stale.length) {
    console.error(`crates/http/console/ is stale (${stale.join(", ")}): run \`npm run build -w @semmap/console\` and commit it`);
    process.exit(1);
  }
  console.log(`crates/http/console/ matches a fresh build (${FILES.length} files)`);
} else {
  await buildInto(committed);
  writeFileSync(join(committed, "README.md"), "Built by clients/console (`npm run build -w @semmap/console`); do not edit.\n");
}

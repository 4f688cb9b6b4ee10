// Bundles the page for browsers (dist/) and the browser test for Node
// (dist-test/). esbuild inlines @semmap/client and Connect-ES into one
// file, so the page needs no import maps or dev server.
import { build } from "esbuild";
import { copyFileSync, mkdirSync } from "node:fs";

mkdirSync("dist", { recursive: true });
await build({
  entryPoints: ["src/main.ts"],
  bundle: true,
  format: "esm",
  platform: "browser",
  target: "es2022",
  outfile: "dist/app.js",
  sourcemap: true,
  logLevel: "warning",
});
copyFileSync("index.html", "dist/index.html");

// The test imports the semmap server helper from the TypeScript client's
// tests by relative path; bundling resolves it, while packages (playwright)
// stay external and load from node_modules at run time.
await build({
  entryPoints: ["test/page.test.ts"],
  bundle: true,
  format: "esm",
  platform: "node",
  target: "node20",
  packages: "external",
  outfile: "dist-test/page.test.mjs",
  logLevel: "warning",
});

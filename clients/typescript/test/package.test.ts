/**
 * The package as users get it: `npm pack` of this directory, installed into a
 * scratch project of its own (its dependencies from the registry), and a
 * walk run there through the package's public entry points ("@semmap/client"
 * and "@semmap/client/node"), so the `exports` map and the files list are what
 * is tested, not this checkout's sources.
 */
import assert from "node:assert/strict";
import { execFile } from "node:child_process";
import { mkdtempSync, readdirSync, rmSync, writeFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { dirname, join } from "node:path";
import { after, before, test } from "node:test";
import { fileURLToPath } from "node:url";
import { promisify } from "node:util";

import { startServer, type RunningServer } from "./server.js";

const run = promisify(execFile);
const pkg = join(dirname(fileURLToPath(import.meta.url)), "..", ".."); // clients/typescript
let server: RunningServer;
let scratch: string;
before(async () => {
  server = await startServer();
  scratch = mkdtempSync(join(tmpdir(), "semmap-npm-pack-"));
});
after(async () => {
  await server?.stop();
  if (scratch) rmSync(scratch, { recursive: true, force: true });
});

test("npm pack installs into a fresh project and walks a loop", async () => {
  await run("npm", ["pack", "--silent", "--pack-destination", scratch], { cwd: pkg, timeout: 120_000 });
  const tarball = readdirSync(scratch).find((f) => f.startsWith("semmap-client-") && f.endsWith(".tgz"));
  assert.ok(tarball, readdirSync(scratch).join());
  const { stdout: listing } = await run("tar", ["-tzf", join(scratch, tarball)]);
  assert.ok(listing.includes("package/dist/src/node.js") && listing.includes("package/dist/src/index.d.ts"), listing);
  assert.ok(!listing.includes("package/test/") && !listing.includes("package/src/"), "only what the package needs");
  const app = join(scratch, "app");
  await run("mkdir", ["-p", app]);
  writeFileSync(join(app, "package.json"), JSON.stringify({ name: "app", private: true, type: "module" }));
  await run("npm", ["install", "--no-audit", "--no-fund", "--loglevel=error", join(scratch, tarball)], { cwd: app, timeout: 300_000 });
  writeFileSync(
    join(app, "walk.mjs"),
    `import { SemmapError } from "@semmap/client";
import { connectNode } from "@semmap/client/node";
const c = connectNode(process.argv[2]);
await c.createSession("urban", { sessionId: "packed" });
const legs = [[0.02, 100], [1.6, 101], [3.16, 99], [4.7, 98]];
const words = ["bakery", "church", "chemist", "pizzeria", "traffic lights"];
let last;
for (const [i, w] of words.entries()) {
  const l = legs[i - 1];
  last = await c.localize("packed", { labels: [w], legs: l ? [{ headingRad: l[0], distanceM: l[1] }] : [] });
}
try { await c.localize("packed", { labels: ["bakrey"] }); } catch (e) { console.log("refused:", e instanceof SemmapError, e.codeName); }
console.log("place", last.placeId, "loop closed", last.loopClosed);
`,
  );
  const { stdout } = await run(process.execPath, ["walk.mjs", server.baseUrl], { cwd: app, timeout: 60_000 });
  assert.match(stdout, /refused: true InvalidArgument/);
  assert.match(stdout, /place 1 loop closed true/);
});

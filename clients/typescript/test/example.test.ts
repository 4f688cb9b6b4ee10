/** examples/walk.ts runs against the server and closes the loop. */
import assert from "node:assert/strict";
import { execFile } from "node:child_process";
import { dirname, join } from "node:path";
import { after, before, test } from "node:test";
import { fileURLToPath } from "node:url";
import { promisify } from "node:util";

import { startServer, type RunningServer } from "./server.js";

const example = join(dirname(fileURLToPath(import.meta.url)), "..", "examples", "walk.js");
let server: RunningServer;
before(async () => {
  server = await startServer();
});
after(async () => {
  await server?.stop();
});

test("the walk example", async () => {
  const { stdout } = await promisify(execFile)(process.execPath, [example, server.baseUrl], { timeout: 60_000 });
  assert.match(stdout, /step 5: place 1 at \(0, 0\) m, loop closed; posterior p1=0\.9/);
  assert.match(stdout, /the walker is at place 1: Bakery, Traffic lights/);
  assert.match(stdout, /place 1: 2 word\(s\) said/);
});

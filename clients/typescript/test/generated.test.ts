/** The committed src/gen is what `buf generate` makes from ../../proto now. */
import assert from "node:assert/strict";
import { execFileSync } from "node:child_process";
import { mkdtempSync, readdirSync, readFileSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { dirname, join, relative, resolve } from "node:path";
import { test } from "node:test";
import { fileURLToPath } from "node:url";

// dist/test/generated.test.js -> the package root.
const root = resolve(dirname(fileURLToPath(import.meta.url)), "..", "..");

function files(dir: string): string[] {
  return readdirSync(dir, { recursive: true, withFileTypes: true })
    .filter((e) => e.isFile())
    .map((e) => relative(dir, join(e.parentPath, e.name)))
    .sort();
}

test("src/gen is current with proto/", () => {
  const out = mkdtempSync(join(tmpdir(), "semmap-gen-"));
  try {
    execFileSync(join(root, "..", "node_modules", ".bin", "buf"), ["generate", "--template", "buf.gen.yaml", "-o", out], {
      cwd: root,
      stdio: ["ignore", "inherit", "inherit"],
    });
    const fresh = join(out, "src", "gen");
    const committed = join(root, "src", "gen");
    assert.deepEqual(files(fresh), files(committed));
    for (const f of files(fresh)) {
      assert.equal(readFileSync(join(fresh, f), "utf8"), readFileSync(join(committed, f), "utf8"), `${f} is stale: npm run generate`);
    }
  } finally {
    rmSync(out, { recursive: true, force: true });
  }
});

/**
 * The page in headless Chromium (Debian's /usr/bin/chromium, driven by
 * playwright-core; no browser download) at a phone viewport. The page is
 * served from its own loopback port, so every call to semmap is
 * cross-origin and the server's CORS answers are exercised for real.
 */
import assert from "node:assert/strict";
import { createReadStream, existsSync, mkdirSync, mkdtempSync, rmSync } from "node:fs";
import { createServer, type Server } from "node:http";
import type { AddressInfo } from "node:net";
import { tmpdir } from "node:os";
import { dirname, extname, join, normalize } from "node:path";
import { after, before, test } from "node:test";
import { fileURLToPath } from "node:url";

import { chromium, type BrowserContext } from "playwright-core";

import { startServer, type RunningServer } from "../../typescript/test/server.js";

const here = dirname(fileURLToPath(import.meta.url)); // dist-test/
const webRoot = join(here, "..");
const distDir = join(webRoot, "dist");
const outDir = join(webRoot, "test-output");
const CHROMIUM = process.env.CHROMIUM_BIN ?? "/usr/bin/chromium";
const TYPES: Record<string, string> = { ".html": "text/html", ".js": "text/javascript", ".map": "application/json" };

/** A static file server for dist/ on 127.0.0.1 and a free port. */
async function serveDist(): Promise<{ server: Server; origin: string }> {
  const server = createServer((req, res) => {
    const path = normalize(new URL(req.url ?? "/", "http://x").pathname).replace(/^(\.\.[/\\])+/, "");
    const file = join(distDir, path === "/" ? "index.html" : path);
    if (!file.startsWith(distDir) || !existsSync(file)) {
      res.writeHead(404).end();
      return;
    }
    res.writeHead(200, { "content-type": TYPES[extname(file)] ?? "application/octet-stream" });
    createReadStream(file).pipe(res);
  });
  await new Promise<void>((resolve) => server.listen(0, "127.0.0.1", resolve));
  return { server, origin: `http://127.0.0.1:${(server.address() as AddressInfo).port}` };
}

let semmap: RunningServer;
let page: { server: Server; origin: string };
let context: BrowserContext;
let profile: string;

before(async () => {
  semmap = await startServer();
  page = await serveDist();
  profile = mkdtempSync(join(tmpdir(), "semmap-chromium-"));
  // launchPersistentContext because a fresh --user-data-dir is what keeps
  // runs independent; playwright refuses that flag in launch().
  context = await chromium.launchPersistentContext(profile, {
    executablePath: CHROMIUM,
    headless: true,
    args: [
      "--headless",
      "--no-sandbox",
      "--disable-gpu",
      "--disable-quic",
      "--disable-background-networking",
      "--disable-component-update",
      "--disable-sync",
      "--no-first-run",
    ],
    viewport: { width: 390, height: 844 },
    deviceScaleFactor: 2,
    isMobile: true,
    hasTouch: true,
  });
});

after(async () => {
  await context?.close();
  await new Promise((resolve) => page?.server.close(resolve));
  await semmap?.stop();
  if (profile) rmSync(profile, { recursive: true, force: true });
});

test("the page walks a loop over gRPC-Web and draws the places", async () => {
  const tab = await context.newPage();
  const problems: string[] = [];
  tab.on("console", (m) => {
    if (m.type() === "error") problems.push(m.text());
  });
  tab.on("pageerror", (e) => problems.push(e.message));
  const semmapRequests: string[] = [];
  tab.on("request", (r) => {
    if (r.url().startsWith(semmap.baseUrl)) semmapRequests.push(`${r.method()} ${new URL(r.url()).pathname}`);
  });

  assert.notEqual(new URL(page.origin).port, new URL(semmap.baseUrl).port, "page and API must be different origins");
  await tab.goto(`${page.origin}/index.html?server=${encodeURIComponent(semmap.baseUrl)}`);
  await tab.waitForSelector("body[data-state=done], body[data-state=error]", { timeout: 30_000 });
  const status = await tab.textContent("#status");
  assert.equal(await tab.getAttribute("body", "data-state"), "done", `page failed: ${status}`);
  assert.deepEqual(problems, []);

  // Six steps over gRPC-Web Localize, the loop closed back at the church.
  assert.equal(semmapRequests.filter((r) => r === "POST /semmap.v1.SessionService/Localize").length, 6);
  assert.match(status ?? "", /walked 6 steps, 4 places; you are at Church/);

  const labels = await tab.$$eval("#map g[data-place-id] text:first-of-type", (ts) => ts.map((t) => t.textContent));
  assert.deepEqual(labels, ["Bakery / Traffic lights", "Church", "Pharmacy", "Pizzeria"]);
  assert.equal(await tab.getAttribute("#map circle.here", "data-current"), "2");
  const items = await tab.$$eval("#places li", (lis) => lis.map((li) => [li.dataset.placeId, li.className, li.textContent]));
  assert.equal(items.length, 4);
  const current = items.find(([, cls]) => cls === "current");
  assert.ok(current && current[0] === "2" && /Church — belief (9\d|100)\.\d%/.test(current[2] ?? ""), JSON.stringify(items));

  // The SVG is laid out inside the phone's width.
  const box = await tab.locator("#map").boundingBox();
  assert.ok(box && box.width <= 390 && box.width > 300, JSON.stringify(box));

  mkdirSync(outDir, { recursive: true });
  await tab.screenshot({ path: join(outDir, "walk.png"), fullPage: true });
  assert.ok(existsSync(join(outDir, "walk.png")));
});

test("with no server at the address, the page says which address it tried and how to change it", async () => {
  const tab = await context.newPage();
  // Port 9 (discard) on loopback: nothing listens there.
  const nowhere = "http://127.0.0.1:9";
  await tab.goto(`${page.origin}/index.html?server=${encodeURIComponent(nowhere)}`);
  await tab.waitForSelector("body[data-state=done], body[data-state=error]", { timeout: 30_000 });
  assert.equal(await tab.getAttribute("body", "data-state"), "error");
  const status = (await tab.textContent("#status")) ?? "";
  assert.ok(status.includes(nowhere) && status.includes("?server="), status);
});

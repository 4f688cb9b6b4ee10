/**
 * The console in headless Chromium (Debian's /usr/bin/chromium, driven by
 * playwright-core) against a real `semmap serve` with API tokens, at phone
 * (390×844) and desktop (1280×800) size: the token is asked for and
 * entered; a session opened while a Node client walks it shows each new
 * place without a reload; a SPARQL query run in YASGUI shows its rows; the
 * ontology's classes show as a tree. Screenshots: console/test-output/.
 */
import assert from "node:assert/strict";
import { mkdirSync, mkdtempSync, readFileSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { dirname, join } from "node:path";
import { after, before, test } from "node:test";
import { fileURLToPath } from "node:url";

import { chromium, type BrowserContext, type Page } from "playwright-core";

import { SemmapClient } from "@semmap/client";
import { grpcTransport } from "@semmap/client/node";
import { SQUARE_WALK, startServer, type RunningServer } from "../../typescript/test/server.js";

const here = dirname(fileURLToPath(import.meta.url)); // dist-test/
const outDir = join(here, "..", "test-output");
const CHROMIUM = process.env.CHROMIUM_BIN ?? "/usr/bin/chromium";
const TOKEN = "console-test-token-0123456789";

let semmap: RunningServer;
let walker: SemmapClient;
let context: BrowserContext;
let profile: string;

before(async () => {
  semmap = await startServer({ tokens: `${TOKEN} walkers` });
  walker = new SemmapClient(grpcTransport(semmap.baseUrl, { token: TOKEN }));
  mkdirSync(outDir, { recursive: true });
  profile = mkdtempSync(join(tmpdir(), "semmap-console-chromium-"));
  context = await chromium.launchPersistentContext(profile, {
    executablePath: CHROMIUM,
    acceptDownloads: true,
    headless: true,
    args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"],
  });
});

after(async () => {
  await context?.close();
  await semmap?.stop();
  if (profile) rmSync(profile, { recursive: true, force: true });
});

/** Errors the page logs or throws: none is acceptable. */
function watchErrors(page: Page): string[] {
  const errors: string[] = [];
  page.on("pageerror", (e) => errors.push(`pageerror: ${e.message}`));
  page.on("console", (m) => {
    if (m.type() === "error") errors.push(`console: ${m.text()}`);
  });
  page.on("requestfailed", (r) => errors.push(`request failed: ${r.url()} ${r.failure()?.errorText ?? ""}`));
  return errors;
}

for (const [name, viewport] of [
  ["phone", { width: 390, height: 844 }],
  ["desktop", { width: 1280, height: 800 }],
] as const) {
  test(`the console at ${name} size: token, a live walk, a query, the class tree`, async () => {
    const id = `console-${name}`;
    await walker.createSession("urban", { sessionId: id });
    await walker.localize(id, SQUARE_WALK[0]!);

    const page = await context.newPage();
    await page.setViewportSize(viewport);
    try {
      await walkQueryBrowse(page, name, id, viewport.width);
    } catch (err) {
      // What the page showed when it failed, for whoever reads the log.
      await page.screenshot({ path: join(outDir, `${name}-failed.png`), fullPage: true }).catch(() => undefined);
      throw err;
    } finally {
      await page.close();
    }
  });
}

async function walkQueryBrowse(page: Page, name: string, id: string, width: number): Promise<void> {
  {
    const errors = watchErrors(page);
    const requests: string[] = [];
    page.on("request", (r) => requests.push(r.url()));
    await page.goto(`${semmap.baseUrl}/`);
    // No token yet: the server refuses, and the page says what to do.
    await page.waitForFunction(() => document.querySelector("#status")?.textContent?.includes("API token"));
    await page.fill("#token", TOKEN);
    await page.click("#auth button");
    await page.click(`#sessions [data-session="${id}"]`);
    await page.waitForFunction(() => document.body.dataset.steps === "1");
    // A marker on the window: a reload would lose it.
    await page.evaluate(() => ((window as unknown as { marker: number }).marker = 42));

    for (const obs of SQUARE_WALK.slice(1, 5)) await walker.localize(id, obs);
    await page.waitForFunction(() => document.body.dataset.steps === "5", undefined, { timeout: 15_000 });
    const places = await page.locator("#map g.place").count();
    assert.equal(places, (await walker.getMap(id)).places.length, "every place of the map is drawn");
    assert.equal(places, 4, "the square's four corners; the fifth step closed the loop");
    assert.equal(await page.locator("#places tbody tr").count(), 4);
    assert.equal(await page.locator("#map g.place.current").getAttribute("data-place-id"), "1", "back at the first corner");
    assert.equal(await page.evaluate(() => (window as unknown as { marker?: number }).marker), 42, "updated without a reload");
    assert.match((await page.textContent("#live")) ?? "", /live · step 5 · 4 places/);
    await page.screenshot({ path: join(outDir, `${name}-session.png`), fullPage: true });

    // The export buttons download the map as ExportMap gives it.
    const [download] = await Promise.all([page.waitForEvent("download"), page.click('[data-export="geojson"]')]);
    assert.equal(download.suggestedFilename(), `${id}.geojson`);
    const saved = join(outDir, `${name}-export.geojson`);
    await download.saveAs(saved);
    const geo = JSON.parse(readFileSync(saved, "utf8")) as { type: string; features: unknown[] };
    assert.equal(geo.type, "FeatureCollection");
    assert.ok(geo.features.length >= 4, `${geo.features.length} features`);

    await page.click('nav [data-tab="query"]');
    await page.waitForSelector(".yasqe .CodeMirror");
    assert.match((await page.textContent("#dataset")) ?? "", new RegExp(`session ${id} \\+ ontology urban`));
    await page.click(".yasqe_queryButton");
    // The first query lists the places: one row each.
    await page.waitForFunction(() => document.querySelectorAll(".yasr tbody tr").length === 4, undefined, { timeout: 15_000 });
    const firstRow = (await page.locator(".yasr tbody tr").first().textContent()) ?? "";
    assert.match(firstRow, /Bakery|Traffic lights/, `the most believed place is the first corner: ${firstRow}`);
    await page.screenshot({ path: join(outDir, `${name}-query.png`), fullPage: true });

    await page.click('nav [data-tab="ontologies"]');
    // Bakery is deep in the tree, under collapsed branches: attached, not shown.
    await page.waitForSelector('#tree [data-class$="#Bakery"]', { state: "attached" });
    const classes = await page.locator("#tree li[data-class]").count();
    assert.ok(classes >= (await walker.getOntology("urban")).classCount, `${classes} tree nodes`);
    assert.ok(await page.locator('#ontologies [data-ontology="indoor"]').isVisible(), "every ontology is listed");
    await page.screenshot({ path: join(outDir, `${name}-ontologies.png`), fullPage: true });

    // The page loaded nothing from anywhere but the server.
    const foreign = requests.filter((u) => !u.startsWith(semmap.baseUrl) && !u.startsWith("data:") && !u.startsWith("blob:"));
    assert.deepEqual(foreign, [], "no CDN, no other origin");
    // The page scrolls vertically only: nothing wider than the viewport.
    const overflow = await page.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
    assert.ok(overflow <= 1, `the page is ${overflow}px wider than the ${width}px viewport`);
    // The 401 before the token was entered is expected; nothing else.
    assert.deepEqual(errors.filter((e) => !e.includes("401") && !e.includes("Unauthenticated")), []);
  }
}

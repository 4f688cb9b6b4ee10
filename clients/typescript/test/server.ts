/**
 * Starts the real `semmap serve` on a free loopback port (port 0, the OS
 * picks) with a temporary data dir, and waits for its "listening on" line.
 *
 * The binary is $SEMMAP_BIN, else $CARGO_TARGET_DIR/debug/semmap with
 * CARGO_TARGET_DIR defaulting to ~/.cache/semmap-target (clients/test.sh
 * builds it).
 */
import { spawn, type ChildProcess } from "node:child_process";
import { existsSync, mkdtempSync, rmSync } from "node:fs";
import { homedir, tmpdir } from "node:os";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";
import { createInterface } from "node:readline";

export interface RunningServer {
  /** `http://127.0.0.1:PORT` */
  baseUrl: string;
  stop(): Promise<void>;
}

/** clients/testdata: the TLS test certificate and key. */
export const TESTDATA = join(dirname(fileURLToPath(import.meta.url)), "..", "..", "..", "testdata");

export function semmapBin(): string {
  if (process.env.SEMMAP_BIN) return process.env.SEMMAP_BIN;
  const target = process.env.CARGO_TARGET_DIR || join(homedir(), ".cache", "semmap-target");
  return join(target, "debug", "semmap");
}

/**
 * `tokens`: `TOKEN TENANT [admin]` lines, as SEMMAP_TOKENS takes them
 * (authentication on); `tls`: serve over TLS with clients/testdata's
 * certificate (for localhost and 127.0.0.1), and an `https://` base URL.
 */
export async function startServer(opts: { tokens?: string; tls?: boolean } = {}): Promise<RunningServer> {
  const bin = semmapBin();
  if (!existsSync(bin)) throw new Error(`semmap binary not found at ${bin}: cargo build --bin semmap, or set SEMMAP_BIN`);
  const dataDir = mkdtempSync(join(tmpdir(), "semmap-ts-"));
  const tlsArgs = opts.tls ? ["--tls-cert", join(TESTDATA, "server.crt"), "--tls-key", join(TESTDATA, "server.key")] : [];
  const child: ChildProcess = spawn(bin, ["serve", "--listen", "127.0.0.1:0", "--data-dir", dataDir, ...tlsArgs], {
    stdio: ["ignore", "pipe", "ignore"],
    env: opts.tokens ? { ...process.env, SEMMAP_TOKENS: opts.tokens } : process.env,
  });
  const exited = new Promise<void>((resolve) => child.once("exit", () => resolve()));
  const addr = await new Promise<string>((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error("semmap serve did not print its address within 60 s")), 60_000);
    const lines = createInterface({ input: child.stdout! });
    lines.once("line", (line) => {
      clearTimeout(timer);
      if (line.startsWith("listening on ")) resolve(line.slice("listening on ".length).trim());
      else reject(new Error(`unexpected first line from semmap serve: ${line}`));
    });
    child.once("exit", (code) => {
      clearTimeout(timer);
      reject(new Error(`semmap serve exited with ${code} before listening`));
    });
  });
  return {
    baseUrl: `${opts.tls ? "https" : "http"}://${addr}`,
    async stop() {
      child.kill("SIGTERM");
      const killer = setTimeout(() => child.kill("SIGKILL"), 20_000);
      await exited;
      clearTimeout(killer);
      rmSync(dataDir, { recursive: true, force: true });
    },
  };
}

/** The square walk of tests/service.rs: a lap, a second lap in other words, and a new place. */
export const SQUARE_WALK = [
  { labels: ["bakery"] },
  { labels: ["church"], legs: [{ headingRad: 0.02, distanceM: 100 }] },
  { labels: ["chemist"], legs: [{ headingRad: 1.6, distanceM: 101 }] },
  { labels: ["pizzeria"], legs: [{ headingRad: 3.16, distanceM: 99 }] },
  { labels: ["traffic lights"], legs: [{ headingRad: 4.7, distanceM: 98 }] },
  { labels: ["Chiesa"], legs: [{ headingRad: 0.03, distanceM: 103 }] },
  { labels: ["shop"], legs: [{ headingRad: 1.58, distanceM: 100 }] },
  { labels: ["restaurant"], legs: [{ headingRad: 3.12, distanceM: 100 }] },
  { labels: ["stoplight", "panetteria"], legs: [{ headingRad: 4.72, distanceM: 101 }] },
  {
    labels: ["fountain"],
    legs: [
      { headingRad: 0, distanceM: 50 },
      { headingRad: Math.PI / 2, distanceM: 50 },
    ],
  },
];

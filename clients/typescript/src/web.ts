/**
 * The browser / React Native transport: gRPC-Web over fetch. semmap serve
 * answers gRPC-Web with CORS on the same port as gRPC.
 */
import { createGrpcWebTransport } from "@connectrpc/connect-web";
import type { Transport } from "@connectrpc/connect";

import { SemmapClient } from "./client.js";
import { interceptorsOf, type ConnectOptions } from "./auth.js";

export type { ConnectOptions } from "./auth.js";

export function webTransport(baseUrl: string, opts: ConnectOptions = {}): Transport {
  return createGrpcWebTransport({ baseUrl, interceptors: interceptorsOf(opts) });
}

/**
 * A client over gRPC-Web, e.g. `connectWeb("http://127.0.0.1:50051", { token })`.
 * Walk is not available (browsers cannot stream a request); use localize.
 */
export function connectWeb(baseUrl: string, opts: ConnectOptions = {}): SemmapClient {
  return new SemmapClient(webTransport(baseUrl, opts));
}

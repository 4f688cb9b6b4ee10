/**
 * The browser / React Native transport: gRPC-Web over fetch. semmap serve
 * answers gRPC-Web with CORS on the same port as gRPC.
 */
import { createGrpcWebTransport } from "@connectrpc/connect-web";
import type { Transport } from "@connectrpc/connect";

import { SemmapClient } from "./client.js";

export function webTransport(baseUrl: string): Transport {
  return createGrpcWebTransport({ baseUrl });
}

/** A client over gRPC-Web, e.g. `connectWeb("http://127.0.0.1:50051")`. Walk is not available; use localize. */
export function connectWeb(baseUrl: string): SemmapClient {
  return new SemmapClient(webTransport(baseUrl));
}

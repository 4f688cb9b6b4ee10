/**
 * Transports for Node. tonic speaks gRPC and gRPC-Web but not the Connect
 * protocol, so these are the two that work against `semmap serve`.
 */
import { createGrpcTransport, createGrpcWebTransport } from "@connectrpc/connect-node";
import type { Transport } from "@connectrpc/connect";

import { SemmapClient } from "./client.js";
import { bearer, type ConnectOptions } from "./auth.js";

export type { ConnectOptions } from "./auth.js";

/** gRPC over HTTP/2 (cleartext for `http://`): every RPC, including the bidirectional Walk. */
export function grpcTransport(baseUrl: string, opts: ConnectOptions = {}): Transport {
  return createGrpcTransport({ baseUrl, interceptors: bearer(opts.token) });
}

/** gRPC-Web over HTTP/1.1, as a browser would call: unary and server streaming only. */
export function grpcWebTransport(baseUrl: string, opts: ConnectOptions = {}): Transport {
  return createGrpcWebTransport({ baseUrl, httpVersion: "1.1", interceptors: bearer(opts.token) });
}

/** A client over gRPC, e.g. `connectNode("http://127.0.0.1:50051", { token })`. */
export function connectNode(baseUrl: string, opts: ConnectOptions = {}): SemmapClient {
  return new SemmapClient(grpcTransport(baseUrl, opts));
}

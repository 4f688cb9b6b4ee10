/**
 * Transports for Node. tonic speaks gRPC and gRPC-Web but not the Connect
 * protocol, so these are the two that work against `semmap serve`.
 */
import { createGrpcTransport, createGrpcWebTransport } from "@connectrpc/connect-node";
import type { Transport } from "@connectrpc/connect";

import { SemmapClient } from "./client.js";
import { interceptorsOf, type NodeConnectOptions } from "./auth.js";

export type { ConnectOptions, NodeConnectOptions } from "./auth.js";

function tls(opts: NodeConnectOptions): { ca?: string | Buffer; servername?: string } {
  const out: { ca?: string | Buffer; servername?: string } = {};
  if (opts.ca !== undefined) out.ca = typeof opts.ca === "string" ? opts.ca : Buffer.from(opts.ca);
  if (opts.serverName !== undefined) out.servername = opts.serverName;
  return out;
}

/** gRPC over HTTP/2 (cleartext for `http://`): every RPC, including the bidirectional Walk. */
export function grpcTransport(baseUrl: string, opts: NodeConnectOptions = {}): Transport {
  return createGrpcTransport({ baseUrl, interceptors: interceptorsOf(opts), nodeOptions: tls(opts) });
}

/** gRPC-Web over HTTP/1.1, as a browser would call: unary and server streaming only. */
export function grpcWebTransport(baseUrl: string, opts: NodeConnectOptions = {}): Transport {
  return createGrpcWebTransport({ baseUrl, httpVersion: "1.1", interceptors: interceptorsOf(opts), nodeOptions: tls(opts) });
}

/** A client over gRPC, e.g. `connectNode("https://semmap.example:50051", { token, ca })`. */
export function connectNode(baseUrl: string, opts: NodeConnectOptions = {}): SemmapClient {
  return new SemmapClient(grpcTransport(baseUrl, opts));
}

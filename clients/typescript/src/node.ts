/**
 * Transports for Node. tonic speaks gRPC and gRPC-Web but not the Connect
 * protocol, so these are the two that work against `semmap serve`.
 */
import { createGrpcTransport, createGrpcWebTransport } from "@connectrpc/connect-node";
import type { Transport } from "@connectrpc/connect";

import { SemmapClient } from "./client.js";

/** gRPC over HTTP/2 (cleartext for `http://`): every RPC, including the bidirectional Walk. */
export function grpcTransport(baseUrl: string): Transport {
  return createGrpcTransport({ baseUrl });
}

/** gRPC-Web over HTTP/1.1, as a browser would call: unary and server streaming only. */
export function grpcWebTransport(baseUrl: string): Transport {
  return createGrpcWebTransport({ baseUrl, httpVersion: "1.1" });
}

/** A client over gRPC, e.g. `connectNode("http://127.0.0.1:50051")`. */
export function connectNode(baseUrl: string): SemmapClient {
  return new SemmapClient(grpcTransport(baseUrl));
}

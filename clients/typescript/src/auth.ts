/**
 * API tokens: a server started with tokens (`--tokens-file`) wants
 * `authorization: Bearer TOKEN` on every call, gRPC and gRPC-Web alike.
 */
import type { Interceptor } from "@connectrpc/connect";

/** Options of the connect helpers. */
export interface ConnectOptions {
  /** The API token, sent as `authorization: Bearer <token>`; none when unset. */
  token?: string;
}

/** The interceptors that send `token` (none without one). */
export function bearer(token: string | undefined): Interceptor[] {
  if (!token) return [];
  return [
    (next) => async (req) => {
      req.header.set("authorization", `Bearer ${token}`);
      return next(req);
    },
  ];
}

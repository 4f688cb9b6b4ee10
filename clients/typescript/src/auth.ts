/**
 * API tokens: a server started with tokens (`--tokens-file`) wants
 * `authorization: Bearer TOKEN` on every call, gRPC and gRPC-Web alike.
 */
import type { Interceptor } from "@connectrpc/connect";

/** Options of the connect helpers. */
export interface ConnectOptions {
  /** The API token, sent as `authorization: Bearer <token>`; none when unset. */
  token?: string;
  /**
   * More interceptors for the transport (logging, tracing, headers of your
   * own). They run after the token's, in order, so they see every header a
   * call sends: the token and the session's (`SESSION_HEADER`).
   */
  interceptors?: Interceptor[];
}

/** Options of the Node transports: a token, and TLS for an `https://` base URL. */
export interface NodeConnectOptions extends ConnectOptions {
  /**
   * PEM certificate(s) to trust for a server started with `--tls-cert`
   * (its CA, or its self-signed certificate); Node's own roots when unset.
   */
  ca?: string | Uint8Array;
  /** The name the server's certificate was issued for, when the URL's host is another (an address). */
  serverName?: string;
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

/** A transport's interceptors for `opts`: the token's, then the caller's own. */
export function interceptorsOf(opts: ConnectOptions): Interceptor[] {
  return [...bearer(opts.token), ...(opts.interceptors ?? [])];
}

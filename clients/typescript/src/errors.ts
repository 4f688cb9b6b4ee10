import { Code, ConnectError } from "@connectrpc/connect";

/**
 * A failed call to the semmap service.
 *
 * `code` is the gRPC status (Connect's `Code`, e.g. `Code.NotFound` for an
 * unknown session, `Code.InvalidArgument` for an unknown label or bad
 * SPARQL) and `reason` the server's message without Connect's "[code]"
 * prefix. Callers branch on `code`; `reason` is for people.
 */
export class SemmapError extends Error {
  override readonly name = "SemmapError";

  constructor(
    readonly code: Code,
    readonly reason: string,
    readonly method: string,
    options?: { cause?: unknown },
  ) {
    super(`${method}: ${Code[code]}: ${reason}`, options);
  }

  /** The status name as in gRPC docs, e.g. "NotFound". */
  get codeName(): string {
    return Code[this.code];
  }

  /** Wrap whatever a Connect call threw (network errors become `Unknown`/`Unavailable` ConnectErrors). */
  static from(err: unknown, method: string): SemmapError {
    if (err instanceof SemmapError) return err;
    const ce = ConnectError.from(err);
    return new SemmapError(ce.code, ce.rawMessage, method, { cause: err });
  }
}

/** Run a call, turning any thrown error into a `SemmapError`. */
export async function translated<T>(method: string, call: () => Promise<T>): Promise<T> {
  try {
    return await call();
  } catch (err) {
    throw SemmapError.from(err, method);
  }
}

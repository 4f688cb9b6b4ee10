"""The one exception type of the client."""

from __future__ import annotations

import grpc
import grpc.aio


class SemmapError(Exception):
    """A call to the semmap service failed.

    ``code`` is the gRPC status (e.g. ``grpc.StatusCode.NOT_FOUND`` for an
    unknown session, ``INVALID_ARGUMENT`` for an unknown label or bad SPARQL,
    ``FAILED_PRECONDITION`` for a SPARQL update) and ``message`` the server's
    explanation, which for unknown labels includes "did you mean" suggestions.
    Callers branch on ``code``; the message is for people.
    """

    def __init__(self, code: grpc.StatusCode, message: str, method: str = "") -> None:
        super().__init__(f"{method + ': ' if method else ''}{code.name}: {message}")
        self.code = code
        self.message = message
        self.method = method

    @classmethod
    def from_rpc_error(cls, err: grpc.RpcError, method: str = "") -> SemmapError:
        """Wrap an error raised by grpcio (a ``grpc.Call``, or ``grpc.aio``'s ``AioRpcError``, for the errors a server returns)."""
        if isinstance(err, (grpc.Call, grpc.aio.AioRpcError)):
            return cls(err.code(), err.details() or "", method)
        return cls(grpc.StatusCode.UNKNOWN, str(err), method)

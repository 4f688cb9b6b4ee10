#!/usr/bin/env bash
# Runs the semmap gRPC service on an embedded RocksDB store (./semmap-data)
# with the bundled ontologies (urban, indoor), on 127.0.0.1:50051.
# Does its own set-up (see setup.sh). Extra arguments go to `semmap serve`.
set -euo pipefail
cd "$(dirname "$0")/.."
source .ci/setup.sh
exec cargo run --locked --bin semmap -- serve "$@"

#!/usr/bin/env bash
# Every client test: Python (pytest), TypeScript (node --test over gRPC and
# gRPC-Web) and the browser page (headless Chromium). Does its own set-up and
# is idempotent: ../.ci/setup.sh checks (and installs with apt-get) Debian's
# chromium, python3-venv and the build prerequisites, then a venv in
# python/.venv, and the npm workspace with `npm ci`. Each test suite starts
# its own `semmap serve` on a free loopback port with a temporary data dir,
# so nothing is left running.
#
# Needs: node >= 20 with npm and cargo; root or sudo for apt-get when a
# Debian package is missing (setup.sh names it and stops otherwise).
# Env:
#   SEMMAP_BIN        the server binary to test, used as is (default:
#                     $CARGO_TARGET_DIR/debug/semmap, brought up to date with cargo build)
#   CARGO_TARGET_DIR  default $HOME/.cache/semmap-target
#   CHROMIUM_BIN      default /usr/bin/chromium
set -euo pipefail
cd "$(dirname "$0")"
CLIENTS="$PWD"

SEMMAP_NEED_NODE=1 SEMMAP_NEED_CLIENTS=1 source ../.ci/setup.sh
if [[ -z "${SEMMAP_BIN:-}" ]]; then
  SEMMAP_BIN="$CARGO_TARGET_DIR/debug/semmap"
  # Always ask cargo: a no-op when the binary is current, and an old binary
  # left in the shared target dir must not be what the clients test.
  echo "== cargo build --bin semmap ($SEMMAP_BIN)"
  (cd .. && cargo build --locked --quiet --bin semmap)
fi
export SEMMAP_BIN
[[ -x "$SEMMAP_BIN" ]] || { echo "semmap binary not found at $SEMMAP_BIN" >&2; exit 1; }
export CHROMIUM_BIN="${CHROMIUM_BIN:-/usr/bin/chromium}"

echo "== python: venv and pinned packages"
VENV="$CLIENTS/python/.venv"
[[ -x "$VENV/bin/python" ]] || python3 -m venv "$VENV"
# Reinstall only when pyproject.toml changed: keeps repeated runs fast.
STAMP="$VENV/.installed-$(sha256sum python/pyproject.toml | cut -c1-16)"
if [[ ! -f "$STAMP" ]]; then
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check -e "python[dev]"
  rm -f "$VENV"/.installed-* && touch "$STAMP"
fi

echo "== python: pytest (stubs current, every wrapper call, errors, example)"
(cd python && "$VENV/bin/python" -m pytest -q -p no:cacheprovider)

echo "== python: mypy --strict on the package (with grpcio's and protobuf's stubs)"
(cd python && "$VENV/bin/python" -m mypy --strict --no-incremental semmap_client)

echo "== npm ci (workspace: typescript, web, console)"
npm ci --no-audit --no-fund --loglevel=error

echo "== typescript: node --test over gRPC and gRPC-Web (generated code current)"
npm run --silent -w @semmap/client test

echo "== web: the page in headless Chromium at 390x844 (screenshot: web/test-output/walk.png)"
npm run --silent -w @semmap/web test

echo "== console: the bundle in crates/http/console/ is current; the console in headless Chromium at 390x844 and 1280x800 (screenshots: console/test-output/)"
npm run --silent -w @semmap/console test

#!/usr/bin/env bash
# Installs what semmap needs on a fresh Debian 12 machine that has Rust, and
# sets CARGO_TARGET_DIR. Sourced by test.sh and serve.sh; safe to re-run.
set -euo pipefail

# A persistent target dir outside the clone: RocksDB (oxrocksdb-sys) takes
# ~20 CPU-minutes to compile, so every clone on this machine shares one build.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/semmap-target}"
mkdir -p "$CARGO_TARGET_DIR"

need_apt=()
have_libclang() {
  ls /usr/lib/llvm-*/lib/libclang*.so* >/dev/null 2>&1 || ls /usr/lib/x86_64-linux-gnu/libclang*.so* >/dev/null 2>&1
}
have_libclang || need_apt+=(libclang-dev)
command -v cc >/dev/null 2>&1 || need_apt+=(build-essential)

if [ "${#need_apt[@]}" -gt 0 ]; then
  if [ "$(id -u)" -eq 0 ]; then
    SUDO=""
  elif command -v sudo >/dev/null 2>&1; then
    SUDO="sudo"
  else
    echo "semmap setup: missing Debian packages: ${need_apt[*]}" >&2
    echo "Installing them needs root: run 'apt-get install ${need_apt[*]}' as root, then try again." >&2
    exit 1
  fi
  echo "semmap setup: installing ${need_apt[*]} (RocksDB's bindings need libclang)" >&2
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}" >/dev/null
fi

# Node.js runs the pinned proto linter (buf, from npm) in the test command.
if [ "${SEMMAP_NEED_NODE:-0}" = "1" ] && ! command -v npm >/dev/null 2>&1; then
  echo "semmap setup: npm not found; the tests lint proto/ with buf from npm. Install Node.js 20 (with npm) first." >&2
  exit 1
fi

if ! command -v cargo >/dev/null 2>&1; then
  echo "semmap setup: cargo not found; install Rust (rustup) first" >&2
  exit 1
fi

#!/usr/bin/env bash
# Installs what semmap needs on a fresh Debian 12 machine that has Rust, and
# sets CARGO_TARGET_DIR. Sourced by serve.sh, test.sh, fuzz.sh and
# clients/test.sh; safe to re-run (a no-op in well under a second when
# everything is there).
#
# Every prerequisite is checked by what its user really loads or runs, before
# anything compiles: a missing one that cannot be installed (no root and no
# sudo, or apt-get failing) stops here, in seconds, with a message naming the
# Debian package and the command that installs it, never after a 20-minute
# build. `.ci/test-setup.sh` proves it in a mount namespace.
#
# What it checks:
#   always                 cargo (rustup), a C and a C++ compiler
#                          (build-essential), libclang for bindgen
#                          (libclang-dev: the C library *and* clang's builtin
#                          headers; libclang-cpp is not it)
#   SEMMAP_NEED_NODE=1     node >= 20 with npm (buf, the TypeScript client)
#   SEMMAP_NEED_CLIENTS=1  python3 >= 3.10 with venv and ensurepip
#                          (python3-venv), Debian's chromium (browser test),
#                          gdal-bin (ogrinfo reads the GeoJSON export)
#   SEMMAP_NEED_CONTAINER=1 podman and curl (the server's container image)
#   SEMMAP_NEED_CLUSTER=1  haproxy (the router in front of the cluster
#                          tests' localizers, docs/haproxy.cfg)
# Env: SEMMAP_SETUP_QUIET=1 silences the "installing" line.
set -euo pipefail

# A persistent target dir outside the clone: RocksDB (oxrocksdb-sys) takes
# ~20 CPU-minutes to compile, so every clone on this machine shares one build.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/semmap-target}"

# --- detection: what the tool that needs it really loads --------------------

# bindgen loads libclang through clang-sys, which looks for exactly these
# names (libclang.so, libclang-N.so, libclang.so.N, libclang-N.so.N) in
# LIBCLANG_PATH, llvm-config's libdir and the system library directories.
# libclang-cpp.so.N (package libclang-cpp14, shipped by the image) is the C++
# API, not the library bindgen opens: the old glob took it for libclang.
# `-f` follows symlinks, so a dangling link (or anything but a regular file)
# does not count; the first four bytes must be an ELF header.
semmap_libclang_dirs() {
  [ -n "${LIBCLANG_PATH:-}" ] && echo "$LIBCLANG_PATH"
  if command -v llvm-config >/dev/null 2>&1; then llvm-config --libdir 2>/dev/null || true; fi
  local d
  for d in /usr/lib/llvm-*/lib /usr/lib/x86_64-linux-gnu /usr/lib/aarch64-linux-gnu /usr/lib64 /usr/lib /usr/local/lib; do
    [ -d "$d" ] && echo "$d"
  done
}
semmap_have_libclang_library() {
  local d f
  while IFS= read -r d; do
    for f in "$d"/libclang.so "$d"/libclang-[0-9]*.so "$d"/libclang.so.[0-9]* "$d"/libclang-[0-9]*.so.[0-9]*; do
      if [ -f "$f" ] && [ -r "$f" ] && [ "$(head -c 4 "$f" 2>/dev/null | tail -c 3)" = "ELF" ]; then
        return 0
      fi
    done
  done < <(semmap_libclang_dirs)
  return 1
}
# bindgen also needs clang's builtin headers (stddef.h, from
# libclang-common-N-dev, which libclang-dev pulls in): without them it fails
# with "'stddef.h' file not found" after the same long build.
semmap_have_clang_headers() {
  local f
  for f in /usr/lib/llvm-*/lib/clang/*/include/stddef.h /usr/lib/clang/*/include/stddef.h /usr/local/lib/clang/*/include/stddef.h; do
    [ -f "$f" ] && return 0
  done
  return 1
}
semmap_have_node20() {
  semmap_runs npm --version || return 1
  local major
  major="$(node -p 'process.versions.node.split(".")[0]' 2>/dev/null)" || return 1
  [ "${major:-0}" -ge 20 ] 2>/dev/null
}
# Debian puts haproxy in /usr/sbin, which an unprivileged PATH may lack; the
# tests look there too (crates/testkit/src/router.rs).
semmap_have_haproxy() {
  local h
  for h in "${SEMMAP_HAPROXY:-}" /usr/sbin/haproxy /usr/local/sbin/haproxy "$(command -v haproxy 2>/dev/null || true)"; do
    [ -n "$h" ] && semmap_runs "$h" -v && return 0
  done
  return 1
}
semmap_have_python_venv() {
  command -v python3 >/dev/null 2>&1 || return 1
  # ensurepip.version() reads the bundled pip wheel: it fails where Debian's
  # python3-venv is not installed (or the module is hidden).
  python3 -c 'import sys, venv, ensurepip; assert sys.version_info >= (3, 10); ensurepip.version()' >/dev/null 2>&1
}

# --- collect what is missing ------------------------------------------------

semmap_apt=()     # Debian packages to install
semmap_why=()     # one line per missing prerequisite
semmap_other=()   # missing things apt cannot install
# Run, not looked up: bash's `command -v` also answers with a file that
# exists but cannot be executed.
semmap_runs() { "$@" >/dev/null 2>&1; }
if ! semmap_runs cc --version || ! semmap_runs c++ --version || ! semmap_runs make --version; then
  semmap_apt+=(build-essential)
  semmap_why+=("build-essential: no C/C++ compiler (cc, c++) or make for RocksDB and libFuzzer")
fi
if ! semmap_have_libclang_library || ! semmap_have_clang_headers; then
  semmap_apt+=(libclang-dev)
  semmap_why+=("libclang-dev: bindgen (RocksDB's bindings) needs libclang.so and clang's headers")
fi
if [ "${SEMMAP_NEED_CLIENTS:-0}" = "1" ]; then
  if ! semmap_have_python_venv; then
    semmap_apt+=(python3 python3-venv)
    semmap_why+=("python3-venv: the Python client's tests run in a venv (python3 >= 3.10 with venv and ensurepip)")
  fi
  if [ ! -x "${CHROMIUM_BIN:-/usr/bin/chromium}" ]; then
    semmap_apt+=(chromium)
    semmap_why+=("chromium: the browser test drives Debian's chromium (${CHROMIUM_BIN:-/usr/bin/chromium})")
  fi
  if ! semmap_runs ogrinfo --version; then
    semmap_apt+=(gdal-bin)
    semmap_why+=("gdal-bin: the Python client's test opens a georeferenced GeoJSON export with GDAL's ogrinfo")
  fi
fi
if [ "${SEMMAP_NEED_CONTAINER:-0}" = "1" ]; then
  if ! semmap_runs podman --version; then
    semmap_apt+=(podman)
    semmap_why+=("podman: .ci/container.sh builds the server's container image with it")
  fi
  if ! semmap_runs curl --version; then
    semmap_apt+=(curl)
    semmap_why+=("curl: .ci/container.sh --check asks the server in the image over HTTP")
  fi
fi
if [ "${SEMMAP_NEED_CLUSTER:-0}" = "1" ] && ! semmap_have_haproxy; then
  semmap_apt+=(haproxy)
  semmap_why+=("haproxy: the cluster tests route gRPC to their localizers through HAProxy (docs/haproxy.cfg)")
fi
if ! semmap_runs cargo --version; then
  semmap_other+=("cargo not found: install Rust with rustup (https://rustup.rs), then open a new shell")
fi
if [ "${SEMMAP_NEED_NODE:-0}" = "1" ] && ! semmap_have_node20; then
  semmap_other+=("Node.js >= 20 with npm not found (the tests run buf and the TypeScript client from npm): install Node.js 20, e.g. from NodeSource's Debian packages")
fi

semmap_fail() {
  local line
  echo "semmap setup: missing prerequisites, nothing was built:" >&2
  for line in "${semmap_why[@]}" "${semmap_other[@]}"; do
    [ -n "$line" ] && echo "  - $line" >&2
  done
  if [ "${#semmap_apt[@]}" -gt 0 ]; then
    echo "semmap setup: $1" >&2
    echo "Install them as root with: apt-get update && apt-get install -y ${semmap_apt[*]}" >&2
  fi
  exit 1
}

if [ "${#semmap_other[@]}" -gt 0 ]; then
  semmap_fail "and these Debian packages are missing too"
fi

# --- install the Debian packages, or stop with the command ------------------

if [ "${#semmap_apt[@]}" -gt 0 ]; then
  if [ "$(id -u)" -eq 0 ]; then
    semmap_sudo=()
  elif command -v sudo >/dev/null 2>&1 && sudo -n true >/dev/null 2>&1; then
    semmap_sudo=(sudo -n)
  else
    semmap_fail "installing Debian packages needs root (or passwordless sudo)"
  fi
  if ! command -v apt-get >/dev/null 2>&1; then
    semmap_fail "apt-get not found"
  fi
  [ "${SEMMAP_SETUP_QUIET:-0}" = "1" ] || echo "semmap setup: installing ${semmap_apt[*]} (apt-get)" >&2
  if ! "${semmap_sudo[@]}" apt-get update -qq >/dev/null 2>&1 ||
     ! DEBIAN_FRONTEND=noninteractive "${semmap_sudo[@]}" apt-get install -y -qq "${semmap_apt[@]}" >/dev/null; then
    semmap_fail "apt-get could not install them"
  fi
  # Check again what was installed, by the same rules: a package that
  # installed but does not provide what the build loads must stop us here.
  if ! semmap_have_libclang_library || ! semmap_have_clang_headers; then
    semmap_apt=(libclang-dev); semmap_why=("libclang-dev: installed, but bindgen still finds no libclang.so or clang headers"); semmap_other=()
    semmap_fail "the package did not provide them"
  fi
fi
mkdir -p "$CARGO_TARGET_DIR"

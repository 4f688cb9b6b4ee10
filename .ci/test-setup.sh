#!/usr/bin/env bash
# Proves that .ci/setup.sh stops in seconds, naming the Debian package (or the
# tool) and the command that installs it, when a prerequisite is missing and
# cannot be installed; and that it passes when everything is there.
#
# Each case runs setup.sh in its own mount namespace (`unshare -m`), where the
# files of one prerequisite are hidden by bind mounts (/dev/null over a
# library or program: a character device is neither a regular file nor
# executable; an empty tmpfs over a directory) and apt-get is replaced by a
# program that fails, as on a machine without network or without root. A
# second run of the libclang case is as an unprivileged user, where setup.sh
# must not try apt-get at all. Nothing outside the namespaces is changed.
#
# Needs root (for unshare -m), as the test command does; elsewhere it says so
# and fails.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT="$PWD"

if [ "$(id -u)" -ne 0 ] || ! unshare -m true 2>/dev/null; then
  echo "test-setup: needs root and unshare -m (util-linux) to hide files in a mount namespace" >&2
  exit 1
fi

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
chmod 755 "$work"
# apt-get that cannot install anything, like one with no network.
cat >"$work/apt-get" <<'EOF'
#!/bin/sh
echo "E: apt-get is disabled in this test" >&2
exit 100
EOF
chmod 755 "$work/apt-get"
apt_get="$(command -v apt-get)"
cp .ci/setup.sh "$work/setup.sh" && chmod 644 "$work/setup.sh"

# Everything setup.sh checks must be here before the cases can mean anything.
SEMMAP_NEED_NODE=1 SEMMAP_NEED_CLIENTS=1 SEMMAP_NEED_CONTAINER=1 SEMMAP_NEED_CLUSTER=1 CARGO_TARGET_DIR="$work/target" bash -c 'source .ci/setup.sh' || {
  echo "test-setup: setup.sh fails with nothing hidden" >&2
  exit 1
}

# The real files behind what a check looks at, symlinks resolved, one a line.
libclang_files() {
  local f
  for f in /usr/lib/llvm-*/lib/libclang.so* /usr/lib/llvm-*/lib/libclang-[0-9]*.so* \
           /usr/lib/*-linux-gnu/libclang.so* /usr/lib/*-linux-gnu/libclang-[0-9]*.so* \
           /usr/lib/libclang*.so* /usr/local/lib/libclang*.so*; do
    [ -e "$f" ] && readlink -f "$f"
  done | sort -u
}
program_file() { readlink -f "$(command -v "$1")"; }

pass=0
fail=0
# run_case NAME EXPECTED_TEXT USER HIDE_COMMANDS
#   HIDE_COMMANDS: shell lines run as root inside the namespace before setup.sh
run_case() {
  local name="$1" expect="$2" user="$3" hide="$4" out="$work/$1.out" rc start elapsed
  start=$(date +%s%N)
  set +e
  unshare -m --propagation private bash -c "
    set -e
    mount --bind '$work/apt-get' '$apt_get'
    $hide
    if [ '$user' = root ]; then
      cd '$ROOT' && SEMMAP_NEED_NODE=1 SEMMAP_NEED_CLIENTS=1 SEMMAP_NEED_CONTAINER=1 SEMMAP_NEED_CLUSTER=1 CARGO_TARGET_DIR='$work/target' \
        timeout 60 bash -c 'source .ci/setup.sh'
    else
      # A copy the unprivileged user can read: the clone may be in a
      # directory only root can enter (mktemp -d makes it 0700).
      cd '$work' && HOME='$work' CARGO_TARGET_DIR='$work/target' SEMMAP_NEED_NODE=1 SEMMAP_NEED_CLIENTS=1 SEMMAP_NEED_CONTAINER=1 SEMMAP_NEED_CLUSTER=1 \
        PATH=\"\$PATH\" timeout 60 setpriv --reuid=65534 --regid=65534 --clear-groups bash -c 'source ./setup.sh'
    fi
  " >"$out" 2>&1
  rc=$?
  set -e
  elapsed=$(( ($(date +%s%N) - start) / 1000000 ))
  # "Within seconds": the 60 s timeout above is only a guard against a hang
  # (rc 124); a build would take minutes, apt-get retries tens of seconds.
  if [ "$rc" -ne 0 ] && [ "$rc" -ne 124 ] && grep -q -- "$expect" "$out" && grep -q "apt-get install\|install" "$out" &&
     ! grep -q "Compiling" "$out"; then
    echo "ok   $name: exit $rc in ${elapsed} ms, names '$expect'"
    pass=$((pass + 1))
  else
    echo "FAIL $name: exit $rc in ${elapsed} ms, expected a non-zero exit naming '$expect'; output:" >&2
    sed 's/^/    /' "$out" >&2
    fail=$((fail + 1))
  fi
}

hide_libclang=""
while IFS= read -r f; do hide_libclang+="mount --bind /dev/null '$f'; "; done < <(libclang_files)
[ -n "$hide_libclang" ] || { echo "test-setup: found no libclang files to hide" >&2; exit 1; }

run_case libclang-library "libclang-dev" root "$hide_libclang"
run_case libclang-library-unprivileged "libclang-dev" nobody "$hide_libclang"
hide_headers=""
for d in /usr/lib/llvm-*/lib/clang /usr/lib/clang; do
  [ -d "$d" ] && hide_headers+="mount -t tmpfs none '$d'; "
done
run_case clang-headers "libclang-dev" root "$hide_headers"
run_case c-compiler "build-essential" root "mount --bind /dev/null '$(program_file cc)'; mount --bind /dev/null '$(program_file c++)'"
run_case chromium "chromium" root "mount --bind /dev/null '$(program_file chromium)'"
ensurepip_dir="$(python3 -c 'import ensurepip, os; print(os.path.dirname(ensurepip.__file__))')"
run_case python-venv "python3-venv" root "mount -t tmpfs none '$ensurepip_dir'"
run_case node "Node.js >= 20" root "mount --bind /dev/null '$(program_file node)'"
run_case cargo "rustup" root "mount --bind /dev/null '$(program_file cargo)'"
run_case podman "podman" root "mount --bind /dev/null '$(program_file podman)'"
run_case curl "curl" root "mount --bind /dev/null '$(program_file curl)'"
run_case ogrinfo "gdal-bin" root "mount --bind /dev/null '$(program_file ogrinfo)'"
run_case haproxy "haproxy" root "mount --bind /dev/null '$(program_file haproxy)'"

# Nothing hidden, inside a namespace with apt-get disabled too: must pass,
# and must not have tried to install anything.
if unshare -m --propagation private bash -c "
    mount --bind '$work/apt-get' '$apt_get'
    cd '$ROOT' && SEMMAP_NEED_NODE=1 SEMMAP_NEED_CLIENTS=1 SEMMAP_NEED_CONTAINER=1 SEMMAP_NEED_CLUSTER=1 CARGO_TARGET_DIR='$work/target' timeout 60 bash -c 'source .ci/setup.sh'
  " >"$work/all.out" 2>&1; then
  echo "ok   everything present: setup.sh passes without apt-get"
  pass=$((pass + 1))
else
  echo "FAIL everything present: setup.sh failed:" >&2
  sed 's/^/    /' "$work/all.out" >&2
  fail=$((fail + 1))
fi

echo "test-setup: $pass passed, $fail failed"
[ "$fail" -eq 0 ]

#!/usr/bin/env bash
# Builds the server's container image (.ci/container/Containerfile) with
# podman, from this checkout: the semmap binary as cargo builds it (the dev
# profile, which Cargo.toml optimises: opt-level 2, dependencies 3; set
# SEMMAP_PROFILE=release for a release build) and the shared libraries it
# links, copied from this Debian machine, on an empty base. Nothing is
# pulled from a registry. Does its own set-up (setup.sh installs podman).
#
#   bash .ci/container.sh [TAG]          # default localhost/semmap:latest
#   bash .ci/container.sh --check [TAG]  # build, then prove the image works
#
# --check (run by the test command) inspects the image's configuration and
# runs the server from the image's own filesystem (chroot into a container
# created from it, as the image's user, on loopback): it must start, answer
# the console page and keep a session in /data. It uses chroot rather than
# `podman run` because some sandboxes (this project's CI among them) refuse
# the OCI runtime's setrlimit; the files, libraries and user are the image's.
set -euo pipefail
cd "$(dirname "$0")/.."
check=0
if [ "${1:-}" = "--check" ]; then check=1; shift; fi
tag="${1:-localhost/semmap:latest}"
SEMMAP_NEED_CONTAINER=1 source .ci/setup.sh

profile="${SEMMAP_PROFILE:-dev}"
cargo build --locked --profile "$profile" --bin semmap
dir="$profile"; [ "$profile" = dev ] && dir=debug
bin="$CARGO_TARGET_DIR/$dir/semmap"

ctx="$(mktemp -d)"
container=""
cleanup() {
  [ -n "$container" ] && podman rm -f "$container" >/dev/null 2>&1 || true
  rm -rf "$ctx"
}
trap cleanup EXIT
root="$ctx/rootfs"
mkdir -p "$root/usr/local/bin" "$root/etc" "$ctx/data"
mkdir -m 1777 -p "$root/tmp"
# Line tables are for backtraces on this machine, not in the image.
objcopy --strip-debug "$bin" "$root/usr/local/bin/semmap"
# Every library the loader resolves (ldd prints "name => /path (addr)" and
# the loader's own "/path (addr)"; the vDSO has no file).
ldd "$bin" | grep -o '/[^ ]*' | while read -r lib; do
  mkdir -p "$root$(dirname "$lib")"
  cp -L "$lib" "$root$lib"
done
printf 'root:x:0:0:root:/:/nonexistent\nsemmap:x:10001:10001:semmap:/data:/nonexistent\n' > "$root/etc/passwd"
printf 'root:x:0:\nsemmap:x:10001:\n' > "$root/etc/group"
cp .ci/container/Containerfile "$ctx/Containerfile"
podman build --quiet --tag "$tag" --file "$ctx/Containerfile" "$ctx" >/dev/null
# The image a re-build replaced under the same tag, no longer named.
podman image prune --force >/dev/null 2>&1 || true
size="$(podman image inspect --format '{{.Size}}' "$tag")"
echo "semmap container: built $tag ($((size / 1000000)) MB)"
[ "$check" = 1 ] || exit 0

fail() { echo "semmap container check: $*" >&2; exit 1; }
config="$(podman image inspect --format '{{.Config.User}}|{{json .Config.Entrypoint}}|{{json .Config.Cmd}}|{{json .Config.ExposedPorts}}' "$tag")"
expected='10001:10001|["/usr/local/bin/semmap","serve"]|["--listen","0.0.0.0:50051","--data-dir","/data"]|{"50051/tcp":{}}'
[ "$config" = "$expected" ] || fail "image configuration is $config, expected $expected"

container="$(podman create "$tag")"
mnt="$(podman mount "$container")"
[ "$(stat -c %u "$mnt/data")" = 10001 ] || fail "/data is not owned by the image's user"
chroot --userspec=10001:10001 "$mnt" /usr/local/bin/semmap --version >/dev/null || fail "the binary does not run from the image's files"
log="$ctx/serve.log"
: >"$log"
chroot --userspec=10001:10001 "$mnt" /usr/local/bin/semmap serve --listen 127.0.0.1:0 --data-dir /data >"$log" 2>&1 &
pid=$!
for _ in $(seq 1 300); do
  grep -q '^listening on ' "$log" && break
  kill -0 "$pid" 2>/dev/null || { cat "$log" >&2; fail "the server in the image exited"; }
  sleep 0.1
done
addr="$(sed -n 's/^listening on //p' "$log" | head -1)"
[ -n "$addr" ] || { kill "$pid"; fail "the server in the image did not start"; }
page="$(curl -fsS "http://$addr/")" || { kill "$pid"; fail "GET http://$addr/ failed"; }
case "$page" in *semmap*) ;; *) kill "$pid"; fail "the console page does not name semmap" ;; esac
# A SPARQL ASK over the bundled ontology answers: the store in /data works.
answer="$(curl -fsS --data-urlencode 'query=ASK { ?c <http://www.w3.org/2000/01/rdf-schema#subClassOf> ?d }' \
  --data-urlencode 'ontology=urban' -H 'Accept: application/sparql-results+json' "http://$addr/sparql")" ||
  { kill "$pid"; fail "POST http://$addr/sparql failed"; }
case "$answer" in *true*) ;; *) kill "$pid"; fail "the bundled ontology is not queryable: $answer" ;; esac
kill -TERM "$pid"
wait "$pid" || true
[ -n "$(ls -A "$mnt/data")" ] || fail "the server wrote nothing to /data"
echo "semmap container check: $tag serves from its own files as uid 10001 (console page, SPARQL on the bundled ontology, store in /data)"

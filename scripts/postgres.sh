#!/usr/bin/env bash
# Starts a throw-away PostgreSQL cluster on a free loopback port for the tests and prints its
# URL (postgres://gazelab@127.0.0.1:PORT/postgres). `scripts/postgres.sh stop DIR` stops it and
# removes it. Debian's package is installed when the binaries are missing. The cluster runs as
# an unprivileged user (PostgreSQL refuses root): `postgres` where the package made it.
# Durability is switched off: the tests' databases are thrown away, and the crash tests kill
# gazelab's processes, never the cluster.
set -euo pipefail

sudo=""
[ "$(id -u)" -eq 0 ] || sudo=sudo

if [ "${1:-}" = stop ]; then
    dir="$2"
    owner="$(stat -c %U "$dir")"
    if [ "$owner" = "$(id -un)" ]; then run=(); else run=(runuser -u "$owner" --); fi
    "${run[@]}" "$(cat "$dir/bindir")/pg_ctl" -D "$dir/data" -m immediate stop >/dev/null 2>&1 || true
    rm -rf "$dir"
    exit 0
fi

bindir="$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -1 || true)"
if [ -z "$bindir" ] || [ ! -x "$bindir/initdb" ]; then
    echo "installing postgresql for the tests" >&2
    $sudo apt-get update -qq >&2
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends postgresql >&2
    bindir="$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -1)"
fi

owner="$(id -un)"
if [ "$(id -u)" -eq 0 ]; then
    owner=postgres
    id "$owner" >/dev/null 2>&1 || useradd --system --no-create-home "$owner"
fi
dir="$(mktemp -d /tmp/gazelab-pg.XXXXXX)"
echo "$bindir" >"$dir/bindir"
chown "$owner" "$dir"
as_owner() { if [ "$owner" = "$(id -un)" ]; then "$@"; else runuser -u "$owner" -- "$@"; fi; }

port="$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
as_owner "$bindir/initdb" -D "$dir/data" -U gazelab -A trust -E UTF8 --no-locale >"$dir/initdb.log" 2>&1
as_owner "$bindir/pg_ctl" -D "$dir/data" -l "$dir/server.log" -w -o "-p $port -k $dir -c listen_addresses=127.0.0.1 -c max_connections=400 -c fsync=off -c synchronous_commit=off -c full_page_writes=off" start >/dev/null
echo "postgres://gazelab@127.0.0.1:$port/postgres"
echo "$dir" >&2

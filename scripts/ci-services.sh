#!/usr/bin/env bash
# Services the tests need, started for one CI run (sourced by .ci/run).
#
# PostgreSQL: installs the server from Debian's packages when missing, creates a throw-away
# cluster with initdb in a temporary directory, starts it with pg_ctl on a free loopback port,
# waits until it accepts connections and exports SPRINGLINE_TEST_PG_DSN for the tests. A trap
# stops the cluster and removes its directory when the sourcing shell exits. Any failure to
# start is fatal: the PostgreSQL tests must run in CI.

# apt-get update at most once per run (PostgreSQL and Chromium may both be missing).
_sl_apt_install() {
  if [ -z "${_SL_APT_UPDATED:-}" ]; then
    DEBIAN_FRONTEND=noninteractive apt-get update -qq >/dev/null || return 1
    _SL_APT_UPDATED=1
  fi
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@" >/dev/null
}

_sl_pg_fail() {
  echo "ci-services: $*" >&2
  return 1 2>/dev/null || exit 1
}

_sl_pg_bindir() {
  local d
  for d in /usr/lib/postgresql/*/bin; do
    if [ -x "$d/pg_ctl" ] && [ -x "$d/initdb" ]; then
      echo "$d"
    fi
  done | sort -V | tail -n 1
}

_sl_pg_start() {
  local bindir port dir runas
  bindir="$(_sl_pg_bindir)"
  if [ -z "$bindir" ]; then
    echo "== installing PostgreSQL from Debian packages"
    if [ "$(id -u)" -ne 0 ]; then
      _sl_pg_fail "PostgreSQL is not installed and this is not root (apt-get install postgresql)"
      return 1
    fi
    _sl_apt_install --no-install-recommends postgresql \
      || { _sl_pg_fail "apt-get install postgresql failed"; return 1; }
    bindir="$(_sl_pg_bindir)"
    [ -n "$bindir" ] || { _sl_pg_fail "no pg_ctl after installing postgresql"; return 1; }
  fi

  port="$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
  dir="$(mktemp -d /tmp/springline-pg.XXXXXX)"
  runas=()
  if [ "$(id -u)" -eq 0 ]; then
    # PostgreSQL refuses to run as root: the cluster belongs to the postgres system user.
    id postgres >/dev/null 2>&1 || useradd --system --no-create-home postgres \
      || { _sl_pg_fail "cannot create the postgres user"; return 1; }
    chown postgres "$dir"
    runas=(runuser -u postgres --)
  fi
  chmod 700 "$dir"

  "${runas[@]}" "$bindir/initdb" -D "$dir/data" -U springline --auth=trust -E UTF8 \
    --no-instructions >"$dir/initdb.log" 2>&1 \
    || { cat "$dir/initdb.log" >&2; _sl_pg_fail "initdb failed"; return 1; }
  "${runas[@]}" "$bindir/pg_ctl" -D "$dir/data" -l "$dir/server.log" -w -t 60 \
    -o "-c listen_addresses=127.0.0.1 -p $port -k $dir -c fsync=on -c max_connections=200" start \
    >/dev/null \
    || { cat "$dir/server.log" >&2; _sl_pg_fail "pg_ctl start failed"; return 1; }

  local i
  for i in $(seq 1 100); do
    if "$bindir/pg_isready" -q -h 127.0.0.1 -p "$port"; then
      break
    fi
    sleep 0.1
  done
  "$bindir/pg_isready" -q -h 127.0.0.1 -p "$port" \
    || { cat "$dir/server.log" >&2; _sl_pg_fail "PostgreSQL did not become ready"; return 1; }
  "${runas[@]}" "$bindir/createdb" -h 127.0.0.1 -p "$port" -U springline springline_test \
    || { _sl_pg_fail "createdb failed"; return 1; }

  SPRINGLINE_PG_DIR="$dir"
  SPRINGLINE_PG_BINDIR="$bindir"
  SPRINGLINE_PG_RUNAS="${runas[*]}"
  export SPRINGLINE_TEST_PG_DSN="postgresql://springline@127.0.0.1:$port/springline_test"
  export SPRINGLINE_TEST_PG_REQUIRED=1
  echo "== PostgreSQL $("$bindir/postgres" --version | awk '{print $3}') on 127.0.0.1:$port"
}

springline_ci_services_stop() {
  if [ -n "${SPRINGLINE_PG_DIR:-}" ] && [ -d "$SPRINGLINE_PG_DIR" ]; then
    # shellcheck disable=SC2086
    $SPRINGLINE_PG_RUNAS "$SPRINGLINE_PG_BINDIR/pg_ctl" -D "$SPRINGLINE_PG_DIR/data" -m fast \
      -w stop >/dev/null 2>&1 || true
    rm -rf "$SPRINGLINE_PG_DIR"
    SPRINGLINE_PG_DIR=""
  fi
}

_sl_pg_start || { springline_ci_services_stop; return 1 2>/dev/null || exit 1; }
trap springline_ci_services_stop EXIT

# Chromium (Debian's package) for the viewer's browser tests: installed when missing; those
# tests skip with a message when it cannot be had.
_sl_chromium() {
  if command -v chromium >/dev/null 2>&1 || [ "$(id -u)" -ne 0 ]; then
    return 0
  fi
  echo "== installing Chromium from Debian packages (the viewer's browser tests)"
  _sl_apt_install chromium >/dev/null 2>&1 \
    || echo "ci-services: Chromium could not be installed; browser tests skip" >&2
}
_sl_chromium

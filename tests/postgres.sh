#!/usr/bin/env bash
# The database-facing and end-to-end suites again on a real PostgreSQL server (`make test` runs this after
# the whole suite on SQLite). Uses IRMKG_TEST_POSTGRES if set; otherwise, as root with apt-get, installs
# Debian's postgresql, starts its cluster and creates a role `irmkg` that may create and drop the test databases.
# Elsewhere it says so and skips; under CI=true a missing server fails.
set -euo pipefail
PY=${1:-.venv/bin/python}
shift || true  # the rest: pytest options (make test passes its -n 2)
SUITES="tests/app/db tests/app/jobs tests/app/kg tests/app/idempotency tests/app/webhooks tests/app/api tests/app/bench/test_load_bench.py tests/e2e"
# Left out here, run on SQLite only, to keep CI well under 20 minutes:
# - the role check on every route (test_auth), decided before a route's database work;
# - the end-to-end feature flows (an MES work order, learning from the robot, a cancel, a retry), whose database
#   work the API suites above cover on PostgreSQL route by route. What is kept end to end is what depends on
#   the database under real processes: killed servers, trainers and workers, a restart, the schema fuzzer.
SKIP="tests/app/api/test_auth.py tests/e2e/test_mes_e2e.py
      tests/e2e/test_demonstrations_e2e.py tests/e2e/test_cancel_e2e.py tests/e2e/test_retries_e2e.py"
if [ -z "${IRMKG_TEST_POSTGRES:-}" ]; then
  if ! command -v pg_ctlcluster >/dev/null; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
      echo "installing Debian's postgresql for the PostgreSQL test run"
      apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q postgresql >/dev/null
    else
      echo "NOTE: no PostgreSQL server and not root: the PostgreSQL run is skipped (set IRMKG_TEST_POSTGRES to use one)."
      [ "${CI:-}" = true ] && exit 1 || exit 0
    fi
  fi
  VERSION=$(ls /usr/lib/postgresql | sort -n | tail -1)
  pg_ctlcluster "$VERSION" main status >/dev/null 2>&1 || pg_ctlcluster "$VERSION" main start
  for _ in $(seq 1 30); do pg_isready -q -h 127.0.0.1 && break; sleep 1; done
  su postgres -c "psql -qtc \"SELECT 1 FROM pg_roles WHERE rolname = 'irmkg'\"" | grep -q 1 \
    || su postgres -c "psql -qc \"CREATE ROLE irmkg LOGIN PASSWORD 'irmkg' CREATEDB\""
  su postgres -c "psql -qc \"ALTER ROLE irmkg CREATEDB\""
  # A test database is dropped WITH (FORCE), which must end every session in it — an autovacuum worker's too,
  # and that takes pg_signal_backend (without it the drop failed once: "must be a member of the role whose
  # process is being terminated or member of pg_signal_backend").
  su postgres -c "psql -qc \"GRANT pg_signal_backend TO irmkg\""
  export IRMKG_TEST_POSTGRES="postgresql+psycopg://irmkg:irmkg@127.0.0.1:5432/postgres"
fi
echo "the database-facing and end-to-end suites on PostgreSQL ($IRMKG_TEST_POSTGRES)"
# shellcheck disable=SC2086
"$PY" -m pytest -q "$@" $SUITES $(for f in $SKIP; do echo "--ignore=$f"; done)

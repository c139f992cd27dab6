#!/usr/bin/env bash
# `make run`: migrate the embedded database, start the backend and the
# simulated rig's gateway, print the URL; Ctrl-C stops everything cleanly.
# On first start it seeds a demo subject (DEMO-01) with a few simulated
# sessions, so the dashboards have data.
#
# The gateway runs under `python -m gateway supervise` (gateway/supervise.py):
# if it dies it is restarted with backoff while the backend stays up (the
# console shows the rig offline meanwhile). It allows browser origins derived
# from DUET_BACKEND_URL, so DUET_PORT=9500 works without more settings.
# DUET_RUN_DIR (default var) is where the rig token and demo outboxes go.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=.venv/bin/python
export DUET_ENV="${DUET_ENV:-development}"
HOST="${DUET_HOST:-127.0.0.1}"
PORT="${DUET_PORT:-8000}"
WS_PORT="${DUET_GATEWAY_WS_PORT:-8765}"
BACKEND_URL="http://127.0.0.1:$PORT"
RUN_DIR="${DUET_RUN_DIR:-var}"
export DUET_GATEWAY_WS_URL="${DUET_GATEWAY_WS_URL:-ws://127.0.0.1:$WS_PORT/ws}"
# One BLAS thread: the metrics are small vector ops, and threads only fight the tick.
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"

"$PY" -m backend migrate
seed=$("$PY" -m backend demo-seed --token-file "$RUN_DIR/sim-rig.token")

pids=()
# Ctrl-C or TERM is a requested stop: exit 0, so `make run` does not report
# "Error 130". Any other exit (a process died, a set -e failure) keeps its status.
stop() {
  local status="$1"
  trap - INT TERM EXIT
  for pid in "${pids[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
  wait 2>/dev/null || true
  echo "Duet stopped."
  exit "$status"
}
trap 'stop 0' INT TERM
trap 'stop $?' EXIT

# Bounded waits: true once it answers, false after about 20 s.
backend_answers() {
  "$PY" -c "import urllib.request; urllib.request.urlopen('$BACKEND_URL/api/v1/health', timeout=1)" 2>/dev/null
}
gateway_answers() {
  "$PY" -c "import socket; socket.create_connection(('127.0.0.1', $WS_PORT), timeout=1).close()" 2>/dev/null
}
wait_for() {
  for _ in $(seq 1 100); do
    "$1" && return 0
    sleep 0.2
  done
  return 1
}

"$PY" -m backend serve --host "$HOST" --port "$PORT" &
pids+=($!)

if ! wait_for backend_answers; then
  echo "  The backend did not answer at $BACKEND_URL/api/v1/health; see its messages above." >&2
  exit 1
fi

export DUET_RIG_TOKEN="$(cat "$RUN_DIR/sim-rig.token")" DUET_BACKEND_URL="$BACKEND_URL"
"$PY" -m gateway supervise -- --rig sim --ws-port "$WS_PORT" --ws-host 127.0.0.1 &
pids+=($!)

if [ "$seed" = "new" ]; then
  (
    # One virtual subject over five sessions: its practice and the adaptive
    # difficulty carry over, so the progress shown is the controller's and the
    # metrics' own, not drawn numbers.
    "$PY" -m gateway run-protocol --fast --backend "$BACKEND_URL" --subject DEMO-01 \
      --protocol adaptive-demo --sessions 5 --impairment 0.8 --seed 1 \
      --outbox "$RUN_DIR/demo-outbox" >/dev/null 2>&1 || true
    echo "  Demo data ready: subject DEMO-01 has 5 simulated adaptive sessions."
  ) &
  pids+=($!)
fi

# "Running" only once both answer. The supervisor keeps restarting a gateway
# that is slow or crashing, so the backend stays up, but say plainly it is not.
echo
if wait_for gateway_answers; then
  echo "  Duet is running: http://$HOST:$PORT/"
  echo "  Gateway (simulated rig): ws://127.0.0.1:$WS_PORT/ws"
else
  echo "  The backend is up at http://$HOST:$PORT/, but the gateway (simulated rig) is not"
  echo "  accepting connections on ws://127.0.0.1:$WS_PORT/ws; see its messages above."
fi
echo "  Press Ctrl-C to stop."
echo
# The supervisor outlives gateway crashes, so this returns when the backend
# (or the supervisor itself) stops; the EXIT trap then stops the rest.
wait -n "${pids[0]}" "${pids[1]}"

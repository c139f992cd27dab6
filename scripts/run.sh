#!/usr/bin/env bash
# `make run`: migrate the embedded database, start the backend and the
# simulated rig's gateway, print the URL; Ctrl-C stops everything cleanly.
# On first start it seeds a demo subject (DEMO-01) with a few simulated
# sessions, so the dashboards have data.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=.venv/bin/python
export DUET_ENV="${DUET_ENV:-development}"
HOST="${DUET_HOST:-127.0.0.1}"
PORT="${DUET_PORT:-8000}"
WS_PORT="${DUET_GATEWAY_WS_PORT:-8765}"
BACKEND_URL="http://127.0.0.1:$PORT"
export DUET_GATEWAY_WS_URL="${DUET_GATEWAY_WS_URL:-ws://127.0.0.1:$WS_PORT/ws}"
# One BLAS thread: the metrics are small vector ops, and threads only fight the tick.
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"

"$PY" -m backend migrate
seed=$("$PY" -m backend demo-seed --token-file var/sim-rig.token)

pids=()
stop() {
  trap - INT TERM EXIT
  for pid in "${pids[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
  wait 2>/dev/null || true
  echo "Duet stopped."
}
trap stop INT TERM EXIT

"$PY" -m backend serve --host "$HOST" --port "$PORT" &
pids+=($!)

for _ in $(seq 1 100); do
  "$PY" -c "import urllib.request,sys; urllib.request.urlopen('$BACKEND_URL/api/v1/health', timeout=1)" 2>/dev/null && break
  sleep 0.2
done

export DUET_RIG_TOKEN="$(cat var/sim-rig.token)" DUET_BACKEND_URL="$BACKEND_URL"
"$PY" -m gateway --rig sim --ws-port "$WS_PORT" --ws-host 127.0.0.1 &
pids+=($!)

if [ "$seed" = "new" ]; then
  (
    for s in 1 2 3; do
      "$PY" -m gateway run-protocol --fast --backend "$BACKEND_URL" --subject DEMO-01 \
        --protocol quick-demo --seed "$s" --outbox "var/demo-outbox-$s" >/dev/null 2>&1 || true
    done
    echo "  Demo data ready: subject DEMO-01 has 3 simulated sessions."
  ) &
  pids+=($!)
fi

echo
echo "  Duet is running: http://$HOST:$PORT/"
echo "  Gateway (simulated rig): ws://127.0.0.1:$WS_PORT/ws"
echo "  Press Ctrl-C to stop."
echo
wait -n "${pids[0]}" "${pids[1]}"

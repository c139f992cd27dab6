#!/usr/bin/env bash
# `make run`: migrate the embedded database, start the backend and the
# simulated rig's gateway, print the URL; Ctrl-C stops both cleanly.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=.venv/bin/python
export DUET_ENV="${DUET_ENV:-development}"
HOST="${DUET_HOST:-127.0.0.1}"
PORT="${DUET_PORT:-8000}"
WS_PORT="${DUET_GATEWAY_WS_PORT:-8765}"

"$PY" -m backend migrate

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

if "$PY" -c "import gateway.stream.server" 2>/dev/null; then
  "$PY" -m gateway --rig sim --ws-port "$WS_PORT" &
  pids+=($!)
  echo "Gateway (simulated rig): ws://127.0.0.1:$WS_PORT/ws"
fi

echo
echo "  Duet is running: http://$HOST:$PORT/"
echo "  Press Ctrl-C to stop."
echo
wait -n "${pids[@]}"

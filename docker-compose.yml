# Production-shaped deployment: PostgreSQL, the backend, one gateway on the simulator.
# Not runnable on the development VMs (no Docker engine); kept consistent with
# backend/settings.py and gateway/settings.py by tests/backend/test_compose.py
# (every DUET_* variable is documented in README.md).
#
# Put in .env: POSTGRES_PASSWORD, DUET_SECRET_KEY (one long random value: it
# keys the backend's stored login and rig-token digests; the backend only, and it
# refuses one shorter than 32 characters or not random; generate it with
#   python -c "import secrets; print(secrets.token_urlsafe(48))"), the
# websocket-ticket key pair from `python -m backend keys ticket-keypair` (two
# lines: DUET_TICKET_PRIVATE_KEY for the backend, which signs tickets, and
# DUET_TICKET_PUBLIC_KEY for the gateway, which can only verify them), and
# optionally DUET_ADMIN_EMAIL / DUET_ADMIN_PASSWORD (unset: a password is
# generated and printed once in the backend's log). Uploads from the gateway
# need a rig token: `docker compose run --rm backend python -m backend rig add
# NAME` prints one; set DUET_RIG_TOKEN to it and restart the gateway.
services:
  postgres:
    image: postgres:15
    # Come back after a crash or a reboot of the host, as a clinic expects.
    restart: unless-stopped
    environment:
      POSTGRES_USER: duet
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}
      POSTGRES_DB: duet
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U duet -d duet"]
      interval: 5s
      timeout: 3s
      retries: 20

  backend:
    build: .
    # Come back after a crash or a reboot of the host, as a clinic expects.
    restart: unless-stopped
    environment:
      DUET_ENV: production
      DUET_DATABASE_URL: postgresql+psycopg://duet:${POSTGRES_PASSWORD}@postgres:5432/duet
      DUET_SECRET_KEY: ${DUET_SECRET_KEY:?set DUET_SECRET_KEY to a long random value}
      DUET_TICKET_PRIVATE_KEY: ${DUET_TICKET_PRIVATE_KEY:?run python -m backend keys ticket-keypair}
      DUET_ADMIN_EMAIL: ${DUET_ADMIN_EMAIL:-admin@duet.local}
      DUET_ADMIN_PASSWORD: ${DUET_ADMIN_PASSWORD:-}
      DUET_COOKIE_SECURE: "true"
      # Where browsers reach the gateway (its published port below).
      DUET_GATEWAY_WS_URL: ws://127.0.0.1:8765/ws
    command: ["python", "-m", "backend", "serve", "--host", "0.0.0.0", "--port", "8000"]
    ports:
      - "127.0.0.1:8000:8000"
    depends_on:
      postgres:
        condition: service_healthy
    volumes:
      - backend-var:/app/var
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health', timeout=3)"]
      interval: 10s
      timeout: 5s
      retries: 10

  gateway:
    build: .
    # Come back after a crash or a reboot of the host, as a clinic expects.
    restart: unless-stopped
    environment:
      DUET_ENV: production
      DUET_BACKEND_URL: http://backend:8000
      DUET_RIG_TOKEN: ${DUET_RIG_TOKEN:-}
      # Verifies websocket tickets; the backend's private half never comes here.
      DUET_TICKET_PUBLIC_KEY: ${DUET_TICKET_PUBLIC_KEY:?run python -m backend keys ticket-keypair}
      # The audience tickets must name: the URL the backend hands browsers.
      DUET_GATEWAY_WS_URL: ws://127.0.0.1:8765/ws
      DUET_GATEWAY_OUTBOX: /app/var/outbox
      # Browsers load the pages from the backend as published below, not from
      # DUET_BACKEND_URL (the container network name), so name that origin.
      DUET_GATEWAY_ALLOWED_ORIGINS: http://127.0.0.1:8000,http://localhost:8000
    command: ["python", "-m", "gateway", "--rig", "sim", "--ws-host", "0.0.0.0", "--ws-port", "8765"]
    ports:
      - "127.0.0.1:8765:8765"
    depends_on:
      backend:
        condition: service_healthy
    volumes:
      - gateway-outbox:/app/var
    healthcheck:
      test: ["CMD", "python", "-c", "import socket; socket.create_connection(('127.0.0.1', 8765), 3)"]
      interval: 10s
      timeout: 5s
      retries: 10

volumes:
  pgdata:
  backend-var:
  gateway-outbox:

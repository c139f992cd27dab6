# One image for the backend and the gateway; docker-compose.yml picks the command.
FROM node:20-bookworm-slim AS frontend
WORKDIR /src/frontend
COPY frontend/package.json frontend/package-lock.json ./
RUN npm ci --no-audit --no-fund
COPY frontend/ ./
RUN npm run build

FROM python:3.11-slim-bookworm
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1
WORKDIR /app
COPY pyproject.toml constraints.txt ./
COPY backend/ backend/
COPY gateway/ gateway/
COPY training/ training/
COPY migrations/ migrations/
COPY alembic.ini ./
RUN pip install --no-cache-dir -c constraints.txt .
COPY --from=frontend /src/frontend/dist frontend/dist
RUN useradd --system --uid 10001 duet && mkdir -p /app/var && chown duet /app/var
USER duet
EXPOSE 8000 8765
CMD ["python", "-m", "backend", "serve", "--host", "0.0.0.0", "--port", "8000"]

# PostgreSQL, the API (pages, no in-process worker) and two CUDA workers.
#   GELSWEEP_API_TOKEN=$(openssl rand -hex 24) docker compose -f docker/compose.yaml up --build
#   open http://127.0.0.1:8000  (submit with the token: gelsweep submit spec.yaml --token ...)
# One GPU per worker (device_ids 0 and 1); on a one-GPU host give both the same id, or run one.
# Not run here (no Docker engine where this was written): kept deliberately simple.
name: gelsweep

x-store: &store
  DATABASE_URL: postgresql+psycopg://gelsweep:${POSTGRES_PASSWORD:-gelsweep}@db:5432/gelsweep

services:
  db:
    image: postgres:16
    environment:
      POSTGRES_USER: gelsweep
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-gelsweep}
      POSTGRES_DB: gelsweep
    volumes: [pgdata:/var/lib/postgresql/data]
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U gelsweep -d gelsweep"]
      interval: 2s
      timeout: 3s
      retries: 30
    restart: unless-stopped

  api:
    build: {context: .., dockerfile: docker/Dockerfile}
    environment:
      <<: *store
      GELSWEEP_WORKER: "false"
      GELSWEEP_API_TOKEN: ${GELSWEEP_API_TOKEN:-}
    # the API applies the migrations at start-up; the workers start once it is healthy
    command: ["sh", "-c", "gelsweep wait-for-db --timeout 120 && exec gelsweep serve --host 0.0.0.0 --port 8000 --no-worker"]
    ports: ["127.0.0.1:8000:8000"]
    depends_on:
      db: {condition: service_healthy}
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=3)"]
      interval: 5s
      timeout: 5s
      retries: 12
      start_period: 10s
    restart: unless-stopped

  worker-0: &worker
    build: {context: .., dockerfile: docker/Dockerfile.cuda}
    environment:
      <<: *store
      GELSWEEP_DEVICE: cuda
    volumes: [warpcache:/cache]
    depends_on:
      api: {condition: service_healthy}
    stop_grace_period: 30s
    restart: unless-stopped
    deploy:
      resources:
        reservations:
          devices: [{driver: nvidia, device_ids: ["0"], capabilities: [gpu]}]

  worker-1:
    <<: *worker
    deploy:
      resources:
        reservations:
          devices: [{driver: nvidia, device_ids: ["1"], capabilities: [gpu]}]

volumes:
  pgdata:
  warpcache:

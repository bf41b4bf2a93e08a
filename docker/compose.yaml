# docker compose -f docker/compose.yaml up            api with its local workers
# docker compose -f docker/compose.yaml --profile dask up   also a Dask scheduler and workers
services:
  api:
    build: {context: .., dockerfile: docker/Dockerfile}
    image: millcal:latest
    command: ["millcal", "serve", "--db", "/data/millcal.db", "--host", "0.0.0.0", "--port", "8000", "--workers", "1", "--api-processes", "2"]
    ports: ["8000:8000"]
    volumes: ["millcal-data:/data"]
    environment:
      MILLCAL_TOKEN: ${MILLCAL_TOKEN:-change-me}
  worker:
    image: millcal:latest
    depends_on: [api]
    command: ["millcal", "worker", "--db", "/data/millcal.db"]
    volumes: ["millcal-data:/data"]
    restart: unless-stopped  # a worker exits 1 on a fatal error
    deploy: {replicas: 2}
  dask-worker-queue:
    image: millcal:latest
    profiles: ["dask"]
    depends_on: [api, scheduler]
    command: ["millcal", "worker", "--db", "/data/millcal.db", "--executor", "dask", "--scheduler", "tcp://scheduler:8786"]
    volumes: ["millcal-data:/data"]
    restart: unless-stopped
  scheduler:
    image: millcal:latest
    profiles: ["dask"]
    command: ["dask", "scheduler", "--port", "8786"]
    ports: ["8786:8786"]
  dask-worker:
    image: millcal:latest
    profiles: ["dask"]
    depends_on: [scheduler]
    command: ["dask", "worker", "tcp://scheduler:8786", "--nthreads", "1"]
    deploy: {replicas: 2}
volumes:
  millcal-data: {}

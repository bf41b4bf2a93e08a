# millcal: one image for the API, the workers and Dask workers.
# The install steps are those of the README (`make setup`); the Numba cache is warmed at build.
FROM python:3.11-slim
RUN apt-get update && apt-get install -y --no-install-recommends make && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/millcal
COPY . .
RUN make setup \
    && .venv/bin/millcal simulate planetary_mill --set measure_revolutions=0.2 --set warmup_revolutions=0.1 --quiet -o /tmp/warm.json \
    && .venv/bin/millcal simulate bulk_density --set cylinder_diameter=0.016 --set cylinder_height=0.012 --quiet -o /tmp/warm.json \
    && rm /tmp/warm.json
ENV PATH=/opt/millcal/.venv/bin:$PATH
VOLUME /data
EXPOSE 8000
CMD ["millcal", "serve", "--db", "/data/millcal.db", "--host", "0.0.0.0", "--port", "8000"]

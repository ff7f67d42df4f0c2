# grainlab image: Debian 12 with YADE from its package, the service installed (not editable) in a
# virtual environment at the lock's versions (constraints.txt), run as a user of its own.
FROM debian:12-slim

RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      yade libjemalloc2 python3 python3-venv ca-certificates curl \
 && rm -rf /var/lib/apt/lists/*
RUN useradd --system --uid 10001 --home-dir /app --shell /usr/sbin/nologin grainlab \
 && mkdir -p /data && chown grainlab:grainlab /data

WORKDIR /app
COPY pyproject.toml constraints.txt README.md ./
# every package pyproject.toml lists
COPY api ./api
COPY bench ./bench
COPY client ./client
COPY core ./core
COPY devkit ./devkit
COPY simulations ./simulations
COPY storage ./storage
COPY studies ./studies
COPY validation ./validation
COPY web ./web
COPY workers ./workers
RUN python3 -m venv /app/.venv \
 && /app/.venv/bin/pip install --no-cache-dir -c constraints.txt . \
 && rm -rf build ./*.egg-info

ENV PATH=/app/.venv/bin:$PATH \
    GRAINLAB_DATA_DIR=/data \
    PYTHONUNBUFFERED=1
USER grainlab
VOLUME ["/data"]
EXPOSE 8000
CMD ["uvicorn", "api.main:app", "--host", "0.0.0.0", "--port", "8000", "--no-proxy-headers"]

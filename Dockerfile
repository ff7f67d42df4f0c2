# grainlab image: Debian 12 with YADE from its package, the service in a virtual environment.
FROM debian:12-slim

RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      yade libjemalloc2 python3 python3-venv python3-pip ca-certificates curl \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /app
COPY pyproject.toml constraints.txt README.md ./
COPY api ./api
COPY client ./client
COPY core ./core
COPY simulations ./simulations
COPY storage ./storage
COPY web ./web
COPY workers ./workers
COPY studies ./studies
RUN python3 -m venv /app/.venv \
 && /app/.venv/bin/pip install --no-cache-dir -c constraints.txt -e .

ENV PATH=/app/.venv/bin:$PATH \
    GRAINLAB_DATA_DIR=/data \
    PYTHONUNBUFFERED=1
VOLUME ["/data"]
EXPOSE 8000
CMD ["uvicorn", "api.main:app", "--host", "0.0.0.0", "--port", "8000", "--no-proxy-headers"]

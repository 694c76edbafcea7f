# syntax=docker/dockerfile:1
# The burden service (stage "runtime", the default) and the integration rig that replays the
# stock-line traces against it (stage "integration"). Build from the repository root:
#   docker build -f deploy/Dockerfile -t burden .
# With podman, deploy/rig.sh builds both stages and runs the rig.
# docs/deploy.md says why each line is the way it is.

ARG PYTHON_IMAGE=python:3.11-slim

FROM ${PYTHON_IMAGE} AS base
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MPLBACKEND=Agg \
    MPLCONFIGDIR=/tmp/matplotlib
RUN groupadd --system --gid 10001 burden \
 && useradd --system --uid 10001 --gid burden --home-dir /var/lib/burden --no-create-home \
        --shell /usr/sbin/nologin burden
WORKDIR /app
COPY pyproject.toml README.md LICENSE ./
COPY model model
COPY service service

FROM base AS integration
RUN pip install --no-cache-dir ".[dev]"
COPY tests tests
COPY deploy deploy
USER burden
ENV BURDEN_URL=http://burden:8000
CMD ["pytest", "-q", "tests/integration"]

FROM base AS runtime
RUN pip install --no-cache-dir ".[service]" \
 && mkdir -p /var/lib/burden \
 && chown burden:burden /var/lib/burden
COPY deploy/healthcheck.py /usr/local/lib/burden/healthcheck.py
# Settings, as variables rather than options, so that -e BURDEN_PORT=... or BURDEN_DB=... wins.
ENV BURDEN_HOST=0.0.0.0 \
    BURDEN_PORT=8000 \
    BURDEN_DB=/var/lib/burden/burden.db
USER burden
VOLUME ["/var/lib/burden"]
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "/usr/local/lib/burden/healthcheck.py"]
STOPSIGNAL SIGTERM
CMD ["burden", "serve"]

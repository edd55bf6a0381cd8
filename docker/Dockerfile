# syntax=docker/dockerfile:1
#
# One image for every Springline process: the service, the bridge, the mock robot, the demo
# and `springline router`. Built from the workspace at the repository root:
#
#     docker build -f docker/Dockerfile -t springline:0.1.0 .
#
# Stage 1 installs the workspace (not editable) into /opt/springline with uv; stage 2 copies
# only that environment into a slim image and runs it as an unprivileged user. Every version
# is pinned by name: the base image, uv, and the Python packages (the constraints written in
# the root pyproject.toml by scripts/pin.py).

ARG PYTHON_VERSION=3.11.11
ARG DEBIAN_RELEASE=bookworm

FROM python:${PYTHON_VERSION}-slim-${DEBIAN_RELEASE} AS build
ARG UV_VERSION=0.13.8
RUN pip install --no-cache-dir "uv==${UV_VERSION}"
ENV UV_COMPILE_BYTECODE=1 \
    UV_LINK_MODE=copy \
    UV_PYTHON_DOWNLOADS=never \
    UV_PYTHON=/usr/local/bin/python3 \
    UV_PROJECT_ENVIRONMENT=/opt/springline
WORKDIR /src
# The dependencies first, from the manifests alone: this layer stays cached while only the
# sources change.
COPY pyproject.toml README.md ./
COPY schemas/pyproject.toml schemas/
COPY engine/pyproject.toml engine/
COPY service/pyproject.toml service/
COPY bridge/pyproject.toml bridge/
COPY clients/python/pyproject.toml clients/python/
RUN --mount=type=cache,target=/root/.cache/uv \
    uv sync --no-dev --no-install-workspace
# Then the workspace itself (docker/Dockerfile.dockerignore keeps caches and outputs out).
COPY . .
RUN --mount=type=cache,target=/root/.cache/uv \
    uv sync --no-dev --no-editable \
    && mkdir -p /src/data

FROM python:${PYTHON_VERSION}-slim-${DEBIAN_RELEASE} AS runtime
# libusb for Kinova's USB layer (the bridge with --driver kinova; docs/deploy.md)
ARG LIBUSB_VERSION=2:1.0.26-1
RUN apt-get update \
    && apt-get install -y --no-install-recommends "libusb-1.0-0=${LIBUSB_VERSION}" \
    && rm -rf /var/lib/apt/lists/* \
    && groupadd --system --gid 10001 springline \
    && useradd --system --uid 10001 --gid springline --groups plugdev \
        --home-dir /home/springline --create-home --shell /usr/sbin/nologin springline \
    && install -d -o springline -g springline /home/springline/out
COPY --from=build /opt/springline /opt/springline
# the recordings the demo and the examples read (data/ of the workspace)
COPY --from=build /src/data /opt/springline/data
ENV PATH=/opt/springline/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    SPRINGLINE_DATA=/opt/springline/data
# /home/springline/out exists, owned by the user, so that a named volume mounted there (the
# demo's report) starts out writable by it
USER springline:springline
WORKDIR /home/springline
EXPOSE 8700
ENTRYPOINT ["springline"]
CMD ["--help"]

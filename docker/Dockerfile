# coopt: one image for the Ray head, the Ray workers and the coordinator.
# Build from the repository root:  docker build -f docker/Dockerfile -t coopt .
# The same set-up steps run outside Docker in `make test` (requirements.lock,
# scripts/build_evogym.py); docker/compose.yaml starts the three roles.
# Without a registry (the project's machines): scripts/build_image.py builds it with
# podman on a stand-in base, pip reading a folder of wheels (docs/cluster.md).

ARG PYTHON_IMAGE=python:3.11-slim-bookworm

FROM ${PYTHON_IMAGE} AS base
# Unset here, so pip uses the registries; scripts/build_image.py points it at a
# pip.conf that installs from a mounted folder of wheels instead (no index).
ARG PIP_CONFIG_FILE
ENV PIP_NO_CACHE_DIR=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    VIRTUAL_ENV=/opt/venv \
    PATH=/opt/venv/bin:$PATH
WORKDIR /app
RUN python -m venv /opt/venv
COPY requirements.lock ./
# CPU torch first, so nothing pulls a CUDA build; then the pinned packages.
RUN pip install --upgrade pip==25.3 \
 && pip install torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu \
 && pip install -r requirements.lock

# evogym 2.0.0 has no Python 3.11 wheel: build it once, in its own stage, with
# the same script the local set-up uses (it installs its own apt build deps).
FROM base AS evogym
ARG PIP_CONFIG_FILE
COPY scripts/build_evogym.py scripts/
RUN python scripts/build_evogym.py

# coopt's own wheel, in a stage with a C compiler: pip compiles rem2d's episode
# loop (setup.py, envs/rem2d/native.py), and the runtime stage has no compiler.
FROM base AS coopt
ARG PIP_CONFIG_FILE
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends gcc libc6-dev \
 && rm -rf /var/lib/apt/lists/*
COPY pyproject.toml setup.py README.md ./
COPY envs/ envs/
COPY strategies/ strategies/
COPY workers/ workers/
COPY services/ services/
COPY coopt/ coopt/
RUN pip wheel --no-deps . -w /app/wheels

FROM base AS runtime
# Run-time libraries of evogym's simulator (it links GL/X11 even headless), then
# the software OpenGL `coopt render` draws RoboGrammar with: the same script the
# local set-up runs (Mesa's EGL and OSMesa).
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends libgl1 libglu1-mesa libx11-6 libxrandr2 libxinerama1 libxcursor1 libxi6 curl \
 && rm -rf /var/lib/apt/lists/*
COPY scripts/apt-install.sh scripts/install-render-libs.sh /tmp/scripts/
RUN bash /tmp/scripts/install-render-libs.sh && rm -rf /var/lib/apt/lists/* /tmp/scripts
COPY --from=evogym /app/.cache/wheels/ /tmp/wheels/
COPY --from=coopt /app/wheels/ /tmp/wheels/
RUN pip install --no-deps /tmp/wheels/*.whl && rm -rf /tmp/wheels \
 && useradd --create-home --uid 10001 coopt \
 && mkdir /data && chown coopt /data
USER 10001
# Ray's ports stay on the compose network and need the cluster's RAY_AUTH_TOKEN
# (compose passes it to every role); the coordinator guards its own API with
# COOPT_TOKEN. Health checks are per role, in docker/compose.yaml.
ENV RAY_AUTH_MODE=token
EXPOSE 8000 6379
CMD ["coopt", "serve", "--host", "0.0.0.0", "--port", "8000", "--data", "/data"]

# syntax=docker/dockerfile:1
# The `sweep` binary in a small runtime image, with or without MPI:
#   docker build -f deploy/docker/Dockerfile -t sweep .
#   docker build -f deploy/docker/Dockerfile --build-arg WITH_MPI=1 -t sweep:mpi .
# Build from the repository root (the context is the workspace).

ARG RUST_VERSION=1.88
ARG DEBIAN_RELEASE=bookworm

FROM rust:${RUST_VERSION}-${DEBIAN_RELEASE} AS build
ARG WITH_MPI=0
# MPI needs the library and libclang (bindgen generates the bindings at build time).
RUN if [ "$WITH_MPI" = "1" ]; then \
        apt-get update \
        && apt-get install -y --no-install-recommends libopenmpi-dev openmpi-bin libclang-dev \
        && rm -rf /var/lib/apt/lists/*; \
    fi
WORKDIR /src
COPY . .
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    if [ "$WITH_MPI" = "1" ]; then FEATURES="--features mpi"; else FEATURES=""; fi \
    && cargo build --release --locked -p sweep-cli $FEATURES \
    && install -D -m 0755 target/release/sweep /out/sweep

FROM debian:${DEBIAN_RELEASE}-slim AS runtime
ARG WITH_MPI=0
RUN apt-get update \
    && apt-get install -y --no-install-recommends ca-certificates \
    && if [ "$WITH_MPI" = "1" ]; then apt-get install -y --no-install-recommends openmpi-bin libopenmpi3; fi \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 --home-dir /work --create-home sweep
COPY --from=build /out/sweep /usr/local/bin/sweep
USER sweep
WORKDIR /work
EXPOSE 50051
ENTRYPOINT ["/usr/local/bin/sweep"]
CMD ["--help"]

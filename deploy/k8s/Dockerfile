# The image of the Kubernetes jobs: the release `l2m` (without rerun) with
# the repository's datasets (scenes, episodes, bundled models) and deploy
# scripts. Build from the repository root:
#   docker build -f deploy/k8s/Dockerfile -t l2m:latest .
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release -p l2m-cli --bin l2m

FROM debian:bookworm-slim
RUN apt-get update && apt-get install -y --no-install-recommends ca-certificates \
    && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/target/release/l2m /usr/local/bin/l2m
COPY --from=build /src/datasets /opt/l2m/datasets
COPY --from=build /src/deploy /opt/l2m/deploy
ENV L2M_DATASETS=/opt/l2m/datasets
WORKDIR /opt/l2m
ENTRYPOINT []

# The image the Kubernetes launcher runs: the crescendo binary on a slim Debian.
#   docker build -f deploy/kubernetes/Dockerfile -t crescendo:latest .
FROM rust:1-bookworm AS build
RUN apt-get update && apt-get install -y --no-install-recommends g++ && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
# Portable: the cluster's nodes may lack AVX2.
RUN RUSTFLAGS="-C target-cpu=x86-64" cargo build --release --locked -p crescendo

FROM debian:bookworm-slim
COPY --from=build /src/target/release/crescendo /usr/local/bin/crescendo
ENTRYPOINT ["crescendo"]

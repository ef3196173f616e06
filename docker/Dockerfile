# SEAM Server, CPU image: Debian 12 with Debian's LibTorch, built exactly as the README's
# test command builds it, serving the pi05-small bundle exported at build time.
#   docker build -f docker/Dockerfile -t seam-server:cpu .
#   docker run --rm -p 50051:50051 -p 9464:9464 seam-server:cpu
#   openpi's clients too (docs/openpi.md): add -p 8000:8000 and, after the image name,
#   --model /opt/seam/models/pi05-small --openpi-listen 0.0.0.0:8000
# Not run in CI (it takes long); scripts/docker_check.sh builds and runs it on a machine
# without a registry (docs/deployment.md).
FROM debian:bookworm-slim AS build
WORKDIR /src
COPY . .
RUN apt-get update -qq && apt-get install -y -qq --no-install-recommends sudo ca-certificates \
    && scripts/deps.sh \
    && SEAM_BUILD_DIR=/src/build scripts/build.sh -DSEAM_BUILD_TESTS=OFF \
    && cd model_export && OPENBLAS_NUM_THREADS=2 /usr/bin/python3 -m seam_export.export \
         --config pi05-small --seed 0 --out /opt/seam/models/pi05-small

FROM debian:bookworm-slim
RUN apt-get update -qq && apt-get install -y -qq --no-install-recommends \
      libtorch1.13 libopenblas0-pthread libgrpc++1.51 libprotobuf32 libspdlog1.10 \
      libturbojpeg0 libpng16-16 libssl3 libcpp-httplib0.11 libsentencepiece0 libprometheus-cpp-core1.0 \
    && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/build/server/service/seam-server /usr/local/bin/seam-server
COPY --from=build /src/build/client/seam_cli/seam-cli /usr/local/bin/seam-cli
# Found beside ../lib of the binary: SentencePiece bundles (imported checkpoints) need it.
COPY --from=build /src/build/lib/libseam_sentencepiece_plugin.so /usr/local/lib/
COPY --from=build /opt/seam/models /opt/seam/models
ENV OMP_NUM_THREADS=1
EXPOSE 50051 9464 8000
HEALTHCHECK --interval=10s --timeout=3s --start-period=60s CMD seam-cli health --target 127.0.0.1:50051
ENTRYPOINT ["seam-server", "--listen", "0.0.0.0:50051", "--metrics", "0.0.0.0:9464"]
CMD ["--model", "/opt/seam/models/pi05-small"]

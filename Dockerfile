# gazelab: one static-ish binary with its templates and static files compiled in.
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked --bin gazelab
# ONNX Runtime for the inference endpoints, from the onnxruntime wheel.
RUN apt-get update && apt-get install -y --no-install-recommends python3-pip && \
    scripts/onnxruntime.sh /opt/onnxruntime

FROM debian:bookworm-slim
RUN apt-get update && apt-get install -y --no-install-recommends ca-certificates && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/target/release/gazelab /usr/local/bin/gazelab
COPY --from=build /opt/onnxruntime/libonnxruntime.so.1.31.1 /usr/local/lib/libonnxruntime.so.1.31.1
ENV GAZELAB_DATA_DIR=/data GAZELAB_BIND=0.0.0.0:8080 ORT_DYLIB_PATH=/usr/local/lib/libonnxruntime.so.1.31.1
VOLUME /data
EXPOSE 8080
HEALTHCHECK CMD ["sh", "-c", "exec 3<>/dev/tcp/127.0.0.1/8080 && printf 'GET /healthz HTTP/1.0\\r\\n\\r\\n' >&3 && grep -q ok <&3"]
CMD ["gazelab", "serve"]

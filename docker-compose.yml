# One lab: the server with its data folder on a named volume (`docker compose up`). Put a
# TLS-terminating proxy in front and set GAZELAB_SECURE_COOKIES=true when serving over https.
#
# A department (`docker compose --profile department up`): PostgreSQL for the rows and the
# job queue, MinIO (an S3-compatible store) for the files, two servers behind nginx (port
# 8090), two training workers; each process has a scratch folder of its own for uploads as
# they arrive, as on separate hosts. Each worker here gets one core (GAZELAB_WORKER_CORES);
# a worker alone on its host takes every core with 0. Change the passwords.
services:
  gazelab:
    build: .
    ports:
      - "8080:8080"
    environment:
      GAZELAB_DATA_DIR: /data
      GAZELAB_BIND: 0.0.0.0:8080
      GAZELAB_SECURE_COOKIES: "false"
    volumes:
      - gazelab-data:/data
    restart: unless-stopped

  postgres:
    profiles: [department]
    image: postgres:17
    environment:
      POSTGRES_USER: gazelab
      POSTGRES_PASSWORD: change-me
      POSTGRES_DB: gazelab
    volumes:
      - gazelab-postgres:/var/lib/postgresql/data
    networks: [department]
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "gazelab"]
      interval: 2s
    restart: unless-stopped

  minio:
    profiles: [department]
    image: minio/minio
    command: ["server", "/data"]
    environment:
      MINIO_ROOT_USER: gazelab
      MINIO_ROOT_PASSWORD: change-me-too
    volumes:
      - gazelab-minio:/data
    networks: [department]
    healthcheck:
      test: ["CMD", "mc", "ready", "local"]
      interval: 2s
    restart: unless-stopped

  # Makes the bucket once; gazelab never creates buckets.
  bucket:
    profiles: [department]
    image: minio/mc
    entrypoint: ["sh", "-c", "mc alias set s3 http://minio:9000 gazelab change-me-too && mc mb --ignore-existing s3/gazelab"]
    networks: [department]
    depends_on:
      minio:
        condition: service_healthy

  server-1: &server
    profiles: [department]
    build: .
    command: ["gazelab", "serve"]
    environment: &department-env
      GAZELAB_DATA_DIR: /data
      GAZELAB_DATABASE_URL: postgres://gazelab:change-me@postgres:5432/gazelab
      GAZELAB_OBJECT_STORE: s3://gazelab/files
      AWS_ENDPOINT: http://minio:9000
      AWS_ALLOW_HTTP: "true"
      AWS_ACCESS_KEY_ID: gazelab
      AWS_SECRET_ACCESS_KEY: change-me-too
      AWS_REGION: us-east-1
      GAZELAB_BIND: 0.0.0.0:8080
      GAZELAB_SECURE_COOKIES: "false"
      # Training runs in the workers below, not in the servers.
      GAZELAB_WORKERS: "0"
      # The proxy's network: the client's address is taken from its X-Forwarded-For.
      GAZELAB_TRUSTED_PROXIES: 172.28.0.0/16
    networks: [department]
    depends_on:
      postgres:
        condition: service_healthy
      bucket:
        condition: service_completed_successfully
    restart: unless-stopped

  server-2: *server

  worker-1: &worker
    profiles: [department]
    build: .
    command: ["gazelab", "worker"]
    environment:
      <<: *department-env
      GAZELAB_WORKER_CORES: "1"
    networks: [department]
    depends_on:
      postgres:
        condition: service_healthy
      bucket:
        condition: service_completed_successfully
    healthcheck:
      disable: true
    restart: unless-stopped

  worker-2: *worker

  proxy:
    profiles: [department]
    image: nginx:1.27
    ports:
      - "8090:80"
    configs:
      - source: nginx
        target: /etc/nginx/conf.d/default.conf
    networks: [department]
    depends_on: [server-1, server-2]
    restart: unless-stopped

configs:
  nginx:
    content: |
      upstream gazelab {
        server server-1:8080;
        server server-2:8080;
      }
      server {
        listen 80;
        client_max_body_size 4g;
        location / {
          proxy_pass http://gazelab;
          proxy_set_header Host $$host;
          proxy_set_header X-Forwarded-For $$proxy_add_x_forwarded_for;
          proxy_set_header X-Forwarded-Proto $$scheme;
          # Job progress streams (Server-Sent Events) as they come.
          proxy_buffering off;
          proxy_read_timeout 1h;
          proxy_request_buffering off;
        }
      }

networks:
  department:
    ipam:
      config:
        - subnet: 172.28.0.0/16

volumes:
  gazelab-data:
  gazelab-postgres:
  gazelab-minio:

# One lab: the server with its data folder on a named volume (`docker compose up`). Put a
# TLS-terminating proxy in front and set GAZELAB_SECURE_COOKIES=true when serving over https.
#
# A department (`docker compose --profile department up`): PostgreSQL for the rows and the
# job queue, two servers behind nginx (port 8090), two training workers. Until object
# storage lands, the servers and workers share the files through one volume (on several
# hosts: one network folder mounted at /data on each). Each worker here gets one core
# (GAZELAB_WORKER_CORES); a worker alone on its host takes every core with 0.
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

  server-1: &server
    profiles: [department]
    build: .
    command: ["gazelab", "serve"]
    environment: &department-env
      GAZELAB_DATA_DIR: /data
      GAZELAB_DATABASE_URL: postgres://gazelab:change-me@postgres:5432/gazelab
      GAZELAB_BIND: 0.0.0.0:8080
      GAZELAB_SECURE_COOKIES: "false"
      # Training runs in the workers below, not in the servers.
      GAZELAB_WORKERS: "0"
      # The proxy's network: the client's address is taken from its X-Forwarded-For.
      GAZELAB_TRUSTED_PROXIES: 172.28.0.0/16
    volumes:
      - gazelab-department-files:/data
    networks: [department]
    depends_on:
      postgres:
        condition: service_healthy
    restart: unless-stopped

  server-2: *server

  worker-1: &worker
    profiles: [department]
    build: .
    command: ["gazelab", "worker"]
    environment:
      <<: *department-env
      GAZELAB_WORKER_CORES: "1"
    volumes:
      - gazelab-department-files:/data
    networks: [department]
    depends_on:
      postgres:
        condition: service_healthy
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
  gazelab-department-files:

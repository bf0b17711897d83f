# The server with its data folder on a named volume. Put a TLS-terminating proxy in front
# and set GAZELAB_SECURE_COOKIES=true when serving over https.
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

volumes:
  gazelab-data:

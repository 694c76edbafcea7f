# The burden service and an integration rig that waits for it to be healthy, replays every
# stock-line trace in deploy/traces against it and exits with the result:
#   docker compose -f deploy/compose.yaml up --build --exit-code-from integration
# Start again from an empty dump log with: docker compose -f deploy/compose.yaml down --volumes
name: burden

services:
  burden:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
      target: runtime
    image: burden:latest
    environment:
      # the name the rig reaches it by; its own health check's 127.0.0.1 is always answered
      BURDEN_ALLOWED_HOSTS: burden
    ports:
      - "127.0.0.1:8000:8000"
    volumes:
      - burden-data:/var/lib/burden
    stop_signal: SIGTERM
    stop_grace_period: 30s
    restart: unless-stopped

  integration:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
      target: integration
    environment:
      BURDEN_URL: http://burden:8000
    depends_on:
      burden:
        condition: service_healthy

volumes:
  burden-data:

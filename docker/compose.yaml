# The Springline stack: a zenoh router, PostgreSQL, two service instances sharing it, the
# robot bridge and the mock robot. Every Springline process is a zenoh client of the router
# (docs/deploy.md, "Topology"). Run from the repository root:
#
#     export SPRINGLINE_TOKEN=... SPRINGLINE_DB_PASSWORD=...
#     docker compose -f docker/compose.yaml up -d --build
#     docker compose -f docker/compose.yaml --profile demo run --rm demo
#
# tests/topology/test_compose.py checks this file (services, pinned images, healthchecks,
# commands the CLI accepts) and runs the same commands as processes on loopback.

name: springline

x-springline: &springline
  image: springline:0.1.0
  build:
    context: ..
    dockerfile: docker/Dockerfile
  init: true
  restart: unless-stopped
  depends_on:
    zenoh:
      condition: service_healthy

x-service-env: &service-env
  SPRINGLINE_STORE: postgresql://springline:${SPRINGLINE_DB_PASSWORD:?set SPRINGLINE_DB_PASSWORD}@postgres:5432/springline
  SPRINGLINE_TOKEN: ${SPRINGLINE_TOKEN:?set SPRINGLINE_TOKEN (the REST bearer token)}

services:
  zenoh:
    image: eclipse/zenoh:1.10.2
    command: ["-c", "/etc/zenoh/router.json5", "--rest-http-port", "8000"]
    volumes:
      - ./zenoh:/etc/zenoh:ro
    ports:
      - "7447:7447"
    restart: unless-stopped
    healthcheck:
      # the router's own admin space through its REST plugin (busybox wget in the image)
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:8000/@/*/router"]
      interval: 5s
      timeout: 3s
      retries: 12

  postgres:
    image: postgres:16.4-bookworm
    environment:
      POSTGRES_USER: springline
      POSTGRES_DB: springline
      POSTGRES_PASSWORD: ${SPRINGLINE_DB_PASSWORD:?set SPRINGLINE_DB_PASSWORD}
    volumes:
      - pgdata:/var/lib/postgresql/data
    restart: unless-stopped
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "springline", "-d", "springline"]
      interval: 5s
      timeout: 3s
      retries: 12

  service-a:
    <<: *springline
    command:
      - serve
      - --host
      - 0.0.0.0
      - --port
      - "8700"
      - --instance
      - service-a
      - --workers
      - "2"
      - --mode
      - client
      - --connect
      - tcp/zenoh:7447
    environment: *service-env
    ports:
      - "8700:8700"
    depends_on:
      zenoh:
        condition: service_healthy
      postgres:
        condition: service_healthy
    healthcheck: &service-health
      test:
        - CMD
        - python
        - -c
        - "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8700/readyz', timeout=2)"
      interval: 5s
      timeout: 3s
      retries: 12
      start_period: 20s

  service-b:
    <<: *springline
    command:
      - serve
      - --host
      - 0.0.0.0
      - --port
      - "8700"
      - --instance
      - service-b
      - --workers
      - "2"
      - --mode
      - client
      - --connect
      - tcp/zenoh:7447
    environment: *service-env
    ports:
      - "8701:8700"
    depends_on:
      zenoh:
        condition: service_healthy
      postgres:
        condition: service_healthy
    healthcheck: *service-health

  bridge:
    <<: *springline
    # a real arm: --driver kinova, the Kinova SDK mounted and the USB bus passed through
    # (docs/deploy.md, "A real arm")
    command:
      - bridge
      - --robot
      - jaco2
      - --robot-id
      - jaco2
      - --driver
      - mock
      - --mode
      - client
      - --connect
      - tcp/zenoh:7447
    healthcheck:
      test: ["CMD", "springline", "alive", "--connect", "tcp/zenoh:7447", "--expect", "bridge/jaco2"]
      interval: 10s
      timeout: 8s
      retries: 6
      start_period: 20s

  mock-robot:
    <<: *springline
    # starts where the recorded box-opening demonstration starts (the demo's first node)
    command:
      - mock-robot
      - --robot
      - jaco2
      - --robot-id
      - jaco2
      - --mode
      - client
      - --connect
      - tcp/zenoh:7447
      - --initial
      - "3.14379,3.14301,3.14436,3.13985,3.1459,3.14223,3.14536"
    healthcheck:
      test: ["CMD", "springline", "alive", "--connect", "tcp/zenoh:7447", "--expect", "robot/jaco2"]
      interval: 10s
      timeout: 8s
      retries: 6
      start_period: 20s

  demo:
    <<: *springline
    profiles: ["demo"]
    restart: "no"
    command:
      - demo
      - --service-url
      - http://service-a:8700
      - --connect
      - tcp/zenoh:7447
      - --robot-id
      - jaco2
      - --output
      - /home/springline/out
    environment:
      SPRINGLINE_TOKEN: ${SPRINGLINE_TOKEN:?set SPRINGLINE_TOKEN (the REST bearer token)}
    volumes:
      - demo-report:/home/springline/out
    depends_on:
      service-a:
        condition: service_healthy
      bridge:
        condition: service_healthy
      mock-robot:
        condition: service_healthy
    healthcheck:
      disable: true

volumes:
  pgdata:
  demo-report:

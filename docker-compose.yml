# The simulated Biennale (venice-2015: three trees, two zones), every service in its own container:
#
#   docker compose up --build        (Compose v2)      or      docker-compose up --build   (1.29)
#   open http://localhost:8080/
#
# Settings (environment or a .env file beside this file):
#   TRANSHUMUS_SPEED           simulated seconds per wall second (default 10; 1 = the real pace)
#   TRANSHUMUS_OPERATOR_TOKEN  token the dashboard's commands need (default: none, view-only)
#   TRANSHUMUS_DASHBOARD_PORT  host port of the dashboard (default 8080)
#   TRANSHUMUS_IMAGE           image name (default transhumus:latest)
#   TRANSHUMUS_TARGET          Dockerfile target: runtime (build from source, default) or runtime-prebuilt
#   RUST_IMAGE, RUNTIME_IMAGE  base images (default rust:1-bookworm, debian:bookworm-slim)
# Other set-ups are override files in docker/ (replay.yml: a chosen logged day at a chosen speed;
# site.yml: the real drivers instead of the simulator; offroad.yml (+ offroad-site.yml): the pianos
# of abattoirs-2014; lemon.yml: the LEMON cleaning robot and planner) - see deploy/OPERATIONS.md.
# Watch the bus:   docker compose run --rm tap      (the `tools` profile)
# State file, probe logs, the black box's recordings and the dashboard's alert board are in the named
# volumes `state`, `probe-logs`, `recordings` and `dashboard`: `down` then `up` keeps them; `down -v`
# forgets them.
# The bus is authenticated (CURVE): the one-shot `keys` service makes every key the stack needs into
# the volume `keys` on the first `up` (kept afterwards; `down -v` forgets them) and each service runs
# with its own key (TRANSHUMUS_KEY) - see deploy/OPERATIONS.md, Security. A container without a key
# gets nothing from the bus and its patches are refused.

x-module: &module
  image: ${TRANSHUMUS_IMAGE:-transhumus:latest}
  restart: unless-stopped
  environment: &module-env
    TRANSHUMUS_MAIN: trajectory
    TRANSHUMUS_SITE: ${TRANSHUMUS_SITE:-venice-2015}
    TRANSHUMUS_SERVER_KEY: /etc/transhumus-keys/trajectory.pub
    TRANSHUMUS_LOG_FORMAT: ${TRANSHUMUS_LOG_FORMAT:-text}
    RUST_LOG: ${RUST_LOG:-info}
  volumes: &keys-volume
    - keys:/etc/transhumus-keys:ro
  networks: [mesh]
  depends_on: &after-keys
    keys: { condition: service_completed_successfully }
    trajectory: { condition: service_started }
  logging: &logging
    driver: json-file
    options: { max-size: "10m", max-file: "3" }
  # Healthy while this container receives the trajectory's state (the bus is reachable from it).
  healthcheck: &bus-health
    test: ["CMD", "timeout", "8", "tap", "--count", "1"]
    interval: 30s
    timeout: 10s
    start_period: 20s
    retries: 3

services:
  # Makes the keys of every service of this site once (existing keys are kept), then exits.
  keys:
    image: ${TRANSHUMUS_IMAGE:-transhumus:latest}
    restart: "no"
    command: ["bash", "-c", 'exec transhumus keygen --site "$$TRANSHUMUS_SITE" --out /etc/transhumus-keys']
    environment:
      TRANSHUMUS_SITE: ${TRANSHUMUS_SITE:-venice-2015}
    volumes:
      - keys:/etc/transhumus-keys
    network_mode: none
    logging: *logging

  trajectory:
    <<: *module
    build:
      context: .
      target: ${TRANSHUMUS_TARGET:-runtime}
      args:
        RUST_IMAGE: ${RUST_IMAGE:-rust:1-bookworm}
        RUNTIME_IMAGE: ${RUNTIME_IMAGE:-debian:bookworm-slim}
    command: >-
      trajectory --bind * --speed ${TRANSHUMUS_SPEED:-10}
      --state-file /var/lib/transhumus/venice.json
    environment:
      <<: *module-env
      TRANSHUMUS_KEY: /etc/transhumus-keys/trajectory.key
      TRANSHUMUS_CLIENTS: /etc/transhumus-keys/clients.toml
    depends_on:
      keys: { condition: service_completed_successfully }
    volumes:
      - state:/var/lib/transhumus
      - keys:/etc/transhumus-keys:ro
    healthcheck:
      <<: *bus-health
      test: ["CMD", "timeout", "8", "tap", "--main", "127.0.0.1", "--key", "/etc/transhumus-keys/viewer.key",
             "--count", "1"]
      interval: 15s
      start_period: 10s

  sim:
    <<: *module
    environment: { <<: *module-env, TRANSHUMUS_KEY: /etc/transhumus-keys/sim.key }
    command: sim --speed ${TRANSHUMUS_SPEED:-10}

  # Three Granier replays of the shipped real week (data/sapflow/), one per tree, each starting on a
  # different day so the trees do not move in step (as the `transhumus` launcher does).
  granier-2:
    <<: *module
    environment: { <<: *module-env, TRANSHUMUS_KEY: /etc/transhumus-keys/granier-2.key }
    command: &replay >-
      granier replay --host 2 --log /usr/share/transhumus/data/sapflow/hyytiala-2016-07-25_31.log
      --speed ${TRANSHUMUS_SPEED:-10} --loop --first-now --start-offset 8h
  granier-3:
    <<: *module
    environment: { <<: *module-env, TRANSHUMUS_KEY: /etc/transhumus-keys/granier-3.key }
    command: >-
      granier replay --host 3 --log /usr/share/transhumus/data/sapflow/hyytiala-2016-07-25_31.log
      --speed ${TRANSHUMUS_SPEED:-10} --loop --first-now --start-offset 56h
  granier-4:
    <<: *module
    environment: { <<: *module-env, TRANSHUMUS_KEY: /etc/transhumus-keys/granier-4.key }
    command: >-
      granier replay --host 4 --log /usr/share/transhumus/data/sapflow/hyytiala-2016-07-25_31.log
      --speed ${TRANSHUMUS_SPEED:-10} --loop --first-now --start-offset 104h

  normaliser:
    <<: *module
    environment: { <<: *module-env, TRANSHUMUS_KEY: /etc/transhumus-keys/normaliser.key }
    command: normaliser

  is-up:
    <<: *module
    environment: { <<: *module-env, TRANSHUMUS_KEY: /etc/transhumus-keys/is-up.key }
    command: is-up

  # The shared alert board (who acknowledged which alert) is kept in the volume `dashboard` across
  # restarts; the recorder's incident files are listed on the page (the volume `recordings`, read-only
  # here), as the launcher and the systemd units do.
  ws-bridge:
    <<: *module
    command: ws-bridge --listen 0.0.0.0:8080
    environment:
      <<: *module-env
      TRANSHUMUS_KEY: /etc/transhumus-keys/ws-bridge.key
      TRANSHUMUS_OPERATOR_TOKEN: ${TRANSHUMUS_OPERATOR_TOKEN:-}
      TRANSHUMUS_DASHBOARD_ALERTS_STATE: /var/lib/transhumus/dashboard/alerts.json
      TRANSHUMUS_DASHBOARD_INCIDENTS: /var/lib/transhumus/recordings/incidents
    volumes:
      - keys:/etc/transhumus-keys:ro
      - dashboard:/var/lib/transhumus/dashboard
      - recordings:/var/lib/transhumus/recordings:ro
    ports:
      - "${TRANSHUMUS_DASHBOARD_PORT:-8080}:8080"
    # Descriptors for the dashboard's connections (it caps them at --max-connections, 512, below this).
    # 16384: a container cannot exceed the engine's own open-files limit (20000 on our CI machine).
    ulimits:
      nofile: { soft: 16384, hard: 16384 }
    # Healthy while /healthz answers and the bridge receives the bus.
    healthcheck:
      <<: *bus-health
      test:
        - CMD
        - bash
        - -c
        - >-
          exec 3<>/dev/tcp/127.0.0.1/8080 &&
          printf 'GET /healthz HTTP/1.0\r\nHost: localhost\r\n\r\n' >&3 &&
          timeout 5 cat <&3 | grep -q '"bus":true'
      interval: 15s

  # The black box: every state frame and every audited patch to hourly MCAP files in the volume
  # `recordings`, and an incident file (the 15 minutes before, 10 s after) whenever an alert fires,
  # in `recordings/incidents` (deploy/OPERATIONS.md section 10: find and replay an incident).
  recorder:
    <<: *module
    command: >-
      record --out /var/lib/transhumus/recordings/mesh.mcap --split-every 1h
      --ring 15m --dump-on-alert /var/lib/transhumus/recordings/incidents
    environment: { <<: *module-env, TRANSHUMUS_KEY: /etc/transhumus-keys/recorder.key }
    volumes:
      - keys:/etc/transhumus-keys:ro
      - recordings:/var/lib/transhumus/recordings

  # `docker compose run --rm tap` prints the trees once a second (add --json, --host 2 ...).
  tap:
    <<: *module
    environment: { <<: *module-env, TRANSHUMUS_KEY: /etc/transhumus-keys/viewer.key }
    profiles: [tools]
    restart: "no"
    command: tap
    healthcheck: { disable: true }

networks:
  mesh: {}

volumes:
  state: {}
  probe-logs: {}
  keys: {}
  recordings: {}
  dashboard: {}

# LEMON (thesis chapter C): the floor-cleaning robot of the `lemon-demo` hall on the same mesh, with
# the coverage planner answering plan requests; the trajectory only moves the robot on operator goals.
#
#   docker compose -f docker-compose.yml -f docker/lemon.yml up --build
#   docker compose -f docker-compose.yml -f docker/lemon.yml exec lemon-service \
#     send --host 10 --json '{"plan_request": {"id": 1, "points": [[x, y], ...], "start": [2, 2, 0]}}'
# (`points`: the hall's obstacle points in metres, e.g. a laser scan; the request's fields are in
# services/planners/lemon-service/README.md). The dashboard draws the answered plan.
#
# TRANSHUMUS_LEMON_SITE: another LEMON site (default lemon-demo), for every service. Plans are written
# to the `lemon-plans` volume (/var/lib/transhumus/plans). Maps planned by name (`"map": "hall.yaml"`:
# ROS map_server YAML + image, PNG, or points files) are read from the `lemon-maps` volume
# (/var/lib/transhumus/maps), nowhere else.
# The Granier replays and the normaliser have no tree to serve here: they are in the `trees` profile.
services:
  keys:
    environment: { TRANSHUMUS_SITE: "${TRANSHUMUS_LEMON_SITE:-lemon-demo}" }
  trajectory:
    command: >-
      trajectory --bind * --speed ${TRANSHUMUS_SPEED:-10} --strategy destination
      --state-file /var/lib/transhumus/lemon.json
    environment: { TRANSHUMUS_SITE: "${TRANSHUMUS_LEMON_SITE:-lemon-demo}" }
  sim:
    environment: { TRANSHUMUS_SITE: "${TRANSHUMUS_LEMON_SITE:-lemon-demo}" }
  is-up:
    environment: { TRANSHUMUS_SITE: "${TRANSHUMUS_LEMON_SITE:-lemon-demo}" }
  ws-bridge:
    environment: { TRANSHUMUS_SITE: "${TRANSHUMUS_LEMON_SITE:-lemon-demo}" }
    ulimits: { nofile: { soft: 16384, hard: 16384 } }
  granier-2: { profiles: [trees] }
  granier-3: { profiles: [trees] }
  granier-4: { profiles: [trees] }
  normaliser: { profiles: [trees] }

  lemon-service:
    image: ${TRANSHUMUS_IMAGE:-transhumus:latest}
    restart: unless-stopped
    command: lemon-service --out-dir /var/lib/transhumus/plans
    environment:
      TRANSHUMUS_MAIN: trajectory
      TRANSHUMUS_LEMON_MAPS: /var/lib/transhumus/maps
      TRANSHUMUS_SITE: ${TRANSHUMUS_LEMON_SITE:-lemon-demo}
      TRANSHUMUS_KEY: /etc/transhumus-keys/lemon-service.key
      TRANSHUMUS_SERVER_KEY: /etc/transhumus-keys/trajectory.pub
      TRANSHUMUS_LOG_FORMAT: ${TRANSHUMUS_LOG_FORMAT:-text}
      RUST_LOG: ${RUST_LOG:-info}
    networks: [mesh]
    depends_on:
      keys: { condition: service_completed_successfully }
      trajectory: { condition: service_started }
    volumes:
      - keys:/etc/transhumus-keys:ro
      - lemon-plans:/var/lib/transhumus/plans
      - lemon-maps:/var/lib/transhumus/maps:ro
    logging:
      driver: json-file
      options: { max-size: "10m", max-file: "3" }
    healthcheck:
      test: ["CMD", "timeout", "8", "tap", "--count", "1"]
      interval: 30s
      timeout: 10s
      start_period: 20s
      retries: 3

volumes:
  lemon-plans: {}
  lemon-maps: {}

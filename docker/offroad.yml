# offroad (thesis chapter B): three grand pianos of the `abattoirs-2014` room driven by the potential
# field and the wind, with the simulator standing in for the pianos, the cameras and the accelerometers
# and a seeded synthetic gusty wind standing in for the weather station.
#
#   docker compose -f docker-compose.yml -f docker/offroad.yml up --build
#   open http://localhost:8080/     (pianos, visitors, the wind and the potential field's heat map)
#
# TRANSHUMUS_OFFROAD_SITE: another offroad site (default abattoirs-2014), for every service. The pianos move
# at the real pace (the planner's safety layer looks one real period ahead): TRANSHUMUS_SPEED does not
# apply. On site, replace `wind` by the weather station (serial line, see services/wind/README.md):
#   TRANSHUMUS_WIND_DEVICE=/dev/ttyUSB0 ... -f docker/offroad.yml -f docker/offroad-site.yml
# The Granier replays and the normaliser have no tree to serve here: they are in the `trees` profile.
x-offroad-module: &offroad-module
  image: ${TRANSHUMUS_IMAGE:-transhumus:latest}
  restart: unless-stopped
  environment: &offroad-env
    TRANSHUMUS_MAIN: trajectory
    TRANSHUMUS_SITE: ${TRANSHUMUS_OFFROAD_SITE:-abattoirs-2014}
    TRANSHUMUS_SERVER_KEY: /etc/transhumus-keys/trajectory.pub
    TRANSHUMUS_LOG_FORMAT: ${TRANSHUMUS_LOG_FORMAT:-text}
    RUST_LOG: ${RUST_LOG:-info}
  volumes:
    - keys:/etc/transhumus-keys:ro
  networks: [mesh]
  depends_on:
    keys: { condition: service_completed_successfully }
    trajectory: { condition: service_started }
  logging:
    driver: json-file
    options: { max-size: "10m", max-file: "3" }
  healthcheck:
    test: ["CMD", "timeout", "8", "tap", "--count", "1"]
    interval: 30s
    timeout: 10s
    start_period: 20s
    retries: 3

services:
  keys:
    environment: { TRANSHUMUS_SITE: "${TRANSHUMUS_OFFROAD_SITE:-abattoirs-2014}" }
  trajectory:
    command: trajectory --bind * --speed 1 --state-file /var/lib/transhumus/offroad.json
    environment: { TRANSHUMUS_SITE: "${TRANSHUMUS_OFFROAD_SITE:-abattoirs-2014}" }
  sim:
    command: sim --speed 1
    environment: { TRANSHUMUS_SITE: "${TRANSHUMUS_OFFROAD_SITE:-abattoirs-2014}" }
  is-up:
    environment: { TRANSHUMUS_SITE: "${TRANSHUMUS_OFFROAD_SITE:-abattoirs-2014}" }
  ws-bridge:
    environment: { TRANSHUMUS_SITE: "${TRANSHUMUS_OFFROAD_SITE:-abattoirs-2014}" }
    ulimits: { nofile: { soft: 16384, hard: 16384 } }
  granier-2: { profiles: [trees] }
  granier-3: { profiles: [trees] }
  granier-4: { profiles: [trees] }
  normaliser: { profiles: [trees] }

  wind:
    <<: *offroad-module
    environment: { <<: *offroad-env, TRANSHUMUS_KEY: /etc/transhumus-keys/wind.key }
    command: wind gusty --seed ${TRANSHUMUS_WIND_SEED:-2014} --mean ${TRANSHUMUS_WIND_MEAN:-4}

  offroad:
    <<: *offroad-module
    environment: { <<: *offroad-env, TRANSHUMUS_KEY: /etc/transhumus-keys/offroad.key }
    command: offroad-service

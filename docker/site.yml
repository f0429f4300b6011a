# On site: the real drivers instead of the simulator and the replays, at the real pace (--speed 1).
#
#   TRANSHUMUS_AGV_2=192.168.1.12:9000 TRANSHUMUS_AGV_3=... TRANSHUMUS_AGV_4=... \
#     docker compose -f docker-compose.yml -f docker/site.yml up -d --build
#
#   TRANSHUMUS_AGV_<host>              address:port of that AGV's controller (required)
#   TRANSHUMUS_GRANIER_<host>_DEVICE   the probe logger's serial device on this machine
#                                      (default /dev/ttyUSB0, /dev/ttyUSB1, /dev/ttyUSB2 for 2, 3, 4)
#   TRANSHUMUS_CONFIG_DIR              folder mounted on /etc/transhumus (default docker/site-config/):
#                                      put uwb.toml there (measured tag layout) and set
#                                      TRANSHUMUS_UWB_CONFIG=/etc/transhumus/uwb.toml
# The Ubisense module connects to this machine's port 1336; the bus ports 1337/1338 are published so
# that modules on other machines can use --main <this machine>.
# A tree whose probe or AGV is not wired to this machine: run its driver elsewhere (deploy/systemd/) and
# stop the container here (docker compose stop agv-driver-3).
# sim and the replays are kept in the `simulation` profile: `--profile simulation` brings them back.
x-driver: &driver
  image: ${TRANSHUMUS_IMAGE:-transhumus:latest}
  restart: unless-stopped
  environment: &driver-env
    TRANSHUMUS_MAIN: trajectory
    TRANSHUMUS_SITE: ${TRANSHUMUS_SITE:-venice-2015}
    TRANSHUMUS_SERVER_KEY: /etc/transhumus-keys/trajectory.pub
    TRANSHUMUS_LOG_FORMAT: ${TRANSHUMUS_LOG_FORMAT:-text}
    RUST_LOG: ${RUST_LOG:-info}
  volumes: &driver-volumes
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

x-probe: &probe
  <<: *driver
  group_add: [dialout]
  volumes:
    - keys:/etc/transhumus-keys:ro
    - probe-logs:/var/log/transhumus

services:
  trajectory:
    command: trajectory --bind * --speed 1 --state-file /var/lib/transhumus/venice.json
    ports:
      - "1337:1337"
      - "1338:1338"
  sim: { profiles: [simulation] }
  granier-2: { profiles: [simulation] }
  granier-3: { profiles: [simulation] }
  granier-4: { profiles: [simulation] }

  agv-driver-2:
    <<: *driver
    environment: { <<: *driver-env, TRANSHUMUS_KEY: /etc/transhumus-keys/agv-driver-2.key }
    command: agv-driver --host 2 --agv ${TRANSHUMUS_AGV_2:?set TRANSHUMUS_AGV_2 to the AGV controller's address:port}
  agv-driver-3:
    <<: *driver
    environment: { <<: *driver-env, TRANSHUMUS_KEY: /etc/transhumus-keys/agv-driver-3.key }
    command: agv-driver --host 3 --agv ${TRANSHUMUS_AGV_3:?set TRANSHUMUS_AGV_3 to the AGV controller's address:port}
  agv-driver-4:
    <<: *driver
    environment: { <<: *driver-env, TRANSHUMUS_KEY: /etc/transhumus-keys/agv-driver-4.key }
    command: agv-driver --host 4 --agv ${TRANSHUMUS_AGV_4:?set TRANSHUMUS_AGV_4 to the AGV controller's address:port}

  uwb:
    <<: *driver
    command: uwb --listen 0.0.0.0:1336 --speed 1
    environment:
      <<: *driver-env
      TRANSHUMUS_KEY: /etc/transhumus-keys/uwb.key
      TRANSHUMUS_UWB_CONFIG: ${TRANSHUMUS_UWB_CONFIG:-}
      # The Ubisense module's address as uwb sees it (required: uwb refuses to listen on 0.0.0.0
      # without it; behind the port mapping it may be the bridge's gateway).
      TRANSHUMUS_UWB_ALLOW_FROM: ${TRANSHUMUS_UWB_ALLOW_FROM:-}
    volumes:
      - keys:/etc/transhumus-keys:ro
      - ${TRANSHUMUS_CONFIG_DIR:-./docker/site-config}:/etc/transhumus:ro
    ports:
      - "1336:1336"

  granier-serial-2:
    <<: *probe
    environment: { <<: *driver-env, TRANSHUMUS_KEY: /etc/transhumus-keys/granier-2.key }
    command: granier-serial --host 2 --device /dev/ttyUSB0 --log-dir /var/log/transhumus
    devices: ["${TRANSHUMUS_GRANIER_2_DEVICE:-/dev/ttyUSB0}:/dev/ttyUSB0"]
  granier-serial-3:
    <<: *probe
    environment: { <<: *driver-env, TRANSHUMUS_KEY: /etc/transhumus-keys/granier-3.key }
    command: granier-serial --host 3 --device /dev/ttyUSB0 --log-dir /var/log/transhumus
    devices: ["${TRANSHUMUS_GRANIER_3_DEVICE:-/dev/ttyUSB1}:/dev/ttyUSB0"]
  granier-serial-4:
    <<: *probe
    environment: { <<: *driver-env, TRANSHUMUS_KEY: /etc/transhumus-keys/granier-4.key }
    command: granier-serial --host 4 --device /dev/ttyUSB0 --log-dir /var/log/transhumus
    devices: ["${TRANSHUMUS_GRANIER_4_DEVICE:-/dev/ttyUSB2}:/dev/ttyUSB0"]

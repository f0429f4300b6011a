# Replay one chosen logged day for every tree at a chosen speed, once (no loop):
#
#   TRANSHUMUS_REPLAY_START=48h TRANSHUMUS_SPEED=60 \
#     docker compose -f docker-compose.yml -f docker/replay.yml up --build
#
#   TRANSHUMUS_REPLAY_LOG    log file inside the container (default: the shipped Hyytiälä week). Logs
#                            recorded on site by granier-serial are in the `probe-logs` volume, mounted
#                            here on /var/log/transhumus: e.g. /var/log/transhumus/granier-2.log
#   TRANSHUMUS_REPLAY_START  recorded time skipped from the log's first line: 0h = first day, 24h = the
#                            second, ... (default 0h)
#   TRANSHUMUS_SPEED         simulated seconds per wall second, for the replay, the trajectory and sim
#                            (default 10; 144 plays a day in 10 minutes)
x-replay: &replay
  volumes:
    - probe-logs:/var/log/transhumus:ro
services:
  granier-2:
    <<: *replay
    restart: "no"
    command: >-
      granier replay --host 2 --log ${TRANSHUMUS_REPLAY_LOG:-/usr/share/transhumus/data/sapflow/hyytiala-2016-07-25_31.log}
      --speed ${TRANSHUMUS_SPEED:-10} --first-now --start-offset ${TRANSHUMUS_REPLAY_START:-0h}
  granier-3:
    <<: *replay
    restart: "no"
    command: >-
      granier replay --host 3 --log ${TRANSHUMUS_REPLAY_LOG:-/usr/share/transhumus/data/sapflow/hyytiala-2016-07-25_31.log}
      --speed ${TRANSHUMUS_SPEED:-10} --first-now --start-offset ${TRANSHUMUS_REPLAY_START:-0h}
  granier-4:
    <<: *replay
    restart: "no"
    command: >-
      granier replay --host 4 --log ${TRANSHUMUS_REPLAY_LOG:-/usr/share/transhumus/data/sapflow/hyytiala-2016-07-25_31.log}
      --speed ${TRANSHUMUS_SPEED:-10} --first-now --start-offset ${TRANSHUMUS_REPLAY_START:-0h}

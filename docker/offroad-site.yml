# offroad with the real weather station: the vane and anemometer's microcontroller on a serial line
# (`W <speed_m_s> <direction_deg>` lines, see services/wind/README.md) instead of the synthetic wind.
#
#   TRANSHUMUS_SITE=abattoirs-2014 TRANSHUMUS_WIND_DEVICE=/dev/ttyUSB0 \
#     docker compose -f docker-compose.yml -f docker/offroad.yml -f docker/offroad-site.yml up -d --build
#
#   TRANSHUMUS_WIND_DEVICE  the station's serial device on this machine (default /dev/ttyUSB0)
#   TRANSHUMUS_WIND_BAUD    its baud rate (default 9600)
services:
  wind:
    command: wind serial --device /dev/ttyUSB0 --baud ${TRANSHUMUS_WIND_BAUD:-9600}
    group_add: [dialout]
    devices: ["${TRANSHUMUS_WIND_DEVICE:-/dev/ttyUSB0}:/dev/ttyUSB0"]

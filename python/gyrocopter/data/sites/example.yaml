# An example site file (docs/site.md). `gyrocopter fly example --check`
# reads this bundled copy; copy it next to your flight and edit it.
name: example paddock
# home: the take-off point; the local ENU frame is taken about it
origin: {lat_deg: -34.4400, lon_deg: 148.7200, alt_m: 450.0}
tags:
  - {name: tag0, carrier_hz: 150.020e6, collar: mammal_mortality_40ppm}
  - {name: tag1, carrier_hz: 150.050e6, collar: mammal_activity_60ppm}
  - {name: tag2, carrier_hz: 150.080e6, collar: mammal_mortality_40ppm, mode: mortality}
  - {name: tag3, carrier_hz: 150.130e6, pulse_width_s: 0.018, period_s: 1.0}
  - {name: tag4, carrier_hz: 150.170e6, collar: small_mammal_45ppm}
# the survey area, [lat, lon] in order around it (or file: survey.kml / .geojson / .plan)
area:
  polygon:
    - [-34.4400, 148.7200]
    - [-34.4400, 148.7309]
    - [-34.4310, 148.7309]
    - [-34.4310, 148.7200]
no_fly:
  - [[-34.4330, 148.7280], [-34.4330, 148.7300], [-34.4315, 148.7300], [-34.4315, 148.7280]]
altitude_m: 40
radio: {gain_db: 40, antenna: RX2, mount_offset_deg: 0.0, rssi_offset_db: 0.0, samp_rate: 250e3}
mavlink:
  autopilot: ardupilot
  telemetry_link: udpin:127.0.0.1:14550
  command_link: udpout:127.0.0.1:14551
  target_system: 1
  enable_commander: false
  # signing_key_file: signing.key
planner: {mode: continuous, speed: 5.5, yaw_rate_deg: 40, flight_time_s: 1200, geofence_margin_m: 50}
# ArduPilot MAV_CMD_DO_GUIDED_LIMITS numbers (docs/field.md, "Autopilot backstops")
limits: {timeout_s: 1200, alt_min_m: 10, alt_max_m: 60, horiz_max_m: 1500}

id: gyrocopter_gcs_reporter
label: Ground-Station Tag Reports
category: '[GyroCopter]'
flags: [python]

parameters:
- id: origin
  label: ENU origin (lat, lon, alt) or None
  dtype: raw
  default: None
- id: tag_names
  label: Tag names ([] = tag0, tag1, ...)
  dtype: raw
  default: '[]'
- id: n_tags
  label: Number of tags (0 = not known)
  dtype: int
  default: '0'
- id: value_interval_s
  label: Seconds between values of one name
  dtype: real
  default: '5.0'
  hide: part
- id: update_interval_s
  label: Seconds between location updates of one tag
  dtype: real
  default: '60.0'
  hide: part

inputs:
- domain: message
  id: pulses
  optional: true
- domain: message
  id: estimates
  optional: true

outputs:
- domain: message
  id: gcs
  optional: true

templates:
  imports: from gnuradio import gyrocopter
  make: |-
    gyrocopter.gcs_reporter(origin=${origin}, tag_names=${tag_names}, n_tags=${n_tags},
        value_interval_s=${value_interval_s}, update_interval_s=${update_interval_s})

asserts:
- ${ n_tags >= 0 }
- ${ value_interval_s >= 0 }
- ${ update_interval_s >= 0 }

documentation: |-
  Turns the detector's pulses and the tracker's estimates into messages for the ground station (QGroundControl, Mission Planner), for the MAVLink Commander's gcs port, which rate-limits them and sends them over the autopilot's link (docs/field.md, Ground-station messages): a STATUSTEXT (at most 50 characters) when a tag is first heard ("tag3 heard 150.0215MHz -71dB") and when it is localized ("tag3 loc -34.43780 148.72250 +-34m": latitude and longitude about the origin, and the radius of the circle around its 95 % confidence ellipse), again when a localized estimate moves or tightens markedly (at most every update interval); NAMED_VALUE_FLOAT values for the ground station's plots: t3_rssi (dB, the last pulse) and t3_r95 (m, the 95 % radius), each at most every value interval. Malformed or implausible messages (tag out of range, covariance not positive semi-definite, position beyond 1000 km, RSSI outside -250..50 dB) are dropped with a warning and counted.

  origin: (lat_deg, lon_deg, alt_m) of the local ENU frame the tracker's estimates are in (the same as the MAVLink Telemetry block's origin); None: the reports give ENU metres (E..., N...).
  tag_names: a name per tag index, or [] for tag0, tag1, ...; a name is cut so that the text fits 50 characters.
  n_tags: tags expected (indices 0..n_tags-1); 0: any index up to 9999.
  value_interval_s: seconds (receiver time) between two values of one name.
  update_interval_s: seconds between two location reports of one localized tag.
  Ports: pulses (in), estimates (in), gcs (out, to the MAVLink Commander's gcs port; its Ground-station messages while disabled option lets them through while the commander is disabled).

file_format: 1

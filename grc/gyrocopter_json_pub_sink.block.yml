id: gyrocopter_json_pub_sink
label: JSON ZMQ PUB Message Sink
category: '[GyroCopter]'
flags: [python]

parameters:
- id: endpoint
  label: Endpoint
  dtype: string
  default: tcp://127.0.0.1:5557
- id: hwm
  label: High-water mark
  dtype: int
  default: '1000'

inputs:
- domain: message
  id: in

templates:
  imports: from gnuradio.gyrocopter.json_pub_sink_block import json_pub_sink
  make: json_pub_sink(${endpoint}, hwm=${hwm})

documentation: |-
  Publishes every message (a PMT dict: pulse, window, estimate, setpoint or pose, docs/architecture.md "Messages") as one JSON object per ZMQ frame on a PUB socket, for clients without GNU Radio; `gyrocopter monitor` reads these frames too. f64vectors become arrays, non-finite numbers null. A message that is not a dict (or too large) is dropped with a warning.

  endpoint: ZMQ endpoint to bind. The default listens on 127.0.0.1 only; another address exposes tag positions and the vehicle's path to anyone who can reach the port.
  hwm: frames queued per subscriber before the PUB socket drops (0 = no limit).
  Ports: in (message).

file_format: 1

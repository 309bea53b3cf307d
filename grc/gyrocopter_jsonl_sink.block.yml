id: gyrocopter_jsonl_sink
label: JSON Lines Message Sink
category: '[GyroCopter]'
flags: [python]

parameters:
- id: path
  label: File
  dtype: file_save
  default: messages.jsonl
- id: overwrite
  label: Overwrite
  dtype: bool
  default: 'False'
  options: ['True', 'False']
  option_labels: ['Yes', 'No']

inputs:
- domain: message
  id: in

templates:
  imports: from gnuradio.gyrocopter.jsonl_sink_block import jsonl_sink
  make: jsonl_sink(${path}, overwrite=${overwrite})

documentation: |-
  Writes every message (a PMT dict: pulse, window, estimate, setpoint or pose, docs/architecture.md "Messages") as one JSON object per line, flushed after each line so the file can be followed while the flowgraph runs; f64vectors become lists and non-finite numbers null. For headless flowgraphs whose results are read by scripts (json.loads per line, pandas.read_json(lines=True)). A message that is not a dict is dropped with a warning. An existing file is refused unless Overwrite is set.

  path: JSON-lines file to write (its directory is created).
  overwrite: replace an existing file (otherwise the flowgraph refuses to start).
  Ports: in (message).

file_format: 1

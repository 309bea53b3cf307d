id: gyrocopter_sigmf_source
label: SigMF Source (ci16/cf32)
category: '[GyroCopter]'
flags: [python]

parameters:
- id: recording
  label: Recording (SigMF base path)
  dtype: string
  default: recording
- id: repeat
  label: Repeat
  dtype: bool
  default: 'False'
  options: ['True', 'False']
  option_labels: ['Yes', 'No']
- id: buffer_items
  label: Min output buffer (items, 0 default)
  dtype: int
  default: '262144'
  hide: part

outputs:
- label: out
  domain: stream
  dtype: complex

templates:
  imports: from gnuradio.gyrocopter.sigmf_source_block import sigmf_source
  make: sigmf_source(${recording}, repeat=${repeat}, buffer_items=${buffer_items})

asserts:
- ${ buffer_items >= 0 }

documentation: |-
  Plays the complex samples of a SigMF recording (.sigmf-meta + .sigmf-data, core:datatype ci16_le or cf32_le) as full-scale complex64 (ci16 32767 = 1.0, the convention of the simulator and of the pulse_detector's dBFS); sample 0 is receiver time 0. The metadata is checked when the flowgraph starts: a missing or unusable file raises an error naming it; a data file that ends inside a sample or is shorter than its metadata describes is played up to its last whole sample with a warning. Use it with the Recording Info helper (import from gnuradio.gyrocopter.recordings.recording import recording_info; variable info = recording_info(recording)) to take the sample rate, centre frequency and tag carriers from the same metadata.

  recording: SigMF base path, .sigmf-meta or .sigmf-data path, or a directory holding one recording.
  repeat: loop the file forever (demos); a replay plays it once.
  buffer_items: minimum output buffer in samples (0: GNU Radio's default); large buffers make the Python Stream Clock cheap at MS/s rates.
  Ports: out (complex stream).

file_format: 1

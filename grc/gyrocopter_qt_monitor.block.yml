id: gyrocopter_qt_monitor
label: QT GUI Tag Monitor (table + map)
category: '[GyroCopter]'
flags: [python]

parameters:
- id: area
  label: Search area (xmin, xmax, ymin, ymax) m
  dtype: raw
  default: (0.0, 1000.0, 0.0, 1000.0)
- id: refresh_s
  label: Refresh (s)
  dtype: real
  default: '1.0'
- id: show_map
  label: Show map
  dtype: bool
  default: 'True'
  options: ['True', 'False']
  option_labels: ['Yes', 'No']
- id: gui_hint
  label: GUI Hint
  dtype: gui_hint
  hide: part

inputs:
- domain: message
  id: in

templates:
  imports: from gnuradio.gyrocopter.qt_monitor_block import qt_monitor
  make: |-
    <%
        win = 'self._%s_win'%id
    %>\
    qt_monitor(area=${area}, refresh_s=${refresh_s}, show_map=${show_map})
    ${win} = self.${id}.widget
    ${gui_hint() % win}

asserts:
- ${ refresh_s > 0 }

documentation: |-
  A panel for QT GUI flowgraphs that shows what the chain is doing: a table with one row per tag (pulses detected, pulses with a pose, last RSSI and SNR, current estimate x and y, sqrt det(cov_xy), localized), the vehicle pose and last setpoint, and a live map of the vehicle path, the pulses (at the vehicle position, coloured by tag) and each estimate with its 2-sigma covariance ellipse. Connect pulses, estimates, setpoints and poses to its one message input; the kind of each message is recognised from its keys (docs/architecture.md "Messages"), the same way `gyrocopter monitor` does on a ZMQ feed. Messages are recorded in the block's thread and drawn by a QT timer in the GUI thread.

  area: search area drawn on the map, (xmin, xmax, ymin, ymax) in metres ENU; None for none.
  refresh_s: how often the table and map are redrawn, seconds.
  show_map: No = table only (cheaper on a slow companion computer).
  gui_hint: QT GUI placement (tab@index: row, col, rowspan, colspan), as for every QT GUI block.
  Ports: in (message: pulses, estimates, setpoints, poses).

file_format: 1

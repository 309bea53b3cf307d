id: gyrocopter_qt_monitor
label: QT GUI Tag Monitor (table + map)
category: '[GyroCopter]'
flags: [python]

parameters:
- id: area
  label: Search area (xmin, xmax, ymin, ymax) m
  dtype: raw
  default: (0.0, 1000.0, 0.0, 1000.0)
- id: origin
  label: Origin (lat, lon, alt) or None
  dtype: raw
  default: None
- id: start_epoch
  label: UNIX time of receiver time 0 (None = unknown)
  dtype: raw
  default: None
- id: tag_names
  label: Tag names (None = tag0, tag1, ...)
  dtype: raw
  default: None
- id: tag_freqs
  label: Tag carriers (Hz) or None
  dtype: raw
  default: None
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
- id: separate_map
  label: Map in its own widget
  dtype: bool
  default: 'False'
  options: ['True', 'False']
  option_labels: ['Yes', 'No']
  hide: ${ 'none' if show_map == 'True' else 'all' }
- id: gui_hint
  label: GUI Hint
  dtype: gui_hint
  hide: part
- id: map_gui_hint
  label: Map GUI Hint
  dtype: gui_hint
  hide: ${ 'part' if separate_map == 'True' and show_map == 'True' else 'all' }

inputs:
- domain: message
  id: in

templates:
  imports: from gnuradio.gyrocopter.qt_monitor_block import qt_monitor
  make: |-
    <%
        win = 'self._%s_win'%id
        map_win = 'self._%s_map_win'%id
    %>\
    qt_monitor(area=${area}, refresh_s=${refresh_s}, show_map=${show_map}, origin=${origin}, start_epoch=${start_epoch}, tag_names=${tag_names}, tag_freqs=${tag_freqs}, separate_map=${separate_map})
    ${win} = self.${id}.widget
    ${gui_hint() % win}
    % if separate_map == 'True' and show_map == 'True':
    ${map_win} = self.${id}.map_widget
    ${map_gui_hint() % map_win}
    % endif

asserts:
- ${ refresh_s > 0 }

documentation: |-
  A panel for QT GUI flowgraphs that shows what the chain is doing: a status line (message counts, the vehicle pose, the last setpoint) and the tag table, one row per tag with the columns of the tag record every table and export of the module shares (docs/replay.md "Tag table"): status (searching, tracking, localized), latitude and longitude, the 95 % ellipse's semi-axes and the direction of its major axis (degrees clockwise from north), last heard (UTC) and the RSSI of that pulse, pulses used. The table grows to show up to 12 tags. Below it, or in a widget of its own, a live map of the vehicle path, the pulses (at the vehicle position, coloured by tag) and each estimate with its 95 % ellipse, with latitude/longitude ticks and a scale bar when the origin is known. Connect pulses, estimates, setpoints and poses to its one message input; the kind of each message is recognised from its keys (docs/architecture.md "Messages"), the same way `gyrocopter monitor` does on a ZMQ feed. Messages are recorded in the block's thread and drawn by a QT timer in the GUI thread.

  area: search area drawn on the map, (xmin, xmax, ymin, ymax) in metres ENU; None for none.
  origin: (lat_deg, lon_deg, alt_m) of the messages' ENU frame (a recording's info.origin, a scenario's origin); None shows east/north in metres.
  start_epoch: UNIX seconds of receiver time 0 (a recording's info.start_epoch; 0.0 when the receiver clock is UNIX time, as the B200mini flowgraph's rx_time from the PC clock); None shows receiver seconds instead of UTC.
  tag_names: list of names by tag index; None names them tag0, tag1, ...
  tag_freqs: the expected tags' carriers in Hz (the flowgraph's tag_freqs): every tag is listed from the start, as searching, with its nominal carrier; None: a tag appears once heard, with its measured carrier.
  refresh_s: how often the table and map are redrawn, seconds.
  show_map: No = table only (cheaper on a slow companion computer).
  separate_map: Yes = the map is a widget of its own, placed by Map GUI Hint (e.g. the table across the top of the window, the map below beside a waterfall); No = the map under the table.
  gui_hint: QT GUI placement of the table (tab@index: row, col, rowspan, colspan), as for every QT GUI block.
  map_gui_hint: QT GUI placement of the map when it is separate.
  Ports: in (message: pulses, estimates, setpoints, poses).

file_format: 1

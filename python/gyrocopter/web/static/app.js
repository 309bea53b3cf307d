/* gr-gyrocopter live map: listens to /events (server-sent events, one JSON
 * object per event, schema in docs/web_map.md) and draws the vehicle, its
 * track and antenna heading, pulses coloured by RSSI, each tag's estimate
 * with its 95 % ellipse, and the tag table. Read-only: it never sends
 * anything but the GET of the stream. Positions arrive in lat/lon (the
 * server converts from ENU), so no geodesy is done here. */
"use strict";
(function () {
  var STATUS_COLOR = { searching: "#6b6b6b", tracking: "#d35400", localized: "#1a7f37", suspect: "#c0392b" };
  var VIRIDIS = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
  var MAX_PULSES = 1000;
  var STALE_S = 5;

  // For tests and diagnostics: when each event (by seq) was drawn (ms, Date.now()).
  var gc = window.gc = { shown: {}, lastSeq: 0, events: 0, states: 0, badEvents: 0,
                         connected: false, leaflet: typeof window.L !== "undefined" };

  var tags = {};            // tag -> row (from the state table, updated by events)
  var counts = null;
  var clockOffsetMs = 0;    // server clock - this device's clock
  var lastDataUnix = null;  // received_unix_s of the last flowgraph message
  var map = null, grid = null, trackLine = null, pulseLayer = null, estLayer = null;
  var vehicle = null, pulseMarks = [], estMarks = {}, rssiMin = null, rssiMax = null;
  var autoFit = true, fitted = false;

  function $(id) { return document.getElementById(id); }
  function fmt(v, d) { return (v === null || v === undefined) ? "\u2013" : Number(v).toFixed(d); }
  function nowServerS() { return (Date.now() + clockOffsetMs) / 1000; }

  // ---- map ------------------------------------------------------------------------
  function initMap() {
    if (!gc.leaflet) { $("noleaflet").hidden = false; return; }
    map = L.map("map", { attributionControl: false, zoomControl: false, zoomSnap: 0.25, minZoom: 2,
                         maxZoom: 22, fadeAnimation: false, zoomAnimation: false,
                         markerZoomAnimation: false });
    L.control.zoom({ position: "topright" }).addTo(map);
    map.setView([0, 0], 3);
    L.control.scale({ imperial: false, maxWidth: 220, position: "bottomleft" }).addTo(map);
    var Fit = L.Control.extend({
      onAdd: function () {
        var div = L.DomUtil.create("div", "leaflet-bar gc-fit");
        var a = L.DomUtil.create("a", "", div);
        a.href = "#"; a.textContent = "Fit all"; a.title = "Zoom to everything and follow";
        L.DomEvent.disableClickPropagation(div);
        L.DomEvent.on(a, "click", function (e) { L.DomEvent.preventDefault(e); autoFit = true; fitAll(true); });
        return div;
      }
    });
    new Fit({ position: "topright" }).addTo(map);
    grid = L.layerGroup().addTo(map);
    estLayer = L.layerGroup().addTo(map);
    trackLine = L.polyline([], { className: "gc-track", color: "#0d47a1", weight: 3, opacity: 0.75,
                                 interactive: false }).addTo(map);
    pulseLayer = L.layerGroup().addTo(map);
    map.on("moveend zoomend", drawGrid);
    map.on("resize", function () { drawGrid(); fitAll(true); });
    map.on("dragstart", function () { autoFit = false; });
    map.getContainer().addEventListener("wheel", function () { autoFit = false; }, { passive: true });
    map.getContainer().addEventListener("touchstart", function (e) {
      if (e.touches.length > 1) autoFit = false; }, { passive: true });
    drawGrid();
  }

  // A plain lat/lon graticule (no tiles: the field is offline), labelled at the edges.
  var STEPS = [10, 5, 2, 1, 0.5, 0.2, 0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.001, 5e-4, 2e-4,
               1e-4, 5e-5, 2e-5, 1e-5, 5e-6, 2e-6, 1e-6];
  function drawGrid() {
    if (!map) return;
    grid.clearLayers();
    var b = map.getBounds(), s = b.getSouth(), n = b.getNorth(), w = b.getWest(), e = b.getEast();
    var span = Math.min(n - s, e - w), step = STEPS[STEPS.length - 1];
    for (var i = 0; i < STEPS.length; i++) { if (span / STEPS[i] >= 3) { step = STEPS[i]; break; } }
    var dec = Math.max(0, Math.ceil(-Math.log10(step) - 1e-9));
    var style = { className: "gc-grid", color: "#8a8a8a", weight: 1, opacity: 0.7, interactive: false };
    var p = map.getPixelBounds(), inset = 4;
    var latLabelLon = map.unproject([p.min.x + inset, 0]).lng;
    var lonLabelLat = map.unproject([0, p.min.y + inset]).lat;
    var k, v;
    var size = map.getSize();
    for (k = Math.ceil(s / step); k * step <= n; k++) {
      v = k * step;
      L.polyline([[v, w], [v, e]], style).addTo(grid);
      // (no label under the scale bar or the top row of longitude labels)
      var y = map.latLngToContainerPoint([v, w]).y;
      if (y > 34 && y < size.y - 44) label([v, latLabelLon], v.toFixed(dec) + "\u00b0", [0, 18]);
    }
    for (k = Math.ceil(w / step); k * step <= e; k++) {
      v = k * step;
      L.polyline([[s, v], [n, v]], style).addTo(grid);
      var x = map.latLngToContainerPoint([n, v]).x;   // (none under the zoom buttons)
      if (x > 70 && x < size.x - 130) label([lonLabelLat, v], v.toFixed(dec) + "\u00b0", [-4, 0]);
    }
  }
  function label(ll, text, anchor) {
    L.marker(ll, { interactive: false, keyboard: false,
                   icon: L.divIcon({ className: "gc-grid-label", html: text, iconSize: null,
                                     iconAnchor: anchor }) }).addTo(grid);
  }

  function rssiColor(r) {
    if (rssiMin === null || rssiMax - rssiMin < 1e-9) return "rgb(33,145,140)";
    var t = Math.max(0, Math.min(1, (r - rssiMin) / (rssiMax - rssiMin))) * (VIRIDIS.length - 1);
    var i = Math.min(VIRIDIS.length - 2, Math.floor(t)), f = t - i, a = VIRIDIS[i], c = VIRIDIS[i + 1];
    return "rgb(" + [0, 1, 2].map(function (j) { return Math.round(a[j] + f * (c[j] - a[j])); }).join(",") + ")";
  }
  function updateRssiLegend() {
    var bar = $("rssi-bar");
    bar.style.background = "linear-gradient(to right," + VIRIDIS.map(function (c) {
      return "rgb(" + c.join(",") + ")"; }).join(",") + ")";
    $("rssi-range").textContent = rssiMin === null ? "" :
      "(" + rssiMin.toFixed(0) + " \u2026 " + rssiMax.toFixed(0) + " dB)";
  }

  function addPulse(ev) {
    if (ev.lat_deg === undefined || ev.lat_deg === null) return;
    var grew = false;
    if (rssiMin === null || ev.rssi_db < rssiMin) { rssiMin = ev.rssi_db; grew = true; }
    if (rssiMax === null || ev.rssi_db > rssiMax) { rssiMax = ev.rssi_db; grew = true; }
    if (!map) return;
    var m = L.circleMarker([ev.lat_deg, ev.lon_deg], {
      className: "gc-pulse", radius: 4.5, weight: 0.6, color: "#222", fillOpacity: 0.95,
      fillColor: rssiColor(ev.rssi_db) }).addTo(pulseLayer);
    // names come from data: a text node, never HTML (Leaflet renders a string as HTML)
    m.bindTooltip(textElement((tags[ev.tag] ? tags[ev.tag].name : "tag" + ev.tag) + ": " +
                              ev.rssi_db.toFixed(1) + " dB"));
    m._rssi = ev.rssi_db;
    pulseMarks.push(m);
    while (pulseMarks.length > MAX_PULSES) pulseLayer.removeLayer(pulseMarks.shift());
    if (grew) {
      pulseMarks.forEach(function (p) { p.setStyle({ fillColor: rssiColor(p._rssi) }); });
      updateRssiLegend();
    }
  }

  function setEstimate(ev) {
    if (!map) return;
    var color = STATUS_COLOR[ev.status] || "#444", name = (tags[ev.tag] || {}).name || ("tag" + ev.tag);
    // a suspect belief is tight but the model does not explain the pulses: say so on the map
    if (ev.status === "suspect") name += " \u2013 SUSPECT";
    var e = estMarks[ev.tag];
    var ringStyle = { className: "gc-ellipse", color: color, weight: 3, fillColor: color,
                      fillOpacity: ev.status === "localized" ? 0.18 : 0.1,
                      dashArray: ev.status === "localized" ? null : "9 6", interactive: false };
    var dotStyle = { className: "gc-estimate", radius: 9, weight: 3, color: "#fff", fillColor: color,
                     fillOpacity: 1 };
    if (!e) {
      e = estMarks[ev.tag] = {
        ring: L.polygon(ev.ellipse, ringStyle).addTo(estLayer),
        dot: L.circleMarker([ev.lat_deg, ev.lon_deg], dotStyle).addTo(estLayer) };
      e.dot.bindTooltip(textElement(name), { permanent: true, direction: "right", offset: [10, 0],
                                className: "gc-tag-label" });
    } else {
      e.ring.setLatLngs(ev.ellipse); e.ring.setStyle(ringStyle);
      e.dot.setLatLng([ev.lat_deg, ev.lon_deg]); e.dot.setStyle(dotStyle);
      e.dot.setTooltipContent(textElement(name));   // names are text, never HTML
    }
    e.ring._gcStatus = ev.status;
  }

  var VEHICLE_SVG =
    '<svg width="140" height="140" viewBox="-70 -70 140 140" xmlns="http://www.w3.org/2000/svg">' +
    '<line x1="0" y1="0" x2="0" y2="-66" stroke="#0d47a1" stroke-width="3" stroke-dasharray="7 4"/>' +
    '<polygon points="0,-19 13,14 0,7 -13,14" fill="#0d47a1" stroke="#fff" stroke-width="2.5"/></svg>';
  function setPose(ev) {
    if (!map || ev.lat_deg === undefined || ev.lat_deg === null) return;
    if (!vehicle) {
      vehicle = L.marker([ev.lat_deg, ev.lon_deg], { interactive: false, keyboard: false, zIndexOffset: 1000,
        icon: L.divIcon({ className: "gc-vehicle", html: '<div class="gc-heading">' + VEHICLE_SVG + "</div>",
                          iconSize: [140, 140], iconAnchor: [70, 70] }) }).addTo(map);
    } else {
      vehicle.setLatLng([ev.lat_deg, ev.lon_deg]);
    }
    var el = vehicle.getElement();
    if (el && el.firstChild) el.firstChild.style.transform = "rotate(" + ev.heading_deg + "deg)";
  }

  function contentBounds() {
    var b = null;
    function add(ll) { if (!ll) return; b = b ? b.extend(ll) : L.latLngBounds(ll, ll); }
    trackLine.getLatLngs().forEach(add);
    pulseMarks.forEach(function (m) { add(m.getLatLng()); });
    Object.keys(estMarks).forEach(function (k) { add(estMarks[k].ring.getBounds().getNorthEast());
      add(estMarks[k].ring.getBounds().getSouthWest()); });
    if (vehicle) add(vehicle.getLatLng());
    return b;
  }
  function fitAll(force) {
    if (!map || !autoFit) return;
    var b = contentBounds();
    if (!b) return;
    if (!force && fitted && map.getBounds().pad(-0.05).contains(b)) return;
    if (b.getNorth() - b.getSouth() < 2e-4 && b.getEast() - b.getWest() < 2e-4) b = b.pad(2);
    map.fitBounds(b, { padding: [36, 36], maxZoom: 19, animate: false });
    fitted = true;
  }

  // ---- table and bar ---------------------------------------------------------------
  function hms(iso) { return iso ? iso.slice(11, 19) : "\u2013"; }
  function renderTable() {
    var body = $("tagrows"), keys = Object.keys(tags).map(Number).sort(function (a, b) { return a - b; });
    var html = "";
    if (!keys.length) html = '<tr class="empty"><td colspan="5">no tag heard yet</td></tr>';
    keys.forEach(function (k) {
      var r = tags[k], ago = "", cls = "";
      if (r.last_heard_unix_s !== null && r.last_heard_unix_s !== undefined) {
        var s = Math.max(0, nowServerS() - r.last_heard_unix_s);
        ago = s < 60 ? s.toFixed(0) + " s" : (s / 60).toFixed(0) + " min";
        cls = s > 30 ? " old" : "";
      }
      var axes = (r.semi_major_m === null || r.semi_major_m === undefined) ? "\u2013" :
        r.semi_major_m.toFixed(0) + " \u00d7 " + r.semi_minor_m.toFixed(0);
      // the ellipse is grown by the tag's random walk to this flight time (feed.py)
      if (r.ellipse_utc && r.grown_s > 0) axes += '<br><span class="grown" title="grown ' + fmt(r.grown_s, 0) +
        ' s from the estimate">at ' + escapeHtml(hms(r.ellipse_utc)) + "</span>";
      var why = r.status === "suspect" ? ' title="SUSPECT: the belief is tight but the model ' +
        'does not explain the pulses; not localized"' : "";
      var st = escapeHtml(r.status);
      html += '<tr data-tag="' + escapeHtml(k) + '" data-status="' + st + '">' +
        '<td class="tagcell"><span class="name">' + escapeHtml(r.name) + "</span><br>" +
        '<span class="status badge st-' + st + '"' + why + ">" +
        (r.status === "suspect" ? "suspect \u2013 not localized" : st) + "</span></td>" +
        '<td class="pos num"><span class="lat">' + fmt(r.lat_deg, 5) + '</span><br><span class="lon">' +
        fmt(r.lon_deg, 5) + "</span></td>" +
        '<td class="axes num">' + axes + "</td>" +
        '<td class="heard' + cls + '" title="' + escapeHtml(r.last_heard_utc || "") + '"><span class="hms">' +
        escapeHtml(hms(r.last_heard_utc)) + "</span>" + (ago ? '<br><span class="ago">' + ago + " ago</span>" : "") +
        "</td>" +
        '<td class="rssi num">' + fmt(r.last_rssi_db, 1) + "</td></tr>";
    });
    body.innerHTML = html;
  }
  function textElement(s) {
    var el = document.createElement("span");
    el.textContent = String(s);
    return el;
  }
  function escapeHtml(s) {
    return String(s).replace(/[&<>"']/g, function (c) {
      return { "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" }[c]; });
  }
  function renderBar() {
    var c = $("conn"), age = lastDataUnix === null ? null : nowServerS() - lastDataUnix;
    if (!gc.connected) { c.className = "conn conn-down"; c.textContent = "OFFLINE \u2013 retrying"; }
    else if (age === null) { c.className = "conn conn-stale"; c.textContent = "WAITING FOR DATA"; }
    else if (age > STALE_S) { c.className = "conn conn-stale"; c.textContent = "NO DATA " + age.toFixed(0) + " s"; }
    else { c.className = "conn conn-live"; c.textContent = "LIVE"; }
    if (counts) {
      $("counts").textContent = "pulses " + counts.received.pulse + " \u00b7 estimates " +
        counts.received.estimate + " \u00b7 dropped " + counts.dropped;
    }
  }
  function showPose(p) {
    if (!p) return;
    $("vehicle").textContent = "Vehicle: heading " + ("00" + Math.round(p.heading_deg) % 360).slice(-3) +
      "\u00b0 \u00b7 alt " + p.z.toFixed(0) + " m \u00b7 t " + p.time.toFixed(1) + " s";
  }
  function showSetpoint(s) {
    if (!s) return;
    var v = Math.sqrt(s.vx * s.vx + s.vy * s.vy);
    $("setpoint").textContent = "Setpoint: " + s.mode + (s.target_tag >= 0 ? " \u2192 " +
      ((tags[s.target_tag] || {}).name || "tag" + s.target_tag) : "") + " \u00b7 " + v.toFixed(1) + " m/s";
  }

  // ---- events ----------------------------------------------------------------------
  function noteData(ev) { if (ev.received_unix_s) lastDataUnix = Math.max(lastDataUnix || 0, ev.received_unix_s); }
  function rowOf(tag) {
    if (!tags[tag]) tags[tag] = { tag: tag, name: "tag" + tag, status: "searching", lat_deg: null,
      lon_deg: null, semi_major_m: null, semi_minor_m: null, last_heard_unix_s: null,
      last_heard_utc: null, last_rssi_db: null, pulses: 0 };
    return tags[tag];
  }
  function applyState(st) {
    gc.states++;
    clockOffsetMs = st.server_unix_s * 1000 - Date.now();
    counts = { received: st.received, dropped: st.dropped };
    var next = {};
    st.tags.forEach(function (r) { next[r.tag] = r; });
    tags = next;
    if (st.full) {
      if (map) {
        pulseLayer.clearLayers(); pulseMarks = []; estLayer.clearLayers(); estMarks = {};
        trackLine.setLatLngs(st.track);
      }
      rssiMin = rssiMax = null;
      st.pulses.forEach(function (p) { addPulse(p); noteData(p); });
      updateRssiLegend();
      st.estimates.forEach(function (e) { setEstimate(e); noteData(e); });
    }
    // every state: each ellipse grown to the flight time (the rows' ellipse, feed.py)
    st.tags.forEach(function (r) { if (r.ellipse && r.lat_deg !== null) setEstimate(r); });
    if (st.pose) { setPose(st.pose); showPose(st.pose); noteData(st.pose); }
    showSetpoint(st.setpoint);
    renderTable();
    fitAll(false);
  }
  function apply(ev) {
    switch (ev.kind) {
      case "state": applyState(ev); return;
      case "pulse":
        noteData(ev);
        var r = rowOf(ev.tag);
        r.pulses += 1; r.last_rssi_db = ev.rssi_db; r.last_heard_unix_s = ev.received_unix_s;
        // the flight's UTC of the pulse (feed.py), not when it reached this page
        r.last_heard_utc = ev.flight_utc || new Date(ev.received_unix_s * 1000).toISOString();
        addPulse(ev); renderTable(); break;
      case "estimate":
        noteData(ev);
        var q = rowOf(ev.tag);
        q.status = ev.status; q.lat_deg = ev.lat_deg; q.lon_deg = ev.lon_deg;
        q.semi_major_m = ev.semi_major_m; q.semi_minor_m = ev.semi_minor_m;
        setEstimate(ev); renderTable(); break;
      case "pose":
        noteData(ev);
        if (map) trackLine.addLatLng([ev.lat_deg, ev.lon_deg]);
        setPose(ev); showPose(ev); break;
      case "setpoint": noteData(ev); showSetpoint(ev); break;
      default: return;
    }
  }
  function markShown(seq) {
    requestAnimationFrame(function () {
      var t = Date.now();
      gc.shown[seq] = t;
      if (seq > gc.lastSeq) gc.lastSeq = seq;
      var old = seq - 500;
      if (gc.shown[old] !== undefined) delete gc.shown[old];
    });
  }

  function connect() {
    var es = new EventSource("events");
    es.onopen = function () { gc.connected = true; renderBar(); };
    es.onerror = function () { gc.connected = false; renderBar(); };
    es.onmessage = function (m) {
      var ev;
      try { ev = JSON.parse(m.data); } catch (err) { gc.badEvents++; return; }
      try { apply(ev); } catch (err) { gc.badEvents++; if (window.console) console.error(err); }
      gc.events++;
      gc.connected = true;
      if (typeof ev.seq === "number") markShown(ev.seq);
      renderBar();
    };
  }

  initMap();
  updateRssiLegend();
  connect();
  setInterval(function () { renderBar(); renderTable(); }, 1000);
})();

// gr-gyrocopter operator panel (docs/web_map.md "Operator"): the vehicle and its
// flight time left, the tags' carrier / SNR / pulses / age, each channel's noise
// floor beside the detector's settings, and, when the flowgraph allows them,
// actions sent by POST with the token in a header (never in a URL).
(function () {
  "use strict";
  var TOKEN_HEADER = "X-Gyrocopter-Token";
  var op = window.gcOperator = { polls: 0, lastReply: null, sent: 0, answer: null };
  var panel = document.getElementById("operator");
  if (!panel) return;

  function el(tag, cls, text) {
    var e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined) e.textContent = text;
    return e;
  }
  function fmt(v, d, unit) {
    return (v === null || v === undefined) ? "\u2013" : Number(v).toFixed(d) + (unit || "");
  }

  var vehicle = el("div", "op-vehicle", "Vehicle: \u2013");
  vehicle.id = "op-vehicle";
  var planner = el("div", "op-planner", "Planner: \u2013");
  planner.id = "op-planner";
  var details = el("table", "op-tags");
  details.id = "op-tags";
  var actions = el("div", "op-actions");
  actions.id = "op-actions";
  actions.hidden = true;
  var detector = el("div", "op-detector", "Detector: \u2013");
  detector.id = "op-detector";
  var channels = el("table", "op-tags op-channels");
  channels.id = "op-channels";
  panel.appendChild(vehicle);
  panel.appendChild(planner);
  panel.appendChild(details);
  panel.appendChild(actions);
  panel.appendChild(detector);
  panel.appendChild(channels);
  // the confirmation clip: the last seconds of a tag's channel, heard and seen
  var clipBox = el("div", "op-clip");
  clipBox.id = "op-clip";
  clipBox.hidden = true;
  var clipTag = el("select", "op-tag");
  clipTag.id = "op-clip-tag";
  var listen = el("button", "op-btn", "Listen");
  listen.id = "op-listen"; listen.type = "button";
  var clipText = el("div", "op-clip-text", "");
  clipText.id = "op-clip-text";
  var clipAudio = el("audio", "op-clip-audio");
  clipAudio.id = "op-clip-audio"; clipAudio.controls = true; clipAudio.preload = "auto";
  var clipImg = el("img", "op-clip-img");
  clipImg.id = "op-clip-img"; clipImg.alt = "spectrogram of the clip";
  clipImg.hidden = true;
  [el("span", "", "Confirmation clip: "), clipTag, listen, clipText, clipAudio, clipImg]
    .forEach(function (e) { clipBox.appendChild(e); });
  panel.appendChild(clipBox);
  listen.addEventListener("click", function () {
    var tag = Number(clipTag.value), at = Date.now();
    var name = clipTag.options[clipTag.selectedIndex] ? clipTag.options[clipTag.selectedIndex].text : "tag" + tag;
    op.clipAsked = tag;
    clipText.textContent = name + ": the last seconds of its channel – loading";
    clipImg.onload = function () { clipImg.hidden = false; clipText.textContent = name + ": the last seconds of its channel"; };
    clipImg.onerror = function () { clipImg.hidden = true; clipText.textContent = name + ": no channel audio yet"; };
    clipImg.src = "clip/" + tag + ".png?at=" + at;
    clipAudio.src = "clip/" + tag + ".wav?at=" + at;
    var p = clipAudio.play();
    if (p && p.catch) p.catch(function () { /* no audio device (a headless test): the controls stay */ });
  });
  panel.hidden = false;

  var token = el("input", "op-token");
  token.id = "op-token"; token.type = "password"; token.placeholder = "action token";
  token.autocomplete = "off";
  try { token.value = sessionStorage.getItem("gcToken") || ""; } catch (e) { /* private mode */ }
  token.addEventListener("change", function () {
    try { sessionStorage.setItem("gcToken", token.value); } catch (e) { /* ignore */ }
  });
  var select = el("select", "op-tag");
  select.id = "op-tag";
  var reply = el("div", "op-reply", "read-only until a token is given");
  reply.id = "op-reply";
  actions.appendChild(token);
  actions.appendChild(select);
  [["forget", "Forget"], ["reset", "Reset"], ["set_aside", "Set aside"],
   ["bring_back", "Bring back"], ["choose", "Fly to next"], ["pause", "Pause planner"],
   ["resume", "Resume planner"]].forEach(function (a) {
    var b = el("button", "op-btn", a[1]);
    b.id = "op-" + a[0];
    b.type = "button";
    b.addEventListener("click", function () { send(a[0]); });
    actions.appendChild(b);
  });
  actions.appendChild(reply);

  function send(name) {
    var body = { action: name };
    if (["pause", "resume"].indexOf(name) < 0) body.tag = Number(select.value);
    op.sent++;
    op.clickedAt = performance.now();
    fetch("action", {
      method: "POST", credentials: "same-origin", cache: "no-store",
      headers: (function () { var h = { "Content-Type": "application/json" };
        h[TOKEN_HEADER] = token.value; return h; })(),
      body: JSON.stringify(body)
    }).then(function (r) {
      return r.json().then(function (j) { return { status: r.status, body: j }; },
                           function () { return { status: r.status, body: {} }; });
    }).then(function (res) {
      op.repliedAt = performance.now();     // the server replies after the action was done
      op.lastReply = res;
      reply.textContent = res.body.ok ? res.body.text : "refused (" + res.status + "): " +
        (res.body.error || "");
      // a planner action: its answer comes with the planner's state; look sooner
      if (res.body.ok && typeof res.body.id === "number") {
        op.awaiting = res.body.id;
        op.answer = null;
        reply.textContent = res.body.text + " \u2013 waiting for the planner";
        schedule(20);
      }
    }, function (err) {
      op.lastReply = { status: 0, body: { error: String(err) } };
      reply.textContent = "not sent: " + err;
    });
  }

  function clock(s) {          // seconds -> m:ss
    if (s === null || s === undefined) return "\u2013";
    var t = Math.max(0, Math.round(s));
    return Math.floor(t / 60) + ":" + ("0" + (t % 60)).slice(-2);
  }

  function renderDetector(st) {
    var d = st.detector;
    if (!d) {
      detector.textContent = "Detector: settings not known here";
    } else {
      var parts = [];
      if (d.pulse_width_s !== undefined) parts.push("pulse " + fmt(d.pulse_width_s * 1e3, 0, " ms"));
      if (d.freq_tolerance_hz !== undefined) parts.push("\u00b1" + fmt(d.freq_tolerance_hz / 1e3, 1, " kHz"));
      if (d.threshold_db !== undefined) parts.push("threshold " + (d.threshold_db > 0 ? fmt(d.threshold_db, 1, " dB") : "auto"));
      if (d.false_alarms_per_hour !== undefined) parts.push(fmt(d.false_alarms_per_hour, 1) + " false alarms/h");
      if (d.min_width_factor !== undefined && d.max_width_factor !== undefined)
        parts.push("width " + fmt(d.min_width_factor, 1) + "\u2013" + fmt(d.max_width_factor, 1) + "\u00d7");
      if (d.fold_pulses !== undefined) parts.push(d.fold_pulses > 1 ? "folds " + d.fold_pulses + " pulses" : "no folding");
      detector.textContent = "Detector: " + parts.join(" \u00b7 ");
    }
    while (channels.firstChild) channels.removeChild(channels.firstChild);
    var head = el("tr");
    ["Channel", "MHz", "Noise dB", "CW", "Pulses/s", "FA budget"].forEach(function (h) { head.appendChild(el("th", "", h)); });
    channels.appendChild(head);
    (st.channels || []).forEach(function (c) {
      var tr = el("tr", c.masked || c.false_alarm_budget_used >= 1 ? "op-ch-warn" : "");
      tr.dataset.tag = c.tag;
      tr.appendChild(el("td", "op-name", c.name));
      tr.appendChild(el("td", "op-ch-freq num", c.freq_hz ? (c.freq_hz / 1e6).toFixed(4) : "\u2013"));
      tr.appendChild(el("td", "op-ch-noise num", c.detecting ? fmt(c.noise_db, 1) : (c.time === null ? "waiting" : "warming up")));
      tr.appendChild(el("td", "op-ch-cw", c.masked ? "masked (" + c.masked_cells + ")" : "none"));
      tr.appendChild(el("td", "op-ch-pulses num", String(c.pulses_last_s)));
      tr.appendChild(el("td", "op-ch-budget num", fmt(c.false_alarm_budget_used * 100, 0, " %")));
      channels.appendChild(tr);
    });
  }

  function render(st) {
    var v = st.vehicle || {};
    vehicle.textContent = "Vehicle: " + (v.mode || "\u2013") +
      (v.armed === null || v.armed === undefined ? "" : (v.armed ? " armed" : " disarmed")) +
      " \u00b7 battery " + fmt(v.battery_pct, 0, " %") + " \u00b7 GPS fix " +
      (v.gps_fix === null || v.gps_fix === undefined ? "\u2013" : v.gps_fix) +
      " \u00b7 flight left " + clock(v.flight_time_left_s) +
      " \u00b7 commander " + (v.commander_state || "\u2013") +
      (v.commander_text ? " (" + v.commander_text + ")" : "") +
      (v.guided_limits ? " \u00b7 " + v.guided_limits : "") +
      (st.flight_utc ? " \u00b7 flight " + st.flight_utc.slice(11, 19) + " UTC" : "");
    renderPlanner(st);
    renderDetector(st);
    while (details.firstChild) details.removeChild(details.firstChild);
    var head = el("tr");
    ["Tag", "MHz", "SNR dB", "Pulses", "Age s", "Planner"].forEach(function (h) { head.appendChild(el("th", "", h)); });
    details.appendChild(head);
    var keep = select.value;
    while (select.firstChild) select.removeChild(select.firstChild);
    (st.tags || []).forEach(function (r) {
      var tr = el("tr");
      tr.dataset.tag = r.tag;
      tr.appendChild(el("td", "op-name", r.name));
      tr.appendChild(el("td", "op-freq num", r.freq_hz ? (r.freq_hz / 1e6).toFixed(4) : "\u2013"));
      tr.appendChild(el("td", "op-snr num", fmt(r.snr_db, 1)));
      tr.appendChild(el("td", "op-pulses num", String(r.pulses)));
      tr.appendChild(el("td", "op-age num", fmt(r.age_s, 0)));
      tr.appendChild(el("td", "op-role", r.planner || ""));
      details.appendChild(tr);
      var o = el("option", "", r.name);
      o.value = String(r.tag);
      select.appendChild(o);
    });
    if (keep) select.value = keep;
    actions.hidden = !st.actions_enabled;
    var keepClip = clipTag.value;
    while (clipTag.firstChild) clipTag.removeChild(clipTag.firstChild);
    (st.tags || []).forEach(function (r) {
      var o = el("option", "", r.name);
      o.value = String(r.tag);
      clipTag.appendChild(o);
    });
    if (keepClip) clipTag.value = keepClip;
    clipBox.hidden = !st.clips_enabled;
  }

  function tagName(st, tag) {
    var r = (st.tags || []).filter(function (x) { return x.tag === tag; })[0];
    return r ? r.name : "tag" + tag;
  }
  function renderPlanner(st) {
    var p = st.planner;
    if (!p) { planner.textContent = "Planner: \u2013"; return; }
    var parts = [p.paused ? "PAUSED (holding)" : (p.held ? "held: companion not in control" : "planning")];
    if (p.chosen >= 0) parts.push("chosen " + tagName(st, p.chosen));
    if (p.set_aside.length) parts.push("set aside " + p.set_aside.map(function (t) { return tagName(st, t); }).join(", "));
    if (p.silent.length) parts.push("silent " + p.silent.map(function (t) { return tagName(st, t); }).join(", "));
    if (p.choice_ended) parts.push("choice ended: " + p.choice_ended);
    planner.textContent = "Planner: " + parts.join(" \u00b7 ");
    planner.className = "op-planner" + (p.paused ? " op-paused" : "");
    var c = p.command;
    if (c && op.awaiting !== undefined && c.id >= op.awaiting && op.answer === null) {
      op.answer = c;
      op.answeredAt = performance.now();
      reply.textContent = "planner " + (c.ok ? "did it: " : "refused: ") + c.text;
    }
  }

  // one chain of polls: every second, every 0.1 s while a planner answer is awaited
  var timer = null, polling = false;
  function schedule(ms) {
    if (timer !== null) clearTimeout(timer);
    timer = setTimeout(poll, ms);
  }
  function poll() {
    timer = null;
    if (polling) return;
    polling = true;
    fetch("status", { cache: "no-store" }).then(function (r) { return r.json(); })
      .then(function (st) { op.polls++; op.state = st; render(st); }, function () { /* retry */ })
      .then(function () {
        polling = false;
        var waiting = op.awaiting !== undefined && op.answer === null &&
          performance.now() - op.repliedAt < 5000;
        if (timer === null) schedule(waiting ? 100 : 1000);
      });
  }
  poll();
})();

// gr-gyrocopter operator panel (docs/web_map.md "Operator"): the vehicle, the
// tags' carrier / SNR / pulses / age, and, when the flowgraph allows them,
// actions sent by POST with the token in a header (never in a URL).
(function () {
  "use strict";
  var TOKEN_HEADER = "X-Gyrocopter-Token";
  var op = window.gcOperator = { polls: 0, lastReply: null, sent: 0 };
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
  var details = el("table", "op-tags");
  details.id = "op-tags";
  var actions = el("div", "op-actions");
  actions.id = "op-actions";
  actions.hidden = true;
  panel.appendChild(vehicle);
  panel.appendChild(details);
  panel.appendChild(actions);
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
    }, function (err) {
      op.lastReply = { status: 0, body: { error: String(err) } };
      reply.textContent = "not sent: " + err;
    });
  }

  function render(st) {
    var v = st.vehicle || {};
    vehicle.textContent = "Vehicle: " + (v.mode || "\u2013") +
      (v.armed === null || v.armed === undefined ? "" : (v.armed ? " armed" : " disarmed")) +
      " \u00b7 battery " + fmt(v.battery_pct, 0, " %") + " \u00b7 GPS fix " +
      (v.gps_fix === null || v.gps_fix === undefined ? "\u2013" : v.gps_fix) +
      " \u00b7 commander " + (v.commander_state || "\u2013") +
      (v.commander_text ? " (" + v.commander_text + ")" : "") +
      (st.flight_utc ? " \u00b7 flight " + st.flight_utc.slice(11, 19) + " UTC" : "");
    while (details.firstChild) details.removeChild(details.firstChild);
    var head = el("tr");
    ["Tag", "MHz", "SNR dB", "Pulses", "Age s"].forEach(function (h) { head.appendChild(el("th", "", h)); });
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
      details.appendChild(tr);
      var o = el("option", "", r.name);
      o.value = String(r.tag);
      select.appendChild(o);
    });
    if (keep) select.value = keep;
    actions.hidden = !st.actions_enabled;
  }

  function poll() {
    fetch("status", { cache: "no-store" }).then(function (r) { return r.json(); })
      .then(function (st) { op.polls++; op.state = st; render(st); }, function () { /* retry */ })
      .then(function () { setTimeout(poll, 1000); });
  }
  poll();
})();

/* Operator view of the swarm: one websocket (/ws), one canvas, a few HTML panels.
 *
 * The message contract is gcs/view/protocol.py. Every field of every message may be
 * missing or null, so everything read from the server goes through the small guards
 * below (num, arr, obj, pt) and drawing never throws on odd data.
 *
 * Map coordinates: the mission's local ENU metres (x east, y north). The view maps them
 * to CSS pixels as  sx = ox + x * scale,  sy = oy - y * scale  (canvas y grows down).
 */
"use strict";

(function () {
  // ---------------------------------------------------------------- constants

  const RECONNECT_MIN_S = 0.5;
  const RECONNECT_MAX_S = 5.0;
  const FIT_PAD_PX = 24;
  const MIN_SCALE = 1e-4;            // px per metre
  const MAX_SCALE = 50;
  const VELOCITY_LOOKAHEAD_S = 10;   // a track's velocity drawn as where it is in 10 s...
  const VELOCITY_MAX_PX = 60;        // ...but never longer than this on screen
  const MAX_LOCAL_COMMANDS = 30;     // command log entries kept
  const SEEK_THROTTLE_MS = 120;
  const UI_HOLD_MS = 900;            // frames do not move a control the operator just touched
  const COLOUR_STALE = "#e69500";
  const COLOUR_LOST = "#d32f2f";
  const COLOUR_TARGET = "#111111";
  const COLOUR_AGENT_TRACK = "#7b3fa0";
  const COLOUR_NOFLY = "#d32f2f";
  // A no-fly box smaller than this either way is a click, not a box: the brain's cells
  // are tens of metres, so nothing smaller would block anything on purpose.
  const NOFLY_MIN_M = 5;
  const FALLBACK_COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
                            "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"];
  const LAYERS = ["truth", "detections", "targets", "agent-tracks", "missions", "trails"];
  const FONT = "system-ui, -apple-system, 'Segoe UI', 'DejaVu Sans', sans-serif";

  // ---------------------------------------------------------------- small guards

  const $ = (id) => document.getElementById(id);
  const num = (v) => (typeof v === "number" && Number.isFinite(v) ? v : null);
  const arr = (v) => (Array.isArray(v) ? v : []);
  const obj = (v) => (v !== null && typeof v === "object" && !Array.isArray(v) ? v : null);
  const str = (v) => (typeof v === "string" ? v : v === null || v === undefined ? "" : String(v));
  // A point [x, y] with finite numbers, or null.
  const pt = (p) => (Array.isArray(p) && num(p[0]) !== null && num(p[1]) !== null ? p : null);

  function fmt(v, digits) {
    const n = num(v);
    return n === null ? "\u2014" : n.toFixed(digits);
  }

  // Only colour strings a canvas and CSS both understand; anything else gets the palette.
  function safeColour(c, sysid) {
    if (typeof c === "string" && /^(#[0-9a-f]{3,8}|[a-z]{3,20}|(rgb|hsl)a?\([0-9.,%\s]+\))$/i.test(c)) {
      return c;
    }
    const i = Math.abs(Math.trunc(num(sysid) || 0)) % FALLBACK_COLOURS.length;
    return FALLBACK_COLOURS[i];
  }

  function fmtClock(t) {
    const n = num(t);
    if (n === null) return "--:--.-";
    const tenths = Math.round(Math.abs(n) * 10) / 10;   // round first: 59.96 s is 01:00.0
    const m = Math.floor(tenths / 60);
    const s = tenths - m * 60;
    return (n < 0 ? "-" : "") + String(m).padStart(2, "0") + ":" + s.toFixed(1).padStart(4, "0");
  }

  function fmtRate(r) {
    const n = num(r);
    if (n === null) return "x\u2014";
    return "x" + (n >= 100 ? n.toFixed(0) : n.toFixed(1));
  }

  function fmtWall(w) {
    const n = num(w);
    if (n === null) return "";
    const d = new Date(n * 1000);
    return [d.getHours(), d.getMinutes(), d.getSeconds()].map((x) => String(x).padStart(2, "0")).join(":");
  }

  function trackLabel(tr) {
    if (tr.id !== null && tr.id !== undefined) return "T" + str(tr.id);
    const lab = arr(tr.label);
    return lab.length ? lab.map(str).join(":") : "?";
  }

  // ---------------------------------------------------------------- state

  const S = {
    ws: null,
    connected: false,
    everConnected: false,
    backoffS: RECONNECT_MIN_S,
    reconnectTimer: null,
    reconnectAt: 0,
    token: "",
    staticMsg: null,
    lastFrame: null,
    frames: 0,
    colours: new Map(),          // sysid -> colour
    obstaclePath: null,          // Path2D in world metres, built once per static message
    ellipseCapM: 1000,
    view: { scale: 1, ox: 0, oy: 0, userMoved: false },
    cssW: 0, cssH: 0, dpr: 1, needResize: true,
    dirty: true,                 // canvas needs a redraw
    domDirty: false,             // panels need an update from the last frame
    layers: {},
    hoverSysid: null,
    // commands
    cmdSeq: 0,
    cmds: new Map(),             // id -> entry sent from this page (insertion order = send order)
    rowCmd: new Map(),           // sysid -> {text, cls, title}: the last command's state per row
    logKey: "",
    replansKey: "",
    cmdUiKey: "",
    // the no-fly tool: mode "" (off), "draw" (a drag draws a box) or "confirm" (a box drawn,
    // waiting for Send); start is the drag's first world point while the button is down
    nofly: { mode: "", start: null, rect: null, hint: "" },
    noflySent: null,             // {id, rect, acked, staticSeen}: the last box sent, outlined faintly
    // table
    rows: new Map(),             // sysid -> row record
    rowOrderKey: "",
    // replay controls
    sliderHoldUntil: 0,
    speedHoldUntil: 0,
    lastSeekSent: 0,
    seekTimer: null,
    // frame-rate accounting
    raf: 0,
    fps: 0,
    drawMs: 0,
    domMs: 0,
    fpsCount: 0,
    fpsStart: 0,
  };

  let canvas = null;
  let ctx = null;

  // ---------------------------------------------------------------- connection

  function readToken() {
    // The fragment, never sent over HTTP; decodeURIComponent keeps a '+' a '+'.
    const h = location.hash.replace(/^#/, "");
    for (const part of h.split("&")) {
      if (part.startsWith("token=")) {
        try { return decodeURIComponent(part.slice(6)); } catch (e) { return part.slice(6); }
      }
    }
    return "";
  }

  function wsUrl() {
    const scheme = location.protocol === "https:" ? "wss:" : "ws:";
    return scheme + "//" + location.host + "/ws";
  }

  function connect() {
    S.reconnectTimer = null;
    let ws;
    try {
      ws = new WebSocket(wsUrl());
    } catch (e) {
      scheduleReconnect();
      return;
    }
    S.ws = ws;
    ws.onopen = () => {
      if (S.ws !== ws) return;
      S.connected = true;
      S.everConnected = true;
      sendHello();
      onConnectionChange();
    };
    ws.onmessage = (ev) => {
      if (S.ws !== ws) return;
      // The backoff restarts only once the server really talks: a server that accepts
      // and drops at once is then retried ever more slowly, not every 0.5 s.
      S.backoffS = RECONNECT_MIN_S;
      onMessage(ev.data);
    };
    // An error is always followed by a close; reconnect from the close only, once.
    ws.onerror = () => {};
    ws.onclose = () => {
      if (S.ws !== ws) return;
      S.ws = null;
      S.connected = false;
      abandonPendingCommands();
      S.noflySent = null;          // the static after the reconnect shows whether it got there
      onConnectionChange();
      scheduleReconnect();
    };
  }

  function scheduleReconnect() {
    if (S.reconnectTimer !== null) return;
    const delay = S.backoffS;
    S.backoffS = Math.min(RECONNECT_MAX_S, S.backoffS * 2);
    S.reconnectAt = performance.now() + delay * 1000;
    S.reconnectTimer = setTimeout(connect, delay * 1000);
    updateConn();
  }

  function send(msg) {
    const ws = S.ws;
    if (!ws || ws.readyState !== WebSocket.OPEN) return false;
    try {
      ws.send(JSON.stringify(msg));
      return true;
    } catch (e) {
      return false;
    }
  }

  function sendHello() {
    send({ type: "hello", token: S.token });
  }

  function onConnectionChange() {
    document.body.dataset.connected = S.connected ? "1" : "0";
    updateConn();
    updateCommandUi();
    S.dirty = true;
  }

  function onMessage(data) {
    let msg;
    try {
      msg = JSON.parse(data);
    } catch (e) {
      return;                      // not JSON: ignore, keep the connection
    }
    if (!obj(msg)) return;
    try {
      if (msg.type === "frame") handleFrame(msg);
      else if (msg.type === "static") handleStatic(msg);
      else if (msg.type === "ack") handleAck(msg);
    } catch (e) {
      console.error("view: message not handled", e);
    }
  }

  // ---------------------------------------------------------------- messages

  function handleStatic(msg) {
    const prevArea = JSON.stringify(obj(S.staticMsg) ? S.staticMsg.area : null);
    S.staticMsg = msg;
    S.colours.clear();
    for (const v of arr(msg.vehicles)) {
      const o = obj(v);
      if (o && num(o.sysid) !== null) S.colours.set(o.sysid, safeColour(o.colour, o.sysid));
    }
    S.obstaclePath = buildObstaclePath(arr(msg.obstacles));
    noflyStaticSeen();
    const a = areaOf();
    S.ellipseCapM = a ? Math.max(150, 0.12 * Math.hypot(a.xmax - a.xmin, a.ymax - a.ymin)) : 500;
    // A new area (another mission) re-fits unless the operator has moved the view.
    if (JSON.stringify(msg.area) !== prevArea && !S.view.userMoved) fitView();
    document.body.dataset.mode = modeOf();
    document.body.dataset.commands = commandsEnabled() ? "1" : "0";
    updateStaticUi();
    updateCommandUi();
    S.dirty = true;
    S.domDirty = true;
  }

  function handleFrame(msg) {
    S.lastFrame = msg;
    S.frames += 1;
    const b = document.body.dataset;
    b.frames = String(S.frames);
    b.seq = num(msg.seq) === null ? "" : String(msg.seq);
    b.t = num(msg.t) === null ? "" : String(msg.t);
    b.vehicles = String(arr(msg.vehicles).length);
    b.targets = String(arr(msg.targets).length);
    b.agentTracks = String(arr(msg.agent_tracks).length);
    b.detections = String(arr(msg.detections).length);
    S.dirty = true;
    S.domDirty = true;
  }

  function handleAck(msg) {
    document.body.dataset.lastAck = JSON.stringify(msg);
    const id = str(msg.id);
    let e = S.cmds.get(id);
    if (!e) {
      // An ack for a command this page load did not send (e.g. sent before a reload).
      e = { id, action: str(msg.action), sysids: msg.sysids, sent: Date.now() / 1000 };
      rememberCommand(e);
    }
    e.state = msg.ok === true ? "ok" : "error";
    e.results = obj(msg.results);
    e.error = str(msg.error);
    e.acked = Date.now() / 1000;
    if (msg.sysids !== undefined && msg.sysids !== null) e.ackSysids = msg.sysids;
    markRows(e);
    noflyAcked(e);
    S.domDirty = true;
  }

  // ---------------------------------------------------------------- static helpers

  function modeOf() {
    const m = obj(S.staticMsg) ? S.staticMsg.mode : null;
    return m === "replay" ? "replay" : m === "live" ? "live" : "";
  }

  function areaOf() {
    const a = obj(S.staticMsg) ? obj(S.staticMsg.area) : null;
    if (!a) return null;
    const xmin = num(a.xmin), ymin = num(a.ymin), xmax = num(a.xmax), ymax = num(a.ymax);
    if (xmin === null || ymin === null || xmax === null || ymax === null) return null;
    if (!(xmax > xmin && ymax > ymin)) return null;
    return { xmin, ymin, xmax, ymax };
  }

  function commandsEnabled() {
    const s = obj(S.staticMsg);
    return !!s && s.commands === true && modeOf() !== "replay";
  }

  // Why the command buttons are disabled, or "" when they are not.
  function commandBlockReason() {
    if (!S.staticMsg) return "waiting for the server";
    if (modeOf() === "replay") return "a replay: commands are not sent to vehicles";
    if (S.staticMsg.commands !== true) {
      return "commands disabled: this page has no valid token (open the URL the ground station printed, with #token=...)";
    }
    if (!S.connected) return "not connected to the server";
    return "";
  }

  function colourOf(sysid) {
    return S.colours.get(sysid) || safeColour(null, sysid);
  }

  function buildObstaclePath(rects) {
    const p = new Path2D();
    let n = 0;
    for (const r of rects) {
      if (!Array.isArray(r) || r.length < 4) continue;
      const x0 = num(r[0]), y0 = num(r[1]), x1 = num(r[2]), y1 = num(r[3]);
      if (x0 === null || y0 === null || x1 === null || y1 === null) continue;
      p.rect(Math.min(x0, x1), Math.min(y0, y1), Math.abs(x1 - x0), Math.abs(y1 - y0));
      n += 1;
    }
    return n ? p : null;
  }

  // ---------------------------------------------------------------- view transform

  // The box to fit: the area, or failing that what the last frame shows.
  function fitBox() {
    const a = areaOf();
    if (a) return a;
    let xmin = Infinity, ymin = Infinity, xmax = -Infinity, ymax = -Infinity;
    const f = obj(S.lastFrame);
    for (const v of f ? arr(f.vehicles) : []) {
      const x = num(v && v.x), y = num(v && v.y);
      if (x === null || y === null) continue;
      xmin = Math.min(xmin, x); xmax = Math.max(xmax, x);
      ymin = Math.min(ymin, y); ymax = Math.max(ymax, y);
    }
    if (!(xmax > -Infinity)) return { xmin: 0, ymin: 0, xmax: 1000, ymax: 1000 };
    const pad = Math.max(100, 0.1 * Math.max(xmax - xmin, ymax - ymin));
    return { xmin: xmin - pad, ymin: ymin - pad, xmax: xmax + pad, ymax: ymax + pad };
  }

  function fitView() {
    const W = S.cssW, H = S.cssH;
    if (W <= 0 || H <= 0) return;
    const b = fitBox();
    const w = Math.max(1, b.xmax - b.xmin), h = Math.max(1, b.ymax - b.ymin);
    const scale = Math.max(MIN_SCALE, Math.min(MAX_SCALE,
      Math.min((W - 2 * FIT_PAD_PX) / w, (H - 2 * FIT_PAD_PX) / h)));
    S.view.scale = scale;
    S.view.ox = W / 2 - ((b.xmin + b.xmax) / 2) * scale;
    S.view.oy = H / 2 + ((b.ymin + b.ymax) / 2) * scale;
    S.view.userMoved = false;
    S.dirty = true;
  }

  function toWorld(sx, sy) {
    const v = S.view;
    return [(sx - v.ox) / v.scale, (v.oy - sy) / v.scale];
  }

  function toScreen(x, y) {
    const v = S.view;
    return [v.ox + x * v.scale, v.oy - y * v.scale];
  }

  function zoomAt(sx, sy, factor) {
    const v = S.view;
    const scale = Math.max(MIN_SCALE, Math.min(MAX_SCALE, v.scale * factor));
    const [wx, wy] = toWorld(sx, sy);
    v.scale = scale;
    v.ox = sx - wx * scale;              // the point under the cursor stays put
    v.oy = sy + wy * scale;
    v.userMoved = true;
    S.dirty = true;
  }

  // Size the canvas backing store to its box times devicePixelRatio.
  function resizeCanvas() {
    const wrap = canvas.parentElement;
    const W = wrap.clientWidth, H = wrap.clientHeight;
    const dpr = window.devicePixelRatio || 1;
    const oldW = S.cssW, oldH = S.cssH;
    S.cssW = W; S.cssH = H; S.dpr = dpr;
    canvas.width = Math.max(1, Math.round(W * dpr));
    canvas.height = Math.max(1, Math.round(H * dpr));
    if (!S.view.userMoved || oldW <= 0 || oldH <= 0) {
      fitView();
    } else {
      // Keep the centre where it was.
      S.view.ox += (W - oldW) / 2;
      S.view.oy += (H - oldH) / 2;
    }
    S.needResize = false;
    S.dirty = true;
  }

  // The world point (m) under a pointer event.
  function eventWorld(ev) {
    const r = canvas.getBoundingClientRect();
    return toWorld(ev.clientX - r.left, ev.clientY - r.top);
  }

  function setupMapInput() {
    let drag = null;               // {id, x, y, box}: box is true when it draws a no-fly box
    canvas.addEventListener("pointerdown", (ev) => {
      if (ev.button !== 0) return;
      // In the no-fly tool a drag draws the box; otherwise it pans.
      const box = S.nofly.mode !== "";
      drag = { id: ev.pointerId, x: ev.clientX, y: ev.clientY, box };
      canvas.setPointerCapture(ev.pointerId);
      if (box) noflyDragStart(eventWorld(ev));
      else canvas.classList.add("dragging");
    });
    canvas.addEventListener("pointermove", (ev) => {
      const [wx, wy] = eventWorld(ev);
      $("cursor").textContent = "E " + wx.toFixed(0) + " m   N " + wy.toFixed(0) + " m";
      if (!drag || drag.id !== ev.pointerId) return;
      if (drag.box) {
        noflyDragMove([wx, wy]);
        return;
      }
      S.view.ox += ev.clientX - drag.x;
      S.view.oy += ev.clientY - drag.y;
      drag.x = ev.clientX; drag.y = ev.clientY;
      S.view.userMoved = true;
      S.dirty = true;
    });
    const endDrag = (ev) => {
      if (drag && drag.id === ev.pointerId) {
        // A cancelled pointer (the browser took it) drew nothing the operator meant.
        if (drag.box) noflyDragEnd(ev.type === "pointerup" ? eventWorld(ev) : null);
        drag = null;
      }
      canvas.classList.remove("dragging");
    };
    canvas.addEventListener("pointerup", endDrag);
    canvas.addEventListener("pointercancel", endDrag);
    canvas.addEventListener("pointerleave", () => { $("cursor").textContent = ""; });
    canvas.addEventListener("wheel", (ev) => {
      ev.preventDefault();
      const r = canvas.getBoundingClientRect();
      // Lines and pages are turned into pixels so every mouse zooms alike.
      const dy = ev.deltaY * (ev.deltaMode === 1 ? 16 : ev.deltaMode === 2 ? 400 : 1);
      zoomAt(ev.clientX - r.left, ev.clientY - r.top, Math.exp(-dy * 0.0015));
    }, { passive: false });
    canvas.addEventListener("dblclick", (ev) => {
      const r = canvas.getBoundingClientRect();
      zoomAt(ev.clientX - r.left, ev.clientY - r.top, 2);
    });
    $("fit").addEventListener("click", fitView);
    new ResizeObserver(() => { S.needResize = true; }).observe(canvas.parentElement);
  }

  // ---------------------------------------------------------------- drawing

  function draw() {
    const W = S.cssW, H = S.cssH;
    ctx.setTransform(S.dpr, 0, 0, S.dpr, 0, 0);
    ctx.globalAlpha = 1;
    ctx.setLineDash([]);
    ctx.fillStyle = "#f3f4f6";
    ctx.fillRect(0, 0, W, H);
    drawArea();
    const f = obj(S.lastFrame);
    if (f) {
      const L = S.layers;
      if (L.missions) drawMissions(f);
      if (L.trails) drawTrails(f);
      if (L.detections) drawDetections(f);
      if (L["agent-tracks"]) drawAgentTracks(f);
      if (L.targets) drawTargetTracks(f);
      if (L.truth && obj(f.truth)) drawTruth(f.truth);
      drawVehicles(f);
    }
    drawNofly();                     // above everything on the map: it is what the operator is doing
    drawScaleBar();
    drawNorthArrow();
    if (!S.staticMsg && !f) drawCentreText("waiting for the ground station\u2026");
  }

  function drawArea() {
    const v = S.view;
    const a = areaOf();
    if (a) {
      const x = v.ox + a.xmin * v.scale, y = v.oy - a.ymax * v.scale;
      const w = (a.xmax - a.xmin) * v.scale, h = (a.ymax - a.ymin) * v.scale;
      ctx.fillStyle = "#ffffff";
      ctx.fillRect(x, y, w, h);
    }
    if (S.obstaclePath) {
      // The cached world-metre path, drawn through the view transform: one fill per redraw.
      ctx.setTransform(S.dpr * v.scale, 0, 0, -S.dpr * v.scale, S.dpr * v.ox, S.dpr * v.oy);
      ctx.fillStyle = "#3d4450";
      ctx.fill(S.obstaclePath);
      ctx.setTransform(S.dpr, 0, 0, S.dpr, 0, 0);
    }
    if (a) {
      ctx.strokeStyle = "#2b3038";
      ctx.lineWidth = 1.5;
      ctx.strokeRect(v.ox + a.xmin * v.scale, v.oy - a.ymax * v.scale,
        (a.xmax - a.xmin) * v.scale, (a.ymax - a.ymin) * v.scale);
    }
  }

  // Add a polyline of [x, y] world points to the current path; skips bad points.
  function tracePolyline(points) {
    const v = S.view;
    let started = false;
    for (const p of points) {
      if (!pt(p)) continue;
      const sx = v.ox + p[0] * v.scale, sy = v.oy - p[1] * v.scale;
      if (started) ctx.lineTo(sx, sy);
      else { ctx.moveTo(sx, sy); started = true; }
    }
    return started;
  }

  // Bulk lines are 1 px wide on purpose: the software rasterizer (headless, no GPU) has a
  // fast path for hairlines that is about ten times cheaper than wider or round-joined lines.
  function drawMissions(f) {
    const v = S.view;
    ctx.lineWidth = 1;
    for (const veh of arr(f.vehicles)) {
      const m = obj(veh) ? obj(veh.mission) : null;
      if (!m) continue;
      const wps = arr(m.waypoints).filter(pt);
      if (!wps.length) continue;
      const colour = colourOf(veh.sysid);
      ctx.strokeStyle = colour;
      ctx.fillStyle = colour;
      // The route, dashed.
      ctx.globalAlpha = 0.8;
      ctx.setLineDash([6, 4]);
      ctx.beginPath();
      tracePolyline(wps);
      ctx.stroke();
      // Waypoint dots.
      ctx.setLineDash([]);
      ctx.beginPath();
      for (const p of wps) ctx.rect(v.ox + p[0] * v.scale - 1.5, v.oy - p[1] * v.scale - 1.5, 3, 3);
      ctx.fill();
      // The loiter circle at the last waypoint (the target).
      const last = wps[wps.length - 1];
      const rad = num(m.loiter_radius_m);
      if (rad !== null && rad > 0) {
        ctx.globalAlpha = 0.55;
        ctx.setLineDash([2, 3]);
        ctx.beginPath();
        ctx.arc(v.ox + last[0] * v.scale, v.oy - last[1] * v.scale, Math.max(2, rad * v.scale), 0, 2 * Math.PI);
        ctx.stroke();
        ctx.setLineDash([]);
      }
      drawCurrentWaypoint(veh, wps, m.current, colour);
    }
    ctx.globalAlpha = 1;
    ctx.setLineDash([]);
  }

  // The waypoint being flown to: a ring, and a solid leg from the vehicle to it.
  function drawCurrentWaypoint(veh, wps, current, colour) {
    const v = S.view;
    const c = num(current);
    if (c === null || c < 0 || c >= wps.length || Math.trunc(c) !== c) return;
    const p = wps[c];
    const sx = v.ox + p[0] * v.scale, sy = v.oy - p[1] * v.scale;
    const x = num(veh.x), y = num(veh.y);
    if (x !== null && y !== null) {
      ctx.globalAlpha = 0.6;
      ctx.lineWidth = 1;
      ctx.beginPath();
      ctx.moveTo(v.ox + x * v.scale, v.oy - y * v.scale);
      ctx.lineTo(sx, sy);
      ctx.stroke();
    }
    ctx.globalAlpha = 1;
    ctx.lineWidth = 2;
    ctx.fillStyle = "#ffffff";
    ctx.beginPath();
    ctx.arc(sx, sy, 5, 0, 2 * Math.PI);
    ctx.fill();
    ctx.stroke();
    ctx.fillStyle = colour;
    ctx.beginPath();
    ctx.arc(sx, sy, 2, 0, 2 * Math.PI);
    ctx.fill();
    ctx.lineWidth = 1;
  }

  function drawTrails(f) {
    ctx.lineWidth = 1;
    ctx.lineJoin = "miter";
    ctx.globalAlpha = 0.55;         // lighter than the marker, same colour
    for (const veh of arr(f.vehicles)) {
      if (!obj(veh)) continue;
      const trail = arr(veh.trail);
      if (trail.length < 2) continue;
      ctx.strokeStyle = colourOf(veh.sysid);
      ctx.beginPath();
      // The trail ends at the vehicle, so the line reaches the marker.
      if (tracePolyline(trail) && num(veh.x) !== null && num(veh.y) !== null) {
        ctx.lineTo(S.view.ox + veh.x * S.view.scale, S.view.oy - veh.y * S.view.scale);
      }
      ctx.stroke();
    }
    ctx.globalAlpha = 1;
  }

  function drawDetections(f) {
    const v = S.view;
    const d = 3;
    // Faint and small: most of a scan is clutter, and should read as such.
    ctx.globalAlpha = 0.5;
    ctx.strokeStyle = "#7a7f87";
    ctx.lineWidth = 1;
    ctx.beginPath();
    for (const p of arr(f.detections)) {
      if (!pt(p)) continue;
      const sx = v.ox + p[0] * v.scale, sy = v.oy - p[1] * v.scale;
      ctx.moveTo(sx - d, sy - d); ctx.lineTo(sx + d, sy + d);
      ctx.moveTo(sx - d, sy + d); ctx.lineTo(sx + d, sy - d);
    }
    ctx.stroke();
    ctx.globalAlpha = 1;
  }

  // The 2-sigma ellipse of cov = [pxx, pxy, pyy] (m^2), as screen-space parameters, or null.
  function ellipseOf(x, y, cov) {
    const c = arr(cov);
    const a = num(c[0]), b = num(c[1]), d = num(c[2]);
    if (a === null || b === null || d === null) return null;
    const mean = (a + d) / 2;
    const diff = Math.sqrt(((a - d) / 2) ** 2 + b * b);
    const l1 = Math.max(0, mean + diff), l2 = Math.max(0, mean - diff);
    let rx = 2 * Math.sqrt(l1), ry = 2 * Math.sqrt(l2);
    // A huge ellipse says "anywhere" and would only hide the map: cap it, and mark it.
    const capped = rx > S.ellipseCapM;
    rx = Math.min(rx, S.ellipseCapM);
    ry = Math.min(ry, S.ellipseCapM);
    const theta = 0.5 * Math.atan2(2 * b, a - d);   // major axis, anticlockwise from east
    const v = S.view;
    return {
      sx: v.ox + x * v.scale, sy: v.oy - y * v.scale,
      rx: Math.max(1, rx * v.scale), ry: Math.max(1, ry * v.scale),
      rot: -theta,                                  // canvas angles run clockwise
      capped,
    };
  }

  // A short velocity vector: where the track will be in a few seconds, capped on screen.
  function addVelocity(path, sx, sy, vx, vy, maxPx) {
    const s = S.view.scale * VELOCITY_LOOKAHEAD_S;
    let dx = vx * s, dy = -vy * s;
    const len = Math.hypot(dx, dy);
    if (len < 1) return;
    if (len > maxPx) { dx *= maxPx / len; dy *= maxPx / len; }
    path.moveTo(sx, sy);
    path.lineTo(sx + dx, sy + dy);
  }

  // Tracks of one kind, batched into a few paths: ellipses, capped ellipses, vectors, markers.
  function drawTrackSet(tracks, style) {
    const v = S.view;
    const normal = new Path2D(), capped = new Path2D(), vectors = new Path2D(), marks = new Path2D();
    const labels = [];
    for (const tr of tracks) {
      if (!obj(tr)) continue;
      const x = num(tr.x), y = num(tr.y);
      if (x === null || y === null) continue;
      const sx = v.ox + x * v.scale, sy = v.oy - y * v.scale;
      const e = ellipseOf(x, y, tr.cov);
      if (e) {
        const p = e.capped ? capped : normal;
        p.moveTo(e.sx + e.rx * Math.cos(e.rot), e.sy + e.rx * Math.sin(e.rot));
        p.ellipse(e.sx, e.sy, e.rx, e.ry, e.rot, 0, 2 * Math.PI);
      }
      const vx = num(tr.vx), vy = num(tr.vy);
      if (vx !== null && vy !== null) addVelocity(vectors, sx, sy, vx, vy, style.vectorPx);
      const r = style.markR;
      if (style.shape === "circle") {
        marks.moveTo(sx + r, sy);
        marks.arc(sx, sy, r, 0, 2 * Math.PI);
      } else {
        marks.rect(sx - r, sy - r, 2 * r, 2 * r);
      }
      if (style.labels) labels.push([trackLabel(tr), sx, sy]);
    }
    ctx.strokeStyle = style.colour;
    ctx.fillStyle = style.colour;
    // Ellipses.
    ctx.lineWidth = 1;
    ctx.setLineDash(style.dash);
    ctx.globalAlpha = style.ellipseAlpha;
    if (style.fillAlpha > 0) {
      ctx.globalAlpha = style.fillAlpha;
      ctx.fill(normal);
      ctx.globalAlpha = style.ellipseAlpha;
    }
    ctx.stroke(normal);
    // Capped ellipses: dotted and fainter, "somewhere around here".
    ctx.globalAlpha = style.ellipseAlpha * 0.5;
    ctx.setLineDash([2, 4]);
    ctx.stroke(capped);
    ctx.setLineDash([]);
    // Velocity vectors and markers.
    ctx.globalAlpha = style.vectorAlpha;
    ctx.lineWidth = 1;
    ctx.stroke(vectors);
    ctx.globalAlpha = 1;
    ctx.fill(marks);
    ctx.strokeStyle = "#ffffff";
    ctx.lineWidth = 1;
    ctx.stroke(marks);
    if (labels.length) {
      ctx.font = "600 11px " + FONT;
      ctx.textBaseline = "middle";
      ctx.textAlign = "left";
      for (const [text, sx, sy] of labels) haloText(text, sx + style.markR + 3, sy - 6, style.colour);
    }
  }

  function drawTargetTracks(f) {
    drawTrackSet(arr(f.targets), {
      colour: COLOUR_TARGET, markR: 3.5, shape: "circle", dash: [],
      ellipseAlpha: 0.75, fillAlpha: 0.05, labels: true, vectorPx: VELOCITY_MAX_PX, vectorAlpha: 0.85,
    });
  }

  function drawAgentTracks(f) {
    drawTrackSet(arr(f.agent_tracks), {
      colour: COLOUR_AGENT_TRACK, markR: 2.2, shape: "square", dash: [4, 3],
      ellipseAlpha: 0.6, fillAlpha: 0, labels: false, vectorPx: 25, vectorAlpha: 0.5,
    });
  }

  function drawTruth(truth) {
    const v = S.view;
    ctx.lineWidth = 1.6;
    for (const a of arr(truth.agents)) {
      if (!obj(a)) continue;
      const x = num(a.x), y = num(a.y);
      if (x === null || y === null) continue;
      ctx.strokeStyle = colourOf(a.sysid);
      ctx.globalAlpha = a.alive === false ? 0.35 : 0.9;
      ctx.setLineDash(a.alive === false ? [2, 2] : []);
      ctx.beginPath();
      ctx.arc(v.ox + x * v.scale, v.oy - y * v.scale, 8, 0, 2 * Math.PI);
      ctx.stroke();
    }
    ctx.setLineDash([]);
    ctx.strokeStyle = "#000000";
    for (const t of arr(truth.targets)) {
      if (!obj(t)) continue;
      const x = num(t.x), y = num(t.y);
      if (x === null || y === null) continue;
      const sx = v.ox + x * v.scale, sy = v.oy - y * v.scale, r = 6;
      ctx.globalAlpha = t.alive === false ? 0.35 : 1;
      ctx.beginPath();
      ctx.moveTo(sx, sy - r); ctx.lineTo(sx + r, sy); ctx.lineTo(sx, sy + r); ctx.lineTo(sx - r, sy);
      ctx.closePath();
      ctx.stroke();
    }
    ctx.globalAlpha = 1;
  }

  function vehicleLabel(veh) {
    let s = "v" + str(veh.sysid);
    if (typeof veh.state === "string" && veh.state !== "flying") s += " " + veh.state;
    if (veh.link === "stale" || veh.link === "lost") s += " (" + veh.link + ")";
    return s;
  }

  function drawVehicles(f) {
    const v = S.view;
    const labels = [];
    for (const veh of arr(f.vehicles)) {
      if (!obj(veh)) continue;
      const x = num(veh.x), y = num(veh.y);
      if (x === null || y === null) continue;
      const sx = v.ox + x * v.scale, sy = v.oy - y * v.scale;
      const lost = veh.link === "lost", stale = veh.link === "stale";
      const colour = lost ? COLOUR_LOST : colourOf(veh.sysid);
      const hollow = typeof veh.state === "string" && veh.state !== "flying";
      if (S.hoverSysid !== null && veh.sysid === S.hoverSysid) {
        ctx.fillStyle = "rgba(255, 214, 0, 0.55)";
        ctx.beginPath();
        ctx.arc(sx, sy, 16, 0, 2 * Math.PI);
        ctx.fill();
      }
      ctx.beginPath();
      traceAircraft(sx, sy, num(veh.heading_deg));
      if (stale) {
        ctx.strokeStyle = COLOUR_STALE;       // an amber rim under the marker's own outline
        ctx.lineWidth = 5;
        ctx.stroke();
      }
      ctx.fillStyle = hollow ? "#ffffff" : colour;
      ctx.fill();
      ctx.strokeStyle = hollow ? colour : "#ffffff";
      ctx.lineWidth = hollow ? 2 : 1;
      ctx.stroke();
      const labelColour = lost ? COLOUR_LOST : stale ? COLOUR_STALE : "#1b2129";
      labels.push([vehicleLabel(veh), sx + 10, sy + 9, labelColour]);
    }
    // Labels last, above every marker.
    ctx.font = "600 11px " + FONT;
    ctx.textBaseline = "middle";
    ctx.textAlign = "left";
    for (const [text, lx, ly, c] of labels) haloText(text, lx, ly, c);
  }

  // An aircraft-like arrowhead pointing along heading (deg clockwise from north),
  // or a circle when the heading is unknown.
  function traceAircraft(sx, sy, headingDeg) {
    if (headingDeg === null) {
      ctx.arc(sx, sy, 5.5, 0, 2 * Math.PI);
      return;
    }
    const h = headingDeg * Math.PI / 180;
    const fx = Math.sin(h), fy = -Math.cos(h);   // forward, screen coordinates
    const rx = -fy, ry = fx;                      // to the right of forward
    const L = 10, W = 7;
    ctx.moveTo(sx + fx * L, sy + fy * L);                                    // nose
    ctx.lineTo(sx - fx * L * 0.7 + rx * W, sy - fy * L * 0.7 + ry * W);     // right wing tip
    ctx.lineTo(sx - fx * L * 0.3, sy - fy * L * 0.3);                        // tail notch
    ctx.lineTo(sx - fx * L * 0.7 - rx * W, sy - fy * L * 0.7 - ry * W);     // left wing tip
    ctx.closePath();
  }

  function haloText(text, x, y, colour) {
    ctx.lineJoin = "round";
    ctx.lineWidth = 3;
    ctx.strokeStyle = "rgba(255, 255, 255, 0.9)";
    ctx.strokeText(text, x, y);
    ctx.fillStyle = colour;
    ctx.fillText(text, x, y);
  }

  // A world rectangle [x0, y0, x1, y1] as a screen path (x0 < x1, y0 < y1).
  function traceBox(r) {
    const [sx0, sy0] = toScreen(r[0], r[3]);        // north-west corner: the screen's top left
    const [sx1, sy1] = toScreen(r[2], r[1]);
    ctx.rect(sx0, sy0, sx1 - sx0, sy1 - sy0);
  }

  // The box being drawn or confirmed (dashed red on a translucent fill, with its size),
  // and the last one sent, faint, until the static that carries it as obstacles arrives.
  function drawNofly() {
    const sent = S.noflySent ? S.noflySent.rect : null;
    ctx.strokeStyle = COLOUR_NOFLY;
    if (sent) {
      ctx.globalAlpha = 0.5;
      ctx.lineWidth = 1.5;
      ctx.setLineDash([3, 4]);
      ctx.beginPath();
      traceBox(sent);
      ctx.stroke();
    }
    const r = S.nofly.mode ? S.nofly.rect : null;
    if (r) {
      ctx.beginPath();
      traceBox(r);
      ctx.globalAlpha = 0.14;
      ctx.fillStyle = COLOUR_NOFLY;
      ctx.fill();
      ctx.globalAlpha = 1;
      ctx.lineWidth = 2;
      ctx.setLineDash([6, 4]);
      ctx.stroke();
      const [sx, sy] = toScreen(r[0], r[3]);
      ctx.font = "600 11px " + FONT;
      ctx.textAlign = "left";
      ctx.textBaseline = "bottom";
      haloText(sizeText(r), sx + 2, sy - 3, COLOUR_NOFLY);
    }
    ctx.globalAlpha = 1;
    ctx.setLineDash([]);
    ctx.lineWidth = 1;
  }

  // The largest 1, 2 or 5 times a power of ten not longer than maxM.
  function niceLength(maxM) {
    const p = Math.pow(10, Math.floor(Math.log10(maxM)));
    for (const m of [5, 2, 1]) if (m * p <= maxM) return m * p;
    return p;
  }

  function drawScaleBar() {
    const scale = S.view.scale;
    if (!(scale > 0)) return;
    const m = niceLength(150 / scale);
    const px = m * scale;
    const label = m >= 1000 ? (m / 1000) + " km" : (m >= 1 ? m + " m" : m.toPrecision(1) + " m");
    const x = 14, y = S.cssH - 18;
    ctx.globalAlpha = 0.85;
    ctx.fillStyle = "#ffffff";
    ctx.fillRect(x - 6, y - 20, px + 12, 28);
    ctx.globalAlpha = 1;
    ctx.strokeStyle = "#1b2129";
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.moveTo(x, y - 5); ctx.lineTo(x, y); ctx.lineTo(x + px, y); ctx.lineTo(x + px, y - 5);
    ctx.stroke();
    ctx.fillStyle = "#1b2129";
    ctx.font = "12px " + FONT;
    ctx.textAlign = "center";
    ctx.textBaseline = "bottom";
    ctx.fillText(label, x + px / 2, y - 4);
  }

  // The map is north-up: the arrow always points up the screen.
  function drawNorthArrow() {
    const x = 26, y = 18;
    ctx.globalAlpha = 0.85;
    ctx.fillStyle = "#ffffff";
    ctx.beginPath();
    ctx.arc(x, y + 14, 16, 0, 2 * Math.PI);
    ctx.fill();
    ctx.globalAlpha = 1;
    ctx.fillStyle = "#1b2129";
    ctx.beginPath();
    ctx.moveTo(x, y + 2); ctx.lineTo(x + 6, y + 22); ctx.lineTo(x, y + 17); ctx.lineTo(x - 6, y + 22);
    ctx.closePath();
    ctx.fill();
    ctx.font = "600 10px " + FONT;
    ctx.textAlign = "center";
    ctx.textBaseline = "top";
    ctx.fillText("N", x, y + 22);
  }

  function drawCentreText(text) {
    ctx.font = "14px " + FONT;
    ctx.fillStyle = "#68717d";
    ctx.textAlign = "center";
    ctx.textBaseline = "middle";
    ctx.fillText(text, S.cssW / 2, S.cssH / 2);
  }

  // ---------------------------------------------------------------- header and replay bar

  function updateStaticUi() {
    const s = obj(S.staticMsg) || {};
    const mode = modeOf();
    $("name").textContent = str(s.name);
    const badge = $("mode");
    badge.textContent = mode ? mode.toUpperCase() : "\u2014";
    badge.className = "badge modebadge" + (mode ? " modebadge-" + mode : "");
    document.title = "Swarm GCS " + (mode ? mode : "view") + (s.name ? " \u2014 " + str(s.name) : "");
    const bar = $("replay-bar");
    bar.hidden = mode !== "replay";
    const rp = obj(s.replay);
    const slider = $("slider");
    const t0 = rp ? num(rp.t0) : null, t1 = rp ? num(rp.t1) : null;
    slider.min = String(t0 === null ? 0 : t0);
    slider.max = String(t1 === null ? (t0 === null ? 1 : t0 + 1) : t1);
    // The map area may change size when the replay bar appears or goes.
    S.needResize = true;
  }

  function updateConn() {
    const el = $("conn");
    const note = $("map-note");
    if (S.connected) {
      el.textContent = "connected";
      el.className = "badge conn conn-up";
      note.hidden = true;
      return;
    }
    const wait = Math.max(0, (S.reconnectAt - performance.now()) / 1000);
    el.textContent = S.everConnected || S.reconnectTimer !== null ? "reconnecting" : "connecting";
    el.className = "badge conn conn-down";
    el.title = S.reconnectTimer !== null ? "next attempt in " + wait.toFixed(1) + " s" : "";
    note.textContent = S.everConnected ? "connection lost \u2014 reconnecting\u2026" : "connecting\u2026";
    note.hidden = !S.everConnected && S.reconnectTimer === null;
  }

  function updateHeader(f) {
    $("clock").textContent = fmtClock(f.t);
    $("rate").textContent = fmtRate(f.rate);
    $("frames").textContent = String(S.frames);
    // The truth checkbox only means something when the frame carries truth.
    const hasTruth = !!obj(f.truth);
    const truthBox = $("layer-truth");
    if (truthBox.disabled === hasTruth) {
      truthBox.disabled = !hasTruth;
      truthBox.parentElement.classList.toggle("disabled", !hasTruth);
      truthBox.parentElement.title = hasTruth ? "the simulator's truth" : "no truth in this run";
    }
  }

  function updateReplay(f) {
    if (modeOf() !== "replay") return;
    const rp = obj(f.replay);
    if (!rp) return;
    const now = performance.now();
    const playing = rp.playing === true;
    const play = $("play");
    const want = playing ? "Pause" : "Play";
    if (play.textContent !== want) play.textContent = want;
    play.dataset.playing = playing ? "1" : "0";
    const t = num(rp.t);
    const slider = $("slider");
    if (t !== null && now > S.sliderHoldUntil && document.activeElement !== slider) {
      slider.value = String(t);
    }
    const speed = num(rp.speed);
    const sel = $("speed");
    if (speed !== null && now > S.speedHoldUntil && document.activeElement !== sel) {
      const val = String(speed);
      if (![...sel.options].some((o) => o.value === val)) {
        sel.appendChild(new Option("x" + val, val));   // a speed the server chose itself
      }
      sel.value = val;
    }
    const s = obj(S.staticMsg);
    const span = s ? obj(s.replay) : null;
    $("replay-time").textContent = fmtClock(t) + " / " + fmtClock(span ? span.t1 : null);
  }

  // The replay time to send with play/pause/speed: just after a seek the frames still
  // show the old time, so the slider's value is the better answer then.
  function replayT() {
    if (performance.now() < S.sliderHoldUntil) {
      const v = parseFloat($("slider").value);
      if (Number.isFinite(v)) return v;
    }
    const f = obj(S.lastFrame);
    const rp = f ? obj(f.replay) : null;
    return rp ? num(rp.t) : null;
  }

  function sendReplay(op, t, speed) {
    const msg = { type: "replay", op };
    if (num(t) !== null) msg.t = t;
    if (num(speed) !== null) msg.speed = speed;
    return send(msg);
  }

  function currentSpeed() {
    const v = parseFloat($("speed").value);
    return Number.isFinite(v) ? v : null;
  }

  function setupReplayControls() {
    $("play").addEventListener("click", () => {
      const op = $("play").dataset.playing === "1" ? "pause" : "play";
      sendReplay(op, replayT(), currentSpeed());
    });
    $("speed").addEventListener("change", () => {
      S.speedHoldUntil = performance.now() + UI_HOLD_MS * 2;
      sendReplay("speed", replayT(), currentSpeed());
    });
    const slider = $("slider");
    const seekNow = () => {
      S.seekTimer = null;
      S.lastSeekSent = performance.now();
      sendReplay("seek", parseFloat(slider.value), currentSpeed());
    };
    slider.addEventListener("input", () => {
      S.sliderHoldUntil = performance.now() + UI_HOLD_MS;
      // Throttled while dragging, with a trailing send so the last position always goes.
      const wait = SEEK_THROTTLE_MS - (performance.now() - S.lastSeekSent);
      if (wait <= 0) seekNow();
      else if (S.seekTimer === null) S.seekTimer = setTimeout(seekNow, wait);
      $("replay-time").textContent = fmtClock(parseFloat(slider.value)) + " (seek)";
    });
    slider.addEventListener("change", () => {
      S.sliderHoldUntil = performance.now() + UI_HOLD_MS;
      if (S.seekTimer !== null) { clearTimeout(S.seekTimer); S.seekTimer = null; }
      seekNow();
      slider.blur();                       // let frames drive the slider again
    });
  }

  // ---------------------------------------------------------------- layers

  function setupLayers() {
    for (const name of LAYERS) {
      const box = $("layer-" + name);
      S.layers[name] = box.checked;
      box.addEventListener("change", () => {
        S.layers[name] = box.checked;
        S.dirty = true;
      });
    }
  }

  // ---------------------------------------------------------------- vehicle table

  const COLS = ["id", "mode", "armed", "alt", "speed", "battery", "link", "state",
                "target", "item", "text", "actions"];
  const NUM_COLS = new Set(["alt", "speed", "battery", "target", "item"]);

  function makeRow(sysid) {
    const tr = document.createElement("tr");
    tr.dataset.sysid = String(sysid);
    const cells = {};
    for (const key of COLS) {
      const td = document.createElement("td");
      td.className = key + (NUM_COLS.has(key) ? " num" : "");
      tr.appendChild(td);
      cells[key] = td;
    }
    const swatch = document.createElement("span");
    swatch.className = "swatch";
    const label = document.createElement("span");
    label.className = "sysid";
    label.textContent = "v" + sysid;
    cells.id.append(swatch, label);
    const buttons = [];
    for (const [action, text] of [["hold", "Hold"], ["resume", "Resume"], ["rtl", "RTL"]]) {
      const b = document.createElement("button");
      b.type = "button";
      b.className = "cmd";
      b.dataset.action = action;
      b.textContent = text;
      buttons.push(b);
      cells.actions.appendChild(b);
    }
    const status = document.createElement("span");
    status.className = "cmdstate";
    cells.actions.appendChild(status);
    const row = { sysid, tr, cells, swatch, buttons, status, cache: {} };
    applyCommandUi(row);
    return row;
  }

  // Write a cell only when its content changed: the table is updated at the frame rate.
  function setCell(row, key, text, cls, title) {
    const k = text + "\u0000" + (cls || "") + "\u0000" + (title || "");
    if (row.cache[key] === k) return;
    row.cache[key] = k;
    const td = row.cells[key];
    td.textContent = text;
    td.className = key + (NUM_COLS.has(key) ? " num" : "") + (cls ? " " + cls : "");
    td.title = title || "";
  }

  function fillRow(row, veh) {
    const d = obj(veh) || {};
    const colour = colourOf(row.sysid);
    if (row.cache.colour !== colour) {
      row.cache.colour = colour;
      row.swatch.style.background = colour;
    }
    const link = typeof d.link === "string" ? d.link : null;
    const rowCls = link === "lost" ? "row-lost" : link === "stale" ? "row-stale" : "";
    if (row.cache.rowCls !== rowCls) { row.cache.rowCls = rowCls; row.tr.className = rowCls; }

    setCell(row, "mode", d.mode === null || d.mode === undefined ? "\u2014" : str(d.mode),
      d.mode ? "" : "unknown");
    setCell(row, "armed", d.armed === true ? "yes" : d.armed === false ? "no" : "\u2014",
      d.armed === true ? "" : "unknown");
    setCell(row, "alt", fmt(d.alt, 0), "", "altitude (m)");
    setCell(row, "speed", fmt(d.speed, 1), "", "speed (m/s)");
    const bat = num(d.battery);
    const batCls = bat === null ? "unknown" : bat < 15 ? "bat-crit" : bat < 30 ? "bat-low" : "";
    const volts = num(d.voltage);
    setCell(row, "battery", bat === null ? "\u2014" : bat.toFixed(0) + "%", batCls,
      volts === null ? "" : volts.toFixed(2) + " V");
    const age = num(d.age_s);
    const fix = num(d.gps_fix);
    const linkTitle = (age === null ? "never heard" : "last heard " + age.toFixed(1) + " s ago") +
      (fix === null ? "" : ", GPS fix " + fix);
    setCell(row, "link", link || "\u2014", link ? "link-" + link : "unknown", linkTitle);
    const state = typeof d.state === "string" ? d.state : null;
    setCell(row, "state", state || "\u2014",
      state === null ? "unknown" : state === "flying" ? "state-flying" : "state-other", str(d.why));
    setCell(row, "target", d.target === null || d.target === undefined ? "\u2014" : "T" + str(d.target));
    const m = obj(d.mission);
    const cur = m ? num(m.current) : null;
    const nwp = m ? arr(m.waypoints).length : 0;
    setCell(row, "item", cur === null ? "\u2014" : cur + "/" + Math.max(0, nwp - 1), "",
      m ? "plan " + str(m.plan === null || m.plan === undefined ? "?" : m.plan) +
          ", target " + (m.target === null || m.target === undefined ? "?" : "T" + str(m.target)) : "");
    const text = str(d.text);
    setCell(row, "text", text, "", text);
    const rc = S.rowCmd.get(row.sysid);
    const rk = rc ? rc.text + "|" + rc.cls + "|" + rc.title : "";
    if (row.cache.cmd !== rk) {
      row.cache.cmd = rk;
      row.status.textContent = rc ? rc.text : "";
      row.status.className = "cmdstate" + (rc ? " " + rc.cls : "");
      row.status.title = rc ? rc.title : "";
      // The button of the last command carries its state too: which action it was.
      for (const b of row.buttons) {
        b.classList.remove("last-pending", "last-ok", "last-error");
        if (rc && b.dataset.action === rc.action) b.classList.add("last-" + rc.cls.slice(3));
      }
      row.tr.dataset.cmdState = rc ? rc.cls.slice(3) : "";
    }
  }

  function updateTable(f) {
    // Rows for every vehicle the static message lists and every one a frame carries.
    const bySysid = new Map();
    for (const veh of arr(f.vehicles)) {
      if (obj(veh) && num(veh.sysid) !== null) bySysid.set(veh.sysid, veh);
    }
    const ids = new Set(bySysid.keys());
    for (const sid of S.colours.keys()) ids.add(sid);
    const order = [...ids].sort((a, b) => a - b);
    const key = order.join(",");
    const tbody = $("vehicles");
    if (key !== S.rowOrderKey) {
      S.rowOrderKey = key;
      for (const [sid, row] of S.rows) {
        if (!ids.has(sid)) { row.tr.remove(); S.rows.delete(sid); }
      }
      for (const sid of order) {
        let row = S.rows.get(sid);
        if (!row) { row = makeRow(sid); S.rows.set(sid, row); }
        tbody.appendChild(row.tr);        // appendChild moves an existing row: the order is by sysid
      }
      $("vehicle-count").textContent = "(" + order.length + ")";
    }
    for (const sid of order) fillRow(S.rows.get(sid), bySysid.get(sid));
  }

  function setupTableInput() {
    const tbody = $("vehicles");
    tbody.addEventListener("click", (ev) => {
      const b = ev.target.closest("button.cmd");
      if (!b || b.disabled) return;
      const tr = b.closest("tr");
      const sid = Number(tr && tr.dataset.sysid);
      if (Number.isFinite(sid)) sendCommand(b.dataset.action, [sid]);
    });
    // Hovering a row rings its vehicle on the map: one of fifty is easy to lose.
    tbody.addEventListener("mouseover", (ev) => {
      const tr = ev.target.closest("tr");
      const sid = tr ? Number(tr.dataset.sysid) : null;
      if (sid !== S.hoverSysid) { S.hoverSysid = sid; S.dirty = true; }
    });
    tbody.addEventListener("mouseleave", () => { S.hoverSysid = null; S.dirty = true; });
    for (const id of ["all-hold", "all-resume", "all-rtl"]) {
      const b = $(id);
      b.addEventListener("click", () => { if (!b.disabled) sendCommand(b.dataset.action, "all"); });
    }
  }

  // ---------------------------------------------------------------- commands

  function applyCommandUi(row) {
    const reason = commandBlockReason();
    for (const b of row.buttons) {
      b.disabled = reason !== "";
      b.title = reason || b.dataset.action + " v" + row.sysid;
    }
  }

  function updateCommandUi() {
    const reason = commandBlockReason();
    const key = reason;
    if (key === S.cmdUiKey) return;
    S.cmdUiKey = key;
    const titles = { hold: "loiter where they are", resume: "back to their missions (AUTO)",
                     rtl: "return to launch" };
    for (const id of ["all-hold", "all-resume", "all-rtl"]) {
      const b = $(id);
      b.disabled = reason !== "";
      b.title = reason || "all vehicles: " + titles[b.dataset.action];
    }
    for (const row of S.rows.values()) applyCommandUi(row);
    updateNoflyUi();
    const note = $("cmd-note");
    // Say why once in the panel too: a disabled button's tooltip is easy to miss.
    const showNote = reason !== "" && !!S.staticMsg;
    note.hidden = !showNote;
    note.textContent = showNote ? "Commands off: " + reason : "";
  }

  function rememberCommand(e) {
    S.cmds.set(e.id, e);
    while (S.cmds.size > MAX_LOCAL_COMMANDS) S.cmds.delete(S.cmds.keys().next().value);
  }

  function sendCommand(action, sysids) {
    return issueCommand(action, { sysids });
  }

  // Send one command (fields: what the action needs, sysids or rect) and log it as
  // pending; returns its id, or null when commands are off.
  function issueCommand(action, fields) {
    if (commandBlockReason() !== "") return null;
    S.cmdSeq += 1;
    const id = "c" + S.cmdSeq;
    const e = { id, action, sysids: fields.sysids === undefined ? null : fields.sysids,
                rect: fields.rect || null, state: "pending", sent: Date.now() / 1000, results: null, error: "" };
    rememberCommand(e);
    if (!send(Object.assign({ type: "command", id, action }, fields, { token: S.token }))) {
      e.state = "error";
      e.error = "not connected";
    }
    markRows(e);
    S.domDirty = true;
    return id;
  }

  // The sysids a command's result belongs to, as table keys.
  function commandSysids(e) {
    const out = new Set();
    const list = Array.isArray(e.ackSysids) ? e.ackSysids : Array.isArray(e.sysids) ? e.sysids : null;
    if (list) for (const s of list) if (num(s) !== null) out.add(s);
    if (e.sysids === "all" || e.ackSysids === "all") for (const s of S.rows.keys()) out.add(s);
    if (e.results) for (const k of Object.keys(e.results)) if (Number.isFinite(Number(k))) out.add(Number(k));
    return out;
  }

  // One command's state on each of its rows: pending, ok, or the error.
  function markRows(e) {
    // A no-fly box is no vehicle's command: its row state would hide their last real one
    // (the log says whom it replans).
    if (e.action === "obstacle") return;
    for (const sid of commandSysids(e)) {
      let text, cls, title;
      if (e.state === "pending") {
        text = "\u2026"; cls = "st-pending"; title = e.action + " sent (" + e.id + "), waiting for the ack";
      } else if (e.state === "unknown") {
        text = "?"; cls = "st-unknown"; title = e.action + " (" + e.id + "): " + e.error;
      } else {
        const r = e.results ? e.results[String(sid)] : undefined;
        const res = r !== undefined && r !== null ? str(r) : e.state === "ok" ? "ok" : (e.error || e.state);
        const good = res === "ok";
        text = good ? "ok" : "\u2717";      // the error itself is in the tooltip and the log
        cls = good ? "st-ok" : "st-error";
        title = e.action + " (" + e.id + "): " + res;
      }
      S.rowCmd.set(sid, { action: e.action, text, cls, title });
    }
  }

  // Commands still pending when the connection drops will never be acked on this socket.
  function abandonPendingCommands() {
    for (const e of S.cmds.values()) {
      if (e.state === "pending") {
        e.state = "unknown";
        e.error = "no ack: connection lost";
        markRows(e);
      }
    }
    S.domDirty = true;
  }

  function sysidsText(s) {
    if (s === "all") return "all";
    const a = arr(s);
    return a.length ? a.map((x) => "v" + str(x)).join(",") : "\u2014";
  }

  function resultsText(results) {
    const r = obj(results);
    if (!r) return "";
    return Object.keys(r).map((k) => "v" + k + " " + str(r[k])).join(", ");
  }

  // Whether the server's record r is this page's command e. Ids restart at c1 on every
  // page load (and every page has its own), so the id alone is not enough: the action,
  // the vehicles and the time must agree too.
  function sameCommand(e, r) {
    if (e.action !== str(r.action)) return false;
    const wall = num(r.wall);
    if (wall !== null && wall < e.sent - 2) return false;    // recorded before we sent it
    if (Array.isArray(e.sysids) && Array.isArray(r.sysids)) {
      const a = e.sysids.slice().sort().join(","), b = r.sysids.slice().sort().join(",");
      if (a !== b) return false;
    }
    // An obstacle's sysids are whom it replanned, known only after: its box must agree.
    const rr = noflyRect(r.rect);
    if (e.rect && rr && rr.join(",") !== e.rect.join(",")) return false;
    return true;
  }

  // Pair the server's records with this page's commands: each of ours claims its newest
  // matching record (records come newest last). Returns local id -> record index.
  function claimRecords(recs) {
    const claimed = new Map();
    for (let i = recs.length - 1; i >= 0; i--) {
      const mine = S.cmds.get(str(recs[i].id));
      if (mine && !claimed.has(mine.id) && sameCommand(mine, recs[i])) claimed.set(mine.id, i);
    }
    return claimed;
  }

  function allResultsOk(results) {
    const r = obj(results);
    return !r || Object.values(r).every((x) => x === "ok");
  }

  // An obstacle's results are counts and sysids, not one answer per vehicle: it did
  // something when it blocked a cell (the server says ok on the same rule).
  function resultsOk(action, results) {
    if (action !== "obstacle") return allResultsOk(results);
    const r = obj(results);
    return !!r && num(r.cells) !== null && r.cells > 0;
  }

  // "12 cells, replanning v3" (and who is inside it already), or "" without results.
  function obstacleResultsText(results) {
    const r = obj(results);
    if (!r || num(r.cells) === null) return "";
    const ids = (a) => arr(a).map((x) => "v" + str(x)).join(",");
    const touched = arr(r.touched), inside = arr(r.inside);
    return r.cells + (r.cells === 1 ? " cell" : " cells") +
      (touched.length ? ", replanning " + ids(touched) : ", no replan") +
      (inside.length ? ", inside it: " + ids(inside) : "");
  }

  function resultsTextOf(action, results) {
    return action === "obstacle" ? obstacleResultsText(results) : resultsText(results);
  }

  // A log entry's "what": the action and its vehicles, or the box it reported.
  function commandWhat(action, sysids, rect) {
    if (action === "obstacle") return "no-fly " + (rect ? boxText(rect) : "box");
    return action + " " + sysidsText(sysids);
  }

  // A command whose ack was lost (the socket dropped) is settled by the server's record.
  function settleFromRecords(f) {
    const recs = arr(f && f.commands).filter(obj);
    for (const [id, i] of claimRecords(recs)) {
      const e = S.cmds.get(id), r = recs[i];
      if ((e.state === "pending" || e.state === "unknown") && r.state === "done") {
        e.results = obj(r.results);
        e.state = resultsOk(e.action, e.results) ? "ok" : "error";
        e.error = e.state === "ok" ? "" : "failed (from the server's record)";
        markRows(e);
      }
    }
  }

  // The log: this page's commands (state from their acks) and the server's record of
  // commands (others' included), newest first.
  function commandLogItems(f) {
    const items = [];
    const recs = arr(f && f.commands).filter(obj);
    const claimedIdx = new Set(claimRecords(recs).values());
    recs.forEach((r, i) => {
      if (claimedIdx.has(i)) return;          // shown as our own entry below
      const res = obj(r.results);
      const action = str(r.action);
      items.push({
        when: num(r.wall), what: commandWhat(action, r.sysids, noflyRect(r.rect)),
        state: r.state === "done" ? (resultsOk(action, res) ? "ok" : "error") : r.state === "pending" ? "pending" : "error",
        text: r.state === "done" ? (resultsTextOf(action, res) || "done") : str(r.state || "?"),
        src: "server record",
      });
    });
    for (const e of S.cmds.values()) items.push(logItemOfLocal(e));
    items.sort((a, b) => (b.when || 0) - (a.when || 0));
    return items;
  }

  function logItemOfLocal(e) {
    let text;
    if (e.state === "pending") {
      text = "pending";
    } else if (e.state === "ok") {
      text = resultsTextOf(e.action, e.results) || "ok";
    } else {
      const rt = resultsTextOf(e.action, e.results);
      text = (e.error || "failed") + (rt ? " (" + rt + ")" : "");
    }
    return {
      when: e.sent, what: commandWhat(e.action, e.sysids, e.rect),
      state: e.state, text, src: e.id,
    };
  }

  function updateCmdLog(f) {
    const items = commandLogItems(f);
    const key = JSON.stringify(items);
    if (key === S.logKey) return;
    S.logKey = key;
    const ol = $("cmdlog");
    ol.textContent = "";
    if (!items.length) {
      ol.appendChild(liText("empty", "no commands yet"));
      return;
    }
    for (const it of items) {
      const li = document.createElement("li");
      li.dataset.state = it.state;
      li.append(span("when", fmtWall(it.when)), span("what", it.what),
        span("st-" + it.state, it.text), span("src", it.src));
      ol.appendChild(li);
    }
  }

  // ---------------------------------------------------------------- no-fly box

  // [x0, y0, x1, y1] ordered (x0 < x1, y0 < y1) and rounded to 0.1 m, or null. The
  // brain's cells are tens of metres: more digits would claim more than a drag can mean.
  function noflyRect(r) {
    if (!Array.isArray(r) || r.length !== 4) return null;
    const v = r.map(num);
    if (v.some((x) => x === null)) return null;
    const round = (x) => Math.round(x * 10) / 10 + 0;   // + 0: no -0 in the message
    const out = [round(Math.min(v[0], v[2])), round(Math.min(v[1], v[3])),
                 round(Math.max(v[0], v[2])), round(Math.max(v[1], v[3]))];
    return out[0] < out[2] && out[1] < out[3] ? out : null;
  }

  function sizeText(r) {
    return (r[2] - r[0]).toFixed(0) + " x " + (r[3] - r[1]).toFixed(0) + " m";
  }

  // "150 x 200 m at (1375, 900)": the size, and where its centre is.
  function boxText(r) {
    return sizeText(r) + " at (" + ((r[0] + r[2]) / 2).toFixed(0) + ", " + ((r[1] + r[3]) / 2).toFixed(0) + ")";
  }

  function emptyNofly(hint) {
    return { mode: "", start: null, rect: null, hint: hint || "" };
  }

  function enterNofly() {
    if (commandBlockReason() !== "") return;
    S.nofly = emptyNofly();
    S.nofly.mode = "draw";
    updateNoflyUi();
    S.dirty = true;
  }

  function cancelNofly() {
    S.nofly = emptyNofly();
    updateNoflyUi();
    S.dirty = true;
  }

  // A new drag starts a new box, also over one waiting for Send: "not quite, again".
  function noflyDragStart(w) {
    S.nofly.mode = "draw";
    S.nofly.start = w;
    S.nofly.rect = null;
    S.nofly.hint = "";
    updateNoflyUi();
    S.dirty = true;
  }

  function noflyDragMove(w) {
    const a = S.nofly.start;
    if (!a) return;                   // cancelled (Esc) while the button was still down
    S.nofly.rect = [Math.min(a[0], w[0]), Math.min(a[1], w[1]), Math.max(a[0], w[0]), Math.max(a[1], w[1])];
    S.dirty = true;
  }

  // w: where the button came up, or null when the drag was cancelled.
  function noflyDragEnd(w) {
    if (!S.nofly.start) return;
    if (w) noflyDragMove(w);
    S.nofly.start = null;
    const r = w ? noflyRect(S.nofly.rect) : null;
    if (r && r[2] - r[0] >= NOFLY_MIN_M && r[3] - r[1] >= NOFLY_MIN_M) {
      S.nofly.rect = r;
      S.nofly.mode = "confirm";
    } else {
      // A click or a sliver: stay in draw mode and say what is wanted.
      S.nofly.rect = null;
      S.nofly.hint = w ? "Too small: drag a box at least " + NOFLY_MIN_M + " m each way (Esc cancels)" : "";
    }
    updateNoflyUi();
    S.dirty = true;
  }

  function sendNofly() {
    if (S.nofly.mode !== "confirm" || !S.nofly.rect) return;
    if (reportObstacle(S.nofly.rect) === null) return;   // commands off: Send's tooltip says why
    cancelNofly();
  }

  // The obstacle command for a box [x0, y0, x1, y1] (ENU m), through the same path as every
  // other command; returns its id, or null (commands off, or not a box).
  function reportObstacle(rect) {
    const r = noflyRect(rect);
    if (!r) return null;
    const id = issueCommand("obstacle", { rect: r });
    const e = id === null ? null : S.cmds.get(id);
    if (e && e.state === "pending") {
      S.noflySent = { id, rect: r, acked: false, staticSeen: false };
      S.dirty = true;
    }
    return id;
  }

  // The faint outline of the box sent goes when both its ack (ok) and a new static are in:
  // the server may send them in either order, and only the static has the new obstacles.
  function noflyAcked(e) {
    const sent = S.noflySent;
    if (!sent || sent.id !== e.id) return;
    sent.acked = true;
    // Refused, or nothing blocked: no static will come for it.
    if (e.state !== "ok" || sent.staticSeen) S.noflySent = null;
    S.dirty = true;
  }

  function noflyStaticSeen() {
    const sent = S.noflySent;
    if (!sent) return;
    sent.staticSeen = true;
    if (sent.acked) S.noflySent = null;
  }

  function updateNoflyUi() {
    const reason = commandBlockReason();
    // Commands gone (disconnected, no token, a replay) while only drawing: nothing is lost
    // by leaving. A box waiting for Send stays, with Send off until they are back.
    if (reason !== "" && S.nofly.mode === "draw") { S.nofly = emptyNofly(); S.dirty = true; }
    const mode = S.nofly.mode;
    const btn = $("nofly");
    btn.disabled = reason !== "";
    btn.classList.toggle("active", mode !== "");
    btn.setAttribute("aria-pressed", mode ? "true" : "false");
    btn.title = reason ? "No-fly box: " + reason
      : mode ? "drawing a no-fly box: press again or Esc to cancel"
      : "report a no-fly box (an obstacle that appeared): drag it on the map, then confirm";
    canvas.classList.toggle("nofly-draw", mode !== "");
    $("nofly-bar").hidden = mode === "";
    const r = mode === "confirm" ? S.nofly.rect : null;
    const text = $("nofly-text");
    text.textContent = r ? "Report no-fly box " + boxText(r) + "?"
      : S.nofly.hint || "Drag a box on the map to report it as no-fly (Esc cancels)";
    text.title = r ? "E " + r[0] + " to " + r[2] + " m, N " + r[1] + " to " + r[3] + " m" : "";
    const sendBtn = $("nofly-send");
    sendBtn.hidden = !r;
    sendBtn.disabled = reason !== "";
    sendBtn.title = reason || "send it: the brain blocks its cells and replans whoever crosses them";
    document.body.dataset.nofly = mode;
  }

  function setupNofly() {
    $("nofly").addEventListener("click", () => {
      if (S.nofly.mode) cancelNofly();
      else enterNofly();
    });
    $("nofly-send").addEventListener("click", sendNofly);
    $("nofly-cancel").addEventListener("click", cancelNofly);
    document.addEventListener("keydown", (ev) => {
      if (ev.key !== "Escape" || !S.nofly.mode) return;
      ev.preventDefault();
      cancelNofly();
    });
  }

  // ---------------------------------------------------------------- replans

  function updateReplans(f) {
    const list = arr(f.replans).filter(obj).slice().reverse();   // the server sends newest last
    const key = JSON.stringify(list);
    if (key === S.replansKey) return;
    S.replansKey = key;
    const ol = $("replans");
    ol.textContent = "";
    if (!list.length) {
      ol.appendChild(liText("empty", "no replans yet"));
      return;
    }
    for (const r of list) {
      const li = document.createElement("li");
      const ms = num(r.compute_ms);
      const reasons = arr(r.reasons).map(str).filter((x) => x);
      li.append(span("when", "t " + fmt(r.t, 1) + " s"),
        span("what", "plan " + (r.plan === null || r.plan === undefined ? "?" : str(r.plan))),
        span("when", ms === null ? "" : ms.toFixed(1) + " ms"),
        span("reasons", reasons.length ? reasons.join("; ") : "\u2014"));
      const asg = arr(r.assignments).filter(Array.isArray)
        .map((p) => str(p[0]) + "\u2192T" + str(p[1]));
      li.title = asg.length ? "assignments (agent\u2192target): " + asg.join(", ") : "";
      ol.appendChild(li);
    }
  }

  function span(cls, text) {
    const s = document.createElement("span");
    s.className = cls;
    s.textContent = text;
    return s;
  }

  function liText(cls, text) {
    const li = document.createElement("li");
    li.className = cls;
    li.textContent = text;
    return li;
  }

  // ---------------------------------------------------------------- the loop

  function updateDom() {
    S.domDirty = false;
    const f = obj(S.lastFrame) || {};
    updateHeader(f);
    settleFromRecords(f);
    updateTable(f);
    updateCmdLog(f);
    updateReplans(f);
    updateReplay(f);
  }

  let drawErrors = 0;

  function tick(now) {
    S.raf += 1;
    S.fpsCount += 1;
    if (now - S.fpsStart >= 1000) {
      S.fps = S.fpsCount;
      S.fpsCount = 0;
      S.fpsStart = now;
      document.body.dataset.fps = String(S.fps);
      if (!S.connected) updateConn();       // the reconnect countdown in the tooltip
    }
    document.body.dataset.raf = String(S.raf);
    try {
      if (S.needResize || (window.devicePixelRatio || 1) !== S.dpr) resizeCanvas();
      if (S.domDirty) {
        const t0 = performance.now();
        updateDom();
        S.domMs = performance.now() - t0;
      }
      if (S.dirty) {
        S.dirty = false;
        const t0 = performance.now();
        draw();
        S.drawMs = performance.now() - t0;   // for profiling from the console
      }
    } catch (e) {
      // Never let one bad frame stop the loop; say so a few times, not sixty a second.
      if (drawErrors++ < 5) console.error("view: update failed", e);
    }
    requestAnimationFrame(tick);
  }

  function init() {
    canvas = $("map");
    ctx = canvas.getContext("2d");
    S.token = readToken();
    setupLayers();
    setupMapInput();
    setupTableInput();
    setupReplayControls();
    setupNofly();
    updateCommandUi();
    updateConn();
    window.addEventListener("hashchange", () => {
      // A token pasted into the fragment takes effect without a reload.
      const t = readToken();
      if (t !== S.token) { S.token = t; sendHello(); }
    });
    window.swarmView = {
      get lastFrame() { return S.lastFrame; },
      get staticMsg() { return S.staticMsg; },
      send,
      sendCommand,
      reportObstacle,
      fit: fitView,
      redraw: draw,                  // a synchronous redraw, for timing from the console
      state: S,
    };
    S.fpsStart = performance.now();
    requestAnimationFrame(tick);
    connect();
  }

  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", init);
  else init();
})();

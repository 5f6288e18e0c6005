// teleadapt play: the page.  It draws what the server's live session sends (one frame per display
// refresh, each acknowledged once drawn: the server sends the newest state only while few are unread),
// sends the hand's position while you drag, and the settings you type.  Everything the page knows is in
// window.state (the browser tests read it there); window.playFormat is how it writes numbers.
"use strict";
(() => {
  const $ = (id) => document.getElementById(id);
  const COLORS = { master: "#2b6cb0", slave: "#dd7a1f", hand: "#2f9e44", contact: "#c0392b", wall: "#5a6472" };
  const WINDOW_S = 10; // seconds of history in the plots
  const norm = (v) => Math.sqrt(v.reduce((a, x) => a + x * x, 0)); // null (not finite) gives NaN: not drawn
  const fmt = (v) => (v === null ? "—" : v.toFixed(3));
  const state = {
    connected: false, hello: null, frame: null, frames: 0, error: null, errors: [], oks: [], full: null,
    rtt_ms: null, views: [], trace: [], // trace: the last 2000 frames' (t, x_m, x_s, contact)
    compiling: null, // the server's progress while it compiles the model (before hello)
    plots: {}, // the axis labels each plot shows: [top, bottom]
  };
  window.state = state;

  // -- numbers: an SI prefix for metres and newtons, scientific notation for other units when large or small
  const PREFIXES = [[1e9, "G"], [1e6, "M"], [1e3, "k"], [1, ""], [1e-3, "m"], [1e-6, "µ"], [1e-9, "n"], [1e-12, "p"]];
  const PREFIXED = ["m", "N"];
  const trim = (text) => { // 3 significant digits without trailing zeros: "1.50" -> "1.5", "1.00e-4" -> "1e-4"
    const [mantissa, exp] = text.split("e");
    const m = mantissa.includes(".") ? mantissa.replace(/0+$/, "").replace(/\.$/, "") : mantissa;
    return exp === undefined ? m : `${m}e${exp}`;
  };
  // v in `unit`, on the scale of `ref` (the axis's largest magnitude, so that both limits share a prefix)
  function si(v, unit = "", ref = null) {
    if (!Number.isFinite(v)) return "—";
    const mag = Math.abs(ref === null || ref === undefined ? v : ref);
    const tail = unit ? ` ${unit}` : "";
    if (mag === 0) return `0${tail}`;
    if (PREFIXED.includes(unit)) {
      const [f, p] = PREFIXES.find(([f]) => mag >= 0.9995 * f) || PREFIXES[PREFIXES.length - 1];
      const x = v / f;
      return `${Math.abs(x) < 5e-4 ? "0" : trim(x.toPrecision(3))} ${p}${unit}`;
    }
    if (mag >= 0.01 && mag < 1e4) return `${trim(v.toPrecision(3))}${tail}`;
    return `${trim(v.toExponential(2))}${tail}`;
  }
  window.playFormat = { si };
  const history = [];
  let views = [];
  let dragging = null;
  let pendingHand = null;

  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  const ws = new WebSocket(`${proto}//${location.host}/ws`);
  const send = (obj) => { if (ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(obj)); };

  ws.onopen = () => { state.connected = true; };
  ws.onclose = (ev) => {
    state.connected = false;
    if (state.full || (state.error && state.error.field === "session")) return; // already said why
    showMessage(ev.reason ? `the server closed this tab's session: ${ev.reason}; reload`
      : "the connection to the server closed: restart teleadapt play and reload", false);
  };
  ws.onmessage = (ev) => {
    const msg = JSON.parse(ev.data);
    if (msg.type === "compiling") onCompiling(msg);
    else if (msg.type === "hello") onHello(msg);
    else if (msg.type === "frame") onFrame(msg);
    else if (msg.type === "error") onError(msg);
    else if (msg.type === "ok") onOk(msg);
    else if (msg.type === "pong") state.rtt_ms = performance.now() - msg.t;
    else if (msg.type === "full") { state.full = msg; showMessage(msg.message, false); }
  };
  setInterval(() => send({ type: "ping", id: state.frames, t: performance.now() }), 500);
  setInterval(() => { if (pendingHand) { send({ type: "hand", x: pendingHand }); pendingHand = null; } }, 16);

  function showMessage(text, info) {
    const el = $("message");
    el.textContent = text || "";
    el.className = info ? "info" : "";
  }

  // -- views: one canvas per pair of task axes ---------------------------------------------------------
  function makeView(axes, labels, center, half) {
    const canvas = document.createElement("canvas");
    canvas.width = axes.length === 1 || labels.length === 2 ? 540 : 400;
    canvas.height = canvas.width;
    canvas.title = `drag: the hand in ${axes.map((a) => labels[a]).join("-")}`;
    $("canvases").appendChild(canvas);
    const scale = canvas.width / (2 * half);
    const view = {
      canvas, axes, scale,
      toCanvas(p) {
        const u = (p[axes[0]] - center[axes[0]]) * scale + canvas.width / 2;
        const v = axes.length > 1 ? canvas.height / 2 - (p[axes[1]] - center[axes[1]]) * scale : canvas.height / 2;
        return [u, v];
      },
      toPage(p) { // client coordinates of a task position (for tests and pointer maths)
        const r = canvas.getBoundingClientRect();
        const [u, v] = this.toCanvas(p);
        return { x: r.left + (u * r.width) / canvas.width, y: r.top + (v * r.height) / canvas.height };
      },
      toTask(clientX, clientY, base) {
        const r = canvas.getBoundingClientRect();
        const u = ((clientX - r.left) * canvas.width) / r.width;
        const v = ((clientY - r.top) * canvas.height) / r.height;
        const x = base.slice();
        x[axes[0]] = center[axes[0]] + (u - canvas.width / 2) / scale;
        if (axes.length > 1) x[axes[1]] = center[axes[1]] + (canvas.height / 2 - v) / scale;
        return x;
      },
    };
    canvas.addEventListener("pointerdown", (ev) => {
      if (!state.frame) return;
      dragging = view;
      canvas.setPointerCapture(ev.pointerId);
      pendingHand = view.toTask(ev.clientX, ev.clientY, state.frame.hand);
    });
    canvas.addEventListener("pointermove", (ev) => {
      if (dragging !== view || !state.frame) return;
      pendingHand = view.toTask(ev.clientX, ev.clientY, pendingHand || state.frame.hand);
    });
    const stop = () => { dragging = null; };
    canvas.addEventListener("pointerup", stop);
    canvas.addEventListener("pointercancel", stop);
    return view;
  }

  function onCompiling(msg) {
    state.compiling = msg;
    const pace = $("pace");
    pace.textContent = "compiling";
    pace.className = "wait";
    showMessage(`compiling the model: ${msg.stage} (step ${msg.step} of ${msg.steps}, ${msg.elapsed_s.toFixed(0)} s)`, true);
  }

  function onHello(msg) {
    state.hello = msg;
    if (state.compiling) { state.compiling = null; showMessage("", true); }
    $("title").textContent = `teleadapt play — ${msg.title}`;
    document.title = `teleadapt play: ${msg.scenario}`;
    const sel = $("controller");
    sel.innerHTML = "";
    for (const c of msg.controllers) {
      const o = document.createElement("option");
      o.value = o.textContent = c;
      sel.appendChild(o);
    }
    const m = msg.task_labels.length;
    const pairs = m === 1 ? [[0]] : m === 2 ? [[0, 1]] : [[0, 1], [0, 2]];
    $("canvases").innerHTML = "";
    views = pairs.map((axes) => makeView(axes, msg.task_labels, msg.view.center, msg.view.half));
    state.views = views;
    for (const [field, [lo, hi]] of Object.entries(msg.limits)) {
      const input = $(field);
      if (input) input.title = `${lo} to ${hi}`;
    }
  }

  function onFrame(f) {
    const first = state.frame === null;
    state.frame = f;
    state.frames += 1;
    if (first) {
      $("controller").value = f.settings.controller;
      for (const k of ["delay_ms", "alpha", "K", "L_k"]) $(k).value = String(f.settings[k]);
    }
    if (history.length && f.t < history[history.length - 1].t) history.length = 0; // reset
    state.trace.push({ t: f.t, xm: f.master.x, xs: f.slave.x, contact: f.contact });
    if (state.trace.length > 2000) state.trace.shift();
    history.push({ t: f.t, e: f.error, fh: norm(f.f_h), fe: norm(f.f_e), thm: f.master.theta_hat_k, ths: f.slave.theta_hat_k });
    while (history.length && history[0].t < f.t - WINDOW_S) history.shift();
    $("sim-time").textContent = f.t.toFixed(2);
    $("rate").textContent = f.rate_hz.toFixed(0);
    $("load").textContent = `${(100 * f.load).toFixed(0)} %`;
    $("rtt").textContent = state.rtt_ms === null ? "—" : state.rtt_ms.toFixed(1);
    const pace = $("pace");
    const of = `${f.rate_hz.toFixed(0)} of ${state.hello.rate_hz} Hz`;
    pace.textContent = f.paused ? "paused" : f.realtime ? "real time"
      : f.rate_hz < state.hello.rate_hz ? `cannot keep pace: ${of}` : `faster than real time: ${of}`;
    pace.className = f.realtime ? "ok" : "bad";
    $("pause").textContent = f.paused ? "resume" : "pause";
    $("status").textContent =
      `controller: ${f.controller}\ndelay: ${f.settings.delay_ms} ms each way\n` +
      `contact: ${f.contact === null ? "no wall" : f.contact ? "closed" : "open"}\n` +
      `θ̂k master: ${f.master.theta_hat_k.map(fmt).join(", ")}\n` +
      `θ̂k slave: ${f.slave.theta_hat_k.map(fmt).join(", ")}`;
    if (f.status === "failed") showMessage(f.failure, false);
    draw(f);
    plots();
    send({ type: "ack", seq: f.seq }); // drawn: the server may send the next one
  }

  function onError(msg) {
    state.error = msg;
    state.errors.push(msg);
    showMessage(`${msg.field}: ${msg.message}`, false);
    const input = $(msg.field);
    if (input && input.tagName === "INPUT") input.classList.add("refused");
  }

  function onOk(msg) {
    state.oks.push(msg);
    const input = $(msg.field);
    if (input && input.tagName === "INPUT") { input.classList.remove("refused"); input.value = String(msg.value); }
    showMessage(msg.field === "reset" ? "reset" : `${msg.field} = ${msg.value}`, true);
  }

  // -- controls ---------------------------------------------------------------------------------------
  $("controller").addEventListener("change", (ev) => send({ type: "set", field: "controller", value: ev.target.value }));
  for (const field of ["delay_ms", "alpha", "K", "L_k"]) {
    $(field).addEventListener("change", (ev) => send({ type: "set", field, value: ev.target.value.trim() }));
  }
  $("reset").addEventListener("click", () => { history.length = 0; showMessage("", true); send({ type: "reset" }); });
  $("pause").addEventListener("click", () => send({ type: "pause", value: !(state.frame && state.frame.paused) }));

  // -- drawing ----------------------------------------------------------------------------------------
  function arrow(ctx, from, to, color) {
    const dx = to[0] - from[0], dy = to[1] - from[1];
    const len = Math.hypot(dx, dy);
    if (len < 2) return;
    ctx.strokeStyle = ctx.fillStyle = color;
    ctx.lineWidth = 3;
    ctx.beginPath(); ctx.moveTo(from[0], from[1]); ctx.lineTo(to[0], to[1]); ctx.stroke();
    const a = Math.atan2(dy, dx), h = Math.min(12, len / 2);
    ctx.beginPath();
    ctx.moveTo(to[0], to[1]);
    ctx.lineTo(to[0] - h * Math.cos(a - 0.4), to[1] - h * Math.sin(a - 0.4));
    ctx.lineTo(to[0] - h * Math.cos(a + 0.4), to[1] - h * Math.sin(a + 0.4));
    ctx.closePath(); ctx.fill();
  }

  function arm(ctx, view, points, color, alpha) {
    ctx.globalAlpha = alpha;
    ctx.strokeStyle = color; ctx.fillStyle = color; ctx.lineWidth = 7; ctx.lineCap = "round"; ctx.lineJoin = "round";
    ctx.beginPath();
    points.forEach((p, i) => { const [u, v] = view.toCanvas(p); if (i) ctx.lineTo(u, v); else ctx.moveTo(u, v); });
    ctx.stroke();
    for (const p of points) { const [u, v] = view.toCanvas(p); ctx.beginPath(); ctx.arc(u, v, 5, 0, 2 * Math.PI); ctx.fill(); }
    ctx.globalAlpha = 1;
  }

  function draw(f) {
    const hello = state.hello;
    const forceScale = 0.3 * hello.view.half / hello.force_full; // 50 N (in the arm's space) is 30 % of the half view
    for (const view of views) {
      const ctx = view.canvas.getContext("2d");
      const W = view.canvas.width, H = view.canvas.height;
      ctx.clearRect(0, 0, W, H);
      ctx.font = "12px system-ui"; ctx.fillStyle = "#5a6472";
      ctx.fillText(`${hello.task_labels[view.axes[0]]} →`, W - 40, H - 8);
      if (view.axes.length > 1) ctx.fillText(`↑ ${hello.task_labels[view.axes[1]]}`, 6, 16);
      const wall = hello.wall;
      if (wall && view.axes.includes(wall.axis)) {
        const p = f.slave.x.slice(); p[wall.axis] = wall.position;
        const [u, v] = view.toCanvas(p);
        ctx.fillStyle = f.contact ? "rgba(192,57,43,0.18)" : "rgba(90,100,114,0.15)";
        if (view.axes[0] === wall.axis) ctx.fillRect(wall.side > 0 ? u : 0, 0, wall.side > 0 ? W - u : u, H);
        else ctx.fillRect(0, wall.side > 0 ? 0 : v, W, wall.side > 0 ? v : H - v);
        ctx.strokeStyle = COLORS.wall; ctx.lineWidth = 2; ctx.beginPath();
        if (view.axes[0] === wall.axis) { ctx.moveTo(u, 0); ctx.lineTo(u, H); } else { ctx.moveTo(0, v); ctx.lineTo(W, v); }
        ctx.stroke();
        ctx.fillStyle = COLORS.wall; ctx.fillText("wall", view.axes[0] === wall.axis ? u + 4 * wall.side - (wall.side < 0 ? 28 : 0) : 6, view.axes[0] === wall.axis ? 30 : v - 4);
      }
      arm(ctx, view, f.master.points, COLORS.master, 0.85);
      arm(ctx, view, f.slave.points, COLORS.slave, 0.7);
      const tm = view.toCanvas(f.master.x), hp = view.toCanvas(f.hand);
      ctx.strokeStyle = "#888"; ctx.setLineDash([4, 4]); ctx.lineWidth = 1.5;
      ctx.beginPath(); ctx.moveTo(tm[0], tm[1]); ctx.lineTo(hp[0], hp[1]); ctx.stroke(); ctx.setLineDash([]);
      ctx.fillStyle = "rgba(60,60,60,0.35)"; ctx.beginPath(); ctx.arc(hp[0], hp[1], 11, 0, 2 * Math.PI); ctx.fill();
      const tip = (x, fvec) => view.toCanvas(x.map((xi, i) => xi + fvec[i] * forceScale));
      arrow(ctx, tm, tip(f.master.x, f.f_h), COLORS.hand);
      const ts = view.toCanvas(f.slave.x);
      arrow(ctx, ts, tip(f.slave.x, f.f_e.map((v) => -v)), COLORS.contact); // what the environment does to the slave
    }
  }

  function plot(name, canvas, series, unit) {
    const ctx = canvas.getContext("2d");
    const W = canvas.width, H = canvas.height, B = 16;
    ctx.clearRect(0, 0, W, H);
    if (history.length < 2) return;
    const t1 = history[history.length - 1].t, t0 = Math.max(0, t1 - WINDOW_S);
    let lo = Infinity, hi = -Infinity;
    for (const s of series) for (const v of s.values) { if (Number.isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); } }
    if (!Number.isFinite(lo)) return;
    if (hi - lo <= 1e-9 * Math.abs(hi)) { const d = 0.1 * Math.abs(hi) || 1e-3; hi += d; lo -= d; } // flat: a span around it
    const pad = 0.08 * (hi - lo); lo -= pad; hi += pad;
    const ref = Math.max(Math.abs(lo), Math.abs(hi));
    const labels = [si(hi, unit, ref), si(lo, unit, ref)];
    state.plots[name] = labels;
    ctx.font = "10px system-ui";
    const L = 8 + Math.max(36, ...labels.map((text) => ctx.measureText(text).width));
    const X = (t) => L + ((t - t0) / Math.max(WINDOW_S, 1e-9)) * (W - L - 4);
    const Y = (v) => 4 + (1 - (v - lo) / (hi - lo)) * (H - B - 8);
    ctx.strokeStyle = "#d5dae0"; ctx.lineWidth = 1; ctx.strokeRect(L, 4, W - L - 4, H - B - 8);
    ctx.fillStyle = "#5a6472";
    ctx.fillText(labels[0], 2, 12); ctx.fillText(labels[1], 2, H - B);
    ctx.fillText(`${t0.toFixed(0)} s`, L, H - 3); ctx.fillText(`${t1.toFixed(1)} s`, W - 44, H - 3);
    for (const s of series) {
      ctx.strokeStyle = s.color; ctx.lineWidth = 1.5; ctx.setLineDash(s.dash || []);
      ctx.beginPath();
      history.forEach((h, i) => { const u = X(s.t ? s.t[i] : h.t), v = Y(s.values[i]); if (i) ctx.lineTo(u, v); else ctx.moveTo(u, v); });
      ctx.stroke();
    }
    ctx.setLineDash([]);
  }

  function plots() {
    const hello = state.hello;
    plot("error", $("plot-error"), [{ values: history.map((h) => h.e), color: "#1d2530" }], hello.task_unit);
    plot("force", $("plot-force"), [
      { values: history.map((h) => h.fh), color: COLORS.hand },
      { values: history.map((h) => h.fe), color: COLORS.contact },
    ], hello.force_unit);
    const truth = state.hello.theta_k_true;
    const series = [];
    const palette = [COLORS.master, COLORS.slave];
    ["thm", "ths"].forEach((key, side) => {
      const w = history[0][key].length;
      for (let i = 0; i < w; i++) {
        series.push({ values: history.map((h) => h[key][i]), color: palette[side], dash: i ? [2, 2] : [] });
        series.push({ values: history.map(() => truth[side][i]), color: palette[side], dash: [8, 4] });
      }
    });
    plot("theta", $("plot-theta"), series, "");
  }
})();

// affectmotion live viewer: WebSocket client, affect pad, canvas 2-D perspective stick figure,
// and playback of BVH files (parsed by the server with the project's reader).
// Protocol: see affectmotion/web/protocol.py.
"use strict";

(function () {
  const PAD_LIMIT_DEFAULT = 1.5;
  const HEADER_BYTES = 16;
  const RING = 600; // frames kept in window.__frames
  const SEND_INTERVAL_MS = 33; // at most ~30 affect messages per second
  const YAW0 = 40 * Math.PI / 180, PITCH0 = 12 * Math.PI / 180; // the camera's start angles
  const ZOOM_MIN = 0.25, ZOOM_MAX = 4; // camera distance, times the framing distance

  // Circumplex words, angle in degrees counter-clockwise from +valence.
  const WORDS = [
    ["alert", 78], ["excited", 48], ["happy", 24], ["pleased", 4], ["relaxed", 332],
    ["calm", 306], ["sleepy", 280], ["tired", 255], ["bored", 230], ["sad", 202],
    ["upset", 168], ["stressed", 143], ["nervous", 122], ["tense", 101],
  ];

  const $ = (id) => document.getElementById(id);
  const view = $("view");
  const pad = $("pad");
  const vctx = view.getContext("2d");
  const pctx = pad.getContext("2d");

  const state = {
    ws: null,
    hello: null,
    connected: false,
    retryMs: 500,
    target: { valence: 0, arousal: 0 },
    tempo: null, // the tempo set with the slider; null: the affect's
    movement: null, // the movement type chosen (movement models); null: the server's default
    turn: 0, // the turn rate asked (degrees/s, + turns left)
    current: null,
    paused: false,
    live: null, // latest live frame {frame, valence, arousal, stepMs, pos}
    file: null, // {info, pos: Float32Array, frames, fps, start}
    recv: [], // arrival times for the frame-rate readout
    draws: [],
    cam: { yaw: YAW0, pitch: PITCH0, zoom: 1, tx: null, tz: null, px: 0, pz: 0, facing: 0 },
    drag: null,
  };

  // Frames exposed to tests and to the console.
  const ring = [];
  window.__frames = ring;
  window.__viewer = state;

  // ---------------------------------------------------------------- connection
  function wsUrl() {
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    return proto + "//" + location.host + "/ws";
  }

  function setConn(kind, text) {
    const el = $("conn");
    el.dataset.state = kind;
    el.textContent = text;
  }

  function connect() {
    let ws;
    try {
      ws = new WebSocket(wsUrl());
    } catch (err) {
      setConn("closed", "cannot connect");
      return;
    }
    ws.binaryType = "arraybuffer";
    state.ws = ws;
    ws.onopen = () => {
      state.connected = true;
      state.retryMs = 500;
      setConn("open", "connected");
    };
    ws.onmessage = (ev) => {
      if (typeof ev.data === "string") onText(ev.data);
      else onFrame(ev.data);
    };
    ws.onclose = (ev) => {
      state.connected = false;
      state.ws = null;
      const why = ev.reason ? " (" + ev.reason + ")" : "";
      setConn("closed", "disconnected" + why + ", retrying");
      setTimeout(connect, state.retryMs);
      state.retryMs = Math.min(state.retryMs * 2, 8000);
    };
  }

  function send(obj) {
    if (state.ws && state.ws.readyState === WebSocket.OPEN) state.ws.send(JSON.stringify(obj));
  }

  function onText(text) {
    let msg;
    try {
      msg = JSON.parse(text);
    } catch (err) {
      return;
    }
    if (msg.type === "hello") {
      state.hello = msg;
      state.cam.tx = null;
      $("session").textContent = msg.session;
      // A reconnect keeps the user's chosen affect.
      if (state.target.valence !== 0 || state.target.arousal !== 0) sendAffect(true);
      else if (msg.affect) {
        state.target = { valence: msg.affect.valence, arousal: msg.affect.arousal };
      }
      if (state.paused) send({ type: "pause", paused: true });
      setupTempo(msg.tempo);
      setupMovement(msg);
      setupTurn(msg);
      drawPad();
    } else if (msg.type === "error") {
      showMessage("server: " + msg.message, true);
    } else if (msg.type === "notice") {
      showMessage(msg.message, false);
    }
  }

  function onFrame(buf) {
    if (!state.hello || buf.byteLength < HEADER_BYTES) return;
    const dv = new DataView(buf);
    const n = (buf.byteLength - HEADER_BYTES) / 4;
    if (n !== state.hello.names.length * 3) return;
    const f = {
      frame: dv.getUint32(0, true),
      valence: dv.getFloat32(4, true),
      arousal: dv.getFloat32(8, true),
      stepMs: dv.getFloat32(12, true),
      t: performance.now(),
      pos: new Float32Array(buf, HEADER_BYTES, n),
    };
    state.live = f;
    state.current = { valence: f.valence, arousal: f.arousal };
    ring.push(f);
    if (ring.length > RING) ring.splice(0, ring.length - RING);
    state.recv.push(f.t);
  }

  // ---------------------------------------------------------------- affect pad
  function padLimit() {
    return (state.hello && state.hello.limits && state.hello.limits.pad) || PAD_LIMIT_DEFAULT;
  }

  function padToScreen(v, a) {
    const L = padLimit();
    return [(v / L * 0.5 + 0.5) * pad.width, (0.5 - a / L * 0.5) * pad.height];
  }

  function screenToPad(x, y) {
    const L = padLimit();
    const v = ((x / pad.width) - 0.5) * 2 * L;
    const a = (0.5 - (y / pad.height)) * 2 * L;
    const c = (u) => Math.max(-L, Math.min(L, u));
    return [c(v), c(a)];
  }

  function drawPad() {
    const w = pad.width, h = pad.height, L = padLimit();
    const ctx = pctx;
    ctx.clearRect(0, 0, w, h);
    // exaggeration band outside [-1, 1]
    ctx.fillStyle = "#f1eee6";
    ctx.fillRect(0, 0, w, h);
    const [x0, y0] = padToScreen(-1, 1);
    const [x1, y1] = padToScreen(1, -1);
    ctx.fillStyle = "#ffffff";
    ctx.fillRect(x0, y0, x1 - x0, y1 - y0);
    // zone lines at +-1/3
    ctx.strokeStyle = "#e2ded4";
    ctx.lineWidth = 1;
    for (const u of [-1 / 3, 1 / 3]) {
      let [sx] = padToScreen(u, 0);
      ctx.beginPath(); ctx.moveTo(sx, y0); ctx.lineTo(sx, y1); ctx.stroke();
      let [, sy] = padToScreen(0, u);
      ctx.beginPath(); ctx.moveTo(x0, sy); ctx.lineTo(x1, sy); ctx.stroke();
    }
    ctx.strokeStyle = "#b9b4a8";
    ctx.strokeRect(x0, y0, x1 - x0, y1 - y0);
    // axes
    const [cx, cy] = padToScreen(0, 0);
    ctx.strokeStyle = "#9a958a";
    ctx.beginPath(); ctx.moveTo(0, cy); ctx.lineTo(w, cy); ctx.moveTo(cx, 0); ctx.lineTo(cx, h);
    ctx.stroke();
    // unit circle (the circumplex)
    ctx.strokeStyle = "#d6d1c4";
    ctx.beginPath();
    ctx.ellipse(cx, cy, (x1 - x0) / 2, (y1 - y0) / 2, 0, 0, 2 * Math.PI);
    ctx.stroke();
    // words
    ctx.fillStyle = "#6b665c";
    ctx.font = "12px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.textBaseline = "middle";
    for (const [word, deg] of WORDS) {
      const r = 1.2, t = deg * Math.PI / 180;
      const [sx, sy] = padToScreen(r * Math.cos(t), r * Math.sin(t));
      ctx.fillText(word, sx, sy);
    }
    ctx.fillStyle = "#888";
    ctx.font = "11px system-ui, sans-serif";
    ctx.textAlign = "right";
    ctx.fillText("valence →", w - 4, cy + 11);
    ctx.save();
    ctx.translate(cx + 9, 4);
    ctx.rotate(Math.PI / 2);
    ctx.textAlign = "left";
    ctx.fillText("arousal ↑", 0, 0);
    ctx.restore();
    // current (what the agent runs at) and target
    if (state.current) {
      const [sx, sy] = padToScreen(state.current.valence, state.current.arousal);
      ctx.strokeStyle = "#1e5aa0";
      ctx.lineWidth = 2;
      ctx.beginPath(); ctx.arc(sx, sy, 9, 0, 2 * Math.PI); ctx.stroke();
    }
    const [tx, ty] = padToScreen(state.target.valence, state.target.arousal);
    ctx.fillStyle = "#d0452f";
    ctx.beginPath(); ctx.arc(tx, ty, 5, 0, 2 * Math.PI); ctx.fill();
  }

  function setTarget(v, a) {
    state.target = { valence: v, arousal: a };
    sendAffect(false);
    drawPad();
  }

  // Send with fn() at most every SEND_INTERVAL_MS; the last value always goes out.
  function throttle(fn) {
    let last = 0;
    let timer = null;
    const go = () => {
      timer = null;
      last = performance.now();
      fn();
    };
    return (now) => {
      if (now) return go();
      const wait = SEND_INTERVAL_MS - (performance.now() - last);
      if (wait <= 0) go();
      else if (!timer) timer = setTimeout(go, wait);
    };
  }

  const sendAffect = throttle(() =>
    send({ type: "affect", valence: state.target.valence, arousal: state.target.arousal }));
  const sendTempo = throttle(() => send({ type: "tempo", tempo: state.tempo }));
  const sendTurn = throttle(() => send({ type: "turn", turn: state.turn }));

  // ---------------------------------------------------------------- movement (movement models)
  function setupMovement(h) {
    const types = h.movements;
    const list = $("movements");
    $("movement-box").hidden = !types;
    list.textContent = "";
    if (!types) return;
    // a reconnect keeps the chosen type
    if (state.movement !== null && types.includes(state.movement)) chooseMovement(state.movement);
    else state.movement = h.movement;
    types.forEach((m, i) => {
      const b = document.createElement("button");
      b.type = "button";
      b.textContent = m;
      b.dataset.movement = m;
      b.title = "key " + (i + 1);
      b.addEventListener("click", () => chooseMovement(m));
      list.appendChild(b);
    });
    $("movement-keys").textContent = String(types.length);
    markMovement();
  }

  function chooseMovement(m) {
    state.movement = m;
    send({ type: "movement", movement: m });
    markMovement();
  }

  function markMovement() {
    for (const b of $("movements").children) {
      b.setAttribute("aria-pressed", String(b.dataset.movement === state.movement));
    }
  }

  // ---------------------------------------------------------------- turn (every model)
  function turnLimit() {
    return (state.hello && state.hello.limits && state.hello.limits.turn) || 120;
  }

  function turnText() {
    const t = state.turn;
    if (t === 0) return "Straight on.";
    return "Turning " + (t > 0 ? "left" : "right") + " at " + Math.abs(t).toFixed(0) + " °/s.";
  }

  function showTurn() {
    $("turn").value = String(-state.turn); // the slider's left end turns left
    $("turn-value").textContent = turnText();
  }

  function setTurn(t, now) {
    const L = turnLimit();
    state.turn = Math.max(-L, Math.min(L, t));
    showTurn();
    sendTurn(now);
  }

  function setupTurn(h) {
    const L = turnLimit();
    $("turn").min = String(-L);
    $("turn").max = String(L);
    if (state.turn !== 0) setTurn(state.turn, true); // a reconnect keeps the turn
    else showTurn();
  }

  $("turn").addEventListener("input", (ev) => setTurn(-parseFloat(ev.target.value), false));
  $("straight").addEventListener("click", () => setTurn(0, true));
  document.addEventListener("keydown", (ev) => {
    const t = ev.target;
    if ((t && /^(INPUT|TEXTAREA|SELECT)$/.test(t.tagName)) || ev.ctrlKey || ev.metaKey || ev.altKey) return;
    const k = ev.key.toLowerCase();
    if (k === "q" || k === "e") setTurn(state.turn + (k === "q" ? 15 : -15), false);
    else if (k === "w") setTurn(0, true);
    else if (/^[1-9]$/.test(k) && state.hello && state.hello.movements) {
      const m = state.hello.movements[parseInt(k, 10) - 1];
      if (m) chooseMovement(m);
    } else return;
    ev.preventDefault();
  });

  // ---------------------------------------------------------------- tempo (tempo models only)
  function tempoText() {
    const t = state.hello && state.hello.tempo;
    if (state.tempo === null || !t) return "From the affect.";
    const x = state.tempo;
    let text = (x >= 0 ? "+" : "") + x.toFixed(2) + " sd";
    if (t.mean !== null && t.std !== null) text += ", about " + Math.round(t.mean + x * t.std) + " per second";
    return text + ".";
  }

  function setupTempo(t) {
    $("tempo-box").hidden = !t;
    if (!t) return;
    const slider = $("tempo");
    slider.min = String(t.lo);
    slider.max = String(t.hi);
    if (state.tempo !== null) sendTempo(true); // a reconnect keeps the chosen tempo
    else slider.value = String(Math.min(Math.max(0, t.lo), t.hi));
    $("tempo-auto").checked = state.tempo === null;
    $("tempo-value").textContent = tempoText();
  }

  $("tempo").addEventListener("input", (ev) => {
    state.tempo = parseFloat(ev.target.value);
    $("tempo-auto").checked = false;
    $("tempo-value").textContent = tempoText();
    sendTempo(false);
  });
  $("tempo-auto").addEventListener("change", (ev) => {
    state.tempo = ev.target.checked ? null : parseFloat($("tempo").value);
    $("tempo-value").textContent = tempoText();
    sendTempo(true);
  });

  function padEvent(ev) {
    const r = pad.getBoundingClientRect();
    const x = (ev.clientX - r.left) * pad.width / r.width;
    const y = (ev.clientY - r.top) * pad.height / r.height;
    const [v, a] = screenToPad(x, y);
    setTarget(v, a);
  }

  pad.addEventListener("pointerdown", (ev) => {
    pad.setPointerCapture(ev.pointerId);
    pad.focus();
    padEvent(ev);
  });
  pad.addEventListener("pointermove", (ev) => {
    if (pad.hasPointerCapture(ev.pointerId)) padEvent(ev);
  });
  pad.addEventListener("keydown", (ev) => {
    const step = ev.shiftKey ? 0.25 : 0.05;
    const d = { ArrowLeft: [-step, 0], ArrowRight: [step, 0], ArrowUp: [0, step],
      ArrowDown: [0, -step] }[ev.key];
    if (!d) return;
    ev.preventDefault();
    const L = padLimit();
    const c = (u) => Math.max(-L, Math.min(L, u));
    setTarget(c(state.target.valence + d[0]), c(state.target.arousal + d[1]));
  });

  function feelingWord(v, a) {
    if (Math.hypot(v, a) < 0.25) return "neutral";
    let deg = Math.atan2(a, v) * 180 / Math.PI;
    if (deg < 0) deg += 360;
    let best = null, bestD = 1e9;
    for (const [word, w] of WORDS) {
      let d = Math.abs(deg - w);
      d = Math.min(d, 360 - d);
      if (d < bestD) { bestD = d; best = word; }
    }
    return best;
  }

  function zoneOf(v, a) {
    const lvl = (x) => (x > 1 / 3 ? "H" : x < -1 / 3 ? "L" : "N");
    return lvl(v) + "V" + lvl(a) + "A";
  }

  // ---------------------------------------------------------------- camera & scene
  function figure() {
    return state.file ? state.file.info : state.hello;
  }

  function currentPose() {
    if (state.file) {
      const F = state.file.frames, P = state.file.info.names.length;
      const k = Math.floor((performance.now() - state.file.start) / 1000 * state.file.fps) % F;
      state.file.k = k;
      return state.file.pos.subarray(k * P * 3, (k + 1) * P * 3);
    }
    return state.live ? state.live.pos : null;
  }

  function makeCamera(fig, pose) {
    const cam = state.cam;
    const r = fig.root * 3;
    const rx = pose[r], rz = pose[r + 2];
    if (cam.tx === null || !isFinite(cam.tx) || Math.hypot(rx - cam.tx, rz - cam.tz) > fig.height * 4) {
      cam.tx = rx; cam.tz = rz;
      cam.px = rx; cam.pz = rz; // where the walking direction was last measured from
      if (!isFinite(cam.facing)) cam.facing = 0;
    } else {
      cam.tx += (rx - cam.tx) * 0.12;
      cam.tz += (rz - cam.tz) * 0.12;
    }
    // the camera keeps its angle to the walking direction (slowly, so steps do not sway it)
    const dx = rx - cam.px, dz = rz - cam.pz;
    if (Math.hypot(dx, dz) > fig.height * 0.25) {
      let d = Math.atan2(dx, dz) - cam.facing;
      d = Math.atan2(Math.sin(d), Math.cos(d));
      cam.facing += d * 0.15;
      cam.px = rx; cam.pz = rz;
    }
    const H = fig.height;
    const target = [cam.tx, fig.ground + 0.5 * H, cam.tz];
    const fov = 34 * Math.PI / 180;
    const focal = 0.5 * view.height / Math.tan(fov / 2);
    const dist = H * focal / (0.6 * view.height) * cam.zoom;
    const yaw = cam.yaw + cam.facing;
    const dir = [Math.sin(yaw) * Math.cos(cam.pitch), Math.sin(cam.pitch),
      Math.cos(yaw) * Math.cos(cam.pitch)];
    const eye = [target[0] + dist * dir[0], target[1] + dist * dir[1], target[2] + dist * dir[2]];
    const fwd = [-dir[0], -dir[1], -dir[2]];
    // right = fwd x up(0,1,0)
    let right = [-fwd[2], 0, fwd[0]];
    const rn = Math.hypot(right[0], right[2]) || 1;
    right = [right[0] / rn, 0, right[2] / rn];
    const up = [
      right[1] * fwd[2] - right[2] * fwd[1],
      right[2] * fwd[0] - right[0] * fwd[2],
      right[0] * fwd[1] - right[1] * fwd[0],
    ];
    return { eye, right, up, fwd, focal, cx: view.width / 2, cy: view.height / 2, near: H * 0.05 };
  }

  function toCam(c, x, y, z) {
    const dx = x - c.eye[0], dy = y - c.eye[1], dz = z - c.eye[2];
    return [
      dx * c.right[0] + dy * c.right[1] + dz * c.right[2],
      dx * c.up[0] + dy * c.up[1] + dz * c.up[2],
      dx * c.fwd[0] + dy * c.fwd[1] + dz * c.fwd[2],
    ];
  }

  function proj(c, p) {
    return [c.cx + c.focal * p[0] / p[2], c.cy - c.focal * p[1] / p[2], p[2]];
  }

  // A world segment clipped to the near plane, projected; null if fully behind.
  function segment(c, a, b) {
    let p = toCam(c, a[0], a[1], a[2]), q = toCam(c, b[0], b[1], b[2]);
    if (p[2] < c.near && q[2] < c.near) return null;
    if (p[2] < c.near || q[2] < c.near) {
      const t = (c.near - p[2]) / (q[2] - p[2]);
      const m = [p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1]), c.near];
      if (p[2] < c.near) p = m; else q = m;
    }
    return [proj(c, p), proj(c, q)];
  }

  function drawGround(c, fig) {
    const g = fig.ground, s = fig.height * 0.5, n = 14;
    const ox = Math.round(state.cam.tx / s) * s, oz = Math.round(state.cam.tz / s) * s;
    vctx.lineWidth = 1;
    for (let i = -n; i <= n; i++) {
      const alpha = 0.45 * (1 - Math.abs(i) / (n + 1));
      vctx.strokeStyle = "rgba(120,115,105," + alpha.toFixed(3) + ")";
      for (const axis of [0, 1]) {
        vctx.beginPath();
        for (let j = -n; j < n; j++) {
          const a = axis ? [ox + i * s, g, oz + j * s] : [ox + j * s, g, oz + i * s];
          const b = axis ? [ox + i * s, g, oz + (j + 1) * s] : [ox + (j + 1) * s, g, oz + i * s];
          const seg = segment(c, a, b);
          if (!seg) continue;
          vctx.moveTo(seg[0][0], seg[0][1]);
          vctx.lineTo(seg[1][0], seg[1][1]);
        }
        vctx.stroke();
      }
    }
  }

  function sideOf(name) {
    if (/(^|[^a-z])(left|l)([^a-z]|$)|_L(_|$)|^Left|^l[A-Z]/.test(name)) return "L";
    if (/(^|[^a-z])(right|r)([^a-z]|$)|_R(_|$)|^Right|^r[A-Z]/.test(name)) return "R";
    return "C";
  }

  const COLOURS = { L: "#2f6fb5", R: "#c8572d", C: "#33363d" };

  function drawFigure(c, fig, pose) {
    const P = fig.names.length;
    if (!fig._sides) fig._sides = fig.names.map(sideOf);
    const hidden = new Set(fig.hidden || []);
    const bones = [];
    for (let j = 0; j < P; j++) {
      const p = fig.parents[j];
      if (p < 0 || hidden.has(j) || hidden.has(p)) continue;
      const a = [pose[3 * p], pose[3 * p + 1], pose[3 * p + 2]];
      const b = [pose[3 * j], pose[3 * j + 1], pose[3 * j + 2]];
      if (!isFinite(a[0] + a[1] + a[2] + b[0] + b[1] + b[2])) continue;
      bones.push({ a, b, side: fig._sides[j] === "C" ? fig._sides[p] : fig._sides[j], j });
    }
    // shadow on the ground
    vctx.strokeStyle = "rgba(0,0,0,0.12)";
    vctx.lineCap = "round";
    for (const bone of bones) {
      const seg = segment(c, [bone.a[0], fig.ground, bone.a[2]], [bone.b[0], fig.ground, bone.b[2]]);
      if (!seg) continue;
      vctx.lineWidth = Math.max(1, c.focal * fig.height * 0.03 / seg[0][2]);
      vctx.beginPath(); vctx.moveTo(seg[0][0], seg[0][1]); vctx.lineTo(seg[1][0], seg[1][1]);
      vctx.stroke();
    }
    // bones far to near
    const segs = [];
    for (const bone of bones) {
      const seg = segment(c, bone.a, bone.b);
      if (seg) segs.push({ seg, side: bone.side, depth: (seg[0][2] + seg[1][2]) / 2 });
    }
    segs.sort((x, y) => y.depth - x.depth);
    for (const s of segs) {
      vctx.strokeStyle = COLOURS[s.side];
      vctx.lineWidth = Math.max(1.5, c.focal * fig.height * 0.022 / s.depth);
      vctx.beginPath();
      vctx.moveTo(s.seg[0][0], s.seg[0][1]);
      vctx.lineTo(s.seg[1][0], s.seg[1][1]);
      vctx.stroke();
    }
    // head
    const head = fig.names.findIndex((n) => /head/i.test(n) && !/end/i.test(n));
    if (head >= 0) {
      const q = toCam(c, pose[3 * head], pose[3 * head + 1], pose[3 * head + 2]);
      if (q[2] > c.near) {
        const s = proj(c, q);
        vctx.fillStyle = COLOURS.C;
        vctx.beginPath();
        vctx.arc(s[0], s[1], Math.max(3, c.focal * fig.height * 0.055 / q[2]), 0, 2 * Math.PI);
        vctx.fill();
      }
    }
  }

  function drawScene() {
    const fig = figure();
    const pose = currentPose();
    vctx.fillStyle = "#fbfaf7";
    vctx.fillRect(0, 0, view.width, view.height);
    if (!fig || !pose) {
      vctx.fillStyle = "#888";
      vctx.font = "16px system-ui, sans-serif";
      vctx.textAlign = "center";
      vctx.fillText("waiting for frames…", view.width / 2, view.height / 2);
      return;
    }
    const c = makeCamera(fig, pose);
    drawGround(c, fig);
    drawFigure(c, fig, pose);
    if (state.file) {
      vctx.fillStyle = "#333";
      vctx.font = "13px system-ui, sans-serif";
      vctx.textAlign = "left";
      vctx.fillText(state.file.info.name + "  frame " + (state.file.k + 1) + "/" + state.file.frames,
        12, view.height - 12);
    }
  }

  // camera orbit by dragging on the view (the angle is kept relative to the walking direction)
  view.addEventListener("pointerdown", (ev) => {
    view.setPointerCapture(ev.pointerId);
    state.drag = { x: ev.clientX, y: ev.clientY, yaw: state.cam.yaw, pitch: state.cam.pitch };
  });
  view.addEventListener("pointermove", (ev) => {
    if (!state.drag || !view.hasPointerCapture(ev.pointerId)) return;
    state.cam.yaw = state.drag.yaw - (ev.clientX - state.drag.x) * 0.01;
    state.cam.pitch = Math.max(0.02, Math.min(1.2, state.drag.pitch + (ev.clientY - state.drag.y) * 0.01));
  });
  view.addEventListener("pointerup", () => { state.drag = null; });
  // zoom with the wheel (or a touchpad pinch), reset the view with a double click
  view.addEventListener("wheel", (ev) => {
    ev.preventDefault();
    const z = state.cam.zoom * Math.exp(ev.deltaY * 0.0015);
    state.cam.zoom = Math.max(ZOOM_MIN, Math.min(ZOOM_MAX, z));
  }, { passive: false });
  view.addEventListener("dblclick", () => {
    Object.assign(state.cam, { yaw: YAW0, pitch: PITCH0, zoom: 1 });
  });

  // ---------------------------------------------------------------- readouts
  function rate(times, now) {
    while (times.length && now - times[0] > 1000) times.shift();
    return times.length;
  }

  function updateReadouts(now) {
    const t = state.target;
    $("target").textContent = "v " + t.valence.toFixed(2) + " · a " + t.arousal.toFixed(2);
    const cur = state.current;
    if (cur) {
      $("current").textContent = "v " + cur.valence.toFixed(2) + " · a " + cur.arousal.toFixed(2);
      $("word").textContent = feelingWord(cur.valence, cur.arousal);
      $("zone").textContent = zoneOf(cur.valence, cur.arousal);
    }
    $("fps").textContent = rate(state.recv, now) + " fps received";
    $("drawfps").textContent = rate(state.draws, now) + " fps drawn";
    if (state.live) {
      $("stepms").textContent = state.live.stepMs.toFixed(1) + " ms per tick";
      $("frame").textContent = String(state.live.frame);
    }
  }

  let lastPad = 0;
  function loop(now) {
    state.draws.push(now);
    drawScene();
    if (now - lastPad > 100) {
      lastPad = now;
      updateReadouts(now);
      drawPad();
    }
    requestAnimationFrame(loop);
  }

  // ---------------------------------------------------------------- buttons
  $("reset").addEventListener("click", () => send({ type: "reset" }));
  $("pause").addEventListener("click", () => {
    state.paused = !state.paused;
    $("pause").textContent = state.paused ? "Resume" : "Pause";
    send({ type: "pause", paused: state.paused });
  });
  $("live").addEventListener("click", () => backToLive());

  function showMessage(text, isError) {
    const el = $("message");
    el.textContent = text;
    el.className = "message" + (isError ? " error" : "");
  }

  // ---------------------------------------------------------------- files
  function decodePositions(b64) {
    const bin = atob(b64);
    const bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return new Float32Array(bytes.buffer);
  }

  async function playFile(file) {
    if (!file) return;
    showMessage("reading " + file.name + "…", false);
    let resp, body;
    try {
      resp = await fetch("/api/bvh", {
        method: "POST",
        headers: { "Content-Type": "application/octet-stream", "X-Filename": encodeURIComponent(file.name) },
        body: file,
      });
      body = await resp.json();
    } catch (err) {
      showMessage("upload failed: " + err, true);
      return;
    }
    if (!resp.ok) {
      showMessage(body.message || ("upload failed (" + resp.status + ")"), true);
      return;
    }
    const pos = decodePositions(body.positions);
    delete body.positions;
    state.file = { info: body, pos, frames: body.frames, fps: body.fps, start: performance.now(), k: 0 };
    state.cam.tx = null;
    $("mode").dataset.mode = "file";
    $("mode").textContent = "file: " + body.name;
    $("live").hidden = false;
    showMessage("playing " + body.name + " (" + body.frames + " frames at " + body.fps.toFixed(1) + " fps)", false);
    send({ type: "pause", paused: true });
  }

  function backToLive() {
    state.file = null;
    state.cam.tx = null;
    $("mode").dataset.mode = "live";
    $("mode").textContent = "live";
    $("live").hidden = true;
    showMessage("", false);
    send({ type: "pause", paused: state.paused });
  }

  $("file").addEventListener("change", (ev) => playFile(ev.target.files[0]));
  let dragDepth = 0;
  document.addEventListener("dragenter", (ev) => { ev.preventDefault(); dragDepth++; $("drop").hidden = false; });
  document.addEventListener("dragleave", () => { if (--dragDepth <= 0) { dragDepth = 0; $("drop").hidden = true; } });
  document.addEventListener("dragover", (ev) => ev.preventDefault());
  document.addEventListener("drop", (ev) => {
    ev.preventDefault();
    dragDepth = 0;
    $("drop").hidden = true;
    const f = ev.dataTransfer && ev.dataTransfer.files && ev.dataTransfer.files[0];
    if (f) playFile(f);
  });

  window.__playFile = playFile; // for tests: play a File/Blob without a real drag
  window.__backToLive = backToLive;

  drawPad();
  connect();
  requestAnimationFrame(loop);
})();

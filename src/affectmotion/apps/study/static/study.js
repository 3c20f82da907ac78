/* The study questionnaire: consent, clips rated on a 2-D affect grid, thank-you page.
   Hand-written, no libraries. The server decides the clip order; this page only shows the
   participant's next clip and posts one rating per clip. */
"use strict";

(function () {
  // Canvas layout in CSS pixels. The grid square maps valence to x and arousal to y, both in
  // [-1, 1]; tests read the same numbers from the canvas's data-* attributes.
  const W = 620, H = 580;
  const GRID = { left: 130, top: 90, size: 360 };
  // Circumplex words (angle in degrees, counter-clockwise from "pleasant").
  const WORDS = [
    ["happy", 15], ["excited", 45], ["alert", 78], ["tense", 102], ["nervous", 124],
    ["stressed", 146], ["upset", 166], ["sad", 194], ["bored", 220], ["tired", 250],
    ["calm", 290], ["relaxed", 318], ["content", 344],
  ];

  const $ = (id) => document.getElementById(id);
  const urlToken = new URLSearchParams(window.location.search).get("p");
  let token = urlToken && /^[A-Za-z0-9_-]{16,64}$/.test(urlToken) ? urlToken : null;
  let state = null;      // {total, done, finished, clip}
  let mark = null;       // {valence, arousal} chosen for the current clip
  let plays = 0;
  let shownAt = 0;
  let busy = false;

  function headers(json) {
    const h = {};
    if (json) h["Content-Type"] = "application/json";
    if (token) h["X-Participant"] = token;
    return h;
  }

  async function api(method, path, body) {
    const init = { method, headers: headers(body !== undefined), credentials: "same-origin" };
    if (body !== undefined) init.body = JSON.stringify(body);
    const resp = await fetch(path, init);
    let data = null;
    try { data = await resp.json(); } catch (e) { data = null; }
    return { status: resp.status, ok: resp.ok, data };
  }

  function say(text) { $("message").textContent = text || ""; }

  function show(id) {
    for (const s of ["consent", "rating", "thanks"]) $(s).hidden = s !== id;
  }

  function rememberToken(t) {
    token = t;
    const url = new URL(window.location.href);
    url.searchParams.set("p", t);
    window.history.replaceState(null, "", url.toString());
  }

  // ---- the affect grid ---------------------------------------------------------------

  const canvas = $("grid");
  const ctx = canvas.getContext("2d");

  function setupCanvas() {
    const dpr = window.devicePixelRatio || 1;
    canvas.width = Math.round(W * dpr);
    canvas.height = Math.round(H * dpr);
    canvas.dataset.width = String(W);
    canvas.dataset.height = String(H);
    canvas.dataset.gridLeft = String(GRID.left);
    canvas.dataset.gridTop = String(GRID.top);
    canvas.dataset.gridSize = String(GRID.size);
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  }

  function toCanvas(valence, arousal) {
    return [GRID.left + (valence + 1) / 2 * GRID.size,
            GRID.top + (1 - arousal) / 2 * GRID.size];
  }

  function fromCanvas(x, y) {
    return [(x - GRID.left) / GRID.size * 2 - 1, 1 - (y - GRID.top) / GRID.size * 2];
  }

  function drawWord(text, deg) {
    const t = deg * Math.PI / 180;
    const c = Math.cos(t), s = Math.sin(t);
    const m = Math.max(Math.abs(c), Math.abs(s));
    const half = GRID.size / 2;
    const cx = GRID.left + half, cy = GRID.top + half;
    const bx = cx + half * c / m, by = cy - half * s / m;
    const pad = 10;
    if (Math.abs(c) >= Math.abs(s)) {
      ctx.textAlign = c > 0 ? "left" : "right";
      ctx.textBaseline = "middle";
      ctx.fillText(text, bx + (c > 0 ? pad : -pad), by);
    } else {
      ctx.textAlign = "center";
      ctx.textBaseline = s > 0 ? "bottom" : "top";
      ctx.fillText(text, bx, by + (s > 0 ? -pad : pad));
    }
    ctx.beginPath();
    ctx.arc(bx, by, 2.5, 0, 2 * Math.PI);
    ctx.fill();
  }

  function drawGrid() {
    ctx.clearRect(0, 0, W, H);
    ctx.fillStyle = "#fff";
    ctx.fillRect(0, 0, W, H);
    const { left, top, size } = GRID;
    // 9 x 9 cells as in Russell's affect grid, with the axes through the middle.
    ctx.strokeStyle = "#e2e2e2";
    ctx.lineWidth = 1;
    for (let i = 1; i < 9; i++) {
      const p = i * size / 9;
      ctx.beginPath();
      ctx.moveTo(left + p, top); ctx.lineTo(left + p, top + size);
      ctx.moveTo(left, top + p); ctx.lineTo(left + size, top + p);
      ctx.stroke();
    }
    ctx.strokeStyle = "#888";
    ctx.beginPath();
    ctx.moveTo(left + size / 2, top); ctx.lineTo(left + size / 2, top + size);
    ctx.moveTo(left, top + size / 2); ctx.lineTo(left + size, top + size / 2);
    ctx.stroke();
    ctx.strokeStyle = "#333";
    ctx.lineWidth = 1.5;
    ctx.strokeRect(left, top, size, size);

    ctx.fillStyle = "#333";
    ctx.font = "15px system-ui, sans-serif";
    for (const [w, deg] of WORDS) drawWord(w, deg);

    // Axis titles and end labels.
    ctx.fillStyle = "#111";
    ctx.font = "bold 15px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.textBaseline = "top";
    ctx.fillText("VALENCE", left + size / 2, top + size + 50);
    ctx.font = "13px system-ui, sans-serif";
    ctx.fillStyle = "#555";
    ctx.textAlign = "left";
    ctx.fillText("\u2190 unpleasant", left, top + size + 52);
    ctx.textAlign = "right";
    ctx.fillText("pleasant \u2192", left + size, top + size + 52);
    ctx.save();
    ctx.translate(left - 95, top + size / 2);
    ctx.rotate(-Math.PI / 2);
    ctx.textAlign = "center";
    ctx.textBaseline = "bottom";
    ctx.fillStyle = "#111";
    ctx.font = "bold 15px system-ui, sans-serif";
    ctx.fillText("AROUSAL", 0, 0);
    ctx.restore();
    ctx.fillStyle = "#555";
    ctx.font = "13px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.textBaseline = "bottom";
    ctx.fillText("high energy \u2191", left + size / 2, top - 38);
    ctx.textBaseline = "top";
    ctx.fillText("\u2193 low energy", left + size / 2, top + size + 28);

    if (mark) {
      const [x, y] = toCanvas(mark.valence, mark.arousal);
      ctx.strokeStyle = "#c0392b";
      ctx.fillStyle = "rgba(192, 57, 43, 0.35)";
      ctx.lineWidth = 2;
      ctx.beginPath();
      ctx.arc(x, y, 8, 0, 2 * Math.PI);
      ctx.fill();
      ctx.stroke();
      ctx.beginPath();
      ctx.moveTo(x - 13, y); ctx.lineTo(x + 13, y);
      ctx.moveTo(x, y - 13); ctx.lineTo(x, y + 13);
      ctx.stroke();
    }
  }

  canvas.addEventListener("click", (ev) => {
    if (busy || !state || !state.clip) return;
    const rect = canvas.getBoundingClientRect();
    const x = (ev.clientX - rect.left) * W / rect.width;
    const y = (ev.clientY - rect.top) * H / rect.height;
    const [v, a] = fromCanvas(x, y);
    if (v < -1 || v > 1 || a < -1 || a > 1) return; // outside the grid square
    mark = { valence: v, arousal: a };
    $("next").disabled = false;
    $("hint").textContent = "Move the mark by clicking again, or confirm.";
    drawGrid();
  });

  // ---- clips -------------------------------------------------------------------------

  function play() {
    const clip = state && state.clip;
    if (!clip) return;
    plays += 1;
    if (clip.media === "image") {
      const img = $("image");
      img.removeAttribute("src");
      img.src = clip.url + "?play=" + plays;   // a fresh URL restarts the GIF
    } else {
      const v = $("video");
      v.currentTime = 0;
      const p = v.play();
      if (p && p.catch) p.catch(() => {});
    }
  }

  function showClip() {
    const clip = state.clip;
    mark = null;
    plays = 0;
    $("next").disabled = true;
    $("hint").textContent = "Click on the grid where the movement belongs.";
    $("progress-text").textContent = `Video ${state.done + 1} of ${state.total}`;
    $("progress").max = state.total;
    $("progress").value = state.done;
    const video = $("video"), img = $("image");
    video.hidden = clip.media !== "video";
    img.hidden = clip.media !== "image";
    canvas.dataset.clip = clip.id;
    if (clip.media === "video") {
      video.src = clip.url;
      video.load();
      plays = 0;
    }
    play();
    shownAt = performance.now();
    drawGrid();
  }

  function render() {
    if (!state) { show("consent"); return; }
    if (state.finished) {
      $("video").removeAttribute("src");
      show("thanks");
      return;
    }
    show("rating");
    showClip();
  }

  async function submit() {
    if (busy || !mark || !state || !state.clip) return;
    busy = true;
    $("next").disabled = true;
    canvas.classList.add("busy");
    say("");
    try {
      const body = {
        clip_id: state.clip.id,
        valence: Math.round(mark.valence * 1e6) / 1e6,
        arousal: Math.round(mark.arousal * 1e6) / 1e6,
        plays: plays,
        response_ms: Math.max(0, Math.round(performance.now() - shownAt)),
      };
      const r = await api("POST", "/api/rating", body);
      if (r.ok) {
        state = r.data;
      } else {
        // Already stored (e.g. a double submit from another tab): resync with the server.
        say(r.data && r.data.message ? r.data.message : `error ${r.status}`);
        const s = await api("GET", "/api/state");
        if (s.ok) state = s.data;
      }
      render();
    } catch (e) {
      $("next").disabled = false;
      say("Could not reach the server; please try again.");
    } finally {
      busy = false;
      canvas.classList.remove("busy");
    }
  }

  async function start() {
    $("start").disabled = true;
    try {
      const r = await api("POST", "/api/session", { consent: true });
      if (!r.ok) { say(r.data ? r.data.message : `error ${r.status}`); $("start").disabled = false; return; }
      rememberToken(r.data.token);
      state = r.data;
      say("");
      render();
    } catch (e) {
      $("start").disabled = false;
      say("Could not reach the server; please try again.");
    }
  }

  async function init() {
    setupCanvas();
    $("agree").addEventListener("change", () => { $("start").disabled = !$("agree").checked; });
    $("start").addEventListener("click", start);
    $("next").addEventListener("click", submit);
    $("replay").addEventListener("click", play);
    try {
      const r = await api("GET", "/api/state");
      state = r.ok ? r.data : null;
    } catch (e) {
      state = null;
      say("Could not reach the server.");
    }
    render();
    document.body.dataset.ready = "1";
  }

  init();
})();

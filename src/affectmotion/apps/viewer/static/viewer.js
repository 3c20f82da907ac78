// affectmotion 3-D viewer: plays motions (world joint positions per frame, computed by the
// project's reader and forward kinematics) in an orbiting three.js view.
// A classic script, so it also runs from file://: the three.js modules come as source text
// (window.__affectmotionVendor, unmodified files) and are loaded as blob: modules whose
// imports are pointed at each other; the motions come in window.__affectmotionMotions.
// State for tests and the console: window.__affectmotionViewer.
"use strict";

(function () {
  const BACKGROUND = 0xfbfaf7;
  const SPEEDS = [0.25, 0.5, 1, 2];
  const COLOURS = { L: 0x2f6fb5, R: 0xc8572d, C: 0x33363d };

  const root = document.getElementById("viewer");
  const motions = window.__affectmotionMotions || [];
  const api = {
    ready: false, error: null, clip: -1, frame: 0, frames: 0, shown: 0,
    playing: true, speed: 1, follow: true,
  };
  window.__affectmotionViewer = api;

  function el(tag, props, parent) {
    const e = document.createElement(tag);
    Object.assign(e, props || {});
    if (parent) parent.appendChild(e);
    return e;
  }

  // ---------------------------------------------------------------- the page's parts
  const stage = el("div", { className: "am-stage" }, root);
  const canvas = el("canvas", { className: "am-canvas" }, stage);
  canvas.setAttribute("aria-label", "the motion, in 3-D: drag to orbit, wheel to zoom, right-drag to pan");
  const label = el("div", { className: "am-label" }, stage);
  const bar = el("div", { className: "am-bar" }, root);
  const play = el("button", { type: "button", className: "am-play", textContent: "Pause" }, bar);
  const scrub = el("input", { type: "range", className: "am-scrub", min: "0", max: "0", step: "1", value: "0" }, bar);
  scrub.setAttribute("aria-label", "frame");
  const frameText = el("span", { className: "am-frame", textContent: "–" }, bar);
  const speedBox = el("label", { className: "am-speed", textContent: "speed " }, bar);
  const speed = el("select", {}, speedBox);
  for (const s of SPEEDS) el("option", { value: String(s), textContent: s + "×", selected: s === 1 }, speed);
  const followBox = el("label", { className: "am-follow" }, bar);
  const follow = el("input", { type: "checkbox", checked: true }, followBox);
  followBox.appendChild(document.createTextNode(" follow"));
  const list = el("ul", { className: "am-files" }, root);
  const message = el("p", { className: "am-message", role: "status" }, root);
  el("p", {
    className: "am-hint",
    textContent: "Drag to orbit, wheel to zoom, right-drag (or shift-drag) to pan; space plays or pauses.",
  }, root);

  function fail(text) {
    api.error = text;
    message.textContent = text;
    message.classList.add("error");
  }

  // ---------------------------------------------------------------- three.js from source text
  function blobUrl(text) {
    return URL.createObjectURL(new Blob([text], { type: "text/javascript" }));
  }

  function relink(text, from, to, file) {
    const parts = text.split(from);
    if (parts.length < 2) throw new Error(file + ": no " + from + " to point at its module");
    return parts.join(to);
  }

  async function loadThree() {
    const src = window.__affectmotionVendor;
    if (!src) throw new Error("three.js is missing (vendor.js did not load)");
    const core = blobUrl(src["three.core.js"]);
    const mod = blobUrl(relink(src["three.module.js"], "'./three.core.js'", JSON.stringify(core), "three.module.js"));
    const addon = (file, links) => {
      let text = relink(src[file], "from 'three'", "from " + JSON.stringify(mod), file);
      for (const [from, to] of links) text = relink(text, from, JSON.stringify(to), file);
      return blobUrl(text);
    };
    const orbit = addon("OrbitControls.js", []);
    const gltf = addon("GLTFLoader.js", [
      ["'../utils/BufferGeometryUtils.js'", addon("BufferGeometryUtils.js", [])],
      ["'../utils/SkeletonUtils.js'", addon("SkeletonUtils.js", [])],
    ]);
    const THREE = await import(mod);
    const { OrbitControls } = await import(orbit);
    const { GLTFLoader } = await import(gltf);
    return { THREE, OrbitControls, GLTFLoader };
  }

  // ---------------------------------------------------------------- motions
  function bytesOf(b64) {
    const bin = atob(b64);
    const bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return bytes.buffer;
  }

  function sideOf(name) {
    if (/(^|[^a-z])(left|l)([^a-z]|$)|_L(_|$)|^Left|^l[A-Z]/.test(name)) return "L";
    if (/(^|[^a-z])(right|r)([^a-z]|$)|_R(_|$)|^Right|^r[A-Z]/.test(name)) return "R";
    return "C";
  }

  // The drawable parts of a motion: bones (parent, child, side) and the visible points.
  function prepare(m) {
    if (m._pos || m.kind === "gltf") return m;
    m._pos = new Float32Array(bytesOf(m.positions));
    const hidden = new Set(m.hidden || []);
    const sides = m.names.map(sideOf);
    m._bones = [];
    m._points = [];
    for (let j = 0; j < m.names.length; j++) {
      if (hidden.has(j)) continue;
      m._points.push(j);
      const p = m.parents[j];
      if (p < 0 || hidden.has(p)) continue;
      m._bones.push([p, j, sides[j] === "C" ? sides[p] : sides[j]]);
    }
    m._sides = sides;
    m._head = m.names.findIndex((n) => /head/i.test(n) && !/end/i.test(n));
    return m;
  }

  // A glTF file, posed by three.js: its scene, an AnimationMixer on its first animation, the
  // frame rate of its keyframes, and its skeleton's root, height and ground at the first frame.
  async function prepareGltf(m, THREE, GLTFLoader) {
    const g = await new GLTFLoader().parseAsync(bytesOf(m.gltf), "");
    const anim = g.animations[0];
    const mixer = new THREE.AnimationMixer(g.scene);
    mixer.clipAction(anim).play();
    const times = anim.tracks.length ? anim.tracks[0].times : [];
    const step = times.length > 1 ? times[1] - times[0] : 1 / 30;
    m.fps = 1 / step;
    m.frames = Math.max(1, Math.round(anim.duration / step) + 1);
    const bones = [];
    g.scene.traverse((o) => { if (o.isBone) bones.push(o); });
    if (!bones.length) g.scene.traverse((o) => { if (o !== g.scene) bones.push(o); });
    m._g = { scene: g.scene, mixer, bones };
    mixer.setTime(0);
    g.scene.updateMatrixWorld(true);
    const box = new THREE.Box3();
    for (const b of bones) box.expandByPoint(b.getWorldPosition(new THREE.Vector3()));
    m.height = box.max.y - box.min.y || 1;
    m.ground = box.min.y;
  }

  // ---------------------------------------------------------------- the scene
  async function start({ THREE, OrbitControls, GLTFLoader }) {
    for (const m of motions) {
      if (m.kind !== "gltf") continue;
      try {
        await prepareGltf(m, THREE, GLTFLoader);
      } catch (err) {
        m._error = m.name + ": three.js could not load it (" + err.message + ")";
      }
    }
    const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
    renderer.setPixelRatio(window.devicePixelRatio || 1);
    const scene = new THREE.Scene();
    scene.background = new THREE.Color(BACKGROUND);
    scene.add(new THREE.HemisphereLight(0xffffff, 0x8d8a80, 2.0));
    const sun = new THREE.DirectionalLight(0xffffff, 1.6);
    sun.position.set(0.5, 1, 0.8);
    scene.add(sun);
    const camera = new THREE.PerspectiveCamera(38, 16 / 9, 1, 1000);
    const controls = new OrbitControls(camera, canvas);
    const tmp = {
      a: new THREE.Vector3(), b: new THREE.Vector3(), d: new THREE.Vector3(),
      q: new THREE.Quaternion(), s: new THREE.Vector3(), m: new THREE.Matrix4(),
      up: new THREE.Vector3(0, 1, 0),
    };
    let grid = null, bones = null, joints = null, clip = null, model = null;
    let t = 0, last = performance.now(), followAt = null, lastFrame = -1;

    function resize() {
      const w = Math.max(1, stage.clientWidth), h = Math.max(1, Math.round(w * 9 / 16));
      renderer.setSize(w, h, false);
      camera.aspect = w / h;
      camera.updateProjectionMatrix();
    }
    new ResizeObserver(resize).observe(stage);
    resize();

    // A ground grid of cells `cell` wide, `n` cells each way from the centre, drawn as short
    // segments (one per cell edge): a long line that passes behind the camera may be dropped
    // by software WebGL, short ones only lose the piece that is behind.
    function groundGrid(cell, n) {
      const pts = [], cols = [], major = new THREE.Color(0x8a857a), minor = new THREE.Color(0xbdb8ad);
      for (let i = -n; i <= n; i++) {
        const c = i === 0 ? major : minor;
        for (let j = -n; j < n; j++) {
          pts.push(i * cell, 0, j * cell, i * cell, 0, (j + 1) * cell);
          pts.push(j * cell, 0, i * cell, (j + 1) * cell, 0, i * cell);
          for (let k = 0; k < 4; k++) cols.push(c.r, c.g, c.b);
        }
      }
      const g = new THREE.BufferGeometry();
      g.setAttribute("position", new THREE.Float32BufferAttribute(pts, 3));
      g.setAttribute("color", new THREE.Float32BufferAttribute(cols, 3));
      return new THREE.LineSegments(g, new THREE.LineBasicMaterial({ vertexColors: true }));
    }

    function dispose(obj) {
      if (!obj) return;
      scene.remove(obj);
      if (obj.geometry) obj.geometry.dispose();
      if (obj.material) obj.material.dispose();
    }

    // The point that carries the walk at frame k (a glTF clip is posed at k as well).
    function rootAt(k) {
      if (clip._g) {
        clip._g.mixer.setTime(k / clip.fps);
        clip._g.scene.updateMatrixWorld(true);
        return clip._g.bones[0].getWorldPosition(tmp.a).toArray();
      }
      const P = clip.names.length, r = (k * P + clip.root) * 3;
      return [clip._pos[r], clip._pos[r + 1], clip._pos[r + 2]];
    }

    function select(i) {
      if (i < 0 || i >= motions.length) return;
      if (motions[i]._error) return fail(motions[i]._error);
      clip = prepare(motions[i]);
      api.clip = i;
      api.frames = clip.frames;
      t = 0;
      lastFrame = -1;
      for (const li of list.children) li.classList.toggle("active", Number(li.dataset.i) === i);
      dispose(grid); dispose(bones); dispose(joints);
      if (model) scene.remove(model);
      bones = joints = model = null;
      const H = clip.height > 0 ? clip.height : 1;
      if (clip._g) {
        model = clip._g.scene;
        scene.add(model);
      } else {
        const mat = () => new THREE.MeshLambertMaterial({ color: 0xffffff });
        bones = new THREE.InstancedMesh(new THREE.CylinderGeometry(1, 1, 1, 10), mat(), Math.max(1, clip._bones.length));
        joints = new THREE.InstancedMesh(new THREE.SphereGeometry(1, 14, 10), mat(), Math.max(1, clip._points.length));
        clip._bones.forEach((b, k) => bones.setColorAt(k, new THREE.Color(COLOURS[b[2]])));
        clip._points.forEach((j, k) => joints.setColorAt(k, new THREE.Color(COLOURS[clip._sides[j]])));
        bones.count = clip._bones.length;
        joints.count = clip._points.length;
        scene.add(bones, joints);
      }
      grid = groundGrid(H / 2, 16);
      scene.add(grid);
      camera.near = H * 0.01;
      camera.far = H * 200;
      camera.updateProjectionMatrix();
      const r = rootAt(0);
      controls.target.set(r[0], clip.ground + 0.5 * H, r[2]);
      camera.position.set(r[0] + 1.9 * H, clip.ground + 0.95 * H, r[2] + 2.2 * H);
      controls.minDistance = H * 0.2;
      controls.maxDistance = H * 40;
      controls.update();
      followAt = [r[0], r[2]];
      scrub.max = String(clip.frames - 1);
      label.textContent = clip.name + " · " + clip.frames + " frames at " + clip.fps.toFixed(1) + " fps" +
        (clip.decimated > 1 ? " (1 frame in " + clip.decimated + " kept)" : "");
      message.textContent = "";
      message.classList.remove("error");
    }

    function pose(k) {
      if (!clip._g) posePoints(k);
      followRoot(rootAt(k), clip.height > 0 ? clip.height : 1);
    }

    function posePoints(k) {
      const P = clip.names.length, pos = clip._pos, o = k * P * 3, H = clip.height > 0 ? clip.height : 1;
      const rb = H * 0.012, rj = H * 0.018, rh = H * 0.05;
      clip._bones.forEach(([p, j], n) => {
        tmp.a.set(pos[o + 3 * p], pos[o + 3 * p + 1], pos[o + 3 * p + 2]);
        tmp.b.set(pos[o + 3 * j], pos[o + 3 * j + 1], pos[o + 3 * j + 2]);
        tmp.d.subVectors(tmp.b, tmp.a);
        const len = tmp.d.length();
        if (len > 0) tmp.q.setFromUnitVectors(tmp.up, tmp.d.divideScalar(len));
        tmp.s.set(rb, len, rb);
        tmp.a.add(tmp.b).multiplyScalar(0.5);
        tmp.m.compose(tmp.a, tmp.q, tmp.s);
        bones.setMatrixAt(n, tmp.m);
      });
      tmp.q.identity();
      clip._points.forEach((j, n) => {
        const r = j === clip._head ? rh : rj;
        tmp.a.set(pos[o + 3 * j], pos[o + 3 * j + 1], pos[o + 3 * j + 2]);
        tmp.s.set(r, r, r);
        tmp.m.compose(tmp.a, tmp.q, tmp.s);
        joints.setMatrixAt(n, tmp.m);
      });
      bones.instanceMatrix.needsUpdate = true;
      joints.instanceMatrix.needsUpdate = true;
      bones.computeBoundingSphere();
      joints.computeBoundingSphere();
    }

    // The camera follows the walker on the ground (the orbit the user chose is kept).
    function followRoot(r, H) {
      if (api.follow && followAt) {
        const dx = r[0] - followAt[0], dz = r[2] - followAt[1];
        camera.position.x += dx; camera.position.z += dz;
        controls.target.x += dx; controls.target.z += dz;
        controls.update();
      }
      followAt = [r[0], r[2]];
      const cell = H / 2;
      grid.position.set(Math.round(r[0] / cell) * cell, clip.ground, Math.round(r[2] / cell) * cell);
    }

    function frame(now) {
      requestAnimationFrame(frame);
      // (a frame's time stamp may be earlier than the clock read when the page started)
      const dt = Math.max(0, Math.min(0.25, (now - last) / 1000));
      last = now;
      if (!clip) return renderer.render(scene, camera);
      if (api.playing) t += dt * api.speed;
      const k = Math.max(0, Math.floor(t * clip.fps)) % clip.frames;
      if (k !== lastFrame) {
        pose(k);
        lastFrame = k;
        api.frame = k;
        api.shown++;
        scrub.value = String(k);
        frameText.textContent = (k + 1) + " / " + clip.frames;
      }
      renderer.render(scene, camera);
    }

    function setPlaying(on) {
      api.playing = on;
      play.textContent = on ? "Pause" : "Play";
    }
    play.addEventListener("click", () => setPlaying(!api.playing));
    scrub.addEventListener("input", () => {
      if (clip) t = (Number(scrub.value) + 0.5) / clip.fps;
    });
    speed.addEventListener("change", () => { api.speed = Number(speed.value); });
    follow.addEventListener("change", () => { api.follow = follow.checked; });
    document.addEventListener("keydown", (ev) => {
      if (ev.key !== " " || ["INPUT", "SELECT", "BUTTON"].includes(ev.target.tagName)) return;
      ev.preventDefault();
      setPlaying(!api.playing);
    });
    motions.forEach((m, i) => {
      const li = el("li", {}, list);
      li.dataset.i = String(i);
      el("button", { type: "button", textContent: m.name, onclick: () => select(i) }, li);
    });
    api.select = select;
    api.camera = () => ({
      position: camera.position.toArray(), target: controls.target.toArray(),
      grid: grid && grid.position.toArray(), root: clip && lastFrame >= 0 ? rootAt(lastFrame) : null,
    });
    api.setPlaying = setPlaying;
    if (!motions.length) fail("no motions to show");
    else select(0);
    api.ready = true;
    requestAnimationFrame(frame);
  }

  loadThree().then(start).catch((err) => fail("the 3-D view could not start: " + err.message));
})();

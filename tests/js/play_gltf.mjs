// Validate glTF files with the Khronos glTF-Validator, play them through three.js as an
// application would, and print what it shows.
//
//   node tests/js/play_gltf.mjs FILE.glb|FILE.gltf ...
//
// Each file is validated (gltf-validator's validateBytes: the report's error, warning, info and
// hint counts and its messages), then parsed by GLTFLoader; its first animation is played by an
// AnimationMixer on the scene and at every keyframe's time the world position of every joint
// node (the skin's bones, in the file's node order) is read after updateMatrixWorld. Prints one
// JSON array, one object per file: {validation, names, frames, frame_time, tracks, finite,
// skinned (bones of the skinned meshes), positions: [frame][joint][xyz], vertices: [first,
// last frame][vertex][xyz] (the skinned mesh as drawn)}.
// Exits non-zero on a file three.js cannot parse. Used by tests/test_gltf.py; three and
// gltf-validator come from tests/js/package.json.
import { readFileSync } from "node:fs";
import validator from "gltf-validator";
import { AnimationMixer, LoopOnce, Vector3 } from "three";
import { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";

// three's FileLoader (which reads a .gltf's data-URI buffer through fetch) reports progress
// with the browser's ProgressEvent, which node lacks
globalThis.ProgressEvent ??= class ProgressEvent extends Event {
  constructor(type, init = {}) {
    super(type);
    Object.assign(this, init);
  }
};

function parse(data) {
  return new Promise((resolve, reject) => new GLTFLoader().parse(data, "", resolve, reject));
}

const out = [];
for (const path of process.argv.slice(2)) {
  const bytes = readFileSync(path);
  const report = await validator.validateBytes(new Uint8Array(bytes), { uri: path });
  const { numErrors, numWarnings, numInfos, numHints, messages } = report.issues;
  const buffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
  const gltf = await parse(path.endsWith(".glb") ? buffer : bytes.toString("utf8"));
  const nodes = await gltf.parser.getDependencies("node");
  const scene = gltf.scene;
  const clip = gltf.animations[0];
  const times = clip ? clip.tracks[0].times : [0];
  const mixer = new AnimationMixer(scene);
  if (clip) {
    const action = mixer.clipAction(clip);
    action.setLoop(LoopOnce, 1);
    action.clampWhenFinished = true; // the last frame stays, it does not wrap to the first
    action.play();
  }
  const joints = nodes.filter((n) => n.isBone);
  const meshes = [];
  scene.traverse((o) => {
    if (o.isSkinnedMesh) meshes.push(o);
  });
  const positions = [];
  const vertices = []; // the skinned meshes' vertices (world) at the first and the last frame
  const v = new Vector3();
  for (let f = 0; f < times.length; f++) {
    mixer.setTime(times[f]);
    scene.updateMatrixWorld(true);
    positions.push(joints.map((b) => b.getWorldPosition(v).toArray()));
    if (f === 0 || f === times.length - 1) {
      const shown = [];
      for (const m of meshes) {
        for (let i = 0; i < m.geometry.attributes.position.count; i++) {
          shown.push(m.getVertexPosition(i, v).applyMatrix4(m.matrixWorld).toArray());
        }
      }
      vertices.push(shown);
    }
  }
  let finite = true;
  for (const t of clip ? clip.tracks : []) for (const x of t.values) if (!Number.isFinite(x)) finite = false;
  const skinned = meshes.reduce((n, m) => n + m.skeleton.bones.length, 0);
  out.push({
    path,
    validation: { numErrors, numWarnings, numInfos, numHints, messages },
    names: joints.map((b) => gltf.parser.json.nodes[gltf.parser.associations.get(b).nodes].name),
    frames: clip ? times.length : 0,
    frame_time: times.length > 1 ? times[1] - times[0] : null,
    tracks: clip ? clip.tracks.length : 0,
    finite,
    skinned,
    positions,
    vertices,
  });
}
console.log(JSON.stringify(out));

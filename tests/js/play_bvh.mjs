// Play BVH files through three.js as an application would, and print what it shows.
//
//   node tests/js/play_bvh.mjs FILE.bvh ...
//
// Each file is parsed by BVHLoader, its clip played by an AnimationMixer on the skeleton's root
// bone, and at every keyframe's time the world position of every bone (end sites included) is
// read after updateMatrixWorld. Prints one JSON array, one object per file:
// {names, frames, frame_time, positions: [frame][bone][x, y, z]}. Exits non-zero on a file
// three.js cannot parse. Used by tests/test_threejs.py; three comes from tests/js/package.json.
import { readFileSync } from "node:fs";
import { AnimationMixer, LoopOnce, Vector3 } from "three";
import { BVHLoader } from "three/examples/jsm/loaders/BVHLoader.js";

const out = [];
for (const path of process.argv.slice(2)) {
  const { skeleton, clip } = new BVHLoader().parse(readFileSync(path, "utf8"));
  const bones = skeleton.bones;
  const root = bones[0];
  const mixer = new AnimationMixer(root);
  const action = mixer.clipAction(clip);
  action.setLoop(LoopOnce, 1);
  action.clampWhenFinished = true; // the last frame stays, it does not wrap to the first
  action.play();
  const times = clip.tracks[0].times;
  const positions = [];
  const v = new Vector3();
  for (let f = 0; f < times.length; f++) {
    mixer.setTime(times[f]);
    root.updateMatrixWorld(true);
    positions.push(bones.map((b) => b.getWorldPosition(v).toArray()));
  }
  let finite = true;
  for (const t of clip.tracks) for (const x of t.values) if (!Number.isFinite(x)) finite = false;
  out.push({
    path,
    names: bones.map((b) => b.name),
    frames: times.length,
    frame_time: times.length > 1 ? times[1] - times[0] : null,
    finite,
    positions,
  });
}
console.log(JSON.stringify(out));

#!/usr/bin/env node
// Loads a .glb with three.js's GLTFLoader (npm three, installed by tools/setup.sh into
// tools/node_modules): the loader every three.js-based viewer uses. Prints what it built as
// JSON: scene-graph nodes, point count, meshes, animations and their durations, cameras, and
// the keys of the scene's extras. Exit code 1 when the loader fails.
import { readFileSync } from 'node:fs';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';

const file = process.argv[2];
if (!file) {
  console.error('usage: tools/three_load.mjs FILE.glb');
  process.exit(2);
}
const buf = readFileSync(file);
const data = buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.byteLength);
new GLTFLoader().parse(
  data,
  '',
  (gltf) => {
    let nodes = 0;
    let points = 0;
    let meshes = 0;
    gltf.scene.traverse((o) => {
      nodes += 1;
      if (o.isPoints) points += o.geometry.attributes.position.count;
      if (o.isMesh) meshes += 1;
    });
    console.log(JSON.stringify({
      nodes,
      points,
      meshes,
      animations: gltf.animations.map((a) => ({ duration: a.duration, tracks: a.tracks.length })),
      cameras: gltf.cameras.length,
      extras: Object.keys(gltf.scene.userData || {}),
    }));
  },
  (e) => {
    console.error(`three.js GLTFLoader: ${e && e.message ? e.message : e}`);
    process.exit(1);
  },
);

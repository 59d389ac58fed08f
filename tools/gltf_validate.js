#!/usr/bin/env node
// Runs the Khronos glTF Validator (npm gltf-validator, installed by tools/setup.sh into
// tools/node_modules) on a .glb/.gltf file and prints its issue counts and first messages as
// JSON. Exit code 0 when it ran (the counts say whether the file is valid), 2 when it could not.
const path = require('path');
const fs = require('fs');
const validator = require(path.join(__dirname, 'node_modules', 'gltf-validator'));
const file = process.argv[2];
if (!file) {
  console.error('usage: tools/gltf_validate.js FILE.glb');
  process.exit(2);
}
const data = new Uint8Array(fs.readFileSync(file));
validator
  .validateBytes(data, { maxIssues: 100 })
  .then((r) => {
    console.log(JSON.stringify({
      errors: r.issues.numErrors,
      warnings: r.issues.numWarnings,
      infos: r.issues.numInfos,
      hints: r.issues.numHints,
      messages: r.issues.messages.slice(0, 20),
      info: r.info,
    }));
  })
  .catch((e) => {
    console.error(String(e));
    process.exit(2);
  });

// Validates binary glTF files with the Khronos glTF-Validator (npm `gltf-validator`) and
// prints one JSON line per file: {"file", "errors", "warnings", "infos", "hints",
// "messages"} (messages: every issue but the hints, as the validator words them).
// Exits 1 when a file has an error or cannot be read, 2 on wrong usage.
//
//   node validate.cjs NODE_MODULES_DIR FILE.glb...
//
// tests/gltf_export.rs runs it; .ci/run installs the validator (package.json and
// package-lock.json beside this file) into target/gltf-validator/node_modules.
'use strict';
const fs = require('fs');
const path = require('path');

async function main() {
  const [modules, ...files] = process.argv.slice(2);
  if (!modules || files.length === 0) {
    console.error('usage: node validate.cjs NODE_MODULES_DIR FILE.glb...');
    return 2;
  }
  const validator = require(path.resolve(modules, 'gltf-validator'));
  let failed = false;
  for (const file of files) {
    let report;
    try {
      const bytes = new Uint8Array(fs.readFileSync(file));
      report = await validator.validateBytes(bytes, {
        uri: path.basename(file),
        maxIssues: 0,
        // A .glb of fitroom's has no external resources.
        externalResourceFunction: (uri) => Promise.reject(new Error(`external resource ${uri}`)),
      });
    } catch (e) {
      console.log(JSON.stringify({ file, errors: 1, messages: [`cannot validate: ${e}`] }));
      failed = true;
      continue;
    }
    const issues = report.issues;
    const messages = issues.messages
      .filter((m) => m.severity < 3)
      .map((m) => `${['error', 'warning', 'info'][m.severity]} ${m.code} ${m.pointer || ''}: ${m.message}`);
    console.log(JSON.stringify({
      file,
      errors: issues.numErrors,
      warnings: issues.numWarnings,
      infos: issues.numInfos,
      hints: issues.numHints,
      messages,
    }));
    if (issues.numErrors > 0) failed = true;
  }
  return failed ? 1 : 0;
}

main().then((code) => process.exit(code), (e) => {
  console.error(e);
  process.exit(1);
});

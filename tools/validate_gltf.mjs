// Validates glTF 2.0 / GLB files with the Khronos glTF-Validator (npm `gltf-validator`).
//
// Usage: node tools/validate_gltf.mjs [--max-warnings N] FILE...
// Prints one JSON line per file: {"file", "errors", "warnings", "infos", "hints", "messages":[...]}
// (messages lists every issue of severity error or warning, with code, pointer and message).
// Exit status: 0 when every file has 0 errors and at most N warnings (default 0), 1 otherwise,
// 2 on a usage error or an unreadable file. Install once with `npm ci` in tools/.
import fs from 'node:fs';
import path from 'node:path';
import validator from 'gltf-validator';

const args = process.argv.slice(2);
let maxWarnings = 0;
const files = [];
for (let i = 0; i < args.length; i++) {
  if (args[i] === '--max-warnings') {
    maxWarnings = Number(args[++i]);
    if (!Number.isInteger(maxWarnings) || maxWarnings < 0) {
      console.error('--max-warnings needs a non-negative integer');
      process.exit(2);
    }
  } else {
    files.push(args[i]);
  }
}
if (files.length === 0) {
  console.error('usage: node tools/validate_gltf.mjs [--max-warnings N] FILE...');
  process.exit(2);
}

let failed = false;
for (const file of files) {
  let bytes;
  try {
    bytes = new Uint8Array(fs.readFileSync(file));
  } catch (err) {
    console.error(`cannot read ${file}: ${err.message}`);
    process.exit(2);
  }
  const report = await validator.validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues: 200,
    // External buffers and images are not part of our GLB files: refuse them.
    externalResourceFunction: (uri) => Promise.reject(new Error(`external resource ${uri} not allowed`)),
  });
  const issues = report.issues;
  const messages = issues.messages
    .filter((m) => m.severity <= 1)
    .map((m) => ({ code: m.code, severity: m.severity === 0 ? 'error' : 'warning', pointer: m.pointer, message: m.message }));
  console.log(JSON.stringify({
    file,
    errors: issues.numErrors,
    warnings: issues.numWarnings,
    infos: issues.numInfos,
    hints: issues.numHints,
    messages,
  }));
  if (issues.numErrors > 0 || issues.numWarnings > maxWarnings) failed = true;
}
process.exit(failed ? 1 : 0);

// Validates GLB files with Khronos' glTF validator (the npm package gltf-validator, installed
// by scripts/setup into .node/) and prints one JSON line per file: its counts of errors,
// warnings, infos and hints, and the messages. Exits 0; the caller judges the counts.
// Usage: node tests/gltf_validate.js FILE...
const path = require("path");
const fs = require("fs");
const validator = require(path.join(__dirname, "..", ".node", "node_modules", "gltf-validator"));

(async () => {
  for (const file of process.argv.slice(2)) {
    const report = await validator.validateBytes(new Uint8Array(fs.readFileSync(file)));
    const issues = report.issues;
    console.log(JSON.stringify({
      file,
      errors: issues.numErrors,
      warnings: issues.numWarnings,
      infos: issues.numInfos,
      hints: issues.numHints,
      messages: issues.messages.map((m) => `${m.code} ${m.message} ${m.pointer || ""}`),
    }));
  }
})().catch((e) => {
  console.error(e);
  process.exit(1);
});

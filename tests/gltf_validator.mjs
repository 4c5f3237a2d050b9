// Run the Khronos glTF-Validator (npm "gltf-validator") on files; print one JSON array
// of reports, in argument order. External resources resolve beside each file.
// Usage: node tests/gltf_validator.mjs FILE...
import fs from "node:fs";
import path from "node:path";
import { createRequire } from "node:module";

const require = createRequire(import.meta.url);
const validator = require(path.resolve(path.dirname(new URL(import.meta.url).pathname), "..", "node_modules", "gltf-validator"));

const reports = [];
for (const file of process.argv.slice(2)) {
  const dir = path.dirname(path.resolve(file));
  const report = await validator.validateBytes(new Uint8Array(fs.readFileSync(file)), {
    uri: path.basename(file),
    maxIssues: 0,
    externalResourceFunction: (uri) =>
      new Promise((resolve, reject) => {
        fs.readFile(path.resolve(dir, decodeURIComponent(uri)), (err, data) => (err ? reject(err.toString()) : resolve(data)));
      }),
  });
  reports.push(report);
}
process.stdout.write(JSON.stringify(reports));

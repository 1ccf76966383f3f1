// Validates MCAP messages against Foxglove's official JSON schemas (npm @foxglove/schemas) with
// ajv. Input: a JSON file [{"schema": "foxglove.X", "topic": "/t", "data": {...}}, ...].
// Prints one line per failure and exits 1 if any; used by tests/foxglove.rs.
//   Usage: NODE_PATH=.../node_modules node tools/check_foxglove.cjs MESSAGES.json
"use strict";
const fs = require("fs");
const Ajv = require("ajv");
const schemas = require("@foxglove/schemas/jsonschema");
const ajv = new Ajv({ allErrors: true, strict: false });
const messages = JSON.parse(fs.readFileSync(process.argv[2], "utf8"));
let failures = 0;
const checked = {};
for (const m of messages) {
  const name = m.schema.replace(/^foxglove\./, "");
  const schema = schemas[name];
  if (!schema) {
    console.log(`${m.topic}: no official schema named ${m.schema}`);
    failures++;
    continue;
  }
  const validate = ajv.compile(schema);
  if (!validate(m.data)) {
    console.log(`${m.topic} (${m.schema}): ${ajv.errorsText(validate.errors)}`);
    failures++;
  }
  checked[m.schema] = (checked[m.schema] || 0) + 1;
}
console.log(JSON.stringify(checked));
process.exit(failures ? 1 : 0);

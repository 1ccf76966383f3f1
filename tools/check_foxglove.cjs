// Validates MCAP messages against Foxglove's official JSON schemas (npm @foxglove/schemas) with
// ajv, protobuf messages decoded first by protobufjs. Input: a JSON file [{"schema": "foxglove.X",
// "topic": "/t", "data": {...}} or {"schema", "topic", "encoding": "protobuf", "descriptor",
// "message"}, ...].
// Prints one line per failure and exits 1 if any; used by tests/foxglove.rs.
//   Usage: NODE_PATH=.../node_modules node tools/check_foxglove.cjs MESSAGES.json
"use strict";
const fs = require("fs");
const Ajv = require("ajv");
const schemas = require("@foxglove/schemas/jsonschema");
const ajv = new Ajv({ allErrors: true, strict: false });
const protobuf = require("protobufjs");
const descriptor = require("protobufjs/ext/descriptor");
const messages = JSON.parse(fs.readFileSync(process.argv[2], "utf8"));
let failures = 0;
const checked = {};
// A protobuf message ({"encoding": "protobuf", "descriptor": base64 FileDescriptorSet, "message":
// base64 bytes}) decoded with the schema its log carries, as Foxglove decodes it: bytes as
// base64, google.protobuf.Timestamp as Foxglove's time ({sec, nsec}).
function decoded(m) {
  const set = descriptor.FileDescriptorSet.decode(Buffer.from(m.descriptor, "base64"));
  const type = protobuf.Root.fromDescriptor(set).lookupType(m.schema);
  const object = type.toObject(type.decode(Buffer.from(m.message, "base64")), {
    longs: Number, bytes: String, defaults: true,
  });
  if (object.timestamp) {
    object.timestamp = { sec: object.timestamp.seconds, nsec: object.timestamp.nanos };
  }
  return object;
}
for (const m of messages) {
  if (m.encoding === "protobuf") {
    try {
      m.data = decoded(m);
    } catch (e) {
      console.log(`${m.topic} (${m.schema}): does not decode with its schema (${e.message})`);
      failures++;
      continue;
    }
  }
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

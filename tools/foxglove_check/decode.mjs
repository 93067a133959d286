// Decode every message of an MCAP bag with Foxglove's TypeScript readers (@mcap/core +
// @foxglove/rosmsg2-serialization, what the Foxglove app runs) and report per-topic counts,
// decode errors, the largest |log time - header stamp|, the bag's time span and, given a
// Foxglove layout, which of its topics and message paths the bag lacks.
//   cd tools/foxglove_check && npm install && node decode.mjs BAG.mcap [LAYOUT.json]
import { McapIndexedReader } from "@mcap/core";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import { parse } from "@foxglove/rosmsg";
import { decompress } from "fzstd";
import { open, readFile } from "node:fs/promises";

const [path, layoutPath] = process.argv.slice(2);
const fh = await open(path, "r");
const readable = {
  size: async () => BigInt((await fh.stat()).size),
  read: async (offset, length) => {
    const buf = Buffer.alloc(Number(length));
    await fh.read(buf, 0, Number(length), Number(offset));
    return buf;
  },
};
const reader = await McapIndexedReader.Initialize({
  readable, decompressHandlers: { zstd: (data, size) => decompress(data, new Uint8Array(Number(size))) },
});
const readers = new Map();
for (const [id, ch] of reader.channelsById) {
  const schema = reader.schemasById.get(ch.schemaId);
  const defs = parse(new TextDecoder().decode(schema.data), { ros2: true });
  readers.set(id, { topic: ch.topic, r: new MessageReader(defs) });
}
const counts = {}; let errors = 0; let maxSkew = 0n; const first = {};
let sample = {}; let startNs = null; let endNs = null;
for await (const m of reader.readMessages()) {
  const { topic, r } = readers.get(m.channelId);
  if (startNs === null || m.logTime < startNs) startNs = m.logTime;
  if (endNs === null || m.logTime > endNs) endNs = m.logTime;
  try {
    const msg = r.readMessage(m.data);
    counts[topic] = (counts[topic] ?? 0) + 1;
    first[topic] ??= msg;
    if ((topic === "/tf" || topic === "/tf_static") && !sample[topic]) sample[topic] = msg.transforms.map(t => `${t.header.frame_id}->${t.child_frame_id}`).join(", ");
    if (topic === "/robot_description" && !sample.urdf) sample.urdf = msg.data.slice(0, 60).replace(/\n/g, " ");
    const stamp = msg.header?.stamp ?? msg.clock ?? msg.transforms?.[0]?.header.stamp ?? msg.markers?.[0]?.header.stamp;
    if (stamp) {
      const ns = BigInt(stamp.sec) * 1000000000n + BigInt(stamp.nanosec ?? stamp.nsec);
      const d = m.logTime > ns ? m.logTime - ns : ns - m.logTime;
      if (d > maxSkew) maxSkew = d;
    }
  } catch (e) { errors++; if (errors < 3) console.error(topic, e.message); }
}

// A Foxglove message path "/topic.a.b[0].c" on a decoded message: its value, or undefined.
function resolve(msg, path) {
  let value = msg;
  for (const [, name, index] of path.matchAll(/\.?([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?/g)) {
    if (value === undefined || value === null) return undefined;
    value = value[name];
    if (index !== undefined) value = value?.[Number(index)];
  }
  return value;
}
const layout = { missingTopics: [], missingPaths: [], checkedPaths: 0 };
if (layoutPath) {
  const config = JSON.parse(await readFile(layoutPath, "utf8")).configById;
  const topicOf = (value) => Object.keys(counts).concat(Object.keys(first))
    .filter((t) => value === t || value.startsWith(`${t}.`)).sort((a, b) => b.length - a.length)[0];
  for (const panel of Object.values(config)) {
    for (const topic of Object.keys(panel.topics ?? {})) {
      if (!counts[topic]) layout.missingTopics.push(topic);
    }
    for (const { value } of panel.paths ?? []) {
      layout.checkedPaths++;
      const topic = topicOf(value);
      if (!topic) { layout.missingTopics.push(value.split(".")[0]); continue; }
      const got = resolve(first[topic], value.slice(topic.length));
      if (typeof got !== "number") layout.missingPaths.push(value);
    }
  }
}
const total = Object.values(counts).reduce((a, b) => a + b, 0);
console.log(JSON.stringify({ path, total, errors, maxSkewNs: maxSkew.toString(),
  startNs: String(startNs), endNs: String(endNs), counts, sample, layout }));

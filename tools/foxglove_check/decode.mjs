// Decode every message of an MCAP bag with Foxglove's TypeScript readers (@mcap/core +
// @foxglove/rosmsg2-serialization, what the Foxglove app runs) and report per-topic counts,
// decode errors and the largest |log time - header stamp|.
//   cd tools/foxglove_check && npm install && node decode.mjs ../../bags/crater-mars/crater-mars_0.mcap
import { McapIndexedReader } from "@mcap/core";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import { parse } from "@foxglove/rosmsg";
import { decompress } from "fzstd";
import { open } from "node:fs/promises";

const path = process.argv[2];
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
const counts = {}; let errors = 0; let maxSkew = 0n; const lastByTopic = {};
let sample = {};
for await (const m of reader.readMessages()) {
  const { topic, r } = readers.get(m.channelId);
  try {
    const msg = r.readMessage(m.data);
    counts[topic] = (counts[topic] ?? 0) + 1;
    if (topic === "/tf" && !sample.tf) sample.tf = msg.transforms.map(t => `${t.header.frame_id}->${t.child_frame_id}`).join(", ");
    if (topic === "/robot_description" && !sample.urdf) sample.urdf = msg.data.slice(0, 60).replace(/\n/g, " ");
    const stamp = msg.header?.stamp ?? msg.clock ?? msg.transforms?.[0]?.header.stamp ?? msg.markers?.[0]?.header.stamp;
    if (stamp) {
      const ns = BigInt(stamp.sec) * 1000000000n + BigInt(stamp.nanosec ?? stamp.nsec);
      const d = m.logTime > ns ? m.logTime - ns : ns - m.logTime;
      if (d > maxSkew) maxSkew = d;
    }
  } catch (e) { errors++; if (errors < 3) console.log(topic, e.message); }
}
const total = Object.values(counts).reduce((a, b) => a + b, 0);
console.log(JSON.stringify({ path, total, errors, maxSkewNs: maxSkew.toString(), counts, sample }));

// Watch a live Foxglove WebSocket server as the Foxglove app does (@foxglove/ws-protocol's
// client over the `ws` package): the server's time broadcasts and the messages of the given
// topics, decoded with @foxglove/rosmsg2-serialization. The subprotocols offered are the
// Foxglove SDK's (the only one foxglove-sdk 0.30's server accepts) and the client's own
// foxglove.websocket.v1 (the same frames).
//   node live.mjs ws://127.0.0.1:8765 SECONDS [TOPIC ...]
// Prints one JSON line: {times: [ns...], monotonic, counts, errors, channels}.
import wsProtocol from "@foxglove/ws-protocol";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import { parse } from "@foxglove/rosmsg";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;   // a CommonJS package

const [url, seconds, ...wanted] = process.argv.slice(2);
console.error("client ready");   // modules loaded: a caller may start the server now
const deadline = Date.now() + Number(seconds) * 1000;
let client;
for (;;) {          // the server may not be up yet
  try {
    const ws = new WebSocket(url, ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
    await new Promise((resolve, reject) => { ws.once("open", resolve); ws.once("error", reject); });
    client = new FoxgloveClient({ ws });
    break;
  } catch (e) {
    if (Date.now() > deadline) { console.log(JSON.stringify({ error: `no server: ${e.message}` })); process.exit(1); }
    await new Promise((r) => setTimeout(r, 200));
  }
}
const times = []; const counts = {}; let errors = 0; const channels = {}; const readers = new Map();
client.on("time", ({ timestamp }) => times.push(timestamp.toString()));
client.on("advertise", (list) => {
  for (const ch of list) {
    channels[ch.topic] = ch.schemaName;
    if (wanted.includes(ch.topic)) {
      const reader = new MessageReader(parse(ch.schema, { ros2: true }));
      readers.set(client.subscribe(ch.id), { topic: ch.topic, reader });
    }
  }
});
client.on("message", ({ subscriptionId, data }) => {
  const sub = readers.get(subscriptionId);
  try {
    sub.reader.readMessage(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
    counts[sub.topic] = (counts[sub.topic] ?? 0) + 1;
  } catch (e) { errors++; }
});
client.on("close", () => finish());
const timer = setTimeout(() => finish(), Math.max(0, deadline - Date.now()));
let done = false;
function finish() {
  if (done) return; done = true; clearTimeout(timer);
  const ns = times.map(BigInt);
  const monotonic = ns.every((t, i) => i === 0 || t >= ns[i - 1]);
  console.log(JSON.stringify({ times, monotonic, counts, errors, channels }));
  try { client.close(); } catch (e) { /* already closed */ }
  process.exit(0);
}

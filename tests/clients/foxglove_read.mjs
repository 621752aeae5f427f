// Reads a pegbot recording with the MCAP and ROS 2 decoders Foxglove's own apps use
// (@mcap/core, @mcap/support, @foxglove/rosmsg, @foxglove/rosmsg2-serialization) and prints
// what a viewer would see, as JSON: the metadata records, each topic's schema and message
// count, and the first message of each topic decoded (byte arrays left out; 64-bit times as
// strings, beyond a JavaScript number).
// Usage: node foxglove_read.mjs RUN.mcap
import { open } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import { FileHandleReadable } from "@mcap/nodejs";
import { loadDecompressHandlers } from "@mcap/support";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";

const handle = await open(process.argv[2], "r");
const reader = await McapIndexedReader.Initialize({
  readable: new FileHandleReadable(handle),
  decompressHandlers: await loadDecompressHandlers(),
});
const metadata = {};
for await (const m of reader.readMetadata()) metadata[m.name] = Object.fromEntries(m.metadata);
const readers = new Map();
const topics = {};
for (const [id, channel] of reader.channelsById) {
  const schema = reader.schemasById.get(channel.schemaId);
  readers.set(id, new MessageReader(parse(new TextDecoder().decode(schema.data), { ros2: true })));
  topics[channel.topic] = { schema: schema.name, encoding: channel.messageEncoding, count: 0, metadata: Object.fromEntries(channel.metadata) };
}
const plain = (v) =>
  ArrayBuffer.isView(v) ? { bytes: v.length } : typeof v === "bigint" ? String(v) : v;
const firstLog = { ns: null };
for await (const message of reader.readMessages()) {
  const channel = reader.channelsById.get(message.channelId);
  const topic = topics[channel.topic];
  if (topic.count === 0) {
    const decoded = readers.get(message.channelId).readMessage(message.data);
    topic.first = JSON.parse(JSON.stringify(decoded, (_, v) => plain(v)));
    topic.first_log_time_ns = String(message.logTime);
  }
  if (firstLog.ns === null || message.logTime < firstLog.ns) firstLog.ns = message.logTime;
  topic.count += 1;
}
await handle.close();
console.log(JSON.stringify({ metadata, topics, first_log_time_ns: String(firstLog.ns) }));

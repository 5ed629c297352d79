// Decodes every message of one .mcap with Foxglove's libraries; prints counts and samples as JSON.
// Set up once with `npm install` in this directory (test_scene.py skips the check otherwise).
import { McapIndexedReader } from "@mcap/core";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import { decompress } from "fzstd";
import { open } from "node:fs/promises";

const file = await open(process.argv[2], "r");
const readable = {
  size: async () => BigInt((await file.stat()).size),
  read: async (offset, length) => {
    const buf = new Uint8Array(Number(length));
    await file.read(buf, 0, Number(length), Number(offset));
    return buf;
  },
};
const reader = await McapIndexedReader.Initialize({
  readable,
  decompressHandlers: { zstd: (data, size) => decompress(data, new Uint8Array(Number(size))) },
});
const readers = new Map();
for (const [id, ch] of reader.channelsById) {
  const schema = reader.schemasById.get(ch.schemaId);
  const defs = parse(new TextDecoder().decode(schema.data), { ros2: true });
  readers.set(id, new MessageReader(defs));
}
const counts = {};
const samples = {};
for await (const msg of reader.readMessages()) {
  const ch = reader.channelsById.get(msg.channelId);
  const decoded = readers.get(msg.channelId).readMessage(msg.data);
  counts[ch.topic] = (counts[ch.topic] ?? 0) + 1;
  samples[ch.topic] ??= decoded;
}
const tf = samples["/tf_static"]?.transforms?.map((t) => t.child_frame_id);
const markers = samples["/maze/markers"]?.markers;
console.log(JSON.stringify({ counts, tf_static_children: tf,
  marker_namespaces: markers && [...new Set(markers.map((m) => m.ns))],
  first_tf: samples["/tf"]?.transforms?.[0]?.transform }));

// Read an MCAP bag with the libraries Foxglove itself uses (@mcap/core, @foxglove/rosmsg,
// @foxglove/rosmsg2-serialization, @foxglove/wasm-zstd) and print a JSON report on stdout:
// per topic its schema, message count and decode failures, and the TF tree of /tf and /tf_static.
// Usage: node check_bag.mjs FILE.mcap
import { open } from "node:fs/promises";
import { createRequire } from "node:module";
import { McapIndexedReader } from "@mcap/core";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";

const require = createRequire(import.meta.url);
const zstd = require("@foxglove/wasm-zstd");

async function main(path) {
  await zstd.isLoaded;
  const handle = await open(path, "r");
  const size = BigInt((await handle.stat()).size);
  const readable = {
    size: async () => size,
    read: async (offset, length) => {
      const buffer = new Uint8Array(Number(length));
      await handle.read(buffer, 0, Number(length), Number(offset));
      return buffer;
    },
  };
  const reader = await McapIndexedReader.Initialize({
    readable,
    decompressHandlers: { zstd: (data, decompressedSize) => zstd.decompress(data, Number(decompressedSize)) },
  });
  const readers = new Map();
  const topics = {};
  for (const [id, channel] of reader.channelsById) {
    const schema = reader.schemasById.get(channel.schemaId);
    const entry = { schema: schema ? schema.name : null, encoding: schema ? schema.encoding : null,
                    messageEncoding: channel.messageEncoding, count: 0, failures: 0, firstError: null };
    topics[channel.topic] = entry;
    if (schema && schema.encoding === "ros2msg" && channel.messageEncoding === "cdr") {
      try {
        const text = new TextDecoder().decode(schema.data);
        readers.set(id, new MessageReader(parse(text, { ros2: true })));
      } catch (error) {
        entry.firstError = `schema: ${error.message}`;
      }
    }
  }
  const edges = new Map();
  for await (const message of reader.readMessages()) {
    const channel = reader.channelsById.get(message.channelId);
    const entry = topics[channel.topic];
    entry.count += 1;
    const messageReader = readers.get(message.channelId);
    if (!messageReader) {
      entry.failures += 1;
      continue;
    }
    let decoded;
    try {
      decoded = messageReader.readMessage(message.data);
    } catch (error) {
      entry.failures += 1;
      entry.firstError = entry.firstError ?? error.message;
      continue;
    }
    if ((channel.topic.endsWith("/tf") || channel.topic.endsWith("/tf_static")) && decoded.transforms) {
      for (const t of decoded.transforms) edges.set(t.child_frame_id, t.header.frame_id);
    }
  }
  await handle.close();
  const children = [...edges.keys()];
  const parents = new Set(edges.values());
  const roots = [...parents].filter((p) => !edges.has(p));
  process.stdout.write(JSON.stringify({ topics, tf: { parents: Object.fromEntries(edges), children, roots } }) + "\n");
}

main(process.argv[2]).catch((error) => {
  process.stderr.write(`check_bag: ${error.stack ?? error}\n`);
  process.exit(1);
});

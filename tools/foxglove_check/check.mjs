#!/usr/bin/env node
// Foxglove-compatibility check for rosbag2 MCAP files.
//
// Opens an .mcap with the same libraries Foxglove uses (@mcap/core McapIndexedReader,
// @foxglove/rosmsg, @foxglove/rosmsg2-serialization, @foxglove/wasm-zstd), parses every
// ros2msg schema, decodes EVERY message, and compares per-topic counts with the MCAP
// Statistics record and (if present) the rosbag2 metadata.yaml next to the bag.
//
// Usage: node check.mjs <file.mcap> [--metadata path/to/metadata.yaml] [--no-metadata]
//                                   [--show topic1,topic2,...]
// Exit code 0 = everything decoded and counts match; 1 = any failure.

import { open, readFile, access } from "node:fs/promises";
import { dirname, join } from "node:path";
import { inspect } from "node:util";
import { createRequire } from "node:module";

import { McapIndexedReader } from "@mcap/core";
import { FileHandleReadable } from "@mcap/nodejs";
import { parse as parseMsgDef } from "@foxglove/rosmsg";
import { isDeepStrictEqual } from "node:util";
import { MessageReader, MessageWriter } from "@foxglove/rosmsg2-serialization";
import zstd from "@foxglove/wasm-zstd";

const require = createRequire(import.meta.url);

const DEFAULT_SHOW = [
  "/eha/truth/joint_state",
  "/eha/estimate/alpha",
  "/eha/sensors/head_pressure",
];

function parseArgs(argv) {
  const args = { file: undefined, metadata: undefined, noMetadata: false, show: DEFAULT_SHOW };
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i];
    if (a === "--metadata") args.metadata = argv[++i];
    else if (a === "--no-metadata") args.noMetadata = true;
    else if (a === "--show") args.show = argv[++i].split(",").filter(Boolean);
    else if (a === "-h" || a === "--help") {
      console.log("usage: node check.mjs <file.mcap> [--metadata FILE] [--no-metadata] [--show t1,t2]");
      process.exit(0);
    } else if (!args.file) args.file = a;
    else throw new Error(`unexpected argument: ${a}`);
  }
  if (!args.file) throw new Error("missing .mcap path (see --help)");
  return args;
}

function pkgVersion(name) {
  try {
    return require(`${name}/package.json`).version;
  } catch {
    // packages with "exports" that hide package.json: read from node_modules directly
    try {
      const p = join(dirname(new URL(import.meta.url).pathname), "node_modules", name, "package.json");
      return JSON.parse(require("node:fs").readFileSync(p, "utf8")).version;
    } catch {
      return "?";
    }
  }
}

// Minimal extraction of topic name -> message_count from rosbag2 metadata.yaml
// (topics_with_message_count section only). Avoids a YAML dependency.
function parseMetadataCounts(text) {
  const counts = new Map();
  const lines = text.split(/\r?\n/);
  let inTopics = false;
  let current;
  let topicIndent = -1;
  for (const line of lines) {
    if (/^\s*topics_with_message_count:\s*$/.test(line)) {
      inTopics = true;
      topicIndent = line.search(/\S/);
      continue;
    }
    if (!inTopics) continue;
    const indent = line.search(/\S/);
    if (indent >= 0 && indent <= topicIndent && !/^\s*-/.test(line)) break; // left the section
    let m;
    if ((m = line.match(/^\s*name:\s*(\S+)\s*$/)) && current === undefined) current = m[1];
    else if ((m = line.match(/^\s*message_count:\s*(\d+)\s*$/)) && current !== undefined) {
      counts.set(current, Number(m[1]));
      current = undefined;
    }
  }
  return counts;
}

function fmt(v) {
  return inspect(v, { depth: 6, breakLength: 120, maxArrayLength: 20, colors: false });
}

async function main() {
  const args = parseArgs(process.argv.slice(2));
  const failures = [];
  const fail = (msg) => {
    failures.push(msg);
    console.log(`FAIL: ${msg}`);
  };

  console.log("== package versions");
  for (const p of [
    "@mcap/core",
    "@mcap/nodejs",
    "@foxglove/rosmsg",
    "@foxglove/rosmsg2-serialization",
    "@foxglove/wasm-zstd",
  ]) {
    console.log(`  ${p}@${pkgVersion(p)}`);
  }
  console.log(`  node ${process.version}`);

  const t0 = performance.now();
  await zstd.isLoaded;

  // Same handler shape Foxglove uses (@mcap/support loadDecompressHandlers).
  const compressionSeen = new Map();
  const decompressHandlers = {
    zstd: (buffer, decompressedSize) => {
      compressionSeen.set("zstd", (compressionSeen.get("zstd") ?? 0) + 1);
      return zstd.decompress(buffer, Number(decompressedSize));
    },
  };

  console.log(`\n== open ${args.file}`);
  const fh = await open(args.file, "r");
  let reader;
  try {
    reader = await McapIndexedReader.Initialize({
      readable: new FileHandleReadable(fh),
      decompressHandlers,
    });
  } catch (err) {
    fail(`McapIndexedReader.Initialize failed (file not indexed / bad summary?): ${err.message}`);
    await fh.close();
    return finish(failures, t0);
  }
  const tOpen = performance.now();

  console.log(`  header: profile=${JSON.stringify(reader.header.profile)} library=${JSON.stringify(reader.header.library)}`);
  if (reader.header.profile !== "ros2") fail(`header profile is ${JSON.stringify(reader.header.profile)}, expected "ros2"`);
  const chunkCompressions = new Map();
  for (const ci of reader.chunkIndexes) {
    const k = ci.compression === "" ? "(none)" : ci.compression;
    chunkCompressions.set(k, (chunkCompressions.get(k) ?? 0) + 1);
  }
  console.log(`  chunk indexes: ${reader.chunkIndexes.length} (compression: ${[...chunkCompressions].map(([k, v]) => `${k}=${v}`).join(", ") || "-"})`);
  console.log(`  metadata records: ${reader.metadataIndexes.length}, attachments: ${reader.attachmentIndexes.length}`);
  console.log(`  summary offsets (opcodes): ${[...reader.summaryOffsetsByOpcode.keys()].join(",")}`);
  if (reader.chunkIndexes.length === 0) fail("no chunk indexes in summary");
  const stats = reader.statistics;
  if (!stats) fail("no Statistics record in summary");
  else {
    console.log(
      `  statistics: messages=${stats.messageCount} schemas=${stats.schemaCount} channels=${stats.channelCount} chunks=${stats.chunkCount} ` +
        `start=${stats.messageStartTime} end=${stats.messageEndTime} (duration ${(Number(stats.messageEndTime - stats.messageStartTime) / 1e9).toFixed(3)} s)`,
    );
  }

  // ---- attachments / metadata records (read fully; CRCs validated by @mcap/core)
  try {
    for await (const m of reader.readMetadata()) {
      console.log(`  metadata "${m.name}": keys=[${[...m.metadata.keys()].join(", ")}]`);
    }
    for await (const a of reader.readAttachments()) {
      console.log(`  attachment "${a.name}" mediaType=${a.mediaType} ${a.data.byteLength} B logTime=${a.logTime}`);
    }
  } catch (err) {
    fail(`reading metadata/attachments failed: ${err.message}`);
  }

  // ---- schemas
  console.log(`\n== schemas (${reader.schemasById.size})`);
  const textDecoder = new TextDecoder();
  const readersBySchemaId = new Map();
  const writersBySchemaId = new Map();
  for (const schema of reader.schemasById.values()) {
    if (schema.encoding !== "ros2msg") {
      fail(`schema ${schema.id} ${schema.name}: encoding ${JSON.stringify(schema.encoding)} (expected ros2msg)`);
      continue;
    }
    try {
      const text = textDecoder.decode(schema.data);
      const defs = parseMsgDef(text, { ros2: true });
      readersBySchemaId.set(schema.id, new MessageReader(defs));
      writersBySchemaId.set(schema.id, new MessageWriter(defs));
      const nested = defs.slice(1).map((d) => d.name).join(", ");
      console.log(`  [${schema.id}] ${schema.name} encoding=${schema.encoding} ${schema.data.byteLength} B, ${defs.length} definitions (root + ${nested || "none"}) -> MessageReader OK`);
    } catch (err) {
      fail(`schema ${schema.id} ${schema.name}: parse/MessageReader failed: ${err.message}`);
    }
  }

  // ---- channels
  console.log(`\n== channels (${reader.channelsById.size})`);
  const channels = [...reader.channelsById.values()].sort((a, b) => a.topic.localeCompare(b.topic));
  for (const ch of channels) {
    const schema = reader.schemasById.get(ch.schemaId);
    const keys = [...ch.metadata.keys()];
    console.log(`  [${ch.id}] ${ch.topic}  schema=${schema?.name ?? "(missing)"} (${schema?.encoding ?? "-"})  messageEncoding=${ch.messageEncoding}  metadata keys=[${keys.join(", ")}]`);
    if (!schema) fail(`channel ${ch.topic}: schema id ${ch.schemaId} not found`);
    if (ch.messageEncoding !== "cdr") fail(`channel ${ch.topic}: messageEncoding ${ch.messageEncoding} (expected cdr)`);
    if (!ch.metadata.has("offered_qos_profiles")) fail(`channel ${ch.topic}: missing offered_qos_profiles metadata`);
  }

  // ---- decode every message
  console.log(`\n== decoding all messages`);
  const counts = new Map(channels.map((c) => [c.topic, 0]));
  const firstDecoded = new Map();
  const decodeErrors = new Map();
  const roundTripMismatch = new Map();
  const byteIdentical = new Map();
  let total = 0;
  let lastLogTime = -1n;
  let outOfOrder = 0;
  let minLog, maxLog;
  const tDecode0 = performance.now();
  try {
    for await (const msg of reader.readMessages()) {
      total++;
      const ch = reader.channelsById.get(msg.channelId);
      if (!ch) {
        fail(`message with unknown channel id ${msg.channelId}`);
        continue;
      }
      if (msg.logTime < lastLogTime) outOfOrder++;
      lastLogTime = msg.logTime;
      if (minLog === undefined || msg.logTime < minLog) minLog = msg.logTime;
      if (maxLog === undefined || msg.logTime > maxLog) maxLog = msg.logTime;
      counts.set(ch.topic, (counts.get(ch.topic) ?? 0) + 1);
      const mr = readersBySchemaId.get(ch.schemaId);
      if (!mr) {
        decodeErrors.set(ch.topic, (decodeErrors.get(ch.topic) ?? 0) + 1);
        continue;
      }
      let decoded;
      try {
        decoded = mr.readMessage(msg.data);
      } catch (err) {
        const n = (decodeErrors.get(ch.topic) ?? 0) + 1;
        decodeErrors.set(ch.topic, n);
        if (n <= 3) console.log(`  decode error ${ch.topic} logTime=${msg.logTime}: ${err.message}`);
        continue;
      }
      // Round trip: re-encode the decoded object with Foxglove's MessageWriter and decode it
      // again; the two decoded messages must be equal. Bytes are not compared: rclpy leaves CDR
      // alignment padding uninitialised (NOTES) and may add 1-3 trailing alignment bytes, so
      // payloads from rclpy nodes (here /diagnostics) differ from Foxglove's encoding only there.
      // Byte-identical payloads are counted for information.
      const mw = writersBySchemaId.get(ch.schemaId);
      const reencoded = Buffer.from(mw.writeMessage(decoded));
      const payload = Buffer.from(msg.data.buffer, msg.data.byteOffset, msg.data.byteLength);
      if (reencoded.equals(payload)) {
        byteIdentical.set(ch.topic, (byteIdentical.get(ch.topic) ?? 0) + 1);
      } else if (!isDeepStrictEqual(mr.readMessage(reencoded), decoded)) {
        const n = (roundTripMismatch.get(ch.topic) ?? 0) + 1;
        roundTripMismatch.set(ch.topic, n);
        if (n <= 3) console.log(`  round-trip mismatch ${ch.topic} logTime=${msg.logTime}: payload ${msg.data.byteLength} B, re-encoded ${reencoded.byteLength} B`);
      }
      if (!firstDecoded.has(ch.topic)) firstDecoded.set(ch.topic, { logTime: msg.logTime, publishTime: msg.publishTime, sequence: msg.sequence, bytes: msg.data.byteLength, decoded });
    }
  } catch (err) {
    fail(`readMessages threw after ${total} messages: ${err.stack ?? err.message}`);
  }
  const tDecode1 = performance.now();
  const decodeErrTotal = [...decodeErrors.values()].reduce((a, b) => a + b, 0);
  const mismatchTotal = [...roundTripMismatch.values()].reduce((a, b) => a + b, 0);
  const identicalTotal = [...byteIdentical.values()].reduce((a, b) => a + b, 0);
  console.log(`  byte-identical after re-encoding: ${identicalTotal} of ${total} (the rest differ only in CDR padding)`);
  console.log(`  read+decoded ${total} messages in ${((tDecode1 - tDecode0) / 1000).toFixed(2)} s (${Math.round(total / ((tDecode1 - tDecode0) / 1000))} msg/s)`);
  console.log(`  log time range: ${minLog} .. ${maxLog} ns; out-of-order (non-monotonic logTime) messages: ${outOfOrder}`);
  console.log(`  zstd chunk decompressions: ${compressionSeen.get("zstd") ?? 0}`);
  console.log(`  decode errors: ${decodeErrTotal}; round-trip mismatches: ${mismatchTotal}`);
  if (decodeErrTotal > 0) fail(`${decodeErrTotal} decode errors: ${fmt(Object.fromEntries(decodeErrors))}`);
  if (mismatchTotal > 0) fail(`${mismatchTotal} round-trip mismatches (decode -> encode -> decode not equal): ${fmt(Object.fromEntries(roundTripMismatch))}`);
  if (outOfOrder > 0) fail(`${outOfOrder} messages out of log-time order from readMessages()`);

  // ---- counts vs statistics vs metadata.yaml
  let metaCounts;
  if (!args.noMetadata) {
    const metaPath = args.metadata ?? join(dirname(args.file), "metadata.yaml");
    try {
      await access(metaPath);
      metaCounts = parseMetadataCounts(await readFile(metaPath, "utf8"));
      console.log(`\n== per-topic counts (decoded vs MCAP Statistics vs ${metaPath})`);
    } catch {
      if (args.metadata) fail(`metadata file not readable: ${metaPath}`);
      console.log(`\n== per-topic counts (decoded vs MCAP Statistics; no metadata.yaml)`);
    }
  } else {
    console.log(`\n== per-topic counts (decoded vs MCAP Statistics)`);
  }
  const statCountByTopic = new Map();
  if (stats) {
    for (const [chId, n] of stats.channelMessageCounts) {
      const ch = reader.channelsById.get(chId);
      if (ch) statCountByTopic.set(ch.topic, (statCountByTopic.get(ch.topic) ?? 0) + Number(n));
    }
  }
  const allTopics = new Set([...counts.keys(), ...(metaCounts?.keys() ?? [])]);
  const w = Math.max(...[...allTopics].map((t) => t.length));
  console.log(`  ${"topic".padEnd(w)}  ${"decoded".padStart(8)}  ${"stats".padStart(8)}  ${metaCounts ? "metadata".padStart(8) : ""}`);
  for (const t of [...allTopics].sort()) {
    const d = counts.get(t) ?? 0;
    const s = statCountByTopic.get(t);
    const m = metaCounts?.get(t);
    const ok = (s === undefined || s === d) && (!metaCounts || m === d);
    console.log(`  ${t.padEnd(w)}  ${String(d).padStart(8)}  ${String(s ?? "-").padStart(8)}  ${metaCounts ? String(m ?? "-").padStart(8) : ""}${ok ? "" : "   <-- MISMATCH"}`);
    if (!ok) fail(`count mismatch on ${t}: decoded=${d} stats=${s} metadata=${m}`);
  }
  console.log(`  ${"TOTAL".padEnd(w)}  ${String(total).padStart(8)}  ${String(stats ? Number(stats.messageCount) : "-").padStart(8)}  ${metaCounts ? String([...metaCounts.values()].reduce((a, b) => a + b, 0)).padStart(8) : ""}`);
  if (stats && Number(stats.messageCount) !== total) fail(`total decoded ${total} != Statistics.messageCount ${stats.messageCount}`);

  // ---- sample decoded messages
  console.log(`\n== first decoded message for selected topics`);
  for (const t of args.show) {
    const f = firstDecoded.get(t);
    if (!f) {
      console.log(`  ${t}: (no messages)`);
      continue;
    }
    console.log(`  ${t}  logTime=${f.logTime} publishTime=${f.publishTime} sequence=${f.sequence} payload=${f.bytes} B`);
    console.log(fmt(f.decoded).replace(/^/gm, "    "));
  }

  // one qos sample (first channel)
  if (channels.length > 0 && channels[0].metadata.has("offered_qos_profiles")) {
    console.log(`\n== offered_qos_profiles of ${channels[0].topic} (as stored in channel metadata)`);
    console.log(channels[0].metadata.get("offered_qos_profiles").replace(/^/gm, "    "));
  }

  await fh.close();
  console.log(`\n== timing: open ${((tOpen - t0) / 1000).toFixed(3)} s, read+decode ${((tDecode1 - tDecode0) / 1000).toFixed(2)} s`);
  return finish(failures, t0);
}

function finish(failures, t0) {
  const secs = ((performance.now() - t0) / 1000).toFixed(2);
  if (failures.length > 0) {
    console.log(`\nRESULT: FAIL (${failures.length} problem(s), ${secs} s)`);
    for (const f of failures) console.log(`  - ${f}`);
    process.exitCode = 1;
  } else {
    console.log(`\nRESULT: OK (${secs} s total)`);
  }
}

main().catch((err) => {
  console.error(`FATAL: ${err.stack ?? err}`);
  process.exit(1);
});

// Bundle the replay viewer with three.js into dist/replay.js (one classic script, no imports), which
// `mm replay` inlines into each self-contained page. Run by scripts/setup after npm ci.
import { build } from "esbuild";

await build({
  entryPoints: ["src/replay.js"],
  bundle: true,
  format: "iife",
  minify: true,
  target: "es2020",
  legalComments: "eof",
  outfile: "dist/replay.js",
  logLevel: "warning",
});

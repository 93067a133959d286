// Check a Foxglove layout's panel configs against the config keys the Foxglove app's own
// sources declare (@foxglove/studio-base, version pinned in package.json "schemaSources"):
// the Plot panel's PlotConfig and PlotPath, the 3D panel's RendererConfig, the global panel
// title key (PANEL_TITLE_CONFIG_KEY) and the keys marked @deprecated.
//   node layout.mjs STUDIO_BASE_PACKAGE_DIR LAYOUT.json
// Prints one JSON line: the keys read from the sources and every problem found.
import { readFile } from "node:fs/promises";
import { join } from "node:path";

const [pkg, layoutPath] = process.argv.slice(2);
const src = (p) => readFile(join(pkg, "src", p), "utf8");

// The members of `type NAME = ... { ... };` (top level of its last object literal), with
// whether each is marked @deprecated; `[CONST]?:` members resolve through `constants`.
function members(text, name, constants = {}) {
  const start = text.indexOf(`type ${name} =`);
  if (start < 0) throw new Error(`type ${name} not found`);
  let i = text.indexOf("{", start), depth = 0, body = "";
  for (; i < text.length; i++) {
    const c = text[i];
    if (c === "{") depth++;
    if (c === "}") depth--;
    body += c;
    if (depth === 0) break;
  }
  const out = {}; let level = 0; let deprecated = false;
  for (const line of body.slice(1, -1).split("\n")) {
    if (level === 0) {
      if (line.includes("@deprecated")) deprecated = true;
      const m = line.match(/^\s*(?:\[(\w+)\]|(\w+))\??:/);
      if (m) { out[m[1] ? constants[m[1]] : m[2]] = deprecated; deprecated = false; }
    }
    level += (line.match(/{/g) ?? []).length - (line.match(/}/g) ?? []).length;
  }
  return out;
}

const layoutTs = await src("util/layout.d.ts");
const titleKey = layoutTs.match(/PANEL_TITLE_CONFIG_KEY = "(\w+)"/)[1];
const plotTypes = await src("panels/Plot/types.d.ts");
const plotConfig = members(plotTypes, "PlotConfig", { PANEL_TITLE_CONFIG_KEY: titleKey });
for (const key of Object.keys(members(plotTypes, "DeprecatedPlotConfig"))) plotConfig[key] = true;
const internal = await src("panels/Plot/internalTypes.d.ts");
const plotPath = { ...members(internal, "BasePlotPath"), ...members(internal, "PlotPath") };
const timestampMethods = [...(await src("util/time.d.ts"))
  .match(/type TimestampMethod = ([^;]+);/)[1].matchAll(/"(\w+)"/g)].map((m) => m[1]);
const renderer = members(await src("panels/ThreeDeeRender/Renderer.d.ts"), "RendererConfig");

const problems = [];
const layout = JSON.parse(await readFile(layoutPath, "utf8"));
for (const [id, config] of Object.entries(layout.configById)) {
  const kind = id.split("!")[0];
  if (kind === "Plot") {
    for (const key of Object.keys(config)) {
      if (!(key in plotConfig)) problems.push(`${id}: ${key} is not a Plot config key`);
      else if (plotConfig[key]) problems.push(`${id}: ${key} is deprecated`);
    }
    if (!config[titleKey]) problems.push(`${id}: no panel title (${titleKey})`);
    for (const path of config.paths ?? []) {
      for (const key of Object.keys(path)) {
        if (!(key in plotPath)) problems.push(`${id}: path key ${key} is not a PlotPath key`);
      }
      if (!timestampMethods.includes(path.timestampMethod)) {
        problems.push(`${id}: timestampMethod ${path.timestampMethod} not in ${timestampMethods}`);
      }
    }
  } else if (kind === "3D") {
    for (const key of Object.keys(config)) {
      if (!(key in renderer) && key !== titleKey) problems.push(`${id}: ${key} is not a 3D config key`);
    }
  } else {
    problems.push(`${id}: panel kind ${kind} not checked`);
  }
}
console.log(JSON.stringify({ titleKey, plotConfig, plotPath, timestampMethods,
  rendererKeys: Object.keys(renderer), problems }));

"use strict";
// New study form: generated from each kind's parameter schema (/api/kinds), a sweep editor,
// a live preview of the cases (POST /api/studies/preview) and the API's errors beside their fields.
const N = { kinds: null, specSchema: null, kind: null, previewTimer: null, seq: 0 };
const $ = (id) => document.getElementById(id);

function schemaType(p) {
  if (p.enum) return "enum";
  if (p.type === "integer" || p.type === "number") return p.type;
  if (p.type === "boolean") return "boolean";
  if (p.anyOf && p.anyOf.some((a) => a.type === "array")) return "array";
  if (p.type === "array") return "array";
  return "string";
}
function rangeText(p) {
  const lo = p.minimum !== undefined ? `${p.minimum} ≤` : p.exclusiveMinimum !== undefined ? `${p.exclusiveMinimum} <` : "";
  const hi = p.maximum !== undefined ? `≤ ${p.maximum}` : p.exclusiveMaximum !== undefined ? `< ${p.exclusiveMaximum}` : "";
  if (p.enum) return `one of ${p.enum.join(", ")}`;
  if (lo || hi) return `${lo} x ${hi}`.trim();
  const item = p.anyOf && p.anyOf.find((a) => a.type === "array");
  if (item) return `${item.minItems || ""} values${item.items && item.items.exclusiveMinimum !== undefined ? `, each > ${item.items.exclusiveMinimum}` : ""}; blank: automatic`;
  return "";
}
function defaultText(p) {
  if (p.default === null || p.default === undefined) return "automatic";
  return Array.isArray(p.default) ? p.default.join(", ") : String(p.default);
}

// ---------- the base-case fields ----------
function buildParams() {
  const schema = N.kinds[N.kind].params, box = $("params");
  box.replaceChildren();
  for (const [name, p] of Object.entries(schema.properties)) {
    const t = schemaType(p), id = `p-${name}`, unit = p.unit && p.unit !== "1" ? p.unit : "";
    const label = grainlab.el("label", { for: id }, grainlab.el("code", {}, name), p.symbol ? ` ${p.symbol}` : "", unit ? ` [${unit}]` : "");
    let input;
    if (t === "enum") {
      input = grainlab.el("select", { id, name }, ...p.enum.map((v) => grainlab.el("option", { value: v }, v)));
    } else if (t === "boolean") {
      input = grainlab.el("input", { id, name, type: "checkbox" });
    } else if (t === "integer" || t === "number") {
      input = grainlab.el("input", { id, name, type: "number", inputmode: "decimal", step: t === "integer" ? "1" : "any",
        min: p.minimum ?? p.exclusiveMinimum, max: p.maximum ?? p.exclusiveMaximum });
    } else {
      input = grainlab.el("input", { id, name, type: "text", placeholder: t === "array" ? "automatic" : "" });
    }
    input.dataset.param = name; input.dataset.type = t;
    input.setAttribute("aria-describedby", `hint-${name} err-base-${name}`);
    const hint = grainlab.el("span", { class: "hint", id: `hint-${name}` },
      [p.description || "", rangeText(p) ? `Range: ${rangeText(p)}.` : "", `Paper: ${defaultText(p)}.`].filter(Boolean).join(" "));
    const err = grainlab.el("span", { class: "err", id: `err-base-${name}`, role: "alert" });
    box.append(grainlab.el("div", { class: "field param", "data-field": name }, label, input, hint, err));
  }
  resetDefaults();
}
function setValue(input, v) {
  const t = input.dataset.type;
  if (t === "boolean") input.checked = !!v;
  else if (v === null || v === undefined) input.value = "";
  else input.value = Array.isArray(v) ? v.join(", ") : String(v);
}
function resetDefaults() {
  const schema = N.kinds[N.kind].params;
  for (const input of document.querySelectorAll("#params .field > [data-param]")) setValue(input, schema.properties[input.dataset.param].default);
}
function readValue(input) {
  const t = input.dataset.type, raw = input.value.trim();
  if (t === "boolean") return input.checked;
  if (raw === "") return undefined;
  if (t === "integer" || t === "number") { const n = Number(raw); return Number.isFinite(n) ? n : raw; }
  if (t === "array") return raw.split(/[\s,;]+/).filter(Boolean).map((s) => (Number.isFinite(Number(s)) ? Number(s) : s));
  return raw;
}
function baseValues() {
  const schema = N.kinds[N.kind].params, swept = new Set(sweepRows().map((r) => r.name)), base = {};
  for (const input of document.querySelectorAll("#params .field > [data-param]")) {
    const name = input.dataset.param;
    if (swept.has(name)) continue;
    const v = readValue(input);
    if (v === undefined) continue;
    if (JSON.stringify(v) === JSON.stringify(schema.properties[name].default)) continue;  // the paper's value: leave it out
    base[name] = v;
  }
  return base;
}

// ---------- the sweep editor ----------
function sweepMode() { return document.querySelector('input[name="sweep-mode"]:checked').value; }
function addSweepRow(name, values) {
  const schema = N.kinds[N.kind].params, i = N.seq++;
  const sel = grainlab.el("select", { id: `sw-name-${i}`, class: "sw-name", "aria-label": "swept parameter" },
    ...Object.keys(schema.properties).map((k) => grainlab.el("option", { value: k }, k)));
  if (name) sel.value = name;
  else { const used = new Set(sweepRows().map((r) => r.name)); sel.value = Object.keys(schema.properties).find((k) => !used.has(k) && schemaType(schema.properties[k]) === "number") || "beta_r"; }
  const vals = grainlab.el("input", { id: `sw-values-${i}`, class: "sw-values", size: "36", "aria-label": "values, comma separated",
    placeholder: "e.g. 0, 0.1, 0.2", "aria-describedby": `sw-err-${i}` });
  vals.value = values ? values.map((v) => (Array.isArray(v) ? JSON.stringify(v) : String(v))).join(", ") : "";
  const remove = grainlab.el("button", { type: "button", class: "link sw-remove", "aria-label": "remove this swept parameter" }, "Remove");
  const err = grainlab.el("span", { class: "err", id: `sw-err-${i}`, role: "alert" });
  const row = grainlab.el("tr", { class: "sw-row" }, grainlab.el("td", {}, sel),
    grainlab.el("td", {}, vals, grainlab.el("span", { class: "hint sw-hint" }), err), grainlab.el("td", {}, remove));
  remove.addEventListener("click", () => { row.remove(); if (!sweepRows().length) document.querySelector('input[name="sweep-mode"][value="none"]').checked = true; syncSweep(); schedulePreview(); });
  sel.addEventListener("change", () => { hintRow(row); syncSweep(); });
  $("sweep-rows").tBodies[0].append(row);
  hintRow(row);
  if (sweepMode() === "none") document.querySelector('input[name="sweep-mode"][value="grid"]').checked = true;
  syncSweep();
  return row;
}
function hintRow(row) {
  const p = N.kinds[N.kind].params.properties[row.querySelector(".sw-name").value];
  row.querySelector(".sw-hint").textContent = p ? ` ${p.unit && p.unit !== "1" ? `[${p.unit}] ` : ""}${rangeText(p)}` : "";
}
function parseValues(text, type) {
  const t = text.trim();
  if (!t) return [];
  try { const v = JSON.parse(`[${t}]`); if (Array.isArray(v)) return v; } catch (e) { /* plain list */ }
  return t.split(/[\s,;]+/).filter(Boolean).map((s) => ((type === "number" || type === "integer") && Number.isFinite(Number(s)) ? Number(s) : s));
}
function sweepRows() {
  const schema = N.kinds[N.kind].params;
  return [...document.querySelectorAll("#sweep-rows .sw-row")].map((row) => {
    const name = row.querySelector(".sw-name").value;
    return { row, name, values: parseValues(row.querySelector(".sw-values").value, schemaType(schema.properties[name] || {})) };
  });
}
function syncSweep() {
  const mode = sweepMode(), rows = sweepRows();
  $("sweep-rows").hidden = mode === "none" && !rows.length;
  for (const input of document.querySelectorAll("#params .field > [data-param]")) {
    const swept = mode !== "none" && rows.some((r) => r.name === input.dataset.param);
    input.disabled = swept;
    input.closest(".field").classList.toggle("swept", swept);
  }
}
function sweepValue() {
  const mode = sweepMode(), rows = sweepRows();
  if (mode === "none" || !rows.length) return undefined;
  const table = {};
  for (const r of rows) table[r.name] = r.values;
  return { [mode]: table };
}

// ---------- the spec, preview, errors ----------
function spec() {
  const out = { name: $("name").value.trim(), kind: N.kind, description: $("description").value.trim() || undefined, base: baseValues() };
  const sweep = sweepValue();
  if (sweep) out.sweep = sweep;
  const rep = Number($("replicates").value), pri = Number($("priority").value);
  if ($("replicates").value !== "" && rep !== 1) out.replicates = Number.isFinite(rep) ? rep : $("replicates").value;
  if ($("priority").value !== "" && pri !== 0) out.priority = Number.isFinite(pri) ? pri : $("priority").value;
  if ($("rerun").checked) out.rerun = true;
  return out;
}

function clearErrors() {
  for (const e of document.querySelectorAll("#new-study .err")) e.textContent = "";
  for (const e of document.querySelectorAll("#new-study [aria-invalid]")) e.removeAttribute("aria-invalid");
  $("form-error").hidden = true; $("form-error").textContent = "";
}
function showErrors(detail) {
  clearErrors();
  const general = [];
  let firstField = null;
  const mark = (span, input, text) => {
    span.textContent = span.textContent ? `${span.textContent} ${text}` : text;
    if (input) { input.setAttribute("aria-invalid", "true"); firstField = firstField || input; }
  };
  for (const d of (Array.isArray(detail) ? detail : [{ loc: [], msg: String(detail) }])) {
    const loc = d.loc || [], msg = d.msg || "invalid";
    if (loc[0] === "base" && loc.length >= 2 && $(`err-base-${loc[1]}`)) {
      mark($(`err-base-${loc[1]}`), $(`p-${loc[1]}`), msg);
    } else if (loc[0] === "sweep" && (loc[1] === "grid" || loc[1] === "zip") && loc.length >= 3) {
      const r = sweepRows().find((x) => x.name === String(loc[2]));
      const where = loc.length >= 4 && typeof loc[3] === "number" ? `value ${loc[3] + 1} (${JSON.stringify(r ? r.values[loc[3]] : "?")}): ` : "";
      if (r) mark(r.row.querySelector(".err"), r.row.querySelector(".sw-values"), `${where}${msg}`);
      else mark($("err-sweep"), null, `${loc.slice(2).join(".")}: ${msg}`);
    } else if (loc[0] === "sweep") {
      mark($("err-sweep"), null, msg);
    } else if (loc.length && $(`err-${loc[0]}`)) {
      mark($(`err-${loc[0]}`), $(String(loc[0])), msg);
    } else {
      general.push(`${loc.join(".") || "study"}: ${msg}`);
    }
  }
  if (general.length) { $("form-error").hidden = false; $("form-error").textContent = general.join(" · "); }
  return firstField;
}

async function preview() {
  const body = spec();
  $("spec-json").textContent = JSON.stringify(body, null, 2);
  const seq = ++N.previewSeq;
  const r = await grainlab.post("/api/studies/preview", body);
  if (seq !== N.previewSeq) return;  // a newer preview is on its way
  const out = $("preview");
  if (r.ok) {
    clearErrors();
    const pts = r.body.cases.slice(0, 6).map((p) => Object.entries(p).map(([k, v]) => `${k}=${grainlab.fmt(v)}`).join(", ")).filter(Boolean);
    out.replaceChildren(grainlab.el("strong", { id: "preview-count" }, `${r.body.n_cases} case${r.body.n_cases === 1 ? "" : "s"}`),
      r.body.swept.length ? ` over ${r.body.swept.join(" × ")}` : " (the base case alone)",
      pts.length ? grainlab.el("span", { class: "muted" }, `: ${pts.join(" · ")}${r.body.n_cases > pts.length ? " …" : ""}`) : "");
    out.dataset.nCases = String(r.body.n_cases);
    out.className = "";
  } else {
    showErrors(r.body ? r.body.detail : "no answer");
    out.textContent = "The study is not valid yet: see the messages beside the fields.";
    out.dataset.nCases = "";
    out.className = "error";
  }
}
N.previewSeq = 0;
function schedulePreview() { clearTimeout(N.previewTimer); N.previewTimer = setTimeout(preview, 300); }

async function submit(e) {
  e.preventDefault();
  const btn = $("submit");
  clearTimeout(N.previewTimer); N.previewSeq++;  // the submit's answer replaces any preview on its way
  btn.disabled = true;
  try {
    const body = spec();
    $("spec-json").textContent = JSON.stringify(body, null, 2);
    const r = await grainlab.write("POST", "/api/studies", body);
    if (r.cancelled) return;
    if (r.status === 201) { location.href = `/studies/${r.body.id}`; return; }
    if (r.status === 422) {
      const first = showErrors(r.body.detail);
      $("preview").textContent = "The API refused the study: see the messages beside the fields.";
      $("preview").className = "error";
      if (first) first.focus();
    } else {
      $("form-error").hidden = false; $("form-error").textContent = `Submit failed (${r.status}): ${grainlab.errorText(r.body)}`;
    }
  } finally { btn.disabled = false; }
}

// ---------- ready studies ----------
async function loadReady() {
  const file = $("ready").value;
  if (!file) { resetAll(); return; }
  const s = await grainlab.get(`/api/study-files/${encodeURIComponent(file)}`);
  if (s.kind && N.kinds[s.kind]) { $("kind").value = s.kind; changeKind(); }
  $("name").value = s.name || ""; $("description").value = s.description || "";
  $("replicates").value = s.replicates ?? 1; $("priority").value = s.priority ?? 0; $("rerun").checked = !!s.rerun;
  resetDefaults();
  for (const [k, v] of Object.entries(s.base || {})) { const input = $(`p-${k}`); if (input) setValue(input, v); }
  $("sweep-rows").tBodies[0].replaceChildren();
  let mode = "none", table = {};
  if (s.sweep && s.sweep.grid) { mode = "grid"; table = s.sweep.grid; }
  else if (s.sweep && s.sweep.zip) { mode = "zip"; table = s.sweep.zip; }
  else if (s.sweep && s.sweep.cases) {  // an explicit list: the same as a zip over its keys when every case names them all
    const keys = [...new Set(s.sweep.cases.flatMap((c) => Object.keys(c)))];
    if (s.sweep.cases.every((c) => keys.every((k) => k in c))) { mode = "zip"; for (const k of keys) table[k] = s.sweep.cases.map((c) => c[k]); }
    else grainlab.toast("This study lists cases that set different parameters: edit it as a file.");
  }
  document.querySelector(`input[name="sweep-mode"][value="${mode}"]`).checked = true;
  for (const [k, v] of Object.entries(table)) addSweepRow(k, v);
  document.querySelector(`input[name="sweep-mode"][value="${mode}"]`).checked = true;
  syncSweep();
  $("ready-hint").textContent = `Loaded ${file}. Edit anything before submitting.`;
  schedulePreview();
}
function resetAll() {
  resetDefaults(); $("sweep-rows").tBodies[0].replaceChildren();
  document.querySelector('input[name="sweep-mode"][value="none"]').checked = true; syncSweep(); schedulePreview();
}
function changeKind() {
  N.kind = $("kind").value;
  buildParams();
  $("sweep-rows").tBodies[0].replaceChildren();
  document.querySelector('input[name="sweep-mode"][value="none"]').checked = true;
  syncSweep();
}

document.addEventListener("DOMContentLoaded", async () => {
  const [kinds, specSchema, ready] = await Promise.all([grainlab.get("/api/kinds"), grainlab.get("/api/study-spec-schema"), grainlab.get("/api/study-files")]);
  N.kinds = kinds; N.specSchema = specSchema;
  for (const [name, k] of Object.entries(kinds)) $("kind").append(grainlab.el("option", { value: name }, `${name} — ${k.title}`));
  for (const f of ready) $("ready").append(grainlab.el("option", { value: f.file },
    `${f.file} — ${f.kind}${f.n_cases ? `, ${f.n_cases} cases` : ""}${f.description ? `: ${f.description}` : ""}`));
  for (const key of ["replicates", "priority"]) {
    const p = specSchema.properties[key] || {};
    if (p.minimum !== undefined) $(key).min = p.minimum;
    if (p.maximum !== undefined) $(key).max = p.maximum;
  }
  N.kind = $("kind").value;
  $("name").value = `${N.kind}-study`;
  buildParams();
  $("kind").addEventListener("change", () => { changeKind(); schedulePreview(); });
  $("load-ready").addEventListener("click", loadReady);
  $("reset-defaults").addEventListener("click", () => { resetDefaults(); schedulePreview(); });
  $("add-sweep").addEventListener("click", () => { const row = addSweepRow(); row.querySelector(".sw-values").focus(); schedulePreview(); });
  for (const r of document.querySelectorAll('input[name="sweep-mode"]')) r.addEventListener("change", () => {
    if (sweepMode() !== "none" && !sweepRows().length) addSweepRow();
    syncSweep(); schedulePreview();
  });
  const form = $("new-study");
  form.addEventListener("input", (e) => { if (e.target.id !== "ready") schedulePreview(); });
  form.addEventListener("change", (e) => { if (e.target.id !== "ready") schedulePreview(); });
  form.addEventListener("submit", submit);
  const wanted = new URLSearchParams(location.search).get("from");
  if (wanted && ready.some((f) => f.file === wanted)) { $("ready").value = wanted; await loadReady(); }
  syncSweep();
  await preview();
  grainlab.ready();
});

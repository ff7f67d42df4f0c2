"use strict";
// Study page: live state (server-sent events), comparison plots coloured by a swept parameter,
// an experimental overlay, a sortable summary table and a summary-vs-parameter plot.
const studyId = document.getElementById("study").dataset.studyId;
const S = { kinds: null, kind: null, study: null, cases: [], curves: new Map(), overlay: null,
            sort: { key: "id", dir: 1 }, colourBy: null, drawnKey: "" };
const FINISHED = ["done", "failed", "cancelled"];
const SCALE = { Pa: [1e-3, "kPa"], N: [1e-3, "kN"], J: [1e-3, "kJ"] };  // readable display units

function display(units) {
  const [f, u] = SCALE[units] || [1, units];
  return { factor: f, units: u };
}
function varLabel(name, meta) {
  const u = display(meta ? meta.units : "").units;
  return `${name.replaceAll("_", " ")} [${u && u !== "1" ? u : "-"}]`;
}
function paramUnit(name) {
  const p = S.kind.params.properties[name];
  return p && p.unit && p.unit !== "1" ? p.unit : "";
}
// A case's value of a parameter, or of a point coordinate only (a calibration's trial number).
function pv(c, k) {
  return k in c.params ? c.params[k] : (c.point || {})[k];
}
function pointText(c, names) {
  return names.map((k) => `${k}=${grainlab.fmt(pv(c, k))}`).join(", ") || `case ${c.id}`;
}
function varying() {
  const { fixed, varying: vary } = grainlab.fixedAndVarying(S.cases);
  const swept = S.study.swept.filter((k) => vary.includes(k) || S.cases.length <= 1);
  const extra = vary.filter((k) => !swept.includes(k));
  return { fixed, columns: [...S.study.swept, ...extra.filter((k) => !S.study.swept.includes(k))], swept };
}

// ---------- header ----------
function drawStudy(study) {
  S.study = study;
  document.getElementById("study-title").textContent = `${study.name}`;
  document.title = `${study.name} · grainlab`;
  grainlab.stateBadge(document.getElementById("study-state"), study.state);
  const bar = document.getElementById("study-progress");
  bar.value = study.progress;
  bar.setAttribute("aria-valuetext", `${Math.round(100 * study.progress)} %`);
  document.getElementById("study-percent").textContent = `${Math.round(100 * study.progress)} %`;
  document.getElementById("study-counts").textContent = `${study.total} cases: ${grainlab.countsText(study.counts)}`;
  document.getElementById("study-created").textContent = `${study.kind}, submitted ${new Date(study.created_at).toLocaleString()}`;
  document.getElementById("study-description").textContent = study.spec.description || "";
  document.getElementById("cancel-study").hidden = FINISHED.includes(study.state);
  document.getElementById("retry-all").hidden = !((study.counts.failed || 0) + (study.counts.cancelled || 0));
  const ds = document.getElementById("dataset-link");
  ds.classList.toggle("disabled", !study.counts.done);
  ds.title = study.counts.done ? "all finished cases, stacked along the swept parameters" : "no finished case yet";
}

function drawFixed(fixed) {
  const rows = Object.entries(fixed).map(([k, v]) => grainlab.el("tr", {},
    grainlab.el("th", { scope: "row" }, grainlab.paramLabel(k, S.kind.params)), grainlab.el("td", {}, grainlab.fmt(v))));
  document.querySelector("#fixed tbody").replaceChildren(...rows);
}

// ---------- comparison plots ----------
function colourValues() {
  return S.cases.map((c) => (S.colourBy ? pv(c, S.colourBy) : c.id));
}
function traceStyle(c) {
  const vals = colourValues();
  const colour = grainlab.colourFor(vals, S.colourBy ? pv(c, S.colourBy) : c.id);
  const other = S.study.swept.find((k) => k !== S.colourBy);
  let dash = "solid";
  if (other) {
    const dashes = ["solid", "dash", "dot", "dashdot", "longdash", "longdashdot"];
    const sorted = grainlab.sortedValues(S.cases.map((d) => pv(d, other))).map((v) => JSON.stringify(v));
    dash = dashes[sorted.indexOf(JSON.stringify(pv(c, other))) % dashes.length];
  }
  return { color: colour, dash, width: 1.6 };
}

function drawPlots() {
  const kind = S.kind, box = document.getElementById("plots");
  const done = S.cases.filter((c) => c.state === "done" && S.curves.has(c.id));
  const key = `${done.map((c) => c.id).join(",")}|${S.colourBy}|${S.overlay ? S.overlay.key : ""}`;
  if (key === S.drawnKey) return;
  S.drawnKey = key;
  const names = S.study.swept;
  const many = done.length > 12;
  const seenGroup = new Set();
  const divs = grainlab.plotBoxes(box, kind.plots, kind.coordinate);
  kind.plots.forEach((name, i) => {
    const xm = kind.outputs[kind.coordinate], ym = kind.outputs[name];
    const fx = display(xm.units).factor, fy = display(ym.units).factor;
    const traces = done.map((c) => {
      const v = S.curves.get(c.id);
      const group = S.colourBy ? `${S.colourBy}=${grainlab.fmt(pv(c, S.colourBy))}` : `case ${c.id}`;
      const show = !many || !seenGroup.has(`${name}|${group}`);
      seenGroup.add(`${name}|${group}`);
      return {
        x: v[kind.coordinate].values.map((a) => (a === null ? null : a * fx)),
        y: (v[name] ? v[name].values : []).map((a) => (a === null ? null : a * fy)),
        mode: "lines", type: "scatter", line: traceStyle(c), name: many ? group : `case ${c.id}: ${pointText(c, names)}`,
        legendgroup: many ? group : undefined, showlegend: show, meta: { case: c.id },
        hovertemplate: `case ${c.id}: ${pointText(c, names)}<br>%{x:.4g}, %{y:.4g}<extra></extra>`,
      };
    });
    if (S.overlay && S.overlay.columns[name]) {
      const ox = S.overlay.columns[kind.coordinate], oy = S.overlay.columns[name];
      traces.push({ x: ox.map((a) => a * fx), y: oy.map((a) => a * fy), mode: "markers", type: "scatter",
        name: S.overlay.label, meta: { overlay: true }, marker: { color: "#000", size: 5, symbol: "circle-open" } });
    }
    grainlab.plot(divs[i], traces, grainlab.layout({
      title: { text: ym.long_name, font: { size: 14 } },
      xaxis: { title: { text: varLabel(kind.coordinate, xm) }, zeroline: false },
      yaxis: { title: { text: varLabel(name, ym) } },
      showlegend: true,
    }));
  });
  const any = done.length && S.curves.get(done[0].id).volumetric_strain;
  const note = document.getElementById("overlay-sign");
  if (note && any) note.textContent = `The simulated volumetric strain is "${any.long_name}": give the measured one with the same sign.`;
  const pending = S.cases.length - done.length;
  document.getElementById("plot-note").textContent = done.length
    ? `${done.length} finished case${done.length > 1 ? "s" : ""} plotted${pending ? `, ${pending} not finished` : ""}.`
    : "No finished case yet: the curves appear as cases finish.";
}

function curvesQuery() {
  const names = [S.kind.coordinate, ...S.kind.plots].join(",");
  return { names, points: S.study.total > 50 ? 100 : 400 };
}
async function loadCurves(prefetched) {
  const { names, points } = curvesQuery();
  if (prefetched) for (const [id, c] of Object.entries(prefetched.cases)) S.curves.set(+id, c.variables);
  const missing = S.cases.filter((c) => c.state === "done" && !S.curves.has(c.id));
  if (!missing.length) return;
  if (missing.length > 3) {  // one request for many (cached by the dashboard's endpoint)
    const data = await grainlab.get(`/api/studies/${studyId}/curves?names=${names}&max_points=${points}`);
    for (const [id, c] of Object.entries(data.cases)) S.curves.set(+id, c.variables);
  } else {
    await Promise.all(missing.map(async (c) => {
      const data = await grainlab.get(`/api/cases/${c.id}/curves?names=${names}&max_points=${points}`);
      S.curves.set(c.id, data.variables);
    }));
  }
}

// ---------- summary table and plot ----------
function sortValue(c, key) {
  if (key === "id") return c.id;
  if (key === "state") return c.state;
  if (key === "progress") return c.progress;
  if (key.startsWith("summary:")) { const v = c.summary[key.slice(8)]; return v === undefined ? null : v; }
  return pv(c, key);
}
function sortedCases() {
  const { key, dir } = S.sort;
  return [...S.cases].sort((a, b) => {
    const x = sortValue(a, key), y = sortValue(b, key);
    if (x === y) return a.id - b.id;
    if (x === null || x === undefined) return 1;
    if (y === null || y === undefined) return -1;
    return (typeof x === "number" && typeof y === "number" ? x - y : String(x).localeCompare(String(y))) * dir;
  });
}

function drawTable() {
  const kind = S.kind, { columns } = varying(), sums = Object.keys(kind.summary);
  const key = JSON.stringify([S.sort, S.colourBy, columns, S.cases.map((c) => [c.id, c.state, c.progress, c.summary])]);
  if (key === S.tableKey) return;  // unchanged: keep the rows (and the keyboard focus in them)
  S.tableKey = key;
  const heads = [["id", "Case"], ...columns.map((k) => [k, grainlab.paramLabel(k, kind.params)]), ["state", "State"], ["progress", "Progress"],
    ...sums.map((k) => [`summary:${k}`, varLabel(k, kind.summary[k])])];
  document.querySelector("#cases thead").replaceChildren(grainlab.el("tr", {},
    ...heads.map(([key, text]) => {
      const active = S.sort.key === key;
      const th = grainlab.el("th", { scope: "col", "aria-sort": active ? (S.sort.dir > 0 ? "ascending" : "descending") : "none" },
        grainlab.el("button", { type: "button", class: "sort", "data-key": key }, text, active ? (S.sort.dir > 0 ? " ▲" : " ▼") : ""));
      return th;
    }), grainlab.el("th", { scope: "col" }, "File"), grainlab.el("th", { scope: "col" }, "")));
  document.querySelector("#cases tbody").replaceChildren(...sortedCases().map((c) => {
    const badge = grainlab.el("span"); grainlab.stateBadge(badge, c.state);
    const file = c.state === "done" ? grainlab.el("a", { href: `/api/cases/${c.id}/result.nc`, download: `case-${c.id}.nc` }, "result.nc") : "";
    const action = ["failed", "cancelled"].includes(c.state)
      ? grainlab.el("button", { type: "button", class: "retry small", "data-case-id": String(c.id) }, "Retry") : "";
    const colour = grainlab.el("span", { class: "swatch", style: `background:${traceStyle(c).color}`, "aria-hidden": "true" });
    // what the simulation warned about (summary.warnings), on the row where the user looks
    const warns = (c.summary && c.summary.warnings) || [];
    const warn = warns.length ? grainlab.el("span", { class: "warn", role: "img", title: warns.join("\n"),
      "aria-label": `${warns.length} warning${warns.length > 1 ? "s" : ""}: ${warns.join("; ")}` }, " ⚠") : "";
    return grainlab.el("tr", { "data-case-id": String(c.id), title: c.reason || "" },
      grainlab.el("td", {}, colour, grainlab.el("a", { href: `/cases/${c.id}` }, c.id), c.cache_hit ? grainlab.el("small", { class: "muted", title: `reused the result of case ${c.source_case_id}` }, " (cached)") : "", warn),
      ...columns.map((k) => grainlab.el("td", { class: "num" }, grainlab.fmt(pv(c, k)))),
      grainlab.el("td", {}, badge),
      grainlab.el("td", { class: "nowrap" }, grainlab.el("progress", { max: "1", value: String(c.progress), "aria-label": `case ${c.id} progress` })),
      ...sums.map((k) => grainlab.el("td", { class: "num" }, c.summary[k] === undefined ? "" : grainlab.fmt(c.summary[k] * display(kind.summary[k].units).factor))),
      grainlab.el("td", {}, file), grainlab.el("td", {}, action));
  }));
  const warned = S.cases.filter((c) => ((c.summary && c.summary.warnings) || []).length).length;
  document.getElementById("cases-count").textContent = `${S.cases.length} cases${warned ? `, ${warned} with warnings (⚠: hover for the text)` : ""}.`;
}

function fillSelect(sel, options, keep) {
  const before = sel.value;
  sel.replaceChildren(...options.map(([v, t]) => grainlab.el("option", { value: v }, t)));
  const want = keep && options.some(([v]) => v === before) ? before : (options[0] || [""])[0];
  sel.value = want;
}

function drawSummaryPlot() {
  const kind = S.kind, ySel = document.getElementById("summary-y"), xSel = document.getElementById("summary-x");
  const yName = ySel.value, xName = xSel.value, div = document.getElementById("summary-plot");
  if (!yName || !xName) { div.textContent = "Nothing to plot."; return; }
  const done = S.cases.filter((c) => c.state === "done" && c.summary[yName] !== undefined);
  const groupBy = S.study.swept.find((k) => k !== xName);
  const groups = new Map();
  for (const c of done) {
    const g = groupBy ? JSON.stringify(pv(c, groupBy)) : "all";
    if (!groups.has(g)) groups.set(g, []);
    groups.get(g).push(c);
  }
  const fy = display(kind.summary[yName].units).factor;
  const traces = [...groups.entries()].sort().map(([g, list]) => {
    list.sort((a, b) => (pv(a, xName) > pv(b, xName) ? 1 : -1));
    const colourParam = groupBy || xName;
    const colours = list.map((c) => grainlab.colourFor(S.cases.map((d) => pv(d, colourParam)), pv(c, colourParam)));
    return { x: list.map((c) => pv(c, xName)), y: list.map((c) => c.summary[yName] * fy), type: "scatter",
      mode: list.length > 1 && groupBy ? "lines+markers" : "markers",
      name: groupBy ? `${groupBy}=${grainlab.fmt(JSON.parse(g))}` : yName,
      marker: { color: groupBy ? colours[0] : colours, size: 9 }, line: { color: colours[0] },
      text: list.map((c) => `case ${c.id}`), hovertemplate: "%{text}: %{x:.4g}, %{y:.4g}<extra></extra>" };
  });
  const u = paramUnit(xName);
  grainlab.plot(div, traces, grainlab.layout({
    title: { text: `${kind.summary[yName].long_name} against ${xName}`, font: { size: 14 } },
    xaxis: { title: { text: `${xName.replaceAll("_", " ")} [${u || "-"}]` }, zeroline: false },
    yaxis: { title: { text: varLabel(yName, kind.summary[yName]) }, zeroline: false }, showlegend: !!groupBy,
  }));
}

function setupControls() {
  const kind = S.kind, swept = S.study.swept;
  const colourSel = document.getElementById("colour-by");
  fillSelect(colourSel, swept.length ? swept.map((k) => [k, k]) : [["", "case"]], true);
  S.colourBy = colourSel.value || null;
  fillSelect(document.getElementById("summary-y"), Object.entries(kind.summary).map(([k, v]) => [k, v.long_name]), true);
  const xs = swept.length ? swept : grainlab.fixedAndVarying(S.cases).varying;
  fillSelect(document.getElementById("summary-x"), xs.map((k) => [k, k]), true);
  document.getElementById("overlay-box").hidden = !kind.plots.some((p) => p === "deviatoric_stress" || p === "volumetric_strain");
}

// ---------- overlay ----------
function parseCsv(text) {
  const lines = text.split(/\r?\n/).map((l) => l.trim()).filter((l) => l && !l.startsWith("#"));
  if (!lines.length) throw new Error("the file is empty");
  const delim = [",", ";", "\t"].find((d) => lines[0].includes(d)) || /\s+/;
  const rows = lines.map((l) => l.split(delim).map((s) => s.trim().replace(/^"|"$/g, "")));
  const isNum = (s) => s !== "" && Number.isFinite(Number(s));
  let header = null;
  if (!rows[0].every(isNum)) header = rows.shift().map((h) => h.toLowerCase());
  const want = ["axial_strain", "deviatoric_stress", "volumetric_strain"];
  let index = [0, 1, 2];
  if (header) {
    const find = (patterns) => header.findIndex((h) => patterns.some((p) => p.test(h)));
    index = [find([/axial/, /^eps_?a/, /^ea$/, /strain_?a/]), find([/deviat/, /^q\b/, /^q$/, /stress/]), find([/vol/, /^eps_?v/, /^ev$/])];
    if (index[0] < 0 || index[1] < 0) throw new Error(`no axial strain / deviatoric stress column in the header (${header.join(", ")})`);
  }
  const cols = { axial_strain: [], deviatoric_stress: [], volumetric_strain: [] };
  rows.forEach((r, i) => {
    const vals = index.map((j) => (j >= 0 && j < r.length ? Number(r[j]) : NaN));
    if (!Number.isFinite(vals[0]) || !Number.isFinite(vals[1])) throw new Error(`row ${i + 1 + (header ? 1 : 0)} is not numeric: ${r.join(", ")}`);
    want.forEach((k, j) => cols[k].push(vals[j]));
  });
  if (cols.volumetric_strain.every((v) => !Number.isFinite(v))) delete cols.volumetric_strain;
  return cols;
}

async function readOverlay() {
  const file = document.getElementById("overlay-file").files[0], status = document.getElementById("overlay-status");
  if (!file) return;
  try {
    const cols = parseCsv(await file.text());
    const stress = Number(document.getElementById("overlay-stress-unit").value);
    const strain = Number(document.getElementById("overlay-strain-unit").value);
    const columns = { axial_strain: cols.axial_strain.map((v) => v * strain), deviatoric_stress: cols.deviatoric_stress.map((v) => v * stress) };
    if (cols.volumetric_strain) columns.volumetric_strain = cols.volumetric_strain.map((v) => v * strain);
    S.overlay = { columns, label: document.getElementById("overlay-label").value || file.name, key: `${file.name}|${stress}|${strain}|${Date.now()}` };
    status.textContent = `${file.name}: ${columns.axial_strain.length} points drawn over the curves${columns.volumetric_strain ? "" : " (no volumetric strain column)"}.`;
    status.className = "";
  } catch (e) {
    S.overlay = null;
    status.textContent = `Could not read ${file.name}: ${e.message}`;
    status.className = "error";
  }
  S.drawnKey = ""; drawPlots();
}

// ---------- actions ----------
async function cancelStudy() {
  const btn = document.getElementById("cancel-study");
  btn.disabled = true;
  const r = await grainlab.write("POST", `/api/studies/${studyId}/cancel`);
  btn.disabled = false;
  if (r.ok) grainlab.toast(`Cancelled ${r.body.cancelled.length} case(s).`);
  else if (!r.cancelled) grainlab.toast(`Cancel failed: ${grainlab.errorText(r.body)}`);
  await refresh();
}
async function retry(ids) {
  delete document.body.dataset.settled;
  let n = 0;
  for (const id of ids) {
    const r = await grainlab.write("POST", `/api/cases/${id}/retry`);
    if (r.cancelled) return;
    if (r.ok) n++; else grainlab.toast(`Retry of case ${id} failed: ${grainlab.errorText(r.body)}`);
  }
  if (n) grainlab.toast(`${n} case(s) queued again.`);
  await refresh();
  follow();
}

// ---------- refresh and live updates ----------
async function refresh(first = false) {
  const { names, points } = curvesQuery();
  const [study, page, prefetched] = await Promise.all([grainlab.get(`/api/studies/${studyId}`), grainlab.get(`/api/studies/${studyId}/cases`),
    first && S.study.counts.done ? grainlab.get(`/api/studies/${studyId}/curves?names=${names}&max_points=${points}`) : null]);
  S.cases = page.items;
  performance.mark("gl-data");
  drawStudy(study);
  if (!S.setup) { setupControls(); S.setup = true; }
  drawFixed(varying().fixed);
  drawTable();
  performance.mark("gl-table");
  await loadCurves(prefetched);
  performance.mark("gl-curves");
  drawPlots();
  performance.mark("gl-plots");
  drawSummaryPlot();
  if (study.calibration) await calibrationView.draw(study, S);  // calibration.js: its section, drawn once data are in
  grainlab.ready();
  return study;
}

let events = null;
function follow() {
  if (events || FINISHED.includes(S.study.state)) return;
  events = new EventSource(`/api/studies/${studyId}/events`);
  const live = document.getElementById("live");
  let pending = null;
  const later = () => { clearTimeout(pending); pending = setTimeout(() => refresh().catch(() => {}), 400); };
  events.onopen = () => { live.textContent = "· live"; };
  events.onerror = () => { live.textContent = "· reconnecting…"; };
  events.addEventListener("study", (e) => { drawStudy(JSON.parse(e.data)); later(); });
  events.addEventListener("case", (e) => {
    const c = JSON.parse(e.data), i = S.cases.findIndex((d) => d.id === c.id);
    if (i >= 0) {
      S.cases[i] = c;
      const row = document.querySelector(`#cases tr[data-case-id="${c.id}"] progress`);
      if (row) row.value = c.progress;
    }
    later();
  });
  events.addEventListener("end", async () => {
    events.close(); events = null; live.textContent = "";
    clearTimeout(pending);
    await refresh();
    document.body.dataset.settled = "1";
  });
}

document.addEventListener("DOMContentLoaded", async () => {
  S.kinds = await grainlab.get("/api/kinds");
  const study = await grainlab.get(`/api/studies/${studyId}`);
  S.kind = S.kinds[study.kind];
  S.study = study;
  document.getElementById("colour-by").addEventListener("change", (e) => { S.colourBy = e.target.value || null; S.drawnKey = ""; drawPlots(); drawTable(); });
  document.getElementById("summary-y").addEventListener("change", drawSummaryPlot);
  document.getElementById("summary-x").addEventListener("change", drawSummaryPlot);
  document.getElementById("cancel-study").addEventListener("click", cancelStudy);
  document.getElementById("retry-all").addEventListener("click", () =>
    retry(S.cases.filter((c) => ["failed", "cancelled"].includes(c.state)).map((c) => c.id)));
  document.querySelector("#cases thead").addEventListener("click", (e) => {
    const b = e.target.closest("button.sort");
    if (!b) return;
    const key = b.dataset.key;
    S.sort = { key, dir: S.sort.key === key ? -S.sort.dir : 1 };
    drawTable();
    document.querySelector(`#cases button.sort[data-key="${CSS.escape(key)}"]`).focus();
  });
  document.querySelector("#cases tbody").addEventListener("click", (e) => {
    const b = e.target.closest("button.retry");
    if (b) retry([+b.dataset.caseId]);
  });
  for (const id of ["overlay-file", "overlay-stress-unit", "overlay-strain-unit", "overlay-label"]) document.getElementById(id).addEventListener("change", readOverlay);
  document.getElementById("overlay-clear").addEventListener("click", () => {
    S.overlay = null; document.getElementById("overlay-file").value = ""; document.getElementById("overlay-status").textContent = "";
    S.drawnKey = ""; drawPlots();
  });
  await refresh(true);
  if (FINISHED.includes(S.study.state)) document.body.dataset.settled = "1";
  follow();
});

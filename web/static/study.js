"use strict";
// Study page: live state over server-sent events, one trace per finished case, the cases table.
const studyId = document.getElementById("study").dataset.studyId;
let kinds = null, plotted = "";

function label(name, meta) {
  const units = meta && meta.units && meta.units !== "1" ? ` [${meta.units}]` : "";
  return `${name.replaceAll("_", " ")}${units}`;
}

function pointLabel(point) {
  return Object.entries(point).map(([k, v]) => `${k}=${v}`).join(", ") || "base case";
}

async function drawPlots(study, cases) {
  const kind = kinds[study.kind];
  const done = cases.filter((c) => c.state === "done").map((c) => c.id).join(",");
  if (done === plotted) return;
  plotted = done;
  const data = await grainlab.get(`/api/studies/${studyId}/curves?names=${[kind.coordinate, ...kind.plots].join(",")}`);
  const first = study.swept[0];
  const values = Object.values(data.cases).map((c) => c.point[first]);
  kind.plots.forEach((name, i) => {
    const traces = Object.entries(data.cases).map(([id, c]) => ({
      x: c.variables[kind.coordinate].values, y: c.variables[name].values, mode: "lines",
      name: `case ${id}: ${pointLabel(c.point)}`,
      line: { color: first ? grainlab.colourFor(values, c.point[first]) : undefined,
              dash: study.swept[1] ? ["solid", "dash", "dot", "dashdot"][
                [...new Set(Object.values(data.cases).map((d) => String(d.point[study.swept[1]])))].indexOf(String(c.point[study.swept[1]])) % 4] : "solid" },
    }));
    Plotly.react(`plot-${i}`, traces, {
      title: { text: kind.outputs[name].long_name },
      xaxis: { title: { text: label(kind.coordinate, kind.outputs[kind.coordinate]) } },
      yaxis: { title: { text: label(name, kind.outputs[name]) } },
      margin: { t: 40, r: 10 }, legend: { orientation: "h", y: -0.25 },
    }, { responsive: true, displaylogo: false });
  });
}

function drawTable(study, cases) {
  const kind = kinds[study.kind];
  const cols = study.swept, sums = Object.keys(kind.summary);
  document.querySelector("#cases thead").replaceChildren(grainlab.el("tr", {},
    ...["Case", ...cols, "State", "Progress", ...sums, "File"].map((h) => grainlab.el("th", {}, h))));
  document.querySelector("#cases tbody").replaceChildren(...cases.map((c) => {
    const badge = grainlab.el("span"); grainlab.stateBadge(badge, c.state);
    const file = c.state === "done" ? grainlab.el("a", { href: `/api/cases/${c.id}/result.nc` }, "result.nc") : "";
    return grainlab.el("tr", { "data-case-id": String(c.id) },
      grainlab.el("td", {}, grainlab.el("a", { href: `/cases/${c.id}` }, c.id)),
      ...cols.map((k) => grainlab.el("td", {}, grainlab.fmt(c.params[k]))),
      grainlab.el("td", {}, badge), grainlab.el("td", {}, grainlab.el("progress", { max: "1", value: String(c.progress) })),
      ...sums.map((k) => grainlab.el("td", {}, c.summary[k] === undefined ? "" : grainlab.fmt(c.summary[k]))),
      grainlab.el("td", {}, file));
  }));
}

function drawStudy(study) {
  document.getElementById("study-title").textContent = `${study.name} (${study.kind})`;
  grainlab.stateBadge(document.getElementById("study-state"), study.state);
  document.getElementById("study-progress").value = study.progress;
  document.getElementById("study-counts").textContent = Object.entries(study.counts).map(([k, v]) => `${v} ${k}`).join(", ");
}

async function refresh() {
  const [study, page] = await Promise.all([grainlab.get(`/api/studies/${studyId}`), grainlab.get(`/api/studies/${studyId}/cases`)]);
  drawStudy(study); drawTable(study, page.items); await drawPlots(study, page.items);
  return study;
}

document.addEventListener("DOMContentLoaded", async () => {
  kinds = await grainlab.get("/api/kinds");
  const study = await refresh();
  if (["done", "failed", "cancelled"].includes(study.state)) return;
  const events = new EventSource(`/api/studies/${studyId}/events`);
  let pending = null;
  const later = () => { clearTimeout(pending); pending = setTimeout(refresh, 300); };
  events.addEventListener("study", (e) => { drawStudy(JSON.parse(e.data)); later(); });
  events.addEventListener("end", () => { events.close(); refresh(); });
});

"use strict";
// Case page: every recorded variable plotted, parameters, attempts and the log tail.
const caseId = document.getElementById("case").dataset.caseId;

async function load() {
  const [c, kinds] = await Promise.all([grainlab.get(`/api/cases/${caseId}`), grainlab.get("/api/kinds")]);
  const kind = kinds[c.kind];
  document.getElementById("case-title").textContent = `Case ${c.id} of study ${c.study_id} (${c.kind})`;
  grainlab.stateBadge(document.getElementById("case-state"), c.state);
  document.getElementById("case-progress").value = c.progress;
  const rows = Object.entries(c.params).map(([k, v]) => grainlab.el("tr", {}, grainlab.el("th", {}, k), grainlab.el("td", {}, JSON.stringify(v))));
  rows.push(grainlab.el("tr", {}, grainlab.el("th", {}, "hash"), grainlab.el("td", {}, c.hash)));
  rows.push(grainlab.el("tr", {}, grainlab.el("th", {}, "specimen"), grainlab.el("td", {}, c.specimen || "")));
  for (const [k, v] of Object.entries(c.summary)) rows.push(grainlab.el("tr", {}, grainlab.el("th", {}, k), grainlab.el("td", {}, grainlab.fmt(v))));
  document.querySelector("#case-params tbody").replaceChildren(...rows);
  document.querySelector("#case-attempts tbody").replaceChildren(...c.attempts.map((a) => grainlab.el("tr", {},
    ...[a.number, a.worker || "", a.started_at, a.ended_at || "", a.outcome, a.reason || ""].map((v) => grainlab.el("td", {}, v)))));
  document.getElementById("case-log").textContent = await (await fetch(`/api/cases/${caseId}/log?lines=80`)).text();
  if (c.state !== "done") return c;
  const data = await grainlab.get(`/api/cases/${caseId}/curves`);
  const box = document.getElementById("case-plots");
  box.replaceChildren();
  const x = data.variables[kind.coordinate];
  for (const [name, v] of Object.entries(data.variables)) {
    if (name === kind.coordinate) continue;
    const div = grainlab.el("div", { class: "plot", id: `plot-${name}` });
    box.append(div);
    Plotly.newPlot(div, [{ x: x.values, y: v.values, mode: "lines", name }], {
      title: { text: v.long_name }, margin: { t: 40, r: 10 },
      xaxis: { title: { text: `${kind.coordinate} [${x.units}]` } }, yaxis: { title: { text: `${name} [${v.units}]` } },
    }, { responsive: true, displaylogo: false });
  }
  return c;
}

document.addEventListener("DOMContentLoaded", async () => {
  const c = await load();
  if (!["done", "failed", "cancelled"].includes(c.state)) setTimeout(() => location.reload(), 5000);
});

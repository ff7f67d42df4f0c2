"use strict";
async function loadStudies() {
  const page = await grainlab.get("/api/studies?limit=50");
  const body = document.querySelector("#studies tbody");
  body.replaceChildren(...page.items.map((s) => {
    const bar = grainlab.el("progress", { max: "1", value: String(s.progress) });
    const badge = grainlab.el("span"); grainlab.stateBadge(badge, s.state);
    const counts = Object.entries(s.counts).map(([k, v]) => `${v} ${k}`).join(", ");
    return grainlab.el("tr", { "data-study-id": String(s.id) },
      grainlab.el("td", {}, s.id), grainlab.el("td", {}, grainlab.el("a", { href: `/studies/${s.id}` }, s.name)),
      grainlab.el("td", {}, s.kind), grainlab.el("td", {}, badge), grainlab.el("td", {}, bar),
      grainlab.el("td", {}, counts), grainlab.el("td", {}, new Date(s.created_at).toLocaleString()));
  }));
  document.getElementById("pager").textContent = `${page.items.length} of ${page.total} studies`;
}
document.addEventListener("DOMContentLoaded", () => { loadStudies(); setInterval(loadStudies, 3000); });

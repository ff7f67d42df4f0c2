"use strict";
// Studies list: filters (kept in the address), pagination, live refresh of the visible page.
const state = { offset: 0, limit: 25, kind: "", state: "", name: "" };

function readQuery() {
  const q = new URLSearchParams(location.search);
  for (const k of ["kind", "state", "name"]) state[k] = q.get(k) || "";
  state.offset = Math.max(0, parseInt(q.get("offset") || "0", 10) || 0);
  state.limit = [10, 25, 50, 100].includes(+q.get("limit")) ? +q.get("limit") : 25;
  document.getElementById("f-name").value = state.name;
  document.getElementById("f-state").value = state.state;
  document.getElementById("f-limit").value = String(state.limit);
}

function query() {
  const q = new URLSearchParams();
  for (const k of ["kind", "state", "name"]) if (state[k]) q.set(k, state[k]);
  if (state.offset) q.set("offset", state.offset);
  q.set("limit", state.limit);
  return q.toString();
}

async function loadStudies() {
  const page = await grainlab.get(`/api/studies?${query()}`);
  const body = document.querySelector("#studies tbody");
  if (!page.items.length) {
    body.replaceChildren(grainlab.el("tr", {}, grainlab.el("td", { colspan: "7", class: "muted" },
      page.total ? "No studies on this page." : "No study matches. ", page.total ? "" : grainlab.el("a", { href: "/new" }, "Submit one."))));
  } else {
    body.replaceChildren(...page.items.map((s) => {
      const bar = grainlab.el("progress", { max: "1", value: String(s.progress), "aria-label": `progress of study ${s.id}` });
      const badge = grainlab.el("span"); grainlab.stateBadge(badge, s.state);
      return grainlab.el("tr", { "data-study-id": String(s.id) },
        grainlab.el("td", {}, s.id), grainlab.el("td", {}, grainlab.el("a", { href: `/studies/${s.id}` }, s.name)),
        grainlab.el("td", {}, s.kind), grainlab.el("td", {}, badge),
        grainlab.el("td", { class: "nowrap" }, bar, ` ${Math.round(100 * s.progress)} %`),
        grainlab.el("td", {}, `${s.total}: ${grainlab.countsText(s.counts)}`),
        grainlab.el("td", { class: "nowrap" }, grainlab.el("time", { datetime: s.created_at }, new Date(s.created_at).toLocaleString())));
    }));
  }
  const last = Math.min(page.total, state.offset + page.items.length);
  document.getElementById("pager").textContent = page.total ? `${state.offset + 1}–${last} of ${page.total} studies` : "0 studies";
  document.getElementById("prev").disabled = state.offset === 0;
  document.getElementById("next").disabled = last >= page.total;
  grainlab.ready();
}

function go() {
  history.replaceState(null, "", `/?${query()}`);
  loadStudies();
}

document.addEventListener("DOMContentLoaded", async () => {
  readQuery();
  const kinds = await grainlab.get("/api/kinds");
  const kindSel = document.getElementById("f-kind");
  for (const [name, k] of Object.entries(kinds)) kindSel.append(grainlab.el("option", { value: name }, `${name} — ${k.title}`));
  kindSel.value = state.kind;
  document.getElementById("filters").addEventListener("submit", (e) => {
    e.preventDefault();
    state.name = document.getElementById("f-name").value.trim();
    state.kind = kindSel.value; state.state = document.getElementById("f-state").value;
    state.limit = +document.getElementById("f-limit").value; state.offset = 0;
    go();
  });
  for (const id of ["f-kind", "f-state", "f-limit"]) document.getElementById(id).addEventListener("change", () =>
    document.getElementById("filters").requestSubmit());
  document.getElementById("prev").addEventListener("click", () => { state.offset = Math.max(0, state.offset - state.limit); go(); });
  document.getElementById("next").addEventListener("click", () => { state.offset += state.limit; go(); });
  await loadStudies();
  setInterval(() => { if (!document.hidden) loadStudies(); }, 3000);
});

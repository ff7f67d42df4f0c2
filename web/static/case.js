"use strict";
// Case page: every recorded variable plotted, parameters, summary, specimen, provenance, attempts, log tail.
const caseId = document.getElementById("case").dataset.caseId;
const FINISHED = ["done", "failed", "cancelled"];
// attempts that ended through no fault of the case: it was queued again, and runs on the next worker
const REQUEUED = { interrupted: "requeued: its worker was stopped (make down, SIGTERM); not a failure",
  lost: "requeued: its worker stopped beating; counts toward the retries after lost workers",
  timed_out: "requeued: stopped at the time limit; the next attempt goes on from its checkpoint" };
// a checkpoint's place in the case: "62 % (t = 0.41 s, step 5200)"
function mark(m) { return m ? `${Math.round(100 * (m.fraction || 0))} % (t = ${grainlab.fmt(m.time)} s, step ${m.iteration})` : ""; }
const SCALE = { Pa: [1e-3, "kPa"], N: [1e-3, "kN"], J: [1e-3, "kJ"] };
let kinds = null, plotted = false, timer = null;

function rows(tbody, entries) {
  document.querySelector(tbody).replaceChildren(...entries.map(([k, v]) =>
    grainlab.el("tr", {}, grainlab.el("th", { scope: "row" }, k), grainlab.el("td", {}, v))));
}
// Readable units of a declared unit ("1": dimensionless, shown [-]); none when it is not declared.
function scaled(units) { const [f, u] = SCALE[units] || [1, units]; return { f, u: u === "1" ? "-" : u || "" }; }
function labelled(text, s) { return s.u ? `${text} [${s.u}]` : text; }
// A variable's or scalar's declaration in the kind (what the file says comes first, when it says it).
function declared(kind, name) { return kind.outputs[name] || kind.summary[name] || kind.extras[name] || {}; }

async function plots(kind, summary) {
  const data = await grainlab.get(`/api/cases/${caseId}/curves?max_points=1000`);
  const box = document.getElementById("case-plots");
  box.replaceChildren();
  const coord = kind.coordinate, x = data.variables[coord], sx = scaled(x.units || declared(kind, coord).units);
  const order = [...kind.plots, ...Object.keys(data.variables).filter((n) => !kind.plots.includes(n))]
    .filter((name) => data.variables[name] && name !== coord);
  const divs = grainlab.plotBoxes(box, order, coord);
  order.forEach((name, i) => {
    const v = data.variables[name], sy = scaled(v.units || declared(kind, name).units);
    grainlab.plot(divs[i], [{ x: x.values.map((a) => (a === null ? null : a * sx.f)), y: v.values.map((a) => (a === null ? null : a * sy.f)),
      mode: "lines", type: "scatter", name, line: { color: "#1f77b4" } }], grainlab.layout({
      title: { text: v.long_name, font: { size: 14 } }, showlegend: false,
      xaxis: { title: { text: labelled(coord.replaceAll("_", " "), sx) } }, yaxis: { title: { text: labelled(name.replaceAll("_", " "), sy) } },
    }));
  });
  // provenance: what the file says about how it was made (the summary scalars are shown above)
  const skip = (k) => k.startsWith("param_") || k === "case_params" || k in kind.summary || k in summary;
  rows("#case-provenance tbody", Object.entries(data.attrs).filter(([k]) => !skip(k)).map(([k, v]) => [k, grainlab.fmt(v)]));
}

async function specimen(id) {
  if (!id) { rows("#case-specimen tbody", [["specimen", "none"]]); return; }
  try {
    const s = await grainlab.get(`/api/specimens/${encodeURIComponent(id)}`);
    const info = Object.entries(s.info || {}).map(([k, v]) => [k, grainlab.fmt(typeof v === "object" ? JSON.stringify(v) : v)]);
    rows("#case-specimen tbody", [["id", s.id], ["state", s.state], ["prepared by", s.worker || ""], ...(s.reason ? [["reason", s.reason]] : []), ...info]);
  } catch (e) {
    rows("#case-specimen tbody", [["id", id]]);
  }
}

async function load() {
  const c = await grainlab.get(`/api/cases/${caseId}`);
  const kind = kinds[c.kind];
  document.getElementById("case-title").textContent = `Case ${c.id} · ${c.kind}`;
  const link = document.getElementById("study-link");
  link.href = `/studies/${c.study_id}`; link.textContent = `← Study ${c.study_id}`;
  grainlab.stateBadge(document.getElementById("case-state"), c.state);
  document.getElementById("case-progress").value = c.progress;
  const st = c.status || {};
  document.getElementById("case-status").textContent = [`${Math.round(100 * c.progress)} %`, st.phase, c.state === "running" && st.eta_s ? `about ${Math.round(st.eta_s)} s left` : "",
    c.state === "running" && st.resumed_from ? `resumed at ${Math.round(100 * (st.resumed_from.fraction || 0))} %` : "",
    c.cache_hit ? `result reused from case ${c.source_case_id}` : ""].filter(Boolean).join(" · ");
  const reason = document.getElementById("case-reason");
  reason.hidden = !c.reason; reason.textContent = c.reason ? `Reason: ${c.reason}` : "";
  document.getElementById("result-link").hidden = c.state !== "done";
  document.getElementById("cancel-case").hidden = FINISHED.includes(c.state);
  document.getElementById("retry-case").hidden = !["failed", "cancelled"].includes(c.state);
  rows("#case-params tbody", [...Object.entries(c.params).map(([k, v]) => [grainlab.paramLabel(k, kind.params), grainlab.fmt(v)]),
    ["swept", Object.entries(c.point).map(([k, v]) => `${k}=${grainlab.fmt(v)}`).join(", ") || "none"], ["hash", c.hash]]);
  rows("#case-summary tbody", Object.entries(c.summary).map(([k, v]) => {
    const s = scaled(typeof v === "number" ? declared(kind, k).units : "");  // flags and notes have no unit
    return [labelled(k, s), grainlab.fmt(typeof v === "number" ? v * s.f : v)];
  }));
  document.querySelector("#case-attempts tbody").replaceChildren(...(c.attempts.length ? c.attempts.map((a) => grainlab.el("tr", {},
    ...[a.number, a.worker || "", new Date(a.started_at).toLocaleString(), a.ended_at ? new Date(a.ended_at).toLocaleString() : "", a.outcome,
      a.resumed_from ? mark(a.resumed_from) : "the start", mark(a.checkpoint), a.reason || ""]
      .map((v, i) => grainlab.el("td", i === 4 ? { title: REQUEUED[a.outcome], class: REQUEUED[a.outcome] && "muted" } : {},
        i === 4 && REQUEUED[a.outcome] ? `${v} (requeued)` : v)))) : [grainlab.el("tr", {}, grainlab.el("td", { colspan: "8", class: "muted" }, c.cache_hit ? "none: the result was reused" : "none yet"))]));
  const log = await grainlab.readerText(`/api/cases/${caseId}/log?lines=120`);
  const pre = document.getElementById("case-log");
  document.getElementById("log-needs-token").hidden = log.status !== 401;
  pre.textContent = log.ok ? log.text || "(empty)" : `(log unavailable: ${log.status})`;
  pre.scrollTop = pre.scrollHeight;
  await specimen(c.specimen);
  if (c.state === "done" && !plotted) { await plots(kind, c.summary); plotted = true; }
  grainlab.ready();
  return c;
}

async function act(method, path, what) {
  const r = await grainlab.write(method, path);
  if (r.ok) grainlab.toast(`${what}.`); else if (!r.cancelled) grainlab.toast(`${what} failed: ${grainlab.errorText(r.body)}`);
  poll();
}
async function poll() {
  clearTimeout(timer);
  const c = await load();
  if (!FINISHED.includes(c.state)) timer = setTimeout(poll, 2000);
}

document.addEventListener("DOMContentLoaded", async () => {
  kinds = await grainlab.get("/api/kinds");
  document.getElementById("cancel-case").addEventListener("click", () => act("POST", `/api/cases/${caseId}/cancel`, "Case cancelled"));
  document.getElementById("retry-case").addEventListener("click", () => act("POST", `/api/cases/${caseId}/retry`, "Case queued again"));
  document.getElementById("log-token").addEventListener("click", async () => { if (await grainlab.token(true)) poll(); });
  poll();
});

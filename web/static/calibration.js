"use strict";
// The calibration section of a study page (study.js calls calibrationView.draw on every refresh of a
// calibration study): state and counts, the best trial, the importance, three plots and the trials table.
const calibrationView = (() => {
  const AXIS = "axial_strain", CURVES = ["deviatoric_stress", "volumetric_strain"];
  const KPA = 1e-3;  // stresses are shown in kPa, as the comparison plots show them
  let drawnKey = "";

  const $ = (id) => document.getElementById(id);
  const el = (...a) => grainlab.el(...a);
  const fmt = (v) => grainlab.fmt(v);

  // The plot boxes, made on the first draw only: a sweep's page has none (and nothing to size).
  function boxes() {
    const box = $("cal-plots");
    const make = (id, label, extra = "") => $(id) || box.appendChild(
      el("div", { class: `plot ${extra}`.trim(), id, role: "img", "aria-label": label }));
    return { misfit: make("cal-misfit", "misfit against trial number, with the best so far"),
             plane: make("cal-params", "the trials in the plane of the free parameters, coloured by misfit"),
             best: make("cal-best", "the best trial's curves over the target's", "wide tall") };
  }

  function scored(history) {
    return history.filter((t) => t.state === "done" && t.misfit !== null && t.misfit !== undefined);
  }

  function drawHeader(cal, free) {
    grainlab.stateBadge($("cal-state"), cal.state);
    const run = Object.entries(cal.counts).map(([k, n]) => `${n} ${k}`).join(", ") || "none yet";
    $("cal-counts").textContent = `${cal.proposed} of ${cal.trials} trials proposed (${run}) · ${cal.method}`
      + (cal.parallel ? ` · ${cal.parallel} at once` : " · as many at once as the workers have slots");
    const best = $("cal-best-text");
    if (cal.best) {
      best.replaceChildren(`Best: trial ${cal.best.number}, misfit `, el("strong", { id: "cal-best-misfit" }, fmt(cal.best.misfit)),
        " at ", ...free.flatMap((k, i) => [i ? ", " : "", el("code", {}, k), ` = ${fmt(cal.best.params[k])}`]));
    } else {
      best.textContent = "No trial scored yet: the best appears as trials finish.";
    }
    const imp = $("cal-importance");
    if (cal.importance) {
      const parts = Object.entries(cal.importance).sort((a, b) => b[1] - a[1])
        .map(([k, v]) => `${k} ${Math.round(100 * v)} %`);
      imp.textContent = `Parameter importance (Optuna's PED-ANOVA, shares summing to 100 %): ${parts.join(", ")}.`;
    } else {
      imp.textContent = cal.state === "done" ? "No parameter importance (too few scored trials)."
        : "The parameter importance is computed once every trial has run.";
    }
    $("cal-reason").textContent = cal.reason ? `The calibration failed: ${cal.reason}` : "";
  }

  function drawMisfit(div, cal) {
    const done = scored(cal.history).sort((a, b) => a.number - b.number);
    let low = Infinity;
    const running = done.map((t) => (low = Math.min(low, t.misfit)));
    const traces = [
      { x: done.map((t) => t.number), y: done.map((t) => t.misfit), mode: "markers", type: "scatter", name: "trial",
        marker: { color: "#1f77b4", size: 8 }, text: done.map((t) => paramsText(t.params)),
        hovertemplate: "trial %{x}: misfit %{y:.4g}<br>%{text}<extra></extra>" },
      { x: done.map((t) => t.number), y: running, mode: "lines", type: "scatter", name: "best so far",
        line: { color: "#d62728", shape: "hv", width: 2 }, hoverinfo: "skip" },
    ];
    grainlab.plot(div, traces, grainlab.layout({
      title: { text: "Misfit by trial", font: { size: 14 } },
      xaxis: { title: { text: "trial" }, range: [-0.5, Math.max(cal.trials, 1) - 0.5], zeroline: false, dtick: cal.trials > 20 ? undefined : 1 },
      yaxis: { title: { text: "misfit [-]" }, rangemode: "tozero" }, showlegend: true,
    }));
  }

  function axisFor(name, bounds, kindParams) {
    const u = kindParams.properties[name] && kindParams.properties[name].unit;
    const b = Array.isArray(bounds) ? { low: bounds[0], high: bounds[1], log: bounds[2] === "log" } : bounds;
    const pad = (b.high - b.low) * 0.04;
    return { title: { text: `${name}${u && u !== "1" ? ` [${u}]` : ""}` }, zeroline: false,
      type: b.log ? "log" : "linear",
      range: b.log ? [Math.log10(b.low), Math.log10(b.high)] : [b.low - pad, b.high + pad] };
  }

  function drawPlane(div, cal, spec, kind) {
    const free = Object.keys(spec.free), [px, py] = free, done = scored(cal.history);
    const others = cal.history.filter((t) => !done.includes(t));
    const misfits = done.map((t) => t.misfit);
    const traces = [];
    if (py) {  // two (or more) free parameters: the trials in the plane of the first two
      traces.push({ x: done.map((t) => t.params[px]), y: done.map((t) => t.params[py]), mode: "markers", type: "scatter",
        name: "scored trial", text: done.map((t) => `trial ${t.number}: misfit ${fmt(t.misfit)}`),
        marker: { size: 11, color: misfits, colorscale: "Viridis", reversescale: true, showscale: true,
                  colorbar: { title: { text: "misfit" }, thickness: 14 }, line: { color: "#333", width: 0.5 } },
        hovertemplate: `%{text}<br>${px} %{x:.4g}, ${py} %{y:.4g}<extra></extra>` });
      if (others.length) traces.push({ x: others.map((t) => t.params[px]), y: others.map((t) => t.params[py]),
        mode: "markers", type: "scatter", name: "not scored", text: others.map((t) => `trial ${t.number}: ${t.state}`),
        marker: { symbol: "x-thin-open", size: 9, color: "#888" }, hovertemplate: "%{text}<extra></extra>" });
      if (cal.best) traces.push({ x: [cal.best.params[px]], y: [cal.best.params[py]], mode: "markers", type: "scatter",
        name: `best (trial ${cal.best.number})`, marker: { symbol: "star-open", size: 20, color: "#d62728", line: { width: 2 } },
        hoverinfo: "skip" });
    } else {  // one free parameter: misfit against it
      traces.push({ x: done.map((t) => t.params[px]), y: misfits, mode: "markers", type: "scatter", name: "scored trial",
        text: done.map((t) => `trial ${t.number}`), marker: { size: 9, color: "#1f77b4" },
        hovertemplate: `%{text}: ${px} %{x:.4g}, misfit %{y:.4g}<extra></extra>` });
      if (cal.best) traces.push({ x: [cal.best.params[px]], y: [cal.best.misfit], mode: "markers", type: "scatter",
        name: `best (trial ${cal.best.number})`, marker: { symbol: "star-open", size: 18, color: "#d62728" }, hoverinfo: "skip" });
    }
    const title = py ? `Trials in (${px}, ${py})${free.length > 2 ? ` (2 of ${free.length} free parameters)` : ""}`
      : `Misfit against ${px}`;
    grainlab.plot(div, traces, grainlab.layout({
      title: { text: title, font: { size: 14 } },
      xaxis: axisFor(px, spec.free[px], kind.params),
      yaxis: py ? axisFor(py, spec.free[py], kind.params) : { title: { text: "misfit [-]" }, rangemode: "tozero" },
      showlegend: true,
    }));
  }

  // The best trial's curves (one case per target) over the targets' curves: q on top, εv below.
  function drawBest(div, cal, spec, kind, curves) {
    const traces = [];
    const many = spec.target.length > 1;
    spec.target.forEach((target, i) => {
      // one target: black points under a red line; several: one colour per target, its points and its case
      const colour = many ? grainlab.palette[i % grainlab.palette.length] : "#000000";
      const simColour = many ? colour : "#d62728";
      const label = target.label || `${fmt(target.confining_pressure_kpa)} kPa`;
      const caseId = cal.best ? cal.best.cases[i] : null, sim = caseId !== null && curves.get(caseId);
      CURVES.forEach((name, row) => {
        const axis = row ? "y2" : "y", factor = name === "deviatoric_stress" ? KPA : 1;
        if (target.curves && target.curves[name]) traces.push({
          x: target.curves[AXIS], y: target.curves[name].map((v) => v * factor), xaxis: "x", yaxis: axis,
          mode: "markers", type: "scatter", name: `target ${label}`, legendgroup: `t${i}`, showlegend: row === 0,
          marker: { color: colour, size: 6, symbol: "circle-open" }, meta: { target: i, curve: name } });
        if (sim && sim[name]) traces.push({
          x: sim[AXIS].values, y: sim[name].values.map((v) => (v === null ? null : v * factor)), xaxis: "x", yaxis: axis,
          mode: "lines", type: "scatter", name: `trial ${cal.best.number} (case ${caseId}) at ${label}`,
          legendgroup: `s${i}`, showlegend: row === 0, line: { color: simColour, width: 2 },
          meta: { case: caseId, curve: name } });
      });
    });
    const ev = kind.outputs.volumetric_strain;
    grainlab.plot(div, traces, grainlab.layout({
      title: { text: cal.best ? `Best trial ${cal.best.number} against the target` : "The target (no trial scored yet)",
               font: { size: 14 } },
      xaxis: { title: { text: "axial strain [-]" }, anchor: "y2", zeroline: false },
      yaxis: { title: { text: "deviatoric stress [kPa]" }, domain: [0.55, 1] },
      yaxis2: { title: { text: "volumetric strain [-]" }, domain: [0, 0.45] },
      annotations: ev ? [{ text: ev.long_name, xref: "paper", yref: "paper", x: 0, y: 0.47, showarrow: false,
                           xanchor: "left", font: { size: 11, color: "#5b6675" } }] : [],
      showlegend: true, hovermode: "closest",
    }));
  }

  function paramsText(params) {
    return Object.entries(params).map(([k, v]) => `${k}=${fmt(v)}`).join(", ");
  }
  function partsText(parts) {
    return parts.map((p) => {
      const { confining_pressure_kpa: pk, ...rest } = p;
      return `${fmt(pk)} kPa: ${Object.entries(rest).map(([k, v]) => `${k.replaceAll("_", " ")} ${fmt(v)}`).join(", ")}`;
    }).join("; ");
  }

  function drawTable(cal, free, kind) {
    const heads = ["Trial", ...free.map((k) => grainlab.paramLabel(k, kind.params)), "State", "Misfit", "By target",
      "Reason", "Cases"];
    $("cal-trials").querySelector("thead").replaceChildren(el("tr", {}, ...heads.map((h) => el("th", { scope: "col" }, h))));
    const best = cal.best ? cal.best.number : null;
    const rows = [...cal.history].sort((a, b) => a.number - b.number).map((t) => {
      const badge = el("span"); grainlab.stateBadge(badge, t.state);
      const links = t.cases.flatMap((id, i) => [i ? " " : "", el("a", { href: `/cases/${id}` }, `case ${id}`)]);
      return el("tr", { "data-trial": String(t.number), class: t.number === best ? "best" : undefined },
        el("td", { class: "num" }, String(t.number), t.number === best ? el("span", { class: "best-mark", title: "best trial" }, " ★") : ""),
        ...free.map((k) => el("td", { class: "num" }, fmt(t.params[k]))),
        el("td", {}, badge), el("td", { class: "num" }, fmt(t.misfit)), el("td", {}, partsText(t.parts || [])),
        el("td", {}, (t.reason || "").slice(0, 300)), el("td", { class: "nowrap" }, ...links));
    });
    $("cal-trials").querySelector("tbody").replaceChildren(...rows);
  }

  // The best trial's curves: from what the page loaded through the curves endpoints, else fetched here.
  async function bestCurves(cal, S) {
    if (!cal.best) return;
    const names = [AXIS, ...CURVES].join(",");
    await Promise.all(cal.best.cases.filter((id) => !S.curves.has(id)).map(async (id) => {
      const data = await grainlab.get(`/api/cases/${id}/curves?names=${names}&max_points=400`);
      S.curves.set(id, data.variables);
    }));
  }

  async function draw(study, S) {
    const cal = study.calibration, spec = study.spec.calibrate, kind = S.kind;
    if (!cal || !spec) return;
    $("calibration").hidden = false;
    const free = Object.keys(spec.free);
    drawHeader(cal, free);
    await bestCurves(cal, S);
    const key = JSON.stringify([cal, cal.best ? cal.best.cases.map((id) => S.curves.has(id)) : []]);
    if (key === drawnKey) return;  // nothing new: keep the plots (and a zoom) as they are
    drawnKey = key;
    const b = boxes();
    drawMisfit(b.misfit, cal);
    drawPlane(b.plane, cal, spec, kind);
    drawBest(b.best, cal, spec, kind, S.curves);
    drawTable(cal, free, kind);
  }

  return { draw };
})();

// Shared helpers of the dashboard pages: API calls, formatting, one colour per parameter value.
"use strict";
const grainlab = {
  async get(path) {
    const r = await fetch(path, { headers: { Accept: "application/json" } });
    if (!r.ok) throw new Error(`${path}: ${r.status}`);
    return r.json();
  },
  palette: ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#7f7f7f", "#bcbd22"],
  colourFor(values, value) {
    const sorted = [...new Set(values.map(String))].sort((a, b) => Number(a) - Number(b) || a.localeCompare(b));
    return this.palette[sorted.indexOf(String(value)) % this.palette.length];
  },
  stateBadge(el, state) { el.textContent = state; el.className = `state ${state}`; },
  fmt(v) { return typeof v === "number" ? (Math.abs(v) >= 1e4 || (v !== 0 && Math.abs(v) < 1e-3) ? v.toExponential(3) : +v.toPrecision(4)) : String(v); },
  el(tag, attrs = {}, ...children) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
    for (const c of children) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
    return e;
  },
};

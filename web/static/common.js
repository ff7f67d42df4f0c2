// Shared helpers of the dashboard pages: API calls, the write token, formatting, one colour per value.
"use strict";
const grainlab = {
  async get(path) {
    const r = await fetch(path, { headers: { Accept: "application/json" } });
    if (r.status === 401 && this.login()) return new Promise(() => {});  // the page is leaving: no error to draw
    if (!r.ok) throw new Error(`${path}: ${r.status}`);
    return r.json();
  },

  // Reads refused (a read token is set and there is no session yet): the login page, then back here.
  login() {
    if (location.pathname === "/login") return false;
    location.replace(`/login?next=${encodeURIComponent(location.pathname + location.search)}`);
    return true;
  },
  async logout() {
    await fetch("/logout", { method: "POST" });
    location.replace("/login");
  },

  // The write token: asked once in a dialog, kept in sessionStorage (this tab only).
  tokenKey: "grainlab-token",
  askToken() {
    const dialog = document.getElementById("token-dialog");
    const input = document.getElementById("token-input");
    return new Promise((resolve) => {
      const done = (value) => {
        dialog.removeEventListener("close", onClose);
        resolve(value);
      };
      const onClose = () => {
        const value = dialog.returnValue === "ok" ? input.value.trim() : "";
        if (value) sessionStorage.setItem(this.tokenKey, value);
        grainlab.showForget();
        done(value);
      };
      dialog.addEventListener("close", onClose);
      document.getElementById("token-cancel").onclick = () => dialog.close("");
      input.value = "";
      dialog.returnValue = "";
      dialog.showModal();
      input.focus();
    });
  },
  async token(force = false) {
    const stored = sessionStorage.getItem(this.tokenKey);
    if (stored && !force) return stored;
    return this.askToken();
  },
  showForget() {
    const b = document.getElementById("forget-token");
    if (b) b.hidden = !sessionStorage.getItem(this.tokenKey);
  },

  // A write: asks for the token when needed, again once if the server refuses it (401).
  async write(method, path, body) {
    for (let tries = 0; tries < 2; tries++) {
      const token = await this.token(tries > 0);
      if (!token) return { ok: false, status: 0, cancelled: true, body: null };
      const r = await fetch(path, {
        method, headers: { Authorization: `Bearer ${token}`, "Content-Type": "application/json", Accept: "application/json" },
        body: body === undefined ? undefined : JSON.stringify(body),
      });
      let data = null;
      try { data = await r.json(); } catch (e) { data = null; }
      if (r.status === 401) { sessionStorage.removeItem(this.tokenKey); this.toast("The token was refused; give it again."); continue; }
      return { ok: r.ok, status: r.status, body: data };
    }
    return { ok: false, status: 401, body: null };
  },
  // A read for token holders only (a case's log): sends the stored token if any, never asks for one;
  // the session cookie goes with it by itself (same origin), so a logged-in reader sees the log.
  async readerText(path) {
    const token = sessionStorage.getItem(this.tokenKey);
    const r = await fetch(path, { headers: token ? { Authorization: `Bearer ${token}` } : {} });
    return { ok: r.ok, status: r.status, text: r.ok ? await r.text() : "" };
  },
  async post(path, body) {  // a read-only POST (preview): no token
    const r = await fetch(path, { method: "POST", headers: { "Content-Type": "application/json", Accept: "application/json" },
      body: JSON.stringify(body) });
    let data = null;
    try { data = await r.json(); } catch (e) { data = null; }
    return { ok: r.ok, status: r.status, body: data };
  },
  errorText(body) {
    if (!body) return "no answer";
    if (typeof body.detail === "string") return body.detail;
    if (Array.isArray(body.detail)) return body.detail.map((d) => `${d.loc.join(".")}: ${d.msg}`).join("; ");
    return JSON.stringify(body);
  },
  toast(text) {
    const t = document.getElementById("toast");
    if (!t) return;
    t.textContent = text; t.classList.add("show");
    clearTimeout(this._toast); this._toast = setTimeout(() => t.classList.remove("show"), 5000);
  },

  // One colour per value of a parameter, stable for a study: the index of the value among all its cases' values.
  palette: ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#7f7f7f", "#bcbd22"],
  sortedValues(values) {
    return [...new Set(values.map((v) => JSON.stringify(v)))].map((s) => JSON.parse(s))
      .sort((a, b) => (typeof a === "number" && typeof b === "number") ? a - b : String(a).localeCompare(String(b)));
  },
  colourFor(values, value) {
    const sorted = this.sortedValues(values).map((v) => JSON.stringify(v));
    const i = sorted.indexOf(JSON.stringify(value));
    if (sorted.length > this.palette.length && typeof value === "number") {  // many values: a continuous scale
      const t = sorted.length > 1 ? i / (sorted.length - 1) : 0;
      return `hsl(${Math.round(240 - 240 * t)}, 70%, 45%)`;
    }
    return this.palette[Math.max(0, i) % this.palette.length];
  },
  stateBadge(el, state) { el.textContent = state; el.className = `state ${state}`; },
  fmt(v) {
    if (v === null || v === undefined) return "";
    if (typeof v === "number") return (Math.abs(v) >= 1e5 || (v !== 0 && Math.abs(v) < 1e-3)) ? v.toExponential(3) : String(+v.toPrecision(4));
    if (Array.isArray(v)) return v.map((x) => this.fmt(x)).join(", ");
    return String(v);
  },
  countsText(counts) {
    const order = ["done", "running", "preparing", "queued", "failed", "cancelled"];
    return order.filter((k) => counts[k]).map((k) => `${counts[k]} ${k}`).join(", ") || "no cases";
  },
  el(tag, attrs = {}, ...children) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs)) if (v !== undefined && v !== null && v !== false) e.setAttribute(k, v === true ? "" : v);
    for (const c of children) if (c !== undefined && c !== null) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
    return e;
  },
  paramLabel(name, schema) {
    const p = schema && schema.properties && schema.properties[name];
    const u = p && p.unit && p.unit !== "1" ? ` [${p.unit}]` : "";
    const sym = p && p.symbol ? ` (${p.symbol})` : "";
    return `${name}${sym}${u}`;
  },
  // Values that are the same for every case: displayed once; the rest vary.
  fixedAndVarying(cases) {
    if (!cases.length) return { fixed: {}, varying: [] };
    const first = cases[0].params, fixed = {}, varying = [];
    for (const k of Object.keys(first)) {
      const s = JSON.stringify(first[k]);
      if (cases.every((c) => JSON.stringify(c.params[k]) === s)) fixed[k] = first[k]; else varying.push(k);
    }
    return { fixed, varying };
  },
  // Marks the page as drawn (tests and timing read data-ready and data-ready-ms).
  ready() {
    if (!document.body.dataset.readyMs) document.body.dataset.readyMs = String(Math.round(performance.now()));
    document.body.dataset.ready = "1";
  },
  plotConfig: { displaylogo: false, toImageButtonOptions: { format: "png", scale: 2 } },
  // The boxes of the plots of names against coord, all in the grid before any is drawn (a plot takes
  // the size its box has when drawn, and a lone box in the grid spans the whole row).
  plotBoxes(box, names, coord) {
    return names.map((name) => document.getElementById(`plot-${name}`) || box.appendChild(
      this.el("div", { class: "plot", id: `plot-${name}`, role: "img", "aria-label": `${name} against ${coord}` })));
  },
  // Draws a plot and keeps it as wide as its box: Plotly's responsive mode follows the window only,
  // not a box that the grid reflows (another plot placed beside it, a scrollbar, a narrower page).
  plot(div, traces, layout) {
    if (!this.sized) {
      this.sized = new WeakSet();
      this.sizer = new ResizeObserver((entries) => {
        for (const { target, contentRect } of entries) {
          const drawn = target._fullLayout && target._fullLayout.width;
          if (drawn && contentRect.width && Math.abs(contentRect.width - drawn) > 0.5) Plotly.Plots.resize(target).catch(() => {});
        }
      });
    }
    if (!this.sized.has(div)) { this.sized.add(div); this.sizer.observe(div); }
    return Plotly.react(div, traces, layout, this.plotConfig);
  },
  layout(extra) {
    if (extra && extra.title) extra.title = Object.assign({ x: 0.01, xanchor: "left" }, extra.title);
    return Object.assign({ margin: { t: 40, r: 10, b: 60, l: 70 }, font: { size: 12 },
      legend: { orientation: "h", x: 0, y: -0.3, yanchor: "top", font: { size: 11 } }, hovermode: "closest" }, extra);
  },
};
document.addEventListener("DOMContentLoaded", () => {
  grainlab.showForget();
  const b = document.getElementById("forget-token");
  if (b) b.addEventListener("click", () => { sessionStorage.removeItem(grainlab.tokenKey); grainlab.showForget(); grainlab.toast("Token forgotten."); });
  const out = document.getElementById("logout");
  if (out) out.addEventListener("click", () => grainlab.logout());
});

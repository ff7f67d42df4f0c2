// The login form: the token goes once in an Authorization header (never in a URL); the server
// answers with an HttpOnly session cookie, then the page the reader came from is opened again.
"use strict";
function nextPage() {
  const next = new URLSearchParams(location.search).get("next") || "/";
  // Only a path of this site: "//host" or "/\host" would leave it
  return /^\/(?![\/\\])/.test(next) ? next : "/";
}

document.addEventListener("DOMContentLoaded", () => {
  const form = document.getElementById("login-form");
  const input = document.getElementById("login-token");
  const error = document.getElementById("login-error");
  input.focus();
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    error.hidden = true;
    const r = await fetch("/login", { method: "POST", headers: { Authorization: `Bearer ${input.value.trim()}` } });
    if (r.ok) { location.replace(nextPage()); return; }
    let detail = "";
    try { detail = (await r.json()).detail; } catch (err) { detail = ""; }
    error.textContent = r.status === 401 ? "This token is refused." : `Login failed (${r.status}): ${detail}`;
    error.hidden = false;
    input.select();
  });
  grainlab.ready();
});

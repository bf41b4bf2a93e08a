// millcal dashboard: a hash router over the views, the token field and the polling loop.
// Everything comes from the API under /api/v1; no external script or asset is loaded.
import { get, message, token } from "./api.js";
import * as actions from "./views/actions.js";
import * as campaigns from "./views/campaigns.js";
import * as diagnoses from "./views/diagnoses.js";
import * as jobs from "./views/jobs.js";
import * as overview from "./views/overview.js";
import * as sets from "./views/sets.js";

const ROUTES = [
  [/^\/?$/, overview.page],
  [/^\/sets$/, sets.list],
  [/^\/sets\/(\d+)$/, sets.detail],
  [/^\/campaigns$/, campaigns.list],
  [/^\/campaigns\/(\d+)$/, campaigns.detail],
  [/^\/jobs$/, jobs.list],
  [/^\/jobs\/(\d+)$/, jobs.detail],
  [/^\/diagnoses$/, diagnoses.list],
  [/^\/diagnoses\/(\d+)$/, diagnoses.detail],
  [/^\/actions$/, actions.page],
];
const POLL_MS = 3000;
const view = document.getElementById("view");
let current = null; // {generation, refresh}
let generation = 0;

/** The route of the location hash: [view function, path arguments, query]. */
function route() {
  const [path, search] = location.hash.replace(/^#/, "").split("?");
  const query = Object.fromEntries(new URLSearchParams(search || ""));
  for (const [re, fn] of ROUTES) {
    const m = path.match(re);
    if (m) return [fn, m.slice(1), query];
  }
  return [null, [], query];
}

async function show() {
  const gen = ++generation;
  const [fn, args, query] = route();
  const path = location.hash.replace(/^#/, "").split("?")[0] || "/";
  for (const a of document.querySelectorAll("header nav a")) {
    const href = a.getAttribute("href").slice(1);
    const active = href === "/" ? path === "/" : path.startsWith(href);
    if (active) a.setAttribute("aria-current", "page");
    else a.removeAttribute("aria-current");
  }
  view.innerHTML = "";
  view.setAttribute("aria-busy", "true");
  const ctx = { root: view, alive: () => gen === generation, query, go: (hash) => (location.hash = hash) };
  current = { generation: gen, refresh: null };
  if (!fn) {
    view.innerHTML = `<h2>Not found</h2>${message("No page here; pick a section above.", "error")}`;
  } else {
    try {
      const handle = await fn(ctx, args, query);
      if (ctx.alive()) current.refresh = handle && handle.refresh;
    } catch (e) {
      if (ctx.alive()) view.innerHTML += message(`Could not load this page: ${e.message}`, "error");
    }
  }
  view.removeAttribute("aria-busy");
  const heading = view.querySelector("h2");
  if (heading && gen > 1) {
    heading.tabIndex = -1;
    heading.focus({ preventScroll: true });
  }
}

let polling = false;
async function poll() {
  if (polling || document.visibilityState !== "visible" || !current || !current.refresh) return;
  polling = true;
  const gen = current.generation;
  try {
    await current.refresh();
  } catch (e) {
    if (gen === generation) document.getElementById("health").textContent = `refresh failed: ${e.message}`;
  } finally {
    polling = false;
  }
}

async function health() {
  const el = document.getElementById("health");
  try {
    const h = await get("/health");
    el.textContent = `API ${h.status} · v${h.version}`;
    el.className = "ok";
  } catch (e) {
    el.textContent = `API unreachable (${e.message})`;
    el.className = "error";
  }
}

function tokenForm() {
  const form = document.getElementById("token-form");
  const input = document.getElementById("token");
  const status = document.getElementById("token-state");
  const say = () => (status.textContent = token.get() ? "token set for this tab" : "no token: read only");
  input.value = token.get();
  form.addEventListener("submit", (e) => {
    e.preventDefault();
    token.set(input.value.trim());
    say();
  });
  document.getElementById("token-forget").addEventListener("click", () => {
    token.set("");
    input.value = "";
    say();
  });
  say();
}

tokenForm();
window.addEventListener("hashchange", show);
show();
health();
setInterval(poll, POLL_MS);
setInterval(health, 15000);

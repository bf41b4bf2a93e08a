// The API client of the dashboard and the small formatting helpers every view uses.
// The token is kept in sessionStorage (this tab only) and sent as a Bearer token.

const BASE = "/api/v1";
const TOKEN_KEY = "millcal-token";

export const token = {
  get: () => sessionStorage.getItem(TOKEN_KEY) || "",
  set: (t) => (t ? sessionStorage.setItem(TOKEN_KEY, t) : sessionStorage.removeItem(TOKEN_KEY)),
};

/** An API error: the HTTP status and the server's `detail`. */
export class ApiError extends Error {
  constructor(status, detail) {
    super(detail || `HTTP ${status}`);
    this.status = status;
  }
}

function headers(extra = {}) {
  const t = token.get();
  return t ? { Authorization: `Bearer ${t}`, ...extra } : extra;
}

async function answer(r) {
  const type = r.headers.get("content-type") || "";
  const body = type.includes("json") ? await r.json() : await r.text();
  if (!r.ok) {
    let detail = typeof body === "string" ? body : body.detail;
    if (r.status === 401) detail = `${detail}: enter the API token at the top of the page`;
    throw new ApiError(r.status, detail);
  }
  return body;
}

/** GET a path under /api/v1 (JSON or text). */
export async function get(path) {
  return answer(await fetch(BASE + path, { headers: headers() }));
}

/** POST a JSON body (or nothing) to a path under /api/v1. */
export async function post(path, body, extra = {}) {
  const init = { method: "POST", headers: headers(body === undefined ? extra : { "Content-Type": "application/json", ...extra }) };
  if (body !== undefined) init.body = typeof body === "string" ? body : JSON.stringify(body);
  return answer(await fetch(BASE + path, init));
}

/** Download what GET path answers as a file (the token travels in the header). */
export async function download(path, filename) {
  const r = await fetch(BASE + path, { headers: headers() });
  if (!r.ok) return answer(r);
  const url = URL.createObjectURL(await r.blob());
  const a = document.createElement("a");
  a.href = url;
  a.download = filename;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
}

/** Open what GET path answers in a new tab; with a token it travels in the header
 * (a plain link cannot send it when reads need a token). */
export async function openPage(path) {
  const tab = window.open("", "_blank");
  try {
    const r = await fetch(BASE + path, { headers: headers() });
    if (!r.ok) await answer(r);
    tab.location = URL.createObjectURL(await r.blob());
  } catch (e) {
    tab.close();
    throw e;
  }
}

// ------------------------------------------------------------------ formatting
const ENTITIES = { "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" };

/** Text made safe for HTML. */
export const esc = (s) => String(s ?? "").replace(/[&<>"']/g, (c) => ENTITIES[c]);

/** A number with `digits` significant digits ("–" when missing or not finite). */
export function fmt(v, digits = 4) {
  if (typeof v === "boolean") return v ? "yes" : "no";
  if (typeof v !== "number") return v == null ? "–" : esc(v);
  if (!Number.isFinite(v)) return "–";
  const a = Math.abs(v);
  if (a !== 0 && (a >= 1e5 || a < 1e-3)) return v.toExponential(digits - 1).replace(/\.?0+e/, "e");
  return String(Number(v.toPrecision(digits)));
}

/** A number in a table cell: the text shown and the exact value in data-value. */
export const num = (v, digits = 4) => `<span class="num" data-value="${esc(v)}">${fmt(v, digits)}</span>`;

/** A duration in seconds as "1 h 5 min", "3 min 20 s" or "12 s". */
export function duration(s) {
  if (s == null || !Number.isFinite(s)) return "–";
  s = Math.max(0, Math.round(s));
  if (s >= 3600) return `${Math.floor(s / 3600)} h ${Math.round((s % 3600) / 60)} min`;
  if (s >= 60) return `${Math.floor(s / 60)} min ${s % 60} s`;
  return `${s} s`;
}

/** A unix time as local "YYYY-MM-DD HH:MM" (":SS" too with `seconds`). */
export function date(t, seconds = false) {
  if (t == null) return "–";
  const d = new Date(t * 1000);
  const p = (n) => String(n).padStart(2, "0");
  const hm = `${p(d.getHours())}:${p(d.getMinutes())}${seconds ? `:${p(d.getSeconds())}` : ""}`;
  return `${d.getFullYear()}-${p(d.getMonth() + 1)}-${p(d.getDate())} ${hm}`;
}

/** Conditions such as {rpm: 20} as "rpm = 20". */
export const conditions = (c) =>
  Object.entries(c || {}).map(([k, v]) => `${esc(k)} = ${fmt(v)}`).join(", ") || "–";

/** A progress bar with its percentage (an accessible meter). */
export function bar(fraction, label = "progress") {
  const pct = Math.round(100 * Math.min(1, Math.max(0, fraction || 0)));
  return `<span class="bar" role="progressbar" aria-label="${esc(label)}" aria-valuemin="0"
    aria-valuemax="100" aria-valuenow="${pct}"><i style="width:${pct}%"></i></span> <span class="pct">${pct} %</span>`;
}

/** A job or campaign state as a badge. */
export const state = (s) => `<span class="state ${esc(s)}">${esc(s)}</span>`;

/** A message box: `kind` is "error", "ok" or "note"; `html` (trusted markup, e.g. a link) follows the text. */
export const message = (text, kind = "note", html = "") =>
  `<p class="msg ${kind}" role="${kind === "error" ? "alert" : "status"}">${esc(text)}${html}</p>`;

/** A paging control for a list answered as {items, total, limit, offset}. */
export function pager(page, label) {
  const from = page.total ? page.offset + 1 : 0;
  const to = page.offset + page.items.length;
  return `<nav class="pager" aria-label="${esc(label)} pages"><span>${from}–${to} of ${page.total}</span>
    <button type="button" data-page="${Math.max(0, page.offset - page.limit)}" ${page.offset ? "" : "disabled"}>Previous</button>
    <button type="button" data-page="${page.offset + page.limit}" ${to < page.total ? "" : "disabled"}>Next</button></nav>`;
}

/** A table: `head` are the column titles, `rows` the <tr> strings. */
export function table(head, rows, { id = "", caption = "", empty = "nothing yet" } = {}) {
  const body = rows.length ? rows.join("") : `<tr><td colspan="${head.length}" class="empty">${esc(empty)}</td></tr>`;
  return `<div class="scroll"><table ${id ? `id="${esc(id)}"` : ""}>${caption ? `<caption>${esc(caption)}</caption>` : ""}
    <thead><tr>${head.map((h) => `<th scope="col">${h}</th>`).join("")}</tr></thead><tbody>${body}</tbody></table></div>`;
}

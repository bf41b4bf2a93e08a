// millcal dashboard: reads the public API every few seconds (no external scripts).
const api = (path) => fetch(`/api/v1${path}`).then((r) => (r.ok ? r.json() : Promise.reject(r.status)));
const esc = (s) => String(s ?? "").replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" })[c]);
const bar = (f) => `<span class="bar"><i style="width:${Math.round(100 * (f || 0))}%"></i></span> ${Math.round(100 * (f || 0))} %`;
const fmt = (v) => (typeof v === "number" ? Number(v.toPrecision(4)) : v);

function rows(id, html) { document.querySelector(`#${id} tbody`).innerHTML = html.join(""); }

async function refresh() {
  try {
    const h = await api("/health");
    document.getElementById("health").textContent = `v${h.version} · ${h.status}`;
    const m = await api("/metrics");
    document.getElementById("metrics").innerHTML = [
      ["queued", m.queue_depth], ["running", m.running], ["succeeded", m.jobs.succeeded],
      ["failed", m.jobs.failed], ["workers alive", m.workers_alive],
      ["jobs / min", fmt(m.throughput_jobs_per_min)],
    ].map(([k, v]) => `<div class="card">${k}<b>${esc(v)}</b></div>`).join("");
    const c = await api("/campaigns?limit=20");
    rows("campaigns", c.items.map((x) => `<tr><td>${x.id}</td><td>${esc(x.name)}</td>
      <td class="${x.state}">${x.state}</td><td>${bar(x.progress)}</td><td>${x.runs_done}/${x.runs_submitted}</td>
      <td>${x.budget}</td><td>${x.parameter_set_ids.join(", ")}</td></tr>`));
    const s = await api("/parameter-sets?limit=20");
    rows("sets", s.items.map((x) => `<tr><td>${x.id}</td><td>${esc(x.name)}</td><td>${x.version}</td>
      <td>${x.passed ? "yes" : "no"}</td>
      <td>${Object.entries(x.parameters).map(([k, v]) => `${esc(k)} = ${fmt(v)}`).join("<br>")}</td>
      <td><a href="/api/v1/parameter-sets/${x.id}/export?format=json">json</a> ·
          <a href="/api/v1/parameter-sets/${x.id}/export?format=liggghts">liggghts</a></td></tr>`));
    const j = await api("/jobs?limit=30");
    rows("jobs", j.items.map((x) => `<tr><td>${x.id}</td><td>${x.kind}</td><td class="${x.state}">${x.state}</td>
      <td>${bar(x.progress)}</td><td>${esc(x.phase)}</td><td>${x.attempts}</td><td>${esc(x.worker)}</td>
      <td>${esc(x.error)}</td></tr>`));
  } catch (e) {
    document.getElementById("health").textContent = `unreachable (${e})`;
  }
}
refresh();
setInterval(refresh, 3000);

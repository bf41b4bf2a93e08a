// The overview: the queue at a glance, active campaigns, the latest sets and diagnoses.
import { bar, date, esc, fmt, get, num, state, table } from "../api.js";
import { verified } from "./sets.js";

function cards(m) {
  const items = [["queued", m.queue_depth], ["running", m.running], ["succeeded", m.jobs.succeeded], ["failed", m.jobs.failed],
    ["workers alive", m.workers_alive], ["jobs / min (10 min)", fmt(m.throughput_jobs_per_min, 3)]];
  return `<ul class="cards" id="metrics">${items.map(([k, v]) => `<li class="card" data-metric="${esc(k)}"><span>${esc(k)}</span><b>${v}</b></li>`).join("")}</ul>`;
}

export async function page(ctx) {
  ctx.root.innerHTML = `<h2>Overview</h2><div id="overview"></div>`;
  const draw = async () => {
    const [m, camps, sets, diags, running] = await Promise.all([get("/metrics"), get("/campaigns?limit=5"), get("/parameter-sets?limit=5"),
      get("/diagnoses?limit=5"), get("/jobs?state=running&limit=10")]);
    if (!ctx.alive()) return;
    document.getElementById("overview").innerHTML = `${cards(m)}
      <div class="row"><section><h3>Campaigns</h3>${table(["campaign", "state", "DEM runs"], camps.items.map((c) => `<tr><td><a href="#/campaigns/${c.id}">${esc(c.name)}</a></td>
        <td>${state(c.state)}</td><td>${bar(c.budget ? c.runs_done / c.budget : c.progress, `runs of ${c.name}`)} ${c.runs_done} / ${c.budget}</td></tr>`), { empty: "no campaign yet" })}
        <p><a href="#/campaigns">All campaigns</a></p></section>
      <section><h3>Latest calibrated sets</h3>${table(["set", "parameters", "verification", "date"], sets.items.map((s) => `<tr><td><a href="#/sets/${s.id}">${esc(s.name)} v${s.version}</a></td>
        <td>${Object.entries(s.parameters).map(([k, v]) => `${esc(k)} = ${num(v)}`).join("<br>")}</td><td>${verified(s.passed)}</td><td>${date(s.created)}</td></tr>`), { empty: "no set yet" })}
        <p><a href="#/sets">All sets</a></p></section></div>
      <div class="row"><section><h3>Running jobs</h3>${table(["job", "kind", "progress", "phase"], running.items.map((j) => `<tr><td><a href="#/jobs/${j.id}">job ${j.id}</a></td>
        <td>${esc(j.kind)}</td><td>${bar(j.progress, `job ${j.id}`)}</td><td>${esc(j.phase || "–")}</td></tr>`), { empty: "nothing running" })}
        <p><a href="#/jobs">All jobs</a></p></section>
      <section><h3>Latest diagnoses</h3>${table(["diagnosis", "state", "verdict", "date"], diags.items.map((d) => `<tr><td><a href="#/diagnoses/${d.id}">diagnosis ${d.id}</a></td>
        <td>${state(d.state)}</td><td>${esc(d.verdict || "–")}</td><td>${date(d.created)}</td></tr>`), { empty: "no diagnosis yet" })}
        <p><a href="#/diagnoses">All diagnoses</a></p></section></div>
      <h3>Workers</h3>${table(["worker", "state", "job", "last heartbeat"], m.workers.map((w) => `<tr><td>${esc(w.id)}</td><td>${esc(w.state)}${w.alive ? "" : " (gone)"}</td>
        <td>${w.job_id ? `<a href="#/jobs/${w.job_id}">job ${w.job_id}</a>` : "–"}</td><td>${fmt(w.heartbeat_age_s, 2)} s ago</td></tr>`), { empty: "no worker has started" })}`;
  };
  await draw();
  return { refresh: draw };
}

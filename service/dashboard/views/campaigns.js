// Campaigns: the list with live progress, and one campaign: its runs as they finish,
// the design in parameter space and, once calibrated, the plots of its set.
import { bar, date, duration, esc, get, message, num, pager, post, state, table } from "../api.js";
import { PALETTE } from "../plot.js";
import { calibrationPlots, defaultPair, designScatter, scalesOf } from "./calibration.js";
import { target } from "./sets.js";

const PAGE = 25;
const ACTIVE = ["queued", "running"];
const STATE_COLOUR = { queued: "#8a8f98", running: PALETTE[4], succeeded: PALETTE[0], failed: PALETTE[1], cancelled: "#444" };

function campaignRow(c, eta) {
  const frac = c.budget ? c.runs_done / c.budget : c.progress;
  return `<tr data-id="${c.id}"><td><a href="#/campaigns/${c.id}">${esc(c.name)}</a></td><td>${state(c.state)}</td>
    <td>${bar(frac, `runs of ${c.name}`)}</td><td>${c.runs_done} / ${c.budget ?? "–"} (${c.runs_submitted} submitted)</td>
    <td>${ACTIVE.includes(c.state) ? duration(eta) : "–"}</td>
    <td>${c.parameter_set_ids.map((id) => `<a href="#/sets/${id}">set ${id}</a>`).join(", ") || "–"}</td><td>${date(c.created)}</td></tr>`;
}

export async function list(ctx, _args, query) {
  const offset = Number(query.offset || 0);
  ctx.root.innerHTML = `<h2>Campaigns</h2><p class="lead">A campaign runs DEM tests on a design, fits surrogates,
    calibrates and verifies within its budget of runs. Live: the page follows the runs as they finish.</p><div id="campaign-list"></div>`;
  const draw = async () => {
    const page = await get(`/campaigns?limit=${PAGE}&offset=${offset}`);
    const etas = await Promise.all(page.items.map((c) => (ACTIVE.includes(c.state) ? get(`/campaigns/${c.id}/runs`).then((r) => r.eta_s, () => null) : null)));
    if (!ctx.alive()) return;
    document.getElementById("campaign-list").innerHTML = table(["campaign", "state", "progress", "DEM runs done", "ETA (at most)", "calibrated sets", "created"],
      page.items.map((c, k) => campaignRow(c, etas[k])), { id: "campaigns", empty: "no campaign yet: start one under Actions" }) + pager(page, "campaigns");
    for (const b of ctx.root.querySelectorAll("[data-page]")) b.onclick = () => ctx.go(`#/campaigns?offset=${b.dataset.page}`);
  };
  await draw();
  return { refresh: draw };
}

/** What became of a campaign, in words: a set is promised only where there is one. */
function outcome(c) {
  const runs = `${c.runs_done} DEM run${c.runs_done === 1 ? "" : "s"} done`;
  if (ACTIVE.includes(c.state)) return "";
  if (c.state === "succeeded") {
    return c.parameter_set_ids.length ? `The campaign has finished after ${runs}: its calibrated set is below.`
      : `The campaign has finished after ${runs}, but stored no calibrated set.`;
  }
  if (c.state === "failed") return `The campaign failed after ${runs}; it has no calibrated set. Its runs are kept.`;
  if (c.state === "cancelled") return `The campaign was cancelled after ${runs}; it has no calibrated set.`;
  return `The campaign is ${esc(c.state)}.`;
}

/** The progress panel of a campaign: counts by state with bars, ETA, the last iteration. */
function progressPanel(c, runs) {
  const budget = c.budget || 1;
  const counts = runs.counts;
  const lines = ["queued", "running", "succeeded", "failed", "cancelled"].filter((s) => s !== "cancelled" || counts[s])
    .map((s) => `<tr><th scope="row">${s === "succeeded" ? "done" : s}</th><td class="count" data-state="${s}">${counts[s]}</td>
      <td>${bar(counts[s] / budget, `${s} runs of the budget`)}</td></tr>`);
  const latest = runs.latest;
  const running = runs.runs.filter((r) => r.state === "running");
  return `<div class="row"><div>
      <p class="big">${state(c.state)} ${bar(c.runs_done / budget, "DEM runs done of the budget")} <span>${c.runs_done} of ${c.budget} DEM runs</span></p>
      <table class="compact" id="campaign-counts"><caption>DEM runs by state (bars: share of the budget)</caption><tbody>${lines.join("")}</tbody></table>
      <p>ETA: <strong id="campaign-eta">${ACTIVE.includes(c.state) ? duration(runs.eta_s) : "–"}</strong>
      ${ACTIVE.includes(c.state) ? "(at most: the rest of the budget at the mean run time; the campaign stops earlier once verified)" : ""}</p>
      ${c.error ? message(c.error, "error") : ""}
    </div><div>
      <h4>Latest calibration step</h4>
      ${latest ? `<dl class="facts"><dt>iteration</dt><dd>${latest.iteration} after ${latest.runs} runs</dd><dt>χ²</dt><dd>${num(latest.chi2, 3)}</dd>
        <dt>posterior doubt</dt><dd>${num(latest.posterior_doubt, 3)}</dd>
        <dt>best so far</dt><dd>${Object.entries(latest.best || {}).map(([k, v]) => `${esc(k)} = ${num(v)}`).join("<br>")}</dd></dl>` : `<p>${ACTIVE.includes(c.state) ? "none yet: the initial design is running" : "none"}</p>`}
      <p id="campaign-outcome">${outcome(c)}</p>
      ${ACTIVE.includes(c.state) && running.length ? `<h4>Running now</h4><ul class="plain">${running.map((r) => `<li><a href="#/jobs/${r.job_id}">job ${r.job_id}</a> ${esc(r.kind || "")} ${bar(r.progress, `job ${r.job_id}`)}</li>`).join("")}</ul>` : ""}
    </div></div>`;
}

export async function detail(ctx, [id]) {
  let c = await get(`/campaigns/${id}`);
  let runs = await get(`/campaigns/${id}/runs`);
  const body = c.campaign || {};
  const names = (body.parameters || []).map((p) => p.name);
  let [x, y] = defaultPair(names);
  const pars = (body.parameters || []).map((p) => `<tr><th scope="row">${esc(p.name)}</th><td>${num(p.lower)} – ${num(p.upper)}</td>
    <td>${esc(p.scale || "linear")}</td><td>${(p.fields || []).map((f) => `<code>${esc(f)}</code>`).join(" ")}</td></tr>`);
  ctx.root.innerHTML = `<h2>Campaign ${esc(c.name)}</h2>
    <p class="lead">${esc(body.description || "")} Created ${date(c.created)}; budget ${c.budget} DEM runs;
      <a href="#/jobs/${c.job_id}">campaign job ${c.job_id}</a>.</p>
    <div class="buttons"><button type="button" id="cancel-campaign" ${ACTIVE.includes(c.state) ? "" : "hidden"}>Cancel campaign</button><span id="cancel-msg" role="status"></span></div>
    <section id="campaign-progress" aria-live="polite"></section>
    <section id="live-runs"><h3>Runs in parameter space</h3>
    ${names.length > 2 ? `<div class="controls"><label>x <select id="rx">${names.map((n) => `<option ${n === x ? "selected" : ""}>${esc(n)}</option>`).join("")}</select></label>
      <label>y <select id="ry">${names.map((n) => `<option ${n === y ? "selected" : ""}>${esc(n)}</option>`).join("")}</select></label></div>` : ""}
    <div id="campaign-runs" class="figure"></div></section>
    <div class="row"><div><h3>Free parameters</h3>${table(["parameter", "bounds", "scale", "scenario fields"], pars)}</div>
      <div><h3>Targets</h3><ul class="plain" id="campaign-targets">${(body.targets || []).map((t) => `<li>${target(t)}</li>`).join("")}</ul></div></div>
    <details><summary>The campaign document</summary><pre>${esc(JSON.stringify(body, null, 2))}</pre></details>
    <section id="campaign-set"></section>`;
  const drawRuns = () => {
    const present = ["queued", "running", "succeeded", "failed", "cancelled"].filter((s) => runs.runs.some((r) => r.state === s));
    document.getElementById("campaign-runs").innerHTML = runs.runs.length
      ? designScatter(runs.runs, names, x, y, {
        colourOf: (r) => STATE_COLOUR[r.state],
        scales: scalesOf(body),
        legendItems: present.map((s) => ({ label: s === "succeeded" ? "done" : s, colour: STATE_COLOUR[s] })),
        label: `runs of the campaign: ${y} against ${x}`,
      })
      : message("No DEM run submitted yet.");
  };
  const draw = () => {
    document.getElementById("campaign-progress").innerHTML = progressPanel(c, runs);
    drawRuns();
    document.getElementById("cancel-campaign").hidden = !ACTIVE.includes(c.state);
  };
  for (const [sel, set] of [["#rx", (v) => (x = v)], ["#ry", (v) => (y = v)]]) {
    const s = ctx.root.querySelector(sel);
    if (s) s.onchange = () => { set(s.value); drawRuns(); };
  }
  document.getElementById("cancel-campaign").onclick = async () => {
    const msg = document.getElementById("cancel-msg");
    try {
      c = { ...c, ...(await post(`/campaigns/${id}/cancel`)) };
      msg.innerHTML = message(`cancel requested: the campaign is ${c.state}`, "ok");
      draw();
    } catch (e) {
      msg.innerHTML = message(e.message, "error");
    }
  };
  let shownSet = null;
  const showSet = async () => {
    const setId = Math.max(0, ...c.parameter_set_ids);
    if (!setId || setId === shownSet) return;
    shownSet = setId;
    document.getElementById("live-runs").hidden = true; // the set's design plot shows them, by role
    const s = await get(`/parameter-sets/${setId}`);
    const el = document.getElementById("campaign-set");
    el.innerHTML = `<p>Calibrated set: <a href="#/sets/${setId}">${esc(s.name)} v${s.version}</a> (provenance and downloads).</p><div></div>`;
    calibrationPlots(el.lastElementChild, setId, s.document || {});
  };
  draw();
  await showSet();
  let done = !ACTIVE.includes(c.state);
  return {
    refresh: async () => {
      if (done) return;
      [c, runs] = await Promise.all([get(`/campaigns/${id}`), get(`/campaigns/${id}/runs`)]);
      if (!ctx.alive()) return;
      draw();
      await showSet();
      done = !ACTIVE.includes(c.state);
    },
  };
}

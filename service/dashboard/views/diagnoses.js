// Diagnoses: the list, and one report (millcal.diagnosis/1): the verdict, the residual
// map before and after, the parameter drift, the ranked candidates with their evidence,
// the fit of every experiment before and after, and a link to the HTML report.
import { bar, conditions, date, esc, fmt, get, message, num, openPage, pager, post, state, table, token } from "../api.js";
import { PALETTE, scatter } from "../plot.js";

const PAGE = 25;
const ACTIVE = ["queued", "running"];

/** Background and text colour of a standardised residual: blue (−) to red (+), |z| ≥ 4 full. */
export function zColours(z) {
  if (typeof z !== "number" || !Number.isFinite(z)) return ["#eee", "#111"];
  const t = Math.max(-1, Math.min(1, z / 4));
  const [r, g, b] = t >= 0 ? [178, 24, 43] : [33, 102, 172];
  const w = Math.abs(t);
  const mix = (c) => Math.round(255 + (c - 255) * w);
  return [`rgb(${mix(r)},${mix(g)},${mix(b)})`, w > 0.55 ? "#fff" : "#111"];
}

/** The condition of a residual row, without the time of a series. */
const conditionText = (r) => {
  const c = Object.fromEntries(Object.entries(r.conditions || {}).filter(([k]) => k !== "t"));
  return Object.keys(c).length ? conditions(c) : r.n > 1 ? "series" : "–";
};

/** The residual map: one row per experiment, one cell per condition, coloured by z. */
export function residualMap(rows, caption, id) {
  const byExp = new Map();
  for (const r of rows || []) {
    if (!byExp.has(r.experiment)) byExp.set(r.experiment, []);
    byExp.get(r.experiment).push(r);
  }
  const width = Math.max(1, ...[...byExp.values()].map((v) => v.length));
  const body = [...byExp.entries()].map(([exp, cells]) => `<tr><th scope="row">${esc(exp)}</th>${cells.map((r) => {
    const z = r.n === 1 ? r.z : r.z_rms;
    const [bg, fg] = zColours(z);
    const tip = `observed ${fmt(r.observed)} ± ${fmt(r.sigma)}, predicted ${fmt(r.predicted)}`;
    return `<td class="zcell" style="background:${bg};color:${fg}" title="${esc(tip)}" data-z="${z}">
      <span class="cond">${conditionText(r)}</span><b>${r.n === 1 ? "z" : "rms z"} = ${fmt(z, 3)}</b></td>`;
  }).join("")}${"<td></td>".repeat(width - cells.length)}</tr>`);
  return `<div class="scroll"><table class="zmap" id="${esc(id)}"><caption>${esc(caption)}</caption><tbody>${body.join("")}</tbody></table></div>`;
}

function zLegend() {
  const steps = [-4, -2, -1, 0, 1, 2, 4].map((z) => {
    const [bg, fg] = zColours(z);
    return `<span style="background:${bg};color:${fg}">${z > 0 ? "+" : ""}${z}</span>`;
  });
  return `<p class="zlegend" aria-label="colour scale of z">z: ${steps.join("")}</p>`;
}

/** The x coordinate of a residual row: its time, first condition, or its index. */
function xOf(r, i) {
  if (r.conditions && "t" in r.conditions) return ["t [s]", r.conditions.t];
  const keys = Object.keys(r.conditions || {});
  return keys.length ? [keys[0], r.conditions[keys[0]]] : ["point", i];
}

function driftPlots(report) {
  const rows = (report.located.drift || []).filter((r) => r.group !== "all");
  if (!rows.length) return message("No experiment has more than one condition: no drift to show.");
  const exps = [...new Set(rows.map((r) => r.experiment))];
  return report.baseline.parameter_names.map((n) => {
    const pts = rows.map((r, i) => {
      const p = r.parameters[n];
      if (!p) return null;
      const [xl, x] = xOf(r, i);
      const half = Array.isArray(p.interval90) ? (p.interval90[1] - p.interval90[0]) / 2 : 0;
      return { x, y: p.value, yerr: half, xl, colour: PALETTE[exps.indexOf(r.experiment) % PALETTE.length],
        title: `${r.experiment} at ${conditionText(r)}: ${n} = ${fmt(p.value)} [${fmt(p.interval90?.[0])}, ${fmt(p.interval90?.[1])}]${p.drifts ? " (drifts)" : ""}` };
    }).filter(Boolean);
    const joint = report.baseline.parameters[n].value;
    return `<figure class="drift" data-parameter="${esc(n)}">${scatter(pts, {
      xlabel: [...new Set(pts.map((p) => p.xl))].join(" / "), ylabel: n, width: 380, height: 260,
      hlines: [{ y: joint, label: `joint fit ${fmt(joint)}` }],
      legend: [...exps.map((e, k) => ({ label: e, colour: PALETTE[k % PALETTE.length] })), { label: `joint fit ${fmt(joint)}`, colour: "#555", shape: "line" }],
      label: `${n} refitted per condition`,
    })}<figcaption>${esc(n)} refitted to each condition alone (90 % intervals); line: the joint fit</figcaption></figure>`;
  }).join("");
}

function candidateRows(report) {
  const ranked = [...report.candidates].sort((a, b) => (b.probability ?? -1) - (a.probability ?? -1));
  return ranked.map((c, k) => {
    const pars = c.parameters.map((p) => `${esc(p.name)} = ${num(p.value, 3)} ${esc(p.unit)}${p.interval90 ? ` [${num(p.interval90[0], 3)}, ${num(p.interval90[1], 3)}]` : ""}`).join("<br>");
    const r = c.refit || {};
    const h = c.held_out || {};
    return `<tr data-effect="${esc(c.effect)}"><td>${k + 1}</td><th scope="row">${esc(c.title)}<br><small>${esc(c.sort)}</small></th><td>${pars}</td>
      <td>${num(c.probability, 3)}</td><td>${num(r.delta_chi2, 3)}</td><td>${num(r.lr_p_value, 3)}</td><td>${num(r.chi2, 3)} / ${r.dof ?? "–"}</td>
      <td>${num(r.aic, 3)} / ${num(r.bic, 3)}</td><td>${num(r.two_ln_bayes_factor, 3)}</td>
      <td>${num(h.delta_elpd, 3)} ± ${num(h.delta_elpd_se, 2)}</td><td>${num((c.screening || {}).concealment, 3)}</td>
      <td>${c.passes ? `<span class="state succeeded">named</span>` : `<span class="state failed">no</span><br><small>${esc((c.reasons || []).join("; "))}</small>`}</td></tr>`;
  });
}

/** The named effect's corrected baseline: each parameter without and with the
 * effect, and its 90 % profile interval with the effect in (undetermined where the
 * effect trades against it). */
function correctedRows(report) {
  const named = report.after && (report.candidates || []).find((c) => c.effect === report.after.effect);
  if (!named) return [];
  return Object.entries(named.corrected_baseline || {}).map(([n, v]) => `<tr data-parameter="${esc(n)}"><th scope="row">${esc(n)}</th>
    <td>${num(v.baseline)}</td><td>${num(v.with_effect)}</td>
    <td>${v.interval90 ? `${num(v.interval90[0])} – ${num(v.interval90[1])}${v.determined === false ? " <strong class=\"undetermined\">undetermined</strong>" : ""}` : "–"}</td>
    <td>${num(v.absorbed)}</td></tr>`);
}

/** What the "after" side shows: the named effect's refit, else the leading candidate's. */
export function comparison(report) {
  if (report.after) return { effect: report.after.effect, residuals: report.after.residuals, label: `with ${report.after.effect}` };
  const lead = [...(report.candidates || [])].filter((c) => c.residuals).sort((a, b) => (b.probability ?? -1) - (a.probability ?? -1))[0];
  return lead ? { effect: lead.effect, residuals: lead.residuals, label: `with ${lead.effect} (leading candidate, not named)` } : null;
}

function fitPlots(report, compare) {
  const before = report.baseline.residuals || [];
  const after = compare && compare.residuals;
  return [...new Set(before.map((r) => r.experiment))].map((exp) => {
    const rows = before.filter((r) => r.experiment === exp);
    const arows = after ? after.filter((r) => r.experiment === exp) : [];
    const xl = xOf(rows[0], 0)[0];
    const pts = rows.map((r, i) => ({ x: xOf(r, i)[1], y: r.observed, yerr: r.sigma, colour: "#111", title: `recorded ${fmt(r.observed)} ± ${fmt(r.sigma)}` }));
    rows.forEach((r, i) => pts.push({ x: xOf(r, i)[1], y: r.predicted, colour: PALETTE[1], hollow: true, r: 5, title: `baseline fit ${fmt(r.predicted)} (z = ${fmt(r.z, 3)})` }));
    arows.forEach((r, i) => pts.push({ x: xOf(r, i)[1], y: r.predicted, colour: PALETTE[0], shape: "cross", title: `${compare.label}: ${fmt(r.predicted)} (z = ${fmt(r.z, 3)})` }));
    const legend = [{ label: "recorded ± σ", colour: "#111" }, { label: "baseline fit", colour: PALETTE[1] }];
    if (arows.length) legend.push({ label: compare.label, colour: PALETTE[0], shape: "cross" });
    return `<figure class="fit" data-experiment="${esc(exp)}">${scatter(pts, { xlabel: xl, ylabel: "value", width: 380, height: 260, legend, label: `fit of ${exp} before and after` })}
      <figcaption>${esc(exp)}: recorded, baseline fit${arows.length ? ` and ${esc(compare.label)}` : ""}</figcaption></figure>`;
  }).join("");
}

export async function list(ctx, _args, query) {
  const offset = Number(query.offset || 0);
  ctx.root.innerHTML = `<h2>Diagnoses</h2><p class="lead">When a calibrated simulation and the recordings still disagree,
    a diagnosis locates the mismatch, names the physics left out, models it and refits.</p><div id="diagnosis-list"></div>`;
  const names = {};
  const draw = async () => {
    const page = await get(`/diagnoses?limit=${PAGE}&offset=${offset}`);
    if (page.items.some((d) => !(d.recording_id in names))) {  // names: fetched when new ones appear
      for (const r of (await get("/recordings?limit=500")).items) names[r.id] = r.name;
    }
    if (!ctx.alive()) return;
    document.getElementById("diagnosis-list").innerHTML = table(["diagnosis", "recording", "baseline set", "state", "progress", "verdict", "created"],
      page.items.map((d) => `<tr data-id="${d.id}"><td><a href="#/diagnoses/${d.id}">diagnosis ${d.id}</a></td><td>${esc(names[d.recording_id] || `recording ${d.recording_id}`)}</td>
        <td>${d.parameter_set_id ? `<a href="#/sets/${d.parameter_set_id}">set ${d.parameter_set_id}</a>` : "–"}</td><td>${state(d.state)}</td>
        <td>${bar(d.progress, `diagnosis ${d.id}`)}</td><td class="verdict-cell">${esc(d.verdict || "–")}</td><td>${date(d.created)}</td></tr>`),
      { id: "diagnoses", empty: "no diagnosis yet: start one under Actions" }) + pager(page, "diagnoses");
    for (const b of ctx.root.querySelectorAll("[data-page]")) b.onclick = () => ctx.go(`#/diagnoses?offset=${b.dataset.page}`);
  };
  await draw();
  return { refresh: draw };
}

/** The DEM runs made at the fits, and how far the surrogates were from them there. */
function refinementNote(ref) {
  const rounds = (ref && ref.rounds) || [];
  if (!rounds.length) return `<p id="refinement">No runs at the fits: the baseline fits the recordings.</p>`;
  const items = rounds.map((r, i) => `<li>round ${i + 1} (verdict before it: ${esc(r.verdict_before)}): ${r.runs} runs,
    surrogates against them rms z ${num(r.rms_z, 3)}, largest |z| ${num(r.max_abs_z, 3)}, agreement p ${num(r.agreement_p, 3)}</li>`);
  const grown = Object.entries(ref.interval_inflation || {}).filter(([, v]) => v > 1);
  const widened = grown.length
    ? `<p id="interval-inflation">The last round's runs show the surrogates' error larger than they state, so the leading candidates' intervals take their variance times the mean z² there: ${grown.map(([k, v]) => `${esc(k)} × ${num(v, 3)}`).join(", ")}.</p>`
    : "";
  return `<p>Runs at the fits, joined to the surrogates before the analysis was repeated:</p><ul id="refinement">${items.join("")}</ul>${widened}`;
}

/** Where the tests could be read at all: the lab's outcome per point and P(read) at each fit. */
function readabilityView(r) {
  const points = (r && r.points) || [];
  if (!points.length) return "";
  const fits = Object.keys(r.deviance || {});
  const rows = points.map((pt) => `<tr><td>${esc(pt.experiment)}</td>
    <td>${conditions(pt.conditions)}</td>
    <td>${pt.lab_read ? "read" : "<strong>not readable</strong>"}</td>${fits.map((n) => `<td>${num(pt.p_read[n], 3)}</td>`).join("")}</tr>`);
  rows.push(`<tr><td colspan="3">−2 ln P of the lab's outcomes</td>${fits.map((n) => `<td>${num(r.deviance[n], 3)}</td>`).join("")}</tr>`);
  return `<h3>Where the tests could be read at all</h3><p>${r.lost} of the lab's points could not be read; each fit pays −2 ln P for an outcome it makes unlikely.</p>
    ${table(["experiment", "conditions", "lab", ...fits.map((n) => `P(read), ${n}`)], rows, { id: "readability" })}`;
}

function reportView(d) {
  const rep = d.report;
  const v = rep.verdict;
  const after = rep.after;
  const compare = comparison(rep);
  const held = Object.entries(rep.held_out || {}).map(([k, h]) => `<tr><td>${esc(k)}</td><td>${num(h.elpd, 3)}</td><td>${num(h.rms_z, 3)}</td></tr>`);
  const pairs = (rep.located.incompatible_pairs || []).map((p) => `<li>${esc(p.experiments.join(" and "))}: Δχ² = ${num(p.delta_chi2, 3)}, p = ${num(p.p_value, 3)}</li>`);
  const base = Object.entries(rep.baseline.parameters).map(([n, p]) => `<tr><th scope="row">${esc(n)}</th><td>${num(p.value)}</td>
    <td>${p.interval90 ? `${num(p.interval90[0])} – ${num(p.interval90[1])}` : "–"}</td></tr>`);
  const sur = Object.entries(rep.surrogates || {}).flatMap(([exp, models]) => Object.entries(models).map(([m, s]) => `<tr><td>${esc(exp)}</td><td>${esc(m)}</td>
    <td>${s.runs}</td><td>${s.inputs}</td><td>${(s.components || []).map((c) => num(c.q2, 3)).join(", ")}</td></tr>`));
  const prov = rep.provenance || {};
  const blind = v.blind_spots || [];
  const reach = Object.entries(rep.reach || {}).map(([n, r]) => `<tr><td>${esc(n)}</td><td>${(r.phi_at_max || []).map((x) => num(x, 3)).join(", ")}</td>
    <td>${num(r.lambda_max, 3)}</td><td>${num(r.lambda_at_bound, 3)}</td><td>${num(r.lambda_80, 3)}</td><td>${r.visible ? "yes" : "no"}</td></tr>`);
  return `<p class="verdict" id="verdict"><strong>Verdict: ${esc(v.effect)}</strong>${v.candidates ? ` (${esc(v.candidates.join(", "))})` : ""}. ${esc(v.summary)}
      ${v.separate_by ? `<br>Separate them by: ${esc(typeof v.separate_by === "string" ? v.separate_by : JSON.stringify(v.separate_by))}` : ""}</p>
    <p>Baseline: χ² = ${num(rep.before.chi2, 4)} on ${rep.before.dof} dof, p = ${num(rep.before.p_value, 3)}.
      ${after ? `With ${esc(after.effect)}: χ² = ${num(after.chi2, 4)} on ${after.dof} dof, p = ${num(after.p_value, 3)}.` : "No effect was modelled."}</p>
    <h3>Where: standardised residuals</h3>${zLegend()}
    <div class="row">${residualMap(rep.baseline.residuals, "baseline", "zmap-before")}${compare ? residualMap(compare.residuals, compare.label, "zmap-after") : ""}</div>
    <p>Experiments that cannot share one parameter set:</p><ul>${pairs.join("") || "<li>every pair of experiments can be fitted together</li>"}</ul>
    <h3>Parameter drift across conditions</h3><div class="row">${driftPlots(rep)}</div>
    <h3>Candidates, ranked by probability</h3>
    ${table(["rank", "effect", "parameters (90 %)", "probability", "Δχ²", "LR p", "χ² / dof after", "AIC / BIC", "2 ln B", "ΔELPD held out", "concealment", "named?"], candidateRows(rep), { id: "candidates", empty: "no candidate was tried" })}
    <h3>What these recordings can see at all</h3>
    ${table(["effect", "most visible at", "λ there", "λ at the largest magnitude", "λ for 80 % power", "visible?"], reach, { id: "reach", empty: "not computed" })}
    ${blind.length ? `<ul id="blind-spots">${blind.map((b) => `<li><strong>${esc(b.effect)}</strong> hides in these recordings at any magnitude the library allows; to see it: ${esc(b.separating_experiments)}</li>`).join("")}</ul>` : ""}
    <h3>Fit of every experiment, before and after</h3><div class="row">${fitPlots(rep, compare)}</div>
    ${readabilityView(rep.readability)}
    <div class="row"><div><h3>Baseline parameters</h3>${table(["parameter", "value", "90 % interval"], base, { id: "baseline-parameters" })}</div>
      ${after ? `<div><h3>Corrected by ${esc(after.effect)}</h3>${table(["parameter", "baseline", "with the effect", "90 % interval with it", "absorbed"], correctedRows(rep), { id: "corrected-parameters" })}</div>` : ""}
      <div><h3>Held-out conditions</h3>${table(["model", "ELPD", "rms z"], held)}</div>
      <div><h3>Surrogates</h3>${table(["experiment", "model", "DEM runs", "inputs", "Q²"], sur)}</div></div>
    ${refinementNote(rep.refinement)}
    <p>DEM runs: ${prov.dem_runs ?? "–"} (${prov.dem_runs_executed ?? "–"} run for this report). Report of ${esc(rep.created || "")}.</p>`;
}

export async function detail(ctx, [id]) {
  let d = await get(`/diagnoses/${id}`);
  const rec = await get(`/recordings/${d.recording_id}`).catch(() => null);
  ctx.root.innerHTML = `<h2>Diagnosis ${d.id}: ${esc(rec ? rec.name : `recording ${d.recording_id}`)}</h2>
    <p class="lead">Recording ${d.recording_id}${d.parameter_set_id ? `, baseline <a href="#/sets/${d.parameter_set_id}">set ${d.parameter_set_id}</a>` : ""};
      <a href="#/jobs/${d.job_id}">job ${d.job_id}</a>; options <code>${esc(JSON.stringify(d.options))}</code>.</p>
    <div class="buttons"><a class="button" id="report-link" href="/api/v1/diagnoses/${d.id}/report.html" target="_blank" rel="noopener">Open the HTML report</a>
      <button type="button" id="cancel-diagnosis">Cancel diagnosis</button><span id="cancel-msg" role="status"></span></div>
    <section id="diagnosis-status" aria-live="polite"></section><section id="diagnosis-report"></section>`;
  const draw = () => {
    const active = ACTIVE.includes(d.state);
    document.getElementById("cancel-diagnosis").hidden = !active;
    document.getElementById("report-link").hidden = d.state !== "succeeded";
    document.getElementById("diagnosis-status").innerHTML = d.state === "succeeded" ? ""
      : `<p>${state(d.state)} ${bar(d.progress, "diagnosis progress")} ${esc(d.phase || "")}</p>${d.error ? message(d.error, "error") : ""}`;
    document.getElementById("diagnosis-report").innerHTML = d.report ? reportView(d) : active ? message("The report appears when the analysis has finished.") : "";
  };
  document.getElementById("report-link").onclick = async (e) => {
    if (!token.get()) return; // open reads: the plain link
    e.preventDefault();
    try {
      await openPage(`/diagnoses/${id}/report.html`);
    } catch (err) {
      document.getElementById("cancel-msg").innerHTML = message(err.message, "error");
    }
  };
  document.getElementById("cancel-diagnosis").onclick = async () => {
    try {
      d = await post(`/diagnoses/${id}/cancel`);
      draw();
      document.getElementById("cancel-msg").innerHTML = message(`cancel requested: ${d.state}`, "ok");
    } catch (e) {
      document.getElementById("cancel-msg").innerHTML = message(e.message, "error");
    }
  };
  draw();
  return {
    refresh: async () => {
      if (!ACTIVE.includes(d.state)) return;
      d = await get(`/diagnoses/${id}`);
      if (ctx.alive()) draw();
    },
  };
}

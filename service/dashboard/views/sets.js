// Calibrated parameter sets: the list and one set with its provenance and downloads.
import { conditions, date, download, esc, fmt, get, message, num, pager, table } from "../api.js";
import { calibrationPlots } from "./calibration.js";

const PAGE = 25;

/** "value [lo, hi]" of one parameter, flagged when it is not identifiable. */
function valueWithInterval(v, iv, identifiable) {
  const interval = Array.isArray(iv) ? ` <span class="iv">[${num(iv[0])}, ${num(iv[1])}]</span>` : "";
  const flag = identifiable === false ? ` <span class="flag" title="90 % interval wider than half the prior">not identifiable</span>` : "";
  return `${num(v)}${interval}${flag}`;
}

/** A target as "test:observable @ conditions = value ± σ". */
export const target = (t) =>
  `${esc(t.test)}:${esc(t.observable)}${t.conditions && Object.keys(t.conditions).length ? ` @ ${conditions(t.conditions)}` : ""} = ${num(t.value)} ± ${num(t.sigma)}`;

export const verified = (passed) =>
  passed === true ? `<span class="state succeeded">verified</span>` : passed === false ? `<span class="state failed">not verified</span>` : "–";

function setRow(s) {
  const pars = Object.entries(s.parameters || {}).map(([k, v]) =>
    `<li><span class="pname">${esc(k)}</span> = ${valueWithInterval(v, (s.intervals || {})[k], (s.identifiable || {})[k])}</li>`);
  return `<tr data-id="${s.id}"><td><a href="#/sets/${s.id}">${esc(s.name)} v${s.version}</a>${s.material ? `<br><small>material ${esc(s.material)}</small>` : ""}</td>
    <td><ul class="plain">${pars.join("")}</ul></td>
    <td><ul class="plain">${(s.targets || []).map((t) => `<li>${target(t)}</li>`).join("")}</ul></td>
    <td>${verified(s.passed)}</td><td>${s.n_runs ?? "–"}</td><td>${date(s.created)}</td></tr>`;
}

export async function list(ctx, _args, query) {
  const offset = Number(query.offset || 0);
  ctx.root.innerHTML = `<h2>Calibrated sets</h2>
    <p class="lead">Each set is the best parameter values of a campaign with their 90 % intervals,
    the targets it was calibrated against and whether DEM runs at the best set verified it.</p><div id="sets-list"></div>`;
  const draw = async () => {
    const page = await get(`/parameter-sets?limit=${PAGE}&offset=${offset}`);
    if (!ctx.alive()) return;
    document.getElementById("sets-list").innerHTML =
      table(["set / material", "parameters (90 % interval)", "targets", "verification", "DEM runs", "date"],
        page.items.map(setRow), { id: "sets", empty: "no calibrated set yet: start a campaign" }) + pager(page, "sets");
    for (const b of ctx.root.querySelectorAll("[data-page]")) b.onclick = () => ctx.go(`#/sets?offset=${b.dataset.page}`);
  };
  await draw();
  return { refresh: draw };
}

export async function detail(ctx, [id]) {
  const s = await get(`/parameter-sets/${id}`);
  const doc = s.document || {};
  const prov = doc.provenance || {};
  const cal = doc.calibration || {};
  const name = `${s.name} v${s.version}`;
  const pars = Object.entries(doc.parameters || {}).map(([k, p]) => `<tr><th scope="row">${esc(k)}</th>
    <td>${num(p.value)}</td><td>${Array.isArray(p.interval90) ? `${num(p.interval90[0])} – ${num(p.interval90[1])}` : "–"}</td>
    <td>${fmt(p.identifiable)}</td><td>${num((cal.shrinkage || {})[k], 3)}</td>
    <td>${(p.fields || []).map((f) => `<code>${esc(f)}</code>`).join(" ")}</td></tr>`);
  const fixed = Object.entries(doc.fixed || {}).map(([k, v]) => `<tr><th scope="row"><code>${esc(k)}</code></th><td>${num(v)}</td></tr>`);
  const preds = (cal.predictions || []).map((p) => `<tr><td>${esc(p.observable)}</td><td>${conditions(p.conditions)}</td>
    <td>${num(p.target)} ± ${num(p.sigma)}</td><td>${num(p.predicted)} ± ${num(p.surrogate_std)}</td><td>${num(p.z, 3)}</td></tr>`);
  const ver = (doc.verification || []).map((v) => `<tr><td>${esc(v.observable)}</td><td>${conditions(v.conditions)}</td>
    <td>${num(v.target)} ± ${num(v.sigma)}</td><td>${num(v.simulated)}${(v.runs || []).length > 1 ? ` (mean of ${v.runs.length} runs)` : ""}</td><td>${num(v.z, 3)}</td>
    <td>${v.within ? `<span class="state succeeded">within</span>` : `<span class="state failed">outside</span>`}</td></tr>`);
  const checks = (doc.posterior_checks || []).map((c, i) => `<tr><td>${i + 1}</td>
    <td>${Object.entries(c.params || {}).map(([k, v]) => `${esc(k)} ${num(v, 4)}`).join(", ")}</td>
    <td>${(c.verification || []).map((v) => `${esc(v.observable)} ${conditions(v.conditions)} z ${num(v.z, 2)}${v.predicted === undefined ? "" : ` (predicted ${num(v.predicted)} ± ${num(v.predicted_std)}, simulated ${num(v.simulated)})`}`).join("; ")}</td>
    <td>${c.predicted_probability === undefined ? "–" : num(c.predicted_probability, 2)}</td>
    <td>${c.within ? `<span class="state succeeded">within</span>` : `<span class="state failed">outside</span>`}</td></tr>`);
  const hist = (prov.history || []).map((h) => `<tr><td>${h.iteration}</td><td>${h.runs}</td><td>${num(h.chi2, 3)}</td>
    <td>${num(h.moved, 3)}</td><td>${num(h.posterior_doubt, 3)}</td><td>${num(h.max_std_over_sigma, 3)}</td></tr>`);
  const versions = Object.entries(prov.versions || {}).map(([k, v]) => `${esc(k)} ${esc(v)}`).join(" · ");
  const design = prov.design || {};
  const campaignLink = s.campaign_id ? `<a href="#/campaigns/${s.campaign_id}">campaign ${s.campaign_id}</a>` : "no stored campaign";
  const warnings = cal.warnings || [];
  ctx.root.innerHTML = `<h2>${esc(name)} ${verified(s.passed)}</h2>
    <p class="lead">Campaign <strong>${esc(doc.campaign)}</strong> (${campaignLink}), stored ${date(s.created)}.
      ${doc.n_runs ?? "–"} DEM runs of a budget of ${doc.budget ?? "–"}; stopped: ${esc(doc.stopped_because || "–")}.</p>
    <div class="buttons">
      <button type="button" id="dl-json">Download JSON</button>
      <button type="button" id="dl-liggghts">Download LIGGGHTS table</button>
      <span id="dl-msg" role="status"></span>
    </div>
    ${warnings.length ? `<ul class="warnings">${warnings.map((w) => `<li>${esc(w)}</li>`).join("")}</ul>` : ""}
    <h3>Parameters</h3>
    ${table(["parameter", "best value", "90 % interval", "identifiable", "interval / prior", "scenario fields"], pars, { id: "set-parameters" })}
    ${fixed.length ? `<h3>Fixed scenario fields</h3>${table(["field", "value"], fixed)}` : ""}
    <h3>Targets and the surrogate at the best set</h3>
    ${table(["observable", "conditions", "target ± σ", "predicted ± surrogate σ", "z"], preds, { id: "set-predictions" })}
    <h3>Verification (DEM runs at the best set)</h3>
    ${table(["observable", "conditions", "target ± σ", "simulated", "z", ""], ver, { id: "set-verification", empty: "no verification run" })}
    ${checks.length ? `<h3>Posterior samples run like the best set</h3>${table(["sample", "parameters", "z per target", "predicted P(pass)", ""], checks, { id: "set-posterior-checks" })}` : ""}
    <h3>Provenance</h3>
    <dl class="facts">
      <dt>design</dt><dd>${design.n_initial ?? "–"} initial sets, centred discrepancy ${num(design.centered_discrepancy, 3)}, smallest distance ${num(design.min_distance, 3)}</dd>
      <dt>χ² at the best set</dt><dd>${num(cal.chi2, 3)} (log evidence ${num(cal.log_evidence, 3)})</dd>
      <dt>solution space</dt><dd>${num((cal.solution_space || {}).fraction_of_prior, 3)} of the prior lies within σ of every target</dd>
      <dt>versions</dt><dd>${versions || "–"}</dd>
    </dl>
    <h4>Iterations</h4>
    ${table(["iteration", "runs", "χ²", "posterior moved", "posterior doubt", "max surrogate σ / σ"], hist, { id: "set-history" })}
    <details><summary>The campaign document</summary><pre>${esc(JSON.stringify(prov.campaign || {}, null, 2))}</pre></details>
    <section id="calibration-plots" aria-label="calibration plots"></section>`;
  const dl = (fmtName, ext) => async () => {
    const msg = document.getElementById("dl-msg");
    try {
      await download(`/parameter-sets/${id}/export?format=${fmtName}`, `${s.name}-v${s.version}.${ext}`);
      msg.textContent = `downloaded ${fmtName}`;
    } catch (e) {
      msg.innerHTML = message(e.message, "error");
    }
  };
  document.getElementById("dl-json").onclick = dl("json", "json");
  document.getElementById("dl-liggghts").onclick = dl("liggghts", "liggghts");
  calibrationPlots(document.getElementById("calibration-plots"), Number(id), doc);
  return null;
}

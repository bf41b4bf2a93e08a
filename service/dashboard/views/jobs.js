// Jobs: the queue with filters, and one job: progress, events, cancel and its result
// (drum: the free surface and the angle; mill: the power trace and the impact spectra).
import { bar, conditions, date, duration, esc, fmt, get, message, num, pager, post, state, table } from "../api.js";
import { PALETTE, extent, lines, svg } from "../plot.js";

const PAGE = 30;
const STATES = ["queued", "running", "succeeded", "failed", "cancelled"];
const KINDS = ["simulate", "campaign", "diagnosis"];
const FINAL = ["succeeded", "failed", "cancelled"];

function jobRow(j) {
  return `<tr data-id="${j.id}"><td><a href="#/jobs/${j.id}">job ${j.id}</a></td><td>${esc(j.kind)}</td><td>${state(j.state)}</td>
    <td>${bar(j.progress, `job ${j.id}`)}</td><td>${esc(j.phase || "–")}</td><td>${j.state === "running" ? duration(j.eta_s) : "–"}</td>
    <td>${j.attempts} / ${j.max_attempts}</td><td>${j.parent_id ? `<a href="#/jobs/${j.parent_id}">job ${j.parent_id}</a>` : "–"}</td>
    <td>${esc(j.worker || "–")}</td><td>${date(j.created)}</td><td class="error-text">${esc(j.error || "")}</td></tr>`;
}

export async function list(ctx, _args, query) {
  const offset = Number(query.offset || 0);
  const sel = (name, values, label) => `<label>${label} <select name="${name}" id="filter-${name}">
    <option value="">any</option>${values.map((v) => `<option ${query[name] === v ? "selected" : ""}>${v}</option>`).join("")}</select></label>`;
  ctx.root.innerHTML = `<h2>Jobs</h2><p class="lead">The durable queue: simulations, campaigns (their DEM runs are
    child jobs) and diagnoses, newest first.</p>
    <form id="job-filters" class="controls">${sel("state", STATES, "state")}${sel("kind", KINDS, "kind")}</form>
    <div id="job-list"></div>`;
  const form = document.getElementById("job-filters");
  form.onchange = () => {
    const q = new URLSearchParams([...new FormData(form)].filter(([, v]) => v));
    ctx.go(`#/jobs${q.toString() ? `?${q}` : ""}`);
  };
  const draw = async () => {
    const q = new URLSearchParams({ limit: PAGE, offset });
    for (const k of ["state", "kind"]) if (query[k]) q.set(k, query[k]);
    const page = await get(`/jobs?${q}`);
    if (!ctx.alive()) return;
    document.getElementById("job-list").innerHTML = table(["job", "kind", "state", "progress", "phase", "ETA", "attempts", "parent", "worker", "created", "error"],
      page.items.map(jobRow), { id: "jobs", empty: "no job matches" }) + pager(page, "jobs");
    for (const b of ctx.root.querySelectorAll("[data-page]")) {
      b.onclick = () => {
        const p = new URLSearchParams(query);
        p.set("offset", b.dataset.page);
        ctx.go(`#/jobs?${p}`);
      };
    }
  };
  await draw();
  return { refresh: draw };
}

// ------------------------------------------------------------------ results
/** A least-squares line z = a + b x through points. */
function fitLine(xs, zs) {
  const n = xs.length;
  const mx = xs.reduce((s, v) => s + v, 0) / n;
  const mz = zs.reduce((s, v) => s + v, 0) / n;
  let sxz = 0, sxx = 0;
  xs.forEach((x, i) => { sxz += (x - mx) * (zs[i] - mz); sxx += (x - mx) ** 2; });
  return { mx, mz, slope: sxx ? sxz / sxx : 0 };
}

/** The drum's cross-section: the drum, the bed below the measured surface, the surface
 * points and a line at the measured angle through the centre of the central points. */
export function drumPicture(r) {
  const R = 0.5 * ((r.config || {}).drum_diameter || 0.08);
  const size = 380;
  const pad = 20;
  const k = (size - 2 * pad) / (2 * R);
  const X = (x) => pad + (x + R) * k;
  const Z = (z) => size - pad - (z + R) * k;
  const pts = r.surface_x.map((x, i) => [x, r.surface_z[i]]).filter(([x, z]) => Number.isFinite(x) && Number.isFinite(z));
  const parts = [`<defs><clipPath id="drum-clip"><circle cx="${X(0)}" cy="${Z(0)}" r="${R * k}"/></clipPath></defs>`,
    `<circle cx="${X(0)}" cy="${Z(0)}" r="${R * k}" fill="#f4f1ea" stroke="#333" stroke-width="3"/>`];
  const bed = Array.isArray(r.bed_x) && r.bed_x.length === (r.bed_z || []).length;
  if (bed) {
    // the particles of the last frame, projected on the cross-section
    const dots = r.bed_x.map((x, i) => `<circle cx="${X(x).toFixed(1)}" cy="${Z(r.bed_z[i]).toFixed(1)}" r="${Math.max(0.8, (r.bed_radius || [])[i] * k || 1).toFixed(1)}"/>`);
    parts.push(`<g class="particles" fill="#8a7a5c" fill-opacity="0.55" aria-label="${r.bed_x.length} particles"><title>${r.bed_x.length} particles in the last frame</title>${dots.join("")}</g>`);
  }
  if (pts.length >= 2) {
    const poly = [...pts.map(([x, z]) => `${X(x).toFixed(1)},${Z(z).toFixed(1)}`), `${X(pts[pts.length - 1][0]).toFixed(1)},${Z(-R)}`, `${X(pts[0][0]).toFixed(1)},${Z(-R)}`];
    if (!bed) parts.push(`<polygon class="bed" points="${poly.join(" ")}" clip-path="url(#drum-clip)"><title>below the measured free surface</title></polygon>`);
    const frac = (r.config || {}).central_fraction || 0.6;
    const [lo, hi] = [pts[0][0], pts[pts.length - 1][0]];
    const cut = 0.5 * (1 - frac) * (hi - lo);
    const mid = pts.filter(([x]) => x >= lo + cut && x <= hi - cut);
    const use = mid.length >= 2 ? mid : pts;
    const f = fitLine(use.map((p) => p[0]), use.map((p) => p[1]));
    const slope = Math.sign(f.slope || 1) * Math.tan((r.angle_of_repose_deg * Math.PI) / 180);
    const ends = [-R, R].map((x) => [x, f.mz + slope * (x - f.mx)]);
    parts.push(`<line class="fit" x1="${X(ends[0][0]).toFixed(1)}" y1="${Z(ends[0][1]).toFixed(1)}" x2="${X(ends[1][0]).toFixed(1)}" y2="${Z(ends[1][1]).toFixed(1)}" clip-path="url(#drum-clip)"><title>the measured angle of repose: ${fmt(r.angle_of_repose_deg)}°</title></line>`);
    for (const [x, z] of pts) parts.push(`<circle cx="${X(x).toFixed(1)}" cy="${Z(z).toFixed(1)}" r="3.5" fill="${PALETTE[1]}"><title>surface at x = ${fmt(x * 1000)} mm: z = ${fmt(z * 1000)} mm</title></circle>`);
    parts.push(`<text class="angle" x="${size / 2}" y="${pad + 22}" text-anchor="middle">${fmt(r.angle_of_repose_deg, 3)}° ± ${fmt(r.angle_std_deg, 2)}°</text>`);
  }
  const rpm = (r.config || {}).rpm;
  parts.push(`<text class="tick" x="${pad}" y="${size - 4}">D = ${fmt(2 * R * 1000)} mm${rpm ? `, ${fmt(rpm)} rpm` : ""}</text>`);
  return svg({ width: size, height: size, parts }, `drum cross-section: free surface and angle of repose ${fmt(r.angle_of_repose_deg, 3)} degrees`, "plot drum");
}

function facts(pairs) {
  return `<dl class="facts">${pairs.map(([k, v]) => `<dt>${esc(k)}</dt><dd>${v}</dd>`).join("")}</dl>`;
}

function drumResult(r) {
  const frames = r.frame_times && r.frame_times.length
    ? lines([{ label: "per frame", x: r.frame_times, y: r.frame_angles_deg, markers: true }, { label: "mean", x: [r.frame_times[0], r.frame_times[r.frame_times.length - 1]], y: [r.angle_of_repose_deg, r.angle_of_repose_deg], dash: true, colour: "#000" }],
      { xlabel: "simulated time [s]", ylabel: "angle of repose [°]", label: "angle of repose of each sampled frame" })
    : "";
  return `<div class="row"><figure class="drum-figure">${drumPicture(r)}<figcaption>Cross-section of the drum: grey discs, the particles
    of the last frame; orange dots, the measured free surface (half-bulk-fraction rule, mean profile of the sampled
    frames); the line, the
    angle of repose (mean of the per-frame fits) through the centre of the central ${fmt(100 * ((r.config || {}).central_fraction || 0.6))} % of the chord.</figcaption></figure>
    <div>${facts([["angle of repose", `<span id="result-angle" data-value="${r.angle_of_repose_deg}">${fmt(r.angle_of_repose_deg)}</span>° ± ${fmt(r.angle_std_deg, 3)}°`],
      ["flow regime", `${esc(r.flow_regime)} (Froude ${fmt(r.froude_number, 3)})`],
      ["charge on the shell", `moves at ${fmt(r.shell_speed_ratio, 2)} of the shell's speed${r.shell_speed_ratio < 0.4 ? " (slipping)" : ""}`], ["steady", `${fmt(r.steady)} (trend ${fmt(r.trend_deg_per_revolution, 3)}° per revolution)`],
      ["particles", `${r.n_particles}, fill ${fmt(r.fill_fraction, 3)}, bulk solid fraction ${fmt(r.bulk_solid_fraction, 3)}`],
      ["simulated / wall time", `${fmt(r.simulated_s, 3)} s / ${fmt(r.wall_s, 3)} s`]])}
    ${frames ? `<figure>${frames}</figure>` : ""}</div></div>`;
}

/** The impact-energy spectra: counts per logarithmic energy bin, one line per pair. */
function impactSpectra(impacts) {
  const series = Object.entries(impacts || {}).filter(([, s]) => s.bin_edges_J && s.histogram).map(([label, s], k) => {
    const x = s.bin_edges_J.slice(0, s.histogram.length + 1);
    const y = [...s.histogram, s.histogram[s.histogram.length - 1]];
    return { label: `${label} (${s.count})`, x, y, step: true, colour: PALETTE[k % PALETTE.length] };
  });
  if (!series.length) return "";
  // the span of the bins that hold impacts
  const used = series.flatMap((s) => s.x.filter((_, i) => s.y[i] > 0 || (i && s.y[i - 1] > 0)));
  const x = extent(used.length ? used : series[0].x, 0.05, true);
  return lines(series, { xlog: true, x, xlabel: "impact energy [J]", ylabel: "impacts per bin", label: "impact-energy spectra", legendAt: "right" });
}

function millResult(r) {
  const power = lines([{ label: "power", x: r.power_t, y: r.power_series_w, markers: r.power_t.length < 40 },
    { label: `mean ${fmt(r.power_w, 3)} W`, x: [r.power_t[0], r.power_t[r.power_t.length - 1]], y: [r.power_w, r.power_w], dash: true, colour: "#000" }],
  { xlabel: "time [s]", ylabel: "power [W]", label: "mill power time series" });
  const spin = r.spinup_t && r.spinup_t.length
    ? `<figure>${lines([{ label: "start-up", x: r.spinup_t, y: r.spinup_power_w }], { xlabel: "time [s]", ylabel: "power [W]", label: "start-up power trace" })}<figcaption>Start-up power trace</figcaption></figure>` : "";
  const imp = Object.entries(r.impacts || {}).map(([k, s]) => `<tr><td>${esc(k)}</td><td>${num(s.count)}</td><td>${num(s.mean_energy_J, 3)}</td>
    <td>${num(s.energy_sum_J, 3)}</td><td>${num((r.collision_frequency_per_s || {})[k], 3)}</td><td>${num(s.mean_approach_speed_m_s, 3)}</td></tr>`);
  const spectra = impactSpectra(r.impacts);
  return `<div class="row"><figure class="power-figure">${power}<figcaption>Power drawn by the mill over the measured window</figcaption></figure>
    ${spectra ? `<figure class="impact-figure">${spectra}<figcaption>Impact-energy spectra (counts per logarithmic bin)</figcaption></figure>` : ""}${spin}</div>
    ${facts([["power", `<span id="result-power" data-value="${r.power_w}">${fmt(r.power_w)}</span> W (${fmt(r.power_per_bowl_w)} W per bowl)`],
      ["specific impact energy", `${fmt(r.specific_impact_energy_w_per_kg, 3)} W/kg`], ["charge", `${r.n_balls} balls, ${r.n_powder} powder particles, ${fmt(r.charge_mass_kg * 1000, 3)} g`],
      ["power per revolution", (r.power_per_revolution_w || []).map((v) => fmt(v, 3)).join(", ") + " W"
        + (r.power_trend_w_per_revolution == null ? "" : ` (trend ${fmt(r.power_trend_w_per_revolution, 2)} ± ${fmt(r.power_trend_se_w_per_revolution, 2)} W per revolution${r.power_steady ? "" : ", not settled"})`)],
      ["mean ball speed", `${fmt(r.ball_speed_mean_m_s, 3)} m/s`], ["simulated / wall time", `${fmt(r.simulated_s, 3)} s / ${fmt(r.wall_s, 3)} s`]])}
    ${table(["pair", "impacts", "mean energy [J]", "energy sum [J]", "per second", "mean approach speed [m/s]"], imp, { id: "impacts" })}`;
}

function bulkResult(r) {
  const radial = r.radial_r && r.radial_r.length
    ? `<figure>${lines([{ label: "packing", x: r.radial_r.map((v) => v * 1000), y: r.radial_packing, markers: true }], { xlabel: "radius [mm]", ylabel: "packing fraction", label: "radial packing profile" })}<figcaption>Radial packing profile of the cup</figcaption></figure>` : "";
  return `<div class="row"><div>${facts([["bulk density", `<span id="result-bulk" data-value="${r.bulk_density}">${fmt(r.bulk_density)}</span> kg/m³`],
    ["packing fraction", fmt(r.packing_fraction, 3)], ["particle density", `${fmt(r.particle_density)} kg/m³`],
    ["particles", `${r.n_inside} in the cup of ${r.n_particles}`], ["settled", fmt(r.settled)],
    ["simulated / wall time", `${fmt(r.simulated_s, 3)} s / ${fmt(r.wall_s, 3)} s`]])}</div>${radial}</div>`;
}

function resultView(job, r) {
  if (job.kind === "campaign") return `<p>The calibrated set of this campaign: see <a href="#/campaigns">Campaigns</a> and <a href="#/sets">Calibrated sets</a>.</p>`;
  if (job.kind === "diagnosis") return `<p>Verdict <strong>${esc((r.verdict || {}).effect)}</strong>: <a href="#/diagnoses/${r.diagnosis_id}">diagnosis ${r.diagnosis_id}</a>.</p>`;
  if (r.scenario === "drum_aor") return drumResult(r);
  if (r.scenario === "planetary_mill") return millResult(r);
  if (r.scenario === "bulk_density") return bulkResult(r);
  return "";
}

function eventRows(events) {
  return events.map((e) => `<tr><td>${date(e.at, true)}</td><td>${esc(e.kind)}</td>
    <td>${e.detail ? `<code>${esc(JSON.stringify(e.detail))}</code>` : ""}</td></tr>`);
}

function statusPanel(j) {
  return `${state(j.state)} ${bar(j.progress, `job ${j.id}`)}
    ${facts([["phase", esc(j.phase || "–")], ["simulated time", j.simulated_time != null ? `${fmt(j.simulated_time, 3)} s` : "–"],
      ["ETA", j.state === "running" ? duration(j.eta_s) : "–"], ["attempts", `${j.attempts} of ${j.max_attempts}`],
      ["worker", esc(j.worker || "–")], ["created / started / finished", `${date(j.created)} / ${date(j.started)} / ${date(j.finished)}`],
      ["parent", j.parent_id ? `<a href="#/jobs/${j.parent_id}">job ${j.parent_id}</a>` : "–"], ["cancel requested", fmt(j.cancel_requested)]])}
    ${j.error ? message(j.error, "error") : ""}`;
}

export async function detail(ctx, [id]) {
  let j = await get(`/jobs/${id}`);
  const events = await get(`/jobs/${id}/events`);
  ctx.root.innerHTML = `<h2>Job ${j.id}: ${esc(j.kind)}</h2>
    <div class="buttons"><button type="button" id="cancel-job" ${FINAL.includes(j.state) ? "hidden" : ""}>Cancel job</button><span id="cancel-msg" role="status"></span></div>
    <section id="job-status" aria-live="polite">${statusPanel(j)}</section>
    <h3>Events</h3><div id="job-events">${table(["at", "event", "detail"], eventRows(events), { id: "events" })}</div>
    <section id="job-result"></section>`;
  document.getElementById("cancel-job").onclick = async () => {
    const msg = document.getElementById("cancel-msg");
    try {
      j = await post(`/jobs/${id}/cancel`);
      msg.innerHTML = message(j.state === "cancelled" ? "cancelled" : "cancel requested: the worker stops at its next heartbeat", "ok");
      document.getElementById("job-status").innerHTML = statusPanel(j);
    } catch (e) {
      msg.innerHTML = message(e.message, "error");
    }
  };
  const showResult = async () => {
    const el = document.getElementById("job-result");
    if (j.state !== "succeeded") {
      el.innerHTML = "";
      return;
    }
    const r = await get(`/jobs/${id}/result`);
    const text = JSON.stringify(r, null, 1);
    el.innerHTML = `<h3>Result</h3>${resultView(j, r)}<details><summary>The result as JSON (${fmt(text.length / 1000, 3)} kB)</summary>
      <pre>${esc(text.length > 300000 ? `${text.slice(0, 300000)}\n…` : text)}</pre></details>
      ${r.config ? `<p>Scenario <code>${esc(r.config.scenario || r.scenario)}</code>${r.config.rpm ? `, ${conditions({ rpm: r.config.rpm })}` : ""}.</p>` : ""}`;
  };
  await showResult();
  let done = FINAL.includes(j.state);
  return {
    refresh: async () => {
      if (done) return;
      const [nj, ev] = await Promise.all([get(`/jobs/${id}`), get(`/jobs/${id}/events`)]);
      if (!ctx.alive()) return;
      j = nj;
      document.getElementById("job-status").innerHTML = statusPanel(j);
      document.getElementById("job-events").innerHTML = table(["at", "event", "detail"], eventRows(ev), { id: "events" });
      document.getElementById("cancel-job").hidden = FINAL.includes(j.state);
      if (FINAL.includes(j.state)) {
        done = true;
        await showResult();
      }
    },
  };
}


// The plots of one calibrated set: the design in parameter space, the surrogates'
// leave-one-out diagnostics, a response surface, the posterior pair plot and the Sobol
// indices. The set document gives the runs, Q² and Sobol indices; the set's
// /surrogates, /response-surface and /posterior endpoints refit what it does not hold.
import { conditions, esc, fmt, get, message, num, table } from "../api.js";
import { PALETTE, bars, heatmap, pairs, scatter } from "../plot.js";

const ROLE_COLOUR = { design: PALETTE[0], infill: PALETTE[4], verification: PALETTE[1] };

/** Options of a <select>, `chosen` selected. */
const options = (values, chosen) =>
  values.map((v) => `<option value="${esc(v)}" ${v === chosen ? "selected" : ""}>${esc(v)}</option>`).join("");

/** The conditions in a run kind's name ("drum@rpm=20" → {rpm: 20}). */
const kindConditions = (kind) =>
  Object.fromEntries((kind || "").split("@").slice(1).map((kv) => kv.split("=")).map(([k, v]) => [k, Number(v)]));

/** Whether conditions `a` hold every value of `b` (to the 6 digits a kind name keeps). */
const sameConditions = (a, b) =>
  Object.entries(b).every(([k, v]) => a[k] != null && Math.abs(a[k] - v) <= 1e-5 * Math.max(1, Math.abs(v)));

/** The scale ("linear" or "log") of each free parameter of a campaign document. */
export const scalesOf = (campaign) =>
  Object.fromEntries(((campaign || {}).parameters || []).map((p) => [p.name, p.scale || "linear"]));

/** Two parameter names to plot against each other: sliding × rolling friction if present. */
export function defaultPair(names) {
  const slide = names.find((n) => /sliding/.test(n));
  const roll = names.find((n) => /rolling/.test(n));
  if (slide && roll) return [slide, roll];
  return [names[0], names[1] || names[0]];
}

/**
 * The design in parameter space: one point per parameter set (runs of every kind at
 * the same set share it), coloured by `colourOf(run)`; the best set as a cross.
 */
export function designScatter(runs, names, x, y, { best, colourOf, legendItems, label, scales = {} }) {
  const seen = new Map();
  for (const r of runs) {
    const key = names.map((n) => r.params[n]).join("|");
    const e = seen.get(key) || { run: r, kinds: [] };
    e.kinds.push(r.kind || "");
    seen.set(key, e);
  }
  const points = [...seen.values()].map(({ run, kinds }) => ({
    x: run.params[x], y: run.params[y], colour: colourOf(run),
    title: `${names.map((n) => `${n} = ${fmt(run.params[n])}`).join(", ")} (${kinds.filter(Boolean).join(", ") || "run"})`,
  }));
  if (best && best[x] != null) points.push({ x: best[x], y: best[y], shape: "cross", colour: "#000", title: `best set: ${x} = ${fmt(best[x])}, ${y} = ${fmt(best[y])}` });
  return scatter(points, {
    xlabel: x, ylabel: y, xlog: scales[x] === "log", ylog: scales[y] === "log",
    legend: legendItems, label: label || `design: ${y} against ${x}`,
  });
}

function designSection(el, doc) {
  const runs = (doc.provenance || {}).runs || [];
  const names = Object.keys(doc.parameters || {});
  if (!runs.length || !names.length) {
    el.innerHTML = message("The set holds no runs to draw.");
    return;
  }
  let [x, y] = defaultPair(names);
  const roles = [...new Set(runs.map((r) => r.role))];
  const draw = () => {
    el.querySelector(".figure").innerHTML = designScatter(runs, names, x, y, {
      best: (doc.calibration || {}).best,
      scales: scalesOf((doc.provenance || {}).campaign),
      colourOf: (r) => ROLE_COLOUR[r.role] || PALETTE[3],
      legendItems: [...roles.map((r) => ({ label: r, colour: ROLE_COLOUR[r] || PALETTE[3] })), { label: "best set (cross)", colour: "#000" }],
    });
  };
  const sets = new Set(runs.map((r) => names.map((n) => r.params[n]).join("|"))).size;
  el.innerHTML = `<h3>Design in parameter space</h3>
    <p>${sets} parameter sets, ${runs.length} DEM runs (every set is run in every test and condition).</p>
    ${names.length > 2 ? `<div class="controls"><label>x <select class="dx">${options(names, x)}</select></label>
      <label>y <select class="dy">${options(names, y)}</select></label></div>` : ""}
    <div class="figure"></div>`;
  for (const [cls, set] of [[".dx", (v) => (x = v)], [".dy", (v) => (y = v)]]) {
    const s = el.querySelector(cls);
    if (s) s.onchange = () => { set(s.value); draw(); };
  }
  draw();
}

async function surrogateSection(el, setId, doc) {
  const quality = (doc.provenance || {}).surrogate_quality || {};
  const obs = Object.keys(quality);
  const q2 = bars(obs, [{ label: "Q²", values: obs.map((o) => quality[o].q2), colour: PALETTE[2] }],
    { ylabel: "leave-one-out Q²", y: [Math.min(0, ...obs.map((o) => quality[o].q2 ?? 0)), 1.05], hlines: [{ y: 0.8, label: "Q² = 0.8: good enough to calibrate on" }], label: "leave-one-out Q² per observable" });
  const rows = obs.map((o) => `<tr><td>${esc(o)}</td><td>${num(quality[o].q2, 3)}</td><td>${num(quality[o].rmse_loo, 3)}</td>
    <td>${num(quality[o].noise_std, 3)}</td><td>${quality[o].ok ? "yes" : `no: ${esc((quality[o].warnings || []).join("; "))}`}</td></tr>`);
  el.innerHTML = `<h3>Surrogate diagnostics</h3>
    <div class="row"><figure>${q2}<figcaption>Q² per observable (line: 0.8)</figcaption></figure>
    ${table(["observable", "Q²", "LOO rms error", "seed scatter σ", "ok"], rows, { id: "q2-table" })}</div>
    <div class="row parity">${message("Refitting the surrogates for the leave-one-out predictions…")}</div>`;
  const target = el.querySelector(".parity");
  try {
    const loo = await get(`/parameter-sets/${setId}/surrogates`);
    target.innerHTML = Object.entries(loo.observables).map(([o, m]) => {
      const pts = m.points.map((p) => ({
        x: p.observed, y: p.loo_mean, yerr: p.loo_sd, colour: ROLE_COLOUR[p.role] || PALETTE[3],
        title: `${p.kind || ""}: observed ${fmt(p.observed)}, LOO ${fmt(p.loo_mean)} ± ${fmt(p.loo_sd)} (${Object.entries(p.inputs).map(([k, v]) => `${k} = ${fmt(v)}`).join(", ")})`,
      }));
      return `<figure class="parity-plot" data-observable="${esc(o)}">${scatter(pts, { xlabel: `${o}: DEM run`, ylabel: "leave-one-out prediction ± σ", diagonal: true, width: 360, height: 300, label: `LOO parity of ${o}` })}
        <figcaption>${esc(o)}: Q² = ${num(m.q2, 3)}, LOO rms error ${num(m.rmse, 3)} (${m.points.length} runs)</figcaption></figure>`;
    }).join("");
  } catch (e) {
    target.innerHTML = message(`No leave-one-out predictions: ${e.message}`, "error");
  }
}

async function surfaceSection(el, setId, doc) {
  const names = Object.keys(doc.parameters || {});
  const quality = (doc.provenance || {}).surrogate_quality || {};
  const obs = Object.keys(quality);
  if (names.length < 2 || !obs.length) {
    el.innerHTML = `<h3>Response surface</h3>${message("A response surface needs two free parameters.")}`;
    return;
  }
  let [x, y] = defaultPair(names);
  let o = obs.find((k) => /aor|angle/i.test(k)) || obs[0];
  el.innerHTML = `<h3>Response surface</h3>
    <div class="controls">
      <label>observable <select class="so">${options(obs, o)}</select></label>
      <label>x <select class="sx">${options(names, x)}</select></label>
      <label>y <select class="sy">${options(names, y)}</select></label>
    </div><div class="figure" aria-live="polite"></div>`;
  const fig = el.querySelector(".figure");
  const runs = (doc.provenance || {}).runs || [];
  const draw = async () => {
    if (x === y) {
      fig.innerHTML = message("Pick two different parameters.", "error");
      return;
    }
    fig.innerHTML = message("Evaluating the surrogate…");
    try {
      const s = await get(`/parameter-sets/${setId}/response-surface?observable=${encodeURIComponent(o)}&x=${encodeURIComponent(x)}&y=${encodeURIComponent(y)}&n=30`);
      const tg = s.targets[0];
      const within = (i, j) => tg && Math.abs(s.mean[i][j] - tg.value) <= Math.hypot(tg.sigma, s.sd[i][j]);
      const cond = s.conditions;
      const kindRuns = runs.filter((r) => r.outputs && o in r.outputs && sameConditions(kindConditions(r.kind), cond));
      const points = kindRuns.map((r) => ({ x: r.params[x], y: r.params[y], title: `DEM run: ${o} = ${fmt(r.outputs[o])}` }));
      if (s.best[x] != null) points.push({ x: s.best[x], y: s.best[y], shape: "cross", title: "best set" });
      const fixed = Object.entries(s.fixed).map(([k, v]) => `${esc(k)} = ${fmt(v)}`).join(", ");
      const at = [Object.keys(cond).length ? conditions(cond) : "", fixed].filter(Boolean).join(", ");
      fig.innerHTML = `<figure class="surface" data-observable="${esc(o)}">${heatmap(s.x.values, s.y.values, s.mean, {
        xlabel: x, ylabel: y, zlabel: o, xlog: s.x.scale === "log", ylog: s.y.scale === "log",
        mark: tg ? within : null, points, tip: (i, j) => ` ± ${fmt(s.sd[i][j])}`,
        label: `surrogate mean of ${o} over ${x} and ${y}`,
      })}<figcaption>Surrogate mean of <strong>${esc(o)}</strong>${at ? ` at ${at}` : ""}.
        ${tg ? `Outlined: within σ of the target ${num(tg.value)} ± ${num(tg.sigma)} (σ and the surrogate's own σ combined).` : "No target at these conditions."}
        Dots: DEM runs of this test; cross: the best set.</figcaption></figure>`;
    } catch (e) {
      fig.innerHTML = message(`No response surface: ${e.message}`, "error");
    }
  };
  for (const [cls, set] of [[".so", (v) => (o = v)], [".sx", (v) => (x = v)], [".sy", (v) => (y = v)]]) {
    const s = el.querySelector(cls);
    s.onchange = () => { set(s.value); draw(); };
  }
  await draw();
}

async function posteriorSection(el, setId, doc) {
  el.innerHTML = `<h3>Posterior</h3>${message("Replaying the last calibration step for its samples…")}`;
  try {
    const p = await get(`/parameter-sets/${setId}/posterior?n=400`);
    const sol = (((doc.calibration || {}).solution_space || {}).points || []).map((pt) => p.names.map((n) => pt[n]));
    const best = p.names.map((n) => ((doc.calibration || {}).best || p.best)[n]);
    const ss = (doc.calibration || {}).solution_space || {};
    el.innerHTML = `<h3>Posterior</h3><figure class="pairs">${pairs(p.names, p.samples, { bounds: p.bounds, scales: p.scales, highlight: sol, best, label: "posterior pair plot with the solution space" })}
      <figcaption>${p.samples.length} of ${p.n_total} posterior samples over the prior bounds; orange: ${sol.length} of the
      ${ss.n_points ?? "–"} prior points whose predictions lie within σ of every target (${num(ss.fraction_of_prior, 3)} of the prior);
      black: the best set. The replay ${p.reproduces_stored_best ? "reproduces" : "does <strong>not</strong> reproduce"} the stored best set.</figcaption></figure>`;
  } catch (e) {
    el.innerHTML = `<h3>Posterior</h3>${message(`No posterior samples: ${e.message}`, "error")}`;
  }
}

function sobolSection(el, doc) {
  const sens = doc.sensitivity || {};
  const names = Object.keys(doc.parameters || {});
  const figs = [];
  const rows = [];
  for (const [kind, byObs] of Object.entries(sens)) {
    for (const [o, s] of Object.entries(byObs)) {
      figs.push(`<figure class="sobol" data-kind="${esc(kind)}" data-observable="${esc(o)}">${bars(names, [
        { label: "first order", values: names.map((n) => s.first[n]), colour: PALETTE[0] },
        { label: "total", values: names.map((n) => s.total[n]), colour: PALETTE[1] },
      ], { ylabel: "Sobol index", y: [Math.min(0, ...names.map((n) => s.first[n])), 1.1], label: `Sobol indices of ${o} in ${kind}` })}
      <figcaption>${esc(o)} in ${esc(kind)}</figcaption></figure>`);
      rows.push(...names.map((n) => `<tr><td>${esc(kind)}</td><td>${esc(o)}</td><td>${esc(n)}</td><td>${num(s.first[n], 3)}</td><td>${num(s.total[n], 3)}</td></tr>`));
    }
  }
  el.innerHTML = `<h3>Sobol sensitivities</h3><p>From each observable's surrogate: a parameter with a total index
    near zero cannot be calibrated from that test.</p><div class="row">${figs.join("") || message("No sensitivities stored.")}</div>
    <details><summary>The indices as a table</summary>${table(["run kind", "observable", "parameter", "first order", "total"], rows, { id: "sobol-table" })}</details>`;
}

/** Fill `root` with the plots of set `setId` (document `doc`); the slow parts load in parallel. */
export async function calibrationPlots(root, setId, doc) {
  root.innerHTML = `<h2 class="sub">Calibration of ${esc(doc.campaign || "")}</h2>
    <section class="design"></section><section class="surrogates"></section><section class="surface-section"></section>
    <section class="posterior"></section><section class="sobol-section"></section>`;
  designSection(root.querySelector(".design"), doc);
  sobolSection(root.querySelector(".sobol-section"), doc);
  await Promise.all([
    surrogateSection(root.querySelector(".surrogates"), setId, doc),
    surfaceSection(root.querySelector(".surface-section"), setId, doc),
    posteriorSection(root.querySelector(".posterior"), setId, doc),
  ]);
}

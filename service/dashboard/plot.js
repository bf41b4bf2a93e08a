// Hand-written SVG plots: scatter (with error bars), lines, grouped bars, heat map,
// pair plot. Every plot is an <svg role="img"> with a <title>; every point carries a
// <title> with its numbers. Values are drawn as given: nothing is smoothed or invented.
import { esc, fmt } from "./api.js";

/** Okabe–Ito colours: distinguishable with colour-blind vision. */
export const PALETTE = ["#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000"];
const VIRIDIS = ["#440154", "#482878", "#3e4989", "#31688e", "#26828e", "#1f9e89", "#35b779", "#6ece58", "#b5de2b", "#fde725"];

const finite = (v) => typeof v === "number" && Number.isFinite(v);

/** [lo, hi] of the finite values, widened by `pad` of the span (or ±1 when flat). */
export function extent(values, pad = 0.05, log = false) {
  let v = values.filter(finite);
  if (log) v = v.filter((x) => x > 0);
  if (!v.length) return log ? [1, 10] : [0, 1];
  let lo = Math.min(...v);
  let hi = Math.max(...v);
  if (log) {
    const [a, b] = [Math.log10(lo), Math.log10(hi)];
    const d = b - a || 1;
    return [10 ** (a - pad * d), 10 ** (b + pad * d)];
  }
  if (lo === hi) {
    const d = Math.abs(lo) * 0.1 || 1;
    return [lo - d, hi + d];
  }
  const d = hi - lo;
  return [lo - pad * d, hi + pad * d];
}

/** A function from the domain to the range, linear or logarithmic. */
export function scale([d0, d1], [r0, r1], log = false) {
  const t = log ? Math.log10 : (v) => v;
  const a = t(d0);
  const k = (r1 - r0) / (t(d1) - a || 1);
  return (v) => r0 + (t(v) - a) * k;
}

/** Round tick values inside [lo, hi] (powers of ten on a log axis). */
export function ticks(lo, hi, n = 5, log = false) {
  if (log) {
    const decades = [];
    for (let e = Math.floor(Math.log10(lo)); e <= Math.ceil(Math.log10(hi)); e++) decades.push(e);
    for (const mult of decades.length > 4 ? [[1]] : [[1], [1, 3], [1, 2, 5]]) {
      const out = decades.flatMap((e) => mult.map((m) => Number((m * 10 ** e).toPrecision(3)))).filter((v) => v >= lo && v <= hi);
      if (out.length >= 3 || mult.length === 3) return out.length >= 2 ? out : [lo, hi];
    }
  }
  const raw = (hi - lo) / n;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 2.5, 5, 10].map((m) => m * mag).find((s) => raw <= s) || raw;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  return out;
}

/**
 * A plot frame: scales, axes, ticks and labels; `parts` collects the drawing.
 * Options: width, height, x/y domains, xlog, ylog, xlabel, ylabel, label (the title).
 */
let clips = 0;

/** Legend items laid out in rows of the given width: [{item, x, y}] and the height used. */
function legendLayout(items, x0, width) {
  const out = [];
  let [x, y] = [x0, 12];
  for (const it of items) {
    const w = 26 + 6.4 * String(it.label).length;
    if (x > x0 && x + w > width) [x, y] = [x0, y + 15];
    out.push({ it, x, y });
    x += w;
  }
  return { out, height: items.length ? y + 8 : 0 };
}

export function frame(o) {
  const width = o.width || 420;
  const m = { l: 64, r: 14, t: 14, b: 44, ...(o.margin || {}) };
  const lay = legendLayout(o.legend || [], m.l, width - m.r);
  m.t += lay.height;
  const height = (o.height || 280) + lay.height;
  const X = scale(o.x, [m.l, width - m.r], o.xlog);
  const Y = scale(o.y, [height - m.b, m.t], o.ylog);
  const clip = `clip${++clips}`;
  const parts = [`<defs><clipPath id="${clip}"><rect x="${m.l}" y="${m.t}" width="${width - m.l - m.r}" height="${height - m.t - m.b}"/></clipPath></defs>`,
    `<rect class="area" x="${m.l}" y="${m.t}" width="${width - m.l - m.r}" height="${height - m.t - m.b}"/>`];
  for (const { it, x, y } of lay.out) {
    const mark = it.shape === "line"
      ? `<line x1="${x}" x2="${x + 16}" y1="${y - 4}" y2="${y - 4}" stroke="${it.colour}" stroke-width="2" ${it.dash ? 'stroke-dasharray="4 3"' : ""}/>`
      : it.shape === "cross"
        ? `<path d="M${x + 2},${y - 8}l8,8m-8,0l8,-8" stroke="${it.colour}" stroke-width="2"/>`
        : `<circle cx="${x + 7}" cy="${y - 4}" r="4" fill="${it.colour}"/>`;
    parts.push(`<g class="legend">${mark}<text x="${x + 20}" y="${y}">${esc(it.label)}</text></g>`);
  }
  if (!o.noXAxis) {
    for (const v of ticks(o.x[0], o.x[1], o.xticks || 5, o.xlog)) {
      const x = X(v).toFixed(1);
      parts.push(`<line class="grid" x1="${x}" x2="${x}" y1="${m.t}" y2="${height - m.b}"/>`,
        `<text class="tick" x="${x}" y="${height - m.b + 15}" text-anchor="middle">${fmt(v, 3)}</text>`);
    }
  }
  for (const v of ticks(o.y[0], o.y[1], o.yticks || 5, o.ylog)) {
    const y = Y(v).toFixed(1);
    parts.push(`<line class="grid" x1="${m.l}" x2="${width - m.r}" y1="${y}" y2="${y}"/>`,
      `<text class="tick" x="${m.l - 5}" y="${(+y + 4).toFixed(1)}" text-anchor="end">${fmt(v, 3)}</text>`);
  }
  const cy = (m.t + height - m.b) / 2;
  if (o.xlabel) parts.push(`<text class="label" x="${(m.l + width - m.r) / 2}" y="${height - 8}" text-anchor="middle">${esc(o.xlabel)}</text>`);
  if (o.ylabel) parts.push(`<text class="label" x="14" y="${cy}" transform="rotate(-90 14 ${cy})" text-anchor="middle">${esc(o.ylabel)}</text>`);
  return { X, Y, parts, m, width, height, clip: `clip-path="url(#${clip})"` };
}

/** The <svg> of a frame (or of raw parts) with its accessible title. */
export function svg(f, label, cls = "plot") {
  return `<svg class="${cls}" viewBox="0 0 ${f.width} ${f.height}" width="${f.width}" height="${f.height}"
    role="img" aria-label="${esc(label)}"><title>${esc(label)}</title>${f.parts.join("")}</svg>`;
}

/**
 * Scatter plot. points: [{x, y, xerr, yerr, colour, title}]; options: xlabel, ylabel,
 * label, legend ([{label, colour}]), diagonal (draw y = x), xlog, ylog, x, y (domains).
 */
export function scatter(points, o = {}) {
  const ys = points.flatMap((p) => [p.y - (p.yerr || 0), p.y + (p.yerr || 0)]);
  const xs = points.flatMap((p) => [p.x - (p.xerr || 0), p.x + (p.xerr || 0)]);
  let x = o.x || extent(xs, 0.06, o.xlog);
  let y = o.y || extent(ys, 0.06, o.ylog);
  if (o.diagonal) x = y = extent([...x, ...y], 0);
  const f = frame({ ...o, x, y });
  if (o.diagonal) f.parts.push(`<line class="ref" x1="${f.X(x[0])}" y1="${f.Y(x[0])}" x2="${f.X(x[1])}" y2="${f.Y(x[1])}"/>`);
  for (const h of o.hlines || []) {
    f.parts.push(`<line class="ref" x1="${f.m.l}" x2="${f.width - f.m.r}" y1="${f.Y(h.y).toFixed(1)}" y2="${f.Y(h.y).toFixed(1)}" stroke="${h.colour || "#555"}"><title>${esc(h.label || "")}</title></line>`);
  }
  for (const p of points) {
    if (!finite(p.x) || !finite(p.y)) continue;
    const cx = f.X(p.x).toFixed(1);
    const cy = f.Y(p.y).toFixed(1);
    const col = p.colour || PALETTE[0];
    let g = "";
    if (p.yerr) g += `<line x1="${cx}" x2="${cx}" y1="${f.Y(p.y - p.yerr).toFixed(1)}" y2="${f.Y(p.y + p.yerr).toFixed(1)}" stroke="${col}"/>`;
    if (p.xerr) g += `<line y1="${cy}" y2="${cy}" x1="${f.X(p.x - p.xerr).toFixed(1)}" x2="${f.X(p.x + p.xerr).toFixed(1)}" stroke="${col}"/>`;
    const shape = p.shape === "cross"
      ? `<path d="M${cx - 5},${cy - 5}L${+cx + 5},${+cy + 5}M${cx - 5},${+cy + 5}L${+cx + 5},${cy - 5}" stroke="${col}" stroke-width="2.5"/>`
      : `<circle cx="${cx}" cy="${cy}" r="${p.r || 3.5}" fill="${col}" ${p.hollow ? `fill-opacity="0" stroke="${col}" stroke-width="1.5"` : ""}/>`;
    f.parts.push(`<g class="pt" ${f.clip}>${g}${shape}<title>${esc(p.title || `${fmt(p.x)}, ${fmt(p.y)}`)}</title></g>`);
  }
  return svg(f, o.label || `${o.ylabel} against ${o.xlabel}`);
}

/** Line plot. series: [{label, colour, x: [], y: [], step, dash, markers}]. */
export function lines(series, o = {}) {
  const x = o.x || extent(series.flatMap((s) => s.x), 0.02, o.xlog);
  const y = o.y || extent(series.flatMap((s) => s.y), 0.08, o.ylog);
  const items = o.legend === false ? [] : series.filter((s) => s.label).map((s, k) => ({ label: s.label, colour: s.colour || PALETTE[k % PALETTE.length], shape: "line", dash: s.dash }));
  const f = frame({ ...o, x, y, legend: items });
  series.forEach((s, k) => {
    const col = s.colour || PALETTE[k % PALETTE.length];
    const pts = s.x.map((v, i) => [v, s.y[i]]).filter(([a, b]) => finite(a) && finite(b) && (!o.xlog || a > 0) && (!o.ylog || b > 0));
    let d = "";
    pts.forEach(([a, b], i) => {
      const px = f.X(a).toFixed(1);
      const py = f.Y(b).toFixed(1);
      if (s.step && i) d += `H${px}V${py}`;
      else d += `${i ? "L" : "M"}${px},${py}`;
    });
    if (pts.length) f.parts.push(`<path d="${d}" fill="none" stroke="${col}" stroke-width="1.8" ${f.clip} ${s.dash ? 'stroke-dasharray="5 4"' : ""}><title>${esc(s.label || "")}</title></path>`);
    if (s.markers) {
      for (const [a, b] of pts) f.parts.push(`<circle cx="${f.X(a).toFixed(1)}" cy="${f.Y(b).toFixed(1)}" r="3" fill="${col}"><title>${fmt(a)}, ${fmt(b)}</title></circle>`);
    }
  });
  return svg(f, o.label || `${o.ylabel} against ${o.xlabel}`);
}

/** Grouped vertical bars. categories: [names]; series: [{label, colour, values}]. */
export function bars(categories, series, o = {}) {
  const all = series.flatMap((s) => s.values).filter(finite);
  const y = o.y || [Math.min(0, ...all), Math.max(1e-12, ...all) * 1.1];
  const longest = Math.max(...categories.map((c) => String(c).length));
  const slotWidth = Math.max(24 * series.length + 28, 6.6 * longest + 12);
  const width = o.width || Math.max(260, 80 + categories.length * slotWidth);
  const items = series.length > 1 ? series.map((s, k) => ({ label: s.label, colour: s.colour || PALETTE[k % PALETTE.length] })) : [];
  const f = frame({ ...o, width, x: [0, categories.length], y, noXAxis: true, legend: items, margin: { b: 34, ...(o.margin || {}) } });
  const slot = (f.X(1) - f.X(0)) / (series.length + 1);
  categories.forEach((c, i) => {
    series.forEach((s, k) => {
      const v = s.values[i];
      if (!finite(v)) return;
      const x = f.X(i) + slot * (k + 0.5);
      const y0 = f.Y(Math.max(y[0], Math.min(0, y[1])));
      const y1 = f.Y(Math.max(y[0], Math.min(v, y[1])));
      const col = s.colour || PALETTE[k % PALETTE.length];
      f.parts.push(`<rect x="${x.toFixed(1)}" y="${Math.min(y0, y1).toFixed(1)}" width="${(slot * 0.9).toFixed(1)}" height="${Math.abs(y1 - y0).toFixed(1)}" fill="${col}"><title>${esc(c)}: ${esc(s.label)} = ${fmt(v, 3)}</title></rect>`);
    });
    const cx = f.X(i + 0.5).toFixed(1);
    f.parts.push(`<text class="tick" x="${cx}" y="${f.height - f.m.b + 15}" text-anchor="middle">${esc(c)}</text>`);
  });
  for (const h of o.hlines || []) f.parts.push(`<line class="ref" x1="${f.m.l}" x2="${f.width - f.m.r}" y1="${f.Y(h.y)}" y2="${f.Y(h.y)}"><title>${esc(h.label)}</title></line>`);
  return svg(f, o.label || o.ylabel);
}

/** A colour of the viridis map for t in [0, 1]. */
export function viridis(t) {
  const u = Math.min(1, Math.max(0, t)) * (VIRIDIS.length - 1);
  const i = Math.min(VIRIDIS.length - 2, Math.floor(u));
  const mix = (a, b, w) => Math.round(a + (b - a) * w);
  const hex = (h) => [1, 3, 5].map((j) => parseInt(h.slice(j, j + 2), 16));
  const [a, b] = [hex(VIRIDIS[i]), hex(VIRIDIS[i + 1])];
  return `rgb(${a.map((v, j) => mix(v, b[j], u - i)).join(",")})`;
}

/**
 * Heat map of z[row][col] over xs (columns) and ys (rows), with a colour bar.
 * Options: xlabel, ylabel, zlabel, label, xlog, ylog, mark(i, j) → true to outline a
 * cell, points: [{x, y, colour, title, shape}] drawn on top.
 */
export function heatmap(xs, ys, z, o = {}) {
  const edges = (v, log) => {
    const t = log ? v.map(Math.log10) : v;
    const e = t.map((a, i) => (i ? (a + t[i - 1]) / 2 : a - (t[1] - t[0]) / 2));
    e.push(t[t.length - 1] + (t[t.length - 1] - t[t.length - 2]) / 2);
    return log ? e.map((a) => 10 ** a) : e;
  };
  const ex = edges(xs, o.xlog);
  const ey = edges(ys, o.ylog);
  const f = frame({ ...o, width: o.width || 470, height: o.height || 340, x: [ex[0], ex[ex.length - 1]], y: [ey[0], ey[ey.length - 1]], margin: { r: 78 } });
  const zv = z.flat().filter(finite);
  const [z0, z1] = [Math.min(...zv), Math.max(...zv)];
  const t = (v) => (z1 > z0 ? (v - z0) / (z1 - z0) : 0.5);
  z.forEach((row, i) => row.forEach((v, j) => {
    const x = f.X(ex[j]);
    const y = f.Y(ey[i + 1]);
    const w = f.X(ex[j + 1]) - x;
    const h = f.Y(ey[i]) - y;
    const tip = `${o.xlabel} = ${fmt(xs[j])}, ${o.ylabel} = ${fmt(ys[i])}: ${o.zlabel || "value"} = ${fmt(v)}${o.tip ? o.tip(i, j) : ""}`;
    f.parts.push(`<rect class="cell" x="${x.toFixed(1)}" y="${y.toFixed(1)}" width="${(w + 0.4).toFixed(1)}" height="${(h + 0.4).toFixed(1)}" fill="${finite(v) ? viridis(t(v)) : "#ddd"}"><title>${esc(tip)}</title></rect>`);
  }));
  if (o.mark) {
    // the outline of the marked region: cell edges between a marked cell and any other
    const on = (i, j) => i >= 0 && j >= 0 && i < z.length && j < z[0].length && o.mark(i, j);
    let d = "";
    z.forEach((row, i) => row.forEach((_, j) => {
      if (!on(i, j)) return;
      const [x0, x1, y0, y1] = [f.X(ex[j]), f.X(ex[j + 1]), f.Y(ey[i]), f.Y(ey[i + 1])].map((v) => v.toFixed(1));
      if (!on(i - 1, j)) d += `M${x0},${y0}H${x1}`;
      if (!on(i + 1, j)) d += `M${x0},${y1}H${x1}`;
      if (!on(i, j - 1)) d += `M${x0},${y0}V${y1}`;
      if (!on(i, j + 1)) d += `M${x1},${y0}V${y1}`;
    }));
    if (d) f.parts.push(`<path class="within-halo" d="${d}"/><path class="within" d="${d}"/>`);
  }
  for (const p of o.points || []) {
    const cx = f.X(p.x).toFixed(1);
    const cy = f.Y(p.y).toFixed(1);
    const shape = p.shape === "cross"
      ? `<path d="M${cx - 6},${cy - 6}L${+cx + 6},${+cy + 6}M${cx - 6},${+cy + 6}L${+cx + 6},${cy - 6}" stroke="#fff" stroke-width="4"/><path d="M${cx - 6},${cy - 6}L${+cx + 6},${+cy + 6}M${cx - 6},${+cy + 6}L${+cx + 6},${cy - 6}" stroke="#d00" stroke-width="2"/>`
      : `<circle cx="${cx}" cy="${cy}" r="3.5" fill="${p.colour || "#fff"}" stroke="#000"/>`;
    f.parts.push(`<g class="pt">${shape}<title>${esc(p.title || "")}</title></g>`);
  }
  // colour bar
  const bx = f.width - f.m.r + 16;
  const [top, bottom] = [f.m.t, f.height - f.m.b];
  for (let k = 0; k < 40; k++) {
    const y = bottom - ((k + 1) / 40) * (bottom - top);
    f.parts.push(`<rect x="${bx}" y="${y.toFixed(1)}" width="14" height="${((bottom - top) / 40 + 0.5).toFixed(1)}" fill="${viridis((k + 0.5) / 40)}"/>`);
  }
  for (const v of [z0, (z0 + z1) / 2, z1]) {
    f.parts.push(`<text class="tick" x="${bx + 18}" y="${(bottom - t(v) * (bottom - top) + 4).toFixed(1)}">${fmt(v, 3)}</text>`);
  }
  if (o.zlabel) f.parts.push(`<text class="label" x="${bx + 7}" y="${top - 3}" text-anchor="middle">${esc(o.zlabel)}</text>`);
  return svg(f, o.label || `${o.zlabel} over ${o.xlabel} and ${o.ylabel}`);
}

/**
 * Pair plot of posterior samples (rows of values in `names` order) over `bounds`:
 * histograms on the diagonal, samples below it with the `highlight` points (the
 * solution space) and the `best` set on top, the correlation above it.
 */
export function pairs(names, samples, o = {}) {
  const p = names.length;
  const cell = Math.max(96, Math.min(170, 560 / p));
  const pad = 40;
  const size = pad + p * cell + 34;
  const parts = [];
  const log = (k) => (o.scales || {})[names[k]] === "log";
  const dom = names.map((n, k) => (o.bounds && o.bounds[n]) || extent(samples.map((s) => s[k]), 0.02, log(k)));
  const sx = (k, j) => scale(dom[k], [pad + j * cell + 4, pad + (j + 1) * cell - 4], log(k));
  const sy = (k, i) => scale(dom[k], [pad + (i + 1) * cell - 4, pad + i * cell + 4], log(k));
  const corr = (a, b) => {
    const n = samples.length;
    const ma = samples.reduce((s, r) => s + r[a], 0) / n;
    const mb = samples.reduce((s, r) => s + r[b], 0) / n;
    let sab = 0, saa = 0, sbb = 0;
    for (const r of samples) {
      sab += (r[a] - ma) * (r[b] - mb);
      saa += (r[a] - ma) ** 2;
      sbb += (r[b] - mb) ** 2;
    }
    return sab / Math.sqrt(saa * sbb || 1);
  };
  const hl = o.highlight || [];
  for (let i = 0; i < p; i++) {
    for (let j = 0; j < p; j++) {
      const x0 = pad + j * cell;
      const y0 = pad + i * cell;
      parts.push(`<rect class="area" x="${x0}" y="${y0}" width="${cell}" height="${cell}"/>`);
      if (i === j) {
        const bins = 20;
        const counts = new Array(bins).fill(0);
        const lo = log(i) ? Math.log10(dom[i][0]) : dom[i][0];
        const hi = log(i) ? Math.log10(dom[i][1]) : dom[i][1];
        for (const s of samples) {
          const v = log(i) ? Math.log10(s[i]) : s[i];
          const b = Math.floor(((v - lo) / (hi - lo || 1)) * bins);
          if (b >= 0 && b < bins) counts[b]++;
        }
        const cmax = Math.max(1, ...counts);
        counts.forEach((c, b) => {
          const h = (c / cmax) * (cell - 12);
          parts.push(`<rect x="${(x0 + 4 + (b * (cell - 8)) / bins).toFixed(1)}" y="${(y0 + cell - 4 - h).toFixed(1)}" width="${((cell - 8) / bins - 1).toFixed(1)}" height="${h.toFixed(1)}" fill="${PALETTE[0]}"/>`);
        });
        if (o.best) {
          const X = sx(i, j);
          parts.push(`<line x1="${X(o.best[i]).toFixed(1)}" x2="${X(o.best[i]).toFixed(1)}" y1="${y0 + 4}" y2="${y0 + cell - 4}" stroke="#000" stroke-width="2"><title>best ${esc(names[i])} = ${fmt(o.best[i])}</title></line>`);
        }
      } else if (i > j) {
        const X = sx(j, j);
        const Y = sy(i, i);
        for (const s of samples) parts.push(`<circle cx="${X(s[j]).toFixed(1)}" cy="${Y(s[i]).toFixed(1)}" r="1.6" fill="${PALETTE[0]}" fill-opacity="0.35"/>`);
        for (const s of hl) parts.push(`<circle cx="${X(s[j]).toFixed(1)}" cy="${Y(s[i]).toFixed(1)}" r="1.8" fill="${PALETTE[4]}" fill-opacity="0.8"/>`);
        if (o.best) {
          const [cx, cy] = [X(o.best[j]), Y(o.best[i])];
          parts.push(`<path d="M${cx - 5},${cy - 5}L${cx + 5},${cy + 5}M${cx - 5},${cy + 5}L${cx + 5},${cy - 5}" stroke="#000" stroke-width="2.2"><title>best set</title></path>`);
        }
      } else {
        const r = corr(i, j);
        parts.push(`<text class="corr" x="${x0 + cell / 2}" y="${y0 + cell / 2 + 6}" text-anchor="middle">r = ${fmt(r, 2)}</text>`);
      }
    }
    const bx = pad + i * cell;
    parts.push(`<text class="tick" x="${bx + 4}" y="${pad + p * cell + 13}">${fmt(dom[i][0], 3)}</text>`,
      `<text class="tick" x="${bx + cell - 4}" y="${pad + p * cell + 13}" text-anchor="end">${fmt(dom[i][1], 3)}</text>`,
      `<text class="label" x="${bx + cell / 2}" y="${size - 4}" text-anchor="middle">${esc(names[i])}</text>`);
    const cy = pad + i * cell + cell / 2;
    parts.push(`<text class="label" x="14" y="${cy}" transform="rotate(-90 14 ${cy})" text-anchor="middle">${esc(names[i])}</text>`);
  }
  parts.push(`<g class="legend"><circle cx="${pad + 6}" cy="12" r="4" fill="${PALETTE[0]}"/><text x="${pad + 14}" y="16">posterior samples</text>
    <circle cx="${pad + 146}" cy="12" r="4" fill="${PALETTE[4]}"/><text x="${pad + 154}" y="16">solution space (within σ of every target)</text></g>`);
  return svg({ width: size, height: size, parts }, o.label || "posterior pair plot");
}

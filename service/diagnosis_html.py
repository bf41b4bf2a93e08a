"""A ``millcal.diagnosis/1`` report as one self-contained HTML page (inline SVG).

The page shows the verdict, the residual map before and after, the parameter
drift across conditions, the ranked candidates with their evidence, what the
baseline parameters had absorbed, the fit of every experiment before and after,
and the held-out predictions. No script and no external asset: it opens offline.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from typing import Any

from surrogate.effects import air_drag_note


def _e(x: Any) -> str:
    return html.escape(str(x))


def _num(x: Any, digits: int = 3) -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int | float):
        if not math.isfinite(x):
            return "–"
        return f"{x:.{digits}g}"
    return _e(x)


def _z_colour(z: float | None) -> str:
    """Blue (negative) through white to red (positive), saturating at |z| = 4."""
    if z is None or not math.isfinite(z):
        return "#eee"
    t = max(-1.0, min(1.0, z / 4.0))
    if t >= 0:
        g = int(255 * (1 - t))
        return f"rgb(255,{g},{g})"
    g = int(255 * (1 + t))
    return f"rgb({g},{g},255)"


def residual_table(rows: Sequence[Mapping[str, Any]], title: str) -> str:
    """Standardised residuals, one cell per experiment and condition."""
    out = [f"<table class='zmap' aria-label='{_e(title)}'><caption>{_e(title)}</caption>",
           "<tr><th>experiment</th><th>condition</th><th>observed</th><th>predicted</th>"
           "<th>z</th></tr>"]  # fmt: skip
    for r in rows:
        cond = ", ".join(f"{k} = {v:g}" for k, v in r["conditions"].items() if k != "t")
        z = r["z"] if r["n"] == 1 else r["z_rms"]
        label = "z" if r["n"] == 1 else "rms z"
        out.append(
            f"<tr><td>{_e(r['experiment'])}</td><td>{_e(cond or 'series' if r['n'] > 1 else cond or '–')}</td>"
            f"<td>{_num(r['observed'], 4)}</td><td>{_num(r['predicted'], 4)}</td>"
            f"<td style='background:{_z_colour(z)}' title='{label}'>{_num(z, 2)}</td></tr>"
        )
    out.append("</table>")
    return "".join(out)


def svg_points(series: Sequence[Mapping[str, Any]], xlabel: str, ylabel: str,
               width: int = 420, height: int = 260) -> str:  # fmt: skip
    """A small scatter/line plot: each series has ``x``, ``y``, optional ``err``,
    ``label``, ``colour`` and ``line`` (join the points)."""
    xs = [x for s in series for x in s["x"]]
    ys = [y for s in series for y, e in zip(s["y"], s.get("err") or [0] * len(s["y"]), strict=False)
          for y in (y - e, y + e)]  # fmt: skip
    if not xs or not ys:
        return ""
    x0, x1 = min(xs), max(xs)
    y0, y1 = min(ys), max(ys)
    if x1 == x0:
        x0, x1 = x0 - 1, x1 + 1
    if y1 == y0:
        y0, y1 = y0 - 1, y1 + 1
    pad = 0.08
    x0, x1 = x0 - pad * (x1 - x0), x1 + pad * (x1 - x0)
    y0, y1 = y0 - pad * (y1 - y0), y1 + pad * (y1 - y0)
    L, R, T, B = 60, 10, 10, 40

    def px(x: float) -> float:
        return L + (x - x0) / (x1 - x0) * (width - L - R)

    def py(y: float) -> float:
        return height - B - (y - y0) / (y1 - y0) * (height - T - B)

    parts = [f"<svg role='img' aria-label='{_e(ylabel)} against {_e(xlabel)}' "
             f"viewBox='0 0 {width} {height}' width='{width}' height='{height}' "
             "xmlns='http://www.w3.org/2000/svg' font-size='11'>",
             f"<rect x='{L}' y='{T}' width='{width - L - R}' height='{height - T - B}' "
             "fill='none' stroke='#999'/>"]  # fmt: skip
    for k in range(5):
        xv = x0 + (k + 0.5) / 5 * (x1 - x0)
        yv = y0 + (k + 0.5) / 5 * (y1 - y0)
        parts.append(
            f"<text x='{px(xv):.1f}' y='{height - B + 14}' text-anchor='middle'>{xv:.3g}</text>"
        )
        parts.append(
            f"<text x='{L - 4}' y='{py(yv) + 4:.1f}' text-anchor='end'>{yv:.4g}</text>"
        )
    parts.append(
        f"<text x='{(L + width - R) / 2}' y='{height - 6}' text-anchor='middle'>{_e(xlabel)}</text>"
    )
    parts.append(f"<text x='12' y='{(T + height - B) / 2}' transform='rotate(-90 12 {(T + height - B) / 2})' "
                 f"text-anchor='middle'>{_e(ylabel)}</text>")  # fmt: skip
    for j, s in enumerate(series):
        col = s.get("colour", ["#222", "#c33", "#36c", "#393"][j % 4])
        pts = list(zip(s["x"], s["y"], strict=True))
        if s.get("line") and len(pts) > 1:
            d = " ".join(f"{px(x):.1f},{py(y):.1f}" for x, y in sorted(pts))
            parts.append(
                f"<polyline points='{d}' fill='none' stroke='{col}' stroke-width='1.5'/>"
            )
        for i, (x, y) in enumerate(pts):
            if s.get("err"):
                e = s["err"][i]
                parts.append(f"<line x1='{px(x):.1f}' x2='{px(x):.1f}' y1='{py(y - e):.1f}' "
                             f"y2='{py(y + e):.1f}' stroke='{col}'/>")  # fmt: skip
            if not s.get("line") or len(pts) < 30:
                parts.append(
                    f"<circle cx='{px(x):.1f}' cy='{py(y):.1f}' r='3' fill='{col}'/>"
                )
        parts.append(
            f"<text x='{L + 8}' y='{T + 14 + 13 * j}' fill='{col}'>{_e(s.get('label', ''))}</text>"
        )
    parts.append("</svg>")
    return "".join(parts)


def _x_of(conditions: Mapping[str, float]) -> tuple[str, float]:
    keys = [k for k in conditions if k != "t"]
    if "t" in conditions:
        return "t [s]", float(conditions["t"])
    if keys:
        return keys[0], float(conditions[keys[0]])
    return "point", 0.0


def fit_plots(report: Mapping[str, Any]) -> str:
    """Each experiment: recorded values ± σ, the baseline fit and the fit with the effect."""
    before = report["baseline"]["residuals"]
    after = (report.get("after") or {}).get("residuals")
    out = []
    for exp in dict.fromkeys(r["experiment"] for r in before):
        rows = [r for r in before if r["experiment"] == exp]
        xl = _x_of(rows[0]["conditions"])[0]
        xs = [_x_of(r["conditions"])[1] for r in rows]
        series = [
            {"x": xs, "y": [r["observed"] for r in rows], "err": [r["sigma"] for r in rows],
             "label": "recorded ± σ", "colour": "#222"},
            {"x": xs, "y": [r["predicted"] for r in rows], "label": "baseline fit",
             "colour": "#c33", "line": True},
        ]  # fmt: skip
        if after:
            arows = [r for r in after if r["experiment"] == exp]
            series.append({"x": xs, "y": [r["predicted"] for r in arows], "line": True,
                           "label": f"with {report['after']['effect']}", "colour": "#36c"})  # fmt: skip
        out.append(
            f"<figure><figcaption>{_e(exp)}</figcaption>{svg_points(series, xl, 'value')}</figure>"
        )
    return "".join(out)


def drift_plots(report: Mapping[str, Any]) -> str:
    """Each parameter estimated per condition of each experiment, against the joint fit."""
    rows = [r for r in report["located"]["drift"] if r["group"] != "all"]
    if not rows:
        return "<p>No experiment has more than one condition: no drift to show.</p>"
    out = []
    names = report["baseline"]["parameter_names"]
    for n in names:
        series = []
        for j, exp in enumerate(dict.fromkeys(r["experiment"] for r in rows)):
            er = [r for r in rows if r["experiment"] == exp]
            xs = [_x_of(r["conditions"])[1] for r in er]
            ys = [r["parameters"][n]["value"] for r in er]
            err = [(r["parameters"][n]["interval90"][1] - r["parameters"][n]["interval90"][0]) / 2
                   for r in er]  # fmt: skip
            series.append({"x": xs, "y": ys, "err": err, "label": exp, "line": True,
                           "colour": ["#c33", "#36c", "#393", "#a5a"][j % 4]})  # fmt: skip
        joint = report["baseline"]["parameters"][n]["value"]
        allx = [x for s in series for x in s["x"]]
        series.append({"x": [min(allx), max(allx)], "y": [joint, joint], "line": True,
                       "label": "joint fit", "colour": "#222"})  # fmt: skip
        out.append(f"<figure><figcaption>{_e(n)} per condition</figcaption>"
                   f"{svg_points(series, 'condition', n)}</figure>")  # fmt: skip
    return "".join(out)


def candidates_table(report: Mapping[str, Any]) -> str:
    out = ["<table aria-label='candidates'><tr><th>effect</th><th>parameters (90 %)</th>"
           "<th>Δχ²</th><th>LR p</th><th>χ² after</th><th>2 ln B</th><th>ΔELPD held-out</th>"
           "<th>concealment</th><th>probability</th><th>named?</th></tr>"]  # fmt: skip
    for c in report["candidates"]:
        pars = "; ".join(
            f"{p['name']} = {_num(p['value'])} {p['unit']}"
            + (f" [{_num(p['interval90'][0])}, {_num(p['interval90'][1])}]" if p["interval90"] else "")
            for p in c["parameters"])  # fmt: skip
        r = c["refit"]
        why = "yes" if c["passes"] else "no: " + "; ".join(c["reasons"])
        out.append(
            f"<tr><td>{_e(c['title'])}</td><td>{_e(pars)}</td><td>{_num(r['delta_chi2'])}</td>"
            f"<td>{_num(r['lr_p_value'])}</td><td>{_num(r['chi2'])} / {r['dof']}</td>"
            f"<td>{_num(r['two_ln_bayes_factor'])}</td>"
            f"<td>{_num(c['held_out']['delta_elpd'])} ± {_num(c['held_out']['delta_elpd_se'])}</td>"
            f"<td>{_num(c['screening']['concealment'])}</td><td>{_num(c['probability'])}</td>"
            f"<td>{_e(why)}</td></tr>"
        )
    out.append("</table>")
    return "".join(out)


def left_out_list(report: Mapping[str, Any]) -> str:
    """The default candidates that were not tried because a set-up cannot hold
    them over their range, each with the reason (empty when none was left out)."""
    left = (report.get("provenance") or {}).get("effects_left_out") or {}
    if not left:
        return ""
    items = "".join(f"<li><b>{_e(n)}</b>: {_e(why)}</li>" for n, why in left.items())
    return f"<p>Not tried, since a set-up cannot hold them:</p><ul>{items}</ul>"


def reach_table(report: Mapping[str, Any]) -> str:
    """Per candidate: the largest rise of the baseline χ² it would cause within
    the library's magnitudes (and where), and the rise at the largest one,
    against the 80 %-power threshold of its test."""
    reach = report.get("reach") or {}
    if not reach:
        return "<p>Not computed.</p>"
    titles = {c["effect"]: c["title"] for c in report["candidates"]}
    sep = {b["effect"]: b["separating_experiments"]
           + (f" ({air_drag_note(b['scale'])})" if b.get("scale") else "")
           for b in report["verdict"].get("blind_spots", [])}  # fmt: skip
    out = ["<table aria-label='reach'><tr><th>effect</th><th>most visible at</th>"
           "<th>λ there</th><th>λ at the largest magnitude</th>"
           "<th>λ for 80 % power</th><th>visible?</th></tr>"]  # fmt: skip
    for n, r in reach.items():
        phi = ", ".join(_num(x) for x in r["phi_at_max"])
        seen = "yes" if r["visible"] else "no: " + sep.get(n, "")
        out.append(
            f"<tr><td>{_e(titles.get(n, n))}</td><td>{_e(phi)}</td>"
            f"<td>{_num(r['lambda_max'])}</td><td>{_num(r['lambda_at_bound'])}</td>"
            f"<td>{_num(r['lambda_80'])}</td><td>{_e(seen)}</td></tr>"
        )
    out.append("</table>")
    return "".join(out)


def absorbed_table(report: Mapping[str, Any]) -> str:
    after = report.get("after")
    if not after:
        return "<p>No effect was modelled.</p>"
    c = next(c for c in report["candidates"] if c["effect"] == after["effect"])
    out = [f"<table aria-label='absorbed'><caption>baseline parameters without and with "
           f"{_e(c['title'])}</caption><tr><th>parameter</th><th>baseline</th>"
           "<th>with effect</th><th>90 % interval with effect</th>"
           "<th>absorbed</th></tr>"]  # fmt: skip
    for n, v in c["corrected_baseline"].items():
        iv = v.get("interval90")
        span = "–" if iv is None else f"[{_num(iv[0], 3)}, {_num(iv[1], 3)}]"
        if iv is not None and not v.get("determined", True):
            span += " (undetermined)"
        out.append(
            f"<tr><td>{_e(n)}</td><td>{_num(v['baseline'], 4)}</td>"
            f"<td>{_num(v['with_effect'], 4)}</td><td>{_e(span)}</td>"
            f"<td>{_num(v['absorbed'], 3)}</td></tr>"
        )
    out.append("</table>")
    return "".join(out)


def surrogates_table(report: Mapping[str, Any]) -> str:
    """Each experiment's baseline surrogate: runs, leave-one-out Q², the fitted seed
    scatter and how it changes over the conditions (ln variance per unit range)."""
    out = ["<table aria-label='surrogates'><tr><th>experiment</th><th>runs</th>"
           "<th>component</th><th>Q² (LOO)</th><th>seed scatter (fitted)</th>"
           "<th>replicates' scatter</th><th>slope of ln scatter variance over each condition's range</th>"
           "<th>usable?</th></tr>"]  # fmt: skip
    for exp, variants in (report.get("surrogates") or {}).items():
        base = variants.get("baseline") or {}
        for c in base.get("components", []):
            slopes = ", ".join(f"{k}: {_num(v, 2)}" for k, v in
                               (c.get("scatter_slopes") or {}).items()) or "–"  # fmt: skip
            ok = "yes" if c.get("ok") else "no: " + "; ".join(c.get("warnings", []))
            unit = " (log)" if base.get("log") else ""
            out.append(
                f"<tr><td>{_e(exp)}</td><td>{base.get('runs', '')}</td>"
                f"<td>{c.get('component', 0)}</td><td>{_num(c.get('q2'))}</td>"
                f"<td>{_num(c.get('noise_std'))}{unit}</td>"
                f"<td>{_num(c.get('replicate_sd'))}</td><td>{_e(slopes)}</td>"
                f"<td>{_e(ok)}</td></tr>"
            )
    out.append("</table>")
    return "".join(out)


def refinement_table(report: Mapping[str, Any]) -> str:
    """The DEM runs made at the fits, each against what the surrogates predicted
    there before it ran."""
    rounds = (report.get("refinement") or {}).get("rounds") or []
    if not rounds:
        return "<p>No runs at the fits: the baseline fits the recordings.</p>"
    out = []
    for n, r in enumerate(rounds, 1):
        out.append(
            f"<p>Round {n} (verdict before it: {_e(r['verdict_before'])}): {r['runs']} runs, "
            f"rms z {_num(r.get('rms_z'))}, largest |z| {_num(r.get('max_abs_z'))}, "
            f"agreement p {_num(r.get('agreement_p'))}.</p>"
            f"<table aria-label='refinement round {n}'><tr><th>fit</th><th>experiment</th>"
            "<th>conditions</th><th>DEM</th><th>surrogate</th><th>z</th></tr>"
        )  # fmt: skip
        for c in r["checks"]:
            cond = (
                ", ".join(f"{k} = {_num(v)}" for k, v in c["conditions"].items()) or "–"
            )
            if not c.get("measured"):
                dem, pred, z = "not measurable", "", ""
            elif c.get("readability_only"):
                dem, pred, z = "read (the lab has no value here)", "", ""
            elif c.get("series"):
                dem, pred, z = (
                    f"trace, rms {_num(c['dem_rms'])}",
                    "",
                    f"{_num(c['z'])} (rms)",
                )
            else:
                dem = _num(c["dem"])
                pred = f"{_num(c['predicted'])} ± {_num(c['sd'])}"
                z = _num(c["z"])
            out.append(f"<tr><td>{_e(c['fit'])}</td><td>{_e(c['experiment'])}</td>"
                       f"<td>{_e(cond)}</td><td>{dem}</td><td>{pred}</td><td>{z}</td></tr>")  # fmt: skip
        out.append("</table>")
    grown = {
        k: v
        for k, v in (
            (report.get("refinement") or {}).get("interval_inflation") or {}
        ).items()
        if v > 1.0
    }
    if grown:
        items = ", ".join(f"{_e(k)} × {_num(v)}" for k, v in grown.items())
        out.append(
            "<p id='interval-inflation'>The last round's runs show the surrogates' "
            "error larger than they state, so the leading candidates' intervals "
            f"take their variance times the mean z² there: {items}.</p>"
        )
    return "".join(out)


def readability_table(report: Mapping[str, Any]) -> str:
    """Per point of the experiments where reading can fail: whether the lab read
    it, and the probability that the DEM at each fit can; each fit's deviance."""
    r = report.get("readability") or {}
    if not r.get("points"):
        return ("<p>The lab read every point, and every DEM run of the designs of "
                "recorded points could be read (a power trace that could not is "
                "counted under the surrogates).</p>")  # fmt: skip
    fits = list(r["deviance"])
    head = "".join(f"<th>P(read), {_e(n)}</th>" for n in fits)
    out = [f"<p>{r['lost']} of the lab's points could not be read. A fit pays "
           "−2 ln P for each point whose outcome it makes unlikely.</p>"
           "<table aria-label='readability'><tr><th>experiment</th><th>conditions</th>"
           f"<th>lab</th>{head}</tr>"]  # fmt: skip
    for pt in r["points"]:
        cond = ", ".join(f"{k} = {_num(v)}" for k, v in pt["conditions"].items()) or "–"
        cells = "".join(f"<td>{_num(pt['p_read'].get(n))}</td>" for n in fits)
        lab = "read" if pt["lab_read"] else "<strong>not readable</strong>"
        out.append(f"<tr><td>{_e(pt['experiment'])}</td><td>{_e(cond)}</td>"
                   f"<td>{lab}</td>{cells}</tr>")  # fmt: skip
    dev = "".join(f"<td>{_num(r['deviance'][n])}</td>" for n in fits)
    out.append(
        f"<tr><td colspan='3'>−2 ln P of the lab's outcomes</td>{dev}</tr></table>"
    )
    return "".join(out)


def separation_note(verdict: Mapping[str, Any]) -> str:
    """For a tie: the experiments that would separate the candidates, and the
    recorded point where their fits differ most."""
    sep = verdict.get("separate_by") or {}
    if not sep:
        return ""
    items = "".join(f"<li>{_e(n)}: {_e(text)}</li>" for n, text in sep.items())
    out = (
        f"<p>Experiments that would separate them:</p><ul id='separate-by'>{items}</ul>"
    )
    d = verdict.get("discriminating_point")
    if d:
        cond = ", ".join(f"{k} = {_num(x)}" for k, x in d["conditions"].items())
        preds = "; ".join(f"{_e(n)} {_num(x)}" for n, x in d["predictions"].items())
        out += (
            f"<p>Among the recorded points their fits differ most at {_e(d['experiment'])}"
            f" ({_e(cond)}): {preds}, {_num(d['difference_sigma'])} σ apart; measured "
            "again more precisely, it would help to tell them apart.</p>"
        )
    return out


def render_html(report: Mapping[str, Any]) -> str:
    """The whole report page."""
    v = report["verdict"]
    held = report.get("held_out") or {}
    held_rows = "".join(
        f"<tr><td>{_e(k)}</td><td>{_num(h['elpd'])}</td><td>{_num(h['rms_z'])}</td></tr>"
        for k, h in held.items())  # fmt: skip
    after = report.get("after")
    pairs = report["located"]["incompatible_pairs"]
    inc = ("".join(f"<li>{_e(' and '.join(p['experiments']))}: Δχ² = {_num(p['delta_chi2'])}, "
                   f"p = {_num(p['p_value'])}</li>" for p in pairs)
           or "<li>every pair of experiments can be fitted together</li>")  # fmt: skip
    return f"""<!doctype html><html lang="en"><head><meta charset="utf-8">
<title>millcal diagnosis: {_e(report["recording"])}</title>
<style>body{{font-family:system-ui,sans-serif;max-width:1100px;margin:1em auto;color:#111}}
table{{border-collapse:collapse;margin:.5em 0}}td,th{{border:1px solid #bbb;padding:2px 6px;font-size:13px}}
figure{{display:inline-block;margin:.4em}}.verdict{{font-size:1.15em;padding:.6em;border:2px solid #333}}
caption{{text-align:left;font-weight:600}}</style></head><body>
<h1>Diagnosis of {_e(report["recording"])}</h1>
<p class="verdict"><strong>Verdict: {_e(v["effect"])}</strong>{" (" + _e(", ".join(v.get("candidates", []))) + ")" if v.get("candidates") else ""}. {_e(v["summary"])}</p>
{separation_note(v)}
<h2>Baseline fit</h2>
<p>χ² = {_num(report["before"]["chi2"])} on {report["before"]["dof"]} dof, p = {_num(report["before"]["p_value"])}.
{"After modelling " + _e(after["effect"]) + f": χ² = {_num(after['chi2'])} on {after['dof']} dof, p = {_num(after['p_value'])}." if after else ""}</p>
<h2>Where: residuals before and after</h2>
<div style="display:flex;gap:1em;flex-wrap:wrap">{residual_table(report["baseline"]["residuals"], "baseline")}
{residual_table(after["residuals"], "with " + after["effect"]) if after else ""}</div>
<p>Experiments that cannot be fitted with one set of parameters:</p><ul>{inc}</ul>
<h2>Parameter drift across conditions</h2>{drift_plots(report)}
<h2>Candidates</h2>{candidates_table(report)}{left_out_list(report)}
<h2>What these recordings can see at all</h2>{reach_table(report)}
<h2>What the baseline had absorbed</h2>{absorbed_table(report)}
<h2>Fit of every experiment</h2>{fit_plots(report)}
<h2>Where the tests could be read at all</h2>{readability_table(report)}
<h2>Surrogates and the DEM's seed scatter</h2>{surrogates_table(report)}
<h2>Surrogates checked by DEM runs at the fits</h2>{refinement_table(report)}
<h2>Held-out conditions (leave one out)</h2>
<table aria-label="held-out"><tr><th>model</th><th>ELPD</th><th>rms z</th></tr>{held_rows}</table>
<h2>Thresholds (declared before the analysis)</h2><pre>{_e(report["thresholds"])}</pre>
<p>DEM runs: {report["provenance"]["dem_runs"]} ({report["provenance"]["dem_runs_executed"]} run for this report).</p>
</body></html>
"""

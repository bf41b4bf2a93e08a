"""Blinded twin-experiment suite for ``millcal diagnose``.

Three steps, each a subcommand, so that the analysis never sees the labels:

* ``plan`` (optional, before ``generate``): the power of the template's
  experiments against each effect at each case's hidden parameters, linearised
  and by fits within the bounds (``service.diagnosis.detectability``; the
  minimum detectable effect by the latter), from the DEM designs the
  analysis will share; writes ``DIR/answers/power.json``. With it,
  ``generate --magnitudes mde`` sets each effect's small and large magnitude
  to one and two times its minimum detectable effect (80 % power at the
  naming level), clipped to the library's bounds, and ``--magnitudes
  concealed`` keeps them where every experiment alone still fits (an effect
  that cannot hide so keeps its ``mde`` magnitudes; ``power.json`` says which);
* ``generate``: recordings made by the DEM at hidden baseline parameters with
  one hidden effect (or none), seeds of the generator's own, Gaussian noise of
  the recorded σ; writes ``DIR/recordings/*.json`` and, apart,
  ``DIR/answers/answers.json``;
* ``analyse``: runs the diagnosis on every recording (reading only
  ``DIR/recordings``), sharing one DEM cache; writes ``DIR/reports/*.json``;
* ``score``: compares reports and answers and prints JSON: the confusion
  matrix, the false-positive rate on null cases, top-1 attribution accuracy,
  the interval coverage of the extra parameter, that of the baseline
  parameters (the baseline fit's 90 % intervals on nulls, the corrected ones
  where the effect is named right), the fit improvement, how
  many cases were concealed (every experiment fitted alone within noise, the
  joint fit not; and, looser, every experiment alone fitting while the
  analysis of all together detects the mismatch), and how many hid an effect
  that the report itself lists among its blind spots (the recordings cannot
  see it at any magnitude the library allows), with the top-1 accuracy over
  the others; and the verdicts
  on the confusable pair (a thin drum between glass windows at four speeds
  from 20 to 35 rpm: cohesion or rougher windows), whose right answer is
  ``indistinguishable`` naming both.

``--fast`` runs the small suite (bulk density and mill power only, a few cases).

    python bench/diagnosis/suite.py generate --out var/diag-bench
    python bench/diagnosis/suite.py analyse --out var/diag-bench
    python bench/diagnosis/suite.py score --out var/diag-bench
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import time
import zlib
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
#: the analyses' rounds of runs at the fits (``DiagnosisOptions.refine_rounds``)
DEFAULT_REFINE_ROUNDS = 2
TEMPLATES = {
    "full": ROOT / "examples/recordings/p7_twin_template.json",
    "fast": ROOT / "examples/recordings/p7_twin_template_fast.json",
    # a drum slice three grains deep between glass windows, at four speeds from
    # 20 to 35 rpm, the powder's friction known: cohesion and rougher windows
    # both raise its angle, and these data cannot tell them apart (the pour, or
    # drums of two depths, would)
    "confusable": ROOT / "examples/recordings/drum_only_template.json",
}
#: the confusable pair: effect -> φ, each raising the drum's angle by about 5°
CONFUSABLE = {"cohesion": [2.5e4], "wall_friction": [0.2]}
#: the confusable cases' hidden baseline (the drum hardly sees the density)
CONFUSABLE_THETA = {"particle_density": 3800.0}
#: effect -> two magnitudes (φ), small and large
MAGNITUDES = {
    "cohesion": ([4.0e4], [1.2e5]),
    "wall_friction": ([-0.1], [-0.2]),
    "size_distribution": ([0.15], [0.3]),
    "air_drag": ([2.0], [6.0]),
    "drive_losses": ([0.002, 5e-5], [0.005, 2e-4]),
    "sensor_lag": ([0.1, 0.05], [0.3, 0.1]),
}
OUT_OF_LIBRARY = {"power_meter_gain": [0.35]}
EFFECTS_FAST = ("cohesion", "wall_friction", "size_distribution", "drive_losses")


def template_path(fast: bool, template: str | None = None) -> Path:
    """The recordings template of the suite (``template`` overrides the full one)."""
    if template:
        return Path(template)
    return TEMPLATES["fast" if fast else "full"]


def cases(
    fast: bool,
    n_null: int,
    large_only: bool = False,
    template: str | None = None,
    power: dict | None = None,
    concealed: bool = False,
) -> list[dict]:
    """The suite's cases. Each case's hidden parameters are drawn from its label
    alone, so a case is the same whatever else the suite holds. With ``power``
    (see :func:`plan`), an effect's magnitudes are one and two times its
    minimum detectable effect at the case's parameters; with ``concealed`` too,
    they are kept where every experiment alone still fits
    (:func:`concealed_magnitude`)."""
    tpl = json.loads(template_path(fast, template).read_text())
    free = [p for p in tpl["parameters"] if "lower" in p]

    def theta(label: str) -> dict[str, float]:
        rng = np.random.default_rng([20261215, zlib.crc32(label.encode())])
        out = {}
        for p in free:
            u = rng.uniform(0.2, 0.8)
            if p.get("scale") == "log":
                out[p["name"]] = float(p["lower"] * (p["upper"] / p["lower"]) ** u)
            else:
                out[p["name"]] = float(p["lower"] + u * (p["upper"] - p["lower"]))
        return out

    out = [{"label": f"null-{i:02d}", "effect": None, "phi": [], "theta": theta(f"null-{i:02d}")}
           for i in range(n_null)]  # fmt: skip
    effects = EFFECTS_FAST if fast else tuple(MAGNITUDES)
    for e in effects:
        for size, phi in zip(("small", "large"), MAGNITUDES[e], strict=True):
            if (fast or large_only) and size == "small":
                continue
            label = f"{e}-{size}"
            if power is not None:
                phi = (concealed_magnitude(e, power[label], size) if concealed
                       else mde_magnitude(e, power[label], 1.0 if size == "small" else 2.0))  # fmt: skip
            out.append({"label": label, "effect": e, "phi": phi, "theta": theta(label)})
    for e, phi in OUT_OF_LIBRARY.items():
        label = f"outside-{e}"
        out.append({"label": label, "effect": e, "phi": phi, "theta": theta(label)})
    for e, phi in CONFUSABLE.items():
        out.append({"label": f"confusable-{e}", "effect": e, "phi": phi,
                    "theta": dict(CONFUSABLE_THETA), "template": "confusable"})  # fmt: skip
    return out


def mde_magnitude(effect: str, power: dict, multiple: float) -> list[float]:
    """``multiple`` times the minimum detectable φ along the suite's direction of
    ``effect``, clipped to the library's bounds."""
    from surrogate.effects import LIBRARY

    lo, hi = LIBRARY[effect].bounds()
    f = multiple * power["mde_factor"]
    return [float(np.clip(f * v, a, b)) for v, a, b in
            zip(MAGNITUDES[effect][1], lo, hi, strict=True)]  # fmt: skip


def concealed_magnitude(effect: str, power: dict, size: str) -> list[float]:
    """A magnitude that all experiments together detect (80 % power) while each
    alone still fits (``service.diagnosis.detectability``): the small case at the
    minimum detectable effect, the large one at twice it or at the largest
    concealed magnitude if that is less. An effect that cannot hide so (some
    experiment alone sees it first, or nothing sees it) keeps the magnitudes of
    :func:`mde_magnitude`."""
    if not power.get("concealable"):
        return mde_magnitude(effect, power, 1.0 if size == "small" else 2.0)
    f = power["mde_factor"]
    factor = 1.0 if size == "small" else min(2.0, power["conceal_factor"] / f)
    return mde_magnitude(effect, power, factor)


def plan(out: Path, fast: bool, n_null: int, large_only: bool, template: str | None,
         workers: int) -> dict:  # fmt: skip
    """Power of the template against every effect case (see the module notes)."""
    from service.campaign import local_executor
    from service.diagnosis import (
        DiagnosisOptions,
        RunCache,
        build_model,
        detectability,
        load_recording,
    )
    from surrogate.effects import LIBRARY

    tpl = json.loads(template_path(fast, template).read_text())
    rec = load_recording(tpl)
    kinds = {e.kind for e in rec.experiments}
    names = EFFECTS_FAST if fast else tuple(
        n for n, e in LIBRARY.items() if set(e.kinds) & kinds)  # fmt: skip
    opts = DiagnosisOptions(
        runs_per_dim=4 if fast else 5,
        effect_runs_per_dim=4,
        cache_dir=str(out / "cache"),
    )
    model, _ = build_model(rec, opts, names, local_executor(workers),
                           RunCache(str(out / "cache")))  # fmt: skip
    power = {}
    for c in cases(fast, n_null, False, template=template):
        if c["effect"] in names and "template" not in c:
            d = detectability(
                model, c["theta"], {c["effect"]: MAGNITUDES[c["effect"]][1]}
            )
            power[c["label"]] = d[c["effect"]] | {
                "direction": MAGNITUDES[c["effect"]][1]
            }
    (out / "answers").mkdir(parents=True, exist_ok=True)
    (out / "answers" / "power.json").write_text(json.dumps(power, indent=1))
    return power


def blind_name(label: str) -> str:
    """The case's file name: fixed by its label, and saying nothing of the effect."""
    digest = hashlib.sha256(f"millcal-diagnosis-suite:{label}".encode()).hexdigest()
    return f"case-{digest[:8]}"


def generate(
    out: Path,
    fast: bool,
    n_null: int,
    large_only: bool = False,
    only: str | None = None,
    template: str | None = None,
    power: dict | None = None,
    concealed: bool = False,
) -> None:
    from service.twin import case_seed, make_recording

    tpl = json.loads(template_path(fast, template).read_text())
    (out / "recordings").mkdir(parents=True, exist_ok=True)
    (out / "answers").mkdir(parents=True, exist_ok=True)
    answers = {}
    for c in cases(fast, n_null, large_only, template, power, concealed):
        if only and c["label"] not in only.split(","):
            continue
        blind = blind_name(c["label"])
        path = out / "recordings" / f"{blind}.json"
        if not path.exists():
            t0 = time.time()
            t = (
                json.loads(TEMPLATES[c["template"]].read_text())
                if "template" in c
                else tpl
            )
            rec, _ans = make_recording(t, c["theta"], c["effect"], c["phi"],
                                      seed=case_seed(c["label"]), name=blind)  # fmt: skip
            path.write_text(json.dumps(rec, indent=1))
            print(
                json.dumps({"generated": blind, "s": round(time.time() - t0, 1)}),
                file=sys.stderr,
            )
        answers[blind] = {**c}
    (out / "answers" / "answers.json").write_text(json.dumps(answers, indent=1))


def _analyse_one(args: tuple[str, str, bool, int, bool]) -> str:
    from service.diagnosis import DiagnosisOptions, finite, run_diagnosis

    path, cache, fast, refine_rounds, refine_edges = args
    rec = json.loads(Path(path).read_text())
    opts = DiagnosisOptions(runs_per_dim=4 if fast else 5, effect_runs_per_dim=4,
                            workers=1, cache_dir=cache, refine_rounds=refine_rounds,
                            refine_edges=refine_edges,
                            effects=EFFECTS_FAST if fast else None)  # fmt: skip
    t0 = time.time()
    rep = run_diagnosis(rec, options=opts)
    rep["provenance"]["analysis_s"] = time.time() - t0
    return json.dumps(finite(rep))


def analyse(out: Path, fast: bool, workers: int, refine_rounds: int,
            refine_edges: bool = False) -> None:  # fmt: skip
    from service.campaign import local_executor
    from service.diagnosis import (
        DiagnosisOptions,
        RunCache,
        build_model,
        load_recording,
    )

    recs = sorted((out / "recordings").glob("*.json"))
    (out / "reports").mkdir(parents=True, exist_ok=True)
    cache = str(out / "cache")
    # build (and cache) every DEM design once, in parallel, before the analyses
    rec0 = load_recording(json.loads(recs[0].read_text()))
    kinds = {e.kind for e in rec0.experiments}
    from surrogate.effects import LIBRARY

    names = EFFECTS_FAST if fast else tuple(
        n for n, e in LIBRARY.items() if set(e.kinds) & kinds)  # fmt: skip
    opts = DiagnosisOptions(
        runs_per_dim=4 if fast else 5, effect_runs_per_dim=4, cache_dir=cache
    )
    t0 = time.time()
    build_model(rec0, opts, names, local_executor(workers), RunCache(cache),
                progress=lambda e: print(json.dumps(e), file=sys.stderr) if e["event"] == "dem" else None)  # fmt: skip
    print(json.dumps({"designs_s": round(time.time() - t0, 1)}), file=sys.stderr)
    todo = [r for r in recs if not (out / "reports" / r.name).exists()]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for r, text in zip(
            todo,
            pool.map(
                _analyse_one,
                [(str(r), cache, fast, refine_rounds, refine_edges) for r in todo],
            ),
            strict=True,
        ):
            (out / "reports" / r.name).write_text(text)
            print(json.dumps({"analysed": r.stem, "verdict": json.loads(text)["verdict"]["effect"]}),
                  file=sys.stderr)  # fmt: skip


def score(out: Path) -> dict:
    answers = json.loads((out / "answers" / "answers.json").read_text())
    from service.diagnosis import lambda_80
    from surrogate.effects import LIBRARY

    power_path = out / "answers" / "power.json"
    power = json.loads(power_path.read_text()) if power_path.exists() else {}

    confusion: Counter = Counter()
    rows = []
    for blind, ans in sorted(answers.items()):
        path = out / "reports" / f"{blind}.json"
        if not path.exists():
            continue
        rep = json.loads(path.read_text())
        v = rep["verdict"]
        said = v["effect"]
        truth = ans["effect"] or "none"
        truth_class = truth if (truth == "none" or truth in LIBRARY) else "outside"
        confusion[(truth_class, said)] += 1
        cand = next((c for c in rep["candidates"] if c["effect"] == truth), None)
        covered = None
        if cand and cand["parameters"][0]["interval90"]:
            covered = all(
                p["interval90"] is not None
                and p["interval90"][0] <= phi <= p["interval90"][1]
                for p, phi in zip(cand["parameters"], ans["phi"], strict=True)
            )
        # the hidden baseline parameters inside the 90 % intervals: the baseline
        # fit's on a null, the corrected ones of the true effect's candidate else
        params = (
            rep["baseline"]["parameters"]
            if truth == "none"
            else (cand or {}).get("corrected_baseline", {})
        )
        theta_covered = {
            n: params[n]["interval90"][0] <= t <= params[n]["interval90"][1]
            for n, t in ans["theta"].items()
            if (params.get(n) or {}).get("interval90")
        }
        alone = rep["located"]["experiments_alone"]
        fits_alone = bool(alone) and all(a["p_value"] >= 0.01 for a in alone.values())
        concealed = fits_alone and rep["before"]["p_value"] < 0.01
        after = rep.get("after")
        rows.append({
            "case": blind, "label": ans["label"], "truth": truth, "said": said,
            "tied": v.get("candidates"), "correct": said == truth or (
                truth_class == "outside" and said == "unexplained") or (
                said == "indistinguishable" and truth in (v.get("candidates") or [])),
            "chi2_before": rep["before"]["chi2"], "dof": rep["before"]["dof"],
            "chi2_after": after["chi2"] if after else None,
            "interval_covers_truth": covered, "theta_interval_covers_truth": theta_covered,
            "concealed": concealed,
            # every experiment alone fits, and only the analysis of all together
            # (the baseline's χ² or a candidate's likelihood-ratio test) sees it
            "concealed_detected": fits_alone and bool(v.get("detected")),
            "analysis_s": rep["provenance"].get("analysis_s"),
            "power_lambda_at_direction": (power.get(ans["label"]) or {}).get("lambda"),
            "detectable": _detectable(power.get(ans["label"]), ans["phi"]),
            "concealed_by_design": _concealed_by_design(power.get(ans["label"]),
                                                        ans["phi"]),
            # the analysis's own word: these recordings cannot see the hidden effect
            "blind_spot": truth in {b["effect"] for b in v.get("blind_spots", [])},
            "confusable": "template" in ans,
        })  # fmt: skip
    null = [r for r in rows if r["truth"] == "none"]
    single = [r for r in rows if r["truth"] in LIBRARY]
    library = [r for r in single if not r["confusable"]]
    pair = [r for r in single if r["confusable"]]
    detectable = [r for r in single if r["detectable"]]
    outside = [r for r in rows if r["truth"] not in LIBRARY and r["truth"] != "none"]
    cover = [
        r["interval_covers_truth"]
        for r in single
        if r["interval_covers_truth"] is not None
    ]
    theta_cover = {
        group: [ok for r in rs for ok in r["theta_interval_covers_truth"].values()]
        for group, rs in (("null", null), ("named", [r for r in single if r["said"] == r["truth"]]))
    }  # fmt: skip
    improve = [r["chi2_before"] - r["chi2_after"] for r in single
               if r["said"] == r["truth"] and r["chi2_after"] is not None]  # fmt: skip
    summary = {
        "cases": len(rows),
        "null_cases": len(null),
        "null_named_effect": sum(
            r["said"] not in ("none", "unexplained") for r in null
        ),
        "null_any_flag": sum(r["said"] != "none" for r in null),
        "false_positive_rate": (sum(r["said"] != "none" for r in null) / len(null))
        if null
        else None,
        "single_effect_cases": len(single),
        "top1_accuracy": (sum(r["said"] == r["truth"] for r in single) / len(single))
        if single
        else None,
        "correct_or_tied": (sum(r["correct"] for r in single) / len(single))
        if single
        else None,
        # every library effect at two magnitudes on the template (the
        # confusable pair apart)
        "library_cases": len(library),
        "top1_accuracy_library": (
            sum(r["said"] == r["truth"] for r in library) / len(library)
        )
        if library
        else None,
        # the pair's right answer is `indistinguishable`, naming both
        "confusable_pair": {
            r["truth"]: {"said": r["said"], "tied": r["tied"]} for r in pair
        },
        "confusable_pair_tied": bool(pair)
        and all(
            r["said"] == "indistinguishable"
            and {p["truth"] for p in pair} <= set(r["tied"] or [])
            for r in pair
        ),
        "detectable_single_effect_cases": len(detectable) if power else None,
        "top1_accuracy_detectable": (
            sum(r["said"] == r["truth"] for r in detectable) / len(detectable)
        )
        if detectable
        else None,
        "single_effect_cases_in_blind_spots": sum(r["blind_spot"] for r in single),
        # over the library cases (the confusable pair's answer is a tie)
        "top1_accuracy_outside_blind_spots": (
            sum(r["said"] == r["truth"] for r in library if not r["blind_spot"])
            / sum(not r["blind_spot"] for r in library)
        )
        if any(not r["blind_spot"] for r in library)
        else None,
        "power_threshold_lambda": {n: lambda_80(e.n_params) for n, e in LIBRARY.items()}
        if power
        else None,
        "outside_unexplained": [r["said"] for r in outside],
        "interval_coverage": (sum(cover) / len(cover)) if cover else None,
        # the baseline parameters' 90 % intervals: of the baseline fit on nulls,
        # and with the effect in where it is named right ([held, of])
        "theta_interval_coverage": {
            g: [sum(v), len(v)] for g, v in theta_cover.items()
        },
        "median_chi2_improvement": float(np.median(improve)) if improve else None,
        "concealed_cases": sum(r["concealed"] for r in single),
        "concealed_detected_cases": sum(r["concealed_detected"] for r in single),
        # the plan's word: detectable together, each experiment alone fitting
        "concealed_by_design_cases": sum(
            bool(r["concealed_by_design"]) for r in single
        ),
        "confusion": {f"{t} -> {s}": n for (t, s), n in sorted(confusion.items())},
        "rows": rows,
    }
    return summary


def _scale(power: dict, phi: list[float]) -> float:
    """The case's magnitude as a multiple of the plan's direction."""
    d = power["direction"]
    return max(abs(p) / abs(v) for p, v in zip(phi, d, strict=True) if v != 0)


def _concealed_by_design(power: dict | None, phi: list[float]) -> bool | None:
    """Whether the plan puts the case's magnitude where the experiments together
    detect it and each alone still fits (None without a plan, or with a plan
    from before the concealment window)."""
    if not power or "conceal_factor" not in power:
        return None
    if not power["concealable"]:
        return False
    f = _scale(power, phi)
    return power["mde_factor"] * (1 - 1e-9) <= f <= power["conceal_factor"] * (1 + 1e-9)


def _detectable(power: dict | None, phi: list[float]) -> bool | None:
    """Whether the case's magnitude reaches its minimum detectable effect (from
    ``plan``; None without it)."""
    if not power:
        return None
    f = power["mde_factor"]
    if not math.isfinite(f):
        return False
    return _scale(power, phi) >= f * (1 - 1e-9)


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("step", choices=["plan", "generate", "analyse", "score", "all"])
    ap.add_argument("--out", default="var/diag-bench")
    ap.add_argument("--fast", action="store_true")
    ap.add_argument("--nulls", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--large-only",
        action="store_true",
        help="each effect at its larger magnitude only",
    )
    ap.add_argument("--only", help="comma-separated case labels to generate (a subset)")
    ap.add_argument(
        "--template",
        help="a millcal.recordings/1 template to use instead of the full one",
    )
    ap.add_argument(
        "--magnitudes",
        choices=["fixed", "mde", "concealed"],
        default="fixed",
        help="effect magnitudes: the fixed table, 1x and 2x the minimum "
        "detectable effect from `plan` (answers/power.json), or those kept "
        "where every experiment alone still fits",
    )
    ap.add_argument(
        "--refine-rounds", type=int, default=DEFAULT_REFINE_ROUNDS,
        help="rounds of DEM runs at the fits in each analysis (0-5)",
    )  # fmt: skip
    ap.add_argument(
        "--refine-edges", action="store_true",
        help="runs at the fits also at the ends of the leading candidates' intervals",
    )  # fmt: skip
    a = ap.parse_args()
    out = Path(a.out)
    if not 0 <= a.refine_rounds <= 5:
        ap.error(f"--refine-rounds must be in [0, 5]; got {a.refine_rounds}")
    if a.template and not Path(a.template).is_file():
        ap.error(f"--template: no such file: {a.template}")
    if a.step in ("analyse", "score"):
        need = out / ("recordings" if a.step == "analyse" else "answers/answers.json")
        if not need.exists():
            ap.error(
                f"--out: {a.step} needs {need}, which `generate` writes; none there"
            )
    if a.step == "plan" or (a.step == "all" and a.magnitudes != "fixed"):
        print(json.dumps(plan(out, a.fast, a.nulls, a.large_only, a.template,
                              a.workers), indent=1))  # fmt: skip
    power = None
    if a.magnitudes != "fixed" and a.step in ("generate", "all"):
        path = out / "answers" / "power.json"
        if not path.exists():
            ap.error(
                f"--magnitudes {a.magnitudes} needs `plan` first (answers/power.json)"
            )
        power = json.loads(path.read_text())
    if a.step in ("generate", "all"):
        generate(out, a.fast, a.nulls, a.large_only, a.only, a.template, power,
                 concealed=a.magnitudes == "concealed")  # fmt: skip
    if a.step in ("analyse", "all"):
        analyse(out, a.fast, a.workers, a.refine_rounds, a.refine_edges)
    if a.step in ("score", "all"):
        print(json.dumps(score(out), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

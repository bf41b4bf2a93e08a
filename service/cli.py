"""The ``millcal`` command line."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from dem_core import ConfigError
from surrogate.space import SpaceError

from .limits import DEFAULT_MAX_STEPS, DEFAULT_WALL_S, Limits
from .server import serve
from .worker import main_loop


def _demo(args: argparse.Namespace) -> int:
    """Run a small rotating-drum slice and print progress and the energy balance."""
    from dem_core import (
        ContactModel,
        Cylinder,
        CylinderRegion,
        Interaction,
        Material,
        Motion,
        Particles,
        Periodic,
        Simulation,
        insert_random,
    )

    rng = np.random.default_rng(args.seed)
    drum_r, depth, r_p = 0.04, 0.012, 0.001
    n = args.particles
    radius = r_p * (1.0 + 0.05 * (2.0 * rng.random(n) - 1.0))
    omega = args.rpm * 2.0 * math.pi / 60.0
    region = CylinderRegion(
        (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), drum_r - 2e-4, (0.0, depth)
    )
    pos = insert_random(region, radius, rng=rng, periodic_axis=1, period=(0.0, depth))
    powder = Material("powder", 5e6, 0.3, 2500.0)
    steel = Material("steel", 2e11, 0.3, 7800.0)
    inter = {
        ("powder", "powder"): Interaction(0.5, 0.5, 0.1),
        ("powder", "steel"): Interaction(0.5, 0.5, 0.1),
    }
    drum = Cylinder(
        (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), drum_r, "steel",
        motion=Motion.rotation((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), omega), name="drum",
    )  # fmt: skip
    sim = Simulation(
        Particles(pos, radius, "powder"), [powder, steel], inter, [drum],
        model=ContactModel(rolling="cdt"), dt="auto", impact_speed=0.5,
        periodic=Periodic(1, 0.0, depth),
    )  # fmt: skip
    t_start = time.perf_counter()
    cpu_start = time.process_time()

    def report(s: Simulation) -> None:
        wall = time.perf_counter() - t_start
        rate = s.step * s.n / max(wall, 1e-9)
        print(
            json.dumps(
                {
                    "t": round(s.time, 4),
                    "steps": s.step,
                    "particle_steps_per_s": round(rate),
                    "kinetic_J": s.energy().kinetic,
                    "contacts_per_particle": round(s.coordination_number(), 3),
                }
            ),
            flush=True,
        )

    print(
        f"drum slice: {n} particles, D = {2 * drum_r * 1e3:.0f} mm, {args.rpm} rpm, "
        f"dt = {sim.dt:.3g} s, {args.seconds} s simulated",
        flush=True,
    )
    sim.run(args.seconds, progress=report, chunk_seconds=2.0)
    energy = sim.energy()
    print(
        json.dumps(
            {"energy": energy.as_dict(), "cpu_s": time.process_time() - cpu_start}
        )
    )
    return 0


class _Progress:
    """Progress of a scenario run: a one-line bar on a terminal, JSON lines otherwise."""

    def __init__(self, stream, tty: bool, every_s: float) -> None:
        self.stream = stream
        self.tty = tty
        self.every_s = every_s
        self.last = -math.inf

    def __call__(self, info: dict) -> None:
        now = time.monotonic()
        if now - self.last < self.every_s:
            return
        self.last = now
        eta = info.get("eta_s")
        if self.tty:
            frac = min(1.0, info["t"] / info["t_end"]) if info["t_end"] > 0 else 0.0
            bar = "#" * int(24 * frac)
            self.stream.write(
                f"\r{info['phase']:>8} [{bar:<24}] t = {info['t']:.3f}/{info['t_end']:.3f} s"
                f"  {info['steps_per_s']:,.0f} steps/s  ETA "
                + (f"{eta:.0f} s" if eta is not None else "?")
                + "   "
            )
        else:
            self.stream.write(json.dumps({"progress": info}) + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty and self.last > -math.inf:
            self.stream.write("\n")
            self.stream.flush()


def _simulate(args: argparse.Namespace) -> int:
    """Run one scenario config and write its result as JSON."""
    from dem_core.scenarios import SCENARIOS, load_config, run_scenario
    from dem_core.scenarios.common import to_json

    if args.scenario in SCENARIOS:
        data = {"scenario": args.scenario}
    else:
        try:
            with open(args.scenario, encoding="utf-8") as f:
                data = json.load(f)
        except FileNotFoundError:
            raise ConfigError(
                f"no such scenario file {args.scenario!r} (or give a scenario name: "
                f"{', '.join(SCENARIOS)})"
            ) from None
        except json.JSONDecodeError as exc:
            raise ConfigError(f"{args.scenario}: not valid JSON ({exc})") from None
    config = load_config(data, args.set or [])
    tty = sys.stderr.isatty() and not args.json_progress
    progress = _Progress(sys.stderr, tty, 0.25 if tty else 2.0)
    try:
        result = run_scenario(config, progress=None if args.quiet else progress)
    finally:
        progress.close()
    text = to_json(result)
    if args.output:
        with open(args.output, "w", encoding="utf-8") as f:
            f.write(text + "\n")
    else:
        sys.stdout.write(text + "\n")
    return 0


def _calibrate(args: argparse.Namespace) -> int:
    """Run a calibration campaign offline; resumable through its state file."""
    from pathlib import Path

    from service.campaign import load_campaign, run_campaign

    try:
        with open(args.campaign, encoding="utf-8") as f:
            data = json.load(f)
    except FileNotFoundError:
        raise ConfigError(f"no such campaign file {args.campaign!r}") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{args.campaign}: not valid JSON ({exc})") from None
    campaign = load_campaign(data)
    if args.workers is not None:
        from dataclasses import replace

        campaign = replace(campaign, workers=args.workers)
    out = Path(args.output)
    state = Path(args.state) if args.state else out.with_suffix(".state.json")

    def progress(info: dict) -> None:
        if not args.quiet:
            sys.stderr.write(json.dumps({"progress": info}, default=str) + "\n")
            sys.stderr.flush()

    from service.executors import make_executor

    execute = make_executor(
        args.executor, campaign.workers or os.cpu_count() or 1, args.scheduler
    )
    result = run_campaign(
        campaign, state_path=state, progress=progress, execute=execute
    )
    out.write_text(json.dumps(result, indent=1) + "\n")
    verdict = "passed" if result["passed"] else "NOT verified"
    best = ", ".join(f"{k} = {v['value']:.4g}" for k, v in result["parameters"].items())
    sys.stderr.write(f"{campaign.name}: {best}; {result['n_runs']} runs; {verdict}\n")
    return 0


def _read_json(path: str, what: str) -> dict:
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except FileNotFoundError:
        raise ConfigError(f"no such {what} file {path!r}") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: not valid JSON ({exc})") from None


def _effect_names(text: str | None) -> tuple[str, ...] | None:
    """``--effects``: comma-separated names, spaces around them ignored; None
    (not given) means every effect that applies."""
    if text is None:
        return None
    names = tuple(n.strip() for n in text.split(","))
    if not all(names):
        raise ConfigError(
            f"`--effects`: give comma-separated effect names; got {text!r}"
        )
    return names


def _check_writable_file(flag: str, path: str) -> None:
    """Refuse an output path whose folder is missing or not writable, or that
    is a folder itself."""
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if target.is_dir():
        raise ConfigError(f"`{flag}`: {path!r} is a folder; give a file name")
    if not folder.is_dir():
        raise ConfigError(f"`{flag}`: no such folder {str(folder)!r} for {path!r}")
    if not os.access(folder, os.W_OK) or (
        target.exists() and not os.access(target, os.W_OK)
    ):
        raise ConfigError(f"`{flag}`: {path!r} cannot be written")


def _diagnose(args: argparse.Namespace) -> int:
    """Find what the simulation misses in a recording; write the report."""
    from service.diagnosis import (
        DiagnosisOptions,
        baseline_values,
        finite,
        load_recording,
        run_diagnosis,
    )
    from service.diagnosis_html import render_html
    from service.executors import make_executor

    rec = load_recording(_read_json(args.recordings, "recordings"))
    baseline = _read_json(args.baseline, "baseline set") if args.baseline else None
    if baseline is not None:
        baseline_values(baseline)
    effects = _effect_names(args.effects)
    # refused now, not after hours of runs
    for flag, path in (("-o/--output", args.output), ("--html", args.html)):
        if path:
            _check_writable_file(flag, path)
    if args.cache and Path(args.cache).exists() and not Path(args.cache).is_dir():
        raise ConfigError(
            f"`--cache`: {args.cache!r} is a file; the run cache is a directory"
        )
    opts = DiagnosisOptions(runs_per_dim=args.runs_per_dim, seed=args.seed,
                            workers=args.workers or 0, effects=effects,
                            cache_dir=args.cache,
                            refine_rounds=args.refine_rounds,
                            refine_edges=args.refine_edges)  # fmt: skip

    def progress(info: dict) -> None:
        if not args.quiet:
            sys.stderr.write(json.dumps({"progress": info}, default=str) + "\n")
            sys.stderr.flush()

    execute = make_executor(args.executor, args.workers or os.cpu_count() or 1,
                            args.scheduler)  # fmt: skip
    report = finite(run_diagnosis(rec, baseline, opts, progress, execute))
    text = json.dumps(report, indent=1)
    if args.output:
        Path(args.output).write_text(text + "\n")
    else:
        sys.stdout.write(text + "\n")
    if args.html:
        Path(args.html).write_text(render_html(report))
    sys.stderr.write(f"{rec.name}: {report['verdict']['summary']}\n")
    return 0


def _worker(args: argparse.Namespace) -> int:
    """Run a worker loop on the service database until SIGTERM/SIGINT."""
    return main_loop(
        args.db,
        lease_s=args.lease,
        idle_exit_s=args.idle_exit,
        scheduler=args.scheduler if args.executor == "dask" else None,
        stop_with_parent=args.stop_with_parent,
        limits=_limits(args),
    )


def _limits(args: argparse.Namespace) -> Limits:
    """The job limits given by ``--max-steps`` and ``--wall-time``."""
    return Limits(max_steps=args.max_steps).with_simulate_wall(args.wall_time)


def _serve(args: argparse.Namespace) -> int:
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    scheduler = args.scheduler if args.executor == "dask" else None
    return serve(args.db, args.host, args.port, workers,
                 reference=not args.no_reference, scheduler=scheduler,
                 api_processes=args.api_processes, limits=_limits(args))  # fmt: skip


def _limit_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--max-steps", type=int, default=DEFAULT_MAX_STEPS,
        help="step budget of one DEM run for jobs that name none (default "
        f"{DEFAULT_MAX_STEPS:.0e}); a run planned over it is refused at submission",
    )  # fmt: skip
    parser.add_argument(
        "--wall-time", type=float,
        help="wall-time limit [s] of one simulation job that names none (default "
        f"{DEFAULT_WALL_S['simulate']:g}; campaigns and diagnoses "
        f"{DEFAULT_WALL_S['campaign']:g}, or this if larger); a job past it fails "
        "and is not retried",
    )  # fmt: skip


def _executor_flags(parser: argparse.ArgumentParser, text: str) -> None:
    parser.add_argument(
        "--executor", choices=["local", "dask"], default="local", help=text
    )
    parser.add_argument("--scheduler", help="Dask scheduler address (tcp://host:port)")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``millcal`` console script."""
    parser = argparse.ArgumentParser(prog="millcal", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run a small rotating-drum simulation")
    demo.add_argument("--particles", type=int, default=1500)
    demo.add_argument("--rpm", type=float, default=10.0)
    demo.add_argument("--seconds", type=float, default=2.0)
    demo.add_argument("--seed", type=int, default=1)
    demo.set_defaults(func=_demo)
    simulate = sub.add_parser(
        "simulate",
        help="run a scenario (drum_aor, bulk_density, planetary_mill) from a JSON config",
    )
    simulate.add_argument(
        "scenario", help="SCENARIO.json, or a scenario name to run its defaults"
    )
    simulate.add_argument(
        "--set", action="append", metavar="NAME=VALUE",
        help="override a config field by its dotted name (repeatable), e.g. rpm=20",
    )  # fmt: skip
    simulate.add_argument("-o", "--output", help="write the result JSON here")
    simulate.add_argument(
        "--json-progress",
        action="store_true",
        help="JSON-lines progress even on a terminal",
    )
    simulate.add_argument("--quiet", action="store_true", help="no progress output")
    simulate.set_defaults(func=_simulate)
    cal = sub.add_parser("calibrate", help="run a calibration campaign on this machine")
    cal.add_argument("campaign", help="CAMPAIGN.json (schema millcal.campaign/1)")
    cal.add_argument(
        "-o", "--output", required=True, help="write the calibrated set here"
    )
    cal.add_argument(
        "--state", help="state file of finished runs (default: OUTPUT.state.json)"
    )
    cal.add_argument(
        "--workers", type=int, help="parallel DEM runs (default: all cores)"
    )
    cal.add_argument("--quiet", action="store_true")
    _executor_flags(cal, "run the DEM runs in local processes or on a Dask cluster")
    cal.set_defaults(func=_calibrate)
    diag = sub.add_parser(
        "diagnose", help="find and name the physics a calibration leaves out"
    )
    diag.add_argument(
        "recordings", help="RECORDINGS.json (schema millcal.recordings/1)"
    )
    diag.add_argument(
        "--baseline", help="a calibrated set (millcal.calibrated/1) to start from"
    )
    diag.add_argument("-o", "--output", help="write the report JSON here")
    diag.add_argument("--html", help="write the report as an HTML page here")
    diag.add_argument(
        "--effects",
        help="comma-separated candidates to try (default: all that apply), from "
        "cohesion, wall_friction, size_distribution, air_drag, drive_losses, sensor_lag",
    )
    diag.add_argument(
        "--runs-per-dim", type=int, default=5,
        help="DEM runs per surrogate input in each baseline design (2-100)",
    )  # fmt: skip
    diag.add_argument(
        "--refine-rounds", type=int, default=2,
        help="rounds of DEM runs at the fitted parameters, added to the surrogates "
        "before the analysis is repeated: at the baseline fit and the leading refits "
        "when a mismatch is detected, at the baseline fit alone when none is (0-5); "
        "one more where the analysis after the last changes the verdict",
    )  # fmt: skip
    diag.add_argument(
        "--refine-edges", action="store_true",
        help="runs also at the ends of the leading candidates' intervals",
    )  # fmt: skip
    diag.add_argument("--seed", type=int, default=1)
    diag.add_argument(
        "--workers", type=int, help="parallel DEM runs (default: all cores)"
    )
    diag.add_argument(
        "--cache", default="var/dem-cache",
        help="folder of finished DEM runs, reused by later diagnoses",
    )  # fmt: skip
    diag.add_argument("--quiet", action="store_true")
    _executor_flags(diag, "run the DEM runs in local processes or on a Dask cluster")
    diag.set_defaults(func=_diagnose)
    worker = sub.add_parser("worker", help="run jobs from the service database")
    worker.add_argument(
        "--db",
        default="var/millcal.db",
        help="sqlite database (default var/millcal.db)",
    )
    worker.add_argument(
        "--lease", type=float, default=30.0, help="job lease [s], renewed by heartbeat"
    )
    worker.add_argument(
        "--idle-exit", type=float, help="stop after this many idle seconds"
    )
    _executor_flags(worker, "where the worker runs its simulations")
    worker.add_argument(
        "--stop-with-parent",
        action="store_true",
        help="stop (giving the job back) when the starting process is gone",
    )
    _limit_flags(worker)
    worker.set_defaults(func=_worker)
    serve = sub.add_parser("serve", help="run the API, the dashboard and local workers")
    serve.add_argument(
        "--db",
        default="var/millcal.db",
        help="sqlite database (default var/millcal.db)",
    )
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=int, default=8000)
    serve.add_argument(
        "--workers", type=int, help="local worker processes (default: one per core)"
    )
    serve.add_argument(
        "--no-reference",
        action="store_true",
        help="do not queue the reference campaign",
    )
    serve.add_argument(
        "--api-processes",
        type=int,
        default=1,
        help="API server processes sharing the port (default 1; up to one per core "
        "serves more clients at once)",
    )
    _executor_flags(serve, "where the workers run simulations")
    _limit_flags(serve)
    serve.set_defaults(func=_serve)
    args = parser.parse_args(argv)
    if args.command == "demo":
        if not 1 <= args.particles <= 200_000:
            parser.error(f"--particles must be in [1, 200000]; got {args.particles}")
        if not 0.0 <= args.rpm <= 120.0:
            parser.error(f"--rpm must be in [0, 120]; got {args.rpm}")
        if not 0.0 < args.seconds <= 3600.0:
            parser.error(f"--seconds must be in (0, 3600]; got {args.seconds}")
    if args.command == "serve" and not 1 <= args.api_processes <= 64:
        parser.error(f"--api-processes must be in [1, 64]; got {args.api_processes}")
    if (
        args.command == "calibrate"
        and args.workers is not None
        and not 1 <= args.workers <= 1024
    ):
        parser.error(f"--workers must be in [1, 1024]; got {args.workers}")
    if args.command == "diagnose":
        if args.workers is not None and not 1 <= args.workers <= 1024:
            parser.error(f"--workers must be in [1, 1024]; got {args.workers}")
        if not 2 <= args.runs_per_dim <= 100:
            parser.error(f"--runs-per-dim must be in [2, 100]; got {args.runs_per_dim}")
        if not 0 <= args.refine_rounds <= 5:
            parser.error(f"--refine-rounds must be in [0, 5]; got {args.refine_rounds}")
    if args.command == "serve":
        if not 1 <= args.port <= 65535:
            parser.error(f"--port must be in [1, 65535]; got {args.port}")
        if args.workers is not None and not 0 <= args.workers <= 256:
            parser.error(f"--workers must be in [0, 256]; got {args.workers}")
    if args.command == "worker" and not 1.0 <= args.lease <= 3600.0:
        parser.error(f"--lease must be in [1, 3600] seconds; got {args.lease}")
    if (
        args.command == "worker"
        and args.idle_exit is not None
        and not args.idle_exit > 0
    ):
        parser.error(f"--idle-exit must be > 0 seconds; got {args.idle_exit}")
    if args.command in ("serve", "worker"):
        try:
            _limits(args)
        except ConfigError as exc:
            parser.error(str(exc).replace("`max_steps`", "--max-steps")
                         .replace("`wall_time`", "--wall-time"))  # fmt: skip
    if getattr(args, "executor", "local") == "dask" and not args.scheduler:
        parser.error("--scheduler tcp://host:port is required with --executor dask")
    try:
        return int(args.func(args))
    except (ConfigError, SpaceError) as exc:
        parser.exit(2, f"millcal: error: {exc}\n")


if __name__ == "__main__":
    sys.exit(main())

"""Where DEM runs execute: local processes (default) or a Dask distributed cluster.

Both give the campaign loop the same interface (see ``campaign.Executor``): a
batch of ``(run key, scenario config, observables)`` jobs, and a ``done(index,
outputs)`` callback as each finishes. On Dask every run is one task named
after its run key (pure: a resubmitted run reuses a finished result).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .campaign import Executor, _simulate_one, local_executor


def dask_client(scheduler: str):
    """A ``distributed.Client`` on the scheduler at ``scheduler`` (``tcp://host:port``)."""
    from distributed import Client

    return Client(scheduler, timeout="30s")


def dask_executor(client) -> Executor:
    """Run each DEM job as one task on the Dask cluster behind ``client``."""
    from distributed import as_completed

    def execute(jobs, done: Callable[[int, dict], None]) -> None:
        futures = {
            client.submit(_simulate_one, cfg, obs, pure=False): k
            for k, (_, cfg, obs) in enumerate(jobs)
        }
        for f in as_completed(list(futures)):
            done(futures[f], f.result())

    return execute


def run_scenario_dict(payload: dict[str, Any]) -> dict[str, Any]:
    """One ``simulate`` job's scenario run, as a plain function for remote execution."""
    from dem_core.scenarios import load_config, run_scenario, to_dict

    return to_dict(
        run_scenario(load_config(payload["scenario"], payload.get("set", [])))
    )


def make_executor(kind: str, workers: int, scheduler: str | None = None) -> Executor:
    """``"local"`` (processes on this machine) or ``"dask"`` (needs ``scheduler``)."""
    if kind == "local":
        return local_executor(workers)
    if kind == "dask":
        if not scheduler:
            raise ValueError(
                "`--scheduler` (tcp://host:port) is required with `--executor dask`"
            )
        return dask_executor(dask_client(scheduler))
    raise ValueError(f"`--executor` must be 'local' or 'dask'; got {kind!r}")

"""The Dask executor against a real distributed.LocalCluster."""

import pytest

distributed = pytest.importorskip("distributed")

from service.campaign import load_campaign, run_campaign  # noqa: E402
from service.executors import dask_executor  # noqa: E402
from service.queue import JobQueue  # noqa: E402
from service.worker import Worker  # noqa: E402

CUP = {"scenario": "bulk_density", "cylinder_diameter": 0.016, "cylinder_height": 0.012,
       "pour_height": 0.0}  # fmt: skip


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None)  # fmt: skip
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def campaign(workers: int) -> dict:
    return {
        "schema": "millcal.campaign/1", "name": "dask-twin",
        "parameters": [{"name": "particle_density", "lower": 3000.0, "upper": 5000.0,
                        "fields": ["particle.material.density"]}],
        "tests": {"fill": {"scenario": CUP, "observables": {"bulk": "bulk_density"}}},
        "targets": [{"test": "fill", "observable": "bulk", "value": 2050.0, "sigma": 40.0}],
        "budget": 8, "seed": 2, "workers": workers,
    }  # fmt: skip


def test_a_campaign_on_dask_gives_the_same_answer_as_local_processes(client):
    c = load_campaign(campaign(2))
    on_dask = run_campaign(c, execute=dask_executor(client))
    local = run_campaign(c)
    assert on_dask["n_runs"] == local["n_runs"]
    assert on_dask["parameters"] == local["parameters"]
    assert [r["outputs"] for r in on_dask["provenance"]["runs"]] == [
        r["outputs"] for r in local["provenance"]["runs"]
    ]


def test_a_worker_sends_its_simulations_to_dask(client, tmp_path):
    db = tmp_path / "d.db"
    q = JobQueue(db)
    job, _ = q.submit("simulate", {"scenario": CUP})
    Worker(db, dask_client=client).run(max_jobs=1)
    done = q.get(job.id)
    assert done.state == "succeeded"
    assert done.result["bulk_density"] > 1000.0

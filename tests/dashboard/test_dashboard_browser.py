"""The dashboard in a real browser: headless Chromium (Debian's, driven by Playwright)
against the running app with seeded work. Every page loads without a script error, its
key numbers are those of the API, what the UI submits reaches the queue, and a
screenshot of each page is saved under tests/artifacts/."""

import json
import math
from pathlib import Path

import pytest

CHROMIUM = Path("/usr/bin/chromium")
if not CHROMIUM.exists():
    pytest.skip(
        "the browser tests need Debian's chromium at /usr/bin/chromium "
        "(`apt-get install chromium`; `make test` installs it when run as root)",
        allow_module_level=True,
    )
sync_api = pytest.importorskip(
    "playwright.sync_api", reason="the browser tests need `pip install playwright`"
)
expect = sync_api.expect

from dashboard_service import CAMPAIGN, RECORDING, TOKEN  # noqa: E402

from service.queue import JobQueue  # noqa: E402
from service.store import Transaction, dumps, now  # noqa: E402

ARTIFACTS = Path(__file__).resolve().parents[1] / "artifacts"
FINAL = ("succeeded", "failed", "cancelled")


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=["--no-sandbox"])
        yield b
        b.close()


@pytest.fixture
def page(browser, service):
    """A fresh tab (fresh sessionStorage) that fails the test on any script error."""
    ctx = browser.new_context(
        viewport={"width": 1400, "height": 900}, accept_downloads=True
    )
    tab = ctx.new_page()
    tab.set_default_timeout(20_000)
    errors = []
    tab.on("pageerror", lambda e: errors.append(f"page error: {e}"))

    def console(m) -> None:
        if m.type == "error" and not expected(m.text):
            errors.append(m.text)

    tab.on("console", console)
    tab.open = lambda route: tab.goto(f"{service.url}/#{route}")
    yield tab
    ctx.close()
    assert not errors, errors


def expected(text: str) -> bool:
    """A refused request the test makes on purpose (401 without the token, 422)."""
    return text.startswith(
        "Failed to load resource: the server responded with a status of 4"
    )


def shoot(tab, name: str) -> None:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    tab.screenshot(path=str(ARTIFACTS / f"dashboard-{name}.png"), full_page=True)


def value(locator) -> float:
    """The exact number a cell shows (its data-value)."""
    return float(locator.get_attribute("data-value"))


def finished(service, path: str, timeout: float = 400.0) -> dict:
    """Wait for a job to succeed; the first job of a fresh checkout also waits for
    Numba to compile the engine (minutes on a 2-core machine)."""
    got = service.wait(path, lambda x: x["state"] in FINAL, timeout)
    assert got["state"] == "succeeded", got
    return got


def test_the_jobs_page_filters_and_shows_a_mill_run(page, service):
    mill = service.seed["mill"]
    finished(service, f"/jobs/{mill}")
    result = service.api.get(f"/jobs/{mill}/result").json()
    page.open("/jobs")
    expect(page.locator(f"#jobs tr[data-id='{mill}']")).to_be_visible()
    page.select_option("#filter-kind", "simulate")
    page.select_option("#filter-state", "succeeded")
    expect(page).to_have_url(f"{service.url}/#/jobs?state=succeeded&kind=simulate")
    # the campaign's runs keep finishing: the rows shown are a part of the API's list
    rows = page.locator("#jobs tbody tr")
    expect(rows.locator("td:nth-child(3)").first).to_have_text("succeeded")
    expect(page.locator(f"#jobs tr[data-id='{mill}']")).to_be_visible()
    shown = {int(r.get_attribute("data-id")): r for r in rows.all()}
    listed = service.api.get(
        "/jobs", params={"state": "succeeded", "kind": "simulate"}
    ).json()
    assert set(shown) <= {j["id"] for j in listed["items"]}
    for row in shown.values():
        cells = row.locator("td").all_inner_texts()
        assert (cells[1], cells[2]) == ("simulate", "succeeded")
    shoot(page, "jobs")
    page.click(f"#jobs a[href='#/jobs/{mill}']")
    expect(page.locator("h2")).to_have_text(f"Job {mill}: simulate")
    assert value(page.locator("#result-power")) == result["power_w"]
    assert float(page.locator("#result-power").inner_text()) == pytest.approx(
        result["power_w"], rel=1e-3
    )
    power = page.locator(".power-figure svg")
    expect(power).to_have_attribute("aria-label", "mill power time series")
    assert power.locator("circle").count() == len(result["power_t"])
    spectra = page.locator(".impact-figure svg")
    for label, s in result["impacts"].items():
        expect(spectra).to_contain_text(f"{label} ({s['count']})")
    expect(page.locator("#impacts tbody tr")).to_have_count(len(result["impacts"]))
    events = service.api.get(f"/jobs/{mill}/events").json()
    expect(page.locator("#events tbody tr")).to_have_count(len(events))
    expect(page.locator("#cancel-job")).to_be_hidden()
    shoot(page, "job-mill")


def test_a_drum_run_shows_the_free_surface_and_the_angle(page, service):
    drum = service.seed["drum"]
    finished(service, f"/jobs/{drum}")
    result = service.api.get(f"/jobs/{drum}/result").json()
    page.open(f"/jobs/{drum}")
    picture = page.locator("svg.drum")
    expect(picture).to_be_visible()
    # a column without a surface is stored as "nan"
    surface = [z for z in result["surface_z"] if isinstance(z, float)]
    assert picture.locator("circle[fill]").count() == len(surface) + 1  # + the drum
    # every particle of the last frame is drawn
    assert picture.locator("g.particles circle").count() == len(result["bed_x"])
    assert len(result["bed_x"]) == result["n_particles"]
    assert value(page.locator("#result-angle")) == result["angle_of_repose_deg"]
    angle = f"{result['angle_of_repose_deg']:.3g}°"
    expect(picture.locator("text.angle")).to_contain_text(angle)
    expect(picture.locator("line.fit")).to_have_count(1)
    shoot(page, "job-drum")


def test_a_campaign_shows_live_progress_then_its_calibration(page, service):
    cid = service.seed["campaign"]
    page.open(f"/campaigns/{cid}")
    expect(page.locator("h2").first).to_have_text(f"Campaign {CAMPAIGN['name']}")
    expect(page.locator("#campaign-counts")).to_be_visible()
    if service.api.get(f"/campaigns/{cid}").json()["state"] != "succeeded":
        shoot(page, "campaign-running")
    # the page follows the campaign by itself until it is calibrated
    expect(page.locator("#campaign-progress .state")).to_have_text(
        "succeeded", timeout=150_000
    )
    c = service.api.get(f"/campaigns/{cid}").json()
    runs = service.api.get(f"/campaigns/{cid}/runs").json()
    expect(page.locator("#campaign-counts [data-state='succeeded']")).to_have_text(
        str(runs["counts"]["succeeded"])
    )
    set_id = max(c["parameter_set_ids"])
    doc = service.api.get(f"/parameter-sets/{set_id}").json()["document"]
    loo = service.api.get(f"/parameter-sets/{set_id}/surrogates").json()["observables"]
    parity = page.locator(".parity-plot")
    expect(parity).to_have_count(len(loo), timeout=60_000)
    for obs, m in loo.items():
        fig = page.locator(f".parity-plot[data-observable='{obs}']")
        assert value(fig.locator("figcaption .num").first) == m["q2"]
        assert fig.locator("g.pt").count() == len(m["points"])
    q2 = {
        r.locator("td").first.inner_text(): r
        for r in page.locator("#q2-table tbody tr").all()
    }
    for obs, q in doc["provenance"]["surrogate_quality"].items():
        assert value(q2[obs].locator(".num").first) == q["q2"]
    surface = page.locator(".surface svg")
    expect(surface).to_be_visible(timeout=60_000)
    assert surface.locator("rect.cell").count() == 30 * 30
    expect(page.locator(".surface")).to_have_attribute("data-observable", "fill:bulk")
    pairs = page.locator(".pairs svg")
    expect(pairs).to_be_visible(timeout=60_000)
    expect(page.locator(".pairs figcaption")).to_contain_text(
        "reproduces the stored best set"
    )
    n = len(doc["parameters"])
    assert pairs.locator("text.corr").count() == n * (n - 1) // 2
    sobol = sum(len(v) for v in doc["sensitivity"].values())
    expect(page.locator("figure.sobol")).to_have_count(sobol)
    sets = {tuple(sorted(r["params"].items())) for r in doc["provenance"]["runs"]}
    design = page.locator("section.design svg g.pt")
    expect(design).to_have_count(len(sets) + 1)  # + the best set
    # another pair of axes redraws the response surface
    page.select_option(".surface-section .sx", "particle_density")
    expect(page.locator(".surface figcaption")).to_contain_text("sliding_friction =")
    shoot(page, "campaign")


def test_the_calibrated_sets_match_the_api_and_download(page, service):
    cid = service.seed["campaign"]
    finished(service, f"/campaigns/{cid}")
    item = service.api.get("/parameter-sets").json()["items"][0]
    page.open("/sets")
    row = page.locator(f"#sets tr[data-id='{item['id']}']")
    expect(row).to_contain_text(f"{item['name']} v{item['version']}")
    nums = [value(x) for x in row.locator(".num").all()]
    expected = []
    for name, v in item["parameters"].items():
        expected += [v, *item["intervals"][name]]
    for t in item["targets"]:
        expected += [t["value"], t["sigma"]]
    assert nums == expected
    expect(row).to_contain_text("verified" if item["passed"] else "not verified")
    shoot(page, "sets")
    row.locator("a").first.click()
    expect(page.locator("#set-parameters tbody tr")).to_have_count(
        len(item["parameters"])
    )
    with page.expect_download() as d:
        page.click("#dl-json")
    exported = service.api.get(f"/parameter-sets/{item['id']}/export").json()
    assert json.loads(Path(d.value.path()).read_text()) == exported
    with page.expect_download() as d:
        page.click("#dl-liggghts")
    table = service.api.get(
        f"/parameter-sets/{item['id']}/export", params={"format": "liggghts"}
    ).text
    assert Path(d.value.path()).read_text() == table
    assert d.value.suggested_filename == f"{item['name']}-v{item['version']}.liggghts"
    expect(page.locator(".parity-plot").first).to_be_visible(timeout=60_000)
    shoot(page, "set")


def test_a_diagnosis_shows_its_report(page, service):
    did = service.seed["diagnosis"]
    finished(service, f"/diagnoses/{did}", timeout=240.0)
    d = service.api.get(f"/diagnoses/{did}").json()
    rep = d["report"]
    page.open("/diagnoses")
    expect(page.locator(f"#diagnoses tr[data-id='{did}'] .verdict-cell")).to_have_text(
        d["verdict"]
    )
    page.click(f"#diagnoses a[href='#/diagnoses/{did}']")
    expect(page.locator("#verdict")).to_contain_text(
        f"Verdict: {rep['verdict']['effect']}"
    )
    cells = page.locator("#zmap-before td.zcell")
    expect(cells).to_have_count(len(rep["baseline"]["residuals"]))
    shown = [float(c.get_attribute("data-z")) for c in cells.all()]
    want = [r["z"] if r["n"] == 1 else r["z_rms"] for r in rep["baseline"]["residuals"]]
    assert shown == want
    # after: the named effect's refit, else the leading candidate's
    lead = max(rep["candidates"], key=lambda c: c["probability"])
    after = rep["after"]["residuals"] if rep["after"] else lead["residuals"]
    shown = [
        float(c.get_attribute("data-z"))
        for c in page.locator("#zmap-after td.zcell").all()
    ]
    assert shown == [r["z"] if r["n"] == 1 else r["z_rms"] for r in after]
    expect(page.locator("#zmap-after caption")).to_contain_text(
        rep["after"]["effect"]
        if rep["after"]
        else f"{lead['effect']} (leading candidate"
    )
    drift = [r for r in rep["located"]["drift"] if r["group"] != "all"]
    expect(page.locator("figure.drift")).to_have_count(
        len(rep["baseline"]["parameter_names"]) if drift else 0
    )
    expect(page.locator("#candidates tbody tr")).to_have_count(len(rep["candidates"]))
    expect(page.locator("#candidates tbody tr").first).to_have_attribute(
        "data-effect", lead["effect"]
    )
    expect(page.locator("#reach tbody tr")).to_have_count(len(rep["reach"]))
    expect(page.locator("#blind-spots li")).to_have_count(
        len(rep["verdict"]["blind_spots"])
    )
    points = rep["readability"]["points"]  # and a row of each fit's deviance
    expect(page.locator("#readability tbody tr")).to_have_count(
        len(points) + 1 if points else 0
    )
    rounds = rep["refinement"]["rounds"]
    if rounds:
        expect(page.locator("#refinement li")).to_have_count(len(rounds))
    else:
        expect(page.locator("#refinement")).to_contain_text("No runs at the fits")
    grown = [k for k, v in (rep["refinement"].get("interval_inflation") or {}).items()
             if v > 1]  # fmt: skip
    expect(page.locator("#interval-inflation")).to_have_count(1 if grown else 0)
    corrected = page.locator("#corrected-parameters tbody tr")
    if rep["after"]:
        name = rep["after"]["effect"]
        named = next(c for c in rep["candidates"] if c["effect"] == name)
        expect(corrected).to_have_count(len(named["corrected_baseline"]))
        expect(page.locator("#corrected-parameters .undetermined")).to_have_count(
            len(rep["verdict"]["undetermined"])
        )
    else:
        expect(corrected).to_have_count(0)
    experiments = {r["experiment"] for r in rep["baseline"]["residuals"]}
    expect(page.locator("figure.fit")).to_have_count(len(experiments))
    crosses = page.locator("figure.fit g.pt path")  # the refit's predictions
    expect(crosses).to_have_count(len(after))
    href = page.locator("#report-link").get_attribute("href")
    html = page.request.get(service.url + href)
    assert html.ok
    assert "Verdict" in html.text()
    # with a token (reads may need one) the report is fetched with it and opened
    page.fill("#token", TOKEN)
    page.click("#token-form button[type=submit]")
    with page.expect_popup() as popup:
        page.click("#report-link")
    expect(popup.value.locator("h1")).to_have_text(f"Diagnosis of {rep['recording']}")
    shoot(page, "diagnosis")


def test_actions_need_the_token_and_reach_the_queue(page, service):
    finished(service, f"/campaigns/{service.seed['campaign']}")  # the workers are done
    page.open("/actions")
    sim = page.locator("#form-simulate")
    sim.get_by_role("button", name="Submit simulation").click()
    expect(sim.locator(".msg.error")).to_contain_text("Bearer")
    page.fill("#token", TOKEN)
    page.click("#token-form button[type=submit]")
    expect(page.locator("#token-state")).to_have_text("token set for this tab")
    assert page.evaluate("sessionStorage.getItem('millcal-token')") == TOKEN
    # a simulation: queued, listed, cancelled from its page
    page.fill("#sim-set", "disk_rpm=250")
    sim.get_by_role("button", name="Submit simulation").click()
    link = sim.locator(".msg.ok a")
    expect(link).to_be_visible()
    job_id = int(link.inner_text().split()[-1])
    newest = service.api.get("/jobs", params={"limit": 1}).json()["items"][0]
    assert (newest["id"], newest["kind"], newest["state"]) == (
        job_id,
        "simulate",
        "queued",
    )
    page.open("/jobs?state=queued")
    expect(page.locator(f"#jobs tr[data-id='{job_id}']")).to_be_visible()
    page.click(f"#jobs a[href='#/jobs/{job_id}']")
    page.click("#cancel-job")
    expect(page.locator("#job-status .state")).to_have_text("cancelled")
    assert service.api.get(f"/jobs/{job_id}").json()["state"] == "cancelled"
    # recordings: uploaded from the text area and listed
    page.open("/actions")
    page.fill("#recording-body", json.dumps({**RECORDING, "name": "pour, second lab"}))
    page.click("#form-recording button[type=submit]")
    expect(page.locator("#form-recording .msg.ok")).to_contain_text(
        "stored as recording"
    )
    expect(page.locator("#recording-table")).to_contain_text("pour, second lab")
    recs = service.api.get("/recordings").json()
    assert recs["items"][0]["name"] == "pour, second lab"
    # a campaign: a bad one is refused with the field named, a good one starts
    camp = page.locator("#form-campaign")
    page.fill("#campaign-body", json.dumps({**CAMPAIGN, "budget": 0}))
    camp.get_by_role("button", name="Start campaign").click()
    expect(camp.locator(".msg.error")).to_contain_text("`budget`")
    page.fill("#campaign-body", json.dumps({**CAMPAIGN, "name": "cup-p7 again"}))
    camp.get_by_role("button", name="Start campaign").click()
    expect(camp.locator(".msg.ok a")).to_be_visible()
    cid = int(camp.locator(".msg.ok a").inner_text().split()[-1])
    assert service.api.get(f"/campaigns/{cid}").json()["name"] == "cup-p7 again"
    # a diagnosis of the new recording, with one effect ticked
    diag = page.locator("#form-diagnosis")
    page.select_option("#diag-recording", str(recs["items"][0]["id"]))
    diag.get_by_label("dry cohesion (SJKR)").check()
    page.fill("#diag-runs", "2")
    diag.get_by_role("button", name="Start diagnosis").click()
    expect(diag.locator(".msg.ok a")).to_be_visible()
    did = int(diag.locator(".msg.ok a").inner_text().split()[-1])
    d = service.api.get(f"/diagnoses/{did}").json()
    assert d["options"] == {"effects": ["cohesion"], "runs_per_dim": 2, "seed": 1,
                            "refine_rounds": 2, "refine_edges": False}  # fmt: skip
    assert d["recording_id"] == recs["items"][0]["id"]
    shoot(page, "actions")
    # both are cancelled from their pages
    camp.locator(".msg.ok a").click()
    page.click("#cancel-campaign")
    expect(page.locator("#cancel-msg")).to_contain_text("cancelled")
    page.open(f"/diagnoses/{did}")
    page.click("#cancel-diagnosis")
    expect(page.locator("#cancel-msg")).to_contain_text("cancelled")
    assert service.api.get(f"/diagnoses/{did}").json()["state"] == "cancelled"


def test_the_overview_matches_the_metrics_and_works_from_the_keyboard(page, service):
    finished(service, f"/diagnoses/{service.seed['diagnosis']}", timeout=240.0)
    m = service.api.get("/metrics").json()
    page.open("/")
    cards = {
        "queued": m["queue_depth"],
        "running": m["running"],
        "succeeded": m["jobs"]["succeeded"],
        "failed": m["jobs"]["failed"],
    }
    for name, n in cards.items():
        expect(page.locator(f"#metrics [data-metric='{name}'] b")).to_have_text(str(n))
    shoot(page, "overview")
    # keyboard: the skip link first, then the sections; Enter follows a link
    page.keyboard.press("Tab")
    assert page.evaluate("document.activeElement.className") == "skip"
    for _ in range(2):  # the title link, then the sections
        page.keyboard.press("Tab")
    assert page.evaluate("document.activeElement.textContent") == "Overview"
    outline = page.evaluate("getComputedStyle(document.activeElement).outlineStyle")
    assert outline != "none"
    page.keyboard.press("Tab")
    page.keyboard.press("Enter")
    expect(page).to_have_url(f"{service.url}/#/sets")
    expect(page.locator("nav a[aria-current='page']")).to_have_text("Calibrated sets")
    # every control of the action forms has a label
    page.open("/actions")
    expect(page.locator("#form-diagnosis")).to_be_visible()
    unlabelled = page.evaluate(
        "[...document.querySelectorAll('main input, main select, main textarea')]"
        ".filter((e) => !(e.labels && e.labels.length)).map((e) => e.id || e.name)"
    )
    assert unlabelled == []
    assert math.isfinite(m["throughput_jobs_per_min"])


def test_a_failed_campaign_says_so_with_its_reason_and_promises_no_set(page, service):
    q = JobQueue(service.db)
    t = now()
    reason = "lease expired 3 times (worker lost)"
    with Transaction(q.con):  # failed already: no worker can claim it
        job = q.con.execute(
            "INSERT INTO jobs (kind, state, payload, error, created, started, finished,"
            " updated) VALUES ('campaign', 'failed', ?, ?, ?, ?, ?, ?)",
            (dumps({"campaign": CAMPAIGN}), reason, t, t, t, t),
        ).lastrowid
        cid = q.con.execute(
            "INSERT INTO campaigns (name, body, job_id, created) VALUES (?, ?, ?, ?)",
            ("failed-one", dumps(CAMPAIGN), job, t),
        ).lastrowid
    got = service.api.get(f"/campaigns/{cid}").json()
    assert (got["state"], got["error"], got["parameter_set_ids"]) == (
        "failed",
        reason,
        [],
    )
    page.open(f"/campaigns/{cid}")
    outcome = page.locator("#campaign-outcome")
    expect(outcome).to_have_text(
        "The campaign failed after 0 DEM runs done; it has no calibrated set. "
        "Its runs are kept."
    )
    expect(page.locator("#campaign-progress")).to_contain_text(reason)
    expect(page.locator("#campaign-progress")).not_to_contain_text("set is below")
    expect(page.locator("#campaign-progress")).not_to_contain_text("Running now")

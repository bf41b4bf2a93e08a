// Actions that write (they need the API token): run a simulation, start a campaign,
// upload recordings, start a diagnosis. Cancelling is on each job, campaign and diagnosis.
import { date, esc, get, message, post, table } from "../api.js";

const SIMULATION = JSON.stringify({ scenario: "planetary_mill", warmup_revolutions: 0.1, measure_revolutions: 0.2 }, null, 1);

/** Read a chosen file into a text area. */
function fileInto(input, area) {
  input.onchange = async () => {
    const f = input.files && input.files[0];
    if (f) area.value = await f.text();
  };
}

/** Parse JSON typed by the user; the error says where it is wrong. */
function parse(text, what) {
  try {
    return JSON.parse(text);
  } catch (e) {
    throw new Error(`the ${what} is not valid JSON: ${e.message}`);
  }
}

/** Run `send` on submit and show what happened in the form's live region. */
function onSubmit(form, send) {
  const out = form.querySelector(".result");
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    const button = form.querySelector("button[type=submit]");
    button.disabled = true;
    out.innerHTML = message("sending…");
    try {
      out.innerHTML = await send();
    } catch (err) {
      out.innerHTML = message(err.message, "error");
    } finally {
      button.disabled = false;
    }
  });
}

export async function page(ctx) {
  const [recs, sets, effects] = await Promise.all([get("/recordings?limit=200"), get("/parameter-sets?limit=200"), get("/effects")]);
  ctx.root.innerHTML = `<h2>Actions</h2>
    <p class="lead">These write to the service: enter the API token at the top of the page first (it stays in this tab only).
      Cancel buttons are on each job, campaign and diagnosis page.</p>
    <div class="forms">
    <section aria-labelledby="h-sim"><h3 id="h-sim">Run a simulation</h3>
      <form id="form-simulate">
        <label for="sim-scenario">Scenario config (JSON; see <code>millcal simulate</code>)</label>
        <textarea id="sim-scenario" rows="6" spellcheck="false">${esc(SIMULATION)}</textarea>
        <label for="sim-set">Overrides, one NAME=VALUE a line</label>
        <textarea id="sim-set" rows="2" spellcheck="false" placeholder="disk_rpm=300"></textarea>
        <button type="submit">Submit simulation</button><div class="result" aria-live="polite"></div>
      </form></section>
    <section aria-labelledby="h-camp"><h3 id="h-camp">Start a campaign</h3>
      <form id="form-campaign">
        <label for="campaign-file">Campaign file</label><input id="campaign-file" type="file" accept=".json,application/json">
        <label for="campaign-body">Campaign (<code>millcal.campaign/1</code> JSON)</label>
        <textarea id="campaign-body" rows="8" spellcheck="false" placeholder='{"schema": "millcal.campaign/1", "parameters": [...], "tests": {...}, "targets": [...], "budget": 40}'></textarea>
        <label for="campaign-key">Idempotency key (optional: the same key again returns the first campaign)</label><input id="campaign-key" type="text">
        <button type="submit">Start campaign</button><div class="result" aria-live="polite"></div>
      </form></section>
    <section aria-labelledby="h-rec"><h3 id="h-rec">Upload recordings</h3>
      <form id="form-recording">
        <label for="recording-file">Recordings file</label><input id="recording-file" type="file" accept=".json,application/json">
        <label for="recording-body">Recordings (<code>millcal.recordings/1</code> JSON)</label>
        <textarea id="recording-body" rows="8" spellcheck="false" placeholder='{"schema": "millcal.recordings/1", "name": "...", "parameters": [...], "experiments": [...]}'></textarea>
        <button type="submit">Upload recordings</button><div class="result" aria-live="polite"></div>
      </form></section>
    <section aria-labelledby="h-diag"><h3 id="h-diag">Start a diagnosis</h3>
      <form id="form-diagnosis">
        <label for="diag-recording">Recording</label>
        <select id="diag-recording" required>${recs.items.map((r) => `<option value="${r.id}">${esc(r.name)} (${r.id}: ${esc(r.experiments.join(", "))})</option>`).join("")}</select>
        <label for="diag-set">Baseline calibrated set (optional)</label>
        <select id="diag-set"><option value="">none</option>${sets.items.map((s) => `<option value="${s.id}">${esc(s.name)} v${s.version}</option>`).join("")}</select>
        <fieldset><legend>Candidate effects (none ticked: every one that acts on the recording)</legend>
          ${effects.map((e) => `<label class="check"><input type="checkbox" name="effect" value="${esc(e.name)}"> ${esc(e.title)} <small>(${esc(e.kinds.join(", "))})</small></label>`).join("")}
        </fieldset>
        <div class="inline"><label for="diag-runs">DEM runs per input</label><input id="diag-runs" type="number" min="2" max="100" value="5">
          <label for="diag-seed">Seed</label><input id="diag-seed" type="number" min="0" value="1"></div>
        <button type="submit">Start diagnosis</button><div class="result" aria-live="polite"></div>
      </form></section>
    </div>
    <h3>Stored recordings</h3><div id="recordings">${recordingTable(recs.items)}</div>`;

  onSubmit(document.getElementById("form-simulate"), async () => {
    const scenario = parse(document.getElementById("sim-scenario").value, "scenario");
    const set = document.getElementById("sim-set").value.split("\n").map((s) => s.trim()).filter(Boolean);
    const r = await post("/jobs", { scenario, set });
    return message(`${r.created ? "queued" : "already queued"}: `, "ok", `<a href="#/jobs/${r.id}">job ${r.id}</a>`);
  });
  fileInto(document.getElementById("campaign-file"), document.getElementById("campaign-body"));
  onSubmit(document.getElementById("form-campaign"), async () => {
    const body = parse(document.getElementById("campaign-body").value, "campaign");
    const key = document.getElementById("campaign-key").value.trim();
    const r = await post("/campaigns", body, key ? { "Idempotency-Key": key } : {});
    return message(`${r.created ? "started" : "already started"}: `, "ok", `<a href="#/campaigns/${r.id}">campaign ${r.id}</a>`);
  });
  fileInto(document.getElementById("recording-file"), document.getElementById("recording-body"));
  onSubmit(document.getElementById("form-recording"), async () => {
    const body = parse(document.getElementById("recording-body").value, "recording");
    const r = await post("/recordings", body);
    const fresh = await get("/recordings?limit=200");
    document.getElementById("recordings").innerHTML = recordingTable(fresh.items);
    document.getElementById("diag-recording").innerHTML = fresh.items.map((x) => `<option value="${x.id}" ${x.id === r.id ? "selected" : ""}>${esc(x.name)} (${x.id}: ${esc(x.experiments.join(", "))})</option>`).join("");
    return message(`stored as recording ${r.id}`, "ok");
  });
  onSubmit(document.getElementById("form-diagnosis"), async () => {
    const rid = Number(document.getElementById("diag-recording").value);
    if (!rid) throw new Error("upload a recording first");
    const effects = [...document.querySelectorAll("#form-diagnosis input[name=effect]:checked")].map((c) => c.value);
    const setId = document.getElementById("diag-set").value;
    const body = { recording_id: rid, runs_per_dim: Number(document.getElementById("diag-runs").value), seed: Number(document.getElementById("diag-seed").value) };
    if (setId) body.parameter_set_id = Number(setId);
    if (effects.length) body.effects = effects;
    const r = await post("/diagnoses", body);
    return message(`${r.created ? "started" : "already started"}: `, "ok", `<a href="#/diagnoses/${r.id}">diagnosis ${r.id}</a>`);
  });
  return null;
}

function recordingTable(items) {
  return table(["recording", "name", "experiments", "uploaded"], items.map((r) => `<tr data-id="${r.id}"><td>${r.id}</td><td>${esc(r.name)}</td>
    <td>${esc(r.experiments.join(", "))}</td><td>${date(r.created)}</td></tr>`), { id: "recording-table", empty: "no recording yet" });
}

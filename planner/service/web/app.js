// The planner's web page: submit a mission, watch the jobs, open a report.
// Plain JavaScript, no build step; every API call sends the bearer token typed above.
"use strict";

const $ = (id) => document.getElementById(id);
const tokenBox = $("token");
tokenBox.value = sessionStorage.getItem("planner-token") || "";
tokenBox.addEventListener("change", () => {
  sessionStorage.setItem("planner-token", tokenBox.value.trim());
  refresh();
});

function headers(extra) {
  const h = Object.assign({}, extra || {});
  const t = tokenBox.value.trim();
  if (t) h["Authorization"] = "Bearer " + t;
  return h;
}

async function api(path, options) {
  const opts = Object.assign({}, options || {});
  opts.headers = headers(opts.headers);
  const r = await fetch(path, opts);
  const type = r.headers.get("content-type") || "";
  const body = type.includes("json") ? await r.json() : await r.text();
  if (!r.ok) {
    const msg = body && body.error ? body.error : (r.status + " " + r.statusText);
    throw new Error(msg);
  }
  return body;
}

function say(text, isError) {
  const m = $("message");
  m.textContent = text;
  m.className = isError ? "error" : "";
}

$("file").addEventListener("change", async (ev) => {
  const f = ev.target.files[0];
  if (f) $("mission").value = await f.text();
});

function missionBody() {
  const text = $("mission").value;
  const json = text.trim().startsWith("{");
  return { body: text, headers: { "Content-Type": json ? "application/json" : "application/x-yaml" } };
}

$("submit").addEventListener("click", async () => {
  say("submitting…");
  try {
    const reuse = $("reuse").checked ? "true" : "false";
    const job = await api("/v1/missions?reuse=" + reuse, Object.assign({ method: "POST" }, missionBody()));
    say((job.reused ? "answered from job " : "accepted as job ") + job.id.slice(0, 8) + " (" + job.state + ")");
    refresh();
  } catch (e) {
    say(e.message, true);
  }
});

$("check").addEventListener("click", async () => {
  say("checking…");
  try {
    const c = await api("/v1/check", Object.assign({ method: "POST" }, missionBody()));
    const warn = c.points_without_stop.length ? "; no vehicle stop for " + c.points_without_stop.join(", ") : "";
    say((c.valid ? "valid " : "NOT valid: ") + c.mode + " mission '" + c.name + "', " + c.points +
        " points, arm " + c.arm + ", vehicle " + c.vehicle + warn, !c.valid);
  } catch (e) {
    say(e.message, true);
  }
});

function cell(tr, text, cls) {
  const td = document.createElement("td");
  if (text instanceof Node) td.appendChild(text); else td.textContent = text;
  if (cls) td.className = cls;
  tr.appendChild(td);
  return td;
}

function button(label, onClick, cls) {
  const b = document.createElement("button");
  b.type = "button";
  b.textContent = label;
  b.className = cls || "link";
  b.addEventListener("click", onClick);
  return b;
}

async function openFile(job, name, type) {
  const r = await fetch("/v1/jobs/" + job.id + "/" + name, { headers: headers() });
  if (!r.ok) { say("cannot open " + name + ": " + r.status, true); return null; }
  return new Blob([await r.arrayBuffer()], { type: type });
}

async function openReport(job) {
  const blob = await openFile(job, "report.html", "text/html");
  if (!blob) return;
  const frame = $("report");
  if (frame.dataset.url) URL.revokeObjectURL(frame.dataset.url);
  const url = URL.createObjectURL(blob);
  frame.dataset.url = url;
  frame.dataset.job = job.id;
  frame.dataset.loaded = "";
  frame.onload = () => { frame.dataset.loaded = job.id; };
  frame.src = url;
  $("report-title").textContent = job.name + " (job " + job.id.slice(0, 8) + ", " + Math.round(blob.size / 1024) + " kB)";
  $("report-box").hidden = false;
  $("report-box").scrollIntoView();
}

async function download(job, name, type) {
  const blob = await openFile(job, name, type);
  if (!blob) return;
  const a = document.createElement("a");
  a.href = URL.createObjectURL(blob);
  a.download = job.id.slice(0, 8) + "-" + name;
  a.click();
  setTimeout(() => URL.revokeObjectURL(a.href), 10000);
}

function render(jobs) {
  const tbody = $("jobs").querySelector("tbody");
  tbody.textContent = "";
  for (const j of jobs) {
    const tr = document.createElement("tr");
    tr.dataset.id = j.id;
    tr.dataset.state = j.state;
    cell(tr, j.id.slice(0, 8)).title = j.id;
    cell(tr, j.name || "(unnamed)");
    cell(tr, j.state + (j.attempts > 1 ? " (attempt " + j.attempts + ")" : ""), "state-" + j.state);
    const p = document.createElement("progress");
    p.max = 1; p.value = j.progress;
    const prog = cell(tr, p);
    prog.appendChild(document.createTextNode(" " + Math.round(100 * j.progress) + " % " + (j.stage || "")));
    const res = cell(tr, "");
    if (j.state === "done") {
      res.appendChild(document.createTextNode(j.feasible ? (j.verified ? "feasible, verified; " : "feasible, not verified; ") : "NOT feasible; "));
      if (j.total_duration_s != null) res.appendChild(document.createTextNode(Math.round(j.total_duration_s) + " s "));
      res.appendChild(button("report", () => openReport(j)));
      res.appendChild(button("plan.json", () => download(j, "plan.json", "application/json")));
      res.appendChild(button("geojson", () => download(j, "plan.geojson", "application/geo+json")));
      if (j.binding_constraint) {
        const b = document.createElement("div");
        b.className = "hint";
        b.textContent = "binding: " + j.binding_constraint;
        res.appendChild(b);
      }
    } else if (j.error) {
      const e = document.createElement("div");
      e.className = "err";
      e.textContent = j.error;
      res.appendChild(e);
    }
    const act = cell(tr, "");
    if (j.state === "queued" || j.state === "running") {
      act.appendChild(button("cancel", async () => {
        try { await api("/v1/jobs/" + j.id, { method: "DELETE" }); } catch (e) { say(e.message, true); }
        refresh();
      }, "secondary"));
    }
    tbody.appendChild(tr);
  }
}

let busy = false;
async function refresh() {
  if (busy) return;
  busy = true;
  try {
    const data = await api("/v1/jobs?limit=50");
    render(data.jobs);
    $("refreshed").textContent = "updated " + new Date().toLocaleTimeString();
  } catch (e) {
    $("refreshed").textContent = "cannot list jobs: " + e.message;
  } finally {
    busy = false;
  }
}

refresh();
setInterval(refresh, 1000);

// Live progress of a study page from its server-sent events (instead of reloading the page):
// status, progress bar, counts and ETA as they change; the plots again when a case finishes;
// one reload when the study has finished (the "end" event), for its final table.
"use strict";
(function () {
  const me = document.currentScript;
  let version = me.dataset.version;
  const es = new EventSource(me.dataset.events);
  const $ = id => document.getElementById(id);

  function show(d) {
    if (d.status === "deleted") return;
    const status = $("study-status");
    status.textContent = d.status;
    status.className = "status " + d.status;
    const pct = (100 * d.progress).toFixed(1);
    $("progress-bar").style.width = pct + "%";
    $("progress-pct").textContent = pct + " %";
    $("counts").textContent = Object.entries(d.counts).filter(([, n]) => n).map(([k, n]) => `${n} ${k}`).join(", ");
    $("eta").textContent = d.eta_s == null ? "" : ` · about ${Math.round(d.eta_s)} s left`;
    if (String(d.finished) !== version) {
      version = String(d.finished);
      const img = $("curves");
      if (img) img.src = img.src.replace(/v=\d+/, "v=" + version);
      for (const c of document.querySelectorAll(".metric-plots[data-src]")) window.gelsweepPlots.studyMetrics(c);
    }
  }

  es.onmessage = e => show(JSON.parse(e.data));
  es.addEventListener("end", e => {
    es.close();  // else EventSource reconnects
    const d = JSON.parse(e.data);
    if (d.status === "deleted") location.href = "/";
    else location.reload();
  });
})();

// Metric-against-parameter plots with plotly.js (served from the plotly package): per line, the
// mean over seeds, a band of mean ± one standard deviation, and every seed as a dot.
"use strict";
(function () {
  const COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
                  "#bcbd22", "#17becf"];

  function rgba(hex, a) {
    const n = parseInt(hex.slice(1), 16);
    return `rgba(${n >> 16},${(n >> 8) & 255},${n & 255},${a})`;
  }

  // traces of one line: upper edge, lower edge filled to it (the band), mean, seeds
  function lineTraces(line, name, color) {
    const up = line.mean.map((m, i) => m + line.sd[i]);
    const down = line.mean.map((m, i) => m - line.sd[i]);
    const group = name;
    return [
      {x: line.x, y: up, mode: "lines", line: {width: 0, color}, hoverinfo: "skip", showlegend: false,
       legendgroup: group, name: name + " +1 sd"},
      {x: line.x, y: down, mode: "lines", line: {width: 0, color}, fill: "tonexty", fillcolor: rgba(color, 0.2),
       hoverinfo: "skip", showlegend: false, legendgroup: group, name: name + " band", meta: "band"},
      {x: line.x, y: line.mean, mode: "lines+markers", line: {color, width: 2}, marker: {size: 6}, name,
       legendgroup: group, customdata: line.x.map((_, i) => [line.sd[i], line.n[i], line.lo[i], line.hi[i]]),
       hovertemplate: "%{x:.4g}: mean %{y:.4g}, sd %{customdata[0]:.3g} (n=%{customdata[1]}, " +
                      "%{customdata[2]:.4g} to %{customdata[3]:.4g})<extra>" + name + "</extra>"},
      {x: line.points.map(p => p[0]), y: line.points.map(p => p[1]), mode: "markers", showlegend: false,
       legendgroup: group, marker: {size: 5, color, opacity: 0.5}, customdata: line.points.map(p => p[2]),
       hovertemplate: "%{customdata}: %{y:.4g}<extra></extra>", name: name + " seeds"},
    ];
  }

  function label(name, unit) { return unit && unit !== "-" ? `${name} [${unit}]` : name; }

  // series: [{name, lines}] drawn on one plot; resolves when plotly has drawn it
  function draw(div, series, xName, xUnit, yName, yUnit) {
    const traces = [];
    let k = 0;
    for (const s of series) {
      for (const line of s.lines) {
        const name = [s.name, line.label].filter(Boolean).join(": ") || yName;
        traces.push(...lineTraces(line, name, COLORS[k++ % COLORS.length]));
      }
    }
    const layout = {title: {text: yName, font: {size: 13}, x: 0.01, xanchor: "left", y: 0.98, yanchor: "top"},
                    margin: {t: 48, r: 12, b: 48, l: 64}, height: 340,
                    xaxis: {title: {text: label(xName, xUnit)}}, yaxis: {title: {text: label(yName, yUnit)}},
                    hovermode: "closest", legend: {font: {size: 10}}, showlegend: traces.length > 4};
    if (!traces.length) {
      layout.annotations = [{text: "no finished case with this metric yet", showarrow: false, xref: "paper",
                             yref: "paper", x: 0.5, y: 0.5}];
    }
    return Plotly.react(div, traces, layout, {responsive: true, displaylogo: false});
  }

  // the study page: one plot per metric, from data-src; div.dataset.loaded = plots drawn
  async function studyMetrics(container) {
    const r = await fetch(container.dataset.src, {cache: "no-store"});
    const d = await r.json();
    container.replaceChildren();
    for (const m of d.metrics) {
      const div = document.createElement("div");
      div.className = "metric-plot";
      div.id = "metric-" + m.name;
      container.appendChild(div);
      await draw(div, [{name: "", lines: m.lines}], d.x, d.x_unit, m.name, m.unit);
    }
    container.dataset.loaded = String(d.metrics.length);
    container.dataset.bands = String(container.querySelectorAll("path.js-fill").length);
  }

  window.gelsweepPlots = {draw, studyMetrics};
  document.addEventListener("DOMContentLoaded", () => {
    for (const c of document.querySelectorAll(".metric-plots[data-src]")) studyMetrics(c);
  });
})();

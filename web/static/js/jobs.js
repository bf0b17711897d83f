// Live jobs. On the queue, each queued or running job follows its Server-Sent Events, so
// progress and status change in place; on a job's page the same stream also draws the loss
// and accuracy curves of the network training now. Either page reloads once a job has
// ended, for its results.
(function () {
  "use strict";
  var SVG = "http://www.w3.org/2000/svg";
  var W = 300, H = 120;

  function element(name, attributes, text) {
    var e = document.createElementNS(SVG, name);
    Object.keys(attributes).forEach(function (k) { e.setAttribute(k, attributes[k]); });
    if (text !== undefined) { e.textContent = text; }
    return e;
  }

  // One chart: a polyline per series of [epoch values], on a shared y range.
  function chart(svg, series, top, ticks) {
    while (svg.firstChild) { svg.removeChild(svg.firstChild); }
    var epochs = Math.max(2, series[0].values.length);
    svg.appendChild(element("line", { "class": "axis", x1: 0, y1: H, x2: W, y2: H }));
    svg.appendChild(element("line", { "class": "axis", x1: 0, y1: 0, x2: 0, y2: H }));
    ticks.forEach(function (t) {
      svg.appendChild(element("text", { "class": "label", x: -4, y: H - t.value / top * H + 4, "text-anchor": "end" }, t.text));
    });
    svg.appendChild(element("text", { "class": "label", x: W, y: H + 14, "text-anchor": "end" }, "epoch " + series[0].values.length));
    series.forEach(function (s) {
      var points = s.values.map(function (v, i) {
        return (i / (epochs - 1) * W).toFixed(1) + "," + (H - Math.min(v, top) / top * H).toFixed(1);
      }).join(" ");
      var line = element("polyline", { points: points, fill: "none", stroke: s.colour, "stroke-width": 2 });
      if (s.dashed) { line.setAttribute("stroke-dasharray", "5 3"); }
      line.appendChild(element("title", {}, s.name));
      svg.appendChild(line);
    });
  }

  function curves(progress) {
    var panel = document.getElementById("curves");
    if (!panel || !progress || !progress.history || progress.history.length === 0) { return; }
    panel.hidden = false;
    var h = progress.history;
    var column = function (k) { return h.map(function (e) { return e[k]; }); };
    var loss = column(0);
    var top = Math.max.apply(null, loss.concat([1e-6])) * 1.1;
    chart(document.getElementById("loss-curve"), [{ name: "training loss", values: loss, colour: "#1f77b4" }],
      top, [{ value: 0, text: "0" }, { value: top, text: top.toFixed(2) }]);
    chart(document.getElementById("accuracy-curve"), [
      { name: "training accuracy", values: column(1), colour: "#1f77b4" },
      { name: "validation accuracy", values: column(2), colour: "#d62728", dashed: true }
    ], 1, [{ value: 0, text: "0\u00a0%" }, { value: 0.5, text: "50\u00a0%" }, { value: 1, text: "100\u00a0%" }]);
  }

  function follow(id, holder) {
    var source = new EventSource("/api/v1/jobs/" + id + "/events");
    source.addEventListener("job", function (e) {
      var job = JSON.parse(e.data);
      var status = holder.querySelector(".status") || document.getElementById("status");
      if (status) { status.textContent = job.status; }
      // The server words the progress (fold, epoch, run of a grid) and how far it is.
      if (job.progress) {
        holder.querySelector("progress").value = job.done;
        holder.querySelector(".summary").textContent = job.summary;
        curves(job.progress);
      }
      if (job.status !== "queued" && job.status !== "running") {
        source.close();
        window.location.reload();
      }
    });
  }

  document.querySelectorAll("#jobs tr[data-live]").forEach(function (row) {
    follow(row.dataset.job, row);
  });
  var live = document.querySelector("#live[data-live]");
  if (live) { follow(live.dataset.job, live); }
})();

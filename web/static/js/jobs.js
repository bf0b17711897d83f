// The jobs page: each queued or running job follows its Server-Sent Events, so progress,
// status and figures change in place; the page reloads once a job has ended, for its results.
(function () {
  "use strict";
  document.querySelectorAll("#jobs tr[data-live]").forEach(function (row) {
    var source = new EventSource("/api/v1/jobs/" + row.dataset.job + "/events");
    source.addEventListener("job", function (e) {
      var job = JSON.parse(e.data);
      row.querySelector(".status").textContent = job.status;
      var p = job.progress;
      if (p) {
        row.querySelector("progress").value = ((p.fold - 1) * p.max_epochs + p.epoch) / (p.folds * p.max_epochs);
        row.querySelector(".summary").textContent = "fold " + p.fold + "/" + p.folds + ", epoch " + p.epoch + "/" + p.max_epochs +
          ": loss " + p.loss.toFixed(3) + ", accuracy " + (100 * p.accuracy).toFixed(1) + " %, validation " +
          (100 * p.validation_accuracy).toFixed(1) + " % (" + Math.round(p.windows_per_second) + " windows/s)";
      }
      if (job.status !== "queued" && job.status !== "running") {
        source.close();
        window.location.reload();
      }
    });
  });
})();

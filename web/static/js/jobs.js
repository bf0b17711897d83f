// The jobs page: each queued or running job follows its Server-Sent Events, so progress,
// status and figures change in place; the page reloads once a job has ended, for its results.
(function () {
  "use strict";
  document.querySelectorAll("#jobs tr[data-live]").forEach(function (row) {
    var source = new EventSource("/api/v1/jobs/" + row.dataset.job + "/events");
    source.addEventListener("job", function (e) {
      var job = JSON.parse(e.data);
      row.querySelector(".status").textContent = job.status;
      // The server words the progress (fold, epoch, run of a grid) and how far it is.
      if (job.progress) {
        row.querySelector("progress").value = job.done;
        row.querySelector(".summary").textContent = job.summary;
      }
      if (job.status !== "queued" && job.status !== "running") {
        source.close();
        window.location.reload();
      }
    });
  });
})();

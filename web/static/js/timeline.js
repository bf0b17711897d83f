// The timeline page: the chosen participant's gaze drawn over the video frame by frame
// (the stage, stage.js, moves the cursor and says the frame).
(function () {
  "use strict";
  var video = document.getElementById("stimulus");
  var stage = document.getElementById("stage");
  var canvas = document.getElementById("gaze");
  var showing = document.getElementById("showing");
  if (!video || !stage || !canvas) return;
  var fps = parseFloat(stage.dataset.fps);
  var ctx = canvas.getContext("2d");
  var gaze = null;

  function paint(k) {
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    if (!gaze) return;
    var gx = gaze.x[k], gy = gaze.y[k];
    canvas.dataset.frame = k;
    if (gx === null || gx === undefined) {
      canvas.dataset.dot = "none";
      return;
    }
    canvas.dataset.dot = gx.toFixed(1) + "," + gy.toFixed(1);
    ctx.beginPath();
    ctx.arc(gx, gy, Math.max(4, canvas.width / 90), 0, 2 * Math.PI);
    ctx.fillStyle = "rgba(255, 220, 0, 0.85)";
    ctx.strokeStyle = "#000";
    ctx.lineWidth = 2;
    ctx.fill();
    ctx.stroke();
  }

  var draw = window.gazelabStage(video, fps, paint);

  function choose(row) {
    document.querySelectorAll("#timeline .row.chosen").forEach(function (r) {
      r.classList.remove("chosen");
    });
    row.classList.add("chosen");
    showing.textContent = "Loading " + row.dataset.code + "…";
    fetch("/api/v1/recordings/" + row.dataset.recording + "/frames", { credentials: "same-origin" })
      .then(function (r) {
        if (!r.ok) throw new Error("HTTP " + r.status);
        return r.json();
      })
      .then(function (data) {
        gaze = data;
        showing.textContent = "Showing " + row.dataset.code + "'s gaze (yellow dot).";
        stage.dataset.showing = row.dataset.code;
        draw();
      })
      .catch(function (e) {
        showing.textContent = "Could not load the gaze: " + e.message;
      });
  }

  document.querySelectorAll("#timeline .row").forEach(function (row) {
    row.addEventListener("click", function () { choose(row); });
    row.addEventListener("keydown", function (e) {
      if (e.key === "Enter" || e.key === " ") {
        e.preventDefault();
        choose(row);
      }
    });
  });
  draw();
})();

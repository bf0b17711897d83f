// The timeline page: a cursor that follows the video, and the chosen participant's gaze
// drawn over the video frame by frame (frame = floor(time × fps), as the import counts).
(function () {
  "use strict";
  var video = document.getElementById("stimulus");
  var stage = document.getElementById("stage");
  var canvas = document.getElementById("gaze");
  var cursor = document.getElementById("cursor");
  var showing = document.getElementById("showing");
  if (!video || !stage || !canvas) return;
  var fps = parseFloat(stage.dataset.fps);
  var ctx = canvas.getContext("2d");
  var gaze = null;

  function frame() {
    return Math.floor(video.currentTime * fps + 1e-6);
  }

  function draw() {
    var k = frame();
    if (cursor && video.duration) {
      var x = Math.min(1000, (video.currentTime / video.duration) * 1000);
      cursor.setAttribute("x1", x);
      cursor.setAttribute("x2", x);
    }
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

  function loop() {
    draw();
    if (!video.paused && !video.ended) requestAnimationFrame(loop);
  }

  video.addEventListener("play", loop);
  video.addEventListener("seeked", draw);
  video.addEventListener("timeupdate", draw);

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

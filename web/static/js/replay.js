// The replay page: the model's target outlined over the playing video (the region it
// names in the current frame), its yaw and the participants' agreement under it (the
// stage, stage.js, moves the timeline's cursor and says the frame).
(function () {
  "use strict";
  var video = document.getElementById("stimulus");
  var stage = document.getElementById("stage");
  var canvas = document.getElementById("gaze");
  var now = document.getElementById("now");
  if (!video || !stage || !canvas) return;
  var fps = parseFloat(stage.dataset.fps);
  var ctx = canvas.getContext("2d");
  var replay = null, regions = null;

  function paint(k) {
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    if (!replay || !regions) return;
    var f = replay.frames[Math.min(k, replay.frames.length - 1)];
    canvas.dataset.frame = k;
    if (!f || !f.target) {
      canvas.dataset.target = "none";
      now.textContent = "Frame " + k + ": the model waits for 30 frames of scene.";
      return;
    }
    canvas.dataset.target = f.target;
    var people = f.labelled ? f.agreeing + " of " + f.labelled + " participants look there too" : "no participant's gaze on a region";
    var turn = f.yaw_deg === null ? "not in view" : "turn to " + f.yaw_deg.toFixed(0) + "°";
    now.textContent = "Frame " + k + ": the model looks at " + f.target + " (" + turn + "); " + people + ".";
    var slot = regions.slots.indexOf(f.region);
    var row = regions.frames[Math.min(k, regions.frames.length - 1)];
    var r = row && slot >= 0 ? row[slot] : null;
    if (!r) return;
    ctx.lineWidth = Math.max(3, canvas.width / 300);
    ctx.strokeStyle = "#ffdd00";
    ctx.strokeRect(r.x, r.y, r.w, r.h);
    ctx.font = Math.round(canvas.width / 40) + "px sans-serif";
    ctx.fillStyle = "#ffdd00";
    ctx.fillText("model: " + f.target, r.x, Math.max(20, r.y - 8));
  }

  function load(url) {
    return fetch(url, { credentials: "same-origin" }).then(function (r) {
      if (!r.ok) throw new Error("HTTP " + r.status);
      return r.json();
    });
  }

  var draw = window.gazelabStage(video, fps, paint);
  // The replay comes with the page; the regions, per frame, from the scene's API.
  replay = JSON.parse(document.getElementById("replay-data").textContent);
  load(stage.dataset.regions)
    .then(function (got) {
      regions = got;
      stage.dataset.ready = "true";
      draw();
    })
    .catch(function (e) {
      now.textContent = "Could not load the replay: " + e.message;
    });
})();

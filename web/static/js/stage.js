// The video stage of the timeline and replay pages: the frame on screen (frame =
// floor(time × fps), as the import counts), the timeline's cursor following the video, and
// the page's drawing redone whenever the picture changes. Returns the redraw.
window.gazelabStage = function (video, fps, draw) {
  "use strict";
  var cursor = document.getElementById("cursor");

  function update() {
    if (cursor && video.duration) {
      var x = Math.min(1000, (video.currentTime / video.duration) * 1000);
      cursor.setAttribute("x1", x);
      cursor.setAttribute("x2", x);
    }
    draw(Math.floor(video.currentTime * fps + 1e-6));
  }

  function loop() {
    update();
    if (!video.paused && !video.ended) requestAnimationFrame(loop);
  }

  video.addEventListener("play", loop);
  video.addEventListener("seeked", update);
  video.addEventListener("timeupdate", update);
  return update;
};

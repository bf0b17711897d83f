// The disagreement timeline: a click anywhere on a slot's row opens both annotations in
// the annotator at the frame under the pointer (the stretches are links too, to their
// first frame, for keyboards and for pages without scripts).
(function () {
  "use strict";
  document.querySelectorAll("svg.stretches").forEach(function (svg) {
    svg.addEventListener("click", function (e) {
      // A stretch's link chosen from the keyboard opens at its first frame, as linked.
      if (e.detail === 0) return;
      var box = svg.getBoundingClientRect();
      var frames = parseInt(svg.dataset.frames, 10);
      var frame = Math.max(0, Math.min(frames - 1, Math.floor((e.clientX - box.left) / box.width * frames)));
      e.preventDefault();
      window.location.href = svg.dataset.open.replace(/frame=\d+$/, "frame=" + frame);
    });
  });
})();

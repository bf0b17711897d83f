// The stimulus video may be replayed but not skipped: seeking past what has been watched
// jumps back, and the statements unlock only when the video has played to the end.
(() => {
  const video = document.getElementById("stimulus");
  const button = document.getElementById("continue");
  if (!video || !button) return;
  let watched = 0;
  video.addEventListener("timeupdate", () => {
    if (!video.seeking && video.currentTime <= watched + 1) watched = Math.max(watched, video.currentTime);
  });
  video.addEventListener("seeking", () => {
    if (video.currentTime > watched + 0.5) video.currentTime = watched;
  });
  video.addEventListener("ended", () => {
    watched = video.duration;
    button.disabled = false;
    button.focus();
  });
})();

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

// The answers chosen on a page of statements are kept in this tab, so that going back to
// the page before and forward again finds them still chosen (answers already sent come
// from the server).
(() => {
  const form = document.getElementById("answers");
  if (!form) return;
  const key = "gazelab:" + form.dataset.page;
  let kept = {};
  try {
    kept = JSON.parse(sessionStorage.getItem(key) || "{}");
  } catch (_) {
    kept = {};
  }
  for (const [name, value] of Object.entries(kept)) {
    const field = `input[name="${CSS.escape(name)}"]`;
    if (form.querySelector(`${field}:checked`)) continue;
    const input = form.querySelector(`${field}[value="${CSS.escape(value)}"]`);
    if (input) input.checked = true;
  }
  form.addEventListener("change", (event) => {
    if (event.target.type !== "radio") return;
    kept[event.target.name] = event.target.value;
    sessionStorage.setItem(key, JSON.stringify(kept));
  });
})();

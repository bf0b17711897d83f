// The scene annotator. The scene document lives here as the server stores it (tracks of
// keyframes, persons' state keyframes); every change is an edit the server's PATCH
// understands, applied here at once, kept for undo, and saved in order. Interpolation
// follows the server's rule exactly (scene::Track::at), so what is drawn is what the
// regions and features will say.
(function () {
  "use strict";
  var root = document.getElementById("annotator");
  if (!root) return;
  var VIDEO = root.dataset.video;
  var W = parseFloat(root.dataset.width), H = parseFloat(root.dataset.height);
  var FPS = parseFloat(root.dataset.fps), FRAMES = parseInt(root.dataset.frames, 10);
  var video = document.getElementById("video");
  var canvas = document.getElementById("overlay");
  var ctx = canvas.getContext("2d");
  var timeline = document.getElementById("timeline");
  var tctx = timeline.getContext("2d");
  var frameNo = document.getElementById("frame-no");
  var frameTime = document.getElementById("frame-time");
  var status = document.getElementById("save-status");
  var conflictBox = document.getElementById("conflict");
  var csrf = document.querySelector('meta[name="csrf-token"]').content;
  // The annotation's scene: the reference, or `?annotation=N`.
  var SCENE_URL = root.dataset.scene;
  var STORE_KEY = "gazelab-scene-edits-" + SCENE_URL;
  // The annotation the page edits, once known (a video's first save starts it): later
  // saves name it, so they never land in another one made the reference meanwhile.
  var annotationId = null;
  function pin(id) {
    if (!id || annotationId === id) return;
    annotationId = id;
    if (SCENE_URL.indexOf("?annotation=") < 0) {
      var oldKey = STORE_KEY;
      SCENE_URL = SCENE_URL + "?annotation=" + id;
      STORE_KEY = "gazelab-scene-edits-" + SCENE_URL;
      // Edits kept before the annotation was known move with it.
      try {
        var kept = localStorage.getItem(oldKey);
        if (kept) { localStorage.setItem(STORE_KEY, kept); localStorage.removeItem(oldKey); }
      } catch (e) { /* ignore */ }
    }
  }
  // Another annotator's scene: the page only shows it; another annotation drawn over this
  // one (thin, dotted, grey), never edited.
  var READONLY = root.dataset.readonly === "true";
  var COMPARE_URL = root.dataset.compare;
  var other = null;

  var SLOTS = [];
  document.querySelectorAll("#track-list button[data-slot]").forEach(function (b) { SLOTS.push(b.dataset.slot); });
  var HUES = [["#1f77b4", "#6baed6", "#08306b"], ["#d62728", "#fc9272", "#67000d"],
              ["#2ca02c", "#a1d99b", "#00441b"], ["#9467bd", "#cbc9e2", "#3f007d"]];
  function colour(slot) {
    var i = SLOTS.indexOf(slot);
    return i < 12 ? HUES[Math.floor(i / 3)][i % 3] : "#ff7f0e";
  }
  var ANGLES = [-60, -30, 30, 60];

  var scene = { tracks: [], states: [] };
  var version = 0;
  var frame = 0;
  var selected = "person1.body";
  var lastPerson = 1;
  var undoStack = [], redoStack = [];
  var queue = [];
  var inFlight = false, conflict = false, retryDelay = 1000, retryTimer = null;
  // How the annotator looks at the scene, not the scene: tracks hidden or locked against
  // edits, the picture's zoom, the timeline's window. Kept per video in this browser.
  var VIEW_KEY = "gazelab-annotator-view-" + VIDEO;
  var view = { hidden: {}, locked: {} };
  try { view = Object.assign(view, JSON.parse(localStorage.getItem(VIEW_KEY) || "{}")); } catch (e) { /* a fresh view */ }
  function keepView() {
    try { localStorage.setItem(VIEW_KEY, JSON.stringify({ hidden: view.hidden, locked: view.locked })); } catch (e) { /* ignore */ }
  }
  // A locked or hidden track's boxes cannot be drawn, moved, keyed or deleted (undo still
  // works).
  function editable(slot) {
    if (READONLY) {
      show(status.dataset.state, "This is another annotator's annotation: start your own to draw");
      return false;
    }
    if (view.locked[slot]) {
      show(status.dataset.state, slot + " is locked: unlock it in the track list to edit it");
      return false;
    }
    // A hidden track is not changed unseen.
    if (view.hidden[slot]) {
      show(status.dataset.state, slot + " is hidden: show it in the track list to edit it");
      return false;
    }
    return true;
  }

  // ---- The model, as the server has it. ----
  function track(slot, sc) {
    sc = sc || scene;
    for (var i = 0; i < sc.tracks.length; i++) if (sc.tracks[i].slot === slot) return sc.tracks[i];
    return null;
  }
  function people(person) {
    for (var i = 0; i < scene.states.length; i++) if (scene.states[i].person === person) return scene.states[i];
    return null;
  }
  function keyAt(list, k) {
    for (var i = 0; i < list.length; i++) if (list[i].frame === k) return list[i];
    return null;
  }
  function copy(o) { return o ? JSON.parse(JSON.stringify(o)) : o; }

  function boxAt(slot, k, sc) {
    var t = track(slot, sc);
    if (!t) return null;
    var kfs = t.keyframes, i = 0;
    while (i < kfs.length && kfs[i].frame <= k) i++;
    if (i === 0) return null;
    var cur = kfs[i - 1];
    if (cur.outside) return null;
    var next = kfs[i];
    if (next && !next.outside) {
      var f = (k - cur.frame) / (next.frame - cur.frame);
      var mix = function (a, b) { return a + (b - a) * f; };
      return { x: mix(cur.x, next.x), y: mix(cur.y, next.y), w: mix(cur.w, next.w), h: mix(cur.h, next.h) };
    }
    return { x: cur.x, y: cur.y, w: cur.w, h: cur.h };
  }
  function stateAt(person, k) {
    var s = people(person);
    if (!s) return null;
    var found = null;
    s.keyframes.forEach(function (kf) { if (kf.frame <= k) found = kf; });
    return found;
  }

  function apply(edit) {
    var list;
    if (edit.op === "set_keyframe" || edit.op === "delete_keyframe") {
      var t = track(edit.slot);
      if (!t) { t = { slot: edit.slot, keyframes: [] }; scene.tracks.push(t); }
      list = t.keyframes;
    } else {
      var s = people(edit.person);
      if (!s) { s = { person: edit.person, keyframes: [] }; scene.states.push(s); }
      list = s.keyframes;
    }
    var at = edit.keyframe ? edit.keyframe.frame : edit.frame;
    for (var i = list.length - 1; i >= 0; i--) if (list[i].frame === at) list.splice(i, 1);
    if (edit.keyframe) {
      list.push(copy(edit.keyframe));
      list.sort(function (a, b) { return a.frame - b.frame; });
    }
  }
  // The edit that undoes `edit` on the current scene.
  function inverse(edit) {
    var keyed = edit.op === "set_keyframe" || edit.op === "delete_keyframe";
    var at = edit.keyframe ? edit.keyframe.frame : edit.frame;
    var holder = keyed ? track(edit.slot) : people(edit.person);
    var old = holder ? keyAt(holder.keyframes, at) : null;
    var base = keyed ? { slot: edit.slot } : { person: edit.person };
    if (old) {
      base.op = keyed ? "set_keyframe" : "set_state";
      base.keyframe = copy(old);
    } else {
      base.op = keyed ? "delete_keyframe" : "delete_state";
      base.frame = at;
    }
    return base;
  }
  // Deleting what is not there is refused by the server; such an edit is a no-op here.
  function effective(edit) {
    if (edit.op === "delete_keyframe") { var t = track(edit.slot); return !!(t && keyAt(t.keyframes, edit.frame)); }
    if (edit.op === "delete_state") { var s = people(edit.person); return !!(s && keyAt(s.keyframes, edit.frame)); }
    return true;
  }

  function change(edits, history) {
    if (READONLY) { editable(selected); return; }
    edits = edits.filter(effective);
    if (!edits.length) return;
    var inverses = [];
    edits.forEach(function (e) { inverses.unshift(inverse(e)); apply(e); });
    if (history !== false) {
      undoStack.push({ edits: edits, inverses: inverses });
      redoStack = [];
    }
    queue = queue.concat(edits);
    remember();
    render();
    flush();
    return inverses;
  }
  function undo() {
    var step = undoStack.pop();
    if (!step) return;
    change(step.inverses, false);
    redoStack.push(step);
    render();
  }
  function redo() {
    var step = redoStack.pop();
    if (!step) return;
    change(step.edits, false);
    undoStack.push(step);
    render();
  }

  // ---- Saving: in order, one request at a time, kept in the browser until saved. ----
  function remember() {
    try {
      if (queue.length) localStorage.setItem(STORE_KEY, JSON.stringify({ base: version, annotation: annotationId, edits: queue }));
      else localStorage.removeItem(STORE_KEY);
    } catch (e) { /* storage full or disabled: saving still works */ }
  }
  function show(state, text) {
    status.dataset.state = state;
    status.textContent = text;
  }
  function flush() {
    if (inFlight || conflict || !queue.length) {
      if (!queue.length && !inFlight && !conflict) show("saved", "All changes saved");
      return;
    }
    var batch = queue.slice();
    inFlight = true;
    show("saving", "Saving " + batch.length + " change" + (batch.length > 1 ? "s" : "") + "…");
    fetch(SCENE_URL, {
      method: "PATCH",
      credentials: "same-origin",
      headers: { "Content-Type": "application/json", "X-CSRF-Token": csrf },
      body: JSON.stringify({ version: version, edits: batch })
    }).then(function (r) {
      return r.json().catch(function () { return {}; }).then(function (body) { return { r: r, body: body }; });
    }).then(function (res) {
      inFlight = false;
      if (res.r.ok) {
        version = res.body.version;
        pin(res.body.annotation_id);
        queue = queue.slice(batch.length);
        retryDelay = 1000;
        remember();
        flush();
      } else if (res.r.status === 409 || res.r.status === 403) {
        // Someone saved meanwhile, or the annotation is not this annotator's to change (any
        // more): the edits stay here, nothing is dropped.
        conflict = true;
        show("conflict", res.r.status === 403 ? "Not saved: not yours to change" : "Not saved: conflict");
        document.getElementById("conflict-text").textContent =
          (res.body.error && res.body.error.message || "Someone else saved this scene.") +
          " Your " + queue.length + " unsaved change(s) stay here until you reload.";
        conflictBox.hidden = false;
      } else if (res.r.status >= 400 && res.r.status < 500) {
        // Refused for good (say, a box outside the picture): drop it and show the reason.
        queue = queue.slice(batch.length);
        remember();
        show("error", "Not saved: " + (res.body.error && res.body.error.message || res.r.status));
        load();
      } else {
        retry("the server answered " + res.r.status);
      }
    }).catch(function () {
      inFlight = false;
      retry("no connection");
    });
  }
  function retry(why) {
    show("unsaved", "Unsaved: " + why + "; retrying in " + Math.round(retryDelay / 1000) + " s");
    clearTimeout(retryTimer);
    retryTimer = setTimeout(flush, retryDelay);
    retryDelay = Math.min(retryDelay * 2, 30000);
  }
  function load() {
    if (COMPARE_URL && !other) {
      fetch(COMPARE_URL, { credentials: "same-origin" })
        .then(function (r) { return r.ok ? r.json() : null; })
        .then(function (body) { if (body) { other = body.scene; root.dataset.compared = "true"; render(); } });
    }
    return fetch(SCENE_URL, { credentials: "same-origin" })
      .then(function (r) { if (!r.ok) throw new Error("HTTP " + r.status); return r.json(); })
      .then(function (body) {
        scene = body.scene;
        version = body.version;
        pin(body.annotation_id);
        conflict = false;
        conflictBox.hidden = true;
        undoStack = [];
        redoStack = [];
        queue = [];
        // Edits a closed tab or a lost connection left unsaved, made on this very version.
        try {
          var kept = JSON.parse(localStorage.getItem(STORE_KEY) || "null");
          if (kept && kept.base === version && (kept.annotation || null) === (annotationId || null) && kept.edits.length) {
            kept.edits.forEach(apply);
            queue = kept.edits;
          } else {
            localStorage.removeItem(STORE_KEY);
          }
        } catch (e) { /* nothing kept */ }
        render();
        if (READONLY) show("saved", "Read-only");
        else flush();
        root.dataset.ready = "true";
      })
      .catch(function (e) { show("error", "Could not load the scene: " + e.message); });
  }
  document.getElementById("reload").addEventListener("click", function () {
    try { localStorage.removeItem(STORE_KEY); } catch (e) { /* ignore */ }
    load();
  });

  // ---- Frames: the number shown is the frame shown. ----
  function seek(k) {
    k = Math.max(0, Math.min(FRAMES - 1, k));
    if (!video.paused) video.pause();
    frame = k;
    delete canvas.dataset.shown;
    // The middle of the frame: never on a boundary the decoder may round either way.
    video.currentTime = (k + 0.5) / FPS;
    render();
  }
  video.addEventListener("seeked", function () {
    if (video.paused) {
      canvas.dataset.shown = frame;
      render();
    }
  });
  function follow() {
    if (video.requestVideoFrameCallback) {
      var tick = function (now, meta) {
        frame = Math.min(FRAMES - 1, Math.floor(meta.mediaTime * FPS + 1e-4));
        render();
        if (!video.paused) video.requestVideoFrameCallback(tick);
      };
      video.requestVideoFrameCallback(tick);
    } else {
      var loop = function () {
        frame = Math.min(FRAMES - 1, Math.floor(video.currentTime * FPS + 1e-4));
        render();
        if (!video.paused) requestAnimationFrame(loop);
      };
      requestAnimationFrame(loop);
    }
  }
  function togglePlay() {
    if (video.paused) {
      video.play().then(follow).catch(function () { /* autoplay refused */ });
    } else {
      video.pause();
      seek(Math.floor(video.currentTime * FPS + 1e-4));
    }
  }
  video.addEventListener("play", function () { document.getElementById("play").textContent = "Pause"; });
  video.addEventListener("pause", function () { document.getElementById("play").textContent = "Play"; });
  document.getElementById("rate").addEventListener("change", function (e) { video.playbackRate = parseFloat(e.target.value); });
  document.getElementById("play").addEventListener("click", togglePlay);

  // ---- Drawing. ----
  function scale() { return W / (canvas.clientWidth || W); }
  function render() {
    frameNo.textContent = frame;
    frameTime.textContent = "(" + (frame / FPS).toFixed(2) + " s)";
    var s = scale();
    ctx.clearRect(0, 0, W, H);
    ctx.font = Math.round(13 * s) + "px sans-serif";
    SLOTS.forEach(function (slot) {
      var b = boxAt(slot, frame);
      if (!b || view.hidden[slot]) return;
      var t = track(slot);
      var isKey = !!keyAt(t.keyframes, frame);
      var sel = slot === selected;
      ctx.strokeStyle = colour(slot);
      ctx.lineWidth = (sel ? 3 : 2) * s;
      ctx.setLineDash(isKey ? [] : [6 * s, 4 * s]);
      ctx.strokeRect(b.x, b.y, b.w, b.h);
      ctx.setLineDash([]);
      ctx.fillStyle = colour(slot);
      ctx.fillText(slot + (isKey ? " ◆" : ""), b.x + 2 * s, Math.max(12 * s, b.y - 3 * s));
      if (sel) {
        corners(b).forEach(function (c) { ctx.fillRect(c.x - 4 * s, c.y - 4 * s, 8 * s, 8 * s); });
      }
    });
    if (other) {
      ctx.strokeStyle = "#555";
      ctx.fillStyle = "#555";
      ctx.lineWidth = 1.5 * s;
      ctx.setLineDash([2 * s, 3 * s]);
      SLOTS.forEach(function (slot) {
        var b = boxAt(slot, frame, other);
        if (!b || view.hidden[slot]) return;
        ctx.strokeRect(b.x, b.y, b.w, b.h);
        ctx.fillText("other: " + slot, b.x + 2 * s, Math.min(H - 3 * s, b.y + b.h + 13 * s));
      });
      ctx.setLineDash([]);
    }
    if (drag && drag.preview) {
      ctx.strokeStyle = colour(selected);
      ctx.lineWidth = 2 * s;
      ctx.strokeRect(drag.preview.x, drag.preview.y, drag.preview.w, drag.preview.h);
    }
    document.querySelectorAll("#track-list button[data-slot]").forEach(function (b) {
      var t = track(b.dataset.slot), n = t ? t.keyframes.length : 0;
      b.setAttribute("aria-pressed", b.dataset.slot === selected ? "true" : "false");
      b.querySelector(".count").textContent = n;
      b.querySelector(".count").title = n + (n === 1 ? " keyframe" : " keyframes");
    });
    document.querySelectorAll("#track-list [data-hide]").forEach(function (b) {
      b.setAttribute("aria-pressed", view.hidden[b.dataset.hide] ? "true" : "false");
    });
    document.querySelectorAll("#track-list [data-lock]").forEach(function (b) {
      b.setAttribute("aria-pressed", view.locked[b.dataset.lock] ? "true" : "false");
    });
    drawTimeline();
    showStates();
    document.getElementById("undo").disabled = !undoStack.length;
    document.getElementById("redo").disabled = !redoStack.length;
  }
  function corners(b) {
    return [{ x: b.x, y: b.y, c: "nw" }, { x: b.x + b.w, y: b.y, c: "ne" },
            { x: b.x, y: b.y + b.h, c: "sw" }, { x: b.x + b.w, y: b.y + b.h, c: "se" }];
  }
  document.querySelectorAll("#track-list .swatch-box").forEach(function (el) {
    el.style.background = colour(el.dataset.slot);
  });

  // The timeline shows frames [from, to) of the video; zooming narrows the window around
  // the current frame, and the window follows the frame when playback leaves it.
  var ROW = 14, LEFT = 150, RULER = 18;
  var win = { from: 0, to: FRAMES };
  function span() { return win.to - win.from; }
  function keepFrameInView() {
    if (frame >= win.from && frame < win.to) return;
    var n = span();
    win.from = Math.max(0, Math.min(FRAMES - n, frame - Math.floor(n / 4)));
    win.to = win.from + n;
  }
  function zoomTimeline(factor, around) {
    var n = Math.max(Math.min(FRAMES, 30), Math.min(FRAMES, Math.round(span() / factor)));
    var at = around === undefined ? frame : around;
    var f = (at - win.from) / span();
    win.from = Math.max(0, Math.min(FRAMES - n, Math.round(at - f * n)));
    win.to = win.from + n;
    render();
  }
  // Ticks at a step that leaves room for their labels: whole seconds, or 0.5/0.2/0.1 s
  // when zoomed in, in minutes past a minute.
  function rulerStep(seconds, width) {
    var steps = [0.1, 0.2, 0.5, 1, 2, 5, 10, 15, 30, 60, 120, 300, 600];
    for (var i = 0; i < steps.length; i++) if (seconds / steps[i] <= width / 70) return steps[i];
    return 1200;
  }
  function clock(t, step) {
    var m = Math.floor(t / 60), sec = t - 60 * m;
    var text = step < 1 ? sec.toFixed(1) : String(Math.round(sec));
    return m ? m + ":" + (sec < 10 ? "0" : "") + text : text + " s";
  }
  function drawTimeline() {
    keepFrameInView();
    var w = timeline.width, rows = SLOTS.length + 4;
    timeline.height = RULER + rows * ROW + 10;
    tctx.clearRect(0, 0, w, timeline.height);
    tctx.font = "11px sans-serif";
    var inner = w - LEFT - 4;
    var x = function (k) { return LEFT + ((k - win.from) / span()) * inner; };
    var clip = function (k) { return Math.max(LEFT, Math.min(LEFT + inner, x(k))); };
    // The ruler: time into the video.
    var step = rulerStep(span() / FPS, inner);
    tctx.fillStyle = "#333";
    tctx.fillText(span() < FRAMES ? "zoomed: " + Math.round(100 * span() / FRAMES) + "\u00a0% of the video" : "time", 2, 12);
    for (var t0 = Math.ceil(win.from / FPS / step) * step; t0 * FPS < win.to; t0 += step) {
      var tx = x(t0 * FPS);
      tctx.fillRect(tx, RULER - 6, 1, 6);
      tctx.fillText(clock(t0, step), tx + 2, 11);
    }
    tctx.fillStyle = "#ccc";
    tctx.fillRect(LEFT, RULER - 1, inner, 1);
    SLOTS.forEach(function (slot, r) {
      var y = RULER + r * ROW + 2, t = track(slot);
      tctx.fillStyle = view.hidden[slot] ? "#999" : "#333";
      tctx.fillText(slot + (view.locked[slot] ? " (locked)" : ""), 2, y + 9);
      tctx.fillStyle = "#e4e4e4";
      tctx.fillRect(LEFT, y, inner, ROW - 2);
      if (!t) return;
      var kfs = t.keyframes;
      for (var i = 0; i < kfs.length; i++) {
        if (kfs[i].outside) continue;
        var end = i + 1 < kfs.length ? kfs[i + 1].frame : FRAMES;
        if (end <= win.from || kfs[i].frame >= win.to) continue;
        tctx.fillStyle = colour(slot);
        tctx.globalAlpha = view.hidden[slot] ? 0.2 : slot === selected ? 0.8 : 0.45;
        tctx.fillRect(clip(kfs[i].frame), y, Math.max(1, clip(end) - clip(kfs[i].frame)), ROW - 2);
        tctx.globalAlpha = 1;
      }
      tctx.fillStyle = "#000";
      kfs.forEach(function (kf) {
        if (kf.frame >= win.from && kf.frame < win.to) tctx.fillRect(x(kf.frame) - 1, y - 1, 2, ROW);
      });
    });
    for (var p = 1; p <= 4; p++) {
      var y = RULER + (SLOTS.length + p - 1) * ROW + 6, s = people(p);
      tctx.fillStyle = "#333";
      tctx.fillText("person" + p + " states", 2, y + 9);
      tctx.fillStyle = "#f2f2f2";
      tctx.fillRect(LEFT, y, inner, ROW - 2);
      if (s) {
        tctx.fillStyle = "#b35900";
        s.keyframes.forEach(function (kf) {
          if (kf.frame >= win.from && kf.frame < win.to) tctx.fillRect(x(kf.frame) - 1, y - 1, 2, ROW);
        });
      }
    }
    tctx.fillStyle = "#000";
    tctx.fillRect(x(frame) - 1, 0, 2, timeline.height);
  }
  function timelineFrame(e) {
    var r = timeline.getBoundingClientRect();
    var px = (e.clientX - r.left) * (timeline.width / r.width);
    return win.from + Math.round(((px - LEFT) / (timeline.width - LEFT - 4)) * span());
  }
  timeline.addEventListener("click", function (e) {
    var r = timeline.getBoundingClientRect();
    var px = (e.clientX - r.left) * (timeline.width / r.width);
    var py = (e.clientY - r.top) * (timeline.height / r.height);
    var row = Math.floor((py - RULER - 2) / ROW);
    if (row >= 0 && row < SLOTS.length) select(SLOTS[row]);
    if (px >= LEFT) seek(timelineFrame(e));
  });
  // The wheel over the timeline zooms it around the pointer's frame.
  timeline.addEventListener("wheel", function (e) {
    e.preventDefault();
    zoomTimeline(e.deltaY < 0 ? 1.5 : 1 / 1.5, Math.max(0, Math.min(FRAMES - 1, timelineFrame(e))));
  }, { passive: false });
  document.getElementById("timeline-in").addEventListener("click", function () { zoomTimeline(2); });
  document.getElementById("timeline-out").addEventListener("click", function () { zoomTimeline(0.5); });
  document.getElementById("timeline-all").addEventListener("click", function () { win = { from: 0, to: FRAMES }; render(); });

  // ---- The picture's zoom: the video and its drawing area grow inside the stage, which
  // scrolls; Alt-drag or the middle button pans. Coordinates stay video pixels. ----
  var stage = document.getElementById("stage"), zoomBox = document.getElementById("zoom");
  var zoom = 1;
  function setZoom(z, cx, cy) {
    var before = zoom;
    zoom = Math.max(1, Math.min(8, z));
    var r = stage.getBoundingClientRect();
    // The point under the pointer (or the middle) stays where it is.
    var ox = cx === undefined ? r.width / 2 : cx - r.left, oy = cy === undefined ? r.height / 2 : cy - r.top;
    var fx = (stage.scrollLeft + ox) / before, fy = (stage.scrollTop + oy) / before;
    if (zoom > 1) stage.style.height = Math.round(stage.clientWidth * H / W) + "px";
    else stage.style.height = "";
    zoomBox.style.width = zoom * 100 + "%";
    stage.scrollLeft = fx * zoom - ox;
    stage.scrollTop = fy * zoom - oy;
    document.getElementById("zoom-level").textContent = Math.round(zoom * 100) + "\u00a0%";
    stage.classList.toggle("zoomed", zoom > 1);
    render();
  }
  document.getElementById("zoom-in").addEventListener("click", function () { setZoom(zoom * 1.5); });
  document.getElementById("zoom-out").addEventListener("click", function () { setZoom(zoom / 1.5); });
  document.getElementById("zoom-fit").addEventListener("click", function () { setZoom(1); });
  stage.addEventListener("wheel", function (e) {
    if (!e.ctrlKey && !e.altKey) return;
    e.preventDefault();
    setZoom(zoom * (e.deltaY < 0 ? 1.25 : 0.8), e.clientX, e.clientY);
  }, { passive: false });
  var pan = null;
  stage.addEventListener("pointerdown", function (e) {
    if (!(e.button === 1 || (e.button === 0 && e.altKey))) return;
    e.preventDefault();
    e.stopPropagation();
    pan = { x: e.clientX, y: e.clientY, left: stage.scrollLeft, top: stage.scrollTop };
    stage.setPointerCapture(e.pointerId);
  }, true);
  stage.addEventListener("pointermove", function (e) {
    if (!pan) return;
    stage.scrollLeft = pan.left - (e.clientX - pan.x);
    stage.scrollTop = pan.top - (e.clientY - pan.y);
  });
  stage.addEventListener("pointerup", function () { pan = null; });

  // ---- Hiding and locking tracks. ----
  document.querySelectorAll("#track-list [data-hide]").forEach(function (b) {
    b.addEventListener("click", function () {
      view.hidden[b.dataset.hide] = !view.hidden[b.dataset.hide];
      keepView();
      render();
    });
  });
  document.querySelectorAll("#track-list [data-lock]").forEach(function (b) {
    b.addEventListener("click", function () {
      view.locked[b.dataset.lock] = !view.locked[b.dataset.lock];
      keepView();
      render();
    });
  });

  // ---- The states panel. ----
  function stateFields(person) {
    return document.querySelector('#states fieldset[data-person="' + person + '"]');
  }
  function showStates() {
    for (var p = 1; p <= 4; p++) {
      var f = stateFields(p), s = stateAt(p, frame), holder = people(p);
      f.querySelector(".here").hidden = !(holder && keyAt(holder.keyframes, frame));
      var values = {
        present: !s || s.present === undefined || s.present === null ? "auto" : (s.present ? "yes" : "no"),
        distance_m: s ? s.distance_m : "",
        angle_deg: s ? s.angle_deg : ANGLES[p - 1],
        movement: s ? String(s.movement || 0) : "0"
      };
      // The field being typed in keeps what is typed.
      Object.keys(values).forEach(function (name) {
        if (f.elements[name] !== document.activeElement) f.elements[name].value = values[name];
      });
      ["waving", "pointing", "speaking"].forEach(function (name) {
        f.elements[name].checked = !!(s && s[name]);
      });
    }
  }
  document.querySelectorAll("#states fieldset").forEach(function (f) {
    f.addEventListener("change", function () {
      var p = parseInt(f.dataset.person, 10);
      var kf = {
        frame: frame,
        distance_m: Math.max(0, parseFloat(f.elements.distance_m.value) || 0),
        angle_deg: Math.max(-180, Math.min(180, parseFloat(f.elements.angle_deg.value) || 0)),
        movement: parseInt(f.elements.movement.value, 10),
        waving: f.elements.waving.checked,
        pointing: f.elements.pointing.checked,
        speaking: f.elements.speaking.checked
      };
      if (f.elements.present.value !== "auto") kf.present = f.elements.present.value === "yes";
      change([{ op: "set_state", person: p, keyframe: kf }]);
    });
  });

  // ---- Tracks and keyframes. ----
  function select(slot) {
    selected = slot;
    var m = /^person(\d)/.exec(slot);
    if (m) lastPerson = parseInt(m[1], 10);
    render();
  }
  document.querySelectorAll("#track-list button[data-slot]").forEach(function (b) {
    b.addEventListener("click", function () { select(b.dataset.slot); canvas.focus(); });
  });
  function round(r) {
    var x0 = Math.max(0, Math.min(W, r.x)), y0 = Math.max(0, Math.min(H, r.y));
    var x1 = Math.max(0, Math.min(W, r.x + r.w)), y1 = Math.max(0, Math.min(H, r.y + r.h));
    var t = function (v) { return Math.round(v * 10) / 10; };
    return { x: t(Math.min(x0, x1)), y: t(Math.min(y0, y1)), w: t(Math.abs(x1 - x0)), h: t(Math.abs(y1 - y0)) };
  }
  function setBox(slot, r) {
    if (!editable(slot)) return;
    r = round(r);
    if (r.w < 2 || r.h < 2) return;
    change([{ op: "set_keyframe", slot: slot, keyframe: { frame: frame, x: r.x, y: r.y, w: r.w, h: r.h } }]);
  }
  function toggleKeyframe() {
    if (!editable(selected)) return;
    var t = track(selected);
    if (t && keyAt(t.keyframes, frame)) {
      change([{ op: "delete_keyframe", slot: selected, frame: frame }]);
      return;
    }
    var b = boxAt(selected, frame);
    if (b) setBox(selected, b);
    else show(status.dataset.state, selected + " is not visible here: draw its box first");
  }
  function toggleOutside() {
    if (!editable(selected)) return;
    var t = track(selected), here = t && keyAt(t.keyframes, frame);
    if (here && here.outside) change([{ op: "delete_keyframe", slot: selected, frame: frame }]);
    else if (t) change([{ op: "set_keyframe", slot: selected, keyframe: { frame: frame, outside: true } }]);
  }
  function jump(dir) {
    var t = track(selected);
    if (!t) return;
    var kfs = t.keyframes.map(function (k) { return k.frame; });
    var target = dir > 0 ? kfs.filter(function (f) { return f > frame; })[0]
                         : kfs.filter(function (f) { return f < frame; }).pop();
    if (target !== undefined) seek(target);
  }
  document.getElementById("keyframe").addEventListener("click", toggleKeyframe);
  document.getElementById("outside").addEventListener("click", toggleOutside);
  document.getElementById("undo").addEventListener("click", undo);
  document.getElementById("redo").addEventListener("click", redo);
  var help = document.getElementById("help");
  document.getElementById("help-open").addEventListener("click", function () { help.showModal(); });

  // ---- The mouse: draw, move, resize; coordinates always in video pixels. ----
  var drag = null;
  function point(e) {
    var r = canvas.getBoundingClientRect();
    return { x: (e.clientX - r.left) * (W / r.width), y: (e.clientY - r.top) * (H / r.height) };
  }
  canvas.addEventListener("pointerdown", function (e) {
    if (e.button !== 0) return;
    if (READONLY) { editable(selected); return; }
    if (!video.paused) togglePlay();
    canvas.focus();
    var p = point(e), tol = 8 * scale();
    var b = view.hidden[selected] || view.locked[selected] ? null : boxAt(selected, frame);
    if (b) {
      var c = corners(b).filter(function (c) { return Math.abs(c.x - p.x) <= tol && Math.abs(c.y - p.y) <= tol; })[0];
      if (c) { drag = { mode: "resize", corner: c.c, start: p, box: b, slot: selected }; canvas.setPointerCapture(e.pointerId); return; }
    }
    // The smallest visible box under the pointer: a hand on its body is picked first.
    var hit = null;
    SLOTS.forEach(function (slot) {
      if (view.hidden[slot] || view.locked[slot]) return;
      var r = boxAt(slot, frame);
      if (r && p.x >= r.x && p.x <= r.x + r.w && p.y >= r.y && p.y <= r.y + r.h) {
        if (!hit || r.w * r.h < hit.box.w * hit.box.h) hit = { slot: slot, box: r };
      }
    });
    if (hit) {
      select(hit.slot);
      drag = { mode: "move", start: p, box: hit.box, slot: hit.slot };
    } else {
      drag = { mode: "draw", start: p, slot: selected };
    }
    canvas.setPointerCapture(e.pointerId);
  });
  canvas.addEventListener("pointermove", function (e) {
    if (!drag) return;
    var p = point(e), dx = p.x - drag.start.x, dy = p.y - drag.start.y, b = drag.box;
    if (drag.mode === "draw") {
      drag.preview = { x: Math.min(p.x, drag.start.x), y: Math.min(p.y, drag.start.y), w: Math.abs(dx), h: Math.abs(dy) };
    } else if (drag.mode === "move") {
      drag.preview = { x: b.x + dx, y: b.y + dy, w: b.w, h: b.h };
    } else {
      var x0 = b.x, y0 = b.y, x1 = b.x + b.w, y1 = b.y + b.h;
      if (drag.corner.indexOf("w") >= 0) x0 += dx; else x1 += dx;
      if (drag.corner.indexOf("n") >= 0) y0 += dy; else y1 += dy;
      drag.preview = { x: Math.min(x0, x1), y: Math.min(y0, y1), w: Math.abs(x1 - x0), h: Math.abs(y1 - y0) };
    }
    render();
  });
  function endDrag() {
    if (!drag) return;
    var d = drag;
    drag = null;
    if (d.preview) {
      if (d.mode === "move") {
        // Moved, not squeezed: keep the size when the box is pushed against an edge.
        d.preview.x = Math.max(0, Math.min(W - d.preview.w, d.preview.x));
        d.preview.y = Math.max(0, Math.min(H - d.preview.h, d.preview.y));
      }
      setBox(d.slot, d.preview);
    }
    render();
  }
  canvas.addEventListener("pointerup", endDrag);
  canvas.addEventListener("pointercancel", function () { drag = null; render(); });

  // ---- Keys. ----
  document.addEventListener("keydown", function (e) {
    var tag = e.target && e.target.tagName;
    if (tag === "INPUT" || tag === "SELECT" || tag === "TEXTAREA") return;
    var key = e.key.length === 1 ? e.key.toLowerCase() : e.key;
    var ctrl = e.ctrlKey || e.metaKey;
    var handled = true;
    if (ctrl && key === "z") { if (e.shiftKey) redo(); else undo(); }
    else if (ctrl && key === "y") redo();
    else if (ctrl) handled = false;
    else if (key === " ") togglePlay();
    else if (key === "ArrowRight") seek(frame + (e.shiftKey ? 10 : 1));
    else if (key === "ArrowLeft") seek(frame - (e.shiftKey ? 10 : 1));
    else if (key === "k") toggleKeyframe();
    else if (key === "o") toggleOutside();
    else if (key === "n") jump(1);
    else if (key === "p") jump(-1);
    else if (key >= "1" && key <= "4") select("person" + key + ".body");
    else if (key === "b") select("person" + lastPerson + ".body");
    else if (key === "r") select("person" + lastPerson + ".right_hand");
    else if (key === "l") select("person" + lastPerson + ".left_hand");
    else if (key === "x") select("box");
    // Only with the drawing area in focus: a Backspace meant for something else must not
    // take a keyframe away.
    else if ((key === "Delete" || key === "Backspace") && e.target === canvas) {
      var t = track(selected);
      if (t && keyAt(t.keyframes, frame) && editable(selected)) change([{ op: "delete_keyframe", slot: selected, frame: frame }]);
    }
    else if (key === "+" || key === "=") setZoom(zoom * 1.5);
    else if (key === "-") setZoom(zoom / 1.5);
    else if (key === "0") setZoom(1);
    else if (key === "?") { if (help.open) help.close(); else help.showModal(); }
    else handled = false;
    if (handled) e.preventDefault();
  });
  window.addEventListener("beforeunload", function (e) {
    if (queue.length) { e.preventDefault(); e.returnValue = ""; }
  });
  window.addEventListener("resize", render);
  window.addEventListener("online", flush);

  if (READONLY) document.querySelectorAll("#states fieldset").forEach(function (f) { f.disabled = true; });
  var START = parseInt(root.dataset.frame || "0", 10) || 0;
  video.addEventListener("loadeddata", function () { seek(START); }, { once: true });
  load();
})();

// Importing many EyeLink files at once: each dropped file gets a row with its participant
// (guessed from the file name, changeable), its own progress bar and its result. Files are
// sent one after another so a slow link is not split many ways.
(() => {
  const form = document.getElementById("import");
  if (!form) return;
  const csrf = document.querySelector('meta[name="csrf-token"]').content;
  const participants = JSON.parse(document.getElementById("participants").textContent);
  const drop = document.getElementById("drop");
  const input = document.getElementById("files");
  const queue = document.getElementById("queue");
  const pending = [];
  let busy = false;

  const stem = (name) => name.replace(/\.(asc\.gz|asc|gz|txt|xls|tsv)$/i, "");
  const guess = (name) => {
    const s = stem(name).toLowerCase();
    const exact = participants.find((p) => p.code.toLowerCase() === s);
    if (exact) return exact;
    const tokens = s.split(/[^a-z0-9]+/);
    return participants.find((p) => tokens.includes(p.code.toLowerCase()));
  };

  const settings = () => {
    const patterns = form.onset.value.split(",").map((p) => p.trim()).filter(Boolean);
    const s = { eye: form.eye.value };
    if (patterns.length) s.onset = { patterns, fallback_offset_ms: null };
    // How the recordings' interest-area reports find fixations (the defaults of each).
    const method = form.fixations ? form.fixations.value : "";
    if (method === "file") s.fixations = { method };
    if (method === "ivt") s.fixations = { method, velocity_deg_s: 30, min_duration_ms: 100 };
    if (method === "idt") s.fixations = { method, dispersion_deg: 1, min_duration_ms: 100 };
    return JSON.stringify(s);
  };

  const videos = () => Array.from(form.querySelectorAll('input[name="video"]:checked')).map((c) => c.value);

  function row(file) {
    const li = document.createElement("li");
    const name = document.createElement("span");
    name.className = "name";
    name.textContent = file.name;
    const select = document.createElement("select");
    select.setAttribute("aria-label", `Participant for ${file.name}`);
    select.append(new Option("— participant —", ""));
    participants.forEach((p) => select.append(new Option(p.code, p.id)));
    const guessed = guess(file.name);
    if (guessed) select.value = guessed.id;
    const bar = document.createElement("progress");
    bar.max = 100;
    bar.value = 0;
    const status = document.createElement("span");
    status.className = "status";
    const go = document.createElement("button");
    go.type = "button";
    go.textContent = "Import";
    li.append(name, select, bar, status, go);
    queue.append(li);
    const item = { file, li, select, bar, status, go };
    go.addEventListener("click", () => enqueue(item));
    if (guessed) enqueue(item);
    else status.textContent = "Choose the participant, then Import.";
  }

  function enqueue(item) {
    if (!item.select.value) {
      item.status.textContent = "Choose the participant first.";
      return;
    }
    item.go.disabled = true;
    item.select.disabled = true;
    item.status.textContent = "Waiting…";
    pending.push(item);
    next();
  }

  function next() {
    if (busy || pending.length === 0) return;
    busy = true;
    const item = pending.shift();
    const data = new FormData();
    data.append("participant", item.select.value);
    videos().forEach((v) => data.append("video", v));
    data.append("settings", settings());
    data.append("file", item.file);
    const xhr = new XMLHttpRequest();
    xhr.open("POST", form.dataset.api);
    xhr.setRequestHeader("X-CSRF-Token", csrf);
    xhr.responseType = "json";
    xhr.upload.addEventListener("progress", (e) => {
      if (e.lengthComputable) item.bar.value = Math.round((e.loaded / e.total) * 100);
      item.status.textContent = item.bar.value < 100 ? `${item.bar.value}\u00a0%` : "Reading the file…";
    });
    const done = (ok, html) => {
      item.li.className = ok ? "done" : "failed";
      item.status.textContent = "";
      item.status.insertAdjacentHTML("beforeend", html);
      if (!ok) {
        item.go.disabled = false;
        item.select.disabled = false;
      }
      busy = false;
      next();
    };
    const escape = (s) => String(s).replace(/[&<>"']/g, (c) => `&#${c.charCodeAt(0)};`);
    xhr.addEventListener("load", () => {
      const body = xhr.response || {};
      if (xhr.status === 201) {
        item.bar.value = 100;
        const links = body.recordings.map((id) => `<a href="/recordings/${id}">recording ${id}</a>`).join(", ");
        done(true, `Imported: ${links}`);
      } else {
        const message = (body.error && body.error.message) || `HTTP ${xhr.status}`;
        const linked = escape(message).replace(/\/recordings\/(\d+)/g, '<a href="/recordings/$1">/recordings/$1</a>');
        done(false, linked);
      }
    });
    xhr.addEventListener("error", () => done(false, "The connection was lost. Try again."));
    xhr.send(data);
  }

  const add = (files) => Array.from(files).forEach(row);
  input.addEventListener("change", () => {
    add(input.files);
    input.value = "";
  });
  ["dragenter", "dragover"].forEach((t) => drop.addEventListener(t, (e) => { e.preventDefault(); drop.classList.add("over"); }));
  ["dragleave", "drop"].forEach((t) => drop.addEventListener(t, () => drop.classList.remove("over")));
  drop.addEventListener("drop", (e) => { e.preventDefault(); add(e.dataTransfer.files); });
  drop.addEventListener("keydown", (e) => { if (e.key === "Enter" || e.key === " ") { e.preventDefault(); input.click(); } });
})();

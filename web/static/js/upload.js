// Video upload with a progress bar: sends the form to the JSON API and shows how much has
// been sent; on success opens the video's page so the user can confirm its metadata.
// Without JavaScript the same form posts normally.
(() => {
  const form = document.getElementById("upload");
  if (!form) return;
  const csrf = document.querySelector('meta[name="csrf-token"]').content;
  const box = document.getElementById("progress");
  const bar = document.getElementById("progress-bar");
  const text = document.getElementById("progress-text");
  const error = document.getElementById("upload-error");
  const submit = document.getElementById("submit");
  const cancel = document.getElementById("cancel");
  let xhr = null;

  const mib = (n) => (n / 1048576).toFixed(1) + " MiB";
  const fail = (message) => {
    error.textContent = message;
    error.hidden = false;
    box.hidden = true;
    submit.disabled = false;
  };

  form.addEventListener("submit", (event) => {
    event.preventDefault();
    error.hidden = true;
    xhr = new XMLHttpRequest();
    xhr.open("POST", form.dataset.api);
    xhr.setRequestHeader("X-CSRF-Token", csrf);
    xhr.responseType = "json";
    xhr.upload.addEventListener("progress", (e) => {
      if (!e.lengthComputable) return;
      bar.value = Math.round((e.loaded / e.total) * 100);
      text.textContent = `${mib(e.loaded)} of ${mib(e.total)} (${bar.value} %)`;
    });
    xhr.addEventListener("load", () => {
      if (xhr.status === 201 && xhr.response) {
        text.textContent = "Done. Opening the video…";
        window.location.assign(`/videos/${xhr.response.id}`);
      } else {
        const body = xhr.response;
        fail((body && body.error && body.error.message) || `Upload failed (HTTP ${xhr.status}).`);
      }
    });
    xhr.addEventListener("error", () => fail("The connection was lost during the upload. Try again."));
    xhr.addEventListener("abort", () => fail("Upload cancelled."));
    box.hidden = false;
    submit.disabled = true;
    bar.value = 0;
    text.textContent = "Starting…";
    xhr.send(new FormData(form));
  });

  cancel.addEventListener("click", () => xhr && xhr.abort());
})();

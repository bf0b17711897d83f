// Small behaviours every page shares.
// Asks before a form marked data-confirm (deleting, revoking) is sent.
document.addEventListener("submit", (event) => {
  const message = event.target.dataset && event.target.dataset.confirm;
  if (message && !window.confirm(message)) event.preventDefault();
});

// A link shown as a whole address (data-full-url): the server knows its path, the browser
// the address it was reached at. A button with data-copy copies the text of its target.
document.addEventListener("DOMContentLoaded", () => {
  document.querySelectorAll("[data-full-url]").forEach((a) => {
    a.textContent = new URL(a.getAttribute("href"), location.href).href;
  });
  document.querySelectorAll("button[data-copy]").forEach((button) => {
    button.hidden = !navigator.clipboard;
    button.addEventListener("click", () => {
      const target = document.getElementById(button.dataset.copy);
      navigator.clipboard.writeText(target.textContent.trim()).then(() => {
        button.textContent = "Copied";
        setTimeout(() => { button.textContent = "Copy"; }, 2000);
      });
    });
  });
});

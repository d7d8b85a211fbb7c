// Index page: filter the furniture grid by split, class and text.
(function () {
  "use strict";
  const split = document.getElementById("f-split");
  const cls = document.getElementById("f-class");
  const text = document.getElementById("f-text");
  const count = document.getElementById("f-count");
  const cards = document.querySelectorAll("#grid .card");

  function apply() {
    const q = text.value.trim().toLowerCase();
    let n = 0;
    Array.prototype.forEach.call(cards, function (c) {
      const ok =
        (!split.value || c.dataset.split === split.value) &&
        (!cls.value || c.dataset.class === cls.value) &&
        (!q || c.dataset.text.toLowerCase().indexOf(q) >= 0);
      c.hidden = !ok;
      if (ok) n++;
    });
    count.textContent = n + " of " + cards.length + " shown";
  }
  [split, cls].forEach(function (e) { e.addEventListener("change", apply); });
  text.addEventListener("input", apply);
  apply();
  document.body.dataset.ready = "1";
})();

// Furniture page: filter the states by kind and error family, show a state's cloud.
(function () {
  "use strict";
  const states = JSON.parse(document.getElementById("states-data").textContent);
  const page = JSON.parse(document.getElementById("page-data").textContent);
  const byId = {};
  states.concat(page.extra).forEach(function (s) { byId[s.id] = s; });
  const form = document.getElementById("filters");
  const grid = document.getElementById("states");
  const more = document.getElementById("more");
  const count = document.getElementById("count");
  const info = document.getElementById("viewer-info");
  const PAGE = 60;
  let shown = PAGE;
  let matched = [];
  let selected = null;
  const viewer = new A2D.Viewer(document.getElementById("viewer"), page.azimuth);

  function el(tag, cls, text) {
    const e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined) e.textContent = text;
    return e;
  }

  function checked(name) {
    return Array.prototype.filter
      .call(form.querySelectorAll('input[name="' + name + '"]'), function (i) { return i.checked; })
      .map(function (i) { return i.value; });
  }

  // a misassembled state passes when one of its error families is ticked
  function passes(s, kinds, fams, drawnOnly) {
    if (kinds.indexOf(s.kind) < 0) return false;
    if (drawnOnly && !s.drawn) return false;
    if (s.kind === "misassembled") return s.families.some(function (f) { return fams.indexOf(f) >= 0; });
    return true;
  }

  function card(s) {
    const b = el("button", "card state k-" + s.kind + (s.id === selected ? " selected" : ""));
    b.type = "button";
    b.dataset.state = s.id;
    if (s.drawn) {
      const img = el("img");
      img.src = "states/" + s.id + ".png";
      img.alt = s.kind + " state " + s.short;
      img.width = 160;
      img.height = 160;
      img.loading = "lazy";
      b.appendChild(img);
    }
    b.appendChild(el("div", "name", s.short));
    const tags = el("div", "tags");
    tags.appendChild(el("span", "tag kind", s.kind));
    tags.appendChild(el("span", "tag", s.n_placed + " placed"));
    s.families.forEach(function (f) { tags.appendChild(el("span", "tag fam", f.replace("_", " "))); });
    b.appendChild(tags);
    return b;
  }

  function render() {
    grid.textContent = "";
    const frag = document.createDocumentFragment();
    matched.slice(0, shown).forEach(function (s) { frag.appendChild(card(s)); });
    grid.appendChild(frag);
    more.hidden = matched.length <= shown;
    more.textContent = "show " + Math.min(PAGE, matched.length - shown) + " more";
    const drawn = matched.filter(function (s) { return s.drawn; }).length;
    count.textContent = matched.length + " of " + states.length + " states match (" + drawn + " drawn)";
  }

  function apply() {
    const kinds = checked("kind"), fams = checked("family");
    const drawnOnly = document.getElementById("drawn-only").checked;
    matched = states.filter(function (s) { return passes(s, kinds, fams, drawnOnly); });
    shown = PAGE;
    render();
  }

  function select(id) {
    const s = byId[id];
    if (!s) return;
    selected = id;
    Array.prototype.forEach.call(document.querySelectorAll(".selected"), function (e) { e.classList.remove("selected"); });
    Array.prototype.forEach.call(document.querySelectorAll('[data-state="' + id + '"]'), function (e) { e.classList.add("selected"); });
    info.textContent = "";
    info.appendChild(el("div", "name", s.id));
    const parts = "parts placed: " + s.placed.join(", ") + (s.wrong.length ? " · wrong: " + s.wrong.join(", ") : "");
    info.appendChild(el("div", "k-" + s.kind, s.kind + (s.families.length ? " (" + s.families.join(", ").replace(/_/g, " ") + ")" : "")));
    info.appendChild(el("div", "meta", parts));
    if (page.extra.indexOf(s) >= 0) {
      info.appendChild(el("div", "hint", "An assembly-order state outside the states table (its cloud is from the MCAP file)."));
    }
    if (!s.drawn) {
      info.appendChild(el("div", "hint", "Not in the drawn sample: its cloud is in the dataset's pointclouds/, not in this site."));
      document.body.dataset.ready = "1";
      return;
    }
    if (!viewer.ok) { document.body.dataset.ready = "1"; return; }
    A2D.loadCloud("clouds/" + id + ".js", id, function (pts) {
      if (selected !== id) return;
      if (pts) viewer.show(pts);
      else info.appendChild(el("div", "hint", "clouds/" + id + ".js is missing from the site."));
      document.body.dataset.ready = "1";
    });
  }

  form.addEventListener("change", apply);
  more.addEventListener("click", function () { shown += PAGE; render(); });
  document.addEventListener("click", function (e) {
    const b = e.target.closest && e.target.closest("[data-state]");
    if (b) {
      history.replaceState(null, "", "#" + b.dataset.state);
      select(b.dataset.state);
    }
  });

  // counts beside each filter: all states of the furniture
  Array.prototype.forEach.call(form.querySelectorAll("[data-kind]"), function (e) {
    e.textContent = states.filter(function (s) { return s.kind === e.dataset.kind; }).length;
  });
  Array.prototype.forEach.call(form.querySelectorAll("[data-family]"), function (e) {
    e.textContent = states.filter(function (s) { return s.families.indexOf(e.dataset.family) >= 0; }).length;
  });
  apply();
  const wanted = decodeURIComponent(location.hash.slice(1));
  select(byId[wanted] ? wanted : page.default);
})();

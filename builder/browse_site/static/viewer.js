// Point-cloud viewer of the dataset browser: three.js (static/three-points.min.js,
// a pinned, bundled build) with OrbitControls. Clouds arrive as classic scripts
// (clouds/<state>.js calling A2D.cloud) because file:// pages cannot fetch.
(function () {
  "use strict";
  const A2D = (window.A2D = window.A2D || {});
  const pending = {};

  A2D.cloud = function (id, b64) {
    const bin = atob(b64);
    const bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    const cb = pending[id];
    delete pending[id];
    if (cb) cb(new Float32Array(bytes.buffer));
  };

  A2D.loadCloud = function (url, id, cb) {
    pending[id] = cb;
    const s = document.createElement("script");
    s.src = url;
    s.onload = function () { s.remove(); };
    s.onerror = function () { s.remove(); delete pending[id]; cb(null); };
    document.head.appendChild(s);
  };

  function webgl() {
    try {
      const c = document.createElement("canvas");
      return !!(window.WebGLRenderingContext && (c.getContext("webgl2") || c.getContext("webgl")));
    } catch (e) {
      return false;
    }
  }

  // height (z) to a blue -> orange ramp
  function ramp(t, out, k) {
    out[k] = 0.15 + 0.8 * t;
    out[k + 1] = 0.35 + 0.25 * Math.sin(Math.PI * t);
    out[k + 2] = 0.85 - 0.7 * t;
  }

  // azimuth: degrees from +x towards +y, as the drawings' camera
  A2D.Viewer = function (el, azimuth) {
    this.el = el;
    this.ok = typeof THREE !== "undefined" && webgl();
    if (!this.ok) {
      el.innerHTML = '<p class="hint">WebGL is not available in this browser, so the point cloud cannot be shown.</p>';
      return;
    }
    el.innerHTML = "";
    const w = el.clientWidth || 400, h = el.clientHeight || 400;
    const r = (this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true }));
    r.setPixelRatio(window.devicePixelRatio || 1);
    r.setSize(w, h);
    el.appendChild(r.domElement);
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0xffffff);
    const cam = (this.camera = new THREE.PerspectiveCamera(35, w / h, 0.01, 100));
    cam.up.set(0, 0, 1); // the dataset's frame is +z up
    // the drawings' camera direction (elevation 27.94 deg), at a distance where the sphere
    // bounding any normalized furniture (radius 0.433 m) fits the 35 deg field of view
    const a = ((azimuth === undefined ? 30 : azimuth) * Math.PI) / 180, e = 0.4877, d = 1.55;
    cam.position.set(d * Math.cos(e) * Math.cos(a), d * Math.cos(e) * Math.sin(a), d * Math.sin(e));
    this.controls = new THREE.OrbitControls(cam, r.domElement);
    this.controls.target.set(0, 0, 0);
    this.controls.update();
    this.grid = new THREE.GridHelper(1, 10, 0xbbbbbb, 0xe2e2e2);
    this.grid.rotation.x = Math.PI / 2; // GridHelper lies in xz; the floor is xy
    this.scene.add(this.grid);
    this.points = null;
    const self = this;
    this.controls.addEventListener("change", function () { self.draw(); });
    if (window.ResizeObserver) {
      new ResizeObserver(function () { self.resize(); }).observe(el);
    }
    this.draw();
  };

  A2D.Viewer.prototype.resize = function () {
    if (!this.ok) return;
    const w = this.el.clientWidth, h = this.el.clientHeight;
    if (!w || !h) return;
    this.renderer.setSize(w, h);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.draw();
  };

  A2D.Viewer.prototype.draw = function () {
    if (this.ok) this.renderer.render(this.scene, this.camera);
  };

  // pts: Float32Array of x y z triples (normalized frame, metres)
  A2D.Viewer.prototype.show = function (pts) {
    if (!this.ok) return;
    if (this.points) {
      this.scene.remove(this.points);
      this.points.geometry.dispose();
      this.points.material.dispose();
    }
    let lo = Infinity, hi = -Infinity;
    for (let i = 2; i < pts.length; i += 3) { lo = Math.min(lo, pts[i]); hi = Math.max(hi, pts[i]); }
    const colors = new Float32Array(pts.length);
    for (let i = 0; i < pts.length; i += 3) ramp(hi > lo ? (pts[i + 2] - lo) / (hi - lo) : 0.5, colors, i);
    const g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.Float32BufferAttribute(pts, 3));
    g.setAttribute("color", new THREE.Float32BufferAttribute(colors, 3));
    const m = new THREE.PointsMaterial({ size: 0.011, vertexColors: true, sizeAttenuation: true });
    this.points = new THREE.Points(g, m);
    this.scene.add(this.points);
    // the floor grid sits just under the state's lowest point
    this.grid.position.z = lo - 0.002;
    this.draw();
  };
})();

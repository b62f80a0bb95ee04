// shapecast's browser viewer: the bodies of one or more clips in WebGL2, with a timeline to play
// and scrub. The data (shapecast.rendering.web) sits in <script id="shapecast-data">: numeric
// arrays as base64 blobs, bodies either skinned here (the mannequin: rest vertices, per-vertex
// joints and weights, per-frame joint affines) or baked (per-frame vertices as int16 offsets from
// a per-frame origin). No network, no libraries.
"use strict";

(function () {
  const DATA = JSON.parse(document.getElementById("shapecast-data").textContent);
  const TYPES = { float32: Float32Array, int16: Int16Array, uint8: Uint8Array, uint16: Uint16Array, uint32: Uint32Array };
  const blobCache = new Map();

  function array(ref) {
    // {blob, dtype, shape} -> a typed array over the decoded bytes (decoded once per blob).
    let bytes = blobCache.get(ref.blob);
    if (!bytes) {
      const text = atob(DATA.blobs[ref.blob]);
      bytes = new Uint8Array(text.length);
      for (let i = 0; i < text.length; i++) bytes[i] = text.charCodeAt(i);
      blobCache.set(ref.blob, bytes);
    }
    const T = TYPES[ref.dtype];
    return new T(bytes.buffer, bytes.byteOffset, bytes.byteLength / T.BYTES_PER_ELEMENT);
  }

  // --- WebGL ------------------------------------------------------------------------------------
  const canvas = document.getElementById("view");
  const gl = canvas.getContext("webgl2", { antialias: true, premultipliedAlpha: false, preserveDrawingBuffer: true });
  if (!gl) {
    document.getElementById("status").textContent = "this browser has no WebGL2";
    return;
  }

  function program(vs, fs) {
    const p = gl.createProgram();
    for (const [type, src] of [[gl.VERTEX_SHADER, vs], [gl.FRAGMENT_SHADER, fs]]) {
      const s = gl.createShader(type);
      gl.shaderSource(s, src);
      gl.compileShader(s);
      if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
      gl.attachShader(p, s);
    }
    gl.linkProgram(p);
    if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
    const u = {};
    for (let i = 0; i < gl.getProgramParameter(p, gl.ACTIVE_UNIFORMS); i++) {
      const name = gl.getActiveUniform(p, i).name.replace(/\[0\]$/, "");
      u[name] = gl.getUniformLocation(p, name);
    }
    return { p, u };
  }

  // The offscreen renderer's shading (rendering/scene.py shade_vertices): sky/ground ambient, a
  // Lambert key light and a small highlight.
  const bodyProgram = program(
    `#version 300 es
    in vec3 position; in vec3 normal;
    uniform mat4 viewProj; uniform vec3 offset;
    out vec3 vNormal; out vec3 vWorld;
    void main() { vWorld = position + offset; vNormal = normal; gl_Position = viewProj * vec4(vWorld, 1.0); }`,
    `#version 300 es
    precision highp float;
    in vec3 vNormal; in vec3 vWorld;
    uniform vec3 albedo; uniform float alpha; uniform vec3 light; uniform vec3 eye;
    out vec4 colour;
    void main() {
      vec3 n = normalize(vNormal);
      vec3 view = normalize(eye - vWorld);
      if (dot(n, view) < 0.0) n = -n;
      float diffuse = max(dot(n, light), 0.0);
      float sky = (0.5 + 0.5 * n.y) * 0.30 + 0.18;
      float spec = pow(max(dot(n, normalize(light + view)), 0.0), 24.0) * 0.18;
      colour = vec4(clamp(albedo * (sky + 0.62 * diffuse) + spec, 0.0, 1.0), alpha);
    }`
  );
  // A checkered floor (0.5 m tiles) fading into the background, with a soft round shadow under
  // each body.
  const floorProgram = program(
    `#version 300 es
    in vec2 corner;
    uniform mat4 viewProj; uniform vec3 centre; uniform float floorY;
    out vec2 vXZ;
    void main() { vXZ = centre.xz + corner * 40.0; gl_Position = viewProj * vec4(vXZ.x, floorY, vXZ.y, 1.0); }`,
    `#version 300 es
    precision highp float;
    in vec2 vXZ;
    uniform vec3 centre; uniform vec3 shadows[16]; uniform int numShadows;
    uniform vec3 lightTile; uniform vec3 darkTile; uniform vec3 background;
    out vec4 colour;
    void main() {
      vec2 p = vXZ / 0.5;
      vec2 w = max(fwidth(p), vec2(1e-4));
      vec2 i = 2.0 * (abs(fract((p - 0.5 * w) * 0.5) - 0.5) - abs(fract((p + 0.5 * w) * 0.5) - 0.5)) / w;
      float dark = 0.5 - 0.5 * i.x * i.y;
      vec3 c = mix(lightTile, darkTile, dark);
      float shade = 1.0;
      for (int k = 0; k < 16; k++) {
        if (k >= numShadows) break;
        float d = length(vXZ - shadows[k].xy) / shadows[k].z;
        shade *= 1.0 - 0.45 * exp(-2.5 * d * d);
      }
      float fade = pow(clamp(1.0 - (length(vXZ - centre.xz) - 4.0) / 8.0, 0.0, 1.0), 1.5);
      colour = vec4(mix(background, c * shade, fade), 1.0);
    }`
  );

  const floorBuffer = gl.createBuffer();
  gl.bindBuffer(gl.ARRAY_BUFFER, floorBuffer);
  gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([-1, -1, 1, -1, -1, 1, 1, 1]), gl.STATIC_DRAW);

  // --- bodies -----------------------------------------------------------------------------------
  function restNormals(rest, faces) {
    // Area-weighted vertex normals of the rest mesh (the renderer's vertex_normals).
    const n = new Float32Array(rest.length);
    accumulateNormals(rest, faces, n);
    return n;
  }

  function accumulateNormals(v, faces, n) {
    n.fill(0);
    for (let f = 0; f < faces.length; f += 3) {
      const a = 3 * faces[f], b = 3 * faces[f + 1], c = 3 * faces[f + 2];
      const ux = v[b] - v[a], uy = v[b + 1] - v[a + 1], uz = v[b + 2] - v[a + 2];
      const wx = v[c] - v[a], wy = v[c + 1] - v[a + 1], wz = v[c + 2] - v[a + 2];
      const nx = uy * wz - uz * wy, ny = uz * wx - ux * wz, nz = ux * wy - uy * wx;
      for (const k of [a, b, c]) { n[k] += nx; n[k + 1] += ny; n[k + 2] += nz; }
    }
    for (let k = 0; k < n.length; k += 3) {
      const l = Math.hypot(n[k], n[k + 1], n[k + 2]) || 1;
      n[k] /= l; n[k + 1] /= l; n[k + 2] /= l;
    }
  }

  class Body {
    constructor(spec) {
      this.spec = spec;
      this.name = spec.name;
      this.colour = spec.colour;
      this.observedColour = spec.observed_colour;
      this.alpha = spec.alpha;
      this.offset = spec.offset;
      this.predicted = array(spec.predicted);
      this.root = array(spec.root);
      this.visible = true;
      const mesh = spec.mesh;
      this.faces = array(mesh.faces);
      this.skinned = mesh.kind === "skinned";
      if (this.skinned) {
        this.rest = array(mesh.rest);
        this.restN = restNormals(this.rest, this.faces);
        this.ptr = array(mesh.ptr);
        this.joint = array(mesh.joint);
        this.weight = array(mesh.weight);
        this.affine = array(spec.affine);
        this.numJoints = spec.affine.shape[1];
      } else {
        this.origin = array(spec.origin);
        this.offsets = array(spec.offsets);
        this.scale = spec.offset_scale;
      }
      this.numVertices = (this.skinned ? this.rest.length : this.offsets.length / spec.offsets.shape[0]) / 3;
      this.v = new Float32Array(3 * this.numVertices);
      this.n = new Float32Array(3 * this.numVertices);
      this.vao = gl.createVertexArray();
      gl.bindVertexArray(this.vao);
      this.vbo = gl.createBuffer();
      this.nbo = gl.createBuffer();
      for (const [buffer, name] of [[this.vbo, "position"], [this.nbo, "normal"]]) {
        gl.bindBuffer(gl.ARRAY_BUFFER, buffer);
        gl.bufferData(gl.ARRAY_BUFFER, this.v.byteLength, gl.DYNAMIC_DRAW);
        const loc = gl.getAttribLocation(bodyProgram.p, name);
        gl.enableVertexAttribArray(loc);
        gl.vertexAttribPointer(loc, 3, gl.FLOAT, false, 0, 0);
      }
      this.ibo = gl.createBuffer();
      gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, this.ibo);
      gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, this.faces, gl.STATIC_DRAW);
      this.indexType = this.faces instanceof Uint16Array ? gl.UNSIGNED_SHORT : gl.UNSIGNED_INT;
      gl.bindVertexArray(null);
      this.frame = -1;
    }

    pose(t) {
      // Vertices and normals of frame t into the GPU buffers.
      if (t === this.frame) return;
      this.frame = t;
      const v = this.v, n = this.n;
      if (this.skinned) {
        // Linear blend skinning, as body/mesh.py: v = sum_k w_k (R_k s + t_k); normals turned by the blend.
        const A = this.affine, base = t * this.numJoints * 12, rest = this.rest, rn = this.restN;
        for (let i = 0; i < this.numVertices; i++) {
          const sx = rest[3 * i], sy = rest[3 * i + 1], sz = rest[3 * i + 2];
          const mx = rn[3 * i], my = rn[3 * i + 1], mz = rn[3 * i + 2];
          let px = 0, py = 0, pz = 0, qx = 0, qy = 0, qz = 0;
          for (let k = this.ptr[i]; k < this.ptr[i + 1]; k++) {
            const w = this.weight[k], a = base + 12 * this.joint[k];
            px += w * (A[a] * sx + A[a + 1] * sy + A[a + 2] * sz + A[a + 3]);
            py += w * (A[a + 4] * sx + A[a + 5] * sy + A[a + 6] * sz + A[a + 7]);
            pz += w * (A[a + 8] * sx + A[a + 9] * sy + A[a + 10] * sz + A[a + 11]);
            qx += w * (A[a] * mx + A[a + 1] * my + A[a + 2] * mz);
            qy += w * (A[a + 4] * mx + A[a + 5] * my + A[a + 6] * mz);
            qz += w * (A[a + 8] * mx + A[a + 9] * my + A[a + 10] * mz);
          }
          const l = Math.hypot(qx, qy, qz) || 1;
          v[3 * i] = px; v[3 * i + 1] = py; v[3 * i + 2] = pz;
          n[3 * i] = qx / l; n[3 * i + 1] = qy / l; n[3 * i + 2] = qz / l;
        }
      } else {
        const o = this.offsets, base = t * 3 * this.numVertices, s = this.scale;
        const ox = this.origin[3 * t], oy = this.origin[3 * t + 1], oz = this.origin[3 * t + 2];
        for (let i = 0; i < this.numVertices; i++) {
          v[3 * i] = ox + s * o[base + 3 * i];
          v[3 * i + 1] = oy + s * o[base + 3 * i + 1];
          v[3 * i + 2] = oz + s * o[base + 3 * i + 2];
        }
        accumulateNormals(v, this.faces, n);
      }
      gl.bindBuffer(gl.ARRAY_BUFFER, this.vbo);
      gl.bufferSubData(gl.ARRAY_BUFFER, 0, v);
      gl.bindBuffer(gl.ARRAY_BUFFER, this.nbo);
      gl.bufferSubData(gl.ARRAY_BUFFER, 0, n);
    }

    rootAt(t) {
      return [this.root[3 * t] + this.offset[0], this.root[3 * t + 1] + this.offset[1], this.root[3 * t + 2] + this.offset[2]];
    }
  }

  // --- matrices ---------------------------------------------------------------------------------
  function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
  function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
  function unit(a) { const l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l, a[2] / l]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

  function viewProjection(eye, target, aspect) {
    // Column-major perspective(35 deg) * lookAt, for WebGL.
    const f = unit(sub(target, eye)), r = unit(cross(f, [0, 1, 0])), u = cross(r, f);
    const near = 0.05, far = 100, c = 1 / Math.tan((35 * Math.PI) / 360);
    const view = [r[0], u[0], -f[0], 0, r[1], u[1], -f[1], 0, r[2], u[2], -f[2], 0, -dot(r, eye), -dot(u, eye), dot(f, eye), 1];
    const proj = [c / aspect, 0, 0, 0, 0, c, 0, 0, 0, 0, (far + near) / (near - far), -1, 0, 0, (2 * far * near) / (near - far), 0];
    const out = new Float32Array(16);
    for (let col = 0; col < 4; col++)
      for (let row = 0; row < 4; row++) {
        let s = 0;
        for (let k = 0; k < 4; k++) s += proj[k * 4 + row] * view[col * 4 + k];
        out[col * 4 + row] = s;
      }
    return out;
  }

  // --- state and UI -----------------------------------------------------------------------------
  const ui = {
    play: document.getElementById("play"), slider: document.getElementById("timeline"), status: document.getElementById("status"),
    legend: document.getElementById("legend"), scenes: document.getElementById("scenes"), speed: document.getElementById("speed"),
    follow: document.getElementById("follow"), title: document.getElementById("title"),
  };
  const rgb = (c) => `rgb(${c.map((x) => Math.round(255 * x)).join(",")})`;
  let scene = null, bodies = [], frame = 0, playing = true, clock = 0, last = null, dirty = true;
  const cam = { azimuth: 0, elevation: 0.22, distance: 4, target: [0, 0.9, 0] };

  function load(index) {
    for (const b of bodies) { gl.deleteBuffer(b.vbo); gl.deleteBuffer(b.nbo); gl.deleteBuffer(b.ibo); gl.deleteVertexArray(b.vao); }
    scene = DATA.scenes[index];
    bodies = scene.bodies.map((spec) => new Body(spec));
    frame = 0; clock = 0;
    ui.title.textContent = scene.title;
    ui.slider.max = scene.frames - 1;
    const n = scene.observed;
    const grey = rgb(DATA.observed_colour), lit = rgb(scene.bodies[0].colour);
    const firstPredicted = n === null ? 0 : scene.source_frames.filter((f) => f < n).length;
    const cut = (100 * firstPredicted) / Math.max(scene.frames, 1);
    // The track: observed frames grey, predicted frames in the reference's future colour.
    ui.slider.style.background = n === null ? lit : `linear-gradient(to right, ${grey} 0%, ${grey} ${cut}%, ${lit} ${cut}%, ${lit} 100%)`;
    ui.legend.innerHTML = "";
    const named = new Map();
    bodies.forEach((b) => { if (!named.has(b.name)) named.set(b.name, []); named.get(b.name).push(b); });
    for (const [name, group] of named) {
      const row = document.createElement("label");
      const box = document.createElement("input");
      box.type = "checkbox"; box.checked = true;
      box.onchange = () => { group.forEach((b) => (b.visible = box.checked)); dirty = true; };
      const swatch = document.createElement("span");
      swatch.className = "swatch"; swatch.style.background = rgb(group[0].colour);
      row.append(box, swatch, document.createTextNode(group.length > 1 ? `${name} (${group.length})` : name));
      ui.legend.append(row);
    }
    // Camera: azimuth_deg to the left of the reference's facing, framing every body.
    const face = scene.facing, az = Math.atan2(face[0], face[2]) + (scene.azimuth_deg * Math.PI) / 180;
    cam.azimuth = az;
    const spread = Math.max(...bodies.map((b) => Math.hypot(b.offset[0], b.offset[2])), 0);
    cam.distance = 4.2 + 1.2 * spread;
    cam.target = centre(0);
    dirty = true;
  }

  function centre(t) {
    // The mean root of the bodies the legend shows, at chest height.
    const shown = bodies.filter((b) => b.visible);
    const c = [0, 0, 0];
    for (const b of shown) { const r = b.rootAt(t); c[0] += r[0]; c[2] += r[2]; }
    const k = Math.max(shown.length, 1);
    return [c[0] / k, scene.floor_y + 0.9, c[2] / k];
  }

  function statusText(t) {
    // Frame numbers and times of the motion itself (--frames / --fps show some of its frames).
    const n = scene.observed, src = scene.source_frames[t], ms = (x) => `${Math.round((x / scene.fps) * 1000)} ms`;
    const head = `frame ${src} · ${ms(src)}`;
    if (n === null) return [head, null];
    return src < n ? [`${head} · observed`, DATA.observed_colour] : [`${head} · predicted +${ms(src - n + 1)}`, scene.bodies[0].colour];
  }

  function draw() {
    const w = canvas.clientWidth, h = canvas.clientHeight, dpr = window.devicePixelRatio || 1;
    if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
      canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
    }
    gl.viewport(0, 0, canvas.width, canvas.height);
    gl.clearColor(0, 0, 0, 0);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    if (ui.follow.checked) cam.target = centre(frame);
    const t = cam.target, ce = Math.cos(cam.elevation);
    const eye = [t[0] + cam.distance * ce * Math.sin(cam.azimuth), t[1] + cam.distance * Math.sin(cam.elevation), t[2] + cam.distance * ce * Math.cos(cam.azimuth)];
    const vp = viewProjection(eye, t, canvas.width / Math.max(canvas.height, 1));
    // The key light: above, to the left of and behind the camera (scene.py's KEY_LIGHT_CAMERA).
    const f = unit(sub(t, eye)), r = unit(cross(f, [0, 1, 0])), u = cross(r, f);
    const light = unit([-0.45 * r[0] + 0.8 * u[0] - 0.4 * f[0], -0.45 * r[1] + 0.8 * u[1] - 0.4 * f[1], -0.45 * r[2] + 0.8 * u[2] - 0.4 * f[2]]);

    const predictedNow = (b) => b.predicted[frame] > 0;
    // Overlaid (and sampled): the predictions' observed frames are the reference's, drawn once.
    const shown = bodies.filter((b, j) => b.visible && (!scene.overlay || j === 0 || predictedNow(b)));

    gl.enable(gl.DEPTH_TEST);
    gl.disable(gl.BLEND);
    gl.useProgram(floorProgram.p);
    const shadows = [];
    for (const b of shown.slice(0, 16)) { const p = b.rootAt(frame); shadows.push(p[0], p[2], 0.35); }
    gl.uniformMatrix4fv(floorProgram.u.viewProj, false, vp);
    gl.uniform3fv(floorProgram.u.centre, t);
    gl.uniform1f(floorProgram.u.floorY, scene.floor_y);
    if (shadows.length) gl.uniform3fv(floorProgram.u.shadows, new Float32Array(shadows));
    gl.uniform1i(floorProgram.u.numShadows, shadows.length / 3);
    gl.uniform3fv(floorProgram.u.lightTile, DATA.floor_light);
    gl.uniform3fv(floorProgram.u.darkTile, DATA.floor_dark);
    gl.uniform3fv(floorProgram.u.background, DATA.background_bottom);
    const loc = gl.getAttribLocation(floorProgram.p, "corner");
    gl.bindBuffer(gl.ARRAY_BUFFER, floorBuffer);
    gl.enableVertexAttribArray(loc);
    gl.vertexAttribPointer(loc, 2, gl.FLOAT, false, 0, 0);
    gl.depthMask(false);
    gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
    gl.disableVertexAttribArray(loc);
    gl.depthMask(true);

    gl.useProgram(bodyProgram.p);
    gl.uniformMatrix4fv(bodyProgram.u.viewProj, false, vp);
    gl.uniform3fv(bodyProgram.u.light, light);
    gl.uniform3fv(bodyProgram.u.eye, eye);
    const opaque = shown.filter((b) => b.alpha >= 1 || !predictedNow(b));
    const clear = shown.filter((b) => !opaque.includes(b));
    const dist = (b) => { const p = b.rootAt(frame); return -Math.hypot(p[0] - eye[0], p[2] - eye[2]); };
    clear.sort((a, b) => dist(a) - dist(b)); // farthest first
    for (const [group, blend] of [[opaque, false], [clear, true]]) {
      if (blend) { gl.enable(gl.BLEND); gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA); gl.depthMask(false); }
      for (const b of group) {
        b.pose(frame);
        gl.uniform3fv(bodyProgram.u.offset, b.offset);
        gl.uniform3fv(bodyProgram.u.albedo, predictedNow(b) ? b.colour : b.observedColour);
        gl.uniform1f(bodyProgram.u.alpha, predictedNow(b) ? b.alpha : 1.0);
        gl.bindVertexArray(b.vao);
        gl.drawElements(gl.TRIANGLES, b.faces.length, b.indexType, 0);
      }
    }
    gl.bindVertexArray(null);
    gl.depthMask(true);
    const [text, colour] = statusText(frame);
    ui.status.textContent = text;
    ui.status.style.color = colour ? rgb(colour.map((x) => 0.8 * x)) : "";
    ui.slider.value = frame;
    document.body.dataset.frame = frame;
    document.body.dataset.ready = "1";
  }

  function tick(now) {
    if (playing && last !== null) {
      clock += ((now - last) / 1000) * Number(ui.speed.value);
      const t = Math.floor(clock * scene.rate) % scene.frames;
      if (t !== frame) { frame = t; dirty = true; }
    }
    last = now;
    if (dirty) { dirty = false; draw(); }
    requestAnimationFrame(tick);
  }

  function setPlaying(on) { playing = on; ui.play.textContent = on ? "\u275a\u275a" : "\u25b6"; last = null; clock = frame / scene.rate; }
  function seek(t) { frame = Math.max(0, Math.min(scene.frames - 1, t)); clock = frame / scene.rate; dirty = true; }

  ui.play.onclick = () => setPlaying(!playing);
  ui.slider.oninput = () => { setPlaying(false); seek(Number(ui.slider.value)); };
  ui.follow.onchange = () => (dirty = true);
  window.addEventListener("resize", () => (dirty = true));
  window.addEventListener("keydown", (e) => {
    if (e.key === " ") { setPlaying(!playing); e.preventDefault(); }
    if (e.key === "ArrowRight" || e.key === "ArrowLeft") { setPlaying(false); seek(frame + (e.key === "ArrowRight" ? 1 : -1)); }
  });
  let drag = null;
  canvas.addEventListener("pointerdown", (e) => { drag = { x: e.clientX, y: e.clientY, pan: e.button !== 0 || e.shiftKey }; canvas.setPointerCapture(e.pointerId); });
  canvas.addEventListener("pointerup", () => (drag = null));
  canvas.addEventListener("contextmenu", (e) => e.preventDefault());
  canvas.addEventListener("pointermove", (e) => {
    if (!drag) return;
    const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    if (drag.pan) {
      // Pan along the floor: the camera stops following.
      ui.follow.checked = false;
      const k = cam.distance / canvas.clientHeight, s = Math.sin(cam.azimuth), c = Math.cos(cam.azimuth);
      cam.target = [cam.target[0] - k * (dx * c - dy * s), cam.target[1], cam.target[2] - k * (-dx * s - dy * c)];
    } else {
      cam.azimuth -= dx * 0.008;
      cam.elevation = Math.max(-0.1, Math.min(1.45, cam.elevation + dy * 0.006));
    }
    dirty = true;
  });
  canvas.addEventListener("wheel", (e) => { cam.distance = Math.max(0.8, Math.min(30, cam.distance * Math.exp(e.deltaY * 0.001))); dirty = true; e.preventDefault(); }, { passive: false });

  if (DATA.scenes.length > 1) {
    DATA.scenes.forEach((s, i) => ui.scenes.add(new Option(s.title, i)));
    ui.scenes.onchange = () => load(Number(ui.scenes.value));
  } else {
    ui.scenes.style.display = "none";
  }
  load(0);
  // ?frame=N: open paused at frame N (a fixed picture: screenshots, links to one moment).
  const query = new URLSearchParams(window.location.search);
  setPlaying(DATA.autoplay && !query.has("frame"));
  if (query.has("frame")) seek(Number(query.get("frame")) || 0);
  requestAnimationFrame(tick);
})();

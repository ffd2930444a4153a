// rig2wave web app: vanilla JS, no external assets. The editor canvas shows the drawing at its own pixel size
// (scaled by CSS); mask layers live in offscreen canvases whose alpha is the mask (255 = set).
"use strict";

const LAYERS = ["mask", "hair_front", "sdi_front", "sdi_back"];
const LAYER_RGB = { mask: [0, 120, 255], hair_front: [160, 90, 20], sdi_front: [255, 0, 140], sdi_back: [120, 0, 255] };
const LAYER_ALPHA = { mask: 0.16, hair_front: 0.45, sdi_front: 0.45, sdi_back: 0.35 };

const app = {
  W: 0, H: 0, joints: {}, parents: {}, layers: {}, dirty: {}, images: {}, paint: null, painted: false,
  selected: null, dragging: null, stroking: false, last: null, job: null, poll: null, run: 0, turn: 0,
};
window.app = app;

const $ = (id) => document.getElementById(id);

function message(text, ok) {
  const m = $("message");
  if (!text) { m.hidden = true; m.textContent = ""; return; }
  m.textContent = text;
  m.className = ok ? "message ok" : "message";
  m.hidden = false;
}

async function api(path, opts) {
  let r;
  try {
    r = await fetch(path, Object.assign({ credentials: "same-origin" }, opts || {}));
  } catch (e) {
    throw new Error("the rig2wave server does not answer; is 'rig2wave ui' still running?");
  }
  let data = null;
  try { data = await r.json(); } catch (e) { data = null; }
  if (!r.ok) throw new Error((data && data.error) || `request failed (HTTP ${r.status})`);
  return data;
}

function loadImage(src) {
  return new Promise((resolve, reject) => {
    const im = new Image();
    im.onload = () => resolve(im);
    im.onerror = () => reject(new Error("cannot load " + src));
    im.src = src;
  });
}

function makeCanvas(w, h) {
  const c = document.createElement("canvas");
  c.width = w; c.height = h;
  return c;
}

// ----------------------------------------------------------------------------------------- drawing
async function afterDrawing(info) {
  app.W = info.width; app.H = info.height; app.joints = info.joints; app.parents = info.parents;
  app.selected = null; app.painted = false; app.run = 0;
  const ed = $("editor");
  ed.width = app.W; ed.height = app.H;
  const stamp = Date.now();
  app.images.image = await loadImage(`/api/image/image.png?t=${stamp}`);
  app.images.image_nc = await loadImage(`/api/image/image_nc.png?t=${stamp}`);
  for (const name of LAYERS) {
    const grey = await loadImage(`/api/image/${name}.png?t=${stamp}`);
    const c = makeCanvas(app.W, app.H);
    const ctx = c.getContext("2d");
    ctx.drawImage(grey, 0, 0);
    const d = ctx.getImageData(0, 0, app.W, app.H);
    const [r, g, b] = LAYER_RGB[name];
    for (let i = 0; i < d.data.length; i += 4) {
      const on = d.data[i] > 127;
      d.data[i] = r; d.data[i + 1] = g; d.data[i + 2] = b; d.data[i + 3] = on ? 255 : 0;
    }
    ctx.putImageData(d, 0, 0);
    app.layers[name] = c;
    app.dirty[name] = false;
  }
  app.paint = makeCanvas(app.W, app.H);
  $("step-fix").hidden = false; $("step-motion").hidden = false;
  $("step-3d").hidden = true; $("step-result").hidden = true; $("propagate").hidden = true;
  redraw();
}

async function upload(file) {
  message("");
  if (!file) return;
  setBusy(true, "reading the drawing");
  try {
    const info = await api("/api/drawing", { method: "POST", body: file, headers: { "Content-Type": "application/octet-stream" } });
    await afterDrawing(info);
    message(`drawing ready: ${info.width}x${info.height} pixels, foreground from ${info.mask_source}`, true);
  } catch (e) {
    message(e.message);
  } finally { setBusy(false, ""); }
}

async function takeExample() {
  message("");
  setBusy(true, "preparing the example");
  try {
    const info = await api("/api/drawing?example=1", { method: "POST" });
    await afterDrawing(info);
    message("the bundled example is ready: fix what you like, then Animate", true);
  } catch (e) { message(e.message); } finally { setBusy(false, ""); }
}

// ----------------------------------------------------------------------------------------- editor
function redraw() {
  const ed = $("editor");
  const ctx = ed.getContext("2d");
  ctx.globalAlpha = 1; ctx.globalCompositeOperation = "source-over";
  ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, ed.width, ed.height);
  const base = $("show-nc").checked ? app.images.image_nc : app.images.image;
  if (base) ctx.drawImage(base, 0, 0);
  if (app.paint) ctx.drawImage(app.paint, 0, 0);
  const view = $("view-layer").value;
  for (const name of LAYERS) {
    if (!app.layers[name] || (view !== "all" && view !== name)) continue;
    ctx.globalAlpha = LAYER_ALPHA[name];
    ctx.drawImage(app.layers[name], 0, 0);
  }
  ctx.globalAlpha = 1;
  const s = Math.max(1, app.W / 512);
  ctx.lineWidth = 2.5 * s; ctx.strokeStyle = "#1a9c3a";
  for (const [n, p] of Object.entries(app.parents)) {
    if (!p || !app.joints[n] || !app.joints[p]) continue;
    ctx.beginPath(); ctx.moveTo(...app.joints[p]); ctx.lineTo(...app.joints[n]); ctx.stroke();
  }
  for (const [n, q] of Object.entries(app.joints)) {
    ctx.beginPath(); ctx.arc(q[0], q[1], (n === app.selected ? 7 : 5) * s, 0, 2 * Math.PI);
    ctx.fillStyle = n === app.selected ? "#ffb000" : "#e03"; ctx.fill();
    ctx.lineWidth = 1.5 * s; ctx.strokeStyle = "#fff"; ctx.stroke();
  }
  $("selected-joint").textContent = app.selected ? `selected: ${app.selected} (click to place it)` : "";
}

function toDrawing(ev) {
  const ed = $("editor");
  const r = ed.getBoundingClientRect();
  return [(ev.clientX - r.left) * ed.width / r.width, (ev.clientY - r.top) * ed.height / r.height];
}

function nearestJoint(p) {
  const ed = $("editor");
  const scale = ed.width / ed.getBoundingClientRect().width;
  let best = null, bd = 14 * scale;
  for (const [n, q] of Object.entries(app.joints)) {
    const d = Math.hypot(q[0] - p[0], q[1] - p[1]);
    if (d < bd) { bd = d; best = n; }
  }
  return best;
}

function stroke(a, b) {
  const tool = $("tool").value;
  const ed = $("editor");
  const radius = Number($("brush").value) * ed.width / 512 / 2;
  let target, erase = false, color;
  if (tool === "paint") {
    target = app.paint; color = $("color").value; app.painted = true;
  } else {
    const name = tool.slice(0, -1);
    erase = tool.endsWith("-");
    target = app.layers[name]; color = `rgb(${LAYER_RGB[name].join(",")})`;
    app.dirty[name] = true;
  }
  const ctx = target.getContext("2d");
  ctx.globalCompositeOperation = erase ? "destination-out" : "source-over";
  ctx.strokeStyle = color; ctx.fillStyle = color; ctx.lineCap = "round"; ctx.lineWidth = 2 * radius;
  ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); ctx.stroke();
  ctx.beginPath(); ctx.arc(b[0], b[1], radius, 0, 2 * Math.PI); ctx.fill();
  ctx.globalCompositeOperation = "source-over";
}

function onDown(ev) {
  if (!app.W) return;
  ev.preventDefault();
  const p = toDrawing(ev);
  if ($("tool").value === "joints") {
    const j = nearestJoint(p);
    if (j) { app.selected = j; app.dragging = j; }
    else if (app.selected) { app.joints[app.selected] = p; }
    redraw();
    return;
  }
  app.stroking = true; app.last = p;
  stroke(p, p); redraw();
}

function onMove(ev) {
  if (!app.dragging && !app.stroking) return;
  const p = toDrawing(ev);
  p[0] = Math.min(Math.max(p[0], 0), app.W - 1); p[1] = Math.min(Math.max(p[1], 0), app.H - 1);
  if (app.dragging) { app.joints[app.dragging] = p; }
  else { stroke(app.last, p); app.last = p; }
  redraw();
}

function onUp() {
  app.dragging = null;
  if (app.stroking && $("tool").value === "paint" && app.run) $("propagate").hidden = false;
  app.stroking = false;
}

// ----------------------------------------------------------------------------------------- requests
function layerPayload() {
  const out = {};
  for (const name of LAYERS) {
    if (!app.dirty[name]) continue;
    out[name] = app.layers[name].toDataURL("image/png");
  }
  return out;
}

function editedDrawing() {
  const c = makeCanvas(app.W, app.H);
  const ctx = c.getContext("2d");
  ctx.drawImage(app.images.image, 0, 0);
  ctx.drawImage(app.paint, 0, 0);
  return c.toDataURL("image/png");
}

function setBusy(busy, stage) {
  for (const id of ["build", "animate", "example", "propagate"]) $(id).disabled = busy;
  $("upload").disabled = busy;
  $("stage").textContent = stage || "";
  if (!busy) $("progress").value = 0;
}

async function startJob(path, payload) {
  message("");
  setBusy(true, "starting");
  try {
    const p = await api(path, { method: "POST", body: JSON.stringify(payload), headers: { "Content-Type": "application/json" } });
    app.job = p;
    clearInterval(app.poll);
    app.poll = setInterval(pollJob, 250);
  } catch (e) {
    setBusy(false, ""); message(e.message);
  }
}

const STAGE_NAMES = { build: "building", rendering: "rendering frames", dynamics: "secondary dynamics",
                      drawing: "reading the edits", reconstruct: "reconstructing the 3D shape", rig: "rigging",
                      saving: "saving the character", animate: "animating" };

async function pollJob() {
  let p;
  try { p = await api("/api/job"); } catch (e) { clearInterval(app.poll); setBusy(false, ""); message(e.message); return; }
  const label = STAGE_NAMES[p.stage] || p.stage;
  $("stage").textContent = p.total ? `${label} ${p.n}/${p.total}` : label;
  $("progress").value = p.total ? p.n / p.total : 0;
  if (p.state === "running") return;
  clearInterval(app.poll);
  setBusy(false, "");
  if (p.state === "error") { message(p.message); return; }
  const r = p.result || {};
  if (r.character) showCharacter(r.character);
  if (r.animation) { showAnimation(r.animation.run); message(`animation ready: ${r.animation.frames} frames`, true); }
  if (r.edit) {
    showAnimation(r.edit.run);
    const rep = r.edit.report;
    let t = `edit propagated: ${rep.edited_px} edited pixels, ${rep.edit_vertices} surface vertices in the mask`;
    for (const n of rep.needs_refine) t += `; needs refine: ${n.what} (${n.pixels} px)`;
    $("edit-info").textContent = t;
    message(t, true);
    app.paint.getContext("2d").clearRect(0, 0, app.W, app.H);
    app.images.image = await loadImage(`/api/image/image.png?t=${Date.now()}`);
    $("propagate").hidden = true; redraw();
  }
  if (p.kind === "build") message("character built: turn it in the 3D view", true);
}

function showCharacter(info) {
  $("step-3d").hidden = false;
  const t = $("turntable");
  t.style.backgroundImage = `url(/api/image/turntable.png?t=${Date.now()})`;
  $("turn").max = info.frames - 1;
  setTurn(app.turn);
  const reused = info.reused.length ? `re-used: ${info.reused.join(", ")}` : "built from scratch";
  $("char-info").textContent = `${info.vertices} vertices (${info.hair_vertices} hair), ${info.joints} joints; ${reused}`;
  for (const name of LAYERS) app.dirty[name] = false;
}

function setTurn(i) {
  const n = Number($("turn").max) + 1;
  app.turn = ((i % n) + n) % n;
  $("turn").value = app.turn;
  $("turntable").style.backgroundPosition = `${-256 * app.turn}px 0px`;
}

function showAnimation(run) {
  app.run = run;
  $("step-result").hidden = false;
  const v = $("video");
  v.src = `/api/download/video.mp4?run=${run}`;
  v.load();
  const p = v.play();
  if (p && p.catch) p.catch(() => {});
  for (const a of document.querySelectorAll(".downloads a")) a.href = `/api/download/${a.dataset.name}?run=${run}`;
}

function animatePayload() {
  return {
    joints: app.joints, layers: layerPayload(), motion: $("motion").value, size: Number($("size").value),
    fps: $("fps").value ? Number($("fps").value) : null, frames: $("frames").value ? Number($("frames").value) : null,
    dynamics: $("dynamics").value,
  };
}

// ----------------------------------------------------------------------------------------- motions
async function loadMotions() {
  try {
    const r = await api("/api/motions");
    const sel = $("motion");
    for (const m of r.motions) {
      const o = document.createElement("option");
      o.value = m.name; o.textContent = `${m.name}: ${m.description}`;
      sel.appendChild(o);
    }
    const up = document.createElement("option");
    up.value = "upload"; up.textContent = "uploaded BVH"; up.disabled = true; up.id = "motion-upload";
    sel.appendChild(up);
    sel.value = r.motions.some((m) => m.name === "wave") ? "wave" : r.motions[0].name;
    showPreview();
  } catch (e) { message(e.message); }
}

function showPreview() {
  const m = $("motion").value;
  const img = $("motion-preview");
  if (m === "upload") { img.hidden = true; return; }
  img.hidden = false;
  img.src = `/api/motion_preview/${encodeURIComponent(m)}.gif`;
}

async function uploadBvh(file) {
  message("");
  if (!file) return;
  try {
    const r = await api("/api/bvh", { method: "POST", body: file, headers: { "Content-Type": "application/octet-stream" } });
    $("motion-upload").disabled = false;
    $("motion").value = "upload"; showPreview();
    $("bvh-info").textContent = `${file.name}: ${r.frames} frames, ${r.fps} fps, ${r.seconds} s`;
  } catch (e) { message(e.message); $("bvh-info").textContent = ""; }
}

// ----------------------------------------------------------------------------------------- wiring
function init() {
  $("upload").addEventListener("change", (e) => { upload(e.target.files[0]); e.target.value = ""; });
  $("example").addEventListener("click", takeExample);
  const ed = $("editor");
  ed.addEventListener("pointerdown", onDown);
  window.addEventListener("pointermove", onMove);
  window.addEventListener("pointerup", onUp);
  $("show-nc").addEventListener("change", redraw);
  $("view-layer").addEventListener("change", redraw);
  $("motion").addEventListener("change", showPreview);
  $("bvh").addEventListener("change", (e) => { uploadBvh(e.target.files[0]); e.target.value = ""; });
  $("build").addEventListener("click", () => startJob("/api/build", { joints: app.joints, layers: layerPayload() }));
  $("animate").addEventListener("click", () => startJob("/api/animate", animatePayload()));
  $("propagate").addEventListener("click", () => startJob("/api/edit", { drawing: editedDrawing() }));
  $("turn").addEventListener("input", (e) => setTurn(Number(e.target.value)));
  const t = $("turntable");
  let drag = null;
  t.addEventListener("pointerdown", (e) => { drag = [e.clientX, app.turn]; t.setPointerCapture(e.pointerId); });
  t.addEventListener("pointermove", (e) => { if (drag) setTurn(drag[1] + Math.round((e.clientX - drag[0]) / 20)); });
  t.addEventListener("pointerup", () => { drag = null; });
  loadMotions();
}

init();

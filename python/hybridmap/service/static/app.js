// The service's web page: pick a scene, drop a photo, see the estimated pose on
// the map's top-down view and the inlier matches on the photo. No build step.
"use strict";

const $ = (id) => document.getElementById(id);
const state = { view: null, scene: null };

function setStatus(text, kind) {
  $("status").textContent = text;
  document.body.dataset.state = kind;
}

function headers() {
  const key = $("key").value.trim();
  return key ? { "X-API-Key": key } : {};
}

async function fetchJson(url, options) {
  const response = await fetch(url, options);
  let body = null;
  try { body = await response.json(); } catch (e) { body = null; }
  if (!response.ok) throw new Error((body && body.error) || `HTTP ${response.status}`);
  return body;
}

// ------------------------------------------------------------------ map view
function mapTransform(canvas, bounds) {
  const [x0, y0, x1, y1] = bounds;
  const pad = 20;
  const scale = Math.min((canvas.width - 2 * pad) / Math.max(x1 - x0, 1e-9),
                         (canvas.height - 2 * pad) / Math.max(y1 - y0, 1e-9));
  const ox = (canvas.width - scale * (x1 - x0)) / 2, oy = (canvas.height - scale * (y1 - y0)) / 2;
  return (p) => [ox + scale * (p[0] - x0), canvas.height - (oy + scale * (p[1] - y0))];
}

function drawMap(pose) {
  const canvas = $("map"), ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const view = state.view;
  if (!view) return;
  const b = view.basis;
  const toView = (w) => [b[0][0] * w[0] + b[0][1] * w[1] + b[0][2] * w[2], b[1][0] * w[0] + b[1][1] * w[1] + b[1][2] * w[2]];
  let bounds = view.bounds;
  if (pose) {  // keep the estimated pose in view
    const c = toView(pose.center), m = 0.05 * Math.max(bounds[2] - bounds[0], bounds[3] - bounds[1]);
    bounds = [Math.min(bounds[0], c[0] - m), Math.min(bounds[1], c[1] - m), Math.max(bounds[2], c[0] + m), Math.max(bounds[3], c[1] + m)];
  }
  const T = mapTransform(canvas, bounds);
  const dots = (points, color, size) => {
    ctx.fillStyle = color;
    for (const p of points) { const [x, y] = T(p); ctx.fillRect(x - size / 2, y - size / 2, size, size); }
  };
  dots(view.compressed, "rgba(67,160,71,0.55)", 2);
  dots(view.full, "rgba(211,47,47,0.7)", 2);
  ctx.strokeStyle = "#546e7a";
  ctx.fillStyle = "#546e7a";
  const span = Math.max(view.bounds[2] - view.bounds[0], view.bounds[3] - view.bounds[1]) * 0.04;
  view.cameras.centres.forEach((c, i) => {
    const d = view.cameras.directions[i];
    const [x, y] = T(c), [u, v] = T([c[0] + span * d[0], c[1] + span * d[1]]);
    ctx.beginPath(); ctx.arc(x, y, 2.5, 0, 2 * Math.PI); ctx.fill();
    ctx.beginPath(); ctx.moveTo(x, y); ctx.lineTo(u, v); ctx.stroke();
  });
  if (pose) {
    const c = toView(pose.center), d = toView(pose.direction);
    const norm = Math.hypot(d[0], d[1]) || 1;
    const [x, y] = T(c), [u, v] = T([c[0] + 2.5 * span * d[0] / norm, c[1] + 2.5 * span * d[1] / norm]);
    ctx.strokeStyle = "#1e88e5"; ctx.fillStyle = "#1e88e5"; ctx.lineWidth = 3;
    ctx.beginPath(); ctx.arc(x, y, 7, 0, 2 * Math.PI); ctx.fill();
    ctx.beginPath(); ctx.moveTo(x, y); ctx.lineTo(u, v); ctx.stroke();
    ctx.lineWidth = 1;
  }
}

// ------------------------------------------------------------------ pose math
function rotation(q) {
  const [w, x, y, z] = q;
  return [
    [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
  ];
}

// Pinhole projection with the result's camera (distortion ignored; a drawing).
function projector(result) {
  const R = rotation(result.cam_from_world.qvec), t = result.cam_from_world.tvec;
  const cam = result.camera, p = cam.params;
  let cx = cam.width / 2, cy = cam.height / 2, fx = result.focal_px, fy = result.focal_px;
  if (cam.model === "PINHOLE" || cam.model === "OPENCV") { cx = p[2]; cy = p[3]; if (result.focal_known) { fx = p[0]; fy = p[1]; } }
  else if (p.length >= 3) { cx = p[1]; cy = p[2]; }
  return (X) => {
    const c = [0, 1, 2].map((i) => R[i][0] * X[0] + R[i][1] * X[1] + R[i][2] * X[2] + t[i]);
    return c[2] > 0 ? [fx * c[0] / c[2] + cx, fy * c[1] / c[2] + cy] : null;
  };
}

// ------------------------------------------------------------------ photo view
function drawPhoto(image, result) {
  const canvas = $("photo"), ctx = canvas.getContext("2d");
  const scale = Math.min(640 / image.naturalWidth, 480 / image.naturalHeight, 1);
  canvas.width = Math.round(image.naturalWidth * scale);
  canvas.height = Math.round(image.naturalHeight * scale);
  ctx.drawImage(image, 0, 0, canvas.width, canvas.height);
  if (!result || !result.registered) return 0;
  const sx = canvas.width / result.image_size[0], sy = canvas.height / result.image_size[1];
  const project = projector(result);
  let drawn = 0;
  result.inliers.keypoints.forEach((k, i) => {
    const r = project(result.inliers.points3D[i]);
    const x = k[0] * sx, y = k[1] * sy;
    if (r) {
      ctx.strokeStyle = "rgba(229,57,53,0.9)";
      ctx.beginPath(); ctx.moveTo(x, y); ctx.lineTo(r[0] * sx, r[1] * sy); ctx.stroke();
    }
    ctx.fillStyle = "rgba(67,160,71,0.9)";
    ctx.beginPath(); ctx.arc(x, y, 2.5, 0, 2 * Math.PI); ctx.fill();
    drawn += 1;
  });
  return drawn;
}

// ------------------------------------------------------------------ flow
async function loadScenes() {
  try {
    const body = await fetchJson("/v1/scenes");
    const select = $("scene");
    select.innerHTML = "";
    for (const s of body.scenes) {
      const option = document.createElement("option");
      option.value = s.scene;
      option.textContent = s.loaded ? `${s.scene} (${s.points} points)` : `${s.scene} (not loaded: ${s.error || "loading"})`;
      option.disabled = !s.loaded;
      select.appendChild(option);
    }
    if (!body.scenes.length) { setStatus("No published maps under --maps.", "error"); return; }
    await loadView();
  } catch (e) {
    setStatus(`Cannot list scenes: ${e.message}`, "error");
  }
}

async function loadView() {
  state.scene = $("scene").value;
  state.view = null;
  drawMap(null);
  if (!state.scene) return;
  try {
    state.view = await fetchJson(`/v1/scenes/${encodeURIComponent(state.scene)}/map`, { headers: headers() });
    $("version").textContent = `map ${state.view.map_version}`;
    drawMap(null);
    setStatus("Drop a photo to localize it.", "ready");
  } catch (e) {
    setStatus(`Cannot load the map of ${state.scene}: ${e.message}`, "error");
  }
}

async function localize(file) {
  if (!state.scene) { setStatus("Choose a scene first.", "error"); return; }
  if (!state.view) await loadView();
  const image = new Image();
  const url = URL.createObjectURL(file);
  const loaded = new Promise((resolve) => { image.onload = () => resolve(true); image.onerror = () => resolve(false); });
  image.src = url;
  setStatus(`Localizing ${file.name} ...`, "busy");
  const form = new FormData();
  form.append("image", file, file.name);
  let result;
  try {
    result = await fetchJson(`/v1/scenes/${encodeURIComponent(state.scene)}/localize`,
                             { method: "POST", body: form, headers: headers() });
  } catch (e) {
    if (await loaded) drawPhoto(image, null);
    drawMap(null);
    setStatus(`Failed: ${e.message}`, "error");
    return;
  }
  const shown = await loaded;
  $("details").textContent = JSON.stringify({ ...result, inliers: `${result.num_inliers} inliers` }, null, 1);
  if (!result.registered) {
    if (shown) drawPhoto(image, null);
    drawMap(null);
    setStatus(`Not registered: ${result.error || `${result.num_inliers} inliers, ${result.num_unique_matches} matches`}`, "error");
    return;
  }
  const R = rotation(result.cam_from_world.qvec);
  drawMap({ center: result.camera_center, direction: R[2] });
  const drawn = shown ? drawPhoto(image, result) : 0;
  setStatus(`Registered: ${result.num_inliers} inliers (${drawn} drawn), ${result.timings_ms.request.toFixed(0)} ms, map ${result.map_version}`,
            "pose-drawn");
}

function setup() {
  const drop = $("drop");
  drop.addEventListener("dragover", (e) => { e.preventDefault(); drop.classList.add("over"); });
  drop.addEventListener("dragleave", () => drop.classList.remove("over"));
  drop.addEventListener("drop", (e) => {
    e.preventDefault();
    drop.classList.remove("over");
    if (e.dataTransfer.files.length) localize(e.dataTransfer.files[0]);
  });
  $("file").addEventListener("change", (e) => { if (e.target.files.length) localize(e.target.files[0]); });
  $("scene").addEventListener("change", loadView);
  $("key").addEventListener("change", loadView);
  loadScenes();
}

setup();

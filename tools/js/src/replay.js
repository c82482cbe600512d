// The mm replay viewer: one run, drawn with three.js from the data that mm_bringup.replay embeds in
// the page (window.MM_REPLAY_DATA). The robot's geometry comes from the URDF's visual primitives,
// each link placed at its recorded pose; the reference path, the EE trail so far, the obstacles
// present at the time and a chart of s*, s_b, s_a over time; play/pause and a time slider.
// Bundled with three.js into dist/replay.js by build.mjs (no network at page-open time).
// A URL hash "#t=2.5" opens the page paused at t = 2.5 s (used by the browser test).
import * as THREE from "three";
import { OrbitControls } from "three/examples/jsm/controls/OrbitControls.js";
import { Line2 } from "three/examples/jsm/lines/Line2.js";
import { LineGeometry } from "three/examples/jsm/lines/LineGeometry.js";
import { LineMaterial } from "three/examples/jsm/lines/LineMaterial.js";

const data = window.MM_REPLAY_DATA;
const times = data.times;
const t0 = times[0];
const t1 = times[times.length - 1];

const view = document.getElementById("view");
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio || 1);
view.appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0xf4f4f4);
scene.up = new THREE.Vector3(0, 0, 1);
const camera = new THREE.PerspectiveCamera(45, 1, 0.05, 200);
camera.up.set(0, 0, 1);
scene.add(new THREE.HemisphereLight(0xffffff, 0x888888, 2.0));
const sun = new THREE.DirectionalLight(0xffffff, 1.5);
sun.position.set(3, -4, 6);
scene.add(sun);

// Ground grid in the xy plane (odom), 0.5 m cells around the run.
const [cx, cy] = data.center;
const grid = new THREE.GridHelper(data.extent * 2 + 4, Math.round((data.extent * 2 + 4) / 0.5), 0x999999, 0xcccccc);
grid.rotation.x = Math.PI / 2;
grid.position.set(cx, cy, 0);
scene.add(grid);

// Paths as screen-space wide lines (WebGL draws plain lines 1 px wide): width in pixels.
const lineMaterials = [];
function line(points, color, width) {
  const geometry = new LineGeometry();
  const flat = points.length > 1 ? points.flat() : [0, 0, 0, 0, 0, 0];
  geometry.setPositions(flat);
  const material = new LineMaterial({ color, linewidth: width, worldUnits: false });
  lineMaterials.push(material);
  const mesh = new Line2(geometry, material);
  mesh.computeLineDistances();
  mesh.visible = points.length > 1;
  return mesh;
}

scene.add(line(data.reference, 0x222222, 3));
const trail = line(data.trail, 0x1f6fe0, 4);
scene.add(trail);

// The links: one group per link, the visual primitives inside at their URDF origins.
const links = {};
for (const name of data.links) {
  links[name] = new THREE.Group();
  scene.add(links[name]);
}
for (const v of data.visuals) {
  let geometry;
  if (v.kind === "box") {
    geometry = new THREE.BoxGeometry(v.size[0], v.size[1], v.size[2]);
  } else if (v.kind === "cylinder") {
    geometry = new THREE.CylinderGeometry(v.size[0], v.size[0], v.size[1], 24);
    geometry.rotateX(Math.PI / 2); // three's cylinders stand on y, URDF's on z
  } else {
    geometry = new THREE.SphereGeometry(v.size[0], 24, 16);
  }
  const material = new THREE.MeshStandardMaterial({
    color: new THREE.Color(v.rgba[0], v.rgba[1], v.rgba[2]), transparent: v.rgba[3] < 1, opacity: v.rgba[3],
    roughness: 0.7, metalness: 0.1,
  });
  const mesh = new THREE.Mesh(geometry, material);
  mesh.position.set(...v.xyz);
  mesh.quaternion.set(...v.quat);
  links[v.link].add(mesh);
}

const obstacles = data.obstacles.map((o) => {
  const mesh = new THREE.Mesh(new THREE.BoxGeometry(...o.size),
    new THREE.MeshStandardMaterial({ color: 0xcc3319, transparent: true, opacity: 0.8 }));
  mesh.position.set(...o.xyz);
  mesh.quaternion.set(...o.quat);
  scene.add(mesh);
  return { mesh, from: o.from, to: o.to };
});

camera.position.set(cx - data.extent - 2.0, cy - data.extent - 2.5, 2.5 + data.extent * 0.6);
const controls = new OrbitControls(camera, renderer.domElement);
controls.target.set(cx, cy, 0.6);
controls.update();

// The s* chart.
const chart = document.getElementById("chart");
const ctx = chart.getContext("2d");
const series = [["s_b", data.s_b, "#d0342c", 1], ["s_a", data.s_a, "#2a9d3a", 1], ["s*", data.s_star, "#1f6fe0", 2.5]];
const sMax = Math.max(1e-3, ...series.flatMap(([, s]) => s.filter((v) => v !== null)));

function drawChart(t) {
  const w = chart.width, h = chart.height, pad = 28;
  ctx.clearRect(0, 0, w, h);
  ctx.strokeStyle = "#999";
  ctx.strokeRect(pad, 4, w - pad - 4, h - pad);
  const x = (tt) => pad + ((tt - t0) / Math.max(t1 - t0, 1e-6)) * (w - pad - 4);
  const y = (s) => 4 + (1 - s / sMax) * (h - pad);
  ctx.font = "11px sans-serif";
  ctx.fillStyle = "#333";
  ctx.fillText(`${sMax.toFixed(2)} m`, 2, 12);
  ctx.fillText("0", 14, h - pad + 4);
  ctx.fillText(`${t0.toFixed(1)} s`, pad, h - 8);
  ctx.fillText(`${t1.toFixed(1)} s`, w - 40, h - 8);
  series.forEach(([label, values, color, width], k) => {
    ctx.strokeStyle = color;
    ctx.lineWidth = width;
    ctx.beginPath();
    let started = false;
    values.forEach((v, i) => {
      if (v === null) { started = false; return; }
      if (!started) ctx.moveTo(x(times[i]), y(v)); else ctx.lineTo(x(times[i]), y(v));
      started = true;
    });
    ctx.stroke();
    ctx.fillStyle = color;
    ctx.fillText(label, pad + 8 + 40 * k, h - pad - 6);
  });
  ctx.strokeStyle = "#000";
  ctx.lineWidth = 1;
  ctx.beginPath();
  ctx.moveTo(x(t), 4);
  ctx.lineTo(x(t), h - pad + 4);
  ctx.stroke();
}

// Time: the sample at or before t.
const slider = document.getElementById("time");
const label = document.getElementById("clock");
const play = document.getElementById("play");
slider.min = 0;
slider.max = times.length - 1;
let index = 0;
let playing = true;
let last = null;

function indexAt(t) {
  let lo = 0, hi = times.length - 1;
  while (lo < hi) {
    const mid = (lo + hi + 1) >> 1;
    if (times[mid] <= t) lo = mid; else hi = mid - 1;
  }
  return lo;
}

function show(i) {
  index = Math.max(0, Math.min(times.length - 1, i));
  const t = times[index];
  data.links.forEach((name, k) => {
    const p = data.poses[k][index];
    links[name].position.set(p[0], p[1], p[2]);
    links[name].quaternion.set(p[3], p[4], p[5], p[6]);
  });
  trail.geometry.instanceCount = Math.max(0, data.trail_index[index]);  // segments drawn so far
  for (const o of obstacles) o.mesh.visible = t >= o.from && t <= o.to;
  slider.value = index;
  const s = data.s_star[index];
  label.textContent = `t = ${t.toFixed(2)} s   s* = ${s === null ? "–" : s.toFixed(3) + " m"}`;
  drawChart(t);
  renderer.render(scene, camera);
  document.body.dataset.index = String(index);
}

function resize() {
  const w = view.clientWidth, h = view.clientHeight;
  renderer.setSize(w, h, false);
  for (const material of lineMaterials) material.resolution.set(w, h);
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
  renderer.render(scene, camera);
}

function frame(now) {
  if (playing) {
    if (last !== null) {
      const t = times[index] + (now - last) / 1000;
      show(t > t1 ? 0 : indexAt(t));
    }
    last = now;
  } else {
    last = null;
  }
  requestAnimationFrame(frame);
}

play.addEventListener("click", () => {
  playing = !playing;
  play.textContent = playing ? "pause" : "play";
});
slider.addEventListener("input", () => {
  playing = false;
  play.textContent = "play";
  show(Number(slider.value));
});
controls.addEventListener("change", () => renderer.render(scene, camera));
window.addEventListener("resize", resize);

const match = /t=([0-9.eE+-]+)/.exec(window.location.hash);
if (match) {
  playing = false;
  play.textContent = "play";
}
resize();
show(match ? indexAt(Number(match[1])) : 0);
window.mmReplay = { show, indexAt, times, get index() { return index; } };
document.body.dataset.ready = "1";
requestAnimationFrame(frame);

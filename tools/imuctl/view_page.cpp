#include "tools/imuctl/view_page.hpp"

namespace imu::tools {

// Events (see view_command.cpp): `attitude` {q:[w,x,y,z], ypr_deg:[yaw,pitch,roll],
// world_frame, flags, sensors_used_mask, reset_counter, cycle, stamp_realtime_ns}; `health` {state, rate_hz, overruns,
// sensors:[{name,state,samples,read_errors,rejections}]}.
const char* view_page_html() {
  return R"PAGE(<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>imu-fusiond attitude</title>
<style>
 body{margin:0;background:#14181f;color:#dde3ea;font:14px/1.4 sans-serif}
 header{padding:8px 16px;background:#1d232d;display:flex;gap:24px;align-items:baseline}
 header h1{font-size:16px;margin:0;font-weight:600}
 #conn{font-weight:600} .ok{color:#5fd35f} .bad{color:#ff6b5f} .warn{color:#f2c14e}
 main{display:grid;grid-template-columns:minmax(420px,1.4fr) minmax(320px,1fr);gap:12px;padding:12px}
 .panel{background:#1d232d;border-radius:6px;padding:8px}
 .panel h2{font-size:13px;margin:0 0 6px;color:#9fb0c3;font-weight:600;text-transform:uppercase;letter-spacing:.05em}
 canvas{display:block;width:100%}
 table{border-collapse:collapse;width:100%} td,th{padding:3px 6px;text-align:right} th{color:#9fb0c3;font-weight:600}
 td:first-child,th:first-child{text-align:left}
 #numbers{font-family:monospace;font-size:13px;white-space:pre}
</style></head>
<body>
<header><h1>imu-fusiond</h1><span id="conn" class="warn">connecting</span><span id="state"></span></header>
<main>
 <div class="panel"><h2>Board</h2><canvas id="board" width="640" height="480"></canvas>
  <div id="numbers"></div></div>
 <div>
  <div class="panel"><h2>Artificial horizon</h2><canvas id="horizon" width="400" height="300"></canvas></div>
  <div class="panel" style="margin-top:12px"><h2>Heading</h2><canvas id="tape" width="400" height="70"></canvas></div>
  <div class="panel" style="margin-top:12px"><h2>Sensors</h2>
   <table id="sensors"><thead><tr><th>sensor</th><th>state</th><th>samples</th><th>errors</th><th>rejected</th></tr></thead>
   <tbody></tbody></table></div>
 </div>
</main>
<script>
"use strict";
let att = null;           // latest attitude event
let dirty = true;
const deg = Math.PI / 180;

// v_world = q v_board q^-1 (Hamilton, scalar first)
function rotate(q, v) {
  const [w, x, y, z] = q;
  const tx = 2 * (y * v[2] - z * v[1]), ty = 2 * (z * v[0] - x * v[2]), tz = 2 * (x * v[1] - y * v[0]);
  return [v[0] + w * tx + (y * tz - z * ty), v[1] + w * ty + (z * tx - x * tz), v[2] + w * tz + (x * ty - y * tx)];
}
// World (ENU: x east, y north, z up; NED is turned to look the same) to the camera: seen
// from the south-west, above.
function toView(p, ned) {
  let [x, y, z] = ned ? [p[1], p[0], -p[2]] : p;
  const az = -35 * deg, el = 25 * deg;
  const xr = x * Math.cos(az) - y * Math.sin(az), yr = x * Math.sin(az) + y * Math.cos(az);
  return [xr, yr * Math.sin(el) + z * Math.cos(el), yr * Math.cos(el) - z * Math.sin(el)];  // screen x, up, depth
}
function project(c, v) {
  const f = 3.2 / (3.2 + v[2] * 0.35);
  return [c.width / 2 + v[0] * f * c.height * 0.32, c.height * 0.55 - v[1] * f * c.height * 0.32];
}
function drawBoard() {
  const c = document.getElementById("board"), g = c.getContext("2d");
  g.clearRect(0, 0, c.width, c.height);
  const ned = att && att.world_frame === "ned";
  const q = att ? att.q : [1, 0, 0, 0];
  // world axes
  const axes = [[[1.6, 0, 0], "#c0504d", ned ? "N" : "E"], [[0, 1.6, 0], "#4f9a4f", ned ? "E" : "N"],
                [[0, 0, 1.2], "#4f7fc0", ned ? "D" : "U"]];
  for (const [v, col, name] of axes) {
    const a = project(c, toView([0, 0, 0], false)), b = project(c, toView(v, false));
    g.strokeStyle = col; g.globalAlpha = 0.5; g.lineWidth = 1; g.setLineDash([4, 4]);
    g.beginPath(); g.moveTo(a[0], a[1]); g.lineTo(b[0], b[1]); g.stroke(); g.setLineDash([]);
    g.globalAlpha = 1; g.fillStyle = col; g.fillText(name, b[0] + 4, b[1]);
  }
  // the board: 1.0 x 0.7 x 0.06 box in board axes, sensors at the four corners of a grid
  const hx = 1.0, hy = 0.7, hz = 0.06;
  const corner = (sx, sy, sz) => toView(rotate(q, [sx * hx, sy * hy, sz * hz]), ned);
  const faces = [
    [[-1,-1,1],[1,-1,1],[1,1,1],[-1,1,1], "#2e7d4f"], [[-1,-1,-1],[-1,1,-1],[1,1,-1],[1,-1,-1], "#1c4a30"],
    [[1,-1,-1],[1,1,-1],[1,1,1],[1,-1,1], "#c9a227"], [[-1,-1,-1],[-1,-1,1],[-1,1,1],[-1,1,-1], "#6b5a1a"],
    [[-1,1,-1],[-1,1,1],[1,1,1],[1,1,-1], "#3a6f8f"], [[-1,-1,-1],[1,-1,-1],[1,-1,1],[-1,-1,1], "#26495e"]];
  const drawn = faces.map(f => { const pts = f.slice(0, 4).map(s => corner(...s));
    return {pts, col: f[4], depth: pts.reduce((a, p) => a + p[2], 0) / 4}; });
  drawn.sort((a, b) => b.depth - a.depth);
  for (const f of drawn) {
    g.beginPath(); f.pts.forEach((p, i) => { const s = project(c, p); i ? g.lineTo(s[0], s[1]) : g.moveTo(s[0], s[1]); });
    g.closePath(); g.fillStyle = f.col; g.fill(); g.strokeStyle = "#0b0e12"; g.lineWidth = 1; g.stroke();
  }
  // sensors on the top face and the board's +x (forward) arrow
  const top = corner(0, 0, 1)[2] < corner(0, 0, -1)[2];
  if (top) {
    [[-0.6,-0.55],[0.6,-0.55],[-0.6,0.55],[0.6,0.55]].forEach(([sx, sy], k) => {
      const p = project(c, toView(rotate(q, [sx, sy * 0.9, hz * 1.01]), ned));
      g.fillStyle = "#111"; g.fillRect(p[0] - 7, p[1] - 7, 14, 14);
      g.fillStyle = "#ddd"; g.fillText(String(k), p[0] - 3, p[1] + 4); });
  }
  const o = project(c, toView(rotate(q, [0, 0, hz]), ned)), t = project(c, toView(rotate(q, [1.5, 0, hz]), ned));
  g.strokeStyle = "#ff8c42"; g.lineWidth = 3; g.beginPath(); g.moveTo(o[0], o[1]); g.lineTo(t[0], t[1]); g.stroke();
  g.fillStyle = "#ff8c42"; g.fillText("+x", t[0] + 4, t[1]);
}
// Pitch = elevation of the board's +x axis (nose up positive in either world frame), bank =
// roll about it (positive: right side down, for FLU boards in ENU and FRD boards in NED).
function horizonAngles() {
  if (!att) return [0, 0];
  const ned = att.world_frame === "ned";
  const fwd = rotate(att.q, [1, 0, 0]), up = ned ? -fwd[2] : fwd[2];
  return [Math.asin(Math.max(-1, Math.min(1, up))) / deg, att.ypr_deg[2]];
}
function drawHorizon() {
  const c = document.getElementById("horizon"), g = c.getContext("2d");
  const [pitch, roll] = horizonAngles(), w = c.width, h = c.height, r = Math.min(w, h) * 0.45, ppd = r / 45;
  g.save(); g.clearRect(0, 0, w, h); g.translate(w / 2, h / 2);
  g.beginPath(); g.arc(0, 0, r, 0, 2 * Math.PI); g.clip();
  g.rotate(-roll * deg); g.translate(0, pitch * ppd);
  g.fillStyle = "#3b7dd8"; g.fillRect(-2 * r, -4 * r, 4 * r, 4 * r);
  g.fillStyle = "#8a5a2b"; g.fillRect(-2 * r, 0, 4 * r, 4 * r);
  g.strokeStyle = "#fff"; g.lineWidth = 2; g.beginPath(); g.moveTo(-2 * r, 0); g.lineTo(2 * r, 0); g.stroke();
  g.lineWidth = 1; g.fillStyle = "#fff"; g.font = "11px sans-serif";
  for (let p = -80; p <= 80; p += 10) { if (!p) continue; const y = -p * ppd, l = p % 20 ? r * 0.15 : r * 0.3;
    g.beginPath(); g.moveTo(-l, y); g.lineTo(l, y); g.stroke(); if (!(p % 20)) g.fillText(String(p), l + 4, y + 4); }
  g.restore();
  g.save(); g.translate(w / 2, h / 2); g.strokeStyle = "#ffcc33"; g.lineWidth = 3;
  g.beginPath(); g.moveTo(-r * 0.5, 0); g.lineTo(-r * 0.15, 0); g.lineTo(0, r * 0.08); g.lineTo(r * 0.15, 0);
  g.lineTo(r * 0.5, 0); g.stroke(); g.strokeStyle = "#9fb0c3"; g.lineWidth = 1;
  g.beginPath(); g.arc(0, 0, r, 0, 2 * Math.PI); g.stroke(); g.restore();
  g.fillStyle = "#dde3ea"; g.font = "12px monospace";
  // In words: the Euler pitch's sign depends on the world frame (ENU: positive is nose down).
  g.fillText("nose " + Math.abs(pitch).toFixed(1) + "\u00b0 " + (pitch >= 0 ? "up" : "down"), 6, 16);
  g.fillText("bank " + Math.abs(roll).toFixed(1) + "\u00b0 " + (roll >= 0 ? "right" : "left"), 6, 32);
}
// Compass heading (clockwise from north): NED yaw as it is, ENU yaw counted from east anticlockwise.
function heading() {
  if (!att) return 0;
  const yaw = att.ypr_deg[0];
  return ((att.world_frame === "ned" ? yaw : 90 - yaw) % 360 + 360) % 360;
}
function drawTape() {
  const c = document.getElementById("tape"), g = c.getContext("2d"), w = c.width, h = c.height;
  const hd = heading(), ppd = w / 120;
  g.clearRect(0, 0, w, h); g.fillStyle = "#10141a"; g.fillRect(0, 0, w, h);
  g.strokeStyle = "#dde3ea"; g.fillStyle = "#dde3ea"; g.font = "12px sans-serif"; g.textAlign = "center";
  const names = {0: "N", 45: "NE", 90: "E", 135: "SE", 180: "S", 225: "SW", 270: "W", 315: "NW"};
  for (let d = Math.floor((hd - 70) / 5) * 5; d <= hd + 70; d += 5) {
    const x = w / 2 + (d - hd) * ppd, n = ((d % 360) + 360) % 360, major = n % 30 === 0;
    g.beginPath(); g.moveTo(x, 0); g.lineTo(x, major ? 18 : 9); g.stroke();
    if (n % 45 === 0) g.fillText(names[n], x, 32); else if (major) g.fillText(String(n), x, 32);
  }
  g.fillStyle = "#ffcc33"; g.beginPath(); g.moveTo(w / 2, 0); g.lineTo(w / 2 - 7, 12); g.lineTo(w / 2 + 7, 12); g.fill();
  g.font = "14px monospace"; g.fillText(hd.toFixed(1) + "\u00b0", w / 2, 58); g.textAlign = "start";
}
// #numbers shows the sample that was drawn last and keeps it in data- attributes (yaw, pitch,
// roll, heading, cycle, wall-clock stamp), so what is on screen can be read from the DOM:
// the browser test compares it with the sample the daemon published for that cycle.
function draw() {
  if (dirty) { drawBoard(); drawHorizon(); drawTape(); dirty = false;
    if (att) {
      const n = document.getElementById("numbers"), [yaw, pitch, roll] = att.ypr_deg, hd = heading();
      const stampMs = Math.round(att.stamp_realtime_ns / 1e6);
      n.textContent =
        "q_world_from_board = [" + att.q.map(v => v.toFixed(4)).join(", ") + "]  (" + att.world_frame + ")\n" +
        "yaw " + yaw.toFixed(2) + "\u00b0  pitch " + pitch.toFixed(2) + "\u00b0  roll " + roll.toFixed(2) +
        "\u00b0   heading " + hd.toFixed(1) + "\u00b0\n" +
        "cycle " + att.cycle + "  sampled " + new Date(stampMs).toISOString().slice(11, 23) + " UTC  sensors fused 0x" +
        att.sensors_used_mask.toString(16) + "  flags 0x" + att.flags.toString(16);
      Object.assign(n.dataset, {yawDeg: yaw, pitchDeg: pitch, rollDeg: roll, headingDeg: hd, cycle: att.cycle,
                                stampRealtimeMs: stampMs});
    }
  }
  requestAnimationFrame(draw);
}
function showHealth(hl) {
  const s = document.getElementById("state");
  s.textContent = "daemon " + hl.state + "  " + hl.rate_hz.toFixed(1) + " Hz  overruns " + hl.overruns;
  s.className = hl.state === "running" ? "ok" : "warn";
  const body = document.querySelector("#sensors tbody"); body.textContent = "";
  for (const x of hl.sensors) {
    const tr = document.createElement("tr");
    for (const [v, cls] of [[x.name, ""], [x.state, x.state === "ok" ? "ok" : "bad"], [x.samples, ""],
                            [x.read_errors, x.read_errors ? "warn" : ""], [x.rejections, x.rejections ? "warn" : ""]]) {
      const td = document.createElement("td"); td.textContent = String(v); if (cls) td.className = cls; tr.appendChild(td);
    }
    body.appendChild(tr);
  }
}
const es = new EventSource("events");
const conn = document.getElementById("conn");
es.onopen = () => { conn.textContent = "live"; conn.className = "ok"; };
es.onerror = () => { conn.textContent = "disconnected, retrying"; conn.className = "bad"; };
es.addEventListener("attitude", e => { att = JSON.parse(e.data); dirty = true; });
es.addEventListener("health", e => showHealth(JSON.parse(e.data)));
es.addEventListener("stale", e => { conn.textContent = "no data from the daemon"; conn.className = "bad"; });
requestAnimationFrame(draw);
</script>
</body></html>
)PAGE";
}

}  // namespace imu::tools

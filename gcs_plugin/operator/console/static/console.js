// DronePaint console: draws the ground station's state (WebSocket JSON snapshots) and sends
// buttons and mouse strokes back. Plain JS + canvas, no build step.
"use strict";
const $ = (id) => document.getElementById(id);
// The session cookie (set when the printed URL with its token was first opened) authenticates
// the WebSocket; the page never sees the token.
const wsUrl = (location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws";
const HAND_EDGES = [[0,1],[1,2],[2,3],[3,4],[0,5],[5,6],[6,7],[7,8],[5,9],[9,10],[10,11],[11,12],
  [9,13],[13,14],[14,15],[15,16],[13,17],[17,18],[18,19],[19,20],[0,17]];
const COLORS = ["#f5a", "#5cf", "#fd4", "#7e7", "#c8f", "#f84", "#4fd", "#ccc"];
window.consoleStats = { messages: 0, times: [], last: null, errors: [] };
let ws = null, lastState = null, cameraImg = new Image(), imageSize = [640, 480];

function connect() {
  ws = new WebSocket(wsUrl);
  ws.onopen = () => { $("link").textContent = "live"; $("link").className = "up"; };
  ws.onclose = () => { $("link").textContent = "disconnected"; $("link").className = "down";
    setTimeout(connect, 1000); };
  ws.onmessage = (ev) => {
    const msg = JSON.parse(ev.data);
    if (msg.type === "state") { onState(msg); }
    else if (msg.type === "error") { window.consoleStats.errors.push(msg.detail); }
  };
}

function onState(s) {
  const st = window.consoleStats;
  const now = performance.now();
  st.messages += 1; st.times.push(now); st.last = s;
  while (st.times.length > 40) st.times.shift();
  if (st.times.length > 5) {
    const hz = (st.times.length - 1) * 1000 / (st.times[st.times.length - 1] - st.times[0]);
    $("rate").textContent = hz.toFixed(1) + " Hz";
    st.rate_hz = hz;
  }
  lastState = s;
  imageSize = s.image_size_px;
  $("state").textContent = s.session.state;
  $("formation").textContent = s.session.formation;
  if (s.gesture) {
    $("gesture").textContent = s.gesture.name;
    $("confidence").textContent = (100 * s.gesture.confidence).toFixed(0) + " %";
  } else { $("gesture").textContent = "no hand"; $("confidence").textContent = ""; }
  const r = s.session.last_refusal;
  if (r) { $("refusal").hidden = false;
    $("refusal").textContent = "refused " + r.kind + ": " + r.reason; }
  else { $("refusal").hidden = true; }
  $("message").textContent = s.message || "";
  if (s.frame_jpeg_b64) {
    cameraImg = new Image();
    cameraImg.onload = () => drawCamera(lastState);
    cameraImg.src = "data:image/jpeg;base64," + s.frame_jpeg_b64;
  }
  drawCamera(s); drawDrawing(s); drawSwarm(s); drawTable(s);
}

function drawCamera(s) {
  const c = $("camera"), g = c.getContext("2d");
  g.fillStyle = "#000"; g.fillRect(0, 0, c.width, c.height);
  if (cameraImg.complete && cameraImg.naturalWidth) g.drawImage(cameraImg, 0, 0, c.width, c.height);
  if (!s || !s.hand_norm) return;
  const P = s.hand_norm.map(([x, y]) => [x * c.width, y * c.height]);
  g.strokeStyle = "#0f0"; g.lineWidth = 2;
  for (const [a, b] of HAND_EDGES) { g.beginPath(); g.moveTo(...P[a]); g.lineTo(...P[b]); g.stroke(); }
  g.fillStyle = "#f00";
  for (const p of P) { g.beginPath(); g.arc(p[0], p[1], 3, 0, 2 * Math.PI); g.fill(); }
}

function polyline(g, pts, sx, sy) {
  if (!pts || pts.length < 1) return;
  g.beginPath(); g.moveTo(pts[0][0] * sx, pts[0][1] * sy);
  for (const p of pts) g.lineTo(p[0] * sx, p[1] * sy);
  g.stroke();
}

function drawDrawing(s) {
  const c = $("drawing"), g = c.getContext("2d");
  const sx = c.width / imageSize[0], sy = c.height / imageSize[1];
  g.clearRect(0, 0, c.width, c.height);
  const d = s.drawing;
  if (d.target) { g.setLineDash([8, 6]); g.strokeStyle = "#999"; g.lineWidth = 2;
    polyline(g, d.target.polyline_px, sx, sy); g.setLineDash([]); }
  g.strokeStyle = "#e22"; g.lineWidth = 4;
  for (const st of d.raw_px) polyline(g, st, sx, sy);
  g.strokeStyle = "#28f"; g.lineWidth = 2;
  for (const st of d.processed_px) polyline(g, st, sx, sy);
}

function bounds(points, pad) {
  let lo = [Infinity, Infinity], hi = [-Infinity, -Infinity];
  for (const p of points) { for (let k = 0; k < 2; k++) {
    lo[k] = Math.min(lo[k], p[k]); hi[k] = Math.max(hi[k], p[k]); } }
  if (!isFinite(lo[0])) { lo = [-5, -5]; hi = [5, 5]; }
  const span = Math.max(hi[0] - lo[0], hi[1] - lo[1], 2) + 2 * pad;
  const mid = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2];
  return { x0: mid[0] - span / 2, y0: mid[1] - span / 2, span };
}

function drawView(id, s, ax) {  // ax: [0, 1] = E/N (top), [0, 2] = E/U (side)
  const c = $(id), g = c.getContext("2d");
  g.clearRect(0, 0, c.width, c.height);
  const vs = s.swarm.vehicles.filter((v) => v.pos_enu_m);
  const pts = [];
  for (const v of vs) pts.push([v.pos_enu_m[ax[0]], v.pos_enu_m[ax[1]]]);
  for (const tr of s.swarm.planned_enu_m) for (const p of tr) pts.push([p[ax[0]], p[ax[1]]]);
  if (ax[1] === 2) pts.push([pts.length ? pts[0][0] : 0, 0]);
  const b = bounds(pts, 1.0);
  const k = Math.min(c.width, c.height) / b.span;
  const X = (x) => (x - b.x0) * k + (c.width - b.span * k) / 2;
  const Y = (y) => c.height - ((y - b.y0) * k + (c.height - b.span * k) / 2);
  g.strokeStyle = "#223"; g.lineWidth = 1;  // 1 m grid
  for (let x = Math.floor(b.x0); x < b.x0 + b.span; x++) { g.beginPath(); g.moveTo(X(x), 0); g.lineTo(X(x), c.height); g.stroke(); }
  for (let y = Math.floor(b.y0); y < b.y0 + b.span; y++) { g.beginPath(); g.moveTo(0, Y(y)); g.lineTo(c.width, Y(y)); g.stroke(); }
  g.strokeStyle = "#28f"; g.lineWidth = 1.5;
  for (const tr of s.swarm.planned_enu_m) {
    g.beginPath(); tr.forEach((p, i) => i ? g.lineTo(X(p[ax[0]]), Y(p[ax[1]])) : g.moveTo(X(p[ax[0]]), Y(p[ax[1]]))); g.stroke();
  }
  vs.forEach((v, i) => {
    const x = X(v.pos_enu_m[ax[0]]), y = Y(v.pos_enu_m[ax[1]]);
    g.fillStyle = v.light_on ? "#fff" : COLORS[i % COLORS.length];
    g.beginPath(); g.arc(x, y, 6, 0, 2 * Math.PI); g.fill();
    if (v.light_on) { g.strokeStyle = "#ff0"; g.lineWidth = 2; g.beginPath(); g.arc(x, y, 9, 0, 2 * Math.PI); g.stroke(); }
    g.fillStyle = "#ccc"; g.font = "11px sans-serif"; g.fillText(v.name, x + 9, y - 6);
  });
}

function drawSwarm(s) { drawView("top", s, [0, 1]); drawView("side", s, [0, 2]); }

function drawTable(s) {  // text only (vehicle names and modes are not trusted as HTML)
  const body = $("drones").querySelector("tbody");
  body.replaceChildren(...s.swarm.vehicles.map((v) => {
    const p = v.pos_enu_m ? v.pos_enu_m.map((x) => x.toFixed(1)).join(", ") : "—";
    const bat = v.battery_frac == null ? "—" : (100 * v.battery_frac).toFixed(0) + " %";
    const prog = v.progress ? v.progress[0] + "/" + v.progress[1] : "—";
    const tr = document.createElement("tr");
    tr.dataset.name = v.name;
    for (const text of [v.name, v.mode + (v.armed ? " (armed)" : ""), p, bat,
      v.light_on ? "on" : "off", prog]) {
      const td = document.createElement("td"); td.textContent = text; tr.appendChild(td);
    }
    return tr;
  }));
}

function send(obj) { if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(obj)); }
for (const id of ["hold_all", "land_all", "return_all"]) {
  $(id).addEventListener("click", () => send({ type: "button", action: id }));
}
$("target").addEventListener("change", (e) => send({ type: "target", shape: e.target.value || null }));

// Mouse drawing: the paper's baseline input, in camera-image pixels.
let mouseDown = false;
function toImage(ev) {
  const c = $("drawing"), r = c.getBoundingClientRect();
  return [(ev.clientX - r.left) * imageSize[0] / r.width, (ev.clientY - r.top) * imageSize[1] / r.height];
}
$("drawing").addEventListener("mousedown", (ev) => { mouseDown = true;
  const [u, v] = toImage(ev); send({ type: "mouse", kind: "draw", u, v }); });
$("drawing").addEventListener("mousemove", (ev) => { if (!mouseDown) return;
  const [u, v] = toImage(ev); send({ type: "mouse", kind: "draw", u, v }); });
window.addEventListener("mouseup", () => { if (mouseDown) { mouseDown = false; send({ type: "mouse", kind: "pen_up" }); } });
connect();

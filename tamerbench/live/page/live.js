// tamerbench live: draws the task the server steps, sends the person's commands.
// No network beyond this server; everything the page needs is in this file.
"use strict";

const token = new URLSearchParams(location.search).get("token") || "";
const $ = (id) => document.getElementById(id);
const canvas = $("task");
const ctx = canvas.getContext("2d");
const live = { session: null, shown: null, sent: 0, acked: 0, plus: 0, minus: 0,
               labels: 0, status: "connecting", ended: false, training: true };
window.live = live;  // for tests and the curious

// --- commands ----------------------------------------------------------------------------

// Commands go out one at a time, in the order they were made: two presses in flight at
// once could reach the server (and the reward log) in the other order.
let outbox = Promise.resolve();

function send(msg) {
  const reply = outbox.then(() => post(msg));
  outbox = reply.catch(() => null);
  return reply;
}

async function post(msg) {
  try {
    const res = await fetch(`/api?token=${encodeURIComponent(token)}`, {
      method: "POST", headers: { "Content-Type": "application/json" },
      body: JSON.stringify(msg) });
    const data = await res.json();
    if (!res.ok) { showError(data.error || `HTTP ${res.status}`); }
    return data;
  } catch (err) {
    showError(`cannot reach the session: ${err}`);
    return null;
  }
}

function press(value) {
  live.sent += 1;
  if (value > 0) { live.plus += 1; } else { live.minus += 1; }
  $("presses").textContent = `${live.plus} / ${live.minus}`;
  flash(value);
  send({ cmd: "press", value, client_ms: performance.now() }).then((d) => {
    if (d && d.ok) { live.acked += 1; }
  });
}

function setTraining(on) {
  live.training = on;
  const b = $("training");
  b.textContent = `Training: ${on ? "on" : "off"}`;
  b.classList.toggle("off", !on);
  send({ cmd: "training", on });
}

function flash(value) {
  const f = $("flash");
  f.textContent = value > 0 ? "+1" : "−1";
  f.className = value > 0 ? "pos" : "neg";
  clearTimeout(flash.timer);
  flash.timer = setTimeout(() => { f.textContent = ""; }, 250);
}

function showError(text) { $("error").textContent = text; }

const KEYS_PLUS = new Set(["ArrowUp", "/", "+", "="]);
const KEYS_MINUS = new Set(["ArrowDown", "z", "Z", "-"]);

document.addEventListener("keydown", (e) => {
  if (e.repeat || e.ctrlKey || e.metaKey || e.altKey) { return; }
  if (KEYS_PLUS.has(e.key)) { press(1); }
  else if (KEYS_MINUS.has(e.key)) { press(-1); }
  else if (e.key === "t" || e.key === "T") { if (!$("training").disabled) { setTraining(!live.training); } }
  else if (e.key === " ") { send({ cmd: "start" }); }
  else { return; }
  e.preventDefault();
});
$("plus").addEventListener("click", () => press(1));
$("minus").addEventListener("click", () => press(-1));
$("start").addEventListener("click", () => send({ cmd: "start" }));
$("stop").addEventListener("click", () => send({ cmd: "stop" }));
$("training").addEventListener("click", () => setTraining(!live.training));

// --- messages from the session -------------------------------------------------------------

const fmt = (x, d = 3) => (x === null || x === undefined || Number.isNaN(x)) ? "–"
  : Number(x).toFixed(d);

function onStatus(m) {
  live.session = m;
  live.status = m.status;
  live.training = m.training_enabled;
  $("status").textContent = m.status;
  $("setup").textContent = `${m.task} (${m.variant}) · ${m.technique} · ${m.mode} · ` +
    `${m.episodes} episodes, training ${m.train_start}…${m.train_start + m.train_episodes - 1}` +
    ` · ${m.wall_seconds} s a step`;
  const b = $("training");
  b.textContent = `Training: ${m.training_enabled ? "on" : "off"}`;
  b.classList.toggle("off", !m.training_enabled);
  b.disabled = m.mode !== "simultaneous";
  $("hint").textContent = m.mode !== "simultaneous"
    ? `sequential: the first ${m.train_episodes} episodes train a TAMER-only agent`
    : "the training control applies from the next step, within the training episodes";
  $("start").disabled = m.status !== "ready";
}

function onShow(m) {
  live.shown = m;
  $("episode").textContent = m.counted ? `${m.episode_counted}` : `training ${m.episode}`;
  $("step").textContent = `${m.step}`;
  $("return").textContent = fmt(m.ret, 0);
  $("beta").textContent = fmt(m.beta, 3);
  $("chooser").textContent = m.chooser;
  $("train").textContent = m.training ? "on" : "off";
  live.labels = m.labels;
  $("labels").textContent = `${m.labels}`;
  draw(m);
}

function onEpisode(m) {
  const row = document.createElement("tr");
  const cells = [m.counted ? m.episode_counted : `t${m.episode}`, fmt(m.reward, 0), m.steps,
                 m.training ? "yes" : "no", m.presses, fmt(m.mean_beta, 3)];
  for (const c of cells) { const td = document.createElement("td"); td.textContent = c; row.appendChild(td); }
  const body = $("episodes").querySelector("tbody");
  body.prepend(row);
  while (body.children.length > 12) { body.lastChild.remove(); }
}

const events = new EventSource(`/events?token=${encodeURIComponent(token)}`);
events.onmessage = (ev) => {
  const m = JSON.parse(ev.data);
  if (m.type === "status") { onStatus(m); }
  else if (m.type === "show") { onShow(m); }
  else if (m.type === "episode") { onEpisode(m); }
  else if (m.type === "error") { showError(m.error); }
  else if (m.type === "end") { live.ended = true; events.close(); $("status").textContent = "saved"; }
};
events.onerror = () => { if (!live.ended) { showError("event stream interrupted; retrying…"); } };

// --- drawing -------------------------------------------------------------------------------

function arrow(x, y, dir, color) {
  if (dir === 0) { return; }
  ctx.strokeStyle = color; ctx.fillStyle = color; ctx.lineWidth = 3;
  ctx.beginPath(); ctx.moveTo(x, y); ctx.lineTo(x + 40 * dir, y); ctx.stroke();
  ctx.beginPath(); ctx.moveTo(x + 48 * dir, y); ctx.lineTo(x + 36 * dir, y - 7);
  ctx.lineTo(x + 36 * dir, y + 7); ctx.closePath(); ctx.fill();
}

function drawMountainCar(s, action) {
  const W = canvas.width, H = canvas.height, lo = -1.2, hi = 0.6;
  const px = (x) => 30 + (x - lo) / (hi - lo) * (W - 60);
  const py = (x) => H - 60 - (Math.sin(3 * x) + 1) / 2 * (H - 140);
  ctx.strokeStyle = "#555"; ctx.lineWidth = 2; ctx.beginPath();
  for (let i = 0; i <= 200; i++) {
    const x = lo + (hi - lo) * i / 200;
    if (i === 0) { ctx.moveTo(px(x), py(x)); } else { ctx.lineTo(px(x), py(x)); }
  }
  ctx.stroke();
  const gx = px(0.5), gy = py(0.5);
  ctx.strokeStyle = "#333"; ctx.beginPath(); ctx.moveTo(gx, gy); ctx.lineTo(gx, gy - 40); ctx.stroke();
  ctx.fillStyle = "#e0a800"; ctx.fillRect(gx, gy - 40, 22, 13);
  const x = s[0], cx = px(x), cy = py(x), slope = Math.atan(-3 * Math.cos(3 * x) *
    ((H - 140) / 2) / ((W - 60) / (hi - lo)));
  ctx.save(); ctx.translate(cx, cy); ctx.rotate(slope);
  ctx.fillStyle = "#24323f"; ctx.fillRect(-18, -20, 36, 14);
  ctx.fillStyle = "#111"; ctx.beginPath(); ctx.arc(-11, -4, 5, 0, 7); ctx.arc(11, -4, 5, 0, 7); ctx.fill();
  ctx.restore();
  arrow(cx, cy - 40, action - 1, "#1565c0");
}

function drawCartPole(s, action) {
  const W = canvas.width, H = canvas.height, scale = (W - 80) / 4.8, ground = H - 80;
  const cx = W / 2 + s[0] * scale;
  ctx.strokeStyle = "#555"; ctx.lineWidth = 2;
  ctx.beginPath(); ctx.moveTo(40, ground); ctx.lineTo(W - 40, ground); ctx.stroke();
  ctx.fillStyle = "#24323f"; ctx.fillRect(cx - 30, ground - 24, 60, 24);
  const len = 1.0 * scale;  // the pole's full length (half-length 0.5 m)
  ctx.strokeStyle = "#b8860b"; ctx.lineWidth = 7; ctx.beginPath();
  ctx.moveTo(cx, ground - 24);
  ctx.lineTo(cx + len * Math.sin(s[2]), ground - 24 - len * Math.cos(s[2])); ctx.stroke();
  arrow(cx, ground + 30, action === 1 ? 1 : -1, "#1565c0");
}

function draw(m) {
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const task = live.session ? live.session.task : "mountain_car";
  if (task === "cart_pole") { drawCartPole(m.state, m.action); }
  else { drawMountainCar(m.state, m.action); }
  ctx.fillStyle = m.training ? "#1a7f37" : "#888"; ctx.font = "16px system-ui, sans-serif";
  ctx.fillText(m.training ? "training" : "not training", 12, 22);
  ctx.fillStyle = "#333";
  ctx.fillText(`chosen by ${m.chooser}`, 12, 44);
}

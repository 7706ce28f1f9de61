// dempref's front end: start, demonstrate, answer questions, see the result; and the
// user-study pages. Plain JavaScript, no build step; talks to the JSON API of server.py.
"use strict";

const app = document.getElementById("app");
const stepLabel = document.getElementById("step");
let cleanup = [];

// ----- helpers ----------------------------------------------------------------------------
function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "onclick" || k === "onchange" || k === "oninput" || k === "ontoggle") el[k] = v;
    else if (k === "text") el.textContent = v;
    else if (v !== false && v !== null && v !== undefined) el.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children.flat()) el.append(c instanceof Node ? c : document.createTextNode(c));
  return el;
}

function showError(message) {
  const box = document.getElementById("error");
  if (!message) {
    box.hidden = true;
    return;
  }
  box.textContent = message;
  box.hidden = false;
}

async function api(path, options = {}) {
  const init = { credentials: "same-origin", headers: {}, ...options };
  if (options.json !== undefined) {
    init.method = init.method || "POST";
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(options.json);
  }
  if (options.password) init.headers["X-Study-Password"] = options.password;
  if (options.token) init.headers.Authorization = `Bearer ${options.token}`;
  const response = await fetch(path, init);
  const data = await response.json().catch(() => ({}));
  if (!response.ok) {
    const error = new Error(data.detail || `${response.status} ${response.statusText}`);
    error.status = response.status;
    throw error;
  }
  return data;
}

function onKey(handler) {
  document.addEventListener("keydown", handler);
  cleanup.push(() => document.removeEventListener("keydown", handler));
}

// Keys typed into a form field are the field's, not the page's shortcuts.
const typing = (e) => ["INPUT", "TEXTAREA", "SELECT"].includes(e.target.tagName);

function page(title, step) {
  for (const f of cleanup) f();
  cleanup = [];
  showError(null);
  app.replaceChildren();
  document.title = `dempref — ${title}`;
  stepLabel.textContent = step || "";
  return app;
}

const plural = (n, word, many = `${word}s`) => `${n} ${n === 1 ? word : many}`;
const fmt = (x, digits = 2) => (x === null || x === undefined ? "–" : Number(x).toFixed(digits));
const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

// The page says when both options of a question (or the result) are playable: the
// benchmark and the browser tests read this.
function markPlayable(what) {
  window.demprefPlayable = { ...what, at: performance.now() };
  app.dataset.playable = String(what.number ?? what.kind);
}

// ----- synchronized animation players -----------------------------------------------------
// An animation is either a JPEG strip of frames in a grid (media.py), or drawn here from the
// trajectory's states by the drawer its domain's presentation names (players.py: the road,
// the state plots, the lander). Every player of a group shows the frame of the same clock,
// so options play, pause and replay together; state plots share one y scale per subsystem.
// `min`: the narrowest (CSS px) a drawn player may be squeezed to beside another one.
const DRAWERS = {
  road: { min: 140, draw: (ctx, m, i) => Driver.draw(ctx, m.states[i], m.other_states[i], i) },
  "state-plots": { min: 290, sharedScales: true, draw: (ctx, m, i, group) => LDSPlot.draw(ctx, m, i, group.ldsScales()) },
  lander: { min: 290, draw: (ctx, m, i) => Live.lander.draw(ctx, m.scene, m.poses[i], m.actions[i - 1], i, m.horizon) },
};

// Display width (CSS px) and the narrowest a player may be squeezed to beside another one.
function displaySize(meta) {
  if (meta.kind === "drawn") return { width: meta.frame_width, min: DRAWERS[meta.drawer].min };
  return { width: Math.min(440, Math.round(meta.frame_width * 1.35)), min: 290 };
}

function drawMessage(canvas, title, message) {
  canvas.width = 320;
  canvas.height = 200;
  const ctx = canvas.getContext("2d");
  ctx.fillStyle = "#fde8e8";
  ctx.fillRect(0, 0, canvas.width, canvas.height);
  ctx.fillStyle = "#8a1c1c";
  ctx.font = "bold 15px system-ui, sans-serif";
  ctx.fillText(title, 12, 28);
  ctx.font = "13px system-ui, sans-serif";
  let y = 52, lineText = "";
  for (const word of message.split(/\s+/)) {
    if (ctx.measureText(lineText + word).width > canvas.width - 24) {
      ctx.fillText(lineText, 12, y);
      y += 18;
      lineText = "";
    }
    lineText += word + " ";
  }
  ctx.fillText(lineText, 12, y);
}

class PlayerGroup {
  constructor() {
    this.players = [];
    this.t = 0;
    this.playing = false;
    this.last = null;
    this.raf = null;
    this.scales = null;
    this.onchange = () => {};
    cleanup.push(() => this.pause());
  }

  // Loads the animation of `url` into `canvas`; on failure the canvas says why, and the
  // error is thrown to the caller (a gallery then does not offer that try).
  async add(canvas, url) {
    let meta, image = null;
    try {
      meta = await api(url);
      if (meta.kind === "strip") {
        image = new Image();
        image.src = meta.strip_url;
        await image.decode();
      }
    } catch (error) {
      drawMessage(canvas, "This animation could not be shown", "The reason is at the top of the page.");
      canvas.dataset.failed = "true";
      throw error;
    }
    canvas.width = meta.frame_width;
    canvas.height = meta.frame_height;
    canvas.dataset.duration = String((meta.n_frames - 1) / meta.fps); // seconds it plays
    const size = displaySize(meta);
    canvas.style.width = `${size.width}px`;
    if (canvas.parentElement) canvas.parentElement.style.flex = `1 1 ${size.min}px`;
    const player = { canvas, meta, image };
    this.players.push(player);
    this.scales = null;
    this.draw();
    canvas.dataset.ready = "true";
    return player;
  }

  ldsScales() {
    if (!this.scales) this.scales = LDSPlot.scales(this.players.filter((p) => p.meta.kind === "drawn" && DRAWERS[p.meta.drawer].sharedScales).map((p) => p.meta));
    return this.scales;
  }

  get duration() {
    return Math.max(0, ...this.players.map((p) => (p.meta.n_frames - 1) / p.meta.fps));
  }

  draw() {
    for (const p of this.players) {
      const m = p.meta;
      const i = Math.max(0, Math.min(m.n_frames - 1, Math.floor(this.t * m.fps)));
      const ctx = p.canvas.getContext("2d");
      if (m.kind === "drawn") {
        DRAWERS[m.drawer].draw(ctx, m, i, this);
        continue;
      }
      const sx = (i % m.columns) * m.frame_width;
      const sy = Math.floor(i / m.columns) * m.frame_height;
      ctx.drawImage(p.image, sx, sy, m.frame_width, m.frame_height, 0, 0, m.frame_width, m.frame_height);
    }
  }

  tick(now) {
    if (!this.playing) return;
    if (this.last !== null) this.t += (now - this.last) / 1000;
    this.last = now;
    if (this.t >= this.duration) {
      this.t = this.duration;
      this.draw();
      this.pause();
      return;
    }
    this.draw();
    this.raf = requestAnimationFrame((n) => this.tick(n));
  }

  play() {
    if (this.playing || !this.players.length) return;
    if (this.t >= this.duration) this.t = 0;
    this.playing = true;
    this.last = null;
    this.raf = requestAnimationFrame((n) => this.tick(n));
    this.onchange();
  }

  pause() {
    this.playing = false;
    if (this.raf) cancelAnimationFrame(this.raf);
    this.raf = null;
    this.onchange();
  }

  toggle() {
    this.held = this.playing; // paused by the person: nothing restarts it by itself
    this.playing ? this.pause() : this.play();
  }

  replay() {
    this.t = 0;
    this.draw();
    this.pause();
    this.play();
  }

  // Play / Pause and Replay buttons, and the keys their hint names (space, r) on this page.
  controls() {
    const toggle = h("button", { class: "secondary", "data-testid": "play", onclick: () => this.toggle() }, "Play");
    const replay = h("button", { class: "secondary", "data-testid": "replay", onclick: () => this.replay() }, "Replay");
    this.onchange = () => (toggle.textContent = this.playing ? "Pause" : "Play");
    onKey((e) => {
      if (typing(e) || e.ctrlKey || e.metaKey || e.altKey) return;
      if (e.key === " ") this.toggle();
      else if (e.key === "r") this.replay();
      else return;
      e.preventDefault(); // no page scroll, and no second toggle by a focused button
    });
    return h("div", { class: "player-controls" }, toggle, replay, h("span", { class: "hint" }, "space: play/pause · r: replay"));
  }
}

// ----- routing --------------------------------------------------------------------------
async function route() {
  const parts = location.hash.replace(/^#\/?/, "").split("/").filter(Boolean);
  try {
    if (parts[0] === "s" && parts[2] === "demo") return await demoPage(parts[1]);
    if (parts[0] === "s" && parts[2] === "query") return await queryPage(parts[1]);
    if (parts[0] === "s" && parts[2] === "result") return await resultPage(parts[1]);
    if (parts[0] === "resume") return await resumePage(parts[1], parts[2]);
    if (parts[0] === "study" && parts[1] === "new") return await studyNewPage();
    if (parts[0] === "study" && parts[2] === "join") return await studyJoinPage(parts[1]);
    if (parts[0] === "study" && parts[2] === "dashboard") return await dashboardPage(parts[1]);
    if (parts[0] === "p" && parts[2] === "query") return await participantPage(parts[1]);
    return await startPage();
  } catch (error) {
    if (error.status === 403 && parts[0] === "s") return otherBrowserPage(parts[1]);
    showError(error.message);
  }
}
window.addEventListener("hashchange", route);
window.addEventListener("load", route);

// A session opened where it was not started: say how to continue it here.
function otherBrowserPage(id) {
  const root = page("another browser", "Session");
  root.append(h("div", { class: "card", "data-testid": "other-browser" },
    h("h1", {}, "This session was started in another browser"),
    h("p", {}, "Its demonstrations and answers are kept, but only the browser that started it can open it. To continue it here, go back to that browser and choose “Continue on another device” under the session; open the link it shows in this browser."),
    h("p", {}, h("a", { href: "#/" }, "Or start a new session here"), ".")));
  return root;
}

async function resumePage(id, token) {
  const root = page("resume", "Session");
  root.append(h("div", { class: "card" }, h("p", {}, "Opening the session…")));
  const state = await api(`/api/sessions/${id}/resume`, { method: "POST", token });
  history.replaceState(null, "", location.pathname); // the token leaves the address bar
  location.hash = state.done ? `#/s/${id}/result` : state.n_answers ? `#/s/${id}/query` : `#/s/${id}/demo`;
}

// "Continue on another device": the session's resume link, fetched when opened.
function resumeOffer(id) {
  const out = h("div");
  const details = h("details", { class: "resume", "data-testid": "resume" },
    h("summary", {}, "Continue on another device"), out);
  details.ontoggle = async () => {
    if (!details.open || out.childElementCount) return;
    try {
      const { url } = await api(`/api/sessions/${id}/resume-link`);
      const link = h("input", { readonly: true, value: location.origin + url, "data-testid": "resume-link", "aria-label": "resume link" });
      const copy = h("button", { class: "secondary", onclick: () => navigator.clipboard && navigator.clipboard.writeText(link.value) }, "Copy");
      out.append(h("p", { class: "hint" }, "Open this link in the other browser to continue this session there. Anyone with the link can continue it: keep it to yourself."), h("div", { class: "row" }, link, copy));
    } catch (error) {
      showError(error.message);
    }
  };
  return details;
}

// ----- start ------------------------------------------------------------------------------
async function startPage() {
  const root = page("start", "1 · Start");
  const offered = await api("/api/domains");
  const { domains, default: fallback, default_costs_by_reward: costsByReward } = offered;
  const field = (label, input, help) => h("label", {}, h("span", {}, label), input, help ? h("small", {}, help) : "");
  const titles = offered.titles || {};
  const domain = h("select", { name: "domain" }, domains.map((d) => h("option", { value: d, selected: d === fallback }, titles[d] ?? d)));
  // The server lists what the library offers; a few names get words, the rest show as named.
  const queryWords = { weak: "weak — A, B or About Equal", strict: "strict — A or B" };
  const acquisitionWords = { information: "information gain", volume: "volume removal", "max-regret": "maximum regret", thompson: "Thompson sampling" };
  const queryType = h("select", { name: "query_type" },
    offered.query_types.map((q) => h("option", { value: q, selected: q === "weak" }, queryWords[q] ?? q)));
  const acquisition = h("select", { name: "acquisition" },
    offered.acquisitions.map((a) => h("option", { value: a, selected: a === "information" }, acquisitionWords[a] ?? a)));
  const cost = h("input", { name: "cost", type: "number", min: "0", max: "5", step: "any", value: String(costsByReward.linear[fallback] ?? 0) });
  // Each robot's default cost, tuned for each reward model; set when either changes. A
  // robot with no tuned cost starts with none, and the page says so.
  const untuned = offered.untuned_costs || {};
  const costNote = h("span", { "data-testid": "cost-untuned" });
  const defaultCost = () => {
    const costs = costsByReward[reward.value] ?? costsByReward.linear;
    if (domain.value in costs) cost.value = String(costs[domain.value]);
    const notTuned = (untuned[reward.value] ?? untuned.linear ?? []).includes(domain.value);
    costNote.textContent = notTuned ? " No cost is tuned for this robot: it starts with none, so it asks until the limit unless you set one." : "";
  };
  domain.onchange = defaultCost;
  const costKind = h("select", { name: "cost_kind" },
    h("option", { value: "constant", selected: true }, "the same for every question"),
    h("option", { value: "interpretability" }, "cheaper when one feature stands out"));
  const rewardWords = { linear: "a weight per feature (linear)", gp: "any smooth function (Gaussian process)" };
  const reward = h("select", { name: "reward", "data-testid": "reward" },
    offered.rewards.map((r) => h("option", { value: r, selected: r === offered.default_reward }, rewardWords[r] ?? r)));
  // A reward that takes one cost kind (a GP reward's questions all cost the same: the
  // interpretability cost is defined on weights) fixes the choice.
  reward.onchange = () => {
    const kinds = offered.reward_costs[reward.value];
    const fixed = kinds.length === 1;
    if (fixed) costKind.value = kinds[0];
    costKind.disabled = fixed;
    defaultCost();
  };
  defaultCost(); // the default robot's note
  const maxQueries = h("input", { name: "max_queries", type: "number", min: "1", max: "500", value: "20" });
  const start = h("button", { type: "submit", "data-testid": "start" }, "Start");
  const preparing = h("div", { class: "preparing", "data-testid": "preparing", hidden: true });
  const form = h("form", { class: "card form" },
    h("h1", {}, "Teach the robot what you want"),
    h("p", {}, "First you may show the robot how you would do it (a demonstration). Then it asks you easy questions: which of two behaviours do you prefer? It stops by itself when more questions are not worth your time."),
    field("Robot", domain),
    field("Questions", queryType),
    field("How questions are chosen", acquisition),
    field("What the robot learns", reward, "A Gaussian process can learn preferences such as \u201ca speed inside a band\u201d that no weight per feature can express; it needs more questions."),
    field("Cost of a question (bits)", cost, ["The robot stops when it expects to learn less than this from the next question (information gain only). Each robot's default is tuned so that a typical session stops before the limit.", costNote]),
    field("Cost kind", costKind),
    field("At most this many questions", maxQueries),
    start, preparing);
  form.onsubmit = async (event) => {
    event.preventDefault();
    start.disabled = true;
    try {
      await prepare(domain.value, preparing);
      const session = await api("/api/sessions", {
        json: {
          domain: domain.value,
          choice: queryType.value,
          acquisition: acquisition.value,
          cost: Number(cost.value),
          cost_kind: costKind.value,
          reward: reward.value,
          max_queries: Math.round(Number(maxQueries.value)),
        },
      });
      location.hash = `#/s/${session.id}/demo`;
    } catch (error) {
      showError(error.message);
      start.disabled = false;
      preparing.hidden = true;
    }
  };
  // An own trajectory set: features (.npz with 'features' (N, d), optionally 'names') and
  // one GIF or video per trajectory, in the order of the features (sorted by file name).
  const npz = h("input", { type: "file", accept: ".npz", "data-testid": "upload-features" });
  const videos = h("input", { type: "file", accept: ".gif,.mp4,.webm", multiple: true, "data-testid": "upload-media" });
  const upload = h("button", { type: "button", class: "secondary", "data-testid": "upload" }, "Upload");
  const uploaded = h("span", { class: "hint" });
  upload.onclick = async () => {
    if (!npz.files.length || !videos.files.length) return showError("Choose the .npz file and the animations first.");
    const data = new FormData();
    data.append("features", npz.files[0]);
    const files = Array.from(videos.files).sort((a, b) => a.name.localeCompare(b.name, undefined, { numeric: true }));
    for (const f of files) data.append("media", f);
    upload.disabled = true;
    try {
      const response = await fetch("/api/trajectory-sets", { method: "POST", body: data, credentials: "same-origin" });
      const body = await response.json().catch(() => ({}));
      if (!response.ok) throw new Error(body.detail || response.statusText);
      domain.append(h("option", { value: body.domain }, `your set (${files.length} trajectories)`));
      domain.value = body.domain;
      uploaded.textContent = `Uploaded: ${files.length} trajectories.`;
      showError(null);
    } catch (error) {
      showError(error.message);
    } finally {
      upload.disabled = false;
    }
  };
  const own = h("details", { class: "card" },
    h("summary", {}, "Or use your own trajectory set"),
    h("p", { class: "hint" }, "An .npz file with an array 'features' of shape (N, d) (and optionally 'names'), and one GIF, MP4 or WebM per trajectory; the animations are matched to the features in the order of their file names."),
    h("div", { class: "row wrap" }, h("label", {}, "features ", npz), h("label", {}, "animations ", videos), upload), uploaded);
  root.append(form, own, h("p", { class: "hint" }, "Running a study? ", h("a", { href: "#/study/new" }, "Set up a user study"), "."));
}

// The first session of a robot waits while its candidate questions are simulated: a bar
// with the simulator's own progress and an estimate of the time left.
async function prepare(domain, box) {
  let status = await api("/api/preparations", { json: { domain } });
  // A build that failed says why at once, e.g. the command that installs a missing simulator.
  if (status.failed) throw new Error(`The robot's questions could not be prepared: ${status.error}`);
  if (status.ready) return;
  const fill = h("div", { class: "fill", style: "width:0%" });
  const text = h("p", { class: "progress-text", "data-testid": "preparing-text" }, "Starting the simulator…");
  const tries = status.unit === "trajectories";
  box.replaceChildren(
    h("h2", {}, `Preparing ${domain} for its first session`),
    h("p", {}, tries
      ? "The robot simulates a few hundred random tries to choose its first questions from; more are simulated while you answer. This happens once; later sessions start at once."
      : "The robot simulates thousands of random tries to choose its questions from. This happens once; later sessions start at once."),
    h("div", { class: "bar", role: "progressbar", "aria-label": "preparation" }, fill), text);
  box.hidden = false;
  while (!status.ready) {
    if (status.failed) throw new Error(`The robot's questions could not be prepared: ${status.error}`);
    const percent = Math.round(100 * status.fraction);
    fill.style.width = `${percent}%`;
    if (status.n_total) {
      const left = status.eta_seconds === null ? "estimating the time left" : `about ${Math.max(1, Math.round(status.eta_seconds))} s left`;
      text.textContent = `${status.n_done.toLocaleString()} of ${status.n_total.toLocaleString()} ${tries ? "random tries" : "questions"} simulated (${percent} %) · ${left}`;
    } else {
      text.textContent = `Starting the simulator… (${Math.round(status.elapsed)} s)`;
    }
    await sleep(250);
    status = await api("/api/preparations", { json: { domain } });
  }
  fill.style.width = "100%";
  text.textContent = `Ready after ${Math.round(status.elapsed)} s.`;
}

// ----- demonstrations ------------------------------------------------------------------------
async function demoPage(id) {
  const state = await api(`/api/sessions/${id}`);
  if (state.done) return (location.hash = `#/s/${id}/result`);
  if (state.n_answers > 0) return (location.hash = `#/s/${id}/query`);
  const root = page("demonstrate", "2 · Show the robot (optional)");
  const kept = h("p", { class: "kept", "data-testid": "kept" }, `Demonstrations kept: ${state.n_demonstrations}.`);
  const next = h("button", { "data-testid": "to-questions", onclick: () => (location.hash = `#/s/${id}/query`) }, "Continue to the questions →");
  if (state.teleop_mode === "server" && Live[state.live]) root.append(serverTeleop(id, kept, Live[state.live]));
  else if (state.teleoperation) root.append(teleop(id, kept));
  else root.append(await gallery(id, state, kept));
  root.append(h("div", { class: "card row wrap" }, kept, next), resumeOffer(id));
}

// Shared by the live demonstrations: play frames 0..last of `draw`, `dt` seconds apart
// (returns the interval, for clearInterval), and keep a demonstration: `body` holds its
// `controls` (teleoperation) or the picked `trajectory` (gallery).
function playFrames(draw, last, dt) {
  let t = 0;
  const timer = setInterval(() => {
    draw(t);
    if (++t > last) clearInterval(timer);
  }, dt * 1000);
  return timer;
}

// Keeps in `keys` the held keys that `accepts` (letters lower-cased), calling
// `onPress(key)` on each press; the listeners go when the page does.
function trackKeys(keys, accepts, onPress) {
  const name = (e) => (e.key.length === 1 ? e.key.toLowerCase() : e.key);
  const down = (e) => {
    const key = name(e);
    if (!accepts(key)) return;
    e.preventDefault();
    keys.add(key);
    onPress(key);
  };
  const up = (e) => keys.delete(name(e));
  document.addEventListener("keydown", down);
  document.addEventListener("keyup", up);
  cleanup.push(() => {
    document.removeEventListener("keydown", down);
    document.removeEventListener("keyup", up);
  });
}

// On-screen controls for touch screens (and mice): each button holds its key in `keys`
// while it is pressed, exactly as trackKeys does for the keyboard, and calls onPress(key).
function touchPad(keys, buttons, onPress) {
  const pad = h("div", { class: "touchpad", role: "group", "aria-label": "on-screen controls", "data-testid": "touchpad" });
  for (const [key, label] of buttons) {
    const button = h("button", { type: "button", class: "secondary pad-key", "data-key": key }, label);
    const release = () => {
      keys.delete(key);
      button.classList.remove("held");
    };
    button.addEventListener("pointerdown", (e) => {
      e.preventDefault();
      try {
        button.setPointerCapture(e.pointerId); // keep the key while the finger slides off
      } catch (_) { /* a synthetic event without a live pointer */ }
      keys.add(key);
      button.classList.add("held");
      onPress(key);
    });
    for (const type of ["pointerup", "pointercancel", "lostpointercapture"]) button.addEventListener(type, release);
    button.addEventListener("contextmenu", (e) => e.preventDefault()); // a long press is not a menu
    pad.append(button);
  }
  cleanup.push(() => keys.clear());
  return pad;
}

const DRIVER_TOUCH = [["ArrowLeft", "◀ left"], ["ArrowUp", "▲ faster"], ["ArrowDown", "▼ brake"], ["ArrowRight", "right ▶"]];

// The card of a live demonstration: title, instructions, the stage and its buttons.
function demoCard(title, help, canvas, side) {
  return h("div", { class: "card demo" },
    h("h1", {}, title),
    h("p", {}, help),
    h("div", { class: "stage-row" }, canvas, h("div", { class: "side" }, ...side)));
}

async function keepDemonstration(id, body, kept) {
  // Controls not given (stopped before the horizon) are padded with zeros by the server.
  const result = await api(`/api/sessions/${id}/demonstrations`, { json: body });
  const last = result.description ? ` The last one: ${result.description}` : "";
  kept.textContent = `Demonstrations kept: ${result.n_demonstrations}.${last}`;
  return result;
}

function teleop(id, kept) {
  const canvas = h("canvas", { width: 400, height: 500, class: "stage", "data-testid": "drive-canvas" });
  const ctx = canvas.getContext("2d");
  const other = Driver.otherStates();
  const keys = new Set();
  let controls = [], states = [], timer = null, mode = "idle";
  const status = h("p", { class: "status", "data-testid": "drive-status" }, "Press ↑ or “Start driving”.");
  const startBtn = h("button", { "data-testid": "drive-start", onclick: () => start() }, "Start driving");
  const replayBtn = h("button", { class: "secondary", disabled: true, "data-testid": "drive-replay", onclick: () => replay() }, "Replay");
  const keepBtn = h("button", { disabled: true, "data-testid": "drive-keep", onclick: () => keep() }, "Keep");
  const discardBtn = h("button", { class: "secondary", disabled: true, "data-testid": "drive-discard", onclick: () => reset() }, "Discard");
  Driver.draw(ctx, Driver.rollout([])[0], other[0], 0);

  function control() {
    // ← steers left (positive steer turns counter-clockwise), → right; ↑ accelerates,
    // ↓ brakes; with no key the car holds its cruising speed.
    const steer = (keys.has("ArrowLeft") ? 1 : 0) - (keys.has("ArrowRight") ? 1 : 0);
    const acc = keys.has("ArrowUp") ? 1 : keys.has("ArrowDown") ? -1 : 0.4;
    return [steer, acc];
  }

  function start() {
    if (mode === "driving") return;
    reset();
    mode = "driving";
    startBtn.disabled = true;
    states = Driver.rollout([]);
    const t0 = performance.now();
    status.textContent = "Driving… (arrow keys)";
    // Step at the domain's real time step: catch up on late timer ticks.
    timer = setInterval(() => {
      const due = Math.min(Driver.HORIZON, Math.floor((performance.now() - t0) / (Driver.DT * 1000)));
      while (controls.length < due) {
        const u = control();
        controls.push(u);
        states.push(Driver.eulerStep(states[states.length - 1], u));
      }
      const t = controls.length;
      Driver.draw(ctx, states[t], other[t], t);
      if (t >= Driver.HORIZON) finish();
    }, 20);
  }

  function finish() {
    clearInterval(timer);
    timer = null;
    mode = "done";
    startBtn.disabled = false;
    startBtn.textContent = "Drive again";
    status.textContent = "Done. Replay it, keep it as a demonstration, or discard it.";
    replayBtn.disabled = keepBtn.disabled = discardBtn.disabled = false;
  }

  function replay() {
    clearInterval(timer);
    timer = playFrames((t) => Driver.draw(ctx, states[t], other[t], t), Driver.HORIZON, Driver.DT);
  }

  async function keep() {
    keepBtn.disabled = true;
    try {
      await keepDemonstration(id, { controls }, kept);
      reset();
      status.textContent = "Kept. Drive again, or continue to the questions.";
    } catch (error) {
      showError(error.message);
      keepBtn.disabled = false;
    }
  }

  function reset() {
    clearInterval(timer);
    timer = null;
    mode = "idle";
    controls = [];
    states = Driver.rollout([]);
    Driver.draw(ctx, states[0], other[0], 0);
    replayBtn.disabled = keepBtn.disabled = discardBtn.disabled = true;
    status.textContent = "Press ↑ or “Start driving”.";
  }

  const onPress = (key) => {
    if (mode === "idle" && key === "ArrowUp") start();
  };
  trackKeys(keys, (key) => key.startsWith("Arrow"), onPress);
  const pad = touchPad(keys, DRIVER_TOUCH, onPress);
  cleanup.push(() => clearInterval(timer));
  return demoCard("Drive the way you like it",
    "You are the red car; the yellow car will cut into your lane. Steer with ← →, accelerate with ↑, brake with ↓ (on a touch screen, hold the buttons). The drive lasts 5 seconds.",
    canvas, [status, pad, startBtn, replayBtn, keepBtn, discardBtn]);
}

// Lunar Lander and Fetch: the server steps the simulator, the browser reads the keys at the
// domain's time step, draws the poses and records one action per control step.
function serverTeleop(id, kept, robot) {
  const fetchArm = robot === Live.arm;
  const canvas = h("canvas", { width: fetchArm ? 640 : 600, height: fetchArm ? 320 : 450, class: "stage", "data-testid": "teleop-canvas" });
  const ctx = canvas.getContext("2d");
  const keys = new Set();
  let episode = null, controls = [], poses = [], actions = [], mode = "idle", timer = null, generation = 0;
  const status = h("p", { class: "status", "data-testid": "teleop-status" }, "Loading…");
  const startBtn = h("button", { "data-testid": "teleop-start", onclick: async () => {
    if (mode === "done") await reset();
    start();
  } }, "Start");
  const replayBtn = h("button", { class: "secondary", disabled: true, "data-testid": "teleop-replay", onclick: () => replay() }, "Replay");
  const keepBtn = h("button", { disabled: true, "data-testid": "teleop-keep", onclick: () => keep() }, "Keep");
  const discardBtn = h("button", { class: "secondary", disabled: true, "data-testid": "teleop-discard", onclick: () => reset() }, "Discard");
  const draw = (t) => robot.draw(ctx, episode.scene, poses[t], actions[t - 1], t, episode.horizon, poses.slice(0, t + 1));
  const base = `/api/sessions/${id}/teleop`;

  async function open() {
    // A fresh episode, ready before the person starts (the first one builds the simulator).
    const mine = ++generation;
    const next = await api(base, { method: "POST" });
    if (mine !== generation) return;
    episode = next;
    poses = [episode.pose];
    draw(0);
    status.textContent = "Press a key or “Start”.";
    startBtn.textContent = "Start";
    startBtn.disabled = false;
  }

  async function start() {
    if (mode !== "idle" || !episode) return;
    mode = "running";
    startBtn.disabled = true;
    status.textContent = "Running… (keys)";
    const { dt, horizon, max_repeat: maxRepeat, teleop_id: tid } = episode;
    const t0 = performance.now();
    const mine = generation;
    // Real time: each request advances the steps that are due (at most maxRepeat, at least
    // one), holding the current action; a request is sent at most every 40 ms.
    while (mode === "running" && mine === generation) {
      const due = Math.floor((performance.now() - t0) / (dt * 1000));
      const repeat = Math.max(1, Math.min(maxRepeat, due - controls.length, horizon - controls.length));
      const action = robot.action(keys);
      let r;
      try {
        r = await api(`${base}/${tid}/step`, { json: { action, repeat } });
      } catch (error) {
        showError(error.message);
        return finish();
      }
      if (mine !== generation) return;
      for (let i = 0; i < r.applied; i++) {
        controls.push(action);
        actions.push(action);
        poses.push(r.poses[i]);
      }
      draw(controls.length);
      if (r.done) return finish(r.reason);
      const ahead = (controls.length * dt * 1000) - (performance.now() - t0);
      await new Promise((resolve) => setTimeout(resolve, Math.max(40, ahead)));
    }
  }

  function finish(reason) {
    mode = "done";
    const tid = episode && episode.teleop_id;
    if (tid) api(`${base}/${tid}`, { method: "DELETE" }).catch(() => {});
    status.textContent = (reason === "ended" ? "The episode ended. " : "Done. ") + "Replay it, keep it as a demonstration, or discard it.";
    replayBtn.disabled = keepBtn.disabled = discardBtn.disabled = startBtn.disabled = false;
    startBtn.textContent = "Again";
  }

  function replay() {
    clearInterval(timer);
    timer = playFrames(draw, poses.length - 1, episode.dt);
  }

  async function keep() {
    keepBtn.disabled = true;
    try {
      await keepDemonstration(id, { controls }, kept);
      await reset();
      status.textContent = "Kept. Go again, or continue to the questions.";
    } catch (error) {
      showError(error.message);
      keepBtn.disabled = false;
    }
  }

  async function reset() {
    clearInterval(timer);
    timer = null;
    if (mode === "running" && episode) api(`${base}/${episode.teleop_id}`, { method: "DELETE" }).catch(() => {});
    mode = "idle";
    controls = [];
    actions = [];
    episode = null;
    startBtn.disabled = true;
    replayBtn.disabled = keepBtn.disabled = discardBtn.disabled = true;
    status.textContent = "Loading…";
    try {
      await open();
    } catch (error) {
      showError(error.message);
    }
  }

  const onPress = () => {
    if (mode === "idle") start();
  };
  trackKeys(keys, (key) => robot.startKeys.includes(key), onPress);
  const pad = touchPad(keys, robot.touch, onPress);
  cleanup.push(() => {
    clearInterval(timer);
    if (mode !== "done" && episode) api(`${base}/${episode.teleop_id}`, { method: "DELETE" }).catch(() => {});
    generation++;
    mode = "gone";
  });
  startBtn.disabled = true;
  open().catch((error) => showError(error.message));
  return demoCard(robot.title, robot.help, canvas, [status, pad, startBtn, replayBtn, keepBtn, discardBtn]);
}


async function gallery(id, state, kept) {
  const { trajectories } = await api(`/api/sessions/${id}/gallery?n=6`);
  const group = new PlayerGroup();
  const grid = h("div", { class: "gallery" });
  const box = h("div", { class: "card" },
    h("h1", {}, "Pick the behaviour closest to what you want"),
    h("p", {}, "This robot cannot be driven live; pick the best of these random tries as your demonstration, or skip."),
    group.controls(), grid);
  const picks = trajectories.map((tr) => {
    // Offered once its animation is drawn: nobody picks what they could not see.
    const pick = h("button", { "data-testid": "pick", disabled: true, onclick: async () => {
      pick.disabled = true;
      try {
        await keepDemonstration(id, { trajectory: tr.trajectory }, kept);
        pick.textContent = "Kept ✓";
      } catch (error) {
        showError(error.message);
        pick.disabled = false;
      }
    } }, "Pick this one");
    grid.append(h("figure", {}, h("canvas", { class: "thumb" }), h("figcaption", {}, tr.description), pick));
    return pick;
  });
  // Each try appears as soon as it is rendered; all of them play in step.
  const canvases = grid.querySelectorAll("canvas");
  Promise.allSettled(trajectories.map(async (tr, i) => {
    await group.add(canvases[i], tr.player_url);
    picks[i].disabled = false;
  })).then((results) => {
    const failed = results.filter((r) => r.status === "rejected");
    if (failed.length) showError(`${plural(failed.length, "try", "tries")} could not be shown and cannot be picked: ${failed[0].reason.message}`);
    group.play();
  });
  return box;
}

// ----- questions ------------------------------------------------------------------------------
// How much the next question can still teach, on a fixed scale, with the cost as a line:
// the robot stops by itself when the bar falls below the line.
function meter(p) {
  const information = p.acquisition === "information";
  const text = h("div", { class: "progress-text" }, `Question ${p.number} of at most ${p.max_queries}`);
  // A simulator's candidates grow while the first questions are asked: say so.
  const grows = p.candidates && p.candidates.growing
    ? h("div", { class: "progress-text", "data-testid": "candidates" },
      `Chosen among ${p.candidates.n_queries.toLocaleString()} candidate questions. More random tries are being simulated for the next questions (${Math.round(100 * p.candidates.fraction)} %).`)
    : "";
  if (!information) return h("div", { class: "progress", "data-testid": "progress" }, text, grows);
  const top = Math.max(p.first_value || 0, p.value, 2 * p.cost, 1e-9);
  const width = (x) => `${(100 * Math.max(0, Math.min(1, x / top))).toFixed(1)}%`;
  text.append(` · this question can teach ${fmt(p.value)} bits, it costs ${fmt(p.cost)} bits`);
  const bar = h("div", { class: "bar meter", title: "what this question can teach" },
    h("div", { class: "fill", style: `width:${width(p.value)}` }));
  if (p.stops_by_itself) bar.append(h("div", { class: "threshold", "data-testid": "threshold", style: `left:${width(p.cost)}`, title: "cost of a question" }));
  return h("div", { class: "progress", "data-testid": "progress" }, text, bar,
    h("small", {}, p.stops_by_itself
      ? "The bar is what this question can teach; the line is its cost. The robot stops by itself when the bar falls below the line."
      : "Without a cost the robot asks until the limit or until you stop."), grows);
}

async function renderQuestion(root, query, { onAnswer, onStop, survey, footer }) {
  const group = new PlayerGroup();
  const canvases = query.options.map(() => h("canvas", { class: "option-canvas" }));
  const buttons = [];
  let busy = false;
  const answer = async (value) => {
    if (busy) return;
    let extra = {};
    if (survey) {
      extra = survey.collect();
      if (!extra) return showError("Please answer the two questions under the videos first.");
    }
    busy = true;
    buttons.forEach((b) => (b.disabled = true));
    try {
      await onAnswer(value, extra);
    } catch (error) {
      showError(error.message);
      busy = false;
      buttons.forEach((b) => (b.disabled = false));
    }
  };
  const a = h("button", { class: "answer", "data-testid": "answer-a", onclick: () => answer(0) }, "A is better", h("kbd", {}, "1 / ←"));
  const b = h("button", { class: "answer", "data-testid": "answer-b", onclick: () => answer(1) }, "B is better", h("kbd", {}, "2 / →"));
  buttons.push(a, b);
  const weak = query.answers.includes("about_equal");
  if (weak) buttons.push(h("button", { class: "answer secondary", "data-testid": "answer-equal", onclick: () => answer("about_equal") }, "About equal", h("kbd", {}, "0 / ↓")));
  const options = query.options.map((o, i) =>
    h("figure", { class: "option" }, h("figcaption", {}, h("strong", {}, o.label)), canvases[i]));
  const stop = onStop ? h("button", { class: "link", "data-testid": "stop", onclick: onStop }, "Stop here and see what the robot learned") : "";
  root.append(
    h("div", { class: "card" },
      h("h1", { "data-testid": "question-title", "data-number": String(query.number) }, `Which do you prefer? (question ${query.number})`),
      h("p", { class: "explanation", "data-testid": "explanation" }, query.explanation.text),
      h("div", { class: "options" }, options),
      group.controls(),
      survey ? survey.element : "",
      h("div", { class: "answers" }, buttons),
      query.progress ? meter(query.progress) : "",
      stop),
    footer || "");
  onKey((e) => {
    if (typing(e)) return;
    if (e.key === "1" || e.key === "ArrowLeft") answer(0);
    else if (e.key === "2" || e.key === "ArrowRight") answer(1);
    else if (weak && (e.key === "0" || e.key === "ArrowDown")) answer("about_equal");
    else return;
    e.preventDefault();
  });
  try {
    await Promise.all(query.options.map((o, i) => group.add(canvases[i], o.player_url)));
  } catch (error) {
    busy = true; // nobody answers about what they could not see
    buttons.forEach((b) => (b.disabled = true));
    throw error;
  }
  markPlayable({ number: query.number, query_id: query.query_id });
  group.play();
}

async function queryPage(id) {
  const query = await api(`/api/sessions/${id}/query`);
  if (query.done) return (location.hash = `#/s/${id}/result`);
  const root = page("question", "3 · Answer questions");
  root.dataset.queryId = query.query_id;
  await renderQuestion(root, query, {
    footer: resumeOffer(id),
    onAnswer: async (answer) => {
      await api(`/api/sessions/${id}/answers`, { json: { query_id: query.query_id, answer } });
      await queryPage(id);
    },
    onStop: async () => {
      await api(`/api/sessions/${id}/stop`, { method: "POST" });
      location.hash = `#/s/${id}/result`;
    },
  });
}

// ----- result -------------------------------------------------------------------------------
const REASONS = {
  budget: "you answered the maximum number of questions",
  stopping_rule: "further questions were not worth their cost (optimal stopping)",
  user: "you stopped",
  exhausted: "every candidate question was asked",
  more: "you answered the extra questions you asked for",
};

async function resultPage(id) {
  const root = page("result", "4 · Result");
  root.append(h("div", { class: "card" }, h("p", {}, "Computing what the robot learned…")));
  const r = await api(`/api/sessions/${id}/result`);
  root.replaceChildren();
  const group = new PlayerGroup();
  const canvas = h("canvas", { class: "option-canvas", "data-testid": "result-canvas" });
  const figure = h("div", { class: "options" }, h("figure", { class: "option" }, canvas));
  const describeChoice = (c) => `${c.source[0].toUpperCase()}${c.source.slice(1)}. ${c.description}`;
  const choiceText = h("p", { "data-testid": "robot-choice" }, describeChoice(r.robot_choice));
  // The best try of the set shows at once; the one optimized over the controls replaces it.
  const optimizing = h("div", { class: "preparing", "data-testid": "optimizing", hidden: !r.robot_choice.optimizing });
  const base = `/api/sessions/${id}/export`;
  const learned = r.linear_in_features ? learnedWeights(r) : learnedFunction(r);
  root.append(
    h("div", { class: "card", "data-testid": "result" },
      h("h1", {}, "What the robot learned"),
      h("p", {}, `${plural(r.n_answers, "answer")} and ${plural(r.n_demonstrations, "demonstration")}; stopped because ${REASONS[r.reason] || "you asked to see the result"}.`),
      surenessBlock(r, id),
      ...learned),
    h("div", { class: "card" },
      h("h2", {}, "What the robot would do now"),
      choiceText,
      figure, group.controls(), optimizing),
    h("div", { class: "card downloads" },
      h("h2", {}, "Downloads"),
      h("a", { href: `${base}?format=json`, download: "" }, "everything (JSON)"),
      h("a", { href: `${base}?format=csv&part=queries`, download: "" }, "questions and answers (CSV)"),
      h("a", { href: `${base}?format=csv&part=demonstrations`, download: "" }, "demonstrations (CSV)"),
      h("a", { href: `${base}?format=csv&part=samples`, download: "" }, "belief samples (CSV)"),
      h("a", { href: "#/" }, "start again")),
    resumeOffer(id));
  await group.add(canvas, r.robot_choice.player_url);
  markPlayable({ kind: "result" });
  group.play();
  if (r.robot_choice.optimizing) await optimizedChoice(id, r.robot_choice, { group, figure, choiceText, optimizing, describeChoice });
}

// Poll the optimization of the robot's choice, with its progress, and swap the animation in.
async function optimizedChoice(id, first, { group, figure, choiceText, optimizing, describeChoice }) {
  const fill = h("div", { class: "fill", style: "width:0%" });
  const text = h("p", { class: "progress-text" }, "");
  optimizing.replaceChildren(h("div", { class: "bar", role: "progressbar", "aria-label": "optimization" }, fill), text);
  let choice = first;
  while (choice.optimizing && document.body.contains(optimizing)) {
    const percent = Math.round(100 * choice.optimizing.fraction);
    fill.style.width = `${percent}%`;
    text.textContent = `Shown: the best of the robot's random tries. Now searching its controls for a better one (${percent} % of the search)…`;
    await sleep(500);
    choice = await api(`/api/sessions/${id}/result/choice`);
  }
  if (!document.body.contains(optimizing)) return;
  optimizing.hidden = true;
  if (choice.player_url === first.player_url) return;
  const canvas = h("canvas", { class: "option-canvas", "data-testid": "result-canvas" });
  const next = h("figure", { class: "option" }, canvas);
  const hidden = h("div", { hidden: true }, next); // loads off screen, then takes the place
  figure.append(hidden);
  group.pause();
  group.players = [];
  group.t = 0;
  await group.add(canvas, choice.player_url);
  figure.replaceChildren(next);
  choiceText.textContent = describeChoice(choice);
  markPlayable({ kind: "result", optimized: true });
  if (!group.held) group.play();
}

// How sure the robot is, in words, and "Ask me more" once it has stopped.
function surenessBlock(r, id) {
  const box = h("div", { class: "sureness" });
  if (r.sureness) box.append(h("p", { "data-testid": "sureness" }, r.sureness.text));
  if (!r.done || r.reason === "exhausted") return box;
  const n = 5;
  const why = r.reason === "stopping_rule"
    ? "It stopped because more questions did not seem worth your time. If you want to teach it more, it asks on."
    : "If you want to teach it more, it asks on.";
  const more = h("button", { class: "secondary", "data-testid": "ask-more", onclick: async () => {
    more.disabled = true;
    try {
      await api(`/api/sessions/${id}/more`, { json: { questions: n } });
      location.hash = `#/s/${id}/query`;
    } catch (error) {
      showError(error.message);
      more.disabled = false;
    }
  } }, `Ask me ${n} more questions`);
  box.append(h("p", { class: "hint" }, why), more);
  return box;
}

// The plot, with a placeholder of its own until it has arrived.
function plotBox(url, alt) {
  const wait = h("p", { class: "plot-wait", "data-testid": "plot-wait" }, "Drawing the plot…");
  const img = h("img", { alt, class: "plot", "data-testid": "plot" });
  const box = h("div", { class: "plot-box loading" }, wait,
    h("a", { href: url, target: "_blank", title: "open the plot at full size" }, img));
  img.onload = () => {
    box.classList.remove("loading");
    wait.remove();
  };
  img.onerror = () => (wait.textContent = "The plot could not be drawn. Reload the page to try again.");
  img.src = url;
  return box;
}

const capital = (text) => text.charAt(0).toUpperCase() + text.slice(1);
const percent = (x) => `${Math.round(100 * x)} %`;
const MATTERS_HELP = "“8 in 10”: if two of the robot's trajectories differed only in this, from one end of its usual values to the other, the robot expects you to choose the better one 8 times in 10.";

// A linear reward: what each feature's weight says, in words, with the belief drawn as a
// bar from "less of it is better" to "more of it is better".
function learnedWeights(r) {
  const x = (w) => `${(50 + 50 * Math.max(-1, Math.min(1, w))).toFixed(1)}%`;
  const rows = r.weights_in_words.map((f, i) => {
    const low = r.quantiles["0.05"][i], high = r.quantiles["0.95"][i];
    const bar = h("div", { class: "belief", "aria-hidden": "true" },
      h("div", { class: "belief-ends" }, h("span", {}, `◀ ${f.smaller}`), h("span", {}, `${f.larger} ▶`)),
      h("div", { class: "belief-track" },
        h("div", { class: "belief-zero" }),
        h("div", { class: "belief-band", style: `left:${x(low)};width:calc(${x(high)} - ${x(low)})` }),
        h("div", { class: "belief-dot", style: `left:${x(f.weight)}` })));
    return h("div", { class: "learned-row", "data-testid": "learned-feature" },
      h("div", { class: "learned-name" }, f.label),
      h("div", { class: "learned-what" }, `${capital(f.phrase)}.`),
      h("div", { class: "learned-meta" }, `Matters ${f.matters_text} · ${percent(f.agree)} of the robot's belief agrees on the direction`),
      bar);
  });
  return [
    h("p", { class: "hint" }, "What you seem to want, feature by feature. Each bar runs from “less of it is better” (left) to “more of it is better” (right); the dot is the robot's best guess, the band holds 90 % of what it still thinks possible. " + MATTERS_HELP),
    h("div", { class: "learned" }, rows),
    plotBox(r.plot_url, "belief over the reward weights"),
  ];
}

// A GP reward: no weight per feature; the reward along each feature, in words and drawn.
function learnedFunction(r) {
  const low = Math.min(...r.features.map((f) => Math.min(...f.lower)));
  const high = Math.max(...r.features.map((f) => Math.max(...f.upper)));
  const rows = r.features.map((f) =>
    h("div", { class: "learned-row", "data-testid": "learned-feature" },
      h("div", { class: "learned-name" }, f.label),
      h("div", { class: "learned-what" }, `${capital(f.phrase)}.`),
      h("div", { class: "learned-meta" }, `Matters ${f.matters_text} · ${percent(f.certainty)} of the robot's belief agrees on this shape`),
      curve(f, low, high)));
  return [
    h("p", { class: "hint" }, "The robot learned a reward that may be any smooth function of the features. Each drawing shows how much you seem to like a trajectory along one feature, the others held at typical values; higher is better, and the band holds 90 % of what the robot still thinks possible. " + MATTERS_HELP),
    h("div", { class: "learned" }, rows),
    plotBox(r.plot_url, "the learned reward along each feature"),
  ];
}

// One feature's learned reward as a small SVG chart along the feature's quantity (in the
// domain's units) or, without one, from less to more of it; all on one vertical scale.
function curve(f, low, high) {
  const NS = "http://www.w3.org/2000/svg";
  const el = (tag, attrs, text) => {
    const node = document.createElementNS(NS, tag);
    for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
    if (text !== undefined) node.textContent = text;
    return node;
  };
  const W = 320, H = 118, top = 6, bottom = 30;
  const xs = f.reading ? f.reading.grid : f.grid;
  const x0 = Math.min(...xs), x1 = Math.max(...xs);
  const X = (x) => 6 + ((W - 12) * (x - x0)) / (x1 - x0 || 1);
  const Y = (y) => top + ((H - bottom - top) * (high - y)) / (high - low || 1);
  const path = (ys) => xs.map((x, i) => `${i ? "L" : "M"}${X(x).toFixed(1)},${Y(ys[i]).toFixed(1)}`).join("");
  const band = path(f.upper) + xs.slice().reverse().map((x, k) => `L${X(x).toFixed(1)},${Y(f.lower[xs.length - 1 - k]).toFixed(1)}`).join("") + "Z";
  const unit = f.reading ? f.reading.unit : "";
  const show = (x) => {
    const n = Number(Number(x).toPrecision(2));
    return unit === "°" || unit === "%" ? `${n}${unit}` : `${n}${unit ? " " + unit : ""}`;
  };
  const svg = el("svg", { viewBox: `0 0 ${W} ${H}`, class: "curve", role: "img", "aria-label": `${f.label}: ${f.phrase}` });
  svg.append(
    el("path", { d: band, fill: "rgba(76,120,168,0.25)" }),
    el("line", { x1: 6, x2: W - 6, y1: Y(0), y2: Y(0), stroke: "#aab", "stroke-width": 1 }),
    el("path", { d: path(f.mean), fill: "none", stroke: "#4c78a8", "stroke-width": 2.5 }),
    el("text", { x: 6, y: H - 16, "font-size": 11, fill: "#5b6474" }, f.reading ? show(x0) : "less"),
    el("text", { x: W - 6, y: H - 16, "font-size": 11, fill: "#5b6474", "text-anchor": "end" }, f.reading ? show(x1) : "more"),
    el("text", { x: W / 2, y: H - 3, "font-size": 11, fill: "#5b6474", "text-anchor": "middle" }, f.reading ? f.reading.quantity : f.label));
  return svg;
}

// ----- user study -----------------------------------------------------------------------------
async function studyNewPage() {
  const root = page("new study", "Study · set up");
  const { domains, default: fallback, titles = {} } = await api("/api/domains");
  const domain = h("select", { name: "study-domain", "data-testid": "study-domain" },
    domains.map((d) => h("option", { value: d, selected: d === fallback }, titles[d] ?? d)));
  const algorithms = h("input", { value: "information:weak, volume:weak", "data-testid": "study-algorithms" });
  const perAlgorithm = h("input", { type: "number", value: "10", min: "1", max: "100", "data-testid": "study-questions" });
  const password = h("input", { type: "password", value: "", minlength: "4", required: true, autocomplete: "new-password", "aria-describedby": "password-hint", "data-testid": "study-password" });
  const passwordHint = h("small", { id: "password-hint", "data-testid": "password-hint" }, "At least 4 characters. You need it to open the dashboard; participants never see it.");
  const out = h("div");
  const create = h("button", { type: "submit", "data-testid": "study-create" }, "Create the study");
  const form = h("form", { class: "card form", novalidate: true },
    h("h1", {}, "Set up a user study"),
    h("label", {}, h("span", {}, "Robot"), domain),
    h("label", {}, h("span", {}, "Algorithms (acquisition:query type, comma-separated)"), algorithms),
    h("label", {}, h("span", {}, "Questions per algorithm"), perAlgorithm),
    h("label", {}, h("span", {}, "Experimenter password"), password, passwordHint),
    create, out);
  password.oninput = () => password.removeAttribute("aria-invalid");
  form.onsubmit = async (event) => {
    event.preventDefault();
    if (password.value.length < 4) {
      password.setAttribute("aria-invalid", "true");
      passwordHint.classList.add("invalid");
      password.focus();
      return showError("The experimenter password needs at least 4 characters.");
    }
    passwordHint.classList.remove("invalid");
    try {
      const algos = algorithms.value.split(",").map((s) => s.trim()).filter(Boolean).map((s) => {
        const [acquisition, query_type] = s.split(":");
        return { acquisition, query_type: query_type || "weak" };
      });
      const study = await api("/api/studies", {
        json: { domain: domain.value, algorithms: algos, questions_per_algorithm: Number(perAlgorithm.value), password: password.value },
      });
      showError(null);
      const join = `${location.origin}/#/study/${study.id}/join`;
      out.replaceChildren(
        h("p", {}, "Participants join at: ", h("a", { href: join, "data-testid": "join-link" }, join)),
        h("p", {}, "Dashboard: ", h("a", { href: `#/study/${study.id}/dashboard` }, "open")));
    } catch (error) {
      showError(error.message);
    }
  };
  root.append(form);
}

async function studyJoinPage(studyId) {
  const root = page("join", "Study");
  const join = h("button", { "data-testid": "join" }, "Start");
  join.onclick = async () => {
    const p = await api(`/api/studies/${studyId}/participants`, { method: "POST" });
    location.hash = `#/p/${p.id}/query`;
  };
  root.append(h("div", { class: "card" }, h("h1", {}, "Thank you for taking part"),
    h("p", {}, "You will see pairs of robot behaviours and say which you prefer. After each, two short questions."), join));
}

// A 1-7 scale: its two ends named above the seven points, which stay on one line.
function likert(name, left, right) {
  const inputs = [1, 2, 3, 4, 5, 6, 7].map((v) => h("input", { type: "radio", name, value: String(v) }));
  return {
    element: h("div", { class: "likert" },
      h("div", { class: "likert-ends" }, h("span", {}, `1 = ${left}`), h("span", {}, `7 = ${right}`)),
      h("div", { class: "likert-points" }, inputs.map((i) => h("label", {}, i, i.value)))),
    value: () => {
      const checked = inputs.find((i) => i.checked);
      return checked ? Number(checked.value) : null;
    },
  };
}

async function participantPage(pid) {
  const next = await api(`/api/participants/${pid}/query`);
  if (next.stage === "final") return finalPage(pid, next);
  if (next.stage === "done") {
    page("thank you", "Study");
    return app.append(h("div", { class: "card", "data-study": next.study_id || "" }, h("h1", {}, "All done — thank you!")));
  }
  const root = page("question", `Study · question ${next.position} of ${next.total}`);
  const easy = likert("easy", "strongly disagree", "strongly agree");
  const yes = h("input", { type: "radio", name: "diff", value: "yes" });
  const no = h("input", { type: "radio", name: "diff", value: "no" });
  const survey = {
    element: h("div", { class: "survey" },
      h("p", {}, "“It was easy to choose between the trajectories.”"), easy.element,
      h("p", {}, "Can you tell the difference between the options?"),
      h("label", {}, yes, "yes"), h("label", {}, no, "no")),
    collect: () => {
      const e = easy.value();
      if (e === null || (!yes.checked && !no.checked)) return null;
      return { easy: e, distinguishable: yes.checked };
    },
  };
  next.query.number = next.position; // the participant's count, over all algorithms
  await renderQuestion(root, next.query, {
    survey,
    onAnswer: async (answer, extra) => {
      await api(`/api/participants/${pid}/answers`, { json: { query_id: next.query.query_id, answer, ...extra } });
      await participantPage(pid);
    },
    onStop: null,
  });
}

async function finalPage(pid, next) {
  const root = page("final comparison", "Study · final comparison");
  const group = new PlayerGroup();
  const canvases = next.options.map(() => h("canvas", { class: "option-canvas" }));
  const scale = likert("final", `${next.options[0].label} much better`, `${next.options[1].label} much better`);
  const send = h("button", { "data-testid": "final-send", onclick: async () => {
    const v = scale.value();
    if (v === null) return showError("Please choose a point on the scale.");
    await api(`/api/participants/${pid}/final`, { json: { rating: v } });
    await participantPage(pid);
  } }, "Send");
  root.append(h("div", { class: "card" }, h("h1", {}, "Last question: which robot learned better what you want?"),
    h("div", { class: "options" }, next.options.map((o, i) => h("figure", { class: "option" }, h("figcaption", {}, o.label), canvases[i]))),
    group.controls(), scale.element, send));
  await Promise.all(next.options.map((o, i) => group.add(canvases[i], o.player_url)));
  group.play();
}

async function dashboardPage(studyId) {
  const root = page("dashboard", "Study · dashboard");
  const password = h("input", { type: "password", placeholder: "experimenter password", "aria-label": "experimenter password" });
  const out = h("div");
  const load = async () => {
    try {
      const d = await api(`/api/studies/${studyId}`, { password: password.value });
      showError(null);
      out.replaceChildren(
        h("p", {}, `${plural(d.participants.length, "participant")} · algorithms: ${d.config.algorithms.map((a) => a.name).join(", ")}`),
        h("div", { class: "table-scroll" },
          h("table", { class: "weights", "data-testid": "participants" }, h("tr", {}, h("th", {}, "participant"), h("th", {}, "answers"), h("th", {}, "finished")),
            d.participants.map((p) => h("tr", {}, h("td", {}, p.id), h("td", {}, String(p.n_answers)), h("td", {}, p.finished ? "yes" : "no"))))),
        h("button", { onclick: async () => {
          const data = await api(`/api/studies/${studyId}/export`, { password: password.value });
          const blob = new Blob([JSON.stringify(data, null, 2)], { type: "application/json" });
          const a = h("a", { href: URL.createObjectURL(blob), download: `study-${studyId}.json` });
          a.click();
        } }, "Export all responses (JSON)"));
    } catch (error) {
      out.replaceChildren();
      showError(error.status === 403 ? "That is not the experimenter password of this study. Check it and try again." : error.message);
    }
  };
  const form = h("form", { class: "row wrap" }, password, h("button", { type: "submit", "data-testid": "dashboard-open" }, "Open"));
  form.onsubmit = (event) => {
    event.preventDefault();
    load();
  };
  root.append(h("div", { class: "card" }, h("h1", {}, "Study dashboard"), form, out));
}

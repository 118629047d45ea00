// Landing page: embeds the viewer and shows live numbers from /ws/state. No build step, no CDN.
"use strict";

const params = new URLSearchParams(location.search);
const token = params.get("token"); // needed only when the service has HYBRID_PLANNER_TOKEN set
const $ = (id) => document.getElementById(id);
const fmt = (x, digits, unit) => (x === null || x === undefined ? "–" : `${x.toFixed(digits)} ${unit}`);

async function setUpViewer() {
  try {
    const health = await (await fetch("/health")).json();
    if (health.viewer_port === null) {
      $("viewer-off").hidden = false;
      $("viewer-link").hidden = true;
      return;
    }
    // The viewer is on this page's own host, at the port the service reports; behind a port
    // mapping (docker -p 9090:8080) the published port differs: open this page with ?viewer_port=9090.
    const published = params.get("viewer_port");
    const port = published && /^[0-9]{1,5}$/.test(published) ? published : health.viewer_port;
    const url = `${location.protocol}//${location.hostname}:${port}/`;
    $("viewer-frame").src = url;
    $("viewer-frame").hidden = false;
    $("viewer-link").href = url;
  } catch (err) {
    $("viewer-off").textContent = `Cannot reach /health: ${err}`;
    $("viewer-off").hidden = false;
  }
}

const events = [];
let pathLength = 0;

function show(state) {
  const progress = state.task.progress === null ? "" : ` ${(state.task.progress * 100).toFixed(0)}%`;
  $("task").textContent = state.task.id ? `${state.task.state}${progress} (${state.task.id})` : state.task.state;
  $("world").textContent = state.world_version;
  $("feed").textContent = state.feed_age_s === null ? "no feed" : fmt(state.feed_age_s, 2, "s");
  $("astar").textContent = fmt(state.timings.astar_ms, 2, "ms");
  $("omrm").textContent = fmt(state.timings.omrm_ms, 2, "ms");
  $("clearance").textContent = fmt(state.timings.clearance_m === null ? null : state.timings.clearance_m * 100, 1, "cm");
  $("safety").textContent = fmt(state.task.safety_distance_m * 100, 1, "cm");
  $("tool").textContent = state.tool_position.map((v) => v.toFixed(3)).join(", ") + " m";
  $("q").textContent = state.q.map((v) => ((v * 180) / Math.PI).toFixed(1)).join(", ");
  if ("path" in state) pathLength = state.path === null ? 0 : state.path.length;
  $("path").textContent = pathLength ? `${pathLength} waypoints (v${state.path_version})` : "none";
  if (state.events.length) {
    events.push(...state.events);
    events.splice(0, Math.max(0, events.length - 30));
    $("events").replaceChildren(
      ...events
        .slice()
        .reverse()
        .map((e) => Object.assign(document.createElement("li"), { textContent: `[${e.kind}] ${e.message}` })),
    );
  }
}

function connect() {
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  // The token rides in a subprotocol (kept out of URLs and logs); the server selects "hybrid-planner".
  // A token with characters a subprotocol cannot carry goes in ?token= (the server's log redacts it).
  const asSubprotocol = token && /^[A-Za-z0-9!#$%&'*+\-.^_`|~]+$/.test(token);
  const query = token && !asSubprotocol ? `?token=${encodeURIComponent(token)}` : "";
  const url = `${scheme}://${location.host}/ws/state${query}`;
  const ws = asSubprotocol ? new WebSocket(url, ["hybrid-planner", `bearer.${token}`]) : new WebSocket(url);
  ws.onopen = () => {
    $("conn").textContent = "live";
    $("conn").className = "ok";
  };
  ws.onmessage = (msg) => show(JSON.parse(msg.data));
  ws.onclose = () => {
    $("conn").textContent = "disconnected; retrying…";
    $("conn").className = "bad";
    setTimeout(connect, 1000);
  };
}

setUpViewer();
connect();

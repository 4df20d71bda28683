// mesh play: pick a kitchen and an agent, play with the keyboard (or watch two agents), see the score and
// the agent's belief. The kitchen, the keyboard and the game's WebSocket are the study's (game.js).
"use strict";
(function () {
  const $ = (id) => document.getElementById(id);
  let renderer = null, client = null, choices = null, seconds = 60;
  const state = { last: null, rounds: 0, done: null, frames: 0 };  // for a look from the browser's console (and the tests)
  window.MeshPlay = state;

  function fill(select, values, preferred) {
    select.replaceChildren(...values.map((v) => { const o = document.createElement("option"); o.value = v; o.textContent = v; return o; }));
    if (values.includes(preferred)) select.value = preferred;
  }
  function hint(text) { $("play-hint").textContent = text; }
  function score(soups, left) {
    $("score").textContent = "Soups: " + soups + (left === undefined ? "" : "   Time left: " + left + " s");
    if (renderer && renderer.layout) renderer.hud(soups, left === undefined ? Math.round(seconds) : left);
  }

  function beliefPanel(names, agent) {
    const panel = $("belief"), bars = $("belief-bars");
    panel.hidden = !names;
    bars.replaceChildren();
    if (!names) return;
    $("belief-title").textContent = agent + "'s belief about its partner";
    for (const name of names) {
      const row = document.createElement("div"); row.className = "belief-row";
      const label = document.createElement("div"); label.className = "belief-label"; label.textContent = name;
      const track = document.createElement("div"); track.className = "belief-track";
      const fillBar = document.createElement("div"); fillBar.className = "belief-fill";
      track.appendChild(fillBar); row.append(label, track); bars.appendChild(row);
    }
  }
  function showBelief(belief, names) {
    if (!belief || !names) return;
    const rows = $("belief-bars").children, top = belief.indexOf(Math.max(...belief));
    for (let k = 0; k < rows.length && k < belief.length; k++) {
      rows[k].classList.toggle("top", k === top);
      rows[k].querySelector(".belief-label").textContent = names[k] + "  " + Math.round(100 * belief[k]) + " %";
      rows[k].querySelector(".belief-fill").style.width = (100 * belief[k]).toFixed(1) + "%";
    }
  }

  let names = null;
  const handlers = {
    onRound(m) {
      state.frames = 0; names = m.belief_names; beliefPanel(names, m.agent); score(0, Math.round(seconds));
      hint(m.human_index < 0 ? "Watching " + m.agent + " (chef " + m.agent_index + ") with " + m.partner + "."
        : "You are chef " + m.human_index + ", in the coloured frame (YOU); " + m.agent + " is chef " + m.agent_index +
          ". Arrow keys move, Space picks up and puts down.");
      $("game-canvas").focus();
    },
    onFrame(m) { state.last = m; state.frames++; score(m.soups, Math.ceil(m.left)); showBelief(m.belief, names); },
    onDone(m) { state.rounds++; state.done = m; hint("Round over: " + m.soups + " soups served. Start plays again."); $("start").disabled = false; },
    onError(message) { hint(message); $("start").disabled = false; },
    onClose() { $("start").disabled = false; },
  };

  async function start(e) {
    e.preventDefault();
    $("start").disabled = true;
    try {
      if (!renderer) { renderer = new window.MeshGame.Renderer($("game-canvas")); await renderer.ready(); }
      if (!client || !client.isOpen()) {
        client = new window.MeshGame.GameClient("play", renderer, handlers);
        await client.connect();
        client.ws.addEventListener("message", (ev) => { if (JSON.parse(ev.data).type === "loading") hint("Loading the agents (a few seconds, the first time)…"); });
      }
      const partner = $("partner").value;
      renderer.partnerLabel = $("agent").value;
      client.send({ type: "start", layout: $("layout").value, agent: $("agent").value, partner,
        agent_index: Number($("agent-index").value), belief: $("show-belief").checked });
    } catch (err) { hint("The game server cannot be reached: is `mesh play` still running?"); $("start").disabled = false; }
  }

  async function init() {
    try {
      const r = await fetch("/api/choices");
      choices = await r.json();
    } catch (err) { hint("The game server cannot be reached: is `mesh play` still running?"); return; }
    seconds = choices.seconds;
    fill($("layout"), choices.layouts, "cramped_room");
    fill($("agent"), choices.agents, "gt-adapt");
    fill($("partner"), choices.partners, "you");
    $("play-form").addEventListener("submit", start);
    document.body.dataset.ready = "yes";
  }
  init();
})();

// The study flow in the browser: session, stages, questionnaires (MESH study platform).
"use strict";
(function () {
  const $ = (id) => document.getElementById(id);
  const VIEWS = ["loading", "error", "consent", "instructions", "game", "likert", "preference", "done"];
  let token = null, current = null, game = null, frames = 0;

  function show(name) { for (const v of VIEWS) $("view-" + v).hidden = v !== name; }
  function fail(msg) { $("error-text").textContent = msg; show("error"); }

  async function api(path, body) {
    const opts = { method: body === undefined ? "GET" : "POST", headers: { "Content-Type": "application/json" } };
    if (token) opts.headers.Authorization = "Bearer " + token;
    if (body !== undefined) opts.body = JSON.stringify(body);
    const r = await fetch(path, opts);
    const data = await r.json().catch(() => ({}));
    if (!r.ok) { const e = new Error(data.error || ("HTTP " + r.status)); e.status = r.status; throw e; }
    return data;
  }

  async function boot() {
    show("loading");
    try {
      const cfg = await api("/api/config");
      const params = new URLSearchParams(location.search);
      let pid = null;
      for (const name of cfg.pid_params) if (params.get(name)) { pid = params.get(name); break; }
      const stored = JSON.parse(localStorage.getItem("meshSession") || "{}");
      const body = {};
      if (pid) body.pid = pid;
      if (stored.token && (!pid || stored.pid === pid)) body.token = stored.token;
      const st = await api("/api/session", body);
      token = st.token;
      localStorage.setItem("meshSession", JSON.stringify({ token: st.token, pid: st.pid }));
      render(st);
    } catch (e) { fail(e.message); }
  }

  async function submit(kind, answer) {
    try {
      render(await api("/api/submit", { stage_index: current.stage_index, kind, answer }));
    } catch (e) {
      if (e.status === 409) render(await api("/api/state")); else fail(e.message);
    }
  }

  function render(st) {
    current = st;
    $("title").textContent = st.title;
    $("progress").textContent = st.rounds_total ? "Rounds played: " + st.rounds_done + " of " + st.rounds_total : "";
    const s = st.stage;
    if (s.kind === "consent") {
      $("consent-text").textContent = s.text; $("agree").checked = false; $("consent-submit").disabled = true; show("consent");
    } else if (s.kind === "instructions") { show("instructions"); }
    else if (s.kind === "tutorial" || s.kind === "round") { renderGame(st); }
    else if (s.kind === "likert") { renderLikert(s); }
    else if (s.kind === "preference") { renderPreference(s); }
    else if (s.kind === "done") {
      $("done-code").textContent = s.code; show("done");
      if (s.redirect) {
        $("done-link").href = s.redirect; $("done-redirect").hidden = false;
        setTimeout(() => { location.href = s.redirect; }, 5000);
      }
    }
  }

  function tutorialHint(frame) {
    const st = frame.state, me = st.p[game.human], held = me[2];
    const inPots = st.o.filter((o) => o[1] === 4).map((o) => o);
    const cooking = inPots.some((o) => o[4] >= 0);
    if (held === 4) return "Bring the soup to the green serving window and press Space.";
    if (held === 3) return cooking ? "When the pot's bar is full (green), face the pot and press Space to scoop the soup." : "Keep the dish; the soup needs three onions first.";
    if (held === 1) return "Face the pot (dark circle) and press Space to drop the onion in.";
    if (cooking) return "The soup is cooking! Fetch a dish from the rack (white plates): face it and press Space.";
    return "Walk to an onion crate (yellow onions), face it with the arrow keys and press Space.";
  }

  function renderGame(st) {
    const s = st.stage;
    $("game-heading").textContent = s.kind === "tutorial" ? "Practice round" : "Round with Partner " + s.label;
    $("game-hint").textContent = s.kind === "tutorial"
      ? "Practice: serve one onion soup. Hints appear here as you go."
      : "Work with Partner " + s.label + " to serve as many soups as you can in " + Math.round(s.seconds) + " seconds.";
    $("hud-score").textContent = "Soups: 0"; $("hud-time").textContent = "Time left: " + Math.round(s.seconds) + " s";
    $("round-done").hidden = true; $("start-round").hidden = false; $("start-round").disabled = false;
    show("game");
  }

  async function startRound() {
    $("start-round").disabled = true;
    try {
      if (!game || !game.ws || game.ws.readyState !== WebSocket.OPEN) {
        if (game) game.close();
        game = new window.MeshGame.GameClient(token, $("game-canvas"), handlers);
        await game.connect();
      }
      game.start();
    } catch (e) { fail(e.message); }
  }

  const handlers = {
    onRound() { $("start-round").hidden = true; frames = 0; $("game-canvas").focus(); },
    onFrame(m) {
      frames++;
      $("hud-score").textContent = "Soups: " + m.soups;
      $("hud-time").textContent = "Time left: " + Math.ceil(m.left) + " s";
      if (current.stage.kind === "tutorial" && frames % 3 === 0) $("game-hint").textContent = tutorialHint(m);
    },
    onDone(m) {
      $("round-done-text").textContent = (m.kind === "tutorial" ? "Practice over. " : "Round over. ") +
        "Soups served: " + m.soups + ".";
      $("round-done").hidden = false; $("continue").focus();
    },
    onError(msg) { $("game-hint").textContent = msg; $("start-round").hidden = false; $("start-round").disabled = false; },
    onClose(wasPlaying) {
      game = null;
      if (wasPlaying) { $("game-hint").textContent = "The connection was lost; the round will restart."; setTimeout(boot, 1000); }
    },
  };

  function renderLikert(s) {
    const form = $("likert-form");
    form.textContent = "";
    s.items.forEach((text, i) => {
      const div = document.createElement("div"); div.className = "likert-item";
      const p = document.createElement("div"); p.textContent = (i + 1) + ". " + text; div.appendChild(p);
      const scale = document.createElement("div"); scale.className = "scale";
      for (let v = 1; v <= 5; v++) {
        const label = document.createElement("label");
        const input = document.createElement("input");
        input.type = "radio"; input.name = "q" + (i + 1); input.value = String(v);
        input.addEventListener("change", checkLikert);
        label.appendChild(input); label.appendChild(document.createTextNode(" " + v)); scale.appendChild(label);
      }
      div.appendChild(scale); form.appendChild(div);
    });
    $("likert-submit").disabled = true;
    show("likert");
  }
  function likertValues() {
    const out = [];
    for (let i = 1; i <= 4; i++) { const el = document.querySelector('input[name="q' + i + '"]:checked'); out.push(el ? Number(el.value) : null); }
    return out;
  }
  function checkLikert() { $("likert-submit").disabled = likertValues().some((v) => v === null); }

  function renderPreference(s) {
    $("preference-question").textContent = s.question;
    const box = $("preference-options"); box.textContent = "";
    for (const label of s.options) {
      const b = document.createElement("button"); b.type = "button"; b.className = "pref-option";
      b.textContent = "Partner " + label; b.dataset.label = label;
      b.addEventListener("click", () => { for (const x of box.children) x.disabled = true; submit("preference", { choice: label }); });
      box.appendChild(b);
    }
    show("preference");
  }

  $("agree").addEventListener("change", () => { $("consent-submit").disabled = !$("agree").checked; });
  $("consent-submit").addEventListener("click", () => submit("consent", { agree: true }));
  $("instructions-continue").addEventListener("click", () => submit("instructions", {}));
  $("start-round").addEventListener("click", startRound);
  $("continue").addEventListener("click", async () => { try { render(await api("/api/state")); } catch (e) { fail(e.message); } });
  $("likert-submit").addEventListener("click", () => { $("likert-submit").disabled = true; submit("likert", { q: likertValues() }); });
  $("retry").addEventListener("click", boot);
  $("game-canvas").addEventListener("click", () => $("game-canvas").focus());
  $("game-canvas").addEventListener("blur", () => { if (game && game.active) $("focus-note").hidden = false; });
  $("game-canvas").addEventListener("focus", () => { $("focus-note").hidden = true; });
  $("focus-note").addEventListener("click", () => $("game-canvas").focus());
  boot();
})();

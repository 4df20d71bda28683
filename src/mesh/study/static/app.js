// The study flow in the browser: session, stages, questionnaires (MESH study platform).
"use strict";
(function () {
  const $ = (id) => document.getElementById(id);
  const VIEWS = ["loading", "error", "elsewhere", "consent", "demographics", "instructions", "check", "game",
    "likert", "preference", "done"];
  const ARROWS = ["ArrowUp", "ArrowDown", "ArrowLeft", "ArrowRight"];
  const CHECK_KEYS = [...ARROWS, " "];  // the keyboard check: every key the game uses
  const checkId = (k) => "check-" + (k === " " ? "Space" : k);
  let token = null, current = null, game = null, renderer = null, frames = 0, stopped = false;

  function show(name) { for (const v of VIEWS) $("view-" + v).hidden = v !== name; }
  // An error page; "Try again" only where trying again can help (the server says so with retry: false)
  function fail(msg, retry = true) { $("error-text").textContent = msg; $("retry").hidden = !retry; show("error"); }
  function paragraphs(el, text) {
    el.textContent = "";
    for (const para of String(text || "").split(/\n\s*\n/)) {
      if (!para.trim()) continue;
      const p = document.createElement("p"); p.textContent = para.trim(); el.appendChild(p);
    }
  }
  function reconnecting(on) { $("reconnecting").hidden = !on; }
  const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

  // A request that waits out network failures (and 502/504 from a proxy) with a friendly banner.
  async function api(path, body) {
    const opts = { method: body === undefined ? "GET" : "POST", headers: { "Content-Type": "application/json" } };
    if (token) opts.headers.Authorization = "Bearer " + token;
    if (body !== undefined) opts.body = JSON.stringify(body);
    for (let attempt = 0; ; attempt++) {
      let r;
      try { r = await fetch(path, opts); } catch (e) { r = null; }
      if (r && r.status !== 502 && r.status !== 504) {
        reconnecting(false);
        const data = await r.json().catch(() => ({}));
        if (r.status === 401 && path !== "/api/session") {
          const e = new Error("This session is no longer valid here: it was taken over by another browser or reset by the researcher. Please open the study link again.");
          e.status = 401; throw e;
        }
        if (!r.ok) {
          const e = new Error(data.error || ("The study server could not answer (error " + r.status + "). Please try again in a minute."));
          e.status = r.status; e.retry = data.retry !== false; throw e;
        }
        return data;
      }
      if (stopped) throw new Error("stopped");
      reconnecting(true);
      await sleep(Math.min(10000, 1000 * 2 ** Math.min(attempt, 4)));
    }
  }

  // Only one tab at a time: a newly opened tab takes over, the older one says so and stops.
  const channel = "BroadcastChannel" in window ? new BroadcastChannel("mesh-study") : null;
  const tabId = Math.random().toString(36).slice(2);
  if (channel) channel.onmessage = (ev) => { if (ev.data && ev.data.hello && ev.data.hello !== tabId) elsewhere(); };
  function elsewhere() {
    stopped = true; if (game) { game.close(); game = null; }
    reconnecting(false); show("elsewhere");
  }

  async function boot() {
    stopped = false; show("loading");
    if (channel) channel.postMessage({ hello: tabId });
    try {
      const cfg = await api("/api/config");
      if (cfg.device_check !== false && coarseOnly()) {
        // a phone or tablet: stopped before any session (and so any counterbalancing slot) exists
        fail("This study needs a desktop or laptop computer with a keyboard; it cannot be done on a phone or tablet. Please open the link on a computer.", false);
        return;
      }
      const params = new URLSearchParams(location.search);
      let pid = null;
      for (const name of cfg.pid_params) if (params.get(name)) { pid = params.get(name); break; }
      const stored = JSON.parse(localStorage.getItem("meshSession") || "{}");
      const body = {};
      if (pid) body.pid = pid;
      if (params.get("STUDY_ID")) body.study_id = params.get("STUDY_ID");
      if (params.get("SESSION_ID")) body.session_id = params.get("SESSION_ID");
      if (stored.token && (!pid || stored.pid === pid)) body.token = stored.token;
      const st = await api("/api/session", body);
      token = st.token;
      localStorage.setItem("meshSession", JSON.stringify({ token: st.token, pid: st.pid }));
      render(st);
    } catch (e) { if (!stopped) fail(e.message, e.retry !== false); }
  }

  async function submit(kind, answer) {
    try {
      render(await api("/api/submit", { stage_index: current.stage_index, kind, answer }));
    } catch (e) {
      if (stopped) return;
      if (e.status === 409) render(await api("/api/state")); else fail(e.message, e.retry !== false);
    }
  }

  function progress(done, total) { $("progress").textContent = total ? "Rounds played: " + done + " of " + total : ""; }
  function render(st) {
    current = st;
    $("title").textContent = st.title; document.title = st.title;
    progress(st.rounds_done, st.rounds_total);
    const s = st.stage;
    if (s.kind === "consent") {
      paragraphs($("consent-text"), s.text); $("agree").checked = false; $("consent-submit").disabled = true; show("consent");
    } else if (s.kind === "demographics") { renderDemographics(s); }
    else if (s.kind === "instructions") { paragraphs($("instructions-text"), s.text); show("instructions"); }
    else if (s.kind === "check") { renderCheck(s); }
    else if (s.kind === "tutorial" || s.kind === "round" || s.kind === "pair") { renderGame(st); }
    else if (s.kind === "likert") { renderLikert(s); }
    else if (s.kind === "preference") { renderPreference(s); }
    else if (s.kind === "done") {
      $("done-code").textContent = s.code; paragraphs($("debrief-text"), s.debrief); show("done");
      $("done-ended").textContent = s.ended || ""; $("done-ended").hidden = !s.ended;
      if (s.redirect) {
        $("done-link").href = s.redirect; $("done-redirect").hidden = false;
        setTimeout(() => { location.href = s.redirect; }, 3000);
      }
    }
  }

  function renderDemographics(s) {
    const age = $("age"); age.min = s.min_age; age.max = s.max_age; age.value = "";
    const box = $("gender-options"); box.textContent = "";
    s.gender_options.forEach((opt, i) => {
      const label = document.createElement("label"); const input = document.createElement("input");
      input.type = "radio"; input.name = "gender"; input.value = opt; input.id = "gender-" + i;
      input.addEventListener("change", checkDemographics);
      label.appendChild(input); label.appendChild(document.createTextNode(" " + opt)); box.appendChild(label);
    });
    $("demographics-submit").disabled = true; show("demographics");
  }
  function demographicsValues() {
    const a = $("age"), g = document.querySelector('input[name="gender"]:checked');
    const v = Number(a.value);
    const ok = a.value !== "" && Number.isInteger(v) && v >= Number(a.min) && v <= Number(a.max);
    return { age: ok ? v : null, gender: g ? g.value : null };
  }
  function checkDemographics() { const d = demographicsValues(); $("demographics-submit").disabled = d.age === null || d.gender === null; }

  let checkKeys = new Set();
  function coarseOnly() { return window.matchMedia && matchMedia("(pointer: coarse)").matches && !matchMedia("(any-pointer: fine)").matches; }
  function renderCheck(s) {
    checkKeys = new Set(); current.minWidth = s.min_width;
    for (const k of CHECK_KEYS) $(checkId(k)).classList.remove("pressed");
    updateCheck(); show("check");
  }
  function updateCheck() {
    const wide = window.innerWidth >= current.minWidth, touch = coarseOnly();
    $("check-device").textContent = touch
      ? "This study needs a desktop or laptop computer with a keyboard; it cannot be done on a phone or tablet."
      : (wide ? "" : "Please make this window wider (or use a larger screen): the kitchen needs at least " + current.minWidth + " pixels.");
    $("check-submit").disabled = !(wide && !touch && CHECK_KEYS.every((k) => checkKeys.has(k)));
  }
  window.addEventListener("keydown", (e) => {
    if (!current || current.stage.kind !== "check" || !CHECK_KEYS.includes(e.key)) return;
    e.preventDefault(); checkKeys.add(e.key); $(checkId(e.key)).classList.add("pressed"); updateCheck();
  });
  window.addEventListener("resize", () => { if (current && current.stage.kind === "check") updateCheck(); });

  function tutorialHint(frame) {
    const st = frame.state, me = st.p[current.stage.human_index], held = me[2];
    const cooking = st.o.some((o) => o[1] === 4 && o[4] >= 0);
    if (held === 4) return "Bring the soup to the serving window (the silver cover) and press Space.";
    if (held === 3) return cooking ? "When the soup is ready (the red number stops and the pot fills with soup), face the pot and press Space to scoop it." : "Keep the dish; the soup needs three onions first.";
    if (held === 1) return "Face the pot and press Space to drop the onion in.";
    if (cooking) return "The soup is cooking (the red number counts up)! Fetch a dish from the stack of plates: face it and press Space.";
    return "Walk to the onion crate, face it with the arrow keys and press Space.";
  }

  // The HUD is drawn in the canvas; the same words stay in the page for screen readers.
  function hud(soups, seconds) {
    $("hud-score").textContent = "Soups: " + soups;
    $("hud-time").textContent = "Time left: " + seconds + " s";
    if (renderer && renderer.layout) renderer.hud(soups, seconds);
  }
  function partnerName(kind, label) { return kind === "round" ? "Partner " + label : "Partner"; }

  async function renderGame(st) {
    const s = st.stage;
    const pair = s.kind === "pair";
    $("game-heading").textContent = s.kind === "tutorial" ? "Practice round" : (pair ? "Round with another participant" : "Round with Partner " + s.label);
    $("game-hint").textContent = s.kind === "tutorial"
      ? "Practice: serve one onion soup. Hints appear here as you play."
      : (pair ? "You will cook together with another participant, who controls the chef marked Partner. Serve as many soups as you can in " + Math.round(s.seconds) + " seconds."
        : "Work with Partner " + s.label + " to serve as many soups as you can in " + Math.round(s.seconds) + " seconds.");
    $("start-round").textContent = pair ? "Find a partner" : "Start";
    $("start-note").textContent = pair ? "Press the button to wait for another participant; the round starts as soon as you are paired."
      : "Your chef is the one in the coloured frame (YOU, above the kitchen). Press Start when you are ready.";
    lobby(null);
    hud(0, Math.round(s.seconds));
    $("round-done").hidden = true; $("start-round").hidden = false; $("start-round").disabled = false;
    $("start-note").hidden = false;
    show("game");
    // The new round's kitchen, drawn before Start.
    if (!renderer) renderer = new window.MeshGame.Renderer($("game-canvas"));
    try { await renderer.ready(); } catch (e) { fail("The game's pictures could not be loaded; please reload the page."); return; }
    renderer.setLayout(s.layout, pair ? -1 : s.human_index, partnerName(s.kind, s.label), st.step_ms);
    hud(0, Math.round(s.seconds));
    renderer.show({ state: s.state });
  }

  async function startRound() {
    $("start-round").disabled = true;
    if (current.stage.kind === "pair") prepareSound();  // a click: browsers let sound start now
    try {
      if (!game || !game.isOpen()) {
        if (game) game.close();
        game = new window.MeshGame.GameClient(token, renderer, handlers);
        await game.connect();
      }
      game.start(current.stage.kind === "pair");
    } catch (e) { connectionLost(); }
  }

  // A pair round starts when a partner is found, perhaps while this tab is in the background: a
  // countdown on the kitchen, a chime for each second and the tab's title say so.
  let audio = null, titleTimer = null;
  function prepareSound() {
    try { audio = audio || new (window.AudioContext || window.webkitAudioContext)(); audio.resume(); } catch (e) { audio = null; }
  }
  function chime(freq, ms) {
    if (!audio) return;
    try {
      const osc = audio.createOscillator(), gain = audio.createGain(), t = audio.currentTime;
      osc.frequency.value = freq; gain.gain.setValueAtTime(0.2, t); gain.gain.exponentialRampToValueAtTime(0.001, t + ms / 1000);
      osc.connect(gain); gain.connect(audio.destination); osc.start(t); osc.stop(t + ms / 1000);
    } catch (e) { /* no sound: the countdown and the title still show */ }
  }
  function alertStart(ms) {
    const until = performance.now() + ms, base = document.title;
    renderer.countdown(until);
    let flip = false;
    const tick = () => {
      const left = Math.max(0, Math.ceil((until - performance.now()) / 1000));
      document.title = left > 0 ? (flip ? base : "▶ Your round starts in " + left + " s!") : base;
      flip = !flip;
    };
    for (let k = Math.ceil(ms / 1000); k >= 1; k--) setTimeout(() => chime(660, 180), ms - k * 1000);
    setTimeout(() => chime(990, 350), ms);
    restoreTitle(); tick(); titleTimer = setInterval(tick, 500);
    document.body.dataset.countdown = "on";
  }
  function restoreTitle() {
    if (titleTimer) { clearInterval(titleTimer); titleTimer = null; }
    if (current) document.title = current.title;
    delete document.body.dataset.countdown;
  }

  // The lobby of a round with another participant: the time waited so far, counted here.
  let lobbyTimer = null;
  function lobby(m) {
    if (lobbyTimer) { clearInterval(lobbyTimer); lobbyTimer = null; }
    $("lobby").hidden = !m;
    if (!m) return;
    const since = Date.now();
    $("lobby-wait").textContent = "0";
    $("lobby-limit").textContent = "If nobody is free within " + Math.round(m.timeout_s) + " s, the study ends and you keep your completion code.";
    $("start-round").hidden = true; $("start-note").hidden = true;
    lobbyTimer = setInterval(() => { $("lobby-wait").textContent = String(Math.floor((Date.now() - since) / 1000)); }, 250);
  }

  const handlers = {
    onRound(m) {
      $("start-round").hidden = true; $("start-note").hidden = true; frames = 0; lobby(null);
      if (m.partner) {
        $("game-hint").textContent = "You are paired! You control the chef in the coloured frame (YOU, above the kitchen); your partner controls the other one.";
        alertStart(m.starts_in_ms || 0);
      }
      renderer.partnerLabel = partnerName(current.stage.kind, m.label); hud(0, Math.round(current.stage.seconds));
      $("game-canvas").focus();
    },
    onLobby(m) { lobby(m); },
    async onPartnerGone(m) {
      lobby(null);
      $("game-hint").textContent = m.message;
      if (m.type === "ended") { try { render(await api("/api/state")); } catch (e) { if (!stopped) fail(e.message); } return; }
      renderer.setLayout(current.stage.layout, -1, "", current.step_ms);  // the round starts again from the beginning
      hud(0, Math.round(current.stage.seconds)); renderer.show({ state: current.stage.state });
    },
    onFrame(m) {
      if (m.t > 0 && document.body.dataset.countdown) restoreTitle();  // the round has begun
      frames++;
      hud(m.soups, Math.ceil(m.left));
      if (current.stage.kind === "tutorial" && frames % 3 === 0 && game && game.active) $("game-hint").textContent = tutorialHint(m);
    },
    onDone(m) {
      if (m.kind !== "tutorial") progress(current.rounds_done + 1, current.rounds_total);  // this round counts now
      const text = (m.kind === "tutorial" ? "Practice over. " : "Round over. ") + "Soups served: " + m.soups + ".";
      $("round-done-text").textContent = text;
      $("game-hint").textContent = m.kind === "tutorial" ? "Well done: that is how a soup is served." : text;
      $("round-done").hidden = false;  // not focused: a last Space press must not skip this screen
    },
    async onError(msg, retry) {
      lobby(null); restoreTitle();
      if (!retry) {  // Start cannot help (the round is over or not due): on to the participant's stage
        try { render(await api("/api/state")); } catch (e) { if (!stopped) fail(e.message, e.retry !== false); }
        return;
      }
      $("game-hint").textContent = msg; $("start-round").hidden = false; $("start-round").disabled = false;
      if (current && current.stage.state && renderer) {  // the round starts again from the beginning
        renderer.until = null; hud(0, Math.round(current.stage.seconds)); renderer.show({ state: current.stage.state });
      }
    },
    onClose(wasPlaying, replaced) {
      game = null;
      if (replaced) { elsewhere(); return; }
      if (wasPlaying) connectionLost();
    },
  };

  // The connection dropped mid-round: say so kindly, wait for the server, and offer the round again.
  async function connectionLost() {
    reconnecting(true);
    $("game-hint").textContent = "The connection was lost. Reconnecting… the round will start again from the beginning.";
    try { render(await api("/api/state")); } catch (e) { if (!stopped) fail(e.message); }
  }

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
  $("age").addEventListener("input", checkDemographics);
  $("demographics-submit").addEventListener("click", () => { $("demographics-submit").disabled = true; submit("demographics", demographicsValues()); });
  $("instructions-continue").addEventListener("click", () => submit("instructions", {}));
  $("check-submit").addEventListener("click", () => submit("check", {
    keys: [...checkKeys], width: window.innerWidth, height: window.innerHeight, touch: coarseOnly(), ua: navigator.userAgent }));
  $("start-round").addEventListener("click", startRound);
  $("continue").addEventListener("click", async () => { try { render(await api("/api/state")); } catch (e) { fail(e.message); } });
  $("likert-submit").addEventListener("click", () => { $("likert-submit").disabled = true; submit("likert", { q: likertValues() }); });
  $("retry").addEventListener("click", boot);
  $("take-over").addEventListener("click", () => location.reload());
  $("game-canvas").addEventListener("click", () => $("game-canvas").focus());
  $("game-canvas").addEventListener("blur", () => { if (game && game.active) $("focus-note").hidden = false; });
  $("game-canvas").addEventListener("focus", () => { $("focus-note").hidden = true; });
  $("focus-note").addEventListener("click", () => $("game-canvas").focus());
  boot();
})();

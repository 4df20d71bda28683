// The kitchen on a canvas and the game's WebSocket protocol (MESH study platform).
// The kitchen is composed from /static/sprites.png, drawn by mesh.env.render (the art of
// `mesh data show`); /static/sprites.json indexes it. Standard APIs only.
"use strict";
(function () {
  const OBJ = { NOTHING: 0, ONION: 1, TOMATO: 2, DISH: 3, SOUP: 4 };
  const KEYS = { ArrowUp: 0, ArrowDown: 1, ArrowRight: 2, ArrowLeft: 3, " ": 5 };
  const TERRAIN = { " ": "floor", "1": "floor", "2": "floor", X: "counter", O: "onion_crate", T: "tomato_crate",
    D: "dish_stack", S: "serve", P: "pot" };
  const OBJ_NAME = { 1: "onion", 2: "tomato", 3: "dish" };

  let atlasPromise = null;
  function loadAtlas() {
    if (!atlasPromise) {
      atlasPromise = Promise.all([
        fetch("/static/sprites.json").then((r) => { if (!r.ok) throw new Error("sprites"); return r.json(); }),
        new Promise((resolve, reject) => {
          const img = new Image(); img.onload = () => resolve(img); img.onerror = () => reject(new Error("sprites"));
          img.src = "/static/sprites.png";
        }),
      ]).then(([meta, img]) => ({ meta, img })).catch((e) => { atlasPromise = null; throw e; });
    }
    return atlasPromise;
  }

  function soupName(on, tom) {
    const n = on + tom;
    return n >= 1 && n <= 3 ? "soup_" + on + tom : "soup_30";
  }

  class Renderer {
    constructor(canvas) { this.canvas = canvas; this.ctx = canvas.getContext("2d"); this.layout = null; this.frame = null; this.atlas = null; }
    async ready() { this.atlas = await loadAtlas(); }
    setLayout(layout, humanIndex, partnerLabel) {
      this.layout = layout; this.human = humanIndex; this.partnerLabel = partnerLabel || "";
      const wrap = this.canvas.parentElement && this.canvas.parentElement.parentElement;
      const maxW = Math.min(760, ((wrap && wrap.clientWidth) || 760) - 10);
      this.cell = Math.max(32, Math.min(80, Math.floor(maxW / layout.width)));
      this.top = Math.round(this.cell * 0.32);  // room for the "YOU" marker above the top row
      this.canvas.width = layout.width * this.cell;
      this.canvas.height = layout.height * this.cell + this.top;
      this.background = null;
    }
    show(frame) { this.frame = frame; if (!this.pending) { this.pending = true; requestAnimationFrame(() => { this.pending = false; this.draw(); }); } }
    sprite(name, x, y, size) {
      const a = this.atlas, pos = a.meta.sprites[name];
      if (!pos) return;
      const t = a.meta.tile, s = size || this.cell;
      this.ctx.drawImage(a.img, pos[0] * t, pos[1] * t, t, t, x, y, s, s);
    }
    drawBackground() {
      // The static kitchen, drawn once per round into an offscreen canvas.
      const L = this.layout, s = this.cell, off = document.createElement("canvas");
      off.width = this.canvas.width; off.height = this.canvas.height;
      const keep = this.ctx; this.ctx = off.getContext("2d");
      this.ctx.fillStyle = this.atlas.meta.palette.floor; this.ctx.fillRect(0, 0, off.width, off.height);
      for (let y = 0; y < L.height; y++) for (let x = 0; x < L.width; x++) this.sprite(TERRAIN[L.grid[y][x]] || "counter", x * s, y * s + this.top);
      this.ctx = keep; this.background = off;
    }
    draw() {
      const L = this.layout, f = this.frame, ctx = this.ctx, s = this.cell;
      if (!L || !this.atlas) return;
      if (!this.background) this.drawBackground();
      ctx.drawImage(this.background, 0, 0);
      if (!f) return;
      const st = f.state, cook = L.cook_time || 20, levels = this.atlas.meta.pot_levels;
      for (const [cell, obj, on, tom, tick] of st.o) {
        const x = (cell % L.width) * s, y = Math.floor(cell / L.width) * s + this.top;
        if (L.grid[Math.floor(cell / L.width)][cell % L.width] === "P" && obj === OBJ.SOUP) {
          const level = tick < 0 ? -1 : (tick >= cook ? levels : Math.floor(levels * tick / cook));
          this.sprite("pot_" + on + tom + "_" + level, x, y);
        } else {
          this.sprite(obj === OBJ.SOUP ? soupName(on, tom) : OBJ_NAME[obj], x, y);
        }
      }
      st.p.forEach((p, i) => this.drawChef(p, i));
    }
    drawChef(p, i) {
      const [cell, ori, held, on, tom] = p;
      const L = this.layout, s = this.cell, ctx = this.ctx;
      const x = (cell % L.width) * s, y = Math.floor(cell / L.width) * s + this.top;
      this.sprite("chef" + i + "_" + ori, x, y);
      if (held) this.sprite("held_" + (held === OBJ.SOUP ? soupName(on, tom) : OBJ_NAME[held]) + "_" + ori, x, y);
      const you = i === this.human, text = you ? "YOU" : this.partnerLabel;
      if (!text) return;
      ctx.font = "bold " + Math.max(11, Math.round(s * 0.24)) + "px sans-serif";
      ctx.textAlign = "center"; ctx.textBaseline = "middle"; ctx.lineJoin = "round";
      ctx.lineWidth = Math.max(3, s * 0.07); ctx.strokeStyle = "#ffffff";
      ctx.strokeText(text, x + s / 2, y - s * 0.02);
      ctx.fillStyle = this.atlas.meta.players_dark[i]; ctx.fillText(text, x + s / 2, y - s * 0.02);
      ctx.textAlign = "start";
    }
  }

  // One game connection: start, stream frames to the renderer, send key presses (down/up).
  class GameClient {
    constructor(token, renderer, handlers) {
      this.token = token; this.renderer = renderer; this.h = handlers;
      this.active = false; this.down = new Set();
      this.keyDown = (e) => this.onKey(e, true); this.keyUp = (e) => this.onKey(e, false);
      this.blur = () => { this.releaseAll(); this.focusEvent("blur"); };
      this.focus = () => this.focusEvent("focus");
      this.visibility = () => this.focusEvent(document.hidden ? "hidden" : "visible");
    }
    connect() {
      return new Promise((resolve, reject) => {
        const proto = location.protocol === "https:" ? "wss:" : "ws:";
        this.ws = new WebSocket(proto + "//" + location.host + "/ws?token=" + encodeURIComponent(this.token));
        this.ws.onopen = () => resolve();
        this.ws.onerror = () => reject(new Error("connection failed"));
        this.ws.onmessage = (ev) => this.onMessage(JSON.parse(ev.data));
        this.ws.onclose = () => { const was = this.active || this.waiting; this.stopListening(); if (this.h.onClose) this.h.onClose(was, this.replaced); };
      });
    }
    isOpen() { return this.ws && this.ws.readyState === WebSocket.OPEN; }
    send(obj) { if (this.isOpen()) this.ws.send(JSON.stringify(obj)); }
    start(pair) { this.waiting = !!pair; this.send({ type: pair ? "join" : "start" }); }
    listen() {
      window.addEventListener("keydown", this.keyDown); window.addEventListener("keyup", this.keyUp);
      window.addEventListener("blur", this.blur); window.addEventListener("focus", this.focus);
      document.addEventListener("visibilitychange", this.visibility);
    }
    stopListening() {
      this.active = false; this.down.clear();
      window.removeEventListener("keydown", this.keyDown); window.removeEventListener("keyup", this.keyUp);
      window.removeEventListener("blur", this.blur); window.removeEventListener("focus", this.focus);
      document.removeEventListener("visibilitychange", this.visibility);
    }
    focusEvent(e) { if (this.active) this.send({ type: "focus", e }); }
    onMessage(m) {
      if (m.type === "lobby") {
        this.waiting = true; if (this.h.onLobby) this.h.onLobby(m);
      } else if (m.type === "partner_left" || m.type === "ended") {
        // human-human rounds: the partner left (the round ended for both), or the session ended
        this.stopListening(); this.waiting = m.type === "partner_left";
        if (this.h.onPartnerGone) this.h.onPartnerGone(m);
      } else if (m.type === "round") {
        this.waiting = false;
        this.renderer.setLayout(m.layout, m.human_index, m.label); this.active = true; this.listen();
        if (this.h.onRound) this.h.onRound(m);
      } else if (m.type === "s") {
        this.renderer.show(m); if (this.h.onFrame) this.h.onFrame(m);
      } else if (m.type === "done") {
        this.stopListening(); if (this.h.onDone) this.h.onDone(m);
      } else if (m.type === "replaced") {
        this.replaced = true; this.stopListening();
      } else if (m.type === "error") {
        if (this.h.onError) this.h.onError(m.message);
      }
    }
    onKey(e, isDown) {
      if (!this.active || !(e.key in KEYS)) return;
      e.preventDefault();
      if (isDown && e.repeat) return;  // auto-repeat: the server repeats a held move every step itself
      const a = KEYS[e.key], ts = performance.timeOrigin + performance.now();
      if (isDown) {
        this.down.add(e.key);
        this.send({ type: a === 5 ? "key" : "down", a, k: e.key, ts });
      } else if (this.down.delete(e.key) && a !== 5) {
        this.send({ type: "up", a, k: e.key, ts });
      }
    }
    releaseAll() {
      const ts = performance.timeOrigin + performance.now();
      for (const k of this.down) if (KEYS[k] !== 5) this.send({ type: "up", a: KEYS[k], k, ts });
      this.down.clear();
    }
    close() { this.stopListening(); if (this.ws) { this.ws.onclose = null; this.ws.close(); } }
  }

  window.MeshGame = { GameClient, Renderer, OBJ, loadAtlas };
})();

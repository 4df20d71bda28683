// The kitchen on a canvas and the game's WebSocket protocol (MESH study platform).
// The kitchen is Overcooked-AI's pixel art, composed from /static/sprites.png (its four atlases in
// one sheet, indexed by /static/sprites.json) by the rules of mesh.env.sprites, so the page draws
// what `mesh data show` draws. Chefs glide between cells; the HUD is drawn in the canvas. Standard APIs only.
"use strict";
(function () {
  const OBJ = { NOTHING: 0, ONION: 1, TOMATO: 2, DISH: 3, SOUP: 4 };
  const KEYS = { ArrowUp: 0, ArrowDown: 1, ArrowRight: 2, ArrowLeft: 3, " ": 5 };
  const HELD = { 1: "-onion", 2: "-tomato", 3: "-dish" };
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

  function soupFrame(status, on, tom) {
    if (on + tom === 0) on = 1;
    return "soup_" + status + "_tomato_" + Math.min(3, tom) + "_onion_" + Math.min(3, on);
  }

  class Renderer {
    constructor(canvas) {
      this.canvas = canvas; this.ctx = canvas.getContext("2d"); this.layout = null; this.frame = null; this.atlas = null;
      this.hudValues = { soups: 0, seconds: 0 }; this.tween = null;
    }
    async ready() { this.atlas = await loadAtlas(); }
    // human: the participant's chef (-1: none yet); partnerLabel: the other chef's name in the HUD.
    setLayout(layout, humanIndex, partnerLabel, stepMs) {
      this.layout = layout; this.human = humanIndex; this.partnerLabel = partnerLabel || "";
      this.tweenMs = Math.min(90, 0.6 * (stepMs || 150));
      const wrap = this.canvas.parentElement && this.canvas.parentElement.parentElement;
      const maxW = Math.min(760, ((wrap && wrap.clientWidth) || 760) - 10);
      // whole multiples of the 15-pixel art, so that it is enlarged exactly (as render_png does)
      const t = this.atlas.meta.tile;
      this.cell = t * Math.max(2, Math.min(5, Math.floor(maxW / (t * layout.width))));
      this.top = Math.round(this.cell * 0.9);  // the HUD band above the kitchen
      this.canvas.width = layout.width * this.cell;
      this.canvas.height = layout.height * this.cell + this.top;
      this.background = null; this.tween = null;
      this.sheet = this.enlarged(this.cell / t);
    }
    // The atlas enlarged k times by repeating pixels, so that every sprite is then copied 1:1 (the
    // browser's own nearest-neighbour scaling may shift a row at pixel boundaries).
    enlarged(k) {
      const img = this.atlas.img, w = img.width, h = img.height;
      const src = document.createElement("canvas"); src.width = w; src.height = h;
      const sc = src.getContext("2d"); sc.drawImage(img, 0, 0);
      const from = sc.getImageData(0, 0, w, h).data;
      const out = document.createElement("canvas"); out.width = w * k; out.height = h * k;
      const oc = out.getContext("2d"), big = oc.createImageData(w * k, h * k), to = big.data;
      for (let y = 0; y < h * k; y++) {
        const row = Math.floor(y / k) * w;
        for (let x = 0; x < w * k; x++) {
          const i = 4 * (row + Math.floor(x / k)), j = 4 * (y * w * k + x);
          to[j] = from[i]; to[j + 1] = from[i + 1]; to[j + 2] = from[i + 2]; to[j + 3] = from[i + 3];
        }
      }
      oc.putImageData(big, 0, 0);
      return out;
    }
    hud(soups, seconds) { this.hudValues = { soups, seconds }; this.request(); }
    countdown(until) { this.until = until; this.request(); }
    show(frame) {
      const prev = this.frame;
      if (prev && frame && prev.state && frame.state && this.tweenMs > 0) {
        const from = prev.state.p.map((p) => p[0]);
        if (frame.state.p.some((p, i) => p[0] !== from[i])) this.tween = { from, start: performance.now() };
      }
      this.frame = frame; this.request();
    }
    request() { if (!this.pending) { this.pending = true; requestAnimationFrame(() => { this.pending = false; this.draw(); }); } }
    sprite(name, x, y) {
      const pos = this.atlas.meta.frames[name], k = this.cell / this.atlas.meta.tile, s = this.cell;
      if (!pos) return;
      this.ctx.drawImage(this.sheet, pos[0] * k, pos[1] * k, s, s, Math.round(x), Math.round(y), s, s);
    }
    xy(cell) { const w = this.layout.width; return [(cell % w) * this.cell, Math.floor(cell / w) * this.cell + this.top]; }
    drawBackground() {
      // The static kitchen, drawn once per round into an offscreen canvas.
      const L = this.layout, s = this.cell, off = document.createElement("canvas");
      off.width = this.canvas.width; off.height = this.canvas.height;
      const keep = this.ctx; this.ctx = off.getContext("2d"); this.ctx.imageSmoothingEnabled = false;
      for (let y = 0; y < L.height; y++) for (let x = 0; x < L.width; x++) this.sprite(this.atlas.meta.terrain[L.grid[y][x]] || "counter", x * s, y * s + this.top);
      this.ctx = keep; this.background = off;
    }
    draw() {
      const L = this.layout, f = this.frame, ctx = this.ctx, s = this.cell;
      if (!L || !this.atlas) return;
      if (!this.background) this.drawBackground();
      ctx.imageSmoothingEnabled = false;
      ctx.clearRect(0, 0, this.canvas.width, this.canvas.height);
      ctx.drawImage(this.background, 0, 0);
      this.drawHud();
      if (!f) { if (this.until) this.drawCountdown(); return; }
      const st = f.state, cook = L.cook_time || 20, timers = [];
      for (const [cell, obj, on, tom, tick] of st.o) {
        const [x, y] = this.xy(cell);
        if (L.grid[Math.floor(cell / L.width)][cell % L.width] === "P" && obj === OBJ.SOUP) {
          this.sprite(soupFrame(tick >= 0 && tick >= cook ? "cooked" : "idle", on, tom), x, y);
          if (tick >= 0) timers.push([String(Math.min(tick, cook)), x, y]);
        } else {
          this.sprite(obj === OBJ.SOUP ? soupFrame("done", on, tom) : OBJ_NAME[obj], x, y);
        }
      }
      for (const [text, x, y] of timers) {  // the cooking tick, red, as Overcooked-AI writes it
        ctx.font = "bold " + Math.max(7, Math.round(s * 0.3)) + "px sans-serif";
        ctx.textAlign = "center"; ctx.textBaseline = "alphabetic"; ctx.lineJoin = "round";
        ctx.lineWidth = Math.max(2, s / 16); ctx.strokeStyle = "#ffffff"; ctx.strokeText(text, x + s / 2, y + s * 0.86);
        ctx.fillStyle = "#ff0000"; ctx.fillText(text, x + s / 2, y + s * 0.86);
      }
      let k = 1;
      if (this.tween) {
        k = Math.min(1, (performance.now() - this.tween.start) / this.tweenMs);
        if (k < 1) this.request(); else this.tween = null;
      }
      st.p.forEach((p, i) => this.drawChef(p, i, k));
      if (this.until) this.drawCountdown();
    }
    drawCountdown() {
      // Before a pair round: the seconds until it starts, over the kitchen.
      const left = (this.until - performance.now()) / 1000, ctx = this.ctx, w = this.canvas.width, h = this.canvas.height;
      if (left <= 0) { this.until = null; return; }
      ctx.fillStyle = "rgba(0, 0, 0, 0.45)"; ctx.fillRect(0, this.top, w, h - this.top);
      ctx.fillStyle = "#ffffff"; ctx.textAlign = "center"; ctx.textBaseline = "middle";
      ctx.font = "bold " + Math.round(this.cell * 0.35) + "px sans-serif";
      ctx.fillText("Your round starts in", w / 2, this.top + (h - this.top) * 0.3);
      ctx.font = "bold " + Math.round(this.cell * 1.4) + "px sans-serif";
      ctx.fillText(String(Math.ceil(left)), w / 2, this.top + (h - this.top) * 0.58);
      ctx.textAlign = "start";
      this.request();
    }
    drawChef(p, i, k) {
      const [cell, ori, held, on, tom] = p;
      const s = this.cell, ctx = this.ctx, meta = this.atlas.meta;
      let [x, y] = this.xy(cell);
      if (k < 1 && this.tween) {  // glide from the previous cell (a move of one cell only)
        const [x0, y0] = this.xy(this.tween.from[i]);
        if (Math.abs(x0 - x) + Math.abs(y0 - y) <= s) { x = x0 + (x - x0) * k; y = y0 + (y - y0) * k; }
      }
      if (i === this.human) {  // the participant's chef: a ring in its hat colour on the floor's edge
        ctx.lineWidth = Math.max(2, s / 20); ctx.strokeStyle = meta.hat_colours[i];
        ctx.strokeRect(x + ctx.lineWidth / 2, y + ctx.lineWidth / 2, s - ctx.lineWidth, s - ctx.lineWidth);
      }
      const dir = meta.directions[ori];
      const body = held === OBJ.SOUP ? (on > 0 || tom === 0 ? "-soup-onion" : "-soup-tomato") : (HELD[held] || "");
      this.sprite(dir + body, x, y);
      this.sprite(dir + "-" + meta.hats[i] + "hat", x, y);
    }
    drawHud() {
      // Two lines above the kitchen: soups and time left; then each chef's hat with YOU or the partner's name.
      const ctx = this.ctx, h = this.top, w = this.canvas.width, meta = this.atlas.meta, t = meta.tile;
      const pad = Math.round(h * 0.12), font = Math.max(10, Math.round(h * 0.3));
      ctx.fillStyle = "#3b2a1a"; ctx.fillRect(0, 0, w, h);
      ctx.font = "bold " + font + "px sans-serif"; ctx.textBaseline = "middle"; ctx.fillStyle = "#ffffff";
      const v = this.hudValues;
      ctx.textAlign = "left"; ctx.fillText("Soups: " + v.soups, pad, h * 0.28);
      ctx.textAlign = "right"; ctx.fillText("Time left: " + v.seconds + " s", w - pad, h * 0.28);
      ctx.textAlign = "left";
      let x = pad;
      for (const i of [this.human, 1 - this.human]) {
        const name = i === this.human ? "YOU" : this.partnerLabel;
        if (this.human < 0 || !name) continue;
        const pos = meta.frames["SOUTH-" + meta.hats[i] + "hat"], iw = Math.round(font * 1.6), ih = Math.round(font * 0.8);
        ctx.drawImage(this.atlas.img, pos[0], pos[1], t, Math.floor(t / 2), x, Math.round(h * 0.72 - ih / 2), iw, ih);
        x += iw + pad / 2;
        ctx.fillText(name, x, h * 0.72);
        x += ctx.measureText(name).width + 2 * pad;
      }
      this.drawOrder(h, w, pad, x);
    }
    drawOrder(h, w, pad, left) {
      // The order card, right of the second HUD line, only when the frame carries an order: the
      // server sends it to the chef who may see it alone. A cream card: "Order:", the ordered soup
      // (as render_png's card draws it) and its name where the line has room.
      const order = this.frame && this.frame.order, ctx = this.ctx, t = this.atlas.meta.tile;
      this.canvas.dataset.order = order || "";
      if (!order) return;
      const icon = Math.round(h * 0.46), y = Math.round(h * 0.72 - icon / 2), head = "Order:", name = order + " soup";
      const wHead = ctx.measureText(head).width, wName = ctx.measureText(name).width;
      const full = left + wHead + icon + wName + 6 * pad <= w;
      const cw = Math.round(wHead + icon + (full ? wName + pad / 2 : 0) + 2.5 * pad), x = Math.round(w - pad - cw);
      ctx.fillStyle = "#fff8e1"; ctx.fillRect(x, y - 2, cw, icon + 4);
      ctx.fillStyle = "#3b2a1a"; ctx.textAlign = "left"; ctx.fillText(head, x + pad, h * 0.72);
      const pos = this.atlas.meta.frames[soupFrame("done", order === "tomato" ? 0 : 3, order === "tomato" ? 3 : 0)];
      if (pos) ctx.drawImage(this.atlas.img, pos[0], pos[1], t, t, x + pad * 1.5 + wHead, y, icon, icon);
      if (full) ctx.fillText(name, x + pad * 2 + wHead + icon, h * 0.72);
      ctx.fillStyle = "#ffffff";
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
        this.renderer.setLayout(m.layout, m.human_index, this.renderer.partnerLabel, m.step_ms); this.active = true; this.listen();
        if (this.h.onRound) this.h.onRound(m);
      } else if (m.type === "s") {
        this.renderer.show(m); if (this.h.onFrame) this.h.onFrame(m);
      } else if (m.type === "done") {
        this.stopListening(); if (this.h.onDone) this.h.onDone(m);
      } else if (m.type === "replaced") {
        this.replaced = true; this.stopListening();
      } else if (m.type === "error") {
        // the round (if any) has ended for everyone in it: the server keeps the attempt
        this.stopListening(); this.waiting = false;
        if (this.h.onError) this.h.onError(m.message, m.retry !== false);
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

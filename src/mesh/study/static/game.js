// Canvas rendering of the kitchen and the game's WebSocket protocol (MESH study platform).
// Standard APIs only (KeyboardEvent.key, requestAnimationFrame, WebSocket, canvas 2D).
"use strict";
(function () {
  const OBJ = { NOTHING: 0, ONION: 1, TOMATO: 2, DISH: 3, SOUP: 4 };
  const DIRS = [[0, -1], [0, 1], [1, 0], [-1, 0]];
  const KEYS = { ArrowUp: 0, ArrowDown: 1, ArrowRight: 2, ArrowLeft: 3, " ": 5 };
  const COLORS = {
    floor: "#e9e4d8", counter: "#a0703c", counterEdge: "#7a5228", pot: "#3b3b3b", serve: "#4f9d57",
    onion: "#e8c33a", tomato: "#d8402f", dish: "#fafafa", soup: "#e07b27", human: "#2c6fd6", agent: "#d64b2c",
    text: "#222222", progress: "#e0b000", ready: "#33cc33",
  };

  function drawOnion(ctx, x, y, r) {
    ctx.fillStyle = COLORS.onion; ctx.beginPath(); ctx.arc(x, y, r, 0, 2 * Math.PI); ctx.fill();
    ctx.strokeStyle = "#9a7a10"; ctx.lineWidth = 1; ctx.stroke();
  }
  function drawTomato(ctx, x, y, r) {
    ctx.fillStyle = COLORS.tomato; ctx.beginPath(); ctx.arc(x, y, r, 0, 2 * Math.PI); ctx.fill();
  }
  function drawDish(ctx, x, y, r, soup) {
    ctx.fillStyle = COLORS.dish; ctx.beginPath(); ctx.arc(x, y, r, 0, 2 * Math.PI); ctx.fill();
    ctx.strokeStyle = "#999"; ctx.lineWidth = 1; ctx.stroke();
    if (soup) { ctx.fillStyle = COLORS.soup; ctx.beginPath(); ctx.arc(x, y, r * 0.65, 0, 2 * Math.PI); ctx.fill(); }
  }
  function drawObject(ctx, obj, x, y, s) {
    if (obj === OBJ.ONION) drawOnion(ctx, x, y, s * 0.16);
    else if (obj === OBJ.TOMATO) drawTomato(ctx, x, y, s * 0.16);
    else if (obj === OBJ.DISH) drawDish(ctx, x, y, s * 0.2, false);
    else if (obj === OBJ.SOUP) drawDish(ctx, x, y, s * 0.22, true);
  }

  class Renderer {
    constructor(canvas) { this.canvas = canvas; this.ctx = canvas.getContext("2d"); this.layout = null; this.frame = null; }
    setLayout(layout, humanIndex) {
      this.layout = layout; this.human = humanIndex;
      const maxW = Math.min(720, (this.canvas.parentElement.parentElement.clientWidth || 720) - 10);
      this.cell = Math.max(32, Math.min(80, Math.floor(maxW / layout.width)));
      this.canvas.width = layout.width * this.cell;
      this.canvas.height = layout.height * this.cell + 28;
    }
    show(frame) { this.frame = frame; if (!this.pending) { this.pending = true; requestAnimationFrame(() => { this.pending = false; this.draw(); }); } }
    draw() {
      const L = this.layout, f = this.frame, ctx = this.ctx, s = this.cell;
      if (!L) return;
      ctx.fillStyle = COLORS.floor; ctx.fillRect(0, 0, this.canvas.width, this.canvas.height);
      for (let y = 0; y < L.height; y++) {
        for (let x = 0; x < L.width; x++) this.drawTerrain(L.grid[y][x], x * s, y * s + 28, s);
      }
      if (!f) return;
      const st = f.state, pots = new Map();
      for (const [cell, obj, on, tom, tick] of st.o) {
        const x = (cell % L.width) * s, y = Math.floor(cell / L.width) * s + 28;
        const ch = L.grid[Math.floor(cell / L.width)][cell % L.width];
        if (ch === "P" && obj === OBJ.SOUP) pots.set(cell, [on, tom, tick]);
        else drawObject(ctx, obj, x + s / 2, y + s / 2, s);
      }
      for (const [cell, [on, tom, tick]] of pots) this.drawPot(cell, on, tom, tick);
      st.p.forEach((p, i) => this.drawChef(p, i));
      ctx.fillStyle = COLORS.text; ctx.font = "bold 18px sans-serif"; ctx.textBaseline = "middle";
      ctx.fillText("Soups: " + f.soups, 8, 14);
      const t = "Time left: " + Math.ceil(f.left) + " s";
      ctx.fillText(t, this.canvas.width - ctx.measureText(t).width - 8, 14);
    }
    drawTerrain(ch, x, y, s) {
      const ctx = this.ctx;
      if (ch === " " || ch === "1" || ch === "2") {
        ctx.strokeStyle = "#d6d0c2"; ctx.lineWidth = 1; ctx.strokeRect(x + 0.5, y + 0.5, s - 1, s - 1); return;
      }
      ctx.fillStyle = ch === "S" ? COLORS.serve : COLORS.counter; ctx.fillRect(x, y, s, s);
      ctx.strokeStyle = COLORS.counterEdge; ctx.lineWidth = 2; ctx.strokeRect(x + 1, y + 1, s - 2, s - 2);
      if (ch === "O") { drawOnion(ctx, x + s * 0.35, y + s * 0.4, s * 0.14); drawOnion(ctx, x + s * 0.62, y + s * 0.45, s * 0.14); drawOnion(ctx, x + s * 0.48, y + s * 0.65, s * 0.14); }
      else if (ch === "T") { drawTomato(ctx, x + s * 0.4, y + s * 0.45, s * 0.14); drawTomato(ctx, x + s * 0.6, y + s * 0.6, s * 0.14); }
      else if (ch === "D") { drawDish(ctx, x + s * 0.5, y + s * 0.42, s * 0.22, false); drawDish(ctx, x + s * 0.5, y + s * 0.58, s * 0.22, false); }
      else if (ch === "P") { ctx.fillStyle = COLORS.pot; ctx.beginPath(); ctx.arc(x + s / 2, y + s / 2, s * 0.38, 0, 2 * Math.PI); ctx.fill(); }
      else if (ch === "S") { ctx.fillStyle = "#fff"; ctx.font = "bold " + Math.floor(s * 0.22) + "px sans-serif"; ctx.textBaseline = "middle"; ctx.fillText("SERVE", x + s * 0.1, y + s / 2); }
    }
    drawPot(cell, on, tom, tick) {
      const L = this.layout, s = this.cell, ctx = this.ctx;
      const x = (cell % L.width) * s, y = Math.floor(cell / L.width) * s + 28;
      const n = on + tom;
      for (let k = 0; k < n; k++) {
        const cx = x + s * (0.3 + 0.2 * k), cy = y + s * 0.45;
        if (k < on) drawOnion(ctx, cx, cy, s * 0.1); else drawTomato(ctx, cx, cy, s * 0.1);
      }
      if (tick >= 0) {
        const cook = L.cook_time || 20, frac = Math.min(1, tick / cook);
        ctx.fillStyle = "#222"; ctx.fillRect(x + s * 0.15, y + s * 0.72, s * 0.7, s * 0.12);
        ctx.fillStyle = frac >= 1 ? COLORS.ready : COLORS.progress; ctx.fillRect(x + s * 0.15, y + s * 0.72, s * 0.7 * frac, s * 0.12);
      }
    }
    drawChef(p, i) {
      const [cell, ori, held, on, tom, tick] = p; void on; void tom; void tick;
      const L = this.layout, s = this.cell, ctx = this.ctx;
      const cx = (cell % L.width) * s + s / 2, cy = Math.floor(cell / L.width) * s + 28 + s / 2;
      const [dx, dy] = DIRS[ori];
      ctx.fillStyle = i === this.human ? COLORS.human : COLORS.agent;
      ctx.beginPath(); ctx.arc(cx, cy, s * 0.32, 0, 2 * Math.PI); ctx.fill();
      // The facing: a white "nose" triangle pointing the way the chef looks.
      ctx.fillStyle = "#ffffff"; ctx.beginPath();
      ctx.moveTo(cx + dx * s * 0.34, cy + dy * s * 0.34);
      ctx.lineTo(cx + dx * s * 0.12 - dy * s * 0.13, cy + dy * s * 0.12 - dx * s * 0.13);
      ctx.lineTo(cx + dx * s * 0.12 + dy * s * 0.13, cy + dy * s * 0.12 + dx * s * 0.13);
      ctx.closePath(); ctx.fill();
      if (held) drawObject(ctx, held, cx + dx * s * 0.36, cy + dy * s * 0.36, s * 0.8);
    }
  }

  // One game connection: start, stream frames to the renderer, send key presses.
  class GameClient {
    constructor(token, canvas, handlers) {
      this.token = token; this.renderer = new Renderer(canvas); this.canvas = canvas; this.h = handlers;
      this.active = false; this.keyHandler = (e) => this.onKey(e);
    }
    connect() {
      return new Promise((resolve, reject) => {
        const proto = location.protocol === "https:" ? "wss:" : "ws:";
        this.ws = new WebSocket(proto + "//" + location.host + "/ws?token=" + encodeURIComponent(this.token));
        this.ws.onopen = () => resolve();
        this.ws.onerror = () => reject(new Error("connection failed"));
        this.ws.onmessage = (ev) => this.onMessage(JSON.parse(ev.data));
        this.ws.onclose = () => { const was = this.active; this.active = false; if (this.h.onClose) this.h.onClose(was); };
      });
    }
    start() { this.ws.send(JSON.stringify({ type: "start" })); }
    onMessage(m) {
      if (m.type === "round") {
        this.renderer.setLayout(m.layout, m.human_index); this.human = m.human_index; this.active = true;
        window.addEventListener("keydown", this.keyHandler);
        this.canvas.focus();
        if (this.h.onRound) this.h.onRound(m);
      } else if (m.type === "s") {
        this.renderer.show(m); if (this.h.onFrame) this.h.onFrame(m);
      } else if (m.type === "done") {
        this.active = false; window.removeEventListener("keydown", this.keyHandler);
        if (this.h.onDone) this.h.onDone(m);
      } else if (m.type === "error") {
        if (this.h.onError) this.h.onError(m.message);
      }
    }
    onKey(e) {
      if (!this.active || !(e.key in KEYS)) return;
      e.preventDefault();
      if (this.ws.readyState === WebSocket.OPEN) {
        this.ws.send(JSON.stringify({ type: "key", a: KEYS[e.key], k: e.key, ts: performance.timeOrigin + performance.now() }));
      }
    }
    close() { window.removeEventListener("keydown", this.keyHandler); this.active = false; if (this.ws) { this.ws.onclose = null; this.ws.close(); } }
  }

  window.MeshGame = { GameClient, Renderer, OBJ };
})();

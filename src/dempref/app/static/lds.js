// LDS in the browser: the three subsystems' position and velocity over time, drawn from the
// states the server sends (p1, v1, p2, v2, p3, v3 per step). The options of a question share
// one y scale per subsystem (LDSPlot.scales), so their curves can be compared by eye.
"use strict";

const LDSPlot = (() => {
  const TARGET = 1.0; // every position's target (domains/lds.py)
  const COLORS = { p: "#2f6fdd", v: "#e8772e" };

  // Per subsystem, [low, high] over the states of all `metas`, the target included.
  function scales(metas) {
    return [0, 1, 2].map((k) => {
      let low = TARGET, high = TARGET;
      for (const m of metas) {
        for (const s of m.states) {
          low = Math.min(low, s[2 * k], s[2 * k + 1]);
          high = Math.max(high, s[2 * k], s[2 * k + 1]);
        }
      }
      const margin = 0.08 * (high - low) + 1e-3;
      return [low - margin, high + margin];
    });
  }

  function draw(ctx, meta, i, ranges) {
    const W = ctx.canvas.width, H = ctx.canvas.height;
    const left = 44, right = 10, top = 40, gap = 26;
    const panel = (H - top - gap * 2 - 22) / 3;
    const n = meta.states.length;
    ctx.fillStyle = "#fff";
    ctx.fillRect(0, 0, W, H);
    ctx.font = "13px system-ui, sans-serif";
    ctx.fillStyle = COLORS.p;
    ctx.fillText("— position", left, 15);
    ctx.fillStyle = COLORS.v;
    ctx.fillText("— velocity", left + 90, 15);
    ctx.fillStyle = "#777";
    ctx.fillText("- - target", left + 180, 15);
    const X = (t) => left + (t / (n - 1)) * (W - left - right);
    for (let k = 0; k < 3; k++) {
      const [low, high] = ranges ? ranges[k] : scales([meta])[k];
      const y0 = top + k * (panel + gap);
      const Y = (v) => y0 + panel - ((v - low) / (high - low)) * panel;
      ctx.strokeStyle = "#c9d0dc";
      ctx.lineWidth = 1;
      ctx.strokeRect(left, y0, W - left - right, panel);
      ctx.fillStyle = "#333";
      ctx.fillText(`system ${k + 1}`, left, y0 - 5);
      ctx.fillStyle = "#777";
      ctx.font = "11px system-ui, sans-serif";
      ctx.fillText(high.toFixed(1), 4, y0 + 10);
      ctx.fillText(low.toFixed(1), 4, y0 + panel);
      ctx.font = "13px system-ui, sans-serif";
      ctx.setLineDash([5, 4]);
      ctx.strokeStyle = "#888";
      line(ctx, [[left, Y(TARGET)], [W - right, Y(TARGET)]]);
      ctx.setLineDash([]);
      if (low < 0 && high > 0) {
        ctx.strokeStyle = "#e4e9f2";
        line(ctx, [[left, Y(0)], [W - right, Y(0)]]);
      }
      ctx.lineWidth = 2.5;
      for (const [j, color] of [[2 * k, COLORS.p], [2 * k + 1, COLORS.v]]) {
        ctx.strokeStyle = color;
        line(ctx, meta.states.slice(0, i + 1).map((s, t) => [X(t), Y(s[j])]));
      }
    }
    ctx.fillStyle = "#333";
    ctx.fillText(`step ${i} / ${n - 1}`, W - 90, H - 6);
  }

  function line(ctx, points) {
    if (points.length < 2) return;
    ctx.beginPath();
    points.forEach(([x, y], i) => (i ? ctx.lineTo(x, y) : ctx.moveTo(x, y)));
    ctx.stroke();
  }

  return { scales, draw };
})();

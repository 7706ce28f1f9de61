// Live teleoperation of the simulator domains stepped on the server (Lunar Lander, Fetch):
// key bindings and canvas drawings. The page logic is in app.js (serverTeleop).
"use strict";

const Live = (() => {
  // ----- Lunar Lander: ↑ main engine, ← / → side engines --------------------------------
  const lander = {
    title: "Land the lander the way you like it",
    help: "Fire the main engine with ↑ and the side engines with ← and → (on a touch screen, hold the buttons). The flight lasts at most 3 seconds; it ends early when the lander crashes, comes to rest or flies off the left or right edge. Above the top of the view, an arrow shows where it is.",
    startKeys: ["ArrowUp", "ArrowLeft", "ArrowRight"],
    touch: [["ArrowLeft", "◀ side"], ["ArrowUp", "▲ main engine"], ["ArrowRight", "side ▶"]],
    idle: [-1, 0],
    action(keys) {
      const main = keys.has("ArrowUp") ? 1 : -1; // the main engine is off below 0
      const side = (keys.has("ArrowRight") ? 1 : 0) - (keys.has("ArrowLeft") ? 1 : 0);
      return [main, side];
    },
    draw(ctx, scene, pose, action, t, horizon) {
      const W = ctx.canvas.width, H = ctx.canvas.height;
      const s = Math.min(W / scene.width, H / (scene.height + 1.5)); // room above the start
      const X = (x) => x * s, Y = (y) => H - y * s;
      ctx.fillStyle = "#0b1026";
      ctx.fillRect(0, 0, W, H);
      ctx.fillStyle = "#d9d9d9";
      ctx.beginPath();
      ctx.moveTo(X(0), H);
      for (const [x, y] of scene.terrain) ctx.lineTo(X(x), Y(y));
      ctx.lineTo(X(scene.width), H);
      ctx.closePath();
      ctx.fill();
      const [x1, x2, py] = scene.helipad;
      ctx.strokeStyle = "#f2c12e";
      ctx.lineWidth = 2;
      for (const x of [x1, x2]) {
        ctx.beginPath();
        ctx.moveTo(X(x), Y(py));
        ctx.lineTo(X(x), Y(py + 1.6));
        ctx.stroke();
        ctx.fillStyle = "#f2c12e";
        ctx.fillRect(X(x), Y(py + 1.6), 12, 7);
      }
      if (Y(pose.y) < 0) {
        // Above the view (the episode goes on up there): an arrow at the top edge, and how high.
        const x = Math.max(12, Math.min(W - 12, X(pose.x)));
        ctx.fillStyle = "#8066e6";
        ctx.beginPath();
        ctx.moveTo(x, 4);
        ctx.lineTo(x - 9, 20);
        ctx.lineTo(x + 9, 20);
        ctx.closePath();
        ctx.fill();
        ctx.fillStyle = "#fff";
        ctx.font = "12px sans-serif";
        ctx.fillText(`lander ${(pose.y - H / s).toFixed(1)} above the view`, Math.min(x + 12, W - 170), 17);
        label(ctx, t, horizon, "#fff");
        return;
      }
      ctx.save();
      ctx.translate(X(pose.x), Y(pose.y));
      ctx.rotate(-pose.angle);
      const u = s / 30; // the lander's polygon is in pixels of a 30 px/unit view
      if (action && action[0] > 0) flame(ctx, 0, 10 * u, 0, (12 + 14 * action[0]) * u);
      if (action && action[1] >= 0.5) flame(ctx, -14 * u, 0, -10 * u, 0);
      if (action && action[1] <= -0.5) flame(ctx, 14 * u, 0, 10 * u, 0);
      ctx.fillStyle = "#8066e6";
      ctx.strokeStyle = "#4d4d80";
      ctx.beginPath();
      const body = [[-14, -17], [-17, 0], [-17, 10], [17, 10], [17, 0], [14, -17]];
      body.forEach(([bx, by], i) => (i ? ctx.lineTo(bx * u, by * u) : ctx.moveTo(bx * u, by * u)));
      ctx.closePath();
      ctx.fill();
      ctx.stroke();
      ctx.lineWidth = 3;
      ctx.strokeStyle = "#8066e6";
      for (const [side, contact] of [[-1, pose.legs[0]], [1, pose.legs[1]]]) {
        ctx.strokeStyle = contact ? "#4caf50" : "#8066e6";
        ctx.beginPath();
        ctx.moveTo(side * 10 * u, 8 * u);
        ctx.lineTo(side * 20 * u, 26 * u);
        ctx.stroke();
      }
      ctx.restore();
      label(ctx, t, horizon, "#fff");
    },
  };

  function flame(ctx, x, y, dx, dy) {
    ctx.fillStyle = "#ff8c1a";
    ctx.beginPath();
    ctx.arc(x + dx, y + dy, 5, 0, 2 * Math.PI);
    ctx.arc(x + dx / 2, y + dy / 2, 4, 0, 2 * Math.PI);
    ctx.fill();
  }

  function label(ctx, t, horizon, color) {
    ctx.fillStyle = color;
    ctx.font = "13px sans-serif";
    ctx.fillText(`step ${t} / ${horizon}`, 8, 18);
  }

  // ----- Fetch: arrows move the gripper in x / y, W / S (or PageUp / PageDown) in z ---------
  const fetchArm = {
    title: "Move the gripper the way you like it",
    help: "Move Fetch's gripper: → / ← along x (away from / towards the robot), ↑ / ↓ along y, W / S (or PageUp / PageDown) up and down; on a touch screen, hold the buttons. Top view on the left, side view on the right; the red dot is the goal, the blue box the obstacle. The move lasts 1.5 seconds.",
    startKeys: ["ArrowUp", "ArrowDown", "ArrowLeft", "ArrowRight", "w", "s", "PageUp", "PageDown"],
    touch: [["ArrowLeft", "◀ x"], ["ArrowRight", "x ▶"], ["ArrowUp", "▲ y"], ["ArrowDown", "▼ y"], ["w", "up (W)"], ["s", "down (S)"]],
    idle: [0, 0, 0],
    action(keys) {
      const x = (keys.has("ArrowRight") ? 1 : 0) - (keys.has("ArrowLeft") ? 1 : 0);
      const y = (keys.has("ArrowUp") ? 1 : 0) - (keys.has("ArrowDown") ? 1 : 0);
      const up = keys.has("w") || keys.has("PageUp"), down = keys.has("s") || keys.has("PageDown");
      return [x, y, (up ? 1 : 0) - (down ? 1 : 0)];
    },
    draw(ctx, scene, pose, action, t, horizon, trail) {
      const W = ctx.canvas.width, H = ctx.canvas.height;
      ctx.fillStyle = "#f4f4f0";
      ctx.fillRect(0, 0, W, H);
      const half = W / 2;
      // Top view (x right, y up) on the left; side view (x right, z up) on the right.
      const view = (left, a, b, lo, hi) => {
        const s = Math.min((half - 20) / (hi[0] - lo[0]), (H - 40) / (hi[1] - lo[1]));
        return (p) => [left + 10 + (p[a] - lo[0]) * s, H - 10 - (p[b] - lo[1]) * s, s];
      };
      const top = view(0, 0, 1, [0.9, 0.0], [2.0, 1.5]);
      const side = view(half, 0, 2, [0.9, 0.0], [2.0, 1.1]);
      const box = (P, a, b, c, fill) => {
        const [x0, y0, s] = P([c.pos[0] - c.half[0], c.pos[1] - c.half[1], c.pos[2] - c.half[2]]);
        const w = 2 * c.half[a] * s, hgt = 2 * c.half[b] * s;
        ctx.fillStyle = fill;
        ctx.fillRect(x0, y0 - hgt, w, hgt);
      };
      for (const [P, a, b, name] of [[top, 0, 1, "top view (x, y)"], [side, 0, 2, "side view (x, z)"]]) {
        box(P, a, b, scene.table, "#b08a5a");
        box(P, a, b, scene.obstacle, "rgba(64, 90, 217, 0.55)");
        const [gx, gy] = P(scene.goal);
        ctx.fillStyle = "#e02020";
        ctx.beginPath();
        ctx.arc(gx, gy, 6, 0, 2 * Math.PI);
        ctx.fill();
        if (trail && trail.length > 1) {
          ctx.strokeStyle = "rgba(0, 0, 0, 0.35)";
          ctx.lineWidth = 1.5;
          ctx.beginPath();
          trail.forEach((p, i) => {
            const [px, py] = P(p.grip);
            if (i) ctx.lineTo(px, py);
            else ctx.moveTo(px, py);
          });
          ctx.stroke();
        }
        const [px, py] = P(pose.grip);
        ctx.fillStyle = "#222";
        ctx.beginPath();
        ctx.arc(px, py, 7, 0, 2 * Math.PI);
        ctx.fill();
        ctx.fillStyle = "#333";
        ctx.font = "12px sans-serif";
        ctx.fillText(name, P([0.9, 1.5, 1.1])[0] + 4, 34);
      }
      ctx.strokeStyle = "#ccc";
      ctx.beginPath();
      ctx.moveTo(half, 0);
      ctx.lineTo(half, H);
      ctx.stroke();
      label(ctx, t, horizon, "#333");
    },
  };

  // By the `live` kind a domain's presentation names (dempref.domains.base.LIVE_SIMULATORS).
  return { lander, arm: fetchArm };
})();

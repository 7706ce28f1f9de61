// Driver in the browser: the dynamics and the drawing of src/dempref/domains/driver.py,
// replicated so a person can drive live. The server re-simulates the controls it receives
// with Driver.rollout_controls; only the features computed there count.
"use strict";

const Driver = (() => {
  const DT = 0.1; // s per control step
  const FRICTION = 1.0; // 1/s
  const HORIZON = 50;
  const LANE_WIDTH = 0.17;
  const FENCE_X = 0.34;
  const ROBOT_START = [0.0, -0.3, Math.PI / 2, 0.4];
  const OTHER_START = [0.17, 0.0, Math.PI / 2, 0.41];
  const OTHER_SPEED = 0.41;
  const CAR_LENGTH = 0.12;
  const CAR_WIDTH = 0.07;

  function eulerStep(s, u) {
    const [x, y, th, v] = s;
    const [steer, acc] = u;
    return [
      x + DT * v * Math.cos(th),
      y + DT * v * Math.sin(th),
      th + DT * v * steer,
      v + DT * (acc - FRICTION * v),
    ];
  }

  function otherCarPlan(horizon = HORIZON) {
    const plan = [];
    for (let t = 0; t < horizon; t++) {
      let steer = 0, acc = OTHER_SPEED;
      if (t >= 10 && t < 20) steer = 1.0;
      else if (t >= 20 && t < 30) steer = -1.0;
      if (t >= 30) acc = 1.3 * OTHER_SPEED;
      plan.push([steer, acc]);
    }
    return plan;
  }

  function otherStates() {
    const plan = otherCarPlan();
    const states = [OTHER_START.slice()];
    for (let t = 0; t < HORIZON; t++) states.push(eulerStep(states[t], plan[t]));
    return states;
  }

  function rollout(controls) {
    const states = [ROBOT_START.slice()];
    for (const u of controls) states.push(eulerStep(states[states.length - 1], u));
    return states;
  }

  const CAMERA_MARGIN = 0.1; // road units kept in view beyond the fences and around the robot

  // Where the view looks sideways and how far it zooms out (as driver.camera in Python):
  // the road's centre while the robot is within half the view's half-width of it, then
  // following the robot; the road (fences included) and the robot always stay in view,
  // zooming out when both do not fit. Returns [xCentre, zoom <= 1].
  function camera(x, halfView) {
    const free = 0.5 * halfView;
    const follow = Math.min(Math.max(0, x - free), x + free);
    const low = Math.min(-FENCE_X - CAMERA_MARGIN, x - CAMERA_MARGIN);
    const high = Math.max(FENCE_X + CAMERA_MARGIN, x + CAMERA_MARGIN);
    if (high - low <= 2 * halfView) return [Math.min(Math.max(follow, high - halfView), low + halfView), 1];
    return [(low + high) / 2, (2 * halfView) / (high - low)];
  }

  // Top view, camera following the robot (as Driver.render: 400 px per road unit).
  function draw(ctx, robot, other, t) {
    const W = ctx.canvas.width, H = ctx.canvas.height;
    const base = 400 * (W / 400);
    const [xc, zoom] = camera(robot[0], W / 2 / base);
    const scale = base * zoom;
    const yc = robot[1] + (0.3 * H) / 2 / scale;
    const px = (x, y) => [W / 2 + (x - xc) * scale, H / 2 - (y - yc) * scale];
    ctx.fillStyle = "rgb(86,140,70)";
    ctx.fillRect(0, 0, W, H);
    const half = 1.5 * LANE_WIDTH;
    const [l] = px(-half, 0), [r] = px(half, 0);
    ctx.fillStyle = "rgb(90,90,95)";
    ctx.fillRect(l, 0, r - l, H);
    ctx.strokeStyle = "rgb(235,235,235)";
    ctx.lineWidth = 3;
    for (const xe of [-half, half]) line(ctx, px(xe, yc + H / scale), px(xe, yc - H / scale));
    ctx.lineWidth = 2;
    const dash = 0.1;
    const yTop = yc + H / 2 / scale, yBottom = yc - H / 2 / scale;
    for (let k = Math.floor(yBottom / dash); k <= Math.ceil(yTop / dash); k++) {
      for (const xl of [-LANE_WIDTH / 2, LANE_WIDTH / 2]) {
        line(ctx, px(xl, k * dash), px(xl, k * dash + dash / 2));
      }
    }
    ctx.strokeStyle = "rgb(120,90,60)";
    ctx.lineWidth = 6;
    for (const xf of [-FENCE_X, FENCE_X]) line(ctx, px(xf, yTop), px(xf, yBottom));
    if (other) car(ctx, px, other, "rgb(240,200,40)");
    car(ctx, px, robot, "rgb(210,40,40)");
    ctx.fillStyle = "white";
    ctx.font = "14px sans-serif";
    ctx.fillText(`t = ${(t * DT).toFixed(1)} s`, 8, 18);
  }

  function line(ctx, a, b) {
    ctx.beginPath();
    ctx.moveTo(a[0], a[1]);
    ctx.lineTo(b[0], b[1]);
    ctx.stroke();
  }

  function car(ctx, px, s, body) {
    const [x, y, th] = s;
    const f = [Math.cos(th), Math.sin(th)], left = [-f[1], f[0]];
    const corners = (front, back, hw) =>
      [
        [front, hw], [front, -hw], [back, -hw], [back, hw],
      ].map(([a, b]) => px(x + a * f[0] + b * left[0], y + a * f[1] + b * left[1]));
    poly(ctx, corners(CAR_LENGTH / 2, -CAR_LENGTH / 2, CAR_WIDTH / 2), body, "rgb(20,20,20)");
    poly(ctx, corners(0.3 * CAR_LENGTH, 0.1 * CAR_LENGTH, 0.4 * CAR_WIDTH), "rgb(40,50,70)");
  }

  function poly(ctx, points, fill, stroke) {
    ctx.beginPath();
    points.forEach(([a, b], i) => (i ? ctx.lineTo(a, b) : ctx.moveTo(a, b)));
    ctx.closePath();
    ctx.fillStyle = fill;
    ctx.fill();
    if (stroke) {
      ctx.strokeStyle = stroke;
      ctx.lineWidth = 1;
      ctx.stroke();
    }
  }

  return { DT, HORIZON, eulerStep, otherCarPlan, otherStates, rollout, draw, camera };
})();

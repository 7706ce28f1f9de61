"""What the browser needs to draw a trajectory of a domain it draws itself.

Driver, LDS and Lunar Lander are drawn in the browser from their states (the others
are rendered on the server as strips of frames). :func:`drawn_player` gives the
player's description of one trajectory: its size, frame rate and the states (Driver:
with the other car's), or for Lunar Lander the scene and the poses replayed in the
simulator, as the live teleoperation draws them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

DRAWN_SIZE = {"driver": (280, 350), "lds": (440, 400), "lunar_lander": (440, 330)}
"""Canvas size of the domains the browser draws itself (:mod:`static/app.js`)."""


def drawn_player(name: str, domain: Any, trajectory: Any) -> dict[str, Any]:
    """The drawn player of ``trajectory`` of domain ``name`` (``domain`` its object)."""
    width, height = DRAWN_SIZE[name]
    meta: dict[str, Any] = {
        "kind": "drawn",
        "drawer": name,
        "frame_width": width,
        "frame_height": height,
        "fps": 1.0 / domain.dt,
    }
    states = np.asarray(trajectory.states)
    if name == "lunar_lander":
        meta.update(_lander_replay(domain, trajectory))
    else:
        meta["states"] = states.tolist()
        if name == "driver":
            meta["other_states"] = np.asarray(trajectory.extra["other_states"]).tolist()
    meta["n_frames"] = len(meta.get("poses", meta.get("states")))
    return meta


def _lander_replay(domain: Any, trajectory: Any) -> dict[str, Any]:
    """Scene, poses and actions of a Lunar Lander trajectory, replayed in the simulator
    (the poses the live teleoperation draws), for the browser's drawing."""
    from dempref.app.teleop import _LanderSim

    sim = _LanderSim(domain)
    try:
        scene, poses, actions = sim.scene(), [sim.pose()], []
        for action in np.asarray(trajectory.controls, dtype=np.float64):
            ended = sim.step(action)
            poses.append(sim.pose())
            actions.append([float(a) for a in action])
            if ended:
                break
    finally:
        sim.close()
    return {"scene": scene, "poses": poses, "actions": actions, "horizon": int(domain.horizon)}

"""What the browser needs to draw a trajectory of a domain it draws itself.

A domain whose :class:`~dempref.domains.base.Presentation` names a ``drawer`` is drawn
in the browser from its states (Driver's road, LDS's state plots, Lunar Lander's
scene; the others are rendered on the server as strips of frames).
:func:`drawn_player` gives the player's description of one trajectory: its size, frame
rate and the states (the road: with the other car's), or for the lander the scene and
the poses replayed in the simulator, as the live teleoperation draws them.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def drawn_player(domain: Any, trajectory: Any) -> dict[str, Any]:
    """The drawn player of ``trajectory`` of ``domain``, whose presentation names its
    drawer (:attr:`~dempref.domains.base.Presentation.drawer`)."""
    presentation = type(domain).presentation
    width, height = presentation.drawn_size
    meta: dict[str, Any] = {
        "kind": "drawn",
        "drawer": presentation.drawer,
        "frame_width": width,
        "frame_height": height,
        "fps": 1.0 / domain.dt,
    }
    states = np.asarray(trajectory.states)
    if presentation.drawer == "lander":
        meta.update(_lander_replay(domain, trajectory))
    else:
        meta["states"] = states.tolist()
        if presentation.drawer == "road":  # with the other car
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

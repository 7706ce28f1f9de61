"""LDS with the control layout of the authors' query-comparison code (``features="paper"``)."""

from __future__ import annotations

import numpy as np

from dempref.domains.lds import LDS

N_SCALARS = 15  # parameters: one scalar per step for the first 15 steps
SCALAR_LOW = np.tile([-0.1, -0.2, -0.1], N_SCALARS // 3)  # the bounds cycle with the index
SCALAR_HIGH = -SCALAR_LOW


class PaperLDS(LDS):
    r"""LDS as the authors' code drives it: one scalar per step on all three inputs.

    ## Description
    The dynamics and the features are those of :class:`~dempref.domains.lds.LDS`
    (three double integrators, 25 steps, ``d = 6`` scaled means of ``|v_k|`` and
    ``|p_k - 1|`` over the 25 post-step states, the authors' constants).

    ## Parameters
    15 scalars ``a_0 .. a_14``. Step ``k < 15`` applies ``u = (a_k, a_k, a_k)``:
    the same scalar on all three inputs; steps 15-24 apply ``u = 0``. The bounds
    cycle with the index: ``a_k ∈ [-0.1, 0.1]``, ``[-0.2, 0.2]``, ``[-0.1, 0.1]``
    for ``k mod 3 = 0, 1, 2``. This is what the authors' code computed from its
    15 parameters (their intent was 5 chunks of three independent inputs, which is
    our default LDS). A per-step control of :meth:`rollout_controls` is the 3-D
    input ``u``, each entry in ``[-0.2, 0.2]``.

    ## Version
    * v1: the authors' control layout on our LDS (their states were float32; ours are
      float64, a difference of order 1e-7 in the features).
    """

    feature_map = "paper"
    n_chunks = N_SCALARS
    control_low = np.array([-0.2, -0.2, -0.2])
    control_high = np.array([0.2, 0.2, 0.2])

    @property
    def n_params(self) -> int:
        """15 scalars."""
        return N_SCALARS

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(low, high)`` of the 15 scalars: ±0.1, ±0.2, ±0.1, repeated."""
        return SCALAR_LOW.copy(), SCALAR_HIGH.copy()

    def split_params(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(n, 15)`` scalars -> no initial values ``(n, 0)`` and per-step inputs
        ``(n, 25, 3)``: row ``k < 15`` is ``a_k`` on all three inputs, the rest 0."""
        controls = np.zeros((len(params), self.horizon, 3))
        controls[:, :N_SCALARS, :] = params[:, :N_SCALARS, None]
        return np.zeros((len(params), 0)), controls

"""Static checks of a swing problem: the currents that hold the legs still at the footholds."""

from __future__ import annotations

import numpy as np


def swing_holding_currents(ocp) -> dict[str, np.ndarray]:  # noqa: ANN001 - LegSwingOCP
    """Currents (A) that hold the swinging legs at rest at the start and target footholds."""
    st = ocp.setup
    q0 = np.concatenate([lm.q_start for lm in st.legs])[:, None]
    qf = np.concatenate([lm.q_target for lm in st.legs])[:, None]
    z = np.zeros_like(q0)
    return {
        "start footholds": ocp.currents_for(q0, z, z)[:, 0],
        "target footholds": ocp.currents_for(qf, z, z)[:, 0],
    }

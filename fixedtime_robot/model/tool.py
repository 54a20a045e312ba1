"""The tool frame of an arm: the end of its kinematic chain."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

__all__ = ["tool_frame"]


def tool_frame(model: pin.Model) -> int:
    """The tool frame: the deepest BODY or OP frame carried by the last joint.

    That is the end of the kinematic chain (Panda's ``panda_hand_tcp``, UR5's ``tool0``, the
    paper's arm's ``tool``), not the last link's centre of mass. Ties go to the frame farthest
    from the joint, then to the later one.

    Args:
        model: the Pinocchio model.

    Returns:
        The frame index.
    """
    last = model.njoints - 1

    def depth(i: int) -> int:
        d, seen = 0, {i}
        while model.frames[i].parentFrame not in seen:
            i = model.frames[i].parentFrame
            seen.add(i)
            d += 1
        return d

    kinds = (pin.FrameType.BODY, pin.FrameType.OP_FRAME)
    best = [(depth(i), float(np.linalg.norm(f.placement.translation)), i)
            for i, f in enumerate(model.frames) if f.parentJoint == last and f.type in kinds]
    if not best:  # a joint without bodies: its own frame
        return next(i for i, f in enumerate(model.frames) if f.parentJoint == last)
    return max(best)[2]

"""Arm inverse kinematics by damped least squares on `mj_jacSite`, on a scratch copy of the simulation state."""

from __future__ import annotations

import mujoco
import numpy as np


def rotation_error(current: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(3,) world-frame axis-angle vector that rotates `current` (3, 3) onto `target` (3, 3)."""
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, (target @ current.T).ravel())
    vel = np.empty(3)
    mujoco.mju_quat2Vel(vel, quat, 1.0)
    return vel


class ArmIK:
    """Solve for the 6 arm joints that put a site at a pose; the live simulation is never touched.

    Args:
        model: the compiled MuJoCo model.
        site: name of the site to place.
        qpos_addr, dof_addr: (6,) qpos and dof addresses of the arm joints.
        joint_range: (6, 2) joint limits (rad).
    """

    def __init__(self, model: mujoco.MjModel, site: str, qpos_addr, dof_addr, joint_range: np.ndarray):
        self.model = model
        self.data = mujoco.MjData(model)
        self.site = model.site(site).id
        self.qpos_addr = np.asarray(qpos_addr)
        self.dof_addr = np.asarray(dof_addr)
        self.low, self.high = np.asarray(joint_range, dtype=np.float64).T
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))

    def solve(
        self,
        qpos: np.ndarray,
        position: np.ndarray,
        rotation: np.ndarray,
        q_start: np.ndarray | None = None,
        iterations: int = 200,
        damping: float = 0.05,
        tol: float = 1e-4,
    ) -> tuple[np.ndarray, float]:
        """Return ((6,) arm joints, final pose error) for a full `qpos` (base pose and all) and a site pose.

        `position` (3,) and `rotation` (3, 3) are in the world frame; the search starts at
        `q_start` (default: the arm joints in `qpos`) and stays within the joint limits.
        """
        d = self.data
        d.qpos[:] = qpos
        q = np.array(qpos[self.qpos_addr] if q_start is None else q_start, dtype=np.float64)
        err_norm = np.inf
        for _ in range(iterations):
            d.qpos[self.qpos_addr] = q
            mujoco.mj_kinematics(self.model, d)
            mujoco.mj_comPos(self.model, d)
            err = np.concatenate(
                [position - d.site_xpos[self.site], rotation_error(d.site_xmat[self.site].reshape(3, 3), rotation)]
            )
            err_norm = float(np.linalg.norm(err))
            if err_norm < tol:
                break
            mujoco.mj_jacSite(self.model, d, self._jacp, self._jacr, self.site)
            jac = np.vstack([self._jacp, self._jacr])[:, self.dof_addr]
            step = jac.T @ np.linalg.solve(jac @ jac.T + damping**2 * np.eye(6), err)
            q = np.clip(q + np.clip(step, -0.3, 0.3), self.low, self.high)
        return q, err_norm

"""One local-control step for n_c = 9 (FK, J, ∂J/∂ψ, J†, ∇V, u), three ways side by side.

* ``plain numpy + FD``: 4×4 matrix FK, ``np.cross``, ``np.linalg.pinv`` and a
  central finite-difference ∇V (the first script one would write);
* ``pinocchio``: the same step on a Pinocchio chain model (forward kinematics,
  joint Jacobians, kinematic Hessians), needs ``pip install -e .[benchmark]``;
* ``snakeshape``: :meth:`LocalController.step` (scalar FK, O(n_c) ∇V2 without
  forming ∂J/∂ψ, eigen-decomposed damped J†), with its numpy backend and its
  compiled numba backend (``pip install -e .[fast]``).

All three use a = (1.5, 1e-3, 2.0) so the V2 term (and so ∂J/∂ψ) is exercised, and
the script checks they compute the same u before timing.
Run: ``python benchmarks/bench_local_control.py``.
"""

from __future__ import annotations

import numpy as np
from _timing import per_call_us, report

from snakeshape.control.evaluation import EvaluationWeights
from snakeshape.control.local_control import LocalController, LocalSettings
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.kinematics.robot import preset_robot
from snakeshape.kinematics.so3 import log_so3

robot = preset_robot("t2-snake-3.1")
part = DeformingPart(robot, 3, 7)
W = EvaluationWeights(1.5, 1e-3, 2.0, 0.5)
settings = LocalSettings(weights=W, sigma_eps=1e-6)
q0 = np.zeros(9)
q0[[1, 2, 4, 5, 6]] = [0.05, 0.25, -0.5, -0.05, 0.25]
ctl = LocalController(part, settings, q0, backend="numpy")
rng = np.random.default_rng(0)
q = q0 + 0.05 * rng.standard_normal(9)
t = 2.0
l = robot.link_length
K = 10.0
target = np.array(settings.target_point)
m = part.middle_index
tgt = ctl.trajectory.at(t)


def snakeshape_step():
    return ctl.step(q, t).u


def make_numba_step():
    fast = LocalController(part, settings, q0, backend="numba")
    fast.step(q, t)  # compile (or load the cache)

    def step():
        return fast.step(q, t).u

    return step


# ----------------------------------------------------------------- plain numpy
def _rot(axis, a):
    c, s = np.cos(a), np.sin(a)
    if axis == "z":
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])  # Ry(-a)


def plain_kin(qq):
    T = np.eye(4)
    rs, axes = [], []
    for k, a in enumerate(qq):
        rs.append(T[:3, 3].copy())
        pitch = k % 2 == 0
        axes.append(-T[:3, 1].copy() if pitch else T[:3, 2].copy())
        M = np.eye(4)
        M[:3, :3] = _rot("y" if pitch else "z", a)
        T = T @ M
        L = np.eye(4)
        L[0, 3] = l
        if k < len(qq) - 1:
            T = T @ L
    p = rs[-1]
    J = np.vstack([np.array([np.cross(ax, p - r) for ax, r in zip(axes, rs, strict=True)]).T,
                   np.array(axes).T])  # fmt: skip
    return rs, J, T[:3, :3]


def plain_V(qq):
    rs, J, _ = plain_kin(qq)
    ex = np.maximum(np.abs(qq) - W.psi_th, 0)
    return (
        W.a1 * np.sum(ex**3) / len(qq)
        + W.a2 / np.linalg.det(J @ J.T)
        + W.a3 * np.sum((rs[m] - target) ** 2)
    )


def plain_step():
    rs, J, R = plain_kin(q)
    e = np.r_[tgt.p - rs[-1], log_so3(tgt.R @ R.T)]
    Re = tgt.R @ R.T
    nu = np.r_[tgt.v, Re.T @ tgt.omega] + K * e
    Jp = np.linalg.pinv(J)
    h = 1e-6
    eta = np.array([(plain_V(q + h * np.eye(9)[k]) - plain_V(q - h * np.eye(9)[k])) / (2 * h)
                    for k in range(9)])  # fmt: skip
    return Jp @ nu + settings.k_v * (np.eye(9) - Jp @ J) @ eta


# ------------------------------------------------------------------- pinocchio
def make_pinocchio_step():
    import pinocchio as pin

    model = pin.Model()
    parent = 0
    sign = np.empty(9)
    for k in range(9):
        pitch = k % 2 == 0
        jm = pin.JointModelRY() if pitch else pin.JointModelRZ()
        place = pin.SE3(np.eye(3), np.array([l if k else 0.0, 0.0, 0.0]))
        parent = model.addJoint(parent, jm, place, f"j{k}")
        sign[k] = -1.0 if pitch else 1.0  # Ry(-ψ): q = -ψ on pitch joints
    data = model.createData()
    end_id, mid_id = 9, m + 1
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def step():
        qq = sign * q
        pin.computeJointJacobians(model, data, qq)
        pin.computeJointKinematicHessians(model, data)
        J = pin.getJointJacobian(model, data, end_id, lwa) * sign
        Jm = pin.getJointJacobian(model, data, mid_id, lwa)[:3] * sign
        Hs = pin.getJointKinematicHessian(model, data, end_id, lwa)
        # column-major memory under a C-order shape
        dJ = np.asarray(Hs).reshape(9, 9, 6)  # [k, i, a] = ∂J[a, i]/∂q_k
        dJ = dJ * sign[None, :, None] * sign[:, None, None]
        p = data.oMi[end_id].translation
        R = data.oMi[end_id].rotation
        pm = data.oMi[mid_id].translation
        A = J @ J.T
        G = np.linalg.solve(A, J)
        V2 = 1.0 / np.linalg.det(A)
        ex = np.maximum(np.abs(q) - W.psi_th, 0)
        g1 = 3 / 9 * ex**2 * np.sign(q)
        g2 = -2 * V2 * np.einsum("ai,kia->k", G, dJ)
        g3 = 2 * Jm.T @ (pm - target)
        eta = W.a1 * g1 + W.a2 * g2 + W.a3 * g3
        Re = tgt.R @ R.T
        e = np.r_[tgt.p - p, log_so3(Re)]
        nu = np.r_[tgt.v, Re.T @ tgt.omega] + K * e
        return G.T @ nu + settings.k_v * (eta - G.T @ (J @ eta))

    return step


if __name__ == "__main__":
    fns = {"plain numpy + FD gradients": plain_step}
    try:
        fns["pinocchio"] = make_pinocchio_step()
    except ImportError:
        print("(pinocchio not installed: pip install -e .[benchmark] to compare against it)")
    fns["snakeshape (numpy backend)"] = snakeshape_step
    try:
        fns["snakeshape (numba backend)"] = make_numba_step()
    except Exception as exc:
        print(f"(numba backend unavailable: {exc}; pip install -e .[fast])")
    s = ctl.step(q, t)
    ref = s.u_ctrl + s.u_evl  # before the servo speed limit, which the others lack
    for name, f in fns.items():
        if name.startswith("snakeshape"):
            continue
        err = np.max(np.abs(f() - ref))
        assert err < 1e-5, f"{name} disagrees with snakeshape: {err}"
    res = per_call_us(fns, number=100)
    report("local-control step, n_c = 9 (FK, J, dJ/dpsi, J+, grad V, u)", res,
           "pinocchio" if "pinocchio" in res else "plain numpy + FD gradients")  # fmt: skip

import json
from pathlib import Path

import numpy as np
import pytest

from snakeshape.autonomy.preview import preview
from snakeshape.cli import main
from snakeshape.config.specs import load_preview_spec
from snakeshape.control.local_control import LocalSettings
from snakeshape.kinematics.deforming import DeformingPart

SPEC = Path(__file__).resolve().parents[2] / "examples" / "preview" / "paper-4-1.toml"

# docs/method.md §7 reference kinematic run, with the tolerance it asks for
REFERENCE = {
    "max_position_error_m": 6.5e-5,
    "max_orientation_error_rad": 2.7e-5,
    "d_c_initial_m": 0.231,
    "d_c_at_T_m": 0.028,
    "middle_height_initial_m": 0.045,
    "middle_height_final_m": 0.22,
    "max_joint_ratio": 0.51,
}


def test_reference_run_matches_method():
    spec = load_preview_spec(SPEC)
    m = preview(
        spec.robot, spec.initial_joint_angles, spec.part, spec.settings, spec.duration, spec.period
    ).metrics()
    for key, ref in REFERENCE.items():
        assert m[key] == pytest.approx(ref, rel=0.04), key
    assert m["v2_min"] > 5e2 and m["v2_max"] < 6.5e3
    assert m["ok"]


def test_preview_cli(tmp_path):
    assert main(["preview", str(SPEC), "--out", str(tmp_path)]) == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    keys = ["max_position_error_m", "max_orientation_error_rad", "d_c_initial_m", "d_c_at_T_m",
            "v2_min", "v2_max", "max_joint_ratio", "max_joint_speed_rad_s", "flags"]  # fmt: skip
    for key in keys:
        assert key in m
    for fig in ("fig9b_error.png", "fig9c_v2_dc.png", "joint_angles.png", "body_3d.png"):
        assert (tmp_path / fig).stat().st_size > 10_000


def test_preview_flags_bad_settings(robot):
    part = DeformingPart(robot, 3, 7)
    below = preview(robot, np.zeros(17), part, LocalSettings(target_point=(0.25, 0, -0.2)))
    assert below.flags["target_below_base"]
    assert below.metrics()["singular_start"]  # a straight start is singular, and damped
    assert np.all(np.abs(below.psi) <= robot.joint_limits + 1e-12)
    far = preview(robot, np.zeros(17), part, LocalSettings(target_point=(0.2, 0.0, 1.5), k_v=-40))
    assert far.flags["excessive_input"] or far.flags["joint_limit"]
    assert np.all(np.abs(far.psi) <= robot.joint_limits + 1e-12)
    assert np.all(np.isfinite(far.psi))


@pytest.mark.parametrize(
    "patch, needle",
    [
        ("[deforming]\nfront_wheel = 3\nrear_wheel = 4\n", "at least 6 joints"),
        ("[deforming]\nfront_wheel = 3\nrear_wheel = 10\n", "tail wheel"),
        ("[deforming]\nfront_wheel = 3\n", "rear_wheel"),
        ("[deforming]\nfront_wheel = 3\nrear_wheel = 7\n[local]\nk_v = 4.0\n", "k_v"),
        ("[deforming]\nfront_wheel = 3\nrear_wheel = 7\n[initial_joint_angles]\n8 = 3.0\n",
         "outside its limit"),
        ("[deforming]\nfront_wheel = 3\nrear_wheel = 7\n[local]\ntarget_point = [1, 2]\n",
         "target_point"),
    ],
)  # fmt: skip
def test_bad_preview_specs(tmp_path, capsys, patch, needle):
    p = tmp_path / "bad.toml"
    p.write_text('robot = "t2-snake-3.1"\n' + patch)
    assert main(["preview", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1


# ---------------------------------------------------------- independent Euler reference
def _hat(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _expm3(w):
    """Rodrigues' formula."""
    th = np.linalg.norm(w)
    if th < 1e-12:
        return np.eye(3) + _hat(w)
    K = _hat(w / th)
    return np.eye(3) + np.sin(th) * K + (1.0 - np.cos(th)) * K @ K


def _logm3(R):
    th = np.arccos(np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0))
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return 0.5 * v if th < 1e-9 else th / (2.0 * np.sin(th)) * v


def _joint_rotation(k, a):
    """Ry(-ψ) on pitch joints (even k, the part starts on one), Rz(ψ) on yaw joints."""
    c, s = np.cos(a), np.sin(a)
    M = [[c, 0, -s], [0, 1, 0], [s, 0, c]] if k % 2 == 0 else [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    return np.array(M)


def _chain(q, l):
    """Joint points, axes and frames of the part by 4×4 transforms (Eq. 6), in Σ_base."""
    H = np.eye(4)
    L = np.eye(4)
    L[0, 3] = l
    pts, axes, frames = [], [], []
    for k, a in enumerate(q):
        pts.append(H[:3, 3].copy())
        axes.append(-H[:3, 1].copy() if k % 2 == 0 else H[:3, 2].copy())
        M = np.eye(4)
        M[:3, :3] = _joint_rotation(k, a)
        H = H @ M
        frames.append(H[:3, :3].copy())
        H = H @ L
    return np.array(pts), np.array(axes), np.array(frames)


def _euler_reference(part, settings, q0, steps, dt):
    """Eq. 7-9 and 12-16 integrated by Euler with t_k = k·dt, ideal servos, no damping."""
    w, l, n, m = settings.weights, part.robot.link_length, part.n_c, part.middle_index
    q = np.array(q0, dtype=float)
    pts, _, frames = _chain(q, l)
    p0, p_mid, p_end = pts[-1], pts[-2], pts[-3]
    R0, R_end = frames[-1], frames[-3]  # Σ_end and the frame two joints ahead
    phi = _logm3(R0.T @ R_end)
    T, target = settings.T, np.array(settings.target_point)
    qs, errs = [q.copy()], []
    for k in range(steps):
        t = k * dt
        tau = 2.0 * t / T
        if tau < 1.0:
            pd, vd = p0 + (p_mid - p0) * tau, 2.0 * (p_mid - p0) / T
        elif tau < 2.0:
            pd, vd = p_mid + (p_end - p_mid) * (tau - 1.0), 2.0 * (p_end - p_mid) / T
        else:
            pd, vd = p_end, np.zeros(3)
        Rd = R0 @ _expm3(min(t / T, 1.0) * phi)
        wd = R0 @ phi / T if t < T else np.zeros(3)
        pts, axes, frames = _chain(q, l)
        p, R = pts[-1], frames[-1]
        J = np.vstack([np.cross(axes, p - pts).T, axes.T])
        assert np.linalg.svd(J, compute_uv=False)[-1] > settings.sigma_eps  # undamped J†
        Re = Rd @ R.T
        e = np.r_[pd - p, _logm3(Re)]
        nu = np.r_[vd, Re.T @ wd] + settings.K * e
        ex = np.maximum(np.abs(q) - w.psi_th, 0.0)
        Jm = np.cross(axes[:m], pts[m] - pts[:m])  # (m, 3): rows ∂r_m/∂ψ_k
        eta = w.a1 * 3.0 / n * ex**2 * np.sign(q)
        eta[:m] += w.a3 * 2.0 * Jm @ (pts[m] - target)
        Jp = np.linalg.pinv(J)
        u = Jp @ nu + settings.k_v * (np.eye(n) - Jp @ J) @ eta
        peak = np.max(np.abs(u))
        if peak > part.robot.joint_speed_limit:
            u *= part.robot.joint_speed_limit / peak
        errs.append(e)
        q = q + dt * u
        qs.append(q.copy())
    return np.array(qs), np.array(errs)


@pytest.mark.parametrize("T", [2.5, 5.0, 7.5, 10.0, 15.0])
def test_preview_matches_independent_euler(T):
    """The preview is Euler on Eq. 7-9 for any T (breakpoints at T/2 and T hit exactly)."""
    spec = load_preview_spec(SPEC)
    assert spec.settings.weights.a2 == 0.0
    settings = LocalSettings(**{**spec.settings.__dict__, "T": T})
    dt, steps = spec.period, int(round((T + 2.5) / spec.period))
    res = preview(spec.robot, spec.initial_joint_angles, spec.part, settings, steps * dt, dt)
    sl = spec.part.joint_slice
    qs, errs = _euler_reference(spec.part, settings, spec.initial_joint_angles[sl], steps, dt)
    np.testing.assert_allclose(res.psi[:, sl], qs, atol=1e-9)
    np.testing.assert_allclose(res.error, errs, atol=1e-9)
    ref = np.max(np.linalg.norm(errs[:, :3], axis=1))
    assert res.metrics()["max_position_error_m"] == pytest.approx(ref, rel=1e-6)


def test_support_flag_on_a_plan_that_tips(robot):
    """A straight body balanced on wheel pairs 4-6 only (front and rear in the air): the
    arch of wheels 3-7 lifts exactly those wheels, nothing holds the centre of mass any
    more: ``com_outside_support``. On all its wheels the same arch is stable."""
    from snakeshape.autonomy.preview import SupportCheck, support_margins

    n = robot.n_wheels
    part = DeformingPart(robot, 3, 7)
    ls = LocalSettings(target_point=(0.25, 0.0, 0.25))
    balanced = np.zeros((n + 1, 2), bool)
    balanced[4:7] = True
    links = np.zeros(2 * n, bool)
    chk = SupportCheck(balanced, links)
    tips = preview(robot, np.zeros(17), part, ls, support=chk)
    assert tips.flags["com_outside_support"]
    assert not tips.metrics()["ok"]
    m = support_margins(robot, part, tips.psi, chk, 0.05)
    assert np.all(m == -np.inf)  # no contact left under the arch
    # the arch stands on its end wheels 3 and 7 where they can reach the ground
    reach = np.zeros((n + 1, 2), bool)
    reach[[3, 7]] = True
    stands = preview(
        robot, np.zeros(17), part, ls, support=SupportCheck(balanced, links, end_reach=reach)
    )
    assert not stands.flags["com_outside_support"]
    on_all = SupportCheck(np.ones((n + 1, 2), bool), links)
    ok = preview(robot, np.zeros(17), part, ls, support=on_all)
    assert not ok.flags["com_outside_support"]
    assert np.min(support_margins(robot, part, ok.psi, on_all, 0.05)) > 0.03
    # front half only: after the arch the rear half (wheels 7-9 not touching) overhangs
    front = np.zeros((n + 1, 2), bool)
    front[:5] = True
    m = support_margins(robot, part, ok.psi, SupportCheck(front, links), 0.05)
    assert np.max(m) < 0.0  # the centre of mass (mid-body) is behind wheel pair 3
    assert "com_outside_support" not in preview(robot, np.zeros(17), part, ls).flags

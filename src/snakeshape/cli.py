"""Command-line interface: ``snakeshape curve|preview|run|export-model``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .errors import SimulationError, SnakeshapeError


def _cmd_curve(args: argparse.Namespace) -> int:
    from .fit import fit_error
    from .io import prepare_out, write_json
    from .plots import curve_figure
    from .shape_shift import joint_angles, saturate, wheel_speed_factors
    from .specs import load_curve_spec

    spec = load_curve_spec(args.spec)
    out = prepare_out(args.out)
    robot = spec.robot
    raw = joint_angles(spec.curve, robot, spec.s_head)
    psi, over = saturate(robot, raw)
    fe = fit_error(robot, psi, spec.curve, spec.s_head)
    factors = wheel_speed_factors(spec.curve, robot, spec.s_head)
    metrics = {
        "spec": str(args.spec),
        "robot": robot.to_dict(),
        "s_head_m": spec.s_head,
        "joint_angles_rad": psi,
        "joint_angles_requested_rad": raw,
        "joint_limits_rad": robot.joint_limits,
        "wheel_speed_ratio": [{"left": f[0], "right": f[1]} for f in factors],
        "fit_error_max_m": fe.max_m,
        "fit_error_mean_m": fe.mean_m,
        "limit_violations": int(over.sum()),
        "limit_violation_joints": (np.flatnonzero(over) + 1).tolist(),
        "max_kappa_y_per_m": robot.max_yaw_curvature,
        "max_kappa_p_per_m": robot.max_pitch_curvature,
    }
    write_json(out / "metrics.json", metrics)
    curve_figure(
        out / "curve.png", robot, fe.curve_points, fe.body_points, psi, Path(args.spec).name
    )
    print(
        f"fit error max {fe.max_m * 1e3:.2f} mm, mean {fe.mean_m * 1e3:.2f} mm, "
        f"{int(over.sum())} joint(s) saturated -> {out}/metrics.json, {out}/curve.png"
    )
    return 0


def _cmd_preview(args: argparse.Namespace) -> int:
    from .io import prepare_out, write_json
    from .plots import body_before_after_figure, error_figure, joint_limits_figure, v2_dc_figure
    from .preview import preview
    from .robot import forward_kinematics
    from .specs import load_preview_spec

    spec = load_preview_spec(args.spec)
    out = prepare_out(args.out)
    res = preview(
        spec.robot, spec.initial_joint_angles, spec.part, spec.settings, spec.duration, spec.period
    )
    m = res.metrics()
    m["spec"] = str(args.spec)
    m["deforming_wheels"] = [spec.part.front_wheel, spec.part.rear_wheel]
    m["deforming_joints"] = [spec.part.first_joint, spec.part.last_joint]
    m["final_joint_angles_rad"] = res.psi[-1]
    write_json(out / "metrics.json", m)
    t = np.r_[res.t, res.t[-1] + spec.period]
    error_figure(out / "fig9b_error.png", res.t, res.error, "control-point error $e_w$")
    v2_dc_figure(out / "fig9c_v2_dc.png", res.t, res.V2, res.d_c)
    joint_limits_figure(
        out / "joint_angles.png", spec.robot, t, res.psi,
        range(spec.part.first_joint, spec.part.last_joint + 1),
    )  # fmt: skip
    before = forward_kinematics(spec.robot, res.psi[0]).points
    after = forward_kinematics(spec.robot, res.psi[-1]).points
    body_before_after_figure(out / "body_3d.png", before, after)
    flags = [k for k, v in m["flags"].items() if v]
    print(
        f"max |e_p| {m['max_position_error_m']:.2e} m, d_c {m['d_c_initial_m']:.3f} -> "
        f"{m['d_c_at_T_m']:.3f} m at T, joint ratio {m['max_joint_ratio']:.2f}, "
        f"flags: {', '.join(flags) or 'none'} -> {out}/metrics.json"
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="snakeshape",
        description="Shape-based control of articulated wheeled snake robots.",
    )
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("curve", help="fit the body to a curve spec and report angles, wheels, fit")
    c.add_argument("spec", help="curve spec TOML (see README)")
    c.add_argument("--out", required=True, help="output folder")
    c.set_defaults(func=_cmd_curve)
    pv = sub.add_parser("preview", help="kinematic preview of local body shape control")
    pv.add_argument("spec", help="preview spec TOML (see README)")
    pv.add_argument("--out", required=True, help="output folder")
    pv.set_defaults(func=_cmd_preview)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (SnakeshapeError, SimulationError) as exc:
        print(f"snakeshape {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"snakeshape {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())

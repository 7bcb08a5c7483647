"""Does the body move while its belly carries it? True against believed travel by the
estimated belly share (tuning seeds only).

Runs a field family (automatic planning, onboard knowledge) on tuning seeds 0..N-1
and cuts each run's driving (shape shift, head commanded forward) into 1 s windows.
Per window: the true head travel (twin ground truth, for evaluation only), the
believed travel (the pose estimate), and the medians of what the servo-based stuck
rule reads from the load estimate: the belly share, the wheels' traction ratio and
the statics' residual. Printed per belly-share bin: seconds driven, true over believed
travel, and the share of windows in which the body truly moved less than a quarter
of what the robot believed ("spin"); then how the traction ratio and residual of
spin windows compare with the others at a share of at least 0.6.

Run: ``python docs/results/share_travel.py [--family belly-random] [--belly-sensors off]
[--seeds 30] [--workers 2]`` (30 seeds of belly-random: about 5 min on two cores).
"""

from __future__ import annotations

import math

import numpy as np
from _runs import Recorder, field_arguments, field_jobs, pooled, seeded_field

WINDOW_S = 1.0
SPIN = 0.25  # a window is "spin" when the true travel is below this fraction of the believed
BINS = (0.0, 0.2, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.01)


class _Windows(Recorder):
    """Observer: per period the believed head x, the loads' statistics, driving or not."""

    def record(self, k: int, reading, cmd, head, driver) -> None:  # type: ignore[no-untyped-def]
        b = getattr(driver, "belief", None)
        if b is None:
            return
        L = b.loads
        share = tr = res = math.nan
        if L is not None:
            share, tr, res = L.belly_share, float(L.traction_ratio), float(L.residual)
        drive = float(str(getattr(driver, "state", "")) == "drive")
        self.rows[k] = (float(b.pose.position[0]), share, tr, res, drive,
                        float(driver.travel.commanded))  # fmt: skip


def run(job: tuple[str, bool, int]) -> list[tuple[float, ...]]:
    from snakeshape.experiments.runner import run_scenario

    family, belly, seed = job
    sc = seeded_field(family, seed, belly)
    obs = _Windows()
    r = run_scenario(sc, None, video=False, method="auto", knowledge="onboard",
                     extra_observers=(obs,))  # fmt: skip
    hx = np.asarray(r.log.column("head_x"))
    ks = sorted(obs.rows)
    n = min(len(hx), len(ks))
    rows = np.array([obs.rows[k] for k in ks[-n:]])
    hx = hx[-n:]
    step = max(1, int(round(WINDOW_S / sc.period)))
    out = []
    for i in range(0, n - step, step):
        seg = rows[i : i + step + 1]
        if not np.all(seg[:, 4] > 0) or seg[-1, 5] - seg[0, 5] < 1e-3:
            continue  # not driving forward throughout
        out.append((float(hx[i + step] - hx[i]), float(seg[-1, 0] - seg[0, 0]),
                    *(float(np.nanmedian(seg[:, c])) for c in (1, 2, 3))))  # fmt: skip
    return out


def main() -> None:
    a = field_arguments(__doc__, seeds=30).parse_args()
    jobs = field_jobs(a)
    w = np.array([x for r in pooled(run, jobs, a.workers) for x in r])
    if not len(w):
        print("no driving windows")
        return
    true, bel, share, tr, res = w.T
    spin = true < SPIN * np.maximum(bel, 1e-9)
    print(f"{a.family} (belly sensors {a.belly_sensors}), tuning seeds 0-{a.seeds - 1}, "
          f"automatic planning, {len(w)} windows of {WINDOW_S:g} s driving:")  # fmt: skip
    print("belly share   seconds   true/believed   spin windows")
    for lo, hi in zip(BINS[:-1], BINS[1:], strict=True):
        m = (share >= lo) & (share < hi)
        if m.any():
            ratio = true[m].sum() / max(bel[m].sum(), 1e-9)
            print(f"{lo:.1f}-{min(hi, 1.0):.1f}       {m.sum():5d}     {ratio:5.2f}"
                  f"           {spin[m].mean():4.0%}")  # fmt: skip
    hi_share = share >= 0.6
    for name, v in (("traction ratio", tr), ("residual", res)):
        s, o = v[hi_share & spin], v[hi_share & ~spin]
        if len(s) and len(o):
            print(
                f"share ≥ 0.6, {name}: spin median {np.nanmedian(s):.2f} "
                f"(n = {len(s)}), moving median {np.nanmedian(o):.2f} (n = {len(o)})"
            )


if __name__ == "__main__":
    main()

"""``snakeshape console``: the operator console in the browser (and ``--replay DIR``)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from snakeshape.errors import SnakeshapeError
from snakeshape.signals import terminate_as_interrupt


def _viser() -> None:
    try:
        import viser  # noqa: F401
    except ImportError:
        msg = "the console needs viser: pip install 'snakeshape[console]'"
        raise SnakeshapeError(msg) from None


def _serve(app: object, what: str) -> int:
    print(f"snakeshape console: {what} at {app.url}  (Ctrl-C to stop)", flush=True)  # type: ignore[attr-defined]
    try:
        with terminate_as_interrupt():  # SIGTERM ends the session like Ctrl-C (metrics kept)
            while True:
                time.sleep(0.5)
                session = getattr(app, "session", None)
                if session is not None and session.done.is_set():
                    break
    except KeyboardInterrupt:
        pass
    return 0


def _cmd_console(args: argparse.Namespace) -> int:
    from snakeshape.console.driver import check_speed
    from snakeshape.remote.serve import LOOPBACK, check_host

    host = check_host(args.host, args.allow_remote)
    if not 0 <= args.port <= 65535:
        raise SnakeshapeError(f"--port must be in [0, 65535], got {args.port}")
    if host not in LOOPBACK:
        print(f"snakeshape console: listening on {host}: only a page opened with the access "
              "token below can watch or drive (keep the URL secret)", file=sys.stderr)  # fmt: skip
    if args.serial_port is not None and args.hardware is None:
        raise SnakeshapeError("--serial-port needs --hardware HW.toml")
    _viser()
    if args.replay is not None:
        from snakeshape.console.replay import ReplayApp

        rapp = ReplayApp(Path(args.replay), host, args.port, args.scenario)
        try:
            return _serve(rapp, f"replay of {args.replay}")
        finally:
            rapp.close()
    from snakeshape.console.app import ConsoleApp
    from snakeshape.console.session import ConsoleSession
    from snakeshape.experiments.scenario import load_scenario
    from snakeshape.io import prepare_out

    speed = check_speed(args.speed, "--speed")
    if args.knowledge is not None:
        from snakeshape.drivers.settings import check_knowledge

        check_knowledge(args.knowledge)
    scenario = load_scenario(args.scenario or "stuck-initial")
    if args.seed is not None:
        from snakeshape.experiments.seeding import field_scenario

        if args.seed < 0:
            raise SnakeshapeError(f"--seed must be an integer ≥ 0, got {args.seed}")
        if scenario.autonomy is None:
            raise SnakeshapeError(f"--seed applies to field scenarios, not {scenario.name}")
        scenario = field_scenario(scenario, args.seed)
    hw = None
    if args.hardware is not None:
        if args.replay is not None:
            raise SnakeshapeError("--hardware drives a robot; --replay only shows a log")
        from snakeshape.hardware.config import load_hardware

        hw = load_hardware(args.hardware)  # every check before anything moves
    out_arg = args.out or Path("console-runs") / f"{scenario.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    out = prepare_out(out_arg)
    session = ConsoleSession(scenario, out, speed, args.time_limit, report=not args.no_report,
                             knowledge=args.knowledge, hardware=hw,
                             port=args.serial_port)  # fmt: skip
    app = ConsoleApp(session, host, args.port, start_running=args.start_running)
    try:
        robot = "the twin" if hw is None else f"servos on {args.serial_port or hw.hardware.port}"
        _serve(app, f"{scenario.name} on {robot}, knowledge {session.knowledge} (log in {out})")
    finally:
        app.close()
        m = session.stop()
        if m is not None:
            print(f"snakeshape console: {m.outcome.value}, t = {m.time_s:.1f} s -> "
                  f"{out}/metrics.json, log.csv", flush=True)  # fmt: skip
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``console`` subcommand."""
    c = sub.add_parser(
        "console",
        help="operator console in the browser: drive the twin, preview and execute recoveries",
        description="Serve the operator console for SCENARIO (default stuck-initial) on "
        "http://HOST:PORT, or replay a finished run's log.csv with --replay DIR.",
    )
    c.add_argument("scenario", nargs="?", help="built-in scenario or .toml (default stuck-initial)")
    c.add_argument("--port", type=int, default=8080, help="port (0: any free port; default 8080)")
    c.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    c.add_argument("--allow-remote", action="store_true",
                   help="allow a non-loopback --host: the page then needs a secret token, "
                        "printed once in the URL at start")  # fmt: skip
    c.add_argument("--speed", type=float, default=1.0, help="pace: × real time (default 1)")
    c.add_argument("--out", help="output folder (default console-runs/SCENARIO-TIME)")
    c.add_argument("--time-limit", type=float, default=1800.0,
                   help="longest run in robot seconds (default 1800)")  # fmt: skip
    c.add_argument("--no-report", action="store_true", help="no figures when a run ends")
    c.add_argument("--knowledge",
                   help="what the robot knows: onboard (sensed map, estimated pose) | oracle "
                        "(exact terrain and pose: an upper bound) | blind (flat ground assumed); "
                        "default: the scenario's [autonomy] knowledge, else onboard")  # fmt: skip
    c.add_argument("--replay", metavar="DIR", help="replay DIR/log.csv with a time slider")
    c.add_argument("--seed", type=int, help="field scenarios: the field's seed")
    c.add_argument("--hardware", metavar="HW.toml",
                   help="drive the Dynamixel servos described by this hardware file")  # fmt: skip
    c.add_argument("--serial-port", help="serial port (overrides the hardware file's)")
    c.add_argument("--start-running", action="store_true",
                   help="run the twin at once (default: it waits paused until the first "
                        "page connects)")  # fmt: skip
    c.set_defaults(func=_cmd_console)

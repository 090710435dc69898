"""fptfc-mj view: a run folder replayed, or a scenario stepped live, in mujoco.viewer or
(``--web``) in a browser through MuJoCo Studio's web client."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from fptfc_mj.commands import common

KEPT_ON_OUTPUT_ERROR = "no screenshot was saved"
HELP = ("watch a scenario live or replay a run folder in the MuJoCo viewer, or in a browser "
        "with --web (pause, step, scrub, real-time factor)")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("target", metavar="SCENARIO|RUN_DIR",
                   help="a scenario YAML file (stepped live) or a run folder of `fptfc-mj run` "
                   "(its trajectory.npz replayed over its model.xml)")
    p.add_argument("--horizon", type=float, help="simulated time, s (live; overrides horizon)")
    p.add_argument("--plant", choices=("mujoco", "ode"), default=None,
                   help="live: the plant stepped (default mujoco)")
    p.add_argument("--speed", type=float, default=1.0,
                   help="playback speed over real time (default 1; keys = and - change it)")
    p.add_argument("--trail", type=float, default=None,
                   help="trail length, s (default the scenario's video.trail, or 2)")
    p.add_argument("--start", type=float, default=0.0,
                   help="replay: the time shown first, s (default 0)")
    p.add_argument("--paused", action="store_true", help="open paused (Space plays)")
    p.add_argument("--frames", type=int, default=None,
                   help="close after this many frames (scripts and tests)")
    p.add_argument("--screenshot", type=Path, default=None,
                   help="with --frames: save the X display to this PNG before closing")
    p.add_argument("--web", action="store_true",
                   help="serve it to a browser (MuJoCo Studio's web client; no display "
                   "needed) until Ctrl-C; the first line printed is its address")
    p.add_argument("--host", default="127.0.0.1",
                   help="--web: 127.0.0.1 (default, this machine only) or 0.0.0.0 / :: "
                   "(every interface: anyone who reaches the port sees it, no password)")
    p.add_argument("--port", type=int, default=0,
                   help="--web: TCP port (default: the first free one from 8080)")
    common.add_set_argument(p)


def main(args) -> int:
    if not args.target:      # Path("") is the working folder, which would be read as a run
        return _usage("SCENARIO|RUN_DIR: empty; give a scenario file, a shipped scenario's "
                      "name (fptfc-mj scenarios lists them) or a run folder")
    target = Path(args.target)
    for flag, value, bound in (("--speed", args.speed, "> 0"), ("--trail", args.trail, ">= 0"),
                               ("--start", args.start, ">= 0"),
                               ("--horizon", args.horizon, "> 0")):
        problem = _number_problem(flag, value, bound)
        if problem is not None:
            return _usage(problem)
    if args.frames is not None and args.frames < 1:
        return _usage(f"--frames: must be at least 1, got {args.frames}")
    if args.screenshot is not None and args.frames is None:
        return _usage("--screenshot: needs --frames (the frame after which it is taken)")
    if args.screenshot is not None and args.screenshot.suffix.lower() != ".png":
        return _usage(f"--screenshot: {args.screenshot} is not a .png path")
    if args.screenshot is not None and args.screenshot.exists():
        return _usage(f"--screenshot: {args.screenshot} exists (give a new path)")
    if args.screenshot is not None:     # before the window: never into a run folder
        from fptfc_mj.output import files

        files.check_new_file(files.canonical(args.screenshot), "--screenshot")
    if not args.web and (args.host != "127.0.0.1" or args.port):
        return _usage("--host/--port: only with --web")
    if args.web:
        if args.frames is not None or args.screenshot is not None:
            return _usage("--frames/--screenshot: the desktop window's; a browser takes "
                          "its own screenshots")
        if not 0 <= args.port <= 65535:
            return _usage(f"--port: must be in 0..65535, got {args.port}")
        from fptfc_mj.viewer import web

        problem = web.host_problem(args.host) or web.problem()
        if problem is not None:
            return _usage(problem)
    from fptfc_mj.viewer import app

    if target.is_dir():
        if args.overrides or args.horizon is not None or args.plant is not None:
            return _usage("--set/--horizon/--plant: a run folder replays as it was run")
        source = app.ReplaySource(target)            # checked as input: exit 2 if not a run
        if args.start > source.duration + 1e-9:
            return _usage(f"--start: {args.start:g} s is past the end of the run "
                          f"({source.duration:g} s)")
        trail = source.scenario.video.trail if args.trail is None else args.trail
    elif args.start:
        return _usage("--start: only a run folder can start later (live runs from t = 0)")
    else:
        args.scenario = target
        sc, _ = common.load_scenario(args)
        source = None
        trail = sc.video.trail if args.trail is None else args.trail
    from fptfc_mj import viewer

    problem = None if args.web else viewer.display_problem()
    if problem is not None:   # a headless machine has the browser view
        return _usage(f"{problem}; or add --web to watch it in a browser")
    if source is None:
        source = app.LiveSource(sc, plant=args.plant or "mujoco")
    player = app.Player(source, trail=trail, speed=args.speed, paused=args.paused)
    if args.start:
        player.seek(args.start)
    if args.web:
        return _serve(player, args.host, args.port)
    app.run(player, frames=args.frames, screenshot=args.screenshot)
    error = source.sim.errors[0] if source.live else None
    if error is not None:     # the window only said "stopped"
        print(f"fptfc-mj view: the run stopped: {error}", file=sys.stderr)
        return common.EXIT_FAILED
    return common.EXIT_OK


def _serve(player, host: str, port: int) -> int:
    """Serve until Ctrl-C or SIGTERM; exit 128 + the signal's number, as every command."""
    import signal

    from fptfc_mj.viewer import web

    def announce(line: str) -> None:
        # warned once it listens: a port refused is one line, the error
        if host not in web.LOOPBACK:
            print(f"fptfc-mj: warning: the viewer (--host {host}) is open to every "
                  "interface, without authentication", file=sys.stderr, flush=True)
        print(line, flush=True)

    try:
        stopped = web.serve(player, host=host, port=port, announce=announce)
    except web.PortError as exc:
        return _usage(f"--port: {exc}")
    except RuntimeError as exc:
        # Studio's own reasons may run over lines (a client of another mujoco version:
        # the pip command to fix it on a line of its own): one line, as every error
        return _usage(" ".join(part.strip() for part in str(exc).splitlines() if part.strip()))
    print("fptfc-mj view: stopped", flush=True)
    return 128 + int(stopped if stopped is not None else signal.SIGINT)


def _number_problem(flag: str, value: float | None, bound: str) -> str | None:
    """Why ``value`` of ``flag`` is refused (None: it is not, or was not given): a number
    option is finite and ``> 0`` or ``>= 0`` as ``bound`` says, as a scenario's numbers are
    (``--trail`` as ``video.trail``, ``--horizon`` as ``horizon``)."""
    if value is None or (math.isfinite(value) and (value > 0 if bound == "> 0" else value >= 0)):
        return None
    return f"{flag}: expected a finite number {bound}, got {value:g}"


def _usage(message: str) -> int:
    print(f"fptfc-mj: error: {message}", file=sys.stderr)
    return common.EXIT_USAGE

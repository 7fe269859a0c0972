"""Command line: ``bruce-drake run``, ``snapshot``, ``show-config``, ``driver``, ``emulate``, ``operator``,
``monitor``, ``behave``, ``teleop``, ``sweep``."""

import argparse
import json
import sys
from pathlib import Path

from bruce_drake.config import ConfigError, dump_scenario, load_scenario


def _load(args):
    overrides = list(args.set or [])
    if getattr(args, "duration", None) is not None:
        overrides.append(f"duration={args.duration}")
    return load_scenario(args.scenario, overrides)


def cmd_run(args) -> int:
    scenario = _load(args)
    out = Path(args.out) if args.out else Path("runs") / Path(args.scenario).stem
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a directory")
    print(f"bruce-drake: running '{scenario.name}' for {scenario.duration:.2f} s -> {out}/", flush=True)
    from bruce_drake.run import run_scenario

    summary = run_scenario(scenario, out, progress=not args.quiet, live=args.live)
    keys = ("duration_s", "realtime_factor", "fell", "com_max_deviation_m")
    print(json.dumps({k: summary[k] for k in keys if k in summary}, indent=2))
    if (out / "recording.html").exists():
        print(f"recording: {(out / 'recording.html').resolve()}  (open it in a browser; works offline)")
    print(f"summary:   {(out / 'summary.json').resolve()}")
    return 1 if summary.get("fell") else 0


def cmd_sweep(args) -> int:
    # Many samples of a scenario on Dask (bruce_drake/sweep); the engine is imported only here.
    from bruce_drake.sweep.spec import load_sweep
    from bruce_drake.sweep.study import run_sweep

    loaded = load_sweep(args.sweep)
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers: must be >= 1, got {args.workers}")
    if args.workers is not None and args.scheduler:
        raise ConfigError("--workers and --scheduler: give one (an existing cluster has its own workers)")
    out = Path(args.out)
    print(f"bruce-drake: sweep '{loaded.sweep.name}' of {loaded.scenario_path.name} -> {out}/", flush=True)
    result = run_sweep(loaded, out, workers=args.workers, scheduler=args.scheduler, record=args.record,
                       progress=None if args.quiet else sys.stderr)
    bad = [r for r in result.records if r.get("status") != "ok"]
    print(f"samples: {len(result.records)} ({sum(not r['cached'] for r in result.records)} computed, "
          f"{len(bad)} failed or timed out), {result.wall_time_s:.1f} s on {result.workers} worker slots")
    print(f"report:  {result.page.resolve()}")
    return 1 if bad else 0


def cmd_snapshot(args) -> int:
    # Stills of a run's recording (headless Chromium), added to its index.html.
    from bruce_drake.run_page import write_run_page
    from bruce_drake.snapshots import CAMERA_OFFSET, snapshot_run

    offset = args.camera if args.camera is not None else CAMERA_OFFSET
    for path in snapshot_run(Path(args.run_dir), args.at, controls=args.controls, camera_offset=offset):
        print(f"snapshot: {path.resolve()}")
    write_run_page(Path(args.run_dir))
    return 0


def cmd_show_config(args) -> int:
    sys.stdout.write(dump_scenario(_load(args)))
    return 0


def cmd_driver(args) -> int:
    # The hardware driver process (BRUCE-CAN <-> LCM); see docs/bringup.md.
    from bruce_drake.hardware.driver_process import main as driver_main

    return driver_main(args.config, duration=args.duration if args.duration is not None else float("inf"),
                       enable=args.enable, clear=args.clear)


def cmd_emulate(args) -> int:
    # The emulated robot's nodes as their own process (the bench); see docs/bringup.md.
    from bruce_drake.hardware.emulate_process import main as emulate_main

    return emulate_main(args.config, duration=args.duration if args.duration is not None else float("inf"))


def cmd_operator(args) -> int:
    # One request to a running driver process; see docs/bringup.md.
    from bruce_drake.hardware.operator import main as operator_main

    return operator_main(args.request, args.config, args.lcm_url, args.wait)


def cmd_monitor(args) -> int:
    # The driver's live status line in another terminal; see docs/bringup.md.
    from bruce_drake.hardware.monitor import main as monitor_main

    return monitor_main(args.config, args.lcm_url,
                        duration=args.duration if args.duration is not None else float("inf"))


def cmd_behave(args) -> int:
    from bruce_drake.behave import main as behave_main

    return behave_main(args.mode, args.velocity, args.com_offset, args.lcm_url, args.channel)


def cmd_teleop(args) -> int:
    from bruce_drake.teleop import main as teleop_main

    return teleop_main(args.lcm_url, args.channel, args.step)


def main(argv=None) -> int:
    # --debug before or after the command; given nowhere, False.
    debug = argparse.ArgumentParser(add_help=False)
    debug.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help="show the traceback of an error")
    parser = argparse.ArgumentParser(prog="bruce-drake", description="BRUCE biped simulation and control on Drake",
                                     parents=[debug])
    parser.set_defaults(debug=False)
    sub = parser.add_subparsers(dest="command", required=True)

    def scenario_args(p):
        p.add_argument("scenario", help="scenario YAML file")
        p.add_argument("--set", action="append", metavar="KEY.PATH=VALUE",
                       help="override one key, e.g. --set robot.friction=0.6 (repeatable)")
        p.add_argument("--duration", type=float, help="override the scenario duration [s]")

    run = sub.add_parser("run", parents=[debug], help="simulate a scenario and write its run directory")
    scenario_args(run)
    run.add_argument("--out", help="run directory (default runs/<scenario name>)")
    run.add_argument("--quiet", action="store_true", help="no progress indication")
    run.add_argument("--live", action="store_true",
                     help="in real time in the browser, with controls for the modes, velocity and pushes")
    run.set_defaults(func=cmd_run)

    snap = sub.add_parser("snapshot", parents=[debug], help="pictures of a run's recording at given times")
    snap.add_argument("run_dir", help="a run directory with recording.html and log.npz")
    snap.add_argument("--at", type=float, action="append", required=True, metavar="SECONDS",
                      help="time in the recording (repeatable)")
    snap.add_argument("--controls", action="store_true", help="with the viewer's controls panel open")
    snap.add_argument("--camera", type=float, nargs=3, metavar=("DX", "DY", "DZ"),
                      help="camera position from the robot's CoM [m] (default: its front right)")
    snap.set_defaults(func=cmd_snapshot)

    show = sub.add_parser("show-config", parents=[debug], help="print the resolved scenario")
    scenario_args(show)
    show.set_defaults(func=cmd_show_config)

    driver = sub.add_parser("driver", parents=[debug], help="run the BRUCE-CAN driver process (status/command over LCM)")
    driver.add_argument("--config", required=True,
                        help="scenario with robot: !Hardware, or a bare Hardware YAML file")
    driver.add_argument("--duration", type=float, help="stop after this many seconds (default: until Ctrl-C)")
    driver.add_argument("--enable", action="store_true",
                        help="enable the actuators as soon as every node answers (otherwise stay DISABLED)")
    driver.add_argument("--clear", action="store_true",
                        help="first clear latched faults (DAMP, then CLEAR_FAULT), e.g. after a previous run")
    driver.set_defaults(func=cmd_driver)

    emulate = sub.add_parser("emulate", help="run the emulated actuators and sense board on the configured buses")
    emulate.add_argument("--config", required=True, help="scenario with robot: !Hardware, or a bare Hardware file")
    emulate.add_argument("--duration", type=float, help="stop after this many seconds (default: until Ctrl-C)")
    emulate.set_defaults(func=cmd_emulate)

    from bruce_drake.hardware.operator import REQUESTS

    operator = sub.add_parser("operator", help="ask a running driver to enable, disable, damp, clear or e-stop")
    operator.add_argument("request", choices=REQUESTS)
    operator.add_argument("--config", help="the driver's configuration (its LCM URL and channels; default: defaults)")
    operator.add_argument("--lcm-url", help="override the LCM URL")
    operator.add_argument("--wait", type=float, default=1.0, help="seconds to wait for the driver's answer")
    operator.set_defaults(func=cmd_operator)

    monitor = sub.add_parser("monitor", help="show a running driver's live status line (from its LCM status)")
    monitor.add_argument("--config", help="the driver's configuration (its LCM URL and status channel; "
                         "default: defaults)")
    monitor.add_argument("--lcm-url", help="override the LCM URL")
    monitor.add_argument("--duration", type=float, help="stop after this many seconds (default: until Ctrl-C)")
    monitor.set_defaults(func=cmd_monitor)

    from bruce_drake.behave import DEFAULT_CHANNEL, DEFAULT_URL
    from bruce_drake.systems.supervisor import MODE_NAMES

    behave = sub.add_parser("behave", help="ask a running behaviour supervisor (!Operate with lcm_url) for a mode")
    behave.add_argument("mode", choices=(*MODE_NAMES, "keep"), help="the mode; keep: only velocity/CoM offset")
    behave.add_argument("--velocity", type=float, nargs=3, default=[0.0, 0.0, 0.0], metavar=("VX", "VY", "WZ"),
                        help="walking velocity [m/s, m/s, rad/s]")
    behave.add_argument("--com-offset", type=float, nargs=3, default=[0.0, 0.0, 0.0], metavar=("DX", "DY", "DZ"),
                        help="balance CoM offset [m]")
    behave.add_argument("--lcm-url", default=DEFAULT_URL, help=f"the LCM URL (default {DEFAULT_URL})")
    behave.add_argument("--channel", default=DEFAULT_CHANNEL, help=f"the channel (default {DEFAULT_CHANNEL})")
    behave.set_defaults(func=cmd_behave)

    teleop = sub.add_parser("teleop", help="drive a running behaviour supervisor from the keyboard")
    teleop.add_argument("--lcm-url", default=DEFAULT_URL, help=f"the LCM URL (default {DEFAULT_URL})")
    teleop.add_argument("--channel", default=DEFAULT_CHANNEL, help=f"the channel (default {DEFAULT_CHANNEL})")
    teleop.add_argument("--step", type=float, default=0.05, help="velocity step per key [m/s]")
    teleop.set_defaults(func=cmd_teleop)

    sweep = sub.add_parser("sweep", parents=[debug], help="run a sweep of samples of a scenario on Dask")
    sweep.add_argument("sweep", help="sweep YAML file")
    sweep.add_argument("--out", required=True, help="the sweep's directory (its cache: a rerun computes only what is new)")
    sweep.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    sweep.add_argument("--scheduler", metavar="ADDR", help="an existing Dask scheduler, e.g. tcp://host:8786")
    sweep.add_argument("--record", choices=("failed", "all"), default="none",
                       help="also write a run directory (recording, plots) for the samples that did not pass, or all")
    sweep.add_argument("--quiet", action="store_true", help="no progress line")
    sweep.set_defaults(func=cmd_sweep)

    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as e:
        if args.debug:
            raise
        if len(e.problems) == 1:
            print(f"bruce-drake: configuration error: {e}", file=sys.stderr)
        else:  # one problem a line
            print(f"bruce-drake: configuration error ({len(e.problems)} problems):", file=sys.stderr)
            for problem in e.problems:
                print(f"  {problem}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if args.debug:
            raise
        print("bruce-drake: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # a failure past validation: a message, the traceback only when asked for
        if args.debug:
            raise
        print(f"bruce-drake: error: {type(e).__name__}: {e}\n(run with --debug for the traceback)",
              file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())

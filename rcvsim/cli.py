"""Command line: `python -m rcvsim list | run | reproduce | road | gap | sweep | identify | bench`.

Exit codes: 0 when the work ran and its files are written (whatever the simulated outcome),
2 for bad input (one line on stderr), 128 + signum for a signal during a run's start-up or while
its files are written (rcvsim.util.signals), 1 for anything else (an output that cannot be written
is one line naming the file).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
from collections.abc import Sequence
from pathlib import Path as FilePath

from rcvsim.util.errors import INPUT_ERRORS, InputError
from rcvsim.util.files import OutputError
from rcvsim.util.signals import Interrupted, PendingSignal, RunSignals, StepInterrupted, exit_code
from rcvsim.util.text import cut, one_line

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2


class BadInput(Exception):
    """A command-line argument is wrong; str(error) is the user's line (exit 2, as an InputError).

    Not an InputError: that is a ValueError, and argparse turns a ValueError raised by an
    argument's type= function into its own message."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, no usage dump
        raise BadInput(f"{self.prog}: {message}")


def _build_parser() -> argparse.ArgumentParser:
    from rcvsim.inputs.names import CONTROLLER_NAMES, PLANT_NAMES

    parser = _Parser(prog="rcvsim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", parser_class=_Parser, required=True)
    sub.add_parser("list", help="list scenarios, controllers and plants")
    run = sub.add_parser("run", help="run one scenario")
    run.add_argument("scenario", help="scenario name (see `list`) or path to a YAML file")
    run.add_argument("--controller", type=_controller_arg,
                     help="a built-in (see `list`; default: the scenario's first tuning) or a plug-in, "
                          "package.module:Name or path/to/file.py:Name (README \"Your own controller\")")
    run.add_argument("--plant", choices=PLANT_NAMES, help="default: the scenario's (mujoco)")
    run.add_argument("--seed", type=int, help="noise seed (default: the scenario's)")
    run.add_argument("--out", type=FilePath,
                     help="run directory (default runs/<scenario>-<controller>-<plant>-<time>/)")
    run.add_argument("--overwrite", action="store_true", help="reuse a non-empty --out directory")
    run.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a scenario value, e.g. speed_mps=8 or mpc.hp=10 (repeatable)")
    run.add_argument("--quiet", action="store_true", help="no progress output")
    run.add_argument("--rerun", nargs="?", const=True, type=FilePath, metavar="PATH",
                     help="write a Rerun recording (default PATH: <run dir>/run.rrd)")
    run.add_argument("--rerun-connect", metavar="ADDR",
                     help="also stream to a running Rerun viewer, e.g. rerun+http://127.0.0.1:9876/proxy")
    run.add_argument("--video", nargs="?", const=True, type=FilePath, metavar="PATH",
                     help="render an MP4 headless (default PATH: <run dir>/run.mp4)")
    run.add_argument("--video-size", type=_video_size, default=(640, 480), metavar="WxH",
                     help="video resolution in pixels (default 640x480)")
    run.add_argument("--video-fps", type=_positive_int, default=30, metavar="FPS",
                     help="video frame rate (default 30)")
    run.add_argument("--video-top", action="store_true", help="add a top-view inset to the video")
    rep = sub.add_parser("reproduce", help="reproduce thesis Tables 4.2 and 4.3")
    rep.add_argument("--plant", choices=PLANT_NAMES + ("both",), default="bicycle")
    rep.add_argument("--out", type=FilePath, default=FilePath("runs/reproduction"))
    rep.add_argument("--quiet", action="store_true")
    rep.add_argument("--workers", type=_positive_int, default=1,
                     help="cells run in parallel on the sweep engine (default 1: in sequence)")
    rep.add_argument("--engine", choices=("local", "ray"), default="local",
                     help="local: a process pool; ray: Ray tasks (as for sweep)")
    rep.add_argument("--address", help="--engine ray: a running cluster (default: start a local Ray)")
    road = sub.add_parser("road", help="export a scenario's road as a mesh (.obj, .ply, .stl, .glb)")
    road.add_argument("scenario", help="scenario name or path to a YAML file")
    road.add_argument("--out", type=FilePath, help="mesh file; the suffix picks the format")
    road.add_argument("--centreline", type=FilePath, metavar="FILE.csv",
                      help="also (or instead) write s, x, y, z, heading, curvature, grade, bank at the path spacing")
    road.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    gap = sub.add_parser("gap", help="run a scenario's MPCs on both plants with each prediction variant "
                                     "(lag model, delay compensation), with a friction verdict")
    gap.add_argument("scenario", help="scenario name (see `list`) or path to a YAML file")
    gap.add_argument("--controller", dest="controllers", action="append", default=[], choices=CONTROLLER_NAMES,
                     help="only this MPC (repeatable; default: every MPC the scenario tunes)")
    gap.add_argument("--out", type=FilePath, help="output directory (default runs/gap-<scenario>-<time>/)")
    gap.add_argument("--overwrite", action="store_true", help="reuse a non-empty --out directory")
    gap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a scenario value for every run, e.g. duration_s=20 (repeatable)")
    gap.add_argument("--quiet", action="store_true", help="no progress output")
    sweep = sub.add_parser("sweep", help="run every combination of a spec's axes (rcvsim.studies.sweep.spec)")
    sweep.add_argument("spec", type=FilePath, help="sweep spec (YAML)")
    sweep.add_argument("--out", type=FilePath, required=True,
                       help="output directory; the same --out again runs only the missing rows")
    sweep.add_argument("--workers", type=_positive_int, help="parallel runs (default: the cores)")
    sweep.add_argument("--engine", choices=("local", "ray"), default="local",
                       help="local: a process pool (default); ray: Ray tasks")
    sweep.add_argument("--address", help="--engine ray: a running cluster, e.g. ray://head:10001 "
                                          "(default: start a local Ray)")
    sweep.add_argument("--quiet", action="store_true", help="no progress output and no closing line")
    ident = sub.add_parser("identify", help="fit the MPC's vehicle model to traces or to manoeuvres run on a plant "
                                            "(docs/identify.md)")
    ident.add_argument("traces", nargs="*", metavar="RUN_DIR|LOG.csv", help="traces to fit (docs/identify.md)")
    ident.add_argument("--check", dest="checks", action="append", default=[], metavar="RUN_DIR|LOG.csv",
                       help="a held-out trace (repeatable; default: the last trace, or a single trace's last 30 %%)")
    ident.add_argument("--plant", choices=PLANT_NAMES, help="run the excitation manoeuvres on this plant and fit")
    ident.add_argument("--manoeuvres", type=FilePath,
                       help="manoeuvre file (default scenarios/identify/manoeuvres.yaml)")
    ident.add_argument("--no-dead-time", dest="dead_time", action="store_false", help="hold the dead times at 0")
    ident.add_argument("--refine", type=int, metavar="N",
                       help="the fit's Euler sub-steps per MPC sub-step (default 1 with --plant bicycle, whose "
                            "plant is the MPC's discrete model; else 10, for a continuous car)")
    ident.add_argument("--out", type=FilePath, required=True, help="output directory (model.yaml, report.md)")
    bench = sub.add_parser("bench", help="measure closed-loop speed (BENCHMARKS.md)")
    bench.add_argument("--plant", choices=PLANT_NAMES + ("both",), default="both")
    bench.add_argument("--out", type=FilePath, help="also write the results as JSON (bench.json)")
    bench.add_argument("--quick", action="store_true", help="fewer cases and steps: under a minute")
    return parser


class OutputUnavailable(Exception):
    """An output the user asked for cannot be made on this machine (e.g. no OpenGL)."""


def _env_speed_measure():
    """rcvsim.gym.measure_env_speed for bench, or None without the gym extra (the env lives
    above rcvsim.studies, so bench is handed it rather than importing it)."""
    try:
        from rcvsim.gym import measure_env_speed
    except ImportError:   # gymnasium is the gym extra, not a dependency
        return None
    return measure_env_speed


def main(argv: Sequence[str] | None = None, *, pending: PendingSignal | None = None,
         own_process: bool = False) -> int:
    """pending: the start-up handler `python -m rcvsim` installed before its imports; a signal it
    recorded ends the command here (one line, 128 + signum), later ones as the command says.
    own_process: the process ends with the command (`python -m rcvsim`), so `run` may draw its
    figures in worker processes whose fork server stays until the process ends; a caller that
    lives on (a test, a notebook) has them drawn in its own process."""
    try:
        args = _build_parser().parse_args(argv)
        if args.command == "run":
            return _cmd_run(args, pending=pending, own_process=own_process)
        if pending is not None:
            # Only `run` defers signals (rcvsim.util.signals); in the others SIGINT and SIGTERM are
            # Ctrl-C (KeyboardInterrupt), replacing the start-up handler `python -m rcvsim` set.
            for sig in (signal.SIGINT, signal.SIGTERM):
                if signal.getsignal(sig) == pending.record:
                    signal.signal(sig, signal.default_int_handler)
            if pending.received is not None:
                raise Interrupted(pending.received)
        if args.command == "list":
            return _cmd_list()
        if args.command == "reproduce":
            from rcvsim.studies.reproduce import run_reproduction
            from rcvsim.studies.sweep.engines import EngineError

            if args.address and args.engine != "ray":
                raise BadInput("--address: only with --engine ray")
            try:
                run_reproduction(plant=args.plant, out_dir=args.out, quiet=args.quiet, workers=args.workers,
                                 engine=args.engine, address=args.address)
            except EngineError as exc:
                raise OutputUnavailable(str(exc)) from None
            return EXIT_OK
        if args.command == "road":
            return _cmd_road(args)
        if args.command == "gap":
            return _cmd_gap(args)
        if args.command == "sweep":
            return _cmd_sweep(args)
        if args.command == "identify":
            from rcvsim.studies.identify.command import run_identify

            run_identify(inputs=args.traces, checks=args.checks, plant=args.plant, out_dir=args.out,
                         manoeuvres=args.manoeuvres, fit_dead_time=args.dead_time, refine=args.refine,
                         command="python -m rcvsim " + " ".join(argv if argv is not None else sys.argv[1:]))
            print(f"wrote {args.out}/ (model.yaml, report.md)")
            return EXIT_OK
        if args.command == "bench":
            from rcvsim.studies.bench import run_bench

            plants = ("bicycle", "mujoco") if args.plant == "both" else (args.plant,)
            run_bench(out=args.out, plants=plants, quick=args.quick, env_speed=_env_speed_measure())
            return EXIT_OK
    except (BadInput, *INPUT_ERRORS) as exc:   # rcvsim's and the mpc package's input errors
        _error(exc)
        return EXIT_BAD_INPUT
    except (OutputUnavailable, OutputError) as exc:
        _error(exc)
        return EXIT_FAILURE
    except Interrupted as exc:
        _error(f"interrupted by {exc} during start-up; nothing was written")
        return exit_code(exc.signum)
    except RuntimeError as exc:
        # mujoco refuses to import at all with an unknown MUJOCO_GL.
        if "MUJOCO_GL" not in str(exc):
            raise
        print(f"error: MUJOCO_GL: {exc}; unset it or use egl or osmesa", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return EXIT_FAILURE
    return EXIT_FAILURE


def _error(message) -> None:
    """Print `error: <message>` as one line (rcvsim.util.numbers.one_line)."""
    print(one_line(f"error: {message}"), file=sys.stderr)


def _cmd_road(args) -> int:
    from mpc.params import load_vehicle_params
    from rcvsim.inputs.scenario import load_scenario
    from rcvsim.loop.world import make_path, make_road
    from rcvsim.road.collision import PlaneCollision, build_collision
    from rcvsim.road.mesh import EXPORT_SUFFIXES, build_road_mesh, export_road_mesh

    if args.out is None and args.centreline is None:
        raise BadInput("road: give --out MESH, --centreline FILE.csv or both")
    if args.out is not None and args.out.suffix.lower() not in EXPORT_SUFFIXES:
        raise BadInput(f"--out {args.out}: the suffix must be one of {', '.join(EXPORT_SUFFIXES)}")
    for flag, target in (("--out", args.out), ("--centreline", args.centreline)):
        if target is not None and target.is_dir():   # a file is written there: not a run directory
            raise BadInput(f"{flag} {cut(str(target))}: is a directory; give the file to write")
    scenario = load_scenario(args.scenario, overrides=args.overrides)
    # Their errors name the file, or the --set that put the field there.
    path = make_path(scenario, load_vehicle_params())
    # What the path's reader noted (an OpenDRIVE file's elements it does not read, ...).
    warnings: list[str] = list(path.fit.notes) if path.fit is not None else []
    road = make_road(scenario, path, warnings=warnings)
    for warning in warnings:
        print(f"warning: {warning}", file=sys.stderr)
    if args.centreline is not None:
        from rcvsim.road.centreline import write_centreline_csv

        try:
            write_centreline_csv(road, args.centreline)
        except OSError as exc:
            raise BadInput(f"--centreline {args.centreline}: cannot write ({exc.strerror})") from None
        print(f"{scenario.name}: centre line {road.centreline.length_m:.1f} m, {road.centreline.num_points} points")
        print(f"  wrote {args.centreline} ({_size(args.centreline)}; one row per path point: s, x, y, z, heading, "
              f"curvature, grade, bank)")
        if args.out is None:
            return EXIT_OK
    try:
        mesh = build_road_mesh(road)
        collision = build_collision(road)
    except InputError as exc:   # the mesh's, the collision's and the budget's (RoadMeshError, ...)
        raise BadInput(f"{scenario.source.name}: road: {exc}") from None
    try:
        written = export_road_mesh(mesh, args.out)
    except OSError as exc:
        raise BadInput(f"--out {args.out}: cannot write ({exc.strerror})") from None
    if isinstance(collision, PlaneCollision):
        physics = "MuJoCo collides with one exact tilted plane"
    else:
        physics = (f"MuJoCo collides with {collision.n_prisms} convex prisms "
                   f"(surface error <= {1000 * collision.max_error_estimate_m:.1f} mm)")
    print(f"{scenario.name}: road {road.centreline.length_m:.1f} m long, {road.width_m:g} m paved + "
          f"{road.shoulder_m:g} m shoulders; {len(mesh.vertices)} vertices, {len(mesh.faces)} faces; {physics}")
    print(f"  wrote {written} ({_size(FilePath(written))}, {FilePath(written).suffix.lstrip('.').upper()} "
          f"mesh of the paved road and shoulders)")
    return EXIT_OK


def _size(file: FilePath) -> str:
    try:
        size = file.stat().st_size
    except OSError:
        return "size unknown"
    return f"{size / 1e6:.1f} MB" if size >= 100_000 else f"{size / 1e3:.1f} kB"


def _cmd_list() -> int:
    from rcvsim.inputs.scenario import load_scenario, scenario_names
    from rcvsim.loop.controllers import DESCRIPTIONS as CONTROLLERS
    from rcvsim.plants.registry import DESCRIPTIONS as PLANTS

    print("scenarios:")
    for name in scenario_names():
        print(f"  {name:18s} {load_scenario(name).description}")
    print("controllers:")
    for name, text in CONTROLLERS.items():
        print(f"  {name:18s} {text}")
    print(f"  {'MODULE:NAME':18s} a plug-in: your controller, also as FILE.py:NAME (README \"Your own controller\")")
    print("plants:")
    for name, text in PLANTS.items():
        print(f"  {name:18s} {text}")
    return EXIT_OK


def _video_size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels, e.g. 640x480, got {text!r}") from None
    if not (16 <= width <= 4096 and 16 <= height <= 4096):
        raise argparse.ArgumentTypeError(f"width and height must lie in 16..4096 pixels, got {text!r}")
    return width, height


def _controller_arg(text: str) -> str:
    """A built-in controller's name or a plug-in spec (rcvsim.loop.plugins; loaded by build_world)."""
    from rcvsim.inputs.scenario import ALL_CONTROLLER_NAMES
    from rcvsim.loop.plugin_load import is_plugin_spec

    if text in ALL_CONTROLLER_NAMES or is_plugin_spec(text):
        return text
    choices = ", ".join(repr(name) for name in ALL_CONTROLLER_NAMES)
    raise argparse.ArgumentTypeError(f"invalid choice: {cut(repr(text))} (choose from {choices}, "
                                     f"or MODULE:NAME / FILE.py:NAME for a plug-in)")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 1 <= value <= 240:
        raise argparse.ArgumentTypeError(f"must lie in 1..240, got {value}")
    return value


def _make_observers(args, *, world, run_dir: FilePath, controller: str) -> list:
    """Recorders asked for on the command line; nothing is imported when none is. If one cannot
    be made, those already made are aborted (their partial files removed)."""
    observers: list = []
    try:
        _add_observers(args, observers, world=world, run_dir=run_dir, controller=controller)
    except BaseException:
        for observer in observers:
            observer.abort()
        raise
    return observers


def _add_observers(args, observers: list, *, world, run_dir: FilePath, controller: str) -> None:
    if args.rerun is not None or args.rerun_connect:
        from rcvsim.review.recording import RerunRecorder

        rrd = None
        if args.rerun is not None:
            rrd = run_dir / "run.rrd" if args.rerun is True else args.rerun
        # A RecordingError (an InputError: exit 2) names the flag itself.
        observers.append(RerunRecorder(road=world.road, params=world.params, path=rrd,
                                       connect=args.rerun_connect,
                                       scenario_text=world.scenario.source.read_text(),
                                       estimation=world.scenario.estimator != "none",
                                       labels={"connect": "--rerun-connect", "path": "--rerun"}))
    if args.video is not None:
        from rcvsim.review.video import VideoRecorder, VideoUnavailable

        width, height = args.video_size
        try:
            # A VideoError (an InputError: exit 2) names the flag itself.
            observers.append(VideoRecorder(road=world.road, params=world.params,
                                           path=run_dir / "run.mp4" if args.video is True else args.video,
                                           ts_s=world.controller.config.ts_s,
                                           width_px=width, height_px=height, fps=args.video_fps,
                                           top_view=args.video_top,
                                           labels={"path": "--video", "width_px": "--video-size",
                                                   "height_px": "--video-size", "fps": "--video-fps"}))
        except VideoUnavailable as exc:
            raise OutputUnavailable(str(exc)) from None


def _cmd_gap(args) -> int:
    import datetime

    from rcvsim.inputs.scenario import load_scenario
    from rcvsim.pipeline.session import prepare_run_dir
    from rcvsim.studies.gap import run_gap

    scenario = load_scenario(args.scenario, overrides=args.overrides)   # bad input fails before any work
    for name in args.controllers:
        scenario.controller_config(name)
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    out = prepare_run_dir(args.out or FilePath("runs") / f"gap-{scenario.name}-{stamp}", overwrite=args.overwrite)
    log = (lambda text: None) if args.quiet else (lambda text: print(text, flush=True))
    run_gap(scenario_name=args.scenario, out_dir=out, overrides=args.overrides,
            controllers=args.controllers, log=log)
    print(f"wrote {out}/ (gap.md, gap.json, gap.png)")
    return EXIT_OK


def _cmd_sweep(args) -> int:
    """SIGINT and SIGTERM stop the sweep (the finished rows stay; the same command finishes it)
    with 128 + signum."""
    import contextlib
    import os

    from rcvsim.studies.sweep.engines import LocalPool

    if args.address and args.engine != "ray":
        raise BadInput("--address: only with --engine ray")
    workers = args.workers or os.cpu_count() or 1
    # The local pool's fork server starts now and imports what a row runs while this process
    # reads the spec; the workers are forked from it as rows come (a 4-row spec makes 4 at most).
    with (LocalPool(workers=workers) if args.engine == "local" else contextlib.nullcontext()) as pool:
        return _sweep_with(args, workers=workers, pool=pool)


def _sweep_with(args, *, workers: int, pool) -> int:
    """The sweep command once its local workers (pool, or None for Ray) are starting."""
    from rcvsim.util.collector import long_lived

    # The modules and the spec live until the process ends: the garbage collector need not walk
    # them while they are made, in the collections while rows come in, nor at exit (~0.07 s).
    with long_lived():
        from rcvsim.studies.sweep.engines import EngineError
        from rcvsim.studies.sweep.run import SweepProgress, run_sweep
        from rcvsim.studies.sweep.spec import load_sweep_spec
        from rcvsim.util.out_lock import lock_out

        spec = load_sweep_spec(args.spec)
    # One sweep at a time in an --out (rcvsim.util.out_lock); the lock lives as long as this command.
    out_lock = None
    try:
        if not args.out.exists():
            args.out.mkdir(parents=True, exist_ok=True)
        is_dir = args.out.is_dir()
    except (OSError, ValueError):
        is_dir = False       # the sweep's own preparation says why, in one line
    if is_dir:
        out_lock = lock_out(args.out, what="sweep")
    received: list[int] = []

    def stop(signum, frame) -> None:
        if not received:
            received.append(signum)
            raise KeyboardInterrupt
    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    # Children (pool workers, Ray's processes) inherit this thread's signal mask: unblocked, so
    # the sweep's own kill and Ray's shutdown reach them (under `python -m rcvsim` the main
    # thread blocks both, rcvsim.util.signals).
    mask = signal.pthread_sigmask(signal.SIG_UNBLOCK, (signal.SIGINT, signal.SIGTERM))
    bar = SweepProgress(enabled=not args.quiet)
    try:
        report = run_sweep(spec, out_dir=args.out, engine=args.engine, workers=workers,
                           address=args.address, progress=bar.update, pool=pool)
    except KeyboardInterrupt:
        bar.close()
        name = signal.Signals(received[0]).name if received else "SIGINT"
        _error(f"interrupted by {name}; the finished rows are in {args.out}/rows/, "
               f"the same command runs the rest")
        return exit_code(received[0] if received else signal.SIGINT)
    except EngineError as exc:
        bar.close()
        _error(f"{exc}; the finished rows are in {args.out}/rows/, the same command runs the rest")
        return EXIT_FAILURE
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    bar.close()
    if out_lock is not None:
        out_lock.release()
    if not args.quiet:
        counts: dict[str, int] = {}
        for row in report["rows"]:
            counts[row["status"]] = counts.get(row["status"], 0) + 1
        statuses = ", ".join(f"{n} {status}" for status, n in sorted(counts.items()))
        print(f"{spec.source.name}: {len(report['rows'])} rows ({report['ran']} run now): {statuses}")
        print(f"  wrote {args.out}/ ({', '.join(report['written'])})")
    return EXIT_OK


def _cmd_run(args, *, pending: PendingSignal | None = None, own_process: bool = False) -> int:
    signals = RunSignals()
    with signals.installed():
        if pending is not None and signals.received is None:
            signals.received = pending.received    # a signal during the imports
        signals.checkpoint()
        # Before the imports below: the pool's fork server imports matplotlib alongside them.
        figures = _figure_pool() if own_process else None
        try:
            return _run_with_signals(args, signals, figure_executor=None if figures is None else figures.executor)
        except StepInterrupted:
            # A plug-in's start-up wait (rcvsim.loop.plugin_process) abandoned for a signal.
            raise Interrupted(signals.received or signal.SIGTERM) from None
        finally:
            if figures is not None:
                figures.stop()


def _figure_pool():
    """The workers that draw a run's figures (rcvsim.review.run_figures), or None on one core or
    where the last minute's load average is above the cores: the pool's processes (its fork
    server, an interpreter importing numpy and matplotlib again, and multiprocessing's resource
    tracker) cost CPU. On 2 cores, the s-turn's command with them was 0.6-0.7 s faster at a load
    of 1.3-2.3 (+2-4 % CPU), even at 2.5-2.9 (+7 % CPU), slower at 7-10 (+13 % CPU), where the
    figures drawn here cost the command less."""
    from rcvsim.review.run_figures import FIGURE_WORKERS_MAX, PRELOAD, start_figure_worker
    from rcvsim.util.workers import WorkerPool

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else 0.0
    if cores < 2 or load > cores:
        return None
    return WorkerPool(workers=min(cores, FIGURE_WORKERS_MAX), initializer=start_figure_worker, preload=PRELOAD)


def _run_with_signals(args, signals: RunSignals, *, figure_executor=None) -> int:
    """Start-up, run, write (rcvsim.util.signals says what a signal does in each phase)."""
    from rcvsim.util.collector import long_lived

    # What the start-up makes (the modules, the world) lives until the process ends.
    with long_lived():
        scenario, world, controller, plant, builtin = _start_up(args, signals)
    from rcvsim.pipeline.run import run_and_write
    from rcvsim.pipeline.session import default_run_dir
    from rcvsim.util.progress import ProgressBar

    if not builtin:
        controller = world.controller.name      # the plug-in's name, in files and the summary
    bar = ProgressBar(label=f"{scenario.name} {controller} {plant}", enabled=not args.quiet)

    def before_run(observers) -> None:
        signals.checkpoint()
        signals.phase = signals.RUNNING
        for warning in world.warnings:
            print(f"warning: {warning}", file=sys.stderr)
        for observer in observers:
            for note in getattr(observer, "startup_notes", ()):
                print(f"note: {note}", file=sys.stderr, flush=True)

    def after_run() -> None:
        bar.close()
        signals.phase = signals.WRITING

    run = run_and_write(world=world, run_dir=args.out or default_run_dir(scenario, controller, plant),
                        overwrite=args.overwrite, seed=args.seed, controller=controller, lock=True,
                        observers=lambda run_dir: _make_observers(args, world=world, run_dir=run_dir,
                                                                  controller=controller),
                        progress=bar.update, stop_requested=signals.stop_requested,
                        before_run=before_run, after_run=after_run, figure_executor=figure_executor)
    result, run_dir = run.result, run.run_dir
    for warning in run.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    if result.controller_error:
        # The plug-in's own traceback is in the file: its last line (the exception) says what, the
        # file says where; a traceback on stderr read as the CLI's own crash (issue 24 campaign).
        said = "".join(c if c.isprintable() else "?" for c in result.controller_error.strip().splitlines()[-1])
        print(f"warning: controller {cut(controller)}: its step raised {one_line(said, limit=160)}; the car was "
              f"braked to a stop; its traceback is in {run_dir}/controller_error.txt", file=sys.stderr)
    _print_summary(result.metrics, scenario=scenario, controller=controller, plant=plant)
    print(f"  wrote {run_dir}/ ({', '.join(run.written)})")
    if signals.received is not None and result.status != "interrupted":
        name = signal.Signals(signals.received).name
        _error(f"interrupted by {name} after the run; its files are complete in {run_dir}/")
        return exit_code(signals.received)
    return EXIT_OK


def _start_up(args, signals: RunSignals):
    """The scenario read and its world built, everything that can reject the input, before the
    run directory exists; returns (scenario, world, controller, plant, builtin)."""
    from rcvsim.inputs.scenario import load_scenario
    from rcvsim.loop.controllers import is_builtin
    from rcvsim.pipeline.session import build_world
    from rcvsim.util.progress import ProgressBar

    if args.seed is not None and args.seed < 0:
        raise BadInput(f"--seed: must be a non-negative integer, got {args.seed}")
    signals.checkpoint()
    scenario = load_scenario(args.scenario, overrides=args.overrides)
    signals.checkpoint()
    controller = args.controller or scenario.default_controller
    plant = args.plant or scenario.default_plant
    setup_bar = ProgressBar(label=f"{scenario.name} {plant} set-up", enabled=not args.quiet)

    def setup_progress(fraction: float) -> None:
        signals.checkpoint()      # each report of the set-up is a safe point for a signal
        setup_bar.update(fraction)
    try:
        world = build_world(scenario=scenario, controller=controller, plant=plant, progress=setup_progress,
                            stop_requested=signals.stop_requested)
    finally:
        setup_bar.close()
    try:
        signals.checkpoint()
    except Interrupted:
        world.close()
        raise
    return scenario, world, controller, plant, is_builtin(controller)


def friction_finding(m: dict, *, speed_mps: float, plant: str, controller: str = "dynamic-4ws") -> str:
    """One plain line when a constant speed asks more of the tyres than friction gives (the
    thesis's 50 kph u-turns): an off-road end is then the finding the scenario shows, not a
    broken install, and the speed profile is the option that completes it. '' otherwise."""
    if not m.get("beyond_friction_limit") or m.get("speed_profile") == "limit":
        return ""
    need = (f"at a constant {speed_mps:g} m/s this path needs {m['required_lateral_accel_mps2']:.2f} m/s² of "
            f"lateral acceleration, more than any tyre on this road gives (μg = {m['friction_limit_mps2']:.2f} m/s²)")
    if m["status"] in ("off_road", "diverged") or m.get("left_lane"):
        from rcvsim.inputs.scenario import CONTROLLER_NAMES

        blind = ("the MPC's bicycle model with its linear tyres cannot know it" if controller in CONTROLLER_NAMES
                 else "the controller holds the speed anyway")
        return (f"this is the expected finding, not a fault: {need}, and {blind}; --set speed_profile.kind=limit "
                f"slows the car where the path asks more than the tyres give and completes the run")
    if plant == "bicycle":
        return (f"note: {need}; the bicycle plant's linear tyres give it anyway, the MuJoCo car's do not "
                f"(--plant mujoco shows it, --set speed_profile.kind=limit avoids it)")
    return f"note: {need}; --set speed_profile.kind=limit slows the car where the path asks more than the tyres give"


def _print_summary(m: dict, *, scenario, controller: str, plant: str) -> None:
    from rcvsim.loop.metrics import CAPTURE_DEVIATION_M, CAPTURE_HOLD_S

    lane = (f"; LEFT ITS LANE at t = {m['left_lane_time_s']:.2f} s (ε > {m['lane_limit_m']:.2f} m)"
            if m.get("left_lane") else "")
    print(f"{scenario.name} · {controller} · {plant}: {m['status']} ({m['status_reason']}){lane}")
    finding = friction_finding(m, speed_mps=scenario.speed_mps, plant=plant, controller=controller)
    if finding:
        print(f"  {finding}")
    if scenario.tuning_source(controller) == "default":
        print("  tuning               default (assets/rcv/tuning.yaml; the scenario tunes none for this controller)")
    if m.get("path_conditioning") == "spline":
        source = ("estimated from the recording" if m.get("path_noise_source") == "auto"
                  else f"stated; the recording scatters by {m['path_noise_estimated_m']:.3f} m")
        print(f"  recorded path        spline fit for {m['path_noise_m']:.3f} m noise ({source}): residual rms "
              f"{m['path_fit_residual_rms_m']:.3f} m, max {m['path_fit_residual_max_m']:.3f} m; "
              f"max |κ| {m['path_max_abs_curvature_1pm']:.3f} 1/m; {m['path_length_m']:.1f} m long "
              f"(recorded polyline {m['path_recorded_length_m']:.1f} m){'; closed loop' if m['path_closed'] else ''}")
        faults = [f"{m[key]} {what}" for key, what in (
            ("path_outliers_dropped", "jumps dropped"), ("path_repeated_fixes", "repeated fixes dropped"),
            ("path_out_of_order_fixes", "out-of-order fixes re-placed"),
            ("path_stationary_fixes", "stationary fixes"), ("path_gaps", "gaps")) if m.get(key)]
        if m.get("path_gaps"):
            faults[-1] += f" (longest {m['path_largest_gap_m']:.1f} m)"
        if faults:
            print(f"  recording faults     {', '.join(faults)} (of {m['path_fixes']} fixes)")
        if m.get("path_total_climb_m") is not None:
            print(f"  recorded height      column {m['path_height_column']}: climbs {m['path_total_climb_m']:.1f} m "
                  f"in total, max grade {100 * m['path_max_grade']:.1f} % (height noise "
                  f"{m['path_elevation_noise_m']:.3f} m)")
    elif m.get("path_conditioning") == "thesis":
        print(f"  recorded path        thesis heading averaging: max |κ| {m['path_max_abs_curvature_1pm']:.3f} 1/m")
    print(f"  max deviation ε      {m['max_deviation_m']:.3f} m   (rms {m['rms_deviation_m']:.3f} m)")
    if scenario.start_lateral_offset_m or scenario.start_heading_offset_rad:
        after = m["max_deviation_after_capture_m"]
        value = "never captured" if after is None or math.isnan(after) else f"{after:.3f} m"
        print(f"  ε after capture      {value}   (once within "
              f"{CAPTURE_DEVIATION_M} m of the path for {CAPTURE_HOLD_S:g} s; thesis §4.7.3 quotes this)")
    print(f"  max |ay| (true)      {m['max_abs_ay_mps2']:.2f} m/s²")
    print(f"  max |v̇y| (thesis ay) {m['max_abs_vy_dot_mps2']:.2f} m/s²")
    print(f"  max |lateral jerk|   {m['max_abs_lat_jerk_mps3']:.2f} m/s³")
    verdict = "beyond the friction limit" if m["beyond_friction_limit"] else "within the friction limit"
    print(f"  path at {scenario.speed_mps:g} m/s needs {m['required_lateral_accel_mps2']:.2f} m/s² lateral; "
          f"μg = {m['friction_limit_mps2']:.2f} m/s²: {verdict}")
    if m.get("speed_profile") == "limit":
        verdict = ("beyond the friction limit" if m["profile_beyond_friction_limit"]
                   else "within the friction limit")
        print(f"  speed profile        limit: needs {m['profile_required_lateral_accel_mps2']:.2f} m/s² lateral "
              f"(cap {m['profile_lateral_accel_max_mps2']:.2f}), slowest {m['profile_min_speed_mps']:.2f} m/s, "
              f"jerk ≤ {m['profile_jerk_max_mps3']:.2f} m/s³: {verdict}")
    if "any_tyre_saturated" in m:
        worst = max(m["tyre_saturated_fraction"].values())
        print(f"  tyre saturation      {'yes' if m['any_tyre_saturated'] else 'no'} "
              f"(worst wheel saturated {100 * worst:.1f} % of steps)")
    st = m["solve_time_ms"]
    if m["steps"]:
        print(f"  controller step      median {st['median']:.2f} ms, p95 {st['p95']:.2f} ms, "
              f"max {st['max']:.2f} ms; QP failures {m['qp_failures']} "
              f"({m['fallbacks']} fallback steps)")
    else:
        print("  controller step      none (the run ended before its first step)")
    print(f"  simulated {m['simulated_time_s']:.1f} s at {m['realtime_factor']:.1f}x real time")

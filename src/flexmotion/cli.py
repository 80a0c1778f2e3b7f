"""The flexmotion command: plan, verify, compare and report moves of a flexible robot.

Commands
--------
``flexmotion plan CONFIG.toml --out DIR``
    Plan the move of the configuration, verify it, write the controller table (CSV and its
    JSON sidecar), the JSON summary, the figures, the comparison with the baselines,
    report.html and the animation into DIR.
``flexmotion compare CONFIG.toml --out DIR``
    Plan the move, then simulate it and the baselines (quintic, S-curve, ZV, ZVD) at the same
    duration with the ideal and the PD servo: tables (CSV, Markdown) and figures.
``flexmotion report DIR``
    Rebuild DIR/report.html from the files of a plan folder.
``flexmotion init DIR``
    Copy the example configurations and scripts into DIR to start from.
``flexmotion sweep CONFIG.toml --torque-rate A:B:N --out DIR``
    t_f against the torque-rate bound ū (N values from A to B N·m/s), a CSV and a plot.
``flexmotion check CONFIG.toml``
    Validate the configuration and the move's poses without solving.
``flexmotion relax CONFIG.toml --limits dx,dy [--duration S]``
    The elastic mode: how much each named limit must give for the move to be feasible.

Exit codes (scripts can rely on them): 0 success; 1 the solve or its verification failed;
2 bad input (configuration, unreachable or singular pose, bad arguments, an output directory
that cannot take the results); 130 interrupted (Ctrl-C): nothing written.
"""

from __future__ import annotations

import os
import signal
import sys


def _interrupted_at_start(signum, frame) -> None:  # pragma: no cover - timing
    os.write(2, b"interrupted; nothing written\n")
    os._exit(130)


# Ctrl-C while the command starts (imports take ~0.1–1 s), before main() takes over: the
# same one line and exit code as later, not a traceback. Only when run as the command.
_AS_COMMAND = os.path.basename(sys.argv[0]) in ("flexmotion", "cli.py", "-m")
if _AS_COMMAND:
    signal.signal(signal.SIGINT, _interrupted_at_start)
    from flexmotion.allocator import keep_freed_memory

    keep_freed_memory()  # the command's own process: reuse freed memory (flexmotion.allocator)

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import math  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

from flexmotion import __version__  # noqa: E402
from flexmotion.errors import (  # noqa: E402
    ConfigError,
    FlexmotionError,
    ModelError,
    SolveError,
    catch_interrupts,
    interrupted,
)

__all__ = ["EXIT_FAILED", "EXIT_INPUT", "EXIT_INTERRUPTED", "EXIT_OK", "main"]

EXIT_OK = 0  # planned and verified
EXIT_FAILED = 1  # the solve or the verification failed
EXIT_INPUT = 2  # bad configuration, pose or arguments
EXIT_INTERRUPTED = 130  # Ctrl-C (128 + SIGINT, as a shell reports it)
SWEEP_MAX_POINTS = 1000  # a sweep point is a full plan (seconds each): more is a typo
UNIT_CHOICES = ("si", "mm_deg")  # flexmotion.planning.table.UNIT_SYSTEMS, without its imports
#: Wall-time limit (s) of each IPOPT solve of `plan`, `sweep` and `relax` when the
#: configuration sets none (`solver.ipopt.max_wall_time`): the refined paper case solves in
#: ~10 s per NLP; a solve still running after 10 minutes is stuck, not slow.
DEFAULT_MAX_WALL_TIME = 600.0


class _ArgumentParser(argparse.ArgumentParser):
    """argparse that raises instead of exiting, so ``main`` returns the exit code."""

    def error(self, message: str):
        raise ConfigError(f"{self.prog}: {message}")


def _parser() -> argparse.ArgumentParser:
    parser = _ArgumentParser(prog="flexmotion", description=__doc__.split("\n")[0],
                             epilog="Exit codes: 0 success; 1 the solve or its verification "
                             "failed; 2 bad input.")
    parser.add_argument("--version", action="version", version=f"flexmotion {__version__}")
    verbosity = argparse.ArgumentParser(add_help=False)
    group = verbosity.add_mutually_exclusive_group()
    group.add_argument("-q", "--quiet", action="store_true",
                       help="print nothing but errors")
    group.add_argument("-v", "--verbose", action="store_true",
                       help="also print IPOPT's iteration log")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_ArgumentParser)

    plan = commands.add_parser("plan", parents=[verbosity], help="plan, verify and write a move")
    plan.add_argument("config", type=Path, help="TOML configuration")
    plan.add_argument("--out", type=Path, required=True, help="output directory")
    plan.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    plan.add_argument("--no-animation", action="store_true", help="skip the GIF animation")
    plan.add_argument("--no-report", action="store_true",
                      help="skip the comparison with the baselines and report.html")
    plan.add_argument("--units", choices=UNIT_CHOICES, default="si",
                      help="units of the controller table (default si: m, rad, s, N·m)")

    compare = commands.add_parser("compare", parents=[verbosity],
                                  help="the plan against the baselines at the same duration")
    compare.add_argument("config", type=Path, help="TOML configuration")
    compare.add_argument("--out", type=Path, required=True, help="output directory")

    report = commands.add_parser("report", parents=[verbosity],
                                 help="rebuild report.html from a plan's output folder")
    report.add_argument("directory", type=Path, metavar="DIR", help="a `flexmotion plan` --out")

    init = commands.add_parser("init", parents=[verbosity],
                               help="copy the example configurations and scripts into DIR")
    init.add_argument("directory", type=Path, metavar="DIR", help="where to put them")
    init.add_argument("--force", action="store_true", help="overwrite files already there")

    sweep = commands.add_parser("sweep", parents=[verbosity], help="t_f against ū")
    sweep.add_argument("config", type=Path, help="TOML configuration")
    sweep.add_argument("--torque-rate", required=True, metavar="A:B:N",
                       help="torque-rate bounds ū from A to B N·m/s (link side), N values")
    sweep.add_argument("--out", type=Path, required=True, help="output directory")

    check = commands.add_parser("check", parents=[verbosity], help="validate a configuration")
    check.add_argument("config", type=Path, help="TOML configuration")

    relax = commands.add_parser("relax", parents=[verbosity],
                                help="how much limits must give for the move to be feasible")
    relax.add_argument("config", type=Path, help="TOML configuration")
    relax.add_argument("--limits", default="dx,dy", metavar="A,B",
                       help="limits given slack: torque, torque_rate, speed, stress, dx, dy "
                            "(default dx,dy)")
    relax.add_argument("--duration", type=float, default=None, metavar="S",
                       help="fixed move duration (s); default the objective's, else free time")

    from flexmotion.batch import cli as batch_cli  # its own options, exit codes and output

    batch_cli.add_parser(commands)
    return parser


def parse_range(text: str) -> tuple[float, float, int]:
    """Parse ``A:B:N`` into (A, B, N) with 0 < A ≤ B < inf and 1 ≤ N ≤ SWEEP_MAX_POINTS."""
    parts = text.split(":")
    try:
        low, high, count = float(parts[0]), float(parts[1]), int(parts[2])
        if len(parts) != 3:
            raise ValueError
    except (ValueError, IndexError):
        raise ConfigError(
            f"`--torque-rate` must be A:B:N (e.g. 5000:40000:8), got {text!r}"
        ) from None
    if not (0 < low <= high < math.inf and 1 <= count <= SWEEP_MAX_POINTS
            and (count > 1 or low == high)):
        raise ConfigError(
            f"`--torque-rate` {text!r}: need 0 < A ≤ B < inf (N·m/s) and 1 ≤ N ≤ "
            f"{SWEEP_MAX_POINTS} (N = 1 only if A = B)"
        )
    return low, high, count


class _Printer:
    """Progress and results on stdout, errors on stderr, per the verbosity flags."""

    def __init__(self, *, quiet: bool, verbose: bool) -> None:
        self.quiet, self.verbose = quiet, verbose

    def __call__(self, message: str) -> None:
        if not self.quiet:
            print(message, flush=True)


def main(argv: list[str] | None = None) -> int:
    """Run the ``flexmotion`` command line; return the exit code.

    Every error ends in one line on stderr, never a traceback: ``error: …`` (exit 2) for
    bad input, ``failed: …`` (exit 1) for a failed solve, ``interrupted; nothing written``
    (exit 130) for Ctrl-C.
    """
    previous = signal.getsignal(signal.SIGINT)
    if _AS_COMMAND:
        _import_engine(sys.argv[1:] if argv is None else argv)
    catch_interrupts()
    try:
        with warnings.catch_warnings():
            # A unit slip in robot parameters read from a file is refused, not warned: a
            # modulus in GPa or a length in mm gives runs that do not end (docs/hardening.md).
            warnings.filterwarnings("error", message=r"RobotParameters\.", category=UserWarning)
            code = _run(argv)
        if code == EXIT_INTERRUPTED and _AS_COMMAND:  # a batch, interrupted, kept its moves
            _exit_interrupted()
        return code
    except KeyboardInterrupt:
        print("interrupted; nothing written", file=sys.stderr)
        if _AS_COMMAND:
            _exit_interrupted()
        return EXIT_INTERRUPTED
    finally:
        if signal.getsignal(signal.SIGINT) is not previous and previous is not None:
            signal.signal(signal.SIGINT, previous)


#: What a command imports anyway, with the C extensions (NumPy, SciPy, CasADi; Matplotlib and
#: Pillow for the commands that draw): imported first, while Ctrl-C still ends the start-up at
#: once (exit 130). A KeyboardInterrupt raised inside an extension's initialisation left it
#: half-imported: an ImportError, then C++'s abort (exit −6) instead of the one line and 130.
ENGINE_MODULES = ("flexmotion.planning", "flexmotion.planning.run")
DRAWING_MODULES = ("flexmotion.report.plan_figures", "flexmotion.report.animation")
DRAWING_COMMANDS = ("plan", "compare", "report", "batch")


def _import_engine(argv) -> None:  # pragma: no cover - the command's own start-up
    """Import the modules the command will need, unless only help or the version is asked."""
    import importlib

    words = [str(a) for a in argv]
    if any(w in ("-h", "--help", "--version") for w in words):
        return
    command = next((w for w in words if not w.startswith("-")), None)
    drawing = DRAWING_MODULES if command in DRAWING_COMMANDS else ()
    for name in (*ENGINE_MODULES, *drawing):
        importlib.import_module(name)


def _exit_interrupted() -> None:  # pragma: no cover - the command's own exit
    """Exit 130 now. CPython remembers a KeyboardInterrupt that passed through C code (here
    CasADi's) and, at exit, kills the process with SIGINT instead of returning 130, even
    though it was handled; the exit handlers run first, as in a normal exit."""
    import atexit

    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(EXIT_INTERRUPTED)


def _run(argv: list[str] | None) -> int:
    try:
        args = _parser().parse_args(argv)
    except ConfigError as exc:
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_INPUT
    printer = _Printer(quiet=getattr(args, "quiet", False), verbose=getattr(args, "verbose", False))
    try:
        if args.command == "batch":
            from flexmotion.batch import cli as batch_cli

            code = batch_cli.run(args)
        elif args.command == "plan":
            code = _plan(args, printer)
        elif args.command == "sweep":
            code = _sweep(args, printer)
        elif args.command == "relax":
            code = _relax(args, printer)
        elif args.command in _COMMANDS:
            code = _COMMANDS[args.command](args, printer)
        else:
            code = _check(args, printer)
    except (ConfigError, ModelError) as exc:
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_INPUT
    except UserWarning as exc:  # a unit slip turned into an error above
        print(f"error: {_one_line(exc)} (refused in a configuration)", file=sys.stderr)
        return EXIT_INPUT
    except (SolveError, FlexmotionError) as exc:
        print(f"failed: {_one_line(exc)}", file=sys.stderr)
        return EXIT_FAILED
    except OSError as exc:  # the disk filled up or went read-only while writing
        where = f" {exc.filename!r}" if exc.filename else ""
        print(f"error: cannot write{where}: {exc.strerror or exc} (nothing written)",
              file=sys.stderr)
        return EXIT_INPUT
    except (ArithmeticError, RecursionError, MemoryError, ValueError) as exc:
        # inputs the checks let through but the model cannot evaluate (an overflow, a
        # non-finite state of a move passing too near a singularity)
        print(f"error: the input cannot be evaluated ({type(exc).__name__}: "
              f"{_one_line(exc)}); check the configuration's numbers and that the move "
              "stays away from singular poses", file=sys.stderr)
        return EXIT_INPUT
    except Exception as exc:  # noqa: BLE001 - a bug: still one line, never a traceback
        print(f"failed: unexpected {type(exc).__name__}: {_one_line(exc)} (please report "
              "it with the configuration)", file=sys.stderr)
        return EXIT_FAILED
    if interrupted():  # a Ctrl-C that CasADi or a library swallowed
        raise KeyboardInterrupt
    return code


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _load_plan_config(path: Path):
    """The configuration, checked to fit (NLP size) and with the default wall-time limit."""
    from flexmotion.planning import load_config
    from flexmotion.planning.budget import check_nlp_budget

    config = load_config(path)
    check_nlp_budget(config)
    solver = config.solver
    if "max_wall_time" not in dict(solver.ipopt):
        solver = dataclasses.replace(
            solver, ipopt=(*solver.ipopt, ("max_wall_time", DEFAULT_MAX_WALL_TIME)))
        config = dataclasses.replace(config, solver=solver)
    return config


def _check(args, printer: _Printer) -> int:
    from flexmotion.planning import setup_from_config

    config = _load_plan_config(args.config)
    setup = setup_from_config(config)
    setup.check_move(config.move)
    printer(f"{args.config}: valid; move of {1e3 * config.move.distance:.3f} mm is reachable")
    return EXIT_OK


def _plan(args, printer: _Printer) -> int:
    from flexmotion.planning import setup_from_config, write_plan
    from flexmotion.planning.diagnose import plan_with_retries
    from flexmotion.planning.run import check_plan_output

    config = _load_plan_config(args.config)
    check_plan_output(args.out)  # before any solve: a bad --out fails in milliseconds
    planner = setup_from_config(config, verbose=args.verbose)
    # A restoration failure or iteration limit is retried from other quintic guesses.
    result = plan_with_retries(planner, config.move, progress=printer)
    if interrupted():  # Ctrl-C during a solve that the planner took for a failure
        raise KeyboardInterrupt
    robust = None
    if config.robust is not None and result.nlp_success:  # [robust]: plan for every model
        from flexmotion.planning import robust_outputs

        robust = robust_outputs.plan_robust(config, planner, result, progress=printer)
        result = robust.plan
    output = config.output
    out = write_plan(result, args.out, rate_hz=output.rate_hz,
                     figures=output.figures and not args.no_figures,
                     animation=output.animation and not args.no_animation,
                     exaggeration=output.exaggeration, fps=output.fps, progress=printer,
                     units=args.units, comparison=not args.no_report,
                     report=not args.no_report)
    if robust is not None:
        out += robust_outputs.finish_robust(config, planner, robust, args.out,
                                            figures=output.figures and not args.no_figures,
                                            progress=printer)
        if not args.no_report and result.success:  # the report with the robustness curves
            from flexmotion.report.html import write_report

            write_report(args.out)
    printer(result.summary_text())
    printer(f"wrote {', '.join(p.name for p in out)} to {out[0].parent if out else args.out}")
    if not result.success or (robust is not None and not robust.success):
        reason = result.failure_reason() or robust.failure_reason()
        print(f"failed: {reason}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _relax(args, printer: _Printer) -> int:
    from flexmotion.planning import setup_from_config
    from flexmotion.planning.diagnose import RELAXABLE, elastic_limits

    config = _load_plan_config(args.config)
    planner = setup_from_config(config, verbose=args.verbose)
    names = tuple(n.strip() for n in args.limits.split(",") if n.strip())
    elastic = elastic_limits(planner, config.move, relax=names, duration=args.duration)
    if not elastic.success:
        print(f"failed: the elastic problem did not converge ({elastic.solution.status}): "
              f"{elastic.solution.message}", file=sys.stderr)
        return EXIT_FAILED
    printer(f"needed relaxation: {elastic.summary()}")
    relaxed = elastic.relaxed_limits()
    printer("[limits]  # with 1 % margin")
    for key in dict.fromkeys(RELAXABLE[n] for n in names):
        printer(f"{key} = {getattr(relaxed, key)!r}")
    return EXIT_OK


def _sweep(args, printer: _Printer) -> int:
    from flexmotion.outdir import check_output_directory
    from flexmotion.planning import sweep_torque_rate, write_sweep

    low, high, count = parse_range(args.torque_rate)
    config = _load_plan_config(args.config)
    check_output_directory(args.out)
    sweep = sweep_torque_rate(config, low=low, high=high, count=count, progress=printer)
    out = write_sweep(sweep, args.out)
    printer(f"wrote {', '.join(p.name for p in out)} to {args.out}")
    if not all(sweep.success):
        failed = [f"{u:g}" for u, ok in zip(sweep.torque_rate, sweep.success, strict=True)
                  if not ok]
        print(f"failed: no verified plan for ū = {', '.join(failed)} N·m/s", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _compare(args, printer: _Printer) -> int:
    from flexmotion.outdir import check_output_directory
    from flexmotion.planning import load_config, setup_from_config
    from flexmotion.planning.diagnose import plan_with_retries
    from flexmotion.planning.outputs import AtomicOutput, write_json
    from flexmotion.report.plan_report import write_comparison
    from flexmotion.sim.compare import compare_plan

    config = load_config(args.config)
    check_output_directory(args.out)  # before any solve
    planner = setup_from_config(config, verbose=args.verbose)
    result = plan_with_retries(planner, config.move, progress=printer)
    printer(result.summary_text())
    if not result.success:
        print(f"failed: {result.failure_reason()}", file=sys.stderr)
        return EXIT_FAILED
    printer(f"simulating the plan and the baselines at t_f = {1e3 * result.t_f:.3f} ms")
    comparison = compare_plan(result)
    with AtomicOutput(args.out) as output:
        write_json(output.path("summary.json"), result.summary())
        write_comparison(output, comparison)
    printer(comparison.markdown())
    printer(f"wrote {', '.join(p.name for p in output.written)} to {args.out}")
    return EXIT_OK


def _report(args, printer: _Printer) -> int:
    from flexmotion.report.html import write_report

    printer(f"wrote {write_report(args.directory)}")
    return EXIT_OK


def _init(args, printer: _Printer) -> int:
    from flexmotion.examples import copy_examples

    written = copy_examples(args.directory, overwrite=args.force)
    printer(f"wrote {', '.join(p.name for p in written)} to {args.directory}; try "
            f"`flexmotion plan {args.directory / 'paper_case.toml'} --out out`")
    return EXIT_OK


_COMMANDS = {"compare": _compare, "report": _report, "init": _init}


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

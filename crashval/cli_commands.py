"""The `crashval` command's parser and its commands: each parses, calls crashval's API and
prints what it returned (crashval.cli: the entry point, the Ctrl-C and the terminal)."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

import crashval
from crashval import cli_detect, cli_teach, cli_validation
from crashval.comparisons.files import REPORTS, check_out, default_out, output_file, output_folder
from crashval.comparisons.regression import BaselineError, NotFinished
from crashval.comparisons.render.summary import scenario_line, table, tables, verdict
from crashval.comparisons.studies.calibrate import KEYS as CALIBRATION_KEYS
from crashval.comparisons.studies.calibrate import parse_targets
from crashval.engines import default_runs, forget_external, study_runs
from crashval.reference import DEFAULT_METHOD, ModelError, load_file, load_preset, method_names, preset_names


def _progress(text: str) -> None:
    """Progress lines go to stderr, so stdout holds only the tables."""
    print(text, file=sys.stderr, flush=True)


class BadInput(Exception):
    """Input that exits 2 with its one-line message."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, not argparse's usage block
        raise BadInput(message)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="crashval", description="Cross-engine verification of lumped-mass crash models.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def command(name: str, text: str, out: str = "output folder (default: reports/<scenario name>)", scenario=True):
        c = sub.add_parser(name, help=text)
        c.add_argument("--engines-file", help="TOML defining external programs [engines.NAME], run as "
                       "external:NAME (docs/how-to/external-program.md)")
        c.add_argument("--trust-engines-file", action="store_true", help="also define the programs of the "
                       "engines.toml beside the scenario file (never read unasked: a scenario may come from anyone)")
        if scenario:
            c.add_argument("scenario", nargs="?", help="scenario TOML file (default: --preset seed)")
            c.add_argument("--preset", help=f"a shipped scenario: {', '.join(preset_names())}")
        c.add_argument("--out", help=out)
        if "folder" in out:
            c.add_argument("--force", action="store_true", help="write into a folder that holds files crashval did "
                           "not write (only crashval's own files there are replaced)")
        return c

    def listed(text: str) -> list[str]:
        if not text.strip(","):
            raise argparse.ArgumentTypeError("give at least one run name (leave the option out for the default)")
        return text.split(",")

    run = command("run", "run a scenario on the reference and the engines, and compare")
    run.add_argument("--engines", type=listed, help=f"comma-separated runs (default: {','.join(default_runs())}); "
                                                    "the reference always runs")
    run.add_argument("--method", default=DEFAULT_METHOD,
                     help=f"the reference's method: {', '.join(method_names())} (default {DEFAULT_METHOD})")
    run.add_argument("--rtol", type=float, help="an adaptive method's relative tolerance (dopri5, bs32; default 1e-6)")
    run.add_argument("--atol", type=float, help="its absolute tolerance, m and m/s (default 1e-3 x rtol)")
    run.add_argument("--allow-unstable", action="store_true", help="run a step above the stability limit anyway "
                     "(for teaching): the divergence is detected and reported")
    converge = command("converge", "step sweep against the exact solution: orders, GCI, work-precision, energy; "
                                   "writes convergence.json and methods.html")
    converge.add_argument("--runs", type=listed, help=f"comma-separated runs (default: {', '.join(study_runs())})")
    converge.add_argument("--steps", help="comma-separated steps in s (default: the scenario's step and 5 "
                                          "doublings; at least 3)")
    command("stability", "predicted and observed stability limits; writes stability.json")
    base = command("baseline", "write a regression baseline (metrics JSON, 10 kHz history CSVs)",
                   "baseline folder (default: reports/baselines/<scenario name>)")
    base.add_argument("--engines", type=listed, help="comma-separated runs (default: the run command's)")
    check = command("check", "run a baseline's scenario and runs, and compare with the baseline",
                    "folder for the new run's report (default: reports/check-<scenario name>)", scenario=False)
    check.add_argument("baseline", help="a folder `crashval baseline` wrote")
    check.add_argument("--scenario", help="check this scenario file (the model as it now stands) instead")
    check.add_argument("--tolerances", help="TOML overriding the default tolerances")
    check.add_argument("--junit", help="write JUnit XML here")
    check.add_argument("--summary", help="write the Markdown summary here (e.g. $GITHUB_STEP_SUMMARY)")
    cal = command("calibrate", "find the factors on chosen parameters that give target metrics (reference), "
                               "write the scenario, verify it on the engines",
                  "calibrated scenario file (default: reports/<name>-calibrated.toml)")
    cal.add_argument("--target", action="append", default=[], help="METRIC=VALUE, repeatable")
    cal.add_argument("--vary", action="append", default=[], help=f"a key to scale, repeatable: "
                     f"{', '.join(CALIBRATION_KEYS)}; KEY@A:B scales segments A to B-1 alone (0 the front)")
    sw = command("sweep", "run variants of a scenario over a grid or a Latin hypercube (reference batch kernel), "
                          "stored in SQLite; resumable", "folder for the database and the report "
                          "(default: reports/<name>-sweep)")
    sw.add_argument("--vary", action="append", default=[],
                    help="KEY=START:STOP:COUNT (set) or KEY*=START:STOP:COUNT (a factor), repeatable")
    sw.add_argument("--sample", default="grid", help="grid (default), lhs:N, or a design for sensitivity indices: "
                    "saltelli:N (Sobol' S1 and ST, N a power of 2) or morris:N (screening)")
    sw.add_argument("--engines", type=listed, help="runs for --verify (default: the run command's, less the "
                                                   "reference)")
    sw.add_argument("--verify", type=int, default=0, help="also run N variants spread over the space on the engines")
    sw.add_argument("--db", help="SQLite file (default: OUT/sweep.sqlite)")
    sw.add_argument("--csv", help="also export every row to this CSV file")
    sw.add_argument("--dask", help="a Dask scheduler address, or local (a LocalCluster on this machine)")
    sw.add_argument("--chunk", type=int, default=500, help="variants per batch call and per transaction (default 500)")
    sw.add_argument("--all-metrics", action="store_true", help="also the CFC-filtered peaks and the OLC in the batch "
                    "kernel (keeps three histories; about 20 ms more a variant)")
    cli_validation.add(command), cli_teach.add(command), cli_detect.add(command, listed)
    sub.add_parser("report", help="rebuild index.html and its figures from a finished run").add_argument("results_dir")
    sub.add_parser("presets", help="list the shipped scenarios")
    return p


def _model(args: argparse.Namespace) -> crashval.Model:
    if args.scenario and args.preset:
        raise BadInput("give a scenario file or --preset, not both")
    if hasattr(args, "engines_file"):
        crashval.define_engines(args.engines_file, beside=args.scenario if args.trust_engines_file else None)
    return load_file(args.scenario) if args.scenario else load_preset(args.preset or "seed")


def _out(args: argparse.Namespace, default: Path) -> Path:
    check_out(out := output_folder(args.out, default), args.force)
    return out


def cmd_run(args: argparse.Namespace, command: str) -> int:
    model = crashval.check_step(_model(args), args.allow_unstable)
    out = _out(args, default_out(model.name))
    results = crashval.run(model, args.engines, args.method, allow_unstable=args.allow_unstable, progress=_progress,
                           command=command, rtol=args.rtol, atol=args.atol)
    _progress("writing the report ...")
    index = results.write(out, force=args.force)
    print(f"# crashval: {model.name}\n\n{scenario_line(results)}\n\n{tables(results)}")
    print(f"Wrote {out / 'results.json'}, {out / 'summary.md'}, {out / 'trajectories.npz'} and {index}")
    return 0 if results.ok else 1


def cmd_converge(args: argparse.Namespace, command: str) -> int:
    out = _out(args, default_out((model := _model(args)).name))
    result = crashval.converge(model, args.runs, args.steps, out, _progress, args.force)
    print(result.order_table())
    print(f"Wrote {out / 'convergence.json'}, {out / 'stability.json'} and {result.page} in {result.seconds:.1f} s")
    return 0


def cmd_stability(args: argparse.Namespace, command: str) -> int:
    result = crashval.stability(model := _model(args), _out(args, default_out(model.name)), args.force)
    return print(f"{result.table()}\nWrote {result.path}") or 0


def cmd_baseline(args: argparse.Namespace, command: str) -> int:
    model = _model(args)
    out = _out(args, default_out(model.name, under=REPORTS / "baselines"))
    try:
        results = crashval.baseline(model, args.engines, out, _progress, args.force)
    except NotFinished as exc:
        print(f"crashval: {exc}", file=sys.stderr)
        return 1
    print(f"Wrote the baseline of {', '.join(results.runs)} on {model.name} to {out}")
    return 0


def cmd_check(args: argparse.Namespace, command: str) -> int:
    output_file(args.junit, "--junit"), output_file(args.summary, "--summary")
    result = crashval.check(args.baseline, args.scenario, args.tolerances, _progress, command, args.out, args.force,
                            args.engines_file, args.trust_engines_file)
    index = result.write(args.out, args.junit, args.summary, args.force)
    print(result.markdown())
    print(f"Wrote {index}" + "".join(f", {p}" for p in (args.junit, args.summary) if p))
    return 0 if result.ok else 1


def cmd_calibrate(args: argparse.Namespace, command: str) -> int:
    model = _model(args)
    out = Path(args.out) if args.out else default_out(model.name, suffix="-calibrated.toml")
    result = crashval.calibrate(model, parse_targets(args.target), args.vary, out, progress=_progress)
    print(table(["key", "factor on the scenario's value"], [[k, f"x {f:.6g}"] for k, f in result.factors.items()]))
    rows = [[m, f"{t:g}", f"{result.metrics[m]:.6g}", f"{100 * (result.metrics[m] / t - 1):+.3f} %",
             "met" if result.met[m] else "NOT met"] for m, t in result.targets.items()]
    print("\n" + table(["metric", "target", "calibrated", "difference", "within 1 %"], rows) + "\n")
    print(f"Wrote {out} ({result.evaluations} reference runs)")
    print(verdict(result.verification) if result.all_met else
          "Not every target is met: the best the varied keys reach is above.")
    return 0 if result.ok else 1


def cmd_sweep(args: argparse.Namespace, command: str) -> int:
    result = crashval.sweep(_model(args), args.vary, args.sample, out=args.out, db=args.db, csv=args.csv,
                            dask=args.dask, chunk_size=args.chunk, all_metrics=args.all_metrics, count=args.verify,
                            runs=args.engines, command=command, force=args.force)
    c = result.counts
    print(f"{c['variants']} variants ({c['computed']} computed now), "
          + ", ".join(f"{k}: {v}" for k, v in c.items() if k not in ("variants", "computed"))
          + f"; wrote {result.db}" + (f" and {result.csv}" if result.csv else ""))
    if result.sensitivity is not None:
        print(table(result.sensitivity.headers(), result.sensitivity.table_rows()))
    print((result.verification.text() + "\n" if result.verification else "") + f"Wrote {result.index}")
    return 0 if result.ok else 1


def cmd_report(args: argparse.Namespace, command: str) -> int:
    return print(f"Wrote {crashval.report(args.results_dir, _progress)}") or 0


def cmd_presets(args: argparse.Namespace, command: str) -> int:
    width = max(map(len, preset_names()))
    print("\n".join(f"{name:{width}s}  {load_preset(name).description}" for name in preset_names()))
    return 0


COMMANDS = {"run": cmd_run, "report": cmd_report, "presets": cmd_presets, "converge": cmd_converge, "sweep": cmd_sweep,
            "stability": cmd_stability, "baseline": cmd_baseline, "check": cmd_check,
            "calibrate": cmd_calibrate,
            **cli_validation.commands(_model, _progress), **cli_teach.commands(_model, _progress),
            **cli_detect.commands(_model, _progress, _out)}


def dispatch(argv: list[str]) -> int:
    """Parse `argv`, run its command, and return its exit code; bad input is one line on
    stderr and 2. Only the programs this command line defines exist for it (an earlier
    in-process command's --engines-file defines nothing here)."""
    forget_external()
    try:
        args = _parser().parse_args(argv)
        # A file name's byte that is not UTF-8 reaches argv as a lone surrogate, which no
        # UTF-8 file (summary.md, the report) can hold: the recorded command escapes it.
        command = ("crashval " + shlex.join(argv)).encode("utf-8", "backslashreplace").decode("utf-8")
        return COMMANDS[args.command](args, command)
    except (BadInput, ModelError, BaselineError) as exc:
        print(f"crashval: error: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        raise
    except OSError as exc:  # a place the checks above could not foresee (a full disk, /proc)
        where = exc.filename or "output"
        print(f"crashval: error: {_one_line(f'{where}: {exc.strerror or exc}')}", file=sys.stderr)
        return 2


def _one_line(text: str) -> str:
    """An error as one line: a newline in a path the user gave is shown as \\n."""
    return text.replace("\r", "\\r").replace("\n", "\\n")

"""The `crashval` command.

    crashval run [SCENARIO.toml | --preset NAME] [--engines NAME,...] [--out DIR] [--allow-unstable]
    crashval report RESULTS_DIR
    crashval presets

Exit codes: 0 every run within tolerance, 1 a difference outside tolerance (or a run that
diverged or failed), 2 bad input (one line on stderr naming the field, nothing written).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import tempfile
from pathlib import Path

import engines
from reference import Model, ModelError, load_file, load_preset, preset_names, stable_step

from reference.trajectory import load as load_trajectories
from reference.trajectory import save as save_trajectories

from . import report, summary
from .runs import run_all, run_names

TRAJECTORIES = "trajectories.npz"


class BadInput(Exception):
    """Input that exits 2 with its one-line message."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, not argparse's usage block
        raise BadInput(message)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="crashval", description="Cross-engine verification of lumped-mass crash models.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser("run", help="run a scenario on the reference and the engines, and compare")
    run.add_argument("scenario", nargs="?", help="scenario TOML file (default: --preset seed)")
    run.add_argument("--preset", help=f"a shipped scenario: {', '.join(preset_names())}")
    run.add_argument("--engines", help=f"comma-separated runs (default: {','.join(engines.DEFAULT_RUNS)}); "
                                       "the reference always runs")
    run.add_argument("--out", help="output folder (default: reports/<scenario name>)")
    run.add_argument("--allow-unstable", action="store_true",
                     help="run a step above the stability limit anyway (for teaching): the divergence "
                          "is detected and reported")
    report = sub.add_parser("report", help="rebuild index.html and its figures from a finished run")
    report.add_argument("results_dir", help="a folder `crashval run` wrote")
    sub.add_parser("presets", help="list the shipped scenarios")
    return p


def _model(args: argparse.Namespace) -> Model:
    if args.scenario and args.preset:
        raise BadInput("give a scenario file or --preset, not both")
    model = load_file(args.scenario) if args.scenario else load_preset(args.preset or "seed")
    limit = stable_step(model)
    if model.step > limit and not args.allow_unstable:
        raise ModelError("time.step", f"{model.step:g} s is above the stability limit {limit:.6g} s of "
                         "semi-implicit Euler (2 / omega_max, the wall spring included); allowed: "
                         f"0 < step <= {limit:.6g} s, or pass --allow-unstable to watch it diverge")
    return model


def _write_atomically(folder: Path, files: dict[str, str]) -> None:
    """Write every file or none: each goes to a temporary name first, then is renamed."""
    folder.mkdir(parents=True, exist_ok=True)
    staged = []
    try:
        for name, text in files.items():
            fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{name}.")
            with os.fdopen(fd, "w") as f:
                f.write(text)
            os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; reports are for sharing
            staged.append((tmp, folder / name))
        for tmp, final in staged:
            os.replace(tmp, final)
    finally:
        for tmp, _ in staged:
            if os.path.exists(tmp):
                os.unlink(tmp)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def cmd_run(args: argparse.Namespace, argv: list[str] | None = None) -> int:
    model = _model(args)
    try:
        names = run_names(args.engines.split(",") if args.engines else None)
    except engines.UnknownRun as exc:
        raise BadInput(f"--engines: {exc}") from None
    out = Path(args.out) if args.out else Path("reports") / model.name
    if out.exists() and not out.is_dir():
        raise BadInput(f"--out: {out} exists and is not a folder")
    progress = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731
    results, trajectories = run_all(model, names, progress=progress)
    results["command"] = "crashval " + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    text = summary.markdown(results, results["command"])
    _write_atomically(out, {"results.json": json.dumps(results, indent=2) + "\n", "summary.md": text})
    save_trajectories(out / TRAJECTORIES, trajectories)
    progress("writing the report ...")
    index = report.build(results, trajectories, out)
    print(f"# crashval: {model.name}\n\n{summary.scenario_line(results)}\n")
    print(summary.tables(results))
    print(f"Wrote {out / 'results.json'}, {out / 'summary.md'}, {out / TRAJECTORIES} and {index}")
    return 0 if results["ok"] else 1


def cmd_report(args: argparse.Namespace) -> int:
    folder = Path(args.results_dir)
    for name in ("results.json", TRAJECTORIES):
        if not (folder / name).is_file():
            raise BadInput(f"results_dir: {folder} has no {name} (a folder that `crashval run` wrote is needed)")
    try:
        results = json.loads((folder / "results.json").read_text())
        trajectories = load_trajectories(folder / TRAJECTORIES)
        missing = set(results["runs"]) - set(trajectories)
    except (ValueError, KeyError, OSError) as exc:
        raise BadInput(f"results_dir: {folder} holds an unreadable run ({type(exc).__name__}: {exc})") from None
    if missing:
        raise BadInput(f"results_dir: {TRAJECTORIES} lacks the runs {', '.join(sorted(missing))}")
    print(f"Wrote {report.build(results, trajectories, folder)}")
    return 0


def cmd_presets(args: argparse.Namespace) -> int:
    for name in preset_names():
        print(f"{name:12s} {load_preset(name).description}")
    return 0


def main(argv: list[str] | None = None) -> int:
    try:
        args = _parser().parse_args(argv)
        if args.command == "run":
            return cmd_run(args, argv)
        return {"report": cmd_report, "presets": cmd_presets}[args.command](args)
    except (BadInput, ModelError) as exc:
        print(f"crashval: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

"""The `crashval validate` and `crashval fit` commands: parse, call the API, print.

    crashval validate TEST [SCENARIO.toml | --preset NAME] [--mass-kg M --speed-kmh V]
                      [--engine-mass I] [--threshold R] [--u-speed-kmh U] [--u-mass-kg U]
                      [--u-barrier-pct U] [--out DIR] [--force]
    crashval fit TEST [SCENARIO.toml | --preset NAME] --vary KEY [...] [--mass-kg M --speed-kmh V]
                 [--engine-mass I] [--starts N] [--fit-on CHANNEL,...] [--sensitivity N] [--out FILE]
    crashval fit TEST --direct [--out FILE]   two masses on the test's own force-crush curve
TEST: a shipped test (nhtsa-10146), an NHTSA folder or archive (EV5 + ASCII), or a CSV pulse
(t_s,accel_g or t_s,accel_mps2) with --mass-kg and --speed-kmh. Exit 0 when every held
rating meets its threshold, 1 otherwise, 2 for bad input.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import crashval
from crashval import ModelError
from crashval.comparisons.files import check_out, default_out, output_folder
from crashval.comparisons.render.summary import table
from crashval.comparisons.validation import uncertainty
from crashval.comparisons.validation.fit import KEYS as FIT_KEYS
from crashval.comparisons.validation.fit import STARTS as FIT_STARTS
from crashval.comparisons.validation.page import RATING_HEADERS, ratings_rows
from crashval.comparisons.validation.testdata import SHIPPED
from crashval.comparisons.validation.validate import MEASURE_HEADERS, THRESHOLD, table_rows


def add(command: Callable[..., argparse.ArgumentParser]) -> None:
    """The two commands, on the main parser's `command(name, help, out, scenario)` helper."""
    for name, text, out in (
            ("validate", "hold a model against a physical crash test (run at its mass and speed): overlays, "
                         "ISO/TS 18571 ratings, measures", "output folder (default: reports/validation/<test>-<model>)"),
            ("fit", "fit a model's parameters to a crash test's whole histories, and write the fitted scenario",
             "fitted scenario file (default: reports/<name>-fitted.toml)")):
        c = command(name, text, out, scenario=False)
        c.add_argument("test", help=f"a shipped test ({', '.join(SHIPPED)}), an NHTSA folder or archive, or PULSE.csv")
        c.add_argument("scenario", nargs="?", help="the car, a scenario TOML file (or --preset NAME)")
        c.add_argument("--preset", help="a shipped scenario (crashval presets)")
        c.add_argument("--mass-kg", type=float, help="the test mass, for a CSV pulse (kg)")
        c.add_argument("--speed-kmh", type=float, help="the closing speed, for a CSV pulse (km/h)")
        c.add_argument("--engine-mass", type=int, help="the model's engine mass (index, 0 the front), rated "
                                                       "against the test's engine X")
        if name == "validate":
            c.add_argument("--threshold", type=float, default=THRESHOLD,
                           help=f"the ISO/TS 18571 rating the barrier force and pulse must reach (default {THRESHOLD})")
            c.add_argument("--u-speed-kmh", type=float, help="the closing speed's standard uncertainty, km/h (default: "
                           "the record's resolution, a lower bound; docs/how-to/validate.md)")
            c.add_argument("--u-mass-kg", type=float, help="the test mass's standard uncertainty, kg (default: the "
                           "record's resolution)")
            c.add_argument("--u-barrier-pct", type=float, help="the barrier force's standard uncertainty, %% of "
                           f"reading (default {uncertainty.BARRIER_PCT:g}, assumed: the EV5 states none)")
        else:
            c.add_argument("--vary", action="append", default=[], help=f"a key to scale, repeatable: "
                           f"{', '.join(FIT_KEYS)}; KEY@A:B a group, KEY@each every segment (mass) its own")
            c.add_argument("--starts", type=int, help=f"least-squares starts before the hops (default {FIT_STARTS})")
            c.add_argument("--fit-on", help="the test's channels to fit, comma-separated: barrier, pulse, left, right "
                           "(default barrier,pulse; the others are then predictions, and validate labels them so)")
            c.add_argument("--sensitivity", type=int, help="Sobol' indices of the fitted ratings at the fitted car: "
                           "N base points, N (factors + 2) runs (default 64; 0 none)")
            c.add_argument("--direct", action="store_true", help="fit nothing: build two masses on the test's own "
                           "force-crush characteristic (validation.direct), and hold them against the test")


def _test(args: argparse.Namespace):
    return crashval.read_test(args.test, args.mass_kg, args.speed_kmh)


def _print(result) -> None:
    print(table(RATING_HEADERS, ratings_rows(result)))
    print("\n" + table(MEASURE_HEADERS, table_rows(result)) + "\n")
    if result.uncertainty:
        print("Validation uncertainty (ASME V&V 20-2009): the model-form error lies in E +- 2 u_val\n"
              + table(uncertainty.HEADERS, uncertainty.table_rows(result.uncertainty)) + "\n")


def commands(model: Callable, progress: Callable) -> dict[str, Callable[[argparse.Namespace, str], int]]:
    """The commands, each given the scenario (`model(args)`) and the progress printer."""
    return {"validate": lambda args, command: cmd_validate(args, command, model(args), progress),
            "fit": lambda args, command: cmd_fit(args, command, model(args), progress)}


def cmd_validate(args: argparse.Namespace, command: str, model: crashval.Model, progress) -> int:
    test = _test(args)
    out = output_folder(args.out, default_out(f"{test.name}-{model.name}", under=default_out("validation")))
    inputs = uncertainty.stated(args.u_speed_kmh, args.u_mass_kg, args.u_barrier_pct)
    check_out(out, args.force)  # refused before the work, not after it
    result = crashval.validate(model, test, args.engine_mass, args.threshold, out, command, args.force, progress,
                               inputs)
    _print(result)
    print(f"Wrote {out / 'index.html'} and {out / 'validation.json'}")
    return 0 if result.ok else 1


def cmd_fit(args: argparse.Namespace, command: str, model: crashval.Model, progress) -> int:
    if args.direct:
        if args.vary or args.scenario or args.preset:
            raise ModelError("--direct", "builds the car from the test alone: no --vary, scenario or --preset")
        test = _test(args)
        out = args.out or default_out(f"{test.name}-direct", suffix=".toml")
        car = crashval.car_from_test(test, out)
        result = crashval.validate(car, test, progress=progress)
        _print(result)
        print(f"Wrote {out}")
        return 0 if result.ok else 1
    fit_on = None if args.fit_on is None else args.fit_on.split(",")  # as written: " barrier" is refused, as in [fitted]
    result = crashval.fit(model, _test(args), args.vary, args.engine_mass, args.out, args.starts, progress, fit_on,
                          args.sensitivity)
    print(table(["key", "factor on the scenario's value"], [[k, f"x {f:.6g}"] for k, f in result.factors.items()]))
    print()
    if result.sensitivity is not None:
        s = result.sensitivity
        print(f"What the fit rests on: Sobol' indices at the fitted car, each factor x/{s.spread:g} to x{s.spread:g}\n"
              + (table(s.headers(), s.table_rows(tuple(s.indices))) + "\n" if s.indices else "")
              + "".join(f"{name}: none, {why}\n" for name, why in s.left_out.items()))
    _print(result.validation)
    out = args.out or default_out(model.name, suffix="-fitted.toml")
    print(f"Wrote {out} ({result.evaluations} reference runs)"
          + (f" and {out}.sensitivity.json" if result.sensitivity is not None else ""))
    return 0 if result.validation.ok else 1

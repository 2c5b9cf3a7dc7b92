"""Which factor a fit's rating rests on: Sobol' indices of the fitted channels' ISO/TS 18571
ratings and of the measures a fit holds, over the fitted factors within SPREAD of their
fitted values (Saltelli's scheme by SALib, N (D + 2) reference runs; as
`crashval sweep --sample saltelli:N` does it, at the fitted car instead of over a sweep).

A factor with a large total index ST is one the fitted rating depends on; one with ST near
0 the fit left free (the test does not constrain it there), which a parameter study should
know before it moves it.

Saltelli's estimators need every sampled car to give a value. A fitted car often sits by
an edge of what the model accepts (a crush curve as steep as its spring's elastic slope, a
mass at its bound), so the box x/1.1 to x1.1 may hold cars the model refuses: the box is
narrowed (SPREADS) until every car in it is valid, the spread used is said, and where no
spread answers, why (the model's most frequent refusal, with its count).
"""

from __future__ import annotations

import os
import re
import warnings
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from crashval.reference import Model, solve

from ..sweep.sensitivity import BOOTSTRAP_SEED, CONFIDENCE, KINDS, Sensitivity
from ..verify.iso18571 import iso18571
from . import processing
from .testdata import CrashTest

N = 64  # base points: 64 (D + 2) runs, 1536 for the documented 22-factor fit
MAX_N = 4096  # 98,304 runs for 22 factors, about 12 minutes here: a bound on what one fit adds
SPREAD = 1.1  # each factor from its fitted value / SPREAD to x SPREAD (uniform in its logarithm)
SPREADS = (SPREAD, 1.05, 1.02, 1.01)  # narrowed in turn until every sampled car is valid
MEASURES = ("delta_v_kmh", "max_dynamic_crush_mm", "peak_barrier_force_kN")
SEED = 0
_NUMBER = re.compile(r"[-+]?\d[\d.]*(e[-+]?\d+)?")


def indices(model: Model, test: CrashTest, factors: dict[str, float], fit_on: tuple[str, ...], apply, at_test,
            histories, channels: dict[str, tuple[str, str, str]], n: int = N) -> Sensitivity:
    """The indices of each fitted channel's rating ("rating:<channel>") and of MEASURES,
    over log factors within log(SPREAD) of the fitted ones. `apply`, `at_test`, `histories`
    and `channels` are fit's (passed in: fit imports this module)."""
    from SALib.analyze import sobol as analyse
    from SALib.sample import sobol as sample

    keys = list(factors)
    centre = np.log([factors[k] for k in keys])
    theirs = processing.test_histories(test)
    targets = {c: theirs.cfc60(channels[c][0]) for c in fit_on}
    measured = processing.measures(theirs)
    outputs = [f"rating:{c}" for c in fit_on] + [m for m in MEASURES if measured.get(m) is not None]

    def evaluate(point: np.ndarray) -> tuple[list[float], str | None]:
        try:
            run = at_test(apply(model, dict(zip(keys, np.exp(point)))), test)
            h = histories(run, solve(run), None)
        except ValueError as exc:  # an invalid car or a diverged run: no value there
            return [np.nan] * len(outputs), str(exc)
        ours = processing.measures(h)
        ratings = [iso18571(theirs.t, targets[c], h.cfc60(channels[c][1]))["overall"] for c in fit_on]
        return [np.nan if v is None else float(v) for v in ratings + [ours[m] for m in outputs[len(fit_on):]]], None

    before, tried = None, []
    for spread in SPREADS:
        width = np.log(spread)
        problem = {"num_vars": len(keys), "names": keys, "bounds": [[c - width, c + width] for c in centre]}
        points = sample.sample(problem, n, calc_second_order=False, seed=SEED)
        with ThreadPoolExecutor(os.cpu_count() or 1) as pool:  # the kernels and the CFC pass release the GIL
            done = list(pool.map(evaluate, points))
        y = np.array([values for values, _ in done])
        refusals: dict[str, list] = {}  # a refusal's kind (its numbers left out) -> [count, one of them]
        for _, why in done:
            if why is not None:
                refusals.setdefault(_NUMBER.sub("#", why), [0, why])[0] += 1
        invalid = sum(c for c, _ in refusals.values())
        tried.append(spread)
        # Narrowed while that halves the refused cars; a car on an edge keeps about half of
        # its neighbours refused however near (the documented fit: 1051 of 1536 at x1.1).
        if invalid == 0 or (before is not None and invalid > before / 2):
            break
        before = invalid
    count, first = max(refusals.values()) if refusals else (0, None)
    said = (f"; {count} refused as {first!r} within x/{spread:g} to x{spread:g}, and as many at "
            f"x{', x'.join(f'{t:g}' for t in tried[:-1])}: the fitted car sits on that edge of what the model "
            "accepts, so every factor that reaches it has a side that builds no car" if first and len(tried) > 1
            else f"; {count} refused as {first!r}" if first else "")
    result, left_out = {}, {}
    for j, name in enumerate(outputs):
        column = y[:, j]
        if not np.all(np.isfinite(column)):
            left_out[name] = f"{int(np.sum(~np.isfinite(column)))} of {len(column)} cars invalid or not finished{said}"
            continue
        if np.ptp(column) == 0:
            left_out[name] = "does not vary over the factors' ranges"
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            got = analyse.analyze(problem, column, calc_second_order=False, conf_level=CONFIDENCE, seed=BOOTSTRAP_SEED)
        result[name] = {k: {i: float(got[i][p]) for i in KINDS["saltelli"]} for p, k in enumerate(keys)}
    return Sensitivity("saltelli", n, keys, result, left_out, spread=spread)

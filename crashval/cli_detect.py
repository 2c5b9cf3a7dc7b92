"""The `crashval detect` command: the verdict's power to detect a fault (crashval.detect).

    crashval detect [SCENARIO.toml | --preset NAME | --presets NAME,...|all] [--engines RUN,...]
                    [--sizes E,...] [--out DIR]

Prints per scenario and run the faults caught, the must-catch ones caught, the false alarms on
the clean run and the smallest fault caught per parameter; --out writes detection.json. Exit
1 where a must-catch fault was missed or a clean run flagged.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import crashval


def add(command: Callable[..., argparse.ArgumentParser], listed: Callable[[str], list[str]]) -> None:
    c = command("detect", "seed faults into each engine's build of the model and measure what the verdict catches",
                "folder for detection.json (default: none written)")
    c.add_argument("--engines", type=listed, help="comma-separated runs (default: crashval run's)")
    c.add_argument("--presets", type=listed, help="these presets instead of one scenario ('all': every one)")
    c.add_argument("--sizes", type=listed, help="the faults' relative sizes, each 1e-12 <= |e| <= 0.5 "
                   "(default 1e-3,-1e-3,1e-2,-1e-2; the step +-1e-3): smaller ones probe the resolution")


def commands(model: Callable, progress: Callable, out: Callable) -> dict[str, Callable[[argparse.Namespace, str], int]]:
    def cmd_detect(args: argparse.Namespace, command: str) -> int:
        from crashval.comparisons.render.summary import table
        from crashval.comparisons.studies import detection

        folder = out(args, None) if args.out else None  # checked before the work, not after it
        found = crashval.detect(args.presets or [model(args)], args.engines, progress=progress,
                                sizes=args.sizes)
        print(table(detection.HEADER, detection.table_rows(found)) + "\n\n" + detection.summary(found))
        if folder is not None:
            print(f"Wrote {detection.write(found, folder, args.force)}")
        return 0 if all(d.ok for d in found) else 1
    return {"detect": cmd_detect}

"""Fingerprint the paper reproduction: a sha256 of every array of every run of `reproduce`.

``python scripts/reproduction_digests.py --out a.txt`` on one checkout, then ``--against a.txt``
on another, says whether the paper's runs A-E and X are the same bit for bit (on one machine
and library build: another CPU may round differently, so compare checkouts, not machines).
Issue 31 asked for this across its change: 195 arrays, 0 differ between 0627016 (before it)
and its closing commit, measured on one machine.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

import numpy as np

from fixedtime_robot.analysis.reproduction import RUNS, run_all


def digests(runs: dict[str, tuple[str, tuple[str, ...]]] = RUNS) -> dict[str, str]:
    """``run/law/array`` -> the sha256 of its bytes, for every array of every run's result."""
    out = {}
    for run, laws in run_all(runs).items():
        for law, result in laws.items():
            for key, value in sorted(vars(result).items()):
                if isinstance(value, np.ndarray):
                    raw = np.ascontiguousarray(value)
                    out[f"{run}/{law}/{key}"] = (f"{raw.dtype}{list(raw.shape)} "
                                                 f"{hashlib.sha256(raw.tobytes()).hexdigest()}")
    return out


def differences(mine: dict[str, str], theirs: dict[str, str]) -> list[str]:
    """The arrays that differ, or are in one set only (named, sorted)."""
    return sorted(k for k in mine.keys() | theirs.keys() if mine.get(k) != theirs.get(k))


def read(path: Path) -> dict[str, str]:
    """A digest file written by ``--out``."""
    return dict(line.split(" ", 1) for line in path.read_text().splitlines() if line.strip())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, help="write the digests here (one line per array)")
    p.add_argument("--against", type=Path, help="compare with a digest file of another checkout")
    args = p.parse_args(argv)
    theirs = read(args.against) if args.against else None  # a bad file fails before the runs
    mine = digests()
    if args.out:
        args.out.write_text("".join(f"{k} {v}\n" for k, v in sorted(mine.items())))
    print(f"{len(mine)} arrays of {sum(len(v[1]) for v in RUNS.values())} runs")
    if theirs is None:
        return 0
    diff = differences(mine, theirs)
    print(f"{len(diff)} differ from {args.against}" + "".join(f"\n  {k}" for k in diff))
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main())

"""The benchmark: ``python -m suspension_gym.benchmark``.

For now it prints and records the thesis' chapter 6 bump comparison computed with
:func:`suspension_gym.simulate`.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

from . import thesis


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="suspension-gym-benchmark", description=__doc__)
    parser.add_argument("--out", default="results", help="directory for the report files")
    args = parser.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    text = "\n\n".join(thesis.format_comparison(model) for model in ("half", "quarter"))
    print(text)
    path = out / "thesis_bump.txt"
    path.write_text(text + "\n")
    print(f"\nwrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

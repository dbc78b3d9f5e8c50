"""`bench report`: the paper's experiments on the real firmware, as PNG figures and an index.html."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from bench.cli.common import check_output
from bench.cli.options import seed as _seed
from bench.cli.progress import close, progress_bar


def cmd_report(args: argparse.Namespace) -> int:
    """Run the experiments and write the report; print where it is."""
    from bench.tools.report import report

    out = Path(args.out)
    check_output(out / "index.html", "--out", "index.html")
    bar = progress_bar("rides", enabled=not args.json)
    try:
        written = report(out, robot=args.robot, seed=args.seed, firmware=Path(args.firmware) if args.firmware
                         else None, progress=bar, scenarios=not args.skip_scenarios)
    finally:
        close(bar)
    if args.json:
        print(json.dumps(written))
    else:
        for name, png in written["figures"].items():
            print(f"{name}: {png}")
        print(f"report: {written['index']}")
    return 0


def add_parser(sub) -> None:
    """The `bench report` subcommand."""
    parser = sub.add_parser("report", help="the paper's figures 4-8 and the title claim from real rides, as PNGs "
                                           "and an index.html")
    parser.add_argument("--out", default="report", help="folder to write (default: report)")
    parser.add_argument("--robot", default="seed", help="robot name or TOML file (default: seed)")
    parser.add_argument("--seed", type=_seed, default=1, help="seed of the plant's noise (default: 1)")
    parser.add_argument("--firmware", help="AVR ELF (default: build the checkout's firmware)")
    parser.add_argument("--skip-scenarios", action="store_true", help="no table of every scenario")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=cmd_report)

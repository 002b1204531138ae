"""`graspdemo paper`: reproduce the seed paper's tables and figures."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("paper", help="reproduce the paper's Table-2 (eqs. 44-47), Figure 7 and Table-3")
    p.add_argument("--table2", action="store_true", help="extrinsics from the paper's Table-2 points (eqs. 44-47)")
    p.add_argument("--figure7", metavar="OUT.png",
                   help="eq. 38 norm per iteration on the eq. 48 target; writes the plot")
    p.add_argument("--json", action="store_true", help="print machine-readable JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    if not (args.table2 or args.figure7):
        raise ValueError("paper: choose at least one of --table2, --figure7")
    if args.table2:
        from pipelines.paper_table2 import run_table2

        run_table2(as_json=args.json)
    if args.figure7:
        from pipelines.paper_figure7 import run_figure7

        run_figure7(args.figure7, as_json=args.json)
    return 0

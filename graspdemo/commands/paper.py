"""`graspdemo paper`: reproduce the seed paper's tables and figures."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("paper", help="reproduce the paper's Table-2 (eqs. 44-47), Figure 7 and Table-3")
    p.add_argument("--table2", action="store_true",
                   help="extrinsics from the paper's Table-2 points (eqs. 44-47) and whether the table is rigid")
    p.add_argument("--figure7", metavar="OUT.png",
                   help="eq. 38 norm per iteration on the eq. 48 target; writes the plot")
    p.add_argument("--perturb", type=int, default=0, metavar="N",
                   help="--figure7: also solve N targets moved by 1e-12 m and rad from eq. 48 (spread of iterations)")
    p.add_argument("--table3", action="store_true",
                   help="eq. 38 error of the simulated arm driven to IK solutions of random targets")
    p.add_argument("--targets", type=int, default=5, help="--table3: number of random targets (default 5)")
    p.add_argument("--seed", type=int, default=0,
                   help="--table3: seed of the targets; --perturb: seed of the perturbations (default 0)")
    p.add_argument("--json", action="store_true", help="print machine-readable JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    if not (args.table2 or args.figure7 or args.table3):
        raise ValueError("paper: choose at least one of --table2, --figure7, --table3")
    if args.table2:
        from pipelines.paper_table2 import run_table2

        run_table2(as_json=args.json)
    if args.figure7:
        from pipelines.paper_figure7 import run_figure7

        if args.perturb < 0:
            raise ValueError(f"--perturb: got {args.perturb}; expected an integer >= 0")
        run_figure7(args.figure7, as_json=args.json, perturb=args.perturb, seed=args.seed)
    if args.table3:
        from pipelines.paper_table3 import run_table3

        if args.targets < 1:
            raise ValueError(f"--targets: got {args.targets}; expected an integer >= 1")
        run_table3(args.targets, args.seed, as_json=args.json)
    return 0

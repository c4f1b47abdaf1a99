"""What accuracy costs in time: every model's error against exact and its speed, with peers.

    python benchmarks/accuracy_cost.py [--angles 1000000] [--repeat 20] [--no-fits]
                                       [--png docs/accuracy_cost.png] [--doc docs/performance.md]

The library's rows time the evaluators of ``fresnel-fit bench``; the peers are numpy, Mitsuba's
formula jitted by XLA and Mitsuba 3 itself (see ``_harness.py``). Mitsuba runs when the
``bench`` extra is installed and Dr.Jit finds LLVM: ``apt install libllvm19`` and
``export DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM-19.so``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import _harness
from fresnel_fit import _bench

BLOCK = "accuracy_cost"


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    _bench.add_arguments(parser)
    parser.add_argument("--no-fits", action="store_true", help="skip the fitting rows")
    parser.add_argument("--png", metavar="PNG", help="write the error-against-time plot")
    _harness.add_doc_argument(parser)
    args = parser.parse_args()
    problem = _bench.check_arguments(args)
    if args.png is not None and not Path(args.png).resolve().parent.is_dir():
        problem = f"--png {args.png}: folder {Path(args.png).parent} does not exist"
    if problem:
        parser.error(problem)
    with _harness.doc_block(args.doc, BLOCK, image=args.png):
        bench = _harness.run_bench(args.angles, args.repeat, fits=not args.no_fits)
        print(_harness.format_table(bench))
        if args.png:  # before the block that shows it
            _harness.plot_pareto(bench, args.png)
    if args.png:
        print(f"wrote {args.png}")


if __name__ == "__main__":
    main()

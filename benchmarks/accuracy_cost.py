"""What accuracy costs in time: the same benchmark as ``fresnel-fit bench``.

    python benchmarks/accuracy_cost.py [--angles 1000000] [--repeat 10] [--png PNG] [--readme MD]

Mitsuba 3 runs as a peer when the ``bench`` extra is installed and Dr.Jit finds LLVM:
``apt install libllvm19`` and ``export DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM-19.so``.
"""

import argparse
import sys

from fresnel_fit import _bench

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    _bench.add_arguments(parser)
    arguments = parser.parse_args()
    problem = _bench.check_arguments(arguments)
    if problem:
        parser.error(problem)
    sys.exit(_bench.run_from_args(arguments))

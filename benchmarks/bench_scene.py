"""Compiled scene evaluators against everything-on evaluators of the same scenes.

For each example scene (examples/scenes/*.toml) it times the evaluator ``scene.compile()``
builds (only the effects the plan keeps) and ``scene.compile(everything=True)`` (exact
conductor with s and p, the TIR branch and, for rgb scenes, spectral integration), both
jitted, float32, over --angles values of cos theta, in the same process. Prints ms per
call, ns per angle and surface, and the ratio.

    python benchmarks/bench_scene.py [--angles 1000000] [--repeat 10] [--doc MD]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax.numpy as jnp
import numpy as np

import fresnel_fit as ff
from _harness import add_doc_argument, doc_block
from fresnel_fit._bench import best_time

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "scenes"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--angles", type=int, default=1_000_000)
    parser.add_argument("--repeat", type=int, default=10)
    add_doc_argument(parser)
    args = parser.parse_args()
    with doc_block(args.doc, "bench_scene"):
        run(args)


def run(args: argparse.Namespace) -> None:
    cos = jnp.asarray(np.random.default_rng(0).random(args.angles), jnp.float32)
    print(f"scene evaluators: {args.angles:,} angles, float32, best of {args.repeat}")
    paths = sorted(EXAMPLES.glob("*.toml"))
    width = max(len("scene"), *(len(p.stem) for p in paths))
    header = (
        f"{'scene':{width}} {'surfaces':>8} {'compiled ms':>12} {'everything ms':>14} {'ratio':>7}"
    )
    print(header)
    print("-" * len(header))
    for path in paths:
        scene = ff.Scene.load(path)
        timings = []
        for everything in (False, True):
            fn = scene.compile(everything=everything)

            def run(fn=fn):
                for value in fn(cos).values():
                    value.block_until_ready()

            timings.append(best_time(run, args.repeat))
        fast, full = timings
        models = ", ".join(p.model for p in scene.plan())
        print(
            f"{path.stem:{width}} {len(scene.surfaces):8d} {fast * 1e3:12.2f} {full * 1e3:14.2f} "
            f"{full / fast:6.1f}x   ({models})"
        )
    print("ratio: everything-on time / compiled time (higher: more work left out)")


if __name__ == "__main__":
    main()

"""Compile every numba kernel of semantic_nav ahead of use, into numba's on-disk cache.

``make setup`` runs ``python -m semantic_nav.warmup`` once per installation, so the first
``make demo``, the first replay and the first plan of a freshly started node load machine code
instead of compiling it (10-60 s of CPU cold). The kernels are reached through the public code
paths the real jobs take -- a short drive of the demo world replayed through the whole stack
(mapping, scan matching, loop closure, map rendering, plans), laser odometry on the same bag,
planner queries by pose and by label, the object boost's proposals -- so numba caches exactly
the type signatures those jobs use (a kernel called with other argument types would compile
again; ``--check`` lists what a run compiled instead of loading).

The cache lives where numba keeps it: ``__pycache__`` beside each module (an editable install:
the source tree), or ``$NUMBA_CACHE_DIR``. numba revalidates it against the source files' time
stamps, so an edited module recompiles on its next use, as before.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path


def _replay_demo(work: Path, log: Callable[[str], None]) -> None:
    from semantic_nav.demo_world.world import generate, load_demo_world_config
    from semantic_nav.replay.config import PlanRequest, load_replay_config
    from semantic_nav.replay.pipeline import replay

    # 60 s: the first rooms; loop closures are attempted against the first keyframes
    world = generate(work / 'world', load_demo_world_config(duration=60.0), progress=False)
    log(f'demo world: {world.scans} scans')
    replay(world.bag, work / 'replay', load_replay_config(
        plans=PlanRequest(goal='conference_room')), progress=False)
    # bags without odometry: laser odometry (the sequential matcher on its own)
    replay(world.bag, work / 'laser', load_replay_config(
        odometry='laser', plans=PlanRequest(goal='conference_room')), progress=False)


def _plans() -> None:
    from semantic_nav.planning.config import load_cost_config
    from semantic_nav.planning.examples import GOAL, START, office_floor_map
    from semantic_nav.planning.planner import SemanticPlanner

    planner = SemanticPlanner(office_floor_map(), load_cost_config())
    planner.plan(START, GOAL)
    planner.plan(START, 'kitchen')


def _proposals() -> None:
    """The object boost's compiled proposal kernels (its own package; skipped without it)."""
    try:
        from object_boost.proposals import propose
    except ImportError:
        return
    import numpy as np

    rng = np.random.default_rng(0)
    image = np.full((96, 128, 3), 200, np.uint8)
    for _ in range(6):   # a few boxes with edges, and noise
        r, c = rng.integers(0, 70, 2)
        image[r:r + 24, c:c + 40] = rng.integers(0, 255, 3, dtype=np.uint8)
    image = np.clip(image + rng.normal(0, 8, image.shape), 0, 255).astype(np.uint8)
    propose(image)
    _crop_recipes(image)


def _crop_recipes(image) -> None:
    """The torchvision crop recipe's compiled resize, both of Pillow's pass orders, on
    writable and read-only crops (numba compiles each kind of array once)."""
    import numpy as np

    from object_boost.crop_recipes import prepare_crop
    from semantic_perception.network.preprocessing import InputSpec

    spec = InputSpec.torchvision(reference='torchvision')
    frozen = image.copy()
    frozen.setflags(write=False)
    tall = np.zeros((900, 300, 3), np.uint8)      # shrinks more in height: vertical pass first
    for crop in (image, image[:90, :20], image[:20, :90], frozen, tall):
        prepare_crop(crop, spec, 'torchvision')


STEPS: dict[str, Callable[..., None]] = {
    'replay of a short demo drive (mapping, loop closure, rendering, plans, laser odometry)':
        _replay_demo,
    'planner queries (pose and label goals)': lambda work, log: _plans(),
    'object proposals and crop recipes': lambda work, log: _proposals(),
}


def _kernels(packages: tuple[str, ...]):
    """(qualified name, numba Dispatcher) of every kernel defined in the imported modules of
    ``packages``."""
    from numba.core.dispatcher import Dispatcher

    for name, module in list(sys.modules.items()):
        if module is None or not name.startswith(packages):
            continue
        for attr, value in list(vars(module).items()):
            if isinstance(value, Dispatcher) and value.__module__ == name:
                yield f'{name}.{attr}', value


def compiled_here(packages: tuple[str, ...] = ('semantic_nav', 'object_boost')
                  ) -> dict[str, list[str]]:
    """{kernel: [signatures]} of the numba kernels of ``packages`` that this process compiled
    instead of loading them from the cache (empty after a complete warm-up)."""
    return {kernel: sorted(str(sig) for sig in dispatcher.stats.cache_misses)
            for kernel, dispatcher in _kernels(packages) if dispatcher.stats.cache_misses}


def kernel_signatures(packages: tuple[str, ...] = ('semantic_nav', 'object_boost')
                      ) -> dict[str, frozenset[str]]:
    """{kernel: signatures loaded or compiled in this process} of the numba kernels of
    ``packages`` (for checking that a node's start-up warm-up covered a job: see
    ``semantic_nav.mapping.warm``)."""
    return {kernel: frozenset(str(sig) for sig in dispatcher.overloads)
            for kernel, dispatcher in _kernels(packages)}


def warm(log: Callable[[str], None] = print) -> float:
    """Run every step; returns the seconds taken. Raises what a step raises (a broken
    installation should stop ``make setup``, not the first demo)."""
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix='semantic-nav-warmup-') as tmp:
        for name, step in STEPS.items():
            t = time.perf_counter()
            step(Path(tmp), log)
            log(f'  {name}: {time.perf_counter() - t:.1f} s')
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='python -m semantic_nav.warmup', description=__doc__.split('\n\n')[0])
    parser.add_argument('--check', action='store_true',
                        help='run the steps and fail (exit 1) if any kernel had to be compiled: '
                        'the cache is complete')
    args = parser.parse_args(argv)
    print('semantic_nav: compiling the numba kernels into their cache ...', flush=True)
    seconds = warm(lambda m: print(m, flush=True))
    compiled = compiled_here()
    print(f'semantic_nav: kernels cached in {seconds:.1f} s ({len(compiled)} compiled now)',
          flush=True)
    if args.check and compiled:
        for kernel, signatures in sorted(compiled.items()):
            print(f'compiled, not loaded: {kernel} {", ".join(signatures)}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())

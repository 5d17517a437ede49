"""Shared helpers for the benchmarks in bench/ (not a package; scripts import it by path).

Convention: one script per area (``bench/<area>.py``). Each script measures its figures,
prints them as a table and, given ``--json FILE``, writes them for ``bench/run_all.py``. A
figure may carry a target (``<= 20 ms``); a ratio against a baseline is measured in the same
run. Timings are wall-clock medians over repeats after a warm-up, on whatever machine runs
them: compare figures only from the same machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

_OPS = {'<=': lambda v, b: v <= b, '>=': lambda v, b: v >= b}


@dataclass
class Figure:
    area: str
    name: str
    value: float
    unit: str
    target: str = ''
    passed: bool | None = None
    note: str = ''


def interleaved(fns: dict[str, Callable[[], object]], repeat: int
                ) -> dict[str, tuple[float, float]]:
    """{name: (wall median [s], CPU median [s])}: after one warm-up call each, the functions
    run in turn each round, so load from other processes falls on all of them alike."""
    for fn in fns.values():
        fn()
    wall: dict[str, list[float]] = {k: [] for k in fns}
    cpu: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeat):
        for name, fn in fns.items():
            w, c = time.perf_counter(), time.process_time()
            fn()
            cpu[name].append(time.process_time() - c)
            wall[name].append(time.perf_counter() - w)
    return {k: (statistics.median(wall[k]), statistics.median(cpu[k])) for k in fns}


def time_call(fn: Callable[[], object], repeat: int = 7, number: int = 1,
              warmup: int = 1) -> float:
    """Median wall time of one call of ``fn`` [s] (``number`` calls per repeat)."""
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        samples.append((time.perf_counter() - start) / number)
    return statistics.median(samples)


class Bench:
    """Collects the figures of one area and prints/writes them."""

    def __init__(self, area: str, description: str = ''):
        self.area = area
        self.figures: list[Figure] = []
        parser = argparse.ArgumentParser(description=description or f'{area} benchmark')
        parser.add_argument('--json', help='also write the figures to this JSON file')
        parser.add_argument('--quick', action='store_true',
                            help='fewer repeats (smoke test; figures are less stable)')
        self.args = parser.parse_args()

    @property
    def quick(self) -> bool:
        return bool(self.args.quick)

    def add(self, name: str, value: float, unit: str, target: str = '', note: str = '') -> Figure:
        """Record a figure; ``target`` is ``'<= 20'`` or ``'>= 100'`` in the figure's unit."""
        passed = None
        if target:
            op, bound = target.split()
            passed = bool(_OPS[op](value, float(bound)))
        fig = Figure(self.area, name, float(value), unit, target, passed, note)
        self.figures.append(fig)
        return fig

    def report(self) -> int:
        """Print the table (and JSON); return 1 if a target was missed, else 0."""
        print(f'== {self.area} ({platform.processor() or platform.machine()}, '
              f'{os.cpu_count()} CPUs, Python {platform.python_version()})')
        print(format_table(self.figures))
        if self.args.json:
            with open(self.args.json, 'w', encoding='utf-8') as handle:
                json.dump([asdict(f) for f in self.figures], handle, indent=1)
        return 1 if any(f.passed is False for f in self.figures) else 0


def format_table(figures: list[Figure]) -> str:
    rows = [('area', 'figure', 'value', 'unit', 'target', 'ok', 'note')]
    for f in figures:
        ok = '' if f.passed is None else ('yes' if f.passed else 'MISSED')
        rows.append((f.area, f.name, f'{f.value:.4g}', f.unit, f.target, ok, f.note))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ['  '.join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    lines.insert(1, '  '.join('-' * w for w in widths))
    return '\n'.join(lines)

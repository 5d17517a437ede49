"""Run every benchmark script in bench/ and print one combined table (``make bench``).

Exit status 1 if any figure missed its target or a script failed.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from benchlib import Figure, format_table

HERE = Path(__file__).parent
NOT_BENCHMARKS = {'benchlib.py', 'run_all.py',
                  'rooms_labels.py'}   # a section of rooms.py


def main(argv: list[str]) -> int:
    scripts = sorted(p for p in HERE.glob('*.py') if p.name not in NOT_BENCHMARKS)
    extra = [a for a in argv if a == '--quick']
    figures: list[Figure] = []
    failed: list[str] = []
    with tempfile.TemporaryDirectory() as tmp:
        for script in scripts:
            out = Path(tmp) / f'{script.stem}.json'
            print(f'--- {script.name}', flush=True)
            result = subprocess.run([sys.executable, str(script), '--json', str(out), *extra])
            if out.exists():
                figures += [Figure(**f) for f in json.loads(out.read_text())]
            if result.returncode not in (0, 1) or not out.exists():
                failed.append(script.name)
    print('\n== all benchmarks')
    print(format_table(figures))
    missed = [f'{f.area}/{f.name}' for f in figures if f.passed is False]
    if missed:
        print('missed targets: ' + ', '.join(missed))
    if failed:
        print('failed scripts: ' + ', '.join(failed))
    return 1 if missed or failed else 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))

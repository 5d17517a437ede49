"""Keeping the cores awake during a forward pass (semantic_perception.network.awake)."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

import pytest
import torch

from semantic_perception.network import awake
from semantic_perception.network.architectures import build_caffe_chain
from semantic_perception.network.synthetic import random_caffenet
from semantic_perception.perception_config import ConfigError, parse_perception_config

CPUS = sorted(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else []
needs_keeper = pytest.mark.skipif(
    not sys.platform.startswith('linux') or not hasattr(os, 'SCHED_IDLE') or len(CPUS) < 2,
    reason='the keeper needs Linux, SCHED_IDLE and two cores')


@pytest.fixture
def keeper():
    k = awake.CoreKeeper(CPUS)
    yield k
    k.close()


def _wait_for(predicate, timeout=5.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


def _thread_cpu_s(tid: int) -> float:
    """CPU seconds of one thread of this process (utime + stime, from /proc)."""
    with open(f'/proc/self/task/{tid}/stat', encoding='ascii') as stat:
        fields = stat.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def test_modes_and_the_hypervisor_flag(tmp_path):
    assert awake.wanted('always') and not awake.wanted('never')
    assert awake.wanted('auto') == awake.on_hypervisor()
    with pytest.raises(ValueError, match="keep_cores_awake must be one of auto, always, "
                                         "never, got 'sometimes'"):
        awake.wanted('sometimes')
    vm = tmp_path / 'vm'
    vm.write_text('processor\t: 0\nflags\t\t: fpu sse2 hypervisor avx2\n')
    metal = tmp_path / 'metal'
    metal.write_text('processor\t: 0\nflags\t\t: fpu sse2 avx2\n')
    assert awake.on_hypervisor(str(vm))
    assert not awake.on_hypervisor(str(metal))
    assert not awake.on_hypervisor(str(tmp_path / 'missing'))


def test_config_value_is_validated():
    from semantic_perception.common.config import ConfigNode

    cfg = parse_perception_config(ConfigNode({'version': 1, 'network':
                                              {'keep_cores_awake': 'never'}}, 'test.yaml'))
    assert cfg.network.keep_cores_awake == 'never'
    assert parse_perception_config(ConfigNode({'version': 1}, 'x')).network.keep_cores_awake \
        == 'auto'
    with pytest.raises(ConfigError, match='keep_cores_awake'):
        parse_perception_config(ConfigNode({'version': 1, 'network':
                                            {'keep_cores_awake': 'yes'}}, 'test.yaml'))


@needs_keeper
def test_helpers_are_pinned_idle_priority_and_spin_only_while_engaged(keeper):
    assert keeper.cpus == CPUS and all(keeper.native_ids)
    for cpu, tid in zip(keeper.cpus, keeper.native_ids):
        assert os.sched_getscheduler(tid) == os.SCHED_IDLE
        assert os.sched_getaffinity(tid) == {cpu}
    before = [_thread_cpu_s(t) for t in keeper.native_ids]
    time.sleep(0.3)                       # blocked in read(): no CPU at all
    idle = [_thread_cpu_s(t) - b for t, b in zip(keeper.native_ids, before)]
    assert max(idle) < 0.05, idle
    keeper.engage()
    keeper.engage()                       # engagements nest
    keeper.release()
    assert keeper.spinning
    # the cores are otherwise idle here, so each helper gets CPU time while engaged
    assert _wait_for(lambda: all(_thread_cpu_s(t) - b > 0.05
                                 for t, b in zip(keeper.native_ids, before)), timeout=10.0)
    keeper.release()
    assert not keeper.spinning
    keeper.release()                      # one release too many: ignored
    time.sleep(0.05)
    after = [_thread_cpu_s(t) for t in keeper.native_ids]
    time.sleep(0.3)
    idle = [_thread_cpu_s(t) - a for t, a in zip(keeper.native_ids, after)]
    assert max(idle) < 0.05, idle
    threads = list(keeper._threads)
    keeper.close()
    assert not any(t.is_alive() for t in threads)
    assert all(s > 0 for s in keeper.spins)
    keeper.engage()                       # after close: nothing, no error
    assert not keeper.spinning


@needs_keeper
def test_engagements_from_many_threads(keeper):
    def work():
        for _ in range(200):
            keeper.engage()
            keeper.release()
    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert not keeper.spinning and keeper._flag[0] == 0


def _small_net():
    torch.manual_seed(0)
    return build_caffe_chain(random_caffenet(7, seed=3, widths=(8, 16, 16, 16, 8), hidden=32)
                             ).eval().to(memory_format=torch.channels_last)


@needs_keeper
def test_a_qualifying_pass_engages_the_process_keeper_and_results_are_unchanged(monkeypatch):
    net = _small_net()
    x = (torch.randn(2, 3, 227, 227) * 50).contiguous(memory_format=torch.channels_last)
    threads = torch.get_num_threads()
    torch.set_num_threads(len(CPUS))
    try:
        seen = []
        real = awake.CoreKeeper.engage

        def engage(self):
            seen.append(self)
            real(self)
        monkeypatch.setattr(awake.CoreKeeper, 'engage', engage)
        with torch.inference_mode():
            net.keep_cores_awake = 'never'
            plain = net(x)
            assert seen == []
            net.keep_cores_awake = 'always'
            kept = net(x)
            assert len(seen) == 1 and seen[0] is awake.process_keeper()
            assert not seen[0].spinning        # released when the pass ended
            torch.set_num_threads(1)            # a one-thread pass (the booster's workers)
            net(x)
            assert len(seen) == 1
        assert torch.equal(plain[0], kept[0]) and torch.equal(plain[1], kept[1])
        with awake.cores_awake(x, 'always') as on:
            assert not on                        # one torch thread
        torch.set_num_threads(len(CPUS))
        with awake.cores_awake(x, 'always') as on:
            assert on and awake.process_keeper().spinning
        with awake.cores_awake(x, 'never') as on:
            assert not on
    finally:
        torch.set_num_threads(threads)


def test_unavailable_keeper_changes_nothing(monkeypatch):
    monkeypatch.setattr(awake, '_keeper', None)
    monkeypatch.setattr(awake, '_keeper_failed', None)
    monkeypatch.setattr(awake, '_cpus', lambda: [0])
    assert awake.process_keeper() is None
    assert 'core' in awake.unavailable_reason()
    x = torch.zeros(1, 3, 8, 8)
    with awake.cores_awake(x, 'always') as on:
        assert not on


@needs_keeper
def test_a_forked_child_starts_its_own_keeper():
    code = (
        'import os, sys, torch\n'
        'from semantic_perception.network import awake\n'
        'torch.set_num_threads(len(os.sched_getaffinity(0)))\n'
        'parent = awake.process_keeper()\n'
        'r, w = os.pipe()\n'
        'pid = os.fork()\n'
        'if pid == 0:\n'
        '    ok = awake._keeper is None\n'
        '    child = awake.process_keeper()\n'
        '    ok = ok and child is not None and child is not parent\n'
        '    child.engage(); child.release(); child.close()\n'
        '    os.write(w, b"1" if ok and not any(t.is_alive() for t in child._threads) '
        'else b"0")\n'
        '    os._exit(0)\n'
        '_, status = os.waitpid(pid, 0)\n'
        'print(os.read(r, 1).decode(), status)\n'
        'parent.engage(); parent.release()\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ['1', '0'], out.stdout + out.stderr

"""Shared fixtures: a private rclpy Context per test and helpers to spin until a condition."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


def _domain_id() -> int:
    """A ROS domain per test process, so parallel runs on one machine do not cross-talk."""
    if 'ROS_DOMAIN_ID' in os.environ:
        return int(os.environ['ROS_DOMAIN_ID'])
    # within ROS 2's safe range 0-101, below the replay's node mode (55..99)
    return 10 + os.getpid() % 45


@pytest.fixture
def ros_context():
    """A private, initialised ``rclpy.Context``; shut down after the test."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=_domain_id())
    try:
        yield context
    finally:
        context.try_shutdown()


def spin_until(executor, predicate: Callable[[], bool], timeout_s: float = 10.0,
               step_s: float = 0.05, each: Callable[[], None] | None = None) -> bool:
    """Spin ``executor`` until ``predicate()`` is true or ``timeout_s`` passes.

    ``each`` runs before every spin step (e.g. to re-publish until discovery completes).
    """
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        if each is not None:
            each()
        executor.spin_once(timeout_sec=step_s)
    return predicate()


@pytest.fixture
def repo_root() -> Path:
    return REPO_ROOT

"""Helpers every node uses: parameters with descriptors, error accounting, lifecycle nodes and
the main loop."""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.parameter import Parameter

_ARRAY_TYPES = {
    'string_array': Parameter.Type.STRING_ARRAY,
    'double_array': Parameter.Type.DOUBLE_ARRAY,
    'integer_array': Parameter.Type.INTEGER_ARRAY,
}


@dataclass(frozen=True)
class Param:
    """Declaration of one ROS parameter.

    ``min``/``max`` become an integer or floating-point range in the descriptor (enforced by
    rclpy on every set); ``choices`` is checked here and listed in the descriptor's
    constraints. ``array_type`` is needed only for an empty-list default.
    """

    name: str
    default: Any
    description: str
    min: float | None = None
    max: float | None = None
    step: float = 0.0
    choices: Sequence[str] | None = None
    read_only: bool = False
    array_type: str | None = None


def _descriptor(p: Param) -> ParameterDescriptor:
    d = ParameterDescriptor(name=p.name, description=p.description, read_only=p.read_only)
    constraints = []
    if p.min is not None or p.max is not None:
        lo = p.min if p.min is not None else -1e300
        hi = p.max if p.max is not None else 1e300
        if isinstance(p.default, bool):
            raise TypeError(f'parameter {p.name}: a boolean cannot have a range')
        if isinstance(p.default, int):
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi),
                                            step=int(p.step))]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                         to_value=float(hi),
                                                         step=float(p.step))]
        constraints.append(f'range [{lo:g}, {hi:g}]')
    if p.choices:
        constraints.append('one of: ' + ', '.join(p.choices))
    d.additional_constraints = '; '.join(constraints)
    return d


def declare_parameters(node: Node, params: Sequence[Param]) -> dict[str, Any]:
    """Declare ``params`` on ``node`` with descriptors and return their current values.

    Raises ValueError naming the parameter when a value is not one of its ``choices``; rclpy
    itself raises for out-of-range overrides.
    """
    values: dict[str, Any] = {}
    for p in params:
        if p.array_type is not None and not p.default:
            node.declare_parameter(p.name, _ARRAY_TYPES[p.array_type], _descriptor(p))
            param = node.get_parameter_or(p.name, Parameter(p.name, value=[]))
            value = list(param.value) if param.value is not None else []
        else:
            node.declare_parameter(p.name, p.default, _descriptor(p))
            value = node.get_parameter(p.name).value
        if p.choices and value not in p.choices:
            raise ValueError(f'parameter {p.name!r}: {value!r} is not one of '
                             f'{", ".join(p.choices)}')
        values[p.name] = value
    return values


class NodeHealth:
    """Counts what a node processed and rejected, logs rejections (throttled per kind) and
    publishes the counts on ``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``).

    A node calls :meth:`ok` for every input it used and :meth:`reject` for every input it had to
    drop; neither raises, so a bad message never stops a node.
    """

    def __init__(self, node: Node, period_s: float = 2.0, throttle_s: float = 5.0):
        self._node = node
        self.counts: Counter[str] = Counter()
        self.rejected: Counter[str] = Counter()
        self.last_problem: dict[str, str] = {}
        self._throttle_s = throttle_s
        self._last_logged: dict[str, float] = {}
        self._suppressed: Counter[str] = Counter()
        self._errors_since_publish = 0
        self._pub = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._timer = node.create_timer(period_s, self.publish)

    def ok(self, kind: str = 'processed', n: int = 1) -> None:
        self.counts[kind] += n

    def reject(self, kind: str, problem: str, n: int = 1) -> None:
        """Count ``n`` dropped inputs of ``kind`` and log (at most once per ``throttle_s`` per
        kind) the problem."""
        self.rejected[kind] += n
        self.last_problem[kind] = problem
        self._errors_since_publish += n
        now = time.monotonic()
        last = self._last_logged.get(kind)
        if last is None or now - last >= self._throttle_s:
            extra = f' (+{self._suppressed[kind]} more since last report)' \
                if self._suppressed[kind] else ''
            self._node.get_logger().warning(
                f'{kind}: {problem} [{self.rejected[kind]} rejected so far]{extra}')
            self._last_logged[kind] = now
            self._suppressed[kind] = 0
        else:
            self._suppressed[kind] += 1

    def count_rejected(self, kind: str, problem: str, n: int = 1) -> None:
        """Count ``n`` dropped inputs of ``kind`` whose problem the caller has already logged
        once (e.g. one warning per broken classifier file), without logging it again."""
        self.rejected[kind] += n
        self.last_problem[kind] = problem
        self._errors_since_publish += n

    def unexpected(self, kind: str, exc: BaseException) -> None:
        """Count and log (with its traceback) an exception a callback did not expect, so a bug
        or a resource problem in one input never stops the node; counted as ``<kind>_error``."""
        import traceback

        self._node.get_logger().error(
            f'{kind}: unexpected {type(exc).__name__}: {exc}\n'
            + ''.join(traceback.format_exception(type(exc), exc, exc.__traceback__)))
        self.reject(f'{kind}_error', f'{type(exc).__name__}: {exc}')

    def status(self) -> DiagnosticStatus:
        level = DiagnosticStatus.WARN if self._errors_since_publish else DiagnosticStatus.OK
        rejected_total = sum(self.rejected.values())
        message = 'ok' if not self._errors_since_publish else \
            f'{self._errors_since_publish} inputs rejected recently'
        values = [KeyValue(key=k, value=str(v)) for k, v in sorted(self.counts.items())]
        values += [KeyValue(key=f'rejected/{k}', value=str(v))
                   for k, v in sorted(self.rejected.items())]
        values.append(KeyValue(key='rejected/total', value=str(rejected_total)))
        return DiagnosticStatus(level=level, name=self._node.get_fully_qualified_name(),
                                message=message, hardware_id='', values=values)

    def publish(self) -> None:
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = [self.status()]
        self._pub.publish(msg)
        self._errors_since_publish = 0


class ManagedNode(LifecycleNode):
    """A lifecycle node (``rclpy.lifecycle``) that ``nav2_lifecycle_manager`` can configure,
    activate, deactivate and clean up, and that also runs on its own.

    Subclasses put what a Nav2 node makes in ``on_configure`` into :meth:`configure` (the core,
    publishers, subscriptions, services, timers; raise to refuse) and may override
    :meth:`activate` / :meth:`deactivate`; everything :meth:`configure` created is destroyed on
    cleanup, so a configure after a cleanup starts afresh. Input callbacks check
    :attr:`active` (inputs arriving while inactive are dropped, as Nav2's nodes drop them).

    Parameter ``autostart`` (default true): configure and activate in the constructor, so
    ``ros2 run`` and tests get a working node; a configure error is then raised from the
    constructor. Set it to false when a lifecycle manager drives the node (its configure
    error is then logged and the transition fails).
    """

    def __init__(self, node_name: str, **kwargs):
        super().__init__(node_name, **kwargs)
        self.declare_parameter('autostart', True, ParameterDescriptor(
            description='configure and activate at start-up (false: wait for a lifecycle '
            'manager such as nav2_lifecycle_manager)', read_only=True))
        self.active = False
        self._configured_entities: list[tuple[str, Any]] = []
        self._configure_error: BaseException | None = None
        if self.get_parameter('autostart').value:
            self.trigger_configure()
            if self._configure_error is not None:
                error, self._configure_error = self._configure_error, None
                self.destroy_node()
                raise error
            self.trigger_activate()

    # -- what subclasses implement ------------------------------------------------------------
    def configure(self) -> None:
        """Create the node's core and ROS entities (see the class docstring)."""

    def activate(self) -> None:
        """Start working (after :attr:`active` is set)."""

    def deactivate(self) -> None:
        """Stop working (after :attr:`active` is cleared)."""

    def cleanup(self) -> None:
        """Forget the core (the entities :meth:`configure` made are destroyed after this)."""

    # -- the lifecycle transitions --------------------------------------------------------------
    def _entity_lists(self) -> dict[str, list]:
        return {'subscription': list(self.subscriptions), 'publisher': list(self.publishers),
                'timer': list(self.timers), 'service': list(self.services),
                'client': list(self.clients)}

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        before = {kind: {id(e) for e in items} for kind, items in self._entity_lists().items()}
        try:
            self.configure()
        except Exception as exc:  # reported; the transition fails
            self.get_logger().error(f'configure failed: {type(exc).__name__}: {exc}')
            self._configure_error = exc
            self._record_entities(before)
            self._destroy_configured()
            return TransitionCallbackReturn.FAILURE
        self._record_entities(before)
        return TransitionCallbackReturn.SUCCESS

    def _record_entities(self, before: dict[str, set[int]]) -> None:
        self._configured_entities = [
            (kind, e) for kind, items in self._entity_lists().items() for e in items
            if id(e) not in before[kind]]

    def _destroy_configured(self) -> None:
        destroy = {'subscription': self.destroy_subscription, 'publisher': self.destroy_publisher,
                   'timer': self.destroy_timer, 'service': self.destroy_service,
                   'client': self.destroy_client}
        for kind, entity in reversed(self._configured_entities):
            destroy[kind](entity)
        self._configured_entities = []

    def _run_step(self, name: str, step: Callable[[], None]) -> bool:
        """Run a transition's work; an exception is logged (rclpy would turn it into a silent
        ERROR transition) and makes the transition fail."""
        try:
            step()
        except Exception as exc:  # reported; the transition fails
            self.get_logger().error(f'{name} failed: {type(exc).__name__}: {exc}')
            return False
        return True

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = True
        if self._run_step('activate', self.activate):
            return TransitionCallbackReturn.SUCCESS
        self.active = False
        return TransitionCallbackReturn.FAILURE

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        return TransitionCallbackReturn.SUCCESS if self._run_step(
            'deactivate', self.deactivate) else TransitionCallbackReturn.FAILURE

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        ok = self._run_step('cleanup', self.cleanup)
        self._destroy_configured()
        return TransitionCallbackReturn.SUCCESS if ok else TransitionCallbackReturn.FAILURE

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.active:
            self.active = False
            self._run_step('deactivate', self.deactivate)
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Back to unconfigured with nothing left behind (threads, servers, subscriptions)."""
        was_active, self.active = self.active, False
        if was_active:
            self._run_step('deactivate', self.deactivate)
        self._run_step('cleanup', self.cleanup)
        self._destroy_configured()
        return TransitionCallbackReturn.SUCCESS


HELP_FLAGS = ('-h', '--help')


def warm_up_failed(node: Node, exc: Exception, consequence: str) -> None:
    """Log a failed start-up warm-up as a warning naming the exception, what it costs
    (``consequence``, e.g. 'the first frame will be slower') and the traceback: the node
    starts anyway (a warm-up is an optimisation, never a reason not to run)."""
    import traceback

    node.get_logger().warning(f'warm-up failed ({type(exc).__name__}: {exc}); {consequence}'
                              f'\n{traceback.format_exc()}')


def wants_help(args: Sequence[str] | None) -> bool:
    """True when ``-h``/``--help`` comes before any ``--ros-args`` (``sys.argv`` if None)."""
    import sys

    argv = list(sys.argv[1:] if args is None else args)
    if '--ros-args' in argv:
        argv = argv[:argv.index('--ros-args')]
    return any(a in HELP_FLAGS for a in argv)


def node_help(name: str, doc: str, params: Sequence[Param], managed: bool = False) -> str:
    """The text ``NODE --help`` prints: usage, the module docstring (topics, services) and
    every parameter with its default, range or choices and description."""
    lines = [f'usage: {name} [--ros-args -p NAME:=VALUE -r FROM:=TO ...]', '',
             (doc or '').strip(), '', 'Parameters (-p NAME:=VALUE; read-only ones only at '
             'start-up):']
    rows = list(params)
    if managed:
        rows.append(Param('autostart', True, 'configure and activate at start-up (false: wait '
                          'for a lifecycle manager such as nav2_lifecycle_manager)',
                          read_only=True))
    for p in rows:
        constraint = ''
        if p.min is not None or p.max is not None:
            constraint = f' [{p.min if p.min is not None else ""}..' \
                         f'{p.max if p.max is not None else ""}]'
        if p.choices:
            constraint = f' [{" | ".join(p.choices)}]'
        lines.append(f'  {p.name} (default {p.default!r}{constraint}'
                     f'{", read-only" if p.read_only else ""})')
        lines.append(f'      {p.description}')
    lines.append('  use_sim_time (default False): use /clock (recorded data, simulation)')
    return '\n'.join(lines)


def run_node(factory: Callable[[], Node], args: list[str] | None = None,
             params: Sequence[Param] | Callable[[], Sequence[Param]] | None = None) -> None:
    """The Jazzy ``main()`` pattern: init, spin until Ctrl-C or shutdown, clean up.

    ``-h``/``--help`` prints :func:`node_help` (from the factory's module: its docstring and
    its ``PARAMS``, or ``params`` / the module's ``node_params()``) and returns without
    starting ROS."""
    if wants_help(args):
        import sys

        module = sys.modules.get(getattr(factory, '__module__', ''), None)
        if params is None:
            params = getattr(module, 'PARAMS', None) or getattr(module, 'node_params', ())
        if callable(params):
            params = params()
        name = getattr(module, 'NODE_NAME', None) or \
            (module.__name__.rsplit('.', 1)[-1] if module else 'node')
        managed = isinstance(factory, type) and issubclass(factory, ManagedNode)
        print(node_help(name, getattr(module, '__doc__', ''), params, managed))
        return
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()

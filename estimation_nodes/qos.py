"""
The QoS of the data topics, the ``qos_overrides.*`` parameters and the incompatible-QoS log.

- Publishers of samples and estimates (plant, estimators, replay): reliable, keep-all
  (``DATA_QOS``). A reliable keep-all writer holds each sample until every reliable reader
  has acknowledged it, so a recorder or an estimator that asks for reliable delivery loses
  nothing when the plant runs faster than real time; it also serves best-effort readers
  (a reliable writer matches both kinds).
- Subscriptions of the estimators (``plant/input``, ``plant/measurement``) and of the
  plant (``plant/command``): best-effort, keep-last 1000 (``INPUT_QOS``). A best-effort
  reader matches both reliable and best-effort writers, so sensor drivers publishing with
  SensorDataQoS are heard without any setting; the depth of 1000 covers the bursts of a
  plant running faster than real time or of a test feeding samples in a loop. For
  lossless delivery from a reliable source, set
  ``qos_overrides./plant/measurement.subscription.reliability: reliable`` (the demo and
  the tests do, for the input topic too).

Every publisher and subscription made with :func:`overriding` declares the standard
``qos_overrides.<topic>.<publisher|subscription>.<history|depth|reliability|durability>``
parameters (rclpy QoSOverridingOptions), read-only, set from a params file or ``-p``.
"""
from __future__ import annotations

from typing import Callable

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSPolicyKind, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions

__all__ = ['DATA_QOS', 'INPUT_QOS', 'IncompatibleQosLog', 'overriding']

DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE)

INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                       reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)


def overriding() -> QoSOverridingOptions:
    """Options that declare the ``qos_overrides.*`` parameters of one entity."""
    return QoSOverridingOptions([QoSPolicyKind.HISTORY, QoSPolicyKind.DEPTH,
                                 QoSPolicyKind.RELIABILITY, QoSPolicyKind.DURABILITY])


class IncompatibleQosLog:
    """
    Log each (topic, policy) incompatibility once and remember that one happened.

    Parameters
    ----------
    warn : callable
        Where the one line goes (the node logger's ``warning``).

    """

    def __init__(self, warn: Callable[[str], None]) -> None:
        self.warn = warn
        self.seen: set[tuple[str, str]] = set()

    def callback(self, topic: str, side: str) -> Callable[[object], None]:
        """Return the event callback of one publisher ('offers') or subscription ('requests')."""
        def on_event(event: object) -> None:
            policy = _policy_name(getattr(event, 'last_policy_kind', None))
            if (topic, policy) in self.seen:
                return
            self.seen.add((topic, policy))
            self.warn(f'incompatible QoS on {topic}: this node {side} a {policy} policy that '
                      f'the other side does not match; no messages flow on this connection '
                      f'(set qos_overrides.{topic}.* to match)')
        return on_event

    @property
    def text(self) -> str:
        """What diagnostics say: 'TOPIC (POLICY), ...', empty when all is well."""
        return ', '.join(f'{t} ({p})' for t, p in sorted(self.seen))


def _policy_name(kind: object) -> str:
    try:
        return QoSPolicyKind(int(kind)).name  # type: ignore[call-overload]
    except (TypeError, ValueError):
        return str(kind)

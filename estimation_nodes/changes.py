"""Runtime parameter changes of an estimator node: checked first, applied between steps."""
from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter

from sysid.errors import SysidError
from sysid.estimators.guard import check_start

__all__ = ['RuntimeChanges']


class RuntimeChanges:
    """
    The set-parameters callbacks of an :class:`~estimation_nodes.estimator_node.EstimatorNode`.

    A change is checked by building a candidate from the current plus the new values: the
    node's ``candidate_for`` and the start-up checks (x0 and P0 apply at the next
    ``~/reset``, and a filter that fails every step then is a dead node). A refused change
    gets its reason and leaves the running estimator as it was; an accepted one is applied
    through the session, after a step begun without its input.

    """

    def __init__(self, node: Any) -> None:
        self.node = node
        self._candidate: Any = None
        node.add_on_set_parameters_callback(self.check)
        node.add_post_set_parameters_callback(self.apply)

    def check(self, parameters: list[Parameter]) -> SetParametersResult:
        """Check a change (rclpy's on-set callback)."""
        node = self.node
        merged = dict(node.params)
        for param in parameters:
            if param.name in node.params:
                merged[param.name] = None if param.type_ == Parameter.Type.NOT_SET \
                    else param.value
        if node.session is None:  # not configured: configure checks everything
            self._candidate = (merged, None)
            return SetParametersResult(successful=True)
        try:
            check_start(node.build(merged), node.get_name())
            self._candidate = (merged, node.candidate_for(merged))
        except SysidError as err:
            self._candidate = None
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def apply(self, parameters: list[Parameter]) -> None:
        """Apply a checked change (rclpy's post-set callback)."""
        if self._candidate is None:
            return
        node = self.node
        merged, candidate = self._candidate
        self._candidate = None
        node.params = merged
        if candidate is None or node.session is None:
            return
        changed = ', '.join(p.name for p in parameters)

        def apply() -> None:
            node.apply(candidate)
            node.get_logger().info(f'{changed} changed; in effect from the next sample '
                                   '(x0, P0: from the next ~/reset)')
        node.session.change(apply)

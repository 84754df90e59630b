"""
Lifecycle requests a node answers instead of dying on.

rclpy's ``~/change_state`` service triggers the requested transition as it is: one that is
not registered for the current state (``{transition: {id: 99}}``, ``configure`` on an active
node, ``activate`` on an unconfigured one) raises ``RCLError: Transition is not
registered``, which the executor re-raises and the node exits 1. Here the request is checked
against the transitions the node's own ``~/get_available_transitions`` service lists; one that
is not among them gets a failed response and one log line naming the valid ones.
"""
from __future__ import annotations

from typing import Any, Callable

from lifecycle_msgs.srv import GetAvailableTransitions
from rclpy.lifecycle import LifecycleNode

__all__ = ['refuse_invalid_transitions']

Handler = Callable[[Any, Any], Any]


def refuse_invalid_transitions(node: LifecycleNode) -> None:
    """Wrap ``node``'s ``~/change_state`` service so an invalid request fails, logged."""
    # by name: ~/get_transition_graph has the same type and lists every state's transitions
    services = {service.srv_name.rsplit('/', 1)[-1]: service for service in node.services}
    change = services.get('change_state')
    available = services.get('get_available_transitions')
    if change is None or available is None:  # the node has no lifecycle services
        return
    change.callback = _checked(node, change.callback, available.callback)


def _checked(node: LifecycleNode, change: Handler, available: Handler) -> Handler:
    def on_change_state(request: Any, response: Any) -> Any:
        listed = available(GetAvailableTransitions.Request(),
                           GetAvailableTransitions.Response()).available_transitions
        wanted = request.transition
        valid = [item for item in listed
                 if (item.transition.label == wanted.label if wanted.label
                     else item.transition.id == wanted.id)]
        if not valid:
            _refuse(node, wanted, listed)
            response.success = False
            return response
        return change(request, response)
    return on_change_state


def _refuse(node: LifecycleNode, wanted: Any, listed: Any) -> None:
    state = listed[0].start_state.label if listed else 'the current state'
    asked = f"'{wanted.label}'" if wanted.label else f'id {wanted.id}'
    names = ', '.join(f'{item.transition.label} ({item.transition.id})' for item in listed)
    try:
        node.get_logger().error(
            f'lifecycle transition {asked} refused: not available from state {state}; '
            f'available: {names or "none"}')
    except Exception:  # noqa: BLE001, S110 - a log call must never end the node
        pass

"""
The live view's channels, from decoded messages.

What the ``live`` node serves to the Foxglove app, built from
decoded messages (names, values, stamps, diagnostics key/values), with no ROS and no
Foxglove import here; the node (:mod:`estimation_nodes.live`) does the subscribing and the
WebSocket server.
"""
from sysid.view.channels import (
    ChannelSpec,
    DiagnosticStatusValues,
    EstimatorTopics,
    LiveView,
    PlantTopics,
)

__all__ = ['ChannelSpec', 'DiagnosticStatusValues', 'EstimatorTopics', 'LiveView',
           'PlantTopics']

"""The managed (lifecycle) affordance node: ``affordance_lifecycle_node``.

Same parameters, topics, service and diagnostics as ``affordance_node`` (all of it is
:class:`~o2o_afford_ros.node.AffordanceBase`); only *when* each part runs differs, as
rclpy.lifecycle (ROS 2 managed nodes) defines it:

=============  ===========================================================================
transition     what happens
=============  ===========================================================================
configure      check the parameters and load the weights; on a bad parameter or missing /
               wrong weights the transition fails, the node stays *unconfigured*, logs
               the reason and reports it on /diagnostics (ERROR, "no model: ...")
activate       create the publishers, subscriptions and the ``predict`` service, start the
               worker thread
deactivate     stop the worker and destroy those topics and the service; the model stays
cleanup        free the model (and the cached acting object)
shutdown       deactivate and cleanup from any state
=============  ===========================================================================

/diagnostics is published in every state (key ``state`` = the lifecycle state label).
Drive it with the standard services ``~/change_state`` and ``~/get_state``
(lifecycle_msgs/srv/ChangeState, GetState).
"""

from __future__ import annotations

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from o2o_afford_ros.node import AffordanceBase, NodeStartError
from o2o_afford_ros.params import NODE_NAME


class AffordanceLifecycleNode(AffordanceBase, LifecycleNode):
    """O2O-Afford perception node as a ROS 2 managed node; see the module docstring."""

    def __init__(self, node_name: str = NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        self._init_shared()
        self.start_diagnostics()
        self.get_logger().info("unconfigured: trigger the configure transition to load the model")

    # ----------------------------------------------------------------- transitions
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.load_model()
        except NodeStartError as exc:
            self.get_logger().error(f"configure failed, staying unconfigured: {exc}")
            return TransitionCallbackReturn.FAILURE
        self.get_logger().info(
            f"configured: task={self._values['task']} model={self._predictor.model_id} "
            f"device={self._predictor.device} dtype={self._predictor.dtype}")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.start_io()
        self.get_logger().info(f"active: trigger={self._values['trigger']}")
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.stop_io()
        self.get_logger().info("inactive: topics and service stopped, model kept")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.unload_model()
        self.get_logger().info("unconfigured: model freed")
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.stop_io()
        self.unload_model()
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.get_logger().error(f"error in a transition from {state.label}: stopping and unloading")
        self.stop_io()
        self.unload_model()
        return TransitionCallbackReturn.SUCCESS  # back to unconfigured

    # ----------------------------------------------------------------- reporting
    @property
    def lifecycle_state(self) -> str:
        """Label of the current lifecycle state (unconfigured, inactive, active, finalized, ...)."""
        return str(self._state_machine.current_state[1])  # what ~/get_state answers

    def _diagnostic_info(self) -> dict:
        return dict(super()._diagnostic_info(), state=self.lifecycle_state)

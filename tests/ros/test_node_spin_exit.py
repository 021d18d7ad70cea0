"""``spin_node``: how the node's process ends, with rclpy and the node replaced by fakes (no
ROS traffic).  A signal's shutdown can race the executor, which then fails to build its
wait set on the shut-down context; that is a clean exit, not a crash."""

import pytest
import rclpy
import rclpy.executors

import o2o_afford_ros.node as node_module
from o2o_afford_ros.node_main import spin_node


class FakeNode:
    def __init__(self):
        self.closed = []

    def shutdown(self):
        self.closed.append("shutdown")

    def destroy_node(self):
        self.closed.append("destroyed")


@pytest.fixture
def fake_ros(monkeypatch):
    """rclpy.init / ok / try_shutdown and the executor replaced; ``state`` drives them."""
    state = {"ok": True, "spin": None, "nodes": []}

    def make_node():
        state["nodes"].append(FakeNode())
        return state["nodes"][-1]

    class FakeExecutor:
        def __init__(self):
            pass

        def add_node(self, node):
            pass

        def spin(self):
            state["spin"]()

    monkeypatch.setattr(rclpy, "init", lambda args=None: None)
    monkeypatch.setattr(rclpy, "ok", lambda context=None: state["ok"])
    monkeypatch.setattr(rclpy, "try_shutdown", lambda context=None: None)
    monkeypatch.setattr(rclpy.executors, "SingleThreadedExecutor", FakeExecutor)
    monkeypatch.setattr(node_module, "AffordanceNode", make_node)
    return state


def test_a_wait_set_error_after_the_context_was_shut_down_is_a_clean_exit(fake_ros):
    def raced_shutdown():
        fake_ros["ok"] = False          # the SIGINT handler shut the context down ...
        raise RuntimeError("failed to initialize wait set: the given context is not valid")   # ... mid-spin

    fake_ros["spin"] = raced_shutdown
    assert spin_node([]) == 0
    assert fake_ros["nodes"][0].closed == ["shutdown", "destroyed"]


def test_the_same_error_while_the_context_is_valid_is_raised(fake_ros):
    def broken():
        raise RuntimeError("failed to initialize wait set: something else")

    fake_ros["spin"] = broken
    with pytest.raises(RuntimeError, match="something else"):
        spin_node([])
    assert fake_ros["nodes"][0].closed == ["shutdown", "destroyed"]


def test_a_node_that_cannot_start_exits_2_with_its_message(fake_ros, capsys):
    def start_error():
        raise node_module.NodeStartError("weights missing")

    fake_ros["spin"] = start_error
    assert spin_node([]) == 2
    assert "error: weights missing" in capsys.readouterr().err

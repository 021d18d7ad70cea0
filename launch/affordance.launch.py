"""Launch the O2O-Afford perception node (``ros2 launch o2o_afford_ros affordance.launch.py``).

Arguments (``name:=value``; ``ros2 launch o2o_afford_ros affordance.launch.py --show-args``):

    lifecycle     false | true: ``affordance_node``, or the managed ``affordance_lifecycle_node``
    autostart     with lifecycle:=true: configure, then activate the node once it is up
                  (false: it waits unconfigured for a supervisor's transitions)
    params_file   parameter YAML (default: the installed config/affordance_node.yaml, keyed
                  ``/**`` so it applies under any namespace and node name)
    namespace     ROS namespace of the node, e.g. /left_arm ("" = the launch's namespace)
    node_name     node name (default affordance_node)
    scene_cloud   topic the scene cloud arrives on (remaps the node's ``scene_cloud``)
    object_cloud  topic of the acting object's cloud (remaps ``object_cloud``)
    use_sim_time  true when time comes from /clock (a replayed bag, a simulator)
    log_level     debug | info | warn | error | fatal

The node's own parameters come from ``params_file`` (its keys are o2o_afford_ros/params.py's
PARAMS); ``use_sim_time`` is rclpy's.  docs/node.md, "Bring-up", shows the usual calls.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.conditions import IfCondition, UnlessCondition
from launch.events import matches_action
from launch.substitutions import AndSubstitution, LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import LifecycleNode, Node
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare
from lifecycle_msgs.msg import Transition

PACKAGE = "o2o_afford_ros"

#: (name, default, description) of every launch argument.
ARGUMENTS = (
    ("lifecycle", "false", "Run the managed node affordance_lifecycle_node instead of "
                           "affordance_node."),
    ("autostart", "false", "With lifecycle:=true, configure and then activate the node once "
                           "it is up."),
    ("params_file", PathJoinSubstitution([FindPackageShare(PACKAGE), "config",
                                          "affordance_node.yaml"]),
     "Parameter YAML of the node (keys under /**: ros__parameters:)."),
    ("namespace", "", "ROS namespace of the node."),
    ("node_name", "affordance_node", "Name of the node."),
    ("scene_cloud", "scene_cloud", "Topic of the scene cloud (sensor_msgs/PointCloud2)."),
    ("object_cloud", "object_cloud", "Topic of the acting object's cloud."),
    ("use_sim_time", "false", "Take time from /clock (bag replay, simulation)."),
    ("log_level", "info", "Log level: debug, info, warn, error or fatal."),
)


def _node_arguments() -> dict:
    """Keyword arguments shared by the plain and the managed node action."""
    arg = LaunchConfiguration
    return dict(
        package=PACKAGE,
        name=arg("node_name"),
        namespace=arg("namespace"),
        parameters=[arg("params_file"),
                    {"use_sim_time": ParameterValue(arg("use_sim_time"), value_type=bool)}],
        remappings=[("scene_cloud", arg("scene_cloud")), ("object_cloud", arg("object_cloud"))],
        ros_arguments=["--log-level", arg("log_level")],
        output="screen",
    )


def _transition(node, transition_id: int, **kwargs) -> EmitEvent:
    """Emit an event asking ``node`` (a LifecycleNode action) to take one transition."""
    return EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(node),
                                       transition_id=transition_id), **kwargs)


def generate_launch_description() -> LaunchDescription:
    """The node (lifecycle:=false) or the managed node, with its autostart transitions."""
    lifecycle = LaunchConfiguration("lifecycle")
    plain = Node(executable="affordance_node", condition=UnlessCondition(lifecycle),
                 **_node_arguments())
    managed = LifecycleNode(executable="affordance_lifecycle_node",
                            condition=IfCondition(lifecycle), **_node_arguments())
    autostart = IfCondition(AndSubstitution(lifecycle, LaunchConfiguration("autostart")))
    activate_when_configured = RegisterEventHandler(
        OnStateTransition(target_lifecycle_node=managed, start_state="configuring",
                          goal_state="inactive",
                          entities=[_transition(managed, Transition.TRANSITION_ACTIVATE)]),
        condition=autostart)
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, default, text in ARGUMENTS]
        + [plain, managed, activate_when_configured,
           _transition(managed, Transition.TRANSITION_CONFIGURE, condition=autostart)])

"""A minimal stand-in for ROS 2 Jazzy's ``launch`` and ``launch_ros`` (neither is on PyPI).

:func:`install` puts small modules named ``launch``, ``launch.actions``, ...,
``launch_ros.substitutions`` into ``sys.modules``.  They hold only the classes that
``launch/affordance.launch.py`` uses, each with Jazzy's constructor signature (keyword-only
where Jazzy's is, unknown keywords refused), recording its arguments.  Importing any other
name from them fails, as a misspelt one would on a real install.

:func:`evaluate` then does what ``ros2 launch`` does with a description, as far as a test
needs it: it reads the declared arguments (defaults, overrides), performs the
substitutions (``LaunchConfiguration``, ``PathJoinSubstitution``, ``AndSubstitution``,
``FindPackageShare`` through the real ament index), evaluates the conditions, and gives
for each node action that would run the command line that launch_ros builds for it
(Jazzy's ``Node._perform_substitutions``: ``-r __node:=``, ``-r __ns:=``, one
``--params-file`` per parameter file and per parameter dictionary, ``-r from:=to``), plus
the lifecycle events and handlers that would be registered.
"""

from __future__ import annotations

import os
import sys
import types
from dataclasses import dataclass, field
from pathlib import Path

import yaml

# ----------------------------------------------------------------------------- launch


class Substitution:
    """Base of the substitutions; ``perform(context)`` gives the string."""

    def perform(self, context: Context) -> str:
        raise NotImplementedError


def perform(context: Context, value) -> str:
    """A string, a substitution or a list of them, as one string (launch's rule)."""
    if isinstance(value, str):
        return value
    if isinstance(value, Substitution):
        return value.perform(context)
    if isinstance(value, list | tuple):
        return "".join(perform(context, v) for v in value)
    raise TypeError(f"not a substitution: {value!r}")


def as_bool(text: str) -> bool:
    """launch's condition expression rule: true/1 or false/0, any case."""
    lowered = text.strip().lower()
    if lowered in ("true", "1"):
        return True
    if lowered in ("false", "0"):
        return False
    raise ValueError(f"invalid condition expression {text!r}: not true/false/1/0")


class LaunchConfiguration(Substitution):
    def __init__(self, variable_name, *, default=None) -> None:
        self.variable_name, self.default = variable_name, default

    def perform(self, context):
        name = perform(context, self.variable_name)
        if name in context.configurations:
            return context.configurations[name]
        if self.default is not None:
            return perform(context, self.default)
        raise KeyError(f"launch configuration {name!r} does not exist")


class PathJoinSubstitution(Substitution):
    def __init__(self, substitutions) -> None:
        self.substitutions = list(substitutions)

    def perform(self, context):
        return os.path.join(*(perform(context, s) for s in self.substitutions))


class AndSubstitution(Substitution):
    def __init__(self, left, right) -> None:
        self.left, self.right = left, right

    def perform(self, context):
        both = as_bool(perform(context, self.left)) and as_bool(perform(context, self.right))
        return "true" if both else "false"


class Condition:
    def __init__(self, predicate_expression) -> None:
        self.predicate_expression = predicate_expression

    def evaluate(self, context) -> bool:
        return as_bool(perform(context, self.predicate_expression))


class IfCondition(Condition):
    pass


class UnlessCondition(Condition):
    def evaluate(self, context) -> bool:
        return not super().evaluate(context)


class Action:
    def __init__(self, *, condition: Condition | None = None) -> None:
        self.condition = condition

    def runs(self, context) -> bool:
        return self.condition is None or self.condition.evaluate(context)


class DeclareLaunchArgument(Action):
    def __init__(self, name, *, default_value=None, description=None, choices=None,
                 **kwargs) -> None:
        super().__init__(**kwargs)
        self.name, self.default_value = name, default_value
        self.description, self.choices = description, choices


class EmitEvent(Action):
    def __init__(self, *, event, **kwargs) -> None:
        super().__init__(**kwargs)
        self.event = event


class RegisterEventHandler(Action):
    def __init__(self, event_handler, **kwargs) -> None:
        super().__init__(**kwargs)
        self.event_handler = event_handler


class LaunchDescription:
    def __init__(self, initial_entities=None, *, deprecated_reason=None) -> None:
        self.entities = list(initial_entities or [])
        self.deprecated_reason = deprecated_reason


def matches_action(target_action):
    return lambda action: action == target_action


# ----------------------------------------------------------------------------- launch_ros

#: Keywords a launch_ros Node passes on to ExecuteProcess / ExecuteLocal / Action (Jazzy).
EXECUTE_PROCESS_KEYWORDS = frozenset({
    "prefix", "cwd", "env", "additional_env", "shell", "sigterm_timeout", "sigkill_timeout",
    "emulate_tty", "output", "output_format", "cached_output", "log_cmd", "on_exit", "respawn",
    "respawn_delay", "respawn_max_retries", "condition"})


class Node(Action):
    def __init__(self, *, executable, package=None, name=None, namespace=None, exec_name=None,
                 parameters=None, remappings=None, ros_arguments=None, arguments=None,
                 **kwargs) -> None:
        unknown = set(kwargs) - EXECUTE_PROCESS_KEYWORDS
        if unknown:
            raise TypeError(f"Node() got unexpected keyword arguments {sorted(unknown)}")
        super().__init__(condition=kwargs.get("condition"))
        if parameters is not None and not isinstance(parameters, list):
            raise TypeError("Node(parameters=...) must be a list")
        self.executable, self.package, self.name, self.namespace = (executable, package, name,
                                                                    namespace)
        self.exec_name, self.parameters, self.remappings = exec_name, parameters, remappings
        self.ros_arguments, self.arguments, self.options = ros_arguments, arguments, kwargs


class LifecycleNode(Node):
    def __init__(self, *, name, namespace, **kwargs) -> None:
        super().__init__(name=name, namespace=namespace, **kwargs)


class FindPackageShare(Substitution):
    def __init__(self, package) -> None:
        self.package = package

    def perform(self, context):
        from ament_index_python.packages import get_package_share_directory

        return get_package_share_directory(perform(context, self.package))


class ParameterValue:
    def __init__(self, value, *, value_type=None) -> None:
        self.value, self.value_type = value, value_type


class ChangeState:
    def __init__(self, *, lifecycle_node_matcher, transition_id: int) -> None:
        self.lifecycle_node_matcher, self.transition_id = lifecycle_node_matcher, transition_id


class OnStateTransition:
    def __init__(self, *, entities, target_lifecycle_node=None, transition=None,
                 start_state=None, goal_state=None, matcher=None, **kwargs) -> None:
        self.entities = list(entities) if isinstance(entities, list | tuple) else [entities]
        self.target_lifecycle_node, self.transition = target_lifecycle_node, transition
        self.start_state, self.goal_state, self.matcher = start_state, goal_state, matcher


MODULES = {
    "launch": {"LaunchDescription": LaunchDescription},
    "launch.actions": {"DeclareLaunchArgument": DeclareLaunchArgument, "EmitEvent": EmitEvent,
                       "RegisterEventHandler": RegisterEventHandler},
    "launch.conditions": {"IfCondition": IfCondition, "UnlessCondition": UnlessCondition},
    "launch.events": {"matches_action": matches_action},
    "launch.substitutions": {"AndSubstitution": AndSubstitution,
                             "LaunchConfiguration": LaunchConfiguration,
                             "PathJoinSubstitution": PathJoinSubstitution},
    "launch_ros": {},
    "launch_ros.actions": {"LifecycleNode": LifecycleNode, "Node": Node},
    "launch_ros.event_handlers": {"OnStateTransition": OnStateTransition},
    "launch_ros.events": {},
    "launch_ros.events.lifecycle": {"ChangeState": ChangeState},
    "launch_ros.parameter_descriptions": {"ParameterValue": ParameterValue},
    "launch_ros.substitutions": {"FindPackageShare": FindPackageShare},
}


def install(monkeypatch) -> None:
    """Put the stand-in modules into ``sys.modules`` for the test (pytest's monkeypatch)."""
    for name, members in MODULES.items():
        module = types.ModuleType(name, f"test stand-in of ROS 2 Jazzy's {name}")
        module.__dict__.update(members)
        module.__path__ = []  # a package: its submodules import through sys.modules
        monkeypatch.setitem(sys.modules, name, module)
    for name in MODULES:
        parent, _, child = name.rpartition(".")
        if parent:
            monkeypatch.setattr(sys.modules[parent], child, sys.modules[name], raising=False)


def load_launch_file(path: Path, monkeypatch) -> types.ModuleType:
    """Import a ``*.launch.py`` file against the stand-in modules."""
    import importlib.util

    install(monkeypatch)
    spec = importlib.util.spec_from_file_location(f"launch_file_{path.stem.replace('.', '_')}",
                                                  path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# ----------------------------------------------------------------------------- evaluation


@dataclass
class Context:
    """Launch configurations (argument values) and where dictionary parameters go."""

    configurations: dict
    param_dir: Path


@dataclass
class LaunchedNode:
    """A node action that would run, with what launch_ros makes of it."""

    action: Node
    package: str
    executable: str
    name: str
    namespace: str                  # absolute, "/" when none
    fqn: str                        # fully qualified node name
    param_files: list[str]          # in order: files given, then the dictionaries' files
    param_dicts: list[dict]         # the dictionaries, values performed
    remappings: list[tuple[str, str]]
    ros_args: list[str]             # everything after the executable on its command line


@dataclass
class Evaluated:
    arguments: dict                 # name -> value (defaults performed, overrides applied)
    nodes: list[LaunchedNode]
    events: list = field(default_factory=list)     # ChangeState events emitted at start
    handlers: list = field(default_factory=list)   # OnStateTransition handlers registered


def _value(context: Context, value):
    """A parameter dictionary's value as launch_ros evaluates it."""
    if isinstance(value, ParameterValue):
        text = perform(context, value.value)
        if value.value_type is bool:
            return as_bool(text)
        return value.value_type(text) if value.value_type else yaml.safe_load(text)
    if isinstance(value, Substitution | list | tuple) and not isinstance(value, str):
        return yaml.safe_load(perform(context, value))
    return value


def _absolute_namespace(namespace: str) -> str:
    namespace = namespace.strip()
    if not namespace:
        return "/"
    return namespace if namespace.startswith("/") else "/" + namespace


def _launched(node: Node, context: Context, index: int) -> LaunchedNode:
    name = perform(context, node.name)
    namespace = _absolute_namespace(perform(context, node.namespace or ""))
    fqn = namespace.rstrip("/") + "/" + name
    args = [perform(context, a) for a in (node.arguments or [])]
    if node.ros_arguments:
        args += ["--ros-args", *(perform(context, a) for a in node.ros_arguments)]
    args += ["--ros-args", "-r", f"__node:={name}"]
    if namespace != "/":
        args += ["-r", f"__ns:={namespace}"]
    files, dicts = [], []
    for number, entry in enumerate(node.parameters or []):
        if isinstance(entry, dict):
            values = {perform(context, k): _value(context, v) for k, v in entry.items()}
            path = context.param_dir / f"launch_params_{index}_{number}.yaml"
            path.write_text(yaml.safe_dump({fqn: {"ros__parameters": values}}))
            dicts.append(values)
            files.append(str(path))
        else:
            files.append(os.path.abspath(perform(context, entry)))
    for path in files:
        args += ["--params-file", path]
    remaps = [(perform(context, a), perform(context, b)) for a, b in (node.remappings or [])]
    for src, dst in remaps:
        args += ["-r", f"{src}:={dst}"]
    return LaunchedNode(node, perform(context, node.package), perform(context, node.executable),
                        name, namespace, fqn, files, dicts, remaps, args)


def evaluate(description: LaunchDescription, overrides: dict, param_dir: Path) -> Evaluated:
    """What ``ros2 launch FILE name:=value ...`` would start, for ``overrides``."""
    context = Context({}, Path(param_dir))
    declared = [e for e in description.entities if isinstance(e, DeclareLaunchArgument)]
    unknown = set(overrides) - {d.name for d in declared}
    if unknown:
        raise KeyError(f"the launch file declares no argument {sorted(unknown)}")
    for argument in declared:
        if argument.name in overrides:
            value = str(overrides[argument.name])
        elif argument.default_value is not None:
            value = perform(context, argument.default_value)
        else:
            raise KeyError(f"required launch argument {argument.name!r} not given")
        if argument.choices and value not in argument.choices:
            raise ValueError(f"{argument.name}:={value} is not one of {argument.choices}")
        context.configurations[argument.name] = value
    result = Evaluated(dict(context.configurations), [])
    for index, entity in enumerate(description.entities):
        if isinstance(entity, DeclareLaunchArgument) or not entity.runs(context):
            continue
        if isinstance(entity, Node):
            result.nodes.append(_launched(entity, context, index))
        elif isinstance(entity, EmitEvent):
            result.events.append(entity.event)
        elif isinstance(entity, RegisterEventHandler):
            result.handlers.append(entity.event_handler)
        else:
            raise TypeError(f"the stand-in does not evaluate {type(entity).__name__}")
    return result

"""A physics-only SAPIEN 3 scene with the paper's settings (no renderer, no Vulkan needed).

Paper / reference code settings: timestep 1/500 s, 20 solver position iterations,
static and dynamic friction 4.0, restitution 0.01.  The default material and body
config are process-global in SAPIEN and must be set before bodies are created, so
:func:`make_scene` sets them every time.
"""

from __future__ import annotations

TIMESTEP = 1.0 / 500.0
POSITION_ITERATIONS = 20
VELOCITY_ITERATIONS = 1
STATIC_FRICTION = 4.0
DYNAMIC_FRICTION = 4.0
RESTITUTION = 0.01


def apply_paper_settings() -> None:
    """Set SAPIEN's global default material and solver iterations to the paper's values."""
    import sapien
    sapien.physx.set_default_material(STATIC_FRICTION, DYNAMIC_FRICTION, RESTITUTION)
    sapien.physx.set_body_config(solver_position_iterations=POSITION_ITERATIONS,
                                 solver_velocity_iterations=VELOCITY_ITERATIONS)


def make_scene(ground: bool = True, ground_z: float = 0.0, timestep: float = TIMESTEP):
    """``sapien.Scene([PhysxCpuSystem()])`` with the paper's settings.

    Args:
        ground: add a static collision-only ground plane (normal +z) at ``ground_z``.
        timestep: seconds per ``scene.step()``.
    """
    import sapien
    if timestep <= 0:
        raise ValueError(f"timestep must be > 0, got {timestep}")
    apply_paper_settings()
    scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
    scene.set_timestep(timestep)
    if ground:
        add_ground(scene, ground_z)
    return scene


def add_ground(scene, z: float = 0.0):
    """Static collision-only plane at height ``z`` (entity named ``ground``)."""
    return scene.add_ground(z, render=False)

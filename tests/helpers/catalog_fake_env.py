"""TEST DOUBLE for catalogue generation: the audit fake env of datagen_fake_env (no physics), but
with its scene object and acting objects drawn from the asset library the worker was given
(``assets=``, the run's catalogue), so a test can see in the shards which assets a worker's
library served.  Scene meta and trial ``acting`` carry the drawn asset's category and index.
"""

from __future__ import annotations

from types import SimpleNamespace

from helpers.datagen_fake_env import AuditFakeEnv, FakeScene


class CatalogFakeEnv(AuditFakeEnv):
    def __init__(self, assets, **kwargs):
        super().__init__(**kwargs)
        self.assets = assets

    def build_scene(self, rng, split):
        scene = super().build_scene(rng, split)
        if not isinstance(scene, FakeScene):
            return scene
        heavy = self.assets.sample(rng, split, heavy=True)
        scene.meta.update(scene_category=heavy.category, scene_index=heavy.index, scene_source=heavy.source)
        return scene

    def sample_trials(self, scene, scan, applicable, possible, rng, count, split):
        trials = super().sample_trials(scene, scan, applicable, possible, rng, count, split)
        for trial in trials:
            item = self.assets.sample(rng, split, heavy=False)
            trial.acting = SimpleNamespace(category=item.category, index=item.index, seed=item.seed)
        return trials


def make_catalog_fake_env(task: str, env_config: dict, object_points: int, assets=None) -> CatalogFakeEnv:
    """Env factory taking the run's library (``assets``), as the default factory does."""
    if assets is None:
        from sim_datagen.assets import AssetLibrary
        assets = AssetLibrary()
    return CatalogFakeEnv(assets, object_points=object_points, **env_config)

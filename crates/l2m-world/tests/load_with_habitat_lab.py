"""Loads episode files with habitat-lab's own ObjectNavDatasetV1 (PyPI).

Usage: load_with_habitat_lab.py HABITAT_LAB_DIR FILE...

HABITAT_LAB_DIR holds habitat-lab and its config packages, installed with
`pip install --no-deps --target DIR` (see xtask). Only the dataset loader
runs: the simulator modules it imports (habitat_sim, magnum, OpenCV, the
visualisation and structured-config modules) are stubbed, and the package
`__init__` files that import the whole simulator stack are skipped. Prints
one JSON line per file: episodes, and those without goals or view points.
"""
import sys, types, importlib.abc, importlib.machinery, json, gzip, os
from unittest import mock
ROOT = sys.argv[1]
sys.path.insert(0, ROOT)
STUB = ('habitat_sim', 'quaternion', 'cv2', 'gym', 'numba', 'imageio', 'imageio_ffmpeg', 'tqdm', 'scipy', 'magnum', 'pygame', 'torch')
STUB_FULL = ('habitat.config.default_structured_configs', 'habitat.sims.habitat_simulator.habitat_simulator', 'habitat.utils.visualizations')
class Stubber(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def find_spec(self, name, path, target=None):
        if name.split('.')[0] in STUB or any(name == p or name.startswith(p + '.') for p in STUB_FULL):
            return importlib.machinery.ModuleSpec(name, self, is_package=True)
        return None
    def create_module(self, spec):
        class Stub(types.ModuleType):
            def __getattr__(self, attr):
                if attr.startswith('__'):
                    raise AttributeError(attr)
                v = type(attr, (), {}) if attr[:1].isupper() else mock.MagicMock(name=attr)
                setattr(self, attr, v)
                return v
        m = Stub(spec.name)
        m.__path__ = []
        return m
    def exec_module(self, module):
        pass
sys.meta_path.insert(0, Stubber())
# Package shells: their __init__ files (which import the whole simulator
# stack) do not run; the loader's own modules do.
for pkg in ('habitat', 'habitat.core', 'habitat.datasets', 'habitat.datasets.object_nav',
            'habitat.datasets.pointnav', 'habitat.tasks', 'habitat.tasks.nav', 'habitat.sims',
            'habitat.sims.habitat_simulator', 'habitat.utils'):
    m = types.ModuleType(pkg)
    m.__path__ = [os.path.join(ROOT, *pkg.split('.'))]
    sys.modules[pkg] = m
from habitat.datasets.object_nav.object_nav_dataset import ObjectNavDatasetV1
for path in sys.argv[2:]:
    opener = gzip.open if path.endswith('.gz') else open
    with opener(path, 'rt') as f:
        text = f.read()
    ds = ObjectNavDatasetV1.__new__(ObjectNavDatasetV1)
    ds.episodes = []
    ds.goals_by_category = {}
    ds.from_json(text, scenes_dir=None)
    bad = [e.episode_id for e in ds.episodes
           if not e.goals or not all(g.view_points for g in e.goals)]
    print(json.dumps({"file": path, "episodes": len(ds.episodes), "without_goals": bad,
                      "goals_per_episode": sum(len(e.goals) for e in ds.episodes) / max(1, len(ds.episodes))}))

"""``import suspension_gym`` registers the ids with Ray Tune's registry whichever is imported
first, without importing Ray: checked against a stand-in ``ray.tune.registry`` (the real one,
on a local Ray, in test_rllib.py)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

FAKE_REGISTRY = """
ENV_CREATOR = "env_creator"
registered = {}
def register_env(name, creator):
    registered[name] = creator
"""

CHECK = """
import pickle, sys
{imports}
import ray.tune.registry as registry
from suspension_gym import ENV_IDS
assert sorted(registry.registered) == sorted(ENV_IDS.values()), registry.registered
creator = pickle.loads(pickle.dumps(registry.registered[ENV_IDS["full"]]))
single = creator({{"normalize_actions": True}})
vector = creator({{"num_envs": 3, "num_threads": 1}})
assert single.unwrapped.model == "full" and vector.num_envs == 3 and vector.unwrapped.num_threads == 1
print("ok")
"""


@pytest.mark.parametrize("first", ["suspension_gym", "ray"])
def test_the_ids_reach_ray_tunes_registry_in_either_import_order(first, tmp_path):
    package = tmp_path / "ray" / "tune"
    package.mkdir(parents=True)
    (tmp_path / "ray" / "__init__.py").write_text("")
    (package / "__init__.py").write_text("")
    (package / "registry.py").write_text(FAKE_REGISTRY)
    imports = "import suspension_gym" if first == "suspension_gym" else "import ray.tune.registry\nimport suspension_gym"
    code = textwrap.dedent(CHECK.format(imports=imports))
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and run.stdout.strip() == "ok", run.stderr


def test_importing_suspension_gym_imports_no_ray():
    code = "import sys, suspension_gym; assert not any(m == 'ray' or m.startswith('ray.') for m in sys.modules)"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)

"""rl-zoo3 trains on the package's ids with agents/hyperparams/ppo.yml (issue 18, point 3): its keys
(``normalize`` as text, the ``lin_1e-3`` schedule, ``policy_kwargs`` as text) are rl-zoo3's format."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_rl_zoo3_trains_ppo_with_the_yaml(tmp_path):
    import rl_zoo3  # noqa: F401  (the dev extra installs it: pip install -e ".[dev]" -c constraints.txt)

    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "ttb_env/TrainTrackBridge-v1",
           "--gym-packages", "ttb_env", "--conf-file", str(ROOT / "agents" / "hyperparams" / "ppo.yml"),
           "-n", "128", "--hyperparams", "n_envs:1", "n_steps:64", "batch_size:32", "n_epochs:1",
           # (make_vec_env's default render_mode "rgb_array": the same compiled physics)
           "--env-kwargs", "mr:8", "irregularity_components:200",
           "--eval-freq", "-1", "--seed", "0", "--log-interval", "-1", "-f", str(tmp_path / "logs")]
    r = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr[-3000:]
    run = tmp_path / "logs" / "ppo" / "ttb_env-TrainTrackBridge-v1_1"
    model = run / "ttb_env-TrainTrackBridge-v1.zip"
    assert model.is_file() and model.stat().st_size > 0, sorted(p.name for p in run.iterdir())
    assert (run / "ttb_env-TrainTrackBridge-v1" / "vecnormalize.pkl").is_file()     # the yml's normalize

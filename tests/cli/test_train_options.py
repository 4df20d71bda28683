"""`mesh train`'s options build one typed PipelineConfig: `--ppo KEY=VALUE` is parsed against PPOConfig's
field types in one place (a bad key or value is a one-line usage error naming the settings), and the
config reaches every job's PPO settings as given."""

from __future__ import annotations

from dataclasses import fields

import pytest
import typer

from mesh.cli import main
from mesh.cli.train import ppo_settings
from mesh.learn.pipeline import DEFAULT_PPO, PipelineConfig, library_ppo, ppo_jobs
from mesh.learn.ppo import PPOConfig


def test_values_take_their_fields_types():
    ppo, steps = ppo_settings(library_ppo(), ["learning_rate=1", "net_arch=[32,32]", "n_epochs=3.0",
                                              "activation=tanh", "init_actor=", 'reward={"shaping_mode": "shared"}',
                                              "total_steps=5000"], n_envs=16, shaping_horizon=1e6)
    assert isinstance(ppo, PPOConfig) and ppo.learning_rate == 1.0 and isinstance(ppo.learning_rate, float)
    assert ppo.net_arch == (32, 32) and ppo.n_epochs == 3 and isinstance(ppo.n_epochs, int)
    assert ppo.activation == "tanh" and ppo.init_actor == "" and ppo.n_envs == 16 and steps == 5000
    # --ppo reward=... replaces the reward settings, --shaping-horizon's among them (as before the types)
    assert ppo.reward.shaping_mode == "shared" and ppo.reward.shaping_horizon == PPOConfig().reward.shaping_horizon
    assert ppo.actor_warmup_steps == DEFAULT_PPO["actor_warmup_steps"]  # the library's defaults stay
    assert ppo_settings(library_ppo(), [], shaping_horizon=1e6)[0].reward.shaping_horizon == 1e6


@pytest.mark.parametrize("item, words", [
    ("no_such_setting=1", "'no_such_setting' is no PPO setting"),
    ("n_envs=abc", 'n_envs="abc" is not a whole number'),
    ("n_envs=1.5", "n_envs=1.5 is not a whole number"),
    ("learning_rate=fast", 'learning_rate="fast" is not a number'),
    ("net_arch=64", "net_arch=64 is not a list of whole numbers"),
    ("activation=3", "activation=3 is not a word"),
])
def test_a_bad_key_or_value_names_the_settings(item, words):
    with pytest.raises(typer.BadParameter) as info:
        ppo_settings(library_ppo(), [item])
    message = str(info.value)
    assert words in message and "the settings are " + ", ".join(f.name for f in fields(PPOConfig)) in message


def test_the_command_line_refuses_them_in_one_line(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("MESH_CACHE", str(tmp_path / "cache"))
    for args in (["--ppo", "no_such_setting=1"], ["--ppo", "n_envs"], ["--ppo", 'reward={"colour": 1}']):
        with pytest.raises(SystemExit) as stop:
            main(["train", "--layout", "cramped_room", *args])
        out, err = capsys.readouterr()
        assert stop.value.code == 2 and out == "" and err.count("\n") == 1, err
        assert err.startswith("error: Invalid value for '--ppo': ") and err.endswith(
            "Try 'mesh train --help' for help.\n")
    assert not (tmp_path / "cache" / "train").exists()  # nothing started


def test_the_typed_config_reaches_every_job():
    cfg = PipelineConfig(layouts=["cramped_room"], strategies=False, ppo_seeds=[0, 3],
                         ppo=ppo_settings(library_ppo(), ["ent_coef=0.05", "net_arch=[32,32]"], n_envs=64)[0])
    jobs = ppo_jobs(cfg, "cramped_room")
    assert [j.name for j in jobs] == ["baseline", "baseline-s3"]
    for job, seed in zip(jobs, (0, 3), strict=True):
        conf = PPOConfig.from_dict(job.config["ppo"])
        assert (conf.ent_coef, conf.net_arch, conf.n_envs, conf.seed) == (0.05, (32, 32), 64, seed)
        assert conf.init_actor == "bc" and conf.total_steps == 4_000_000  # the library's, the layout's steps

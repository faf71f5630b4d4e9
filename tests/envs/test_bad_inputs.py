"""Bad input gets a clear error naming the parameter, before any work (issue 20, point 1): scenario
parameters, TOML files, env configuration, reset options, actions, stepping past the end."""

import math

import gymnasium as gym
import numpy as np
import pytest

import ttb_env  # noqa: F401
from ttb_env.params import (BridgeParams, Scenario, SolverParams, TrackParams, TrainParams, load_scenario,
                            paper_car)

ID = "ttb_env/TrainTrackBridge-v0"


@pytest.mark.parametrize("make,name", [
    (lambda: BridgeParams(lb=20000.0), "lb"),          # mm for m
    (lambda: BridgeParams(E=29.43), "E"),              # GPa for Pa
    (lambda: BridgeParams(lb=True), "lb"),             # a bool is not a length
    (lambda: BridgeParams(lb="20"), "lb"),             # nor is a string
    (lambda: TrackParams(kf=1e15), "kf"),
    (lambda: TrainParams(n_vehicles=10**6), "n_vehicles"),
    (lambda: TrainParams(n_vehicles=2.0), "n_vehicles"),
    (lambda: SolverParams(mr=100000), "mr"),
    (lambda: SolverParams(dt=True), "dt"),
    (lambda: Scenario(speed=1e7), "speed"),
    (lambda: Scenario(speed=complex(20.0, 1.0)), "speed"),
])
def test_out_of_range_parameters_name_the_field(make, name):
    with pytest.raises(ValueError, match=rf"\.{name} = .* is invalid: valid range is"):
        make()


def test_numpy_scalars_are_numbers():
    t = TrainParams(n_vehicles=np.int64(3), spacing=np.float64(24.0))
    assert t.n_vehicles == 3 and type(t.n_vehicles) is int and type(t.spacing) is float
    assert SolverParams(mb=np.int32(4), dt=np.float32(1e-3)).mb == 4


def test_time_step_must_resolve_the_rail_excitation():
    """dt against the highest rail mode: an axle at speed v excites rail mode mr at v (mr + 1/2) / 2 (lb + 2 l0)
    [Hz]; fewer than 2.5 steps per period is refused (the default env at 90 m/s: mr = 700 ended every episode
    in a spurious lift-off, mr = 450 rides as mr = 32)."""
    sc = paper_car(mb=2, mr=128)
    L = sc.bridge.lb + 2 * sc.track.l0
    dt_max = 2.0 * L / (2.5 * (128 + 0.5) * 200.0)   # the largest time step at 200 m/s
    with pytest.raises(ValueError, match=r"SolverParams\.dt .* at v = 200 m/s .* rail mode mr=128"):
        paper_car(mb=2, mr=128, dt=1.01 * dt_max).replace(speed=200.0)
    paper_car(mb=2, mr=128, dt=0.99 * dt_max).replace(speed=200.0)  # resolved: accepted
    paper_car(mb=2, mr=128, dt=1.01 * dt_max).replace(speed=0.0)    # at rest nothing is excited
    with pytest.raises(ValueError, match=r"dt .* at v = 90 m/s .* mr=700"):
        gym.make(ID, mr=700)          # checked at the top of speed_range, at construction
    env = gym.make(ID, mr=300, speed_range=(40.0, 50.0))
    with pytest.raises(ValueError, match=r"dt .* at v = 250 m/s"):
        env.reset(seed=0, options={"speed": 250.0})   # a faster reset option is checked too


@pytest.mark.parametrize("text,match", [
    ("", "no content"),
    ("sped = 30\n", r"unknown key\(s\) \['sped'\]"),
    ("[brigde]\nlb = 20\n", r"unknown key\(s\) \['brigde'\]"),
    ("[bridge]\nlb = 20000\nE = 29.43\n", r"BridgeParams\.lb = 20000"),
    ("bridge = 3\n", "bridge = 3 is invalid"),
    ("[bridge\n", "not a valid TOML file"),
    # issue 34, point 9: values in other units than SI
    ("[track]\nEI = 8600\n", r"TrackParams\.EI = 8600.0 is invalid: .*probably in other units"),  # kN m^2
    ('[train.vehicle]\nkind = "car2"\nmass = 43.9\n',
     r"RigidCarVehicle\.mass = 43.9 is invalid: valid range is \[1000, 200000\] \[kg\].*probably in other units"),
    ('[train.vehicle]\nkind = "full"\nbody_mass = 47.8\n', r"FullCarVehicle\.body_mass = 47.8 .*other units"),
    ("[track]\nkf = 131600\n", r"TrackParams\.kf = 131600.0 .*other units"),           # kN/m^2
])
def test_bad_toml_is_refused_with_the_key(tmp_path, text, match):
    p = tmp_path / "case.toml"
    p.write_text(text)
    with pytest.raises(ValueError, match=match):
        load_scenario(p)


@pytest.mark.parametrize("kwargs,name", [
    ({"speed_range": (1e-3, 1e-3)}, "speed_range"),
    ({"speed_range": (40.0, 1e4)}, "speed_range"),
    ({"speed_range": (True, 2.0)}, "speed_range"),
    ({"control_interval": True}, "control_interval"),
    ({"irregularity_components": 10**8}, "irregularity_components"),
    ({"irregularity_components": 2.5}, "irregularity_components"),
    ({"n_vehicles": 10**6}, "n_vehicles"),
    ({"mr": 100000}, "mr"),
    ({"approach_length": True}, "approach_length"),
    # issue 34, point 3: inside the old ranges, but over- or underflowing (or a unit error)
    ({"a_ref": 1e-300}, "a_ref"),                          # was a ZeroDivisionError at the first step
    ({"stroke_limit": 1e-300}, "stroke_limit"),            # was an infinite observation at reset
    ({"irregularity_band": (1e-9, 1e9)}, "irregularity_band"),  # was a MemoryError for 35.7 TiB
    ({"irregularity_band": (5.0, 5.0)}, "irregularity_band"),   # was an error of the profile at reset
    ({"irregularity_scale": 1e300}, "irregularity_scale"),
    ({"w_pitch": 1e300}, "w_pitch"),
    ({"safety_penalty": 1e300}, "safety_penalty"),
    ({"vehicle_spacing": (1.0, 2.0)}, "spacing"),          # was a TypeError (benchmarks/stress_envs.py)
])
def test_bad_env_configuration_is_refused_at_construction(kwargs, name):
    with pytest.raises(ValueError, match=rf"{name} = .* is invalid"):
        gym.make(ID, **kwargs)


def test_unknown_render_mode_is_refused():
    from ttb_env.envs.ttb import TrainTrackBridgeEnv

    with pytest.raises(ValueError, match="render_mode = 'human' is invalid"):
        TrainTrackBridgeEnv(render_mode="human")   # (gymnasium.make wraps "human" in its pygame viewer)


def test_numpy_scalars_configure_an_env():
    env = gym.make(ID, n_vehicles=np.int64(3), control_interval=np.float64(0.01), speed_range=(np.float32(50), 60.0))
    assert env.unwrapped.Nv == 3 and env.action_space.shape == (12,)


def test_too_many_envs_are_refused_before_allocating():
    with pytest.raises(ValueError, match=r"num_envs = 1000000 envs needs about .* GiB"):
        gym.make_vec(ID, num_envs=10**6, vectorization_mode="vector_entry_point")


@pytest.mark.parametrize("options,name", [
    ({"irregularity_seed": 2.7}, "irregularity_seed"),
    ({"irregularity_seed": True}, "irregularity_seed"),
    ({"speed": 1e-3}, "speed"),
    ({"speed": "fast"}, "speed"),
    ({"speed": math.nan}, "speed"),
    ({"irregularity": "german-mid"}, "irregularity"),
])
def test_bad_reset_options_name_the_option(options, name):
    env = gym.make(ID)
    with pytest.raises(ValueError, match=rf"options\['{name}'\] = .* is invalid"):
        env.reset(seed=0, options=options)
    with pytest.raises(ValueError, match="reset options"):
        env.reset(seed=0, options={"sped": 30.0})


def test_bad_actions_and_stepping_past_the_end():
    env = gym.make(ID, speed_range=(90.0, 90.0), mr=8)
    env.reset(seed=0)
    n = env.action_space.shape[0]
    for bad, match in ((np.zeros(n, complex), "real commands"), ("abc", "array of real commands"),
                       ([None] * n, "real commands"),
                       (np.zeros(n - 1), "action shape"), (np.full(n, np.nan), "finite")):
        with pytest.raises(ValueError, match=match):
            env.step(bad)
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(np.zeros(n))
        done = term or trunc
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.zeros(n))
    env.reset(seed=1)
    env.step(np.zeros(n))   # a new episode steps again


def test_a_passage_too_long_for_memory_is_refused_before_it_runs():
    """Issue 34, point 3: ``ttb simulate --speed 1e-6`` was a numpy MemoryError (2.1e11 steps)."""
    from ttb_env.solver.passage import simulate

    with pytest.raises(ValueError, match=r"a passage at speed = 1e-06 m/s \(214000000000 steps .* GiB"):
        simulate(paper_car().replace(speed=1e-6))


def test_a_slow_reset_option_is_refused_before_its_records_are_allocated(monkeypatch):
    """Issue 34, point 3: the memory check on every allocation a parameter sizes, here the longer records of a
    reset at a speed below ``speed_range``; refused before any state changes (the env resets afterwards)."""
    import ttb_env.params as P
    from ttb_env.envs.core import EnvCore

    env = gym.make(ID, speed_range=(80.0, 90.0))
    env.reset(seed=0)
    need = EnvCore.bytes_per_env(env.unwrapped.task)
    pages = int(4 * need) // 4096  # a machine of ~4x one env: the env fits, 80x its records at 1 m/s do not
    monkeypatch.setattr(P.os, "sysconf", lambda name: 4096 if name == "SC_PAGE_SIZE" else pages)
    with pytest.raises(ValueError, match=r"options\['speed'\] = 1.0 m/s \(\d+ solver steps an episode\) needs about"):
        env.reset(seed=1, options={"speed": 1.0})
    obs, _ = env.reset(seed=0)
    assert np.isfinite(env.step(env.action_space.sample())[0]).all() and env.unwrapped.speed >= 80.0

"""Parameter validation: every rule raises a ValueError naming field, value and range."""

import math

import pytest

from ttb_env.params import (BridgeParams, FullCarVehicle, RigidCarVehicle, Scenario, SolverParams,
                            SprungMassVehicle, TrackParams, TrainParams, load_scenario, paper_car,
                            paper_sprung, save_scenario)


@pytest.mark.parametrize("cls,field,value", [
    (BridgeParams, "lb", -20.0), (BridgeParams, "lb", 0.0), (BridgeParams, "E", -1.0),
    (BridgeParams, "I", 0.0), (BridgeParams, "mass", -5.0), (BridgeParams, "damping", -1.0),
    (BridgeParams, "E", math.nan), (BridgeParams, "lb", math.inf), (BridgeParams, "mass", "heavy"),
    (TrackParams, "EI", 0.0), (TrackParams, "mass", -1.0), (TrackParams, "kf", 0.0),
    (TrackParams, "cf", -1.0), (TrackParams, "damping", math.nan),
    (SprungMassVehicle, "mv", 0.0), (SprungMassVehicle, "kv", -1.0), (SprungMassVehicle, "cv", -1.0),
    (RigidCarVehicle, "pitch_inertia", 0.0), (RigidCarVehicle, "lv", -18.0),
    (FullCarVehicle, "bogie_mass", 0.0), (FullCarVehicle, "ks", -7e5), (FullCarVehicle, "axle_mass", -1.0),
    (SolverParams, "dt", 0.0), (SolverParams, "dt", -1e-3),
])
def test_bad_scalar_rejected_with_field_value_and_range(cls, field, value):
    with pytest.raises(ValueError) as e:
        cls(**{field: value})
    msg = str(e.value)
    assert f"{cls.__name__}.{field}" in msg and repr(value)[:6] in msg and "valid range" in msg


@pytest.mark.parametrize("field", ["mb", "mr"])
@pytest.mark.parametrize("value", [0, -3, 2.5, True])
def test_mode_counts_at_least_one(field, value):
    with pytest.raises(ValueError, match=rf"SolverParams.{field}.*an integer in \[1, "):
        SolverParams(**{field: value})


def test_l0_too_short_for_eq3():
    t = TrackParams()
    assert abs(t.l0_min - 2 * math.pi * (4 * t.EI / t.kf) ** 0.25) < 1e-12
    TrackParams(l0=t.l0_min * 1.001)
    with pytest.raises(ValueError, match=r"TrackParams.l0 = .*Eq. 3"):
        TrackParams(l0=0.9 * t.l0_min)
    with pytest.raises(ValueError, match=r"TrackParams.l0"):  # softer bed needs longer rail
        TrackParams(kf=1e6, l0=10.0)


def test_time_step_must_resolve_highest_bridge_mode():
    b = BridgeParams()
    f8 = b.frequency(8)
    Scenario(solver=SolverParams(mb=8, dt=0.49 / f8))
    with pytest.raises(ValueError, match=r"SolverParams.dt = .*bridge mode mb=8"):
        Scenario(solver=SolverParams(mb=8, dt=0.6 / f8))
    with pytest.raises(ValueError, match=r"SolverParams.dt"):
        Scenario(solver=SolverParams(mb=30, dt=1e-3))


def test_choices_offsets_spacing_speed():
    with pytest.raises(ValueError, match="SolverParams.window"):
        SolverParams(window="bridges")
    with pytest.raises(ValueError, match="SolverParams.initial"):
        SolverParams(initial="dynamic")
    with pytest.raises(ValueError, match="SprungMassVehicle.axle_offsets"):
        SprungMassVehicle(axle_offsets=(0.0, 18.0, 10.0))
    with pytest.raises(ValueError, match="SprungMassVehicle.axle_offsets"):
        SprungMassVehicle(axle_offsets=(1.0,))
    with pytest.raises(ValueError, match="TrainParams.spacing"):
        TrainParams(RigidCarVehicle(lv=18.0), 3, 17.0)
    with pytest.raises(ValueError, match="TrainParams.n_vehicles"):
        TrainParams(n_vehicles=0)
    with pytest.raises(ValueError, match="FullCarVehicle.wheelbase"):
        FullCarVehicle(wheelbase=20.0)
    with pytest.raises(ValueError, match="Scenario.speed"):
        Scenario(speed=-1.0)
    with pytest.raises(ValueError, match="Scenario.x_start"):
        Scenario(x_start=1e6)


def test_presets_match_paper():
    s = paper_sprung()
    assert s.train.axle_distances == [0, 18, 24, 42, 48, 66, 72, 90, 96, 114]
    assert s.track.kf == 2 * 65.8e6 and s.track.EI == 2 * 4.3e6 and s.bridge.lb + 2 * s.track.l0 == 100
    c = paper_car()
    assert c.train.vehicle.mass == 43900 and c.train.vehicle.axle_offsets == (0.0, 18.0)


@pytest.mark.parametrize("make", [paper_sprung, paper_car,
                                  lambda: Scenario(train=TrainParams(FullCarVehicle(), 3, 26.0), speed=83.3)])
def test_toml_round_trip(tmp_path, make):
    s = make()
    p = tmp_path / "case.toml"
    save_scenario(s, p)
    assert load_scenario(p) == s
    text = p.read_text().replace("kf = 131600000.0", "kf = -1.0")
    p.write_text(text)
    with pytest.raises(ValueError, match="TrackParams.kf"):
        load_scenario(p)


def test_unknown_toml_key_rejected(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[bridge]\nspan = 20.0\n")
    with pytest.raises(ValueError, match="unknown key.*span"):
        load_scenario(p)

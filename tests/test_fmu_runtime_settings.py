"""Parameter values by name -> the physics' settings objects, assembled in one place.

Sources of truth: the dataclasses themselves (their fields, defaults and own validation), and the
FMU interface contract (an FMU's parameter start values are the physics' defaults, so assembling an
FMU's default parameters gives the default settings).
"""
from __future__ import annotations

import pytest

from fullcar.assembly import settings_from_parameters
from fullcar.fmi.cores.plant import PlantCore
from fullcar.fmi.cores.road import RoadCore
from fullcar.fmi.cores.skyhook import SkyhookCore
from fullcar.lqg_settings import LqgSettings
from fullcar.params import ParameterError, VehicleParams
from fullcar.plant import PlantSettings
from fullcar.road import RoadSettings
from fullcar.skyhook import SkyhookSettings


def test_each_name_goes_to_the_settings_that_have_it():
    vehicle, lqg, sky = settings_from_parameters({"m": 1600.0, "q1": 0.5, "u_max": 800.0, "mode": "semi_active"},
                                                 VehicleParams, LqgSettings, SkyhookSettings)
    assert vehicle == VehicleParams(m=1600.0)
    assert lqg == LqgSettings(q1=0.5, u_max=800.0)  # u_max is a field of both
    assert sky == SkyhookSettings(u_max=800.0, mode="semi_active")


def test_nothing_given_is_every_default():
    assert settings_from_parameters({}, PlantSettings, RoadSettings) == (PlantSettings(), RoadSettings())


def test_a_name_no_settings_has_is_refused_by_name_unless_ignored():
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) colour, q9 \(not a field of VehicleParams, PlantSettings\)"):
        settings_from_parameters({"q9": 1.0, "colour": "red", "m": 1.0}, VehicleParams, PlantSettings)
    (lqg,) = settings_from_parameters({"active": False, "q2": 1.0}, LqgSettings, ignore=("active",))
    assert lqg == LqgSettings(q2=1.0)


def test_a_value_out_of_range_is_refused_by_the_settings_that_own_it():
    with pytest.raises(ParameterError, match=r"parameter m = -1\.0 must be > 0"):
        settings_from_parameters({"m": -1.0}, VehicleParams)
    with pytest.raises(ValueError, match=r"max_substep = 0\.0 must be a positive finite time"):
        settings_from_parameters({"max_substep": 0.0}, VehicleParams, PlantSettings)


@pytest.mark.parametrize("core, method, expected", [
    (PlantCore, "settings", (VehicleParams(), PlantSettings())),
    (RoadCore, "settings", RoadSettings()),
    (SkyhookCore, "skyhook_inputs", (VehicleParams(), SkyhookSettings())),
], ids=["plant", "road", "skyhook"])
def test_an_fmus_default_parameters_assemble_to_the_default_settings(core, method, expected):
    assert getattr(core(), method)() == expected


def test_a_core_refuses_a_value_with_the_settings_message_and_keeps_the_old_one():
    c = SkyhookCore()
    with pytest.raises(ParameterError, match=r"parameter mode = 'hard' must be one of active, semi_active"):
        c.set_value("mode", "hard")
    with pytest.raises(ParameterError, match=r"parameter u_max = -5\.0 must be > 0"):
        c.set_value("u_max", -5.0)
    assert c.values["mode"] == "active" and c.values["u_max"] == 5000.0
    c.set_value("c_sky", 100.0)
    assert c.skyhook_settings().c_sky == 100.0

"""Joint roles for the three shared skeletons, the name/tree fallback, and unit detection."""

from __future__ import annotations

import numpy as np
import pytest

from affectmotion.evaluate.body import detect_units, to_body
from affectmotion.mocap.bvh import read_bvh
from affectmotion.mocap.positions import read_position_csv
from affectmotion.mocap.roles import (
    REQUIRED_ROLES,
    ROLES,
    RoleNotFoundError,
    _generic_roles,
    find_roles,
    roles_for,
)


@pytest.fixture(scope="module")
def bandai(data_root):
    return read_bvh(data_root / "bandai/dataset-1/data/dataset-1_walk_normal_001.bvh")


@pytest.fixture(scope="module")
def moda_bvh(data_root):
    return read_bvh(data_root / "moda/bvh/AV_8Walk_Meredith_HVHA_Rep1.bvh")


@pytest.fixture(scope="module")
def moda_csv(data_root):
    return read_position_csv(data_root / "moda/positions/AV_StraightWalk_Mered_NVNA.csv")


def test_bandai_roles(bandai):
    rm = roles_for(bandai)
    assert rm.kind == "bandai"
    assert set(rm.indices) == set(ROLES)
    assert rm.point_name("shoulder_l") == "UpperArm_L"
    assert rm.point_name("elbow_r") == "LowerArm_R"
    assert rm.point_name("ankle_l") == "Foot_L"
    assert rm.point_name("pelvis") == "Hips"
    # Bandai's head end site has zero length: the head stands in for the head top
    assert rm.substituted == {"head_top": "head"}
    assert rm["head_top"] == rm["head"]


def test_moda_bvh_roles(moda_bvh):
    rm = roles_for(moda_bvh)
    assert rm.kind == "moda-bvh"
    assert rm.point_name("shoulder_r") == "RightArm"
    assert rm.point_name("knee_l") == "LeftLeg"
    assert rm.point_name("toe_r") == "RightToeBase"
    assert rm.point_name("head_top") == "Head_end"
    assert rm.substituted == {}


def test_ecu3_roles_by_index(moda_csv):
    rm = roles_for(moda_csv)
    assert rm.kind == "ecu3"
    raw = moda_csv.names
    assert raw[rm["wrist_r"]] == "Right Hand"  # not the duplicate "Right Hand " point
    assert rm["wrist_r"] == 11 and rm["wrist_l"] == 19
    assert raw[rm["ankle_l"]] == "Left Foot"
    assert raw[rm["head_top"]].startswith("Head")
    # the role points really sit where their names say: the head top is the highest point
    frame = moda_csv.positions[0]
    assert frame[rm["head_top"], 1] == pytest.approx(frame[:, 1].max())


@pytest.mark.parametrize("which", ["bandai", "moda_bvh"])
def test_generic_fallback_matches_known_mappings(which, request):
    motion = request.getfixturevalue(which)
    sk = motion.skeleton
    names, parents = sk.point_names(True), sk.point_parents(True)
    known = roles_for(motion)
    generic, _ = _generic_roles(names, parents)
    core = [r for r in REQUIRED_ROLES]
    assert {r: generic[r] for r in core} == {r: known[r] for r in core}


def _renamed(names: list[str], mapping: dict[str, str]) -> list[str]:
    return [mapping.get(n, f"bone{i}") for i, n in enumerate(names)]


def test_generic_fallback_on_foreign_names(bandai):
    sk = bandai.skeleton
    names, parents = sk.point_names(True), sk.point_parents(True)
    mixamo = {
        "Hips": "mixamorig:Hips", "Spine": "mixamorig:Spine", "Chest": "mixamorig:Spine1",
        "Neck": "mixamorig:Neck", "Head": "mixamorig:Head", "Head_end": "mixamorig:HeadTop_End",
        "Shoulder_L": "mixamorig:LeftShoulder", "UpperArm_L": "mixamorig:LeftArm",
        "LowerArm_L": "mixamorig:LeftForeArm", "Hand_L": "mixamorig:LeftHand",
        "Shoulder_R": "mixamorig:RightShoulder", "UpperArm_R": "mixamorig:RightArm",
        "LowerArm_R": "mixamorig:RightForeArm", "Hand_R": "mixamorig:RightHand",
        "UpperLeg_L": "mixamorig:LeftUpLeg", "LowerLeg_L": "mixamorig:LeftLeg",
        "Foot_L": "mixamorig:LeftFoot", "Toes_L": "mixamorig:LeftToeBase",
        "UpperLeg_R": "mixamorig:RightUpLeg", "LowerLeg_R": "mixamorig:RightLeg",
        "Foot_R": "mixamorig:RightFoot", "Toes_R": "mixamorig:RightToeBase",
    }  # fmt: skip
    cmu = {
        "Hips": "root", "Spine": "lowerback", "Chest": "thorax", "Neck": "lowerneck",
        "Head": "head", "Shoulder_L": "lclavicle", "UpperArm_L": "lhumerus",
        "LowerArm_L": "lradius", "Hand_L": "lwrist", "Shoulder_R": "rclavicle",
        "UpperArm_R": "rhumerus", "LowerArm_R": "rradius", "Hand_R": "rwrist",
        "UpperLeg_L": "lfemur", "LowerLeg_L": "ltibia", "Foot_L": "lfoot", "Toes_L": "ltoes",
        "UpperLeg_R": "rfemur", "LowerLeg_R": "rtibia", "Foot_R": "rfoot", "Toes_R": "rtoes",
    }  # fmt: skip
    known = roles_for(bandai)
    for mapping in (mixamo, cmu):
        rm = find_roles(_renamed(names, mapping), parents)
        assert rm.kind == "generic"
        for r in (*REQUIRED_ROLES, "toe_l", "toe_r", "neck", "chest"):
            assert rm[r] == known[r], (mapping["Hips"], r)


def test_missing_role_is_a_clear_error(bandai):
    sk = bandai.skeleton
    names = [n.replace("LowerLeg", "Segment") for n in sk.point_names(True)]
    with pytest.raises(RoleNotFoundError, match="left knee"):
        find_roles(names, sk.point_parents(True))
    with pytest.raises(RoleNotFoundError, match="parent"):
        find_roles(["a", "b", "c"])


def test_units_detected_from_body_size(bandai, moda_bvh, moda_csv):
    b = to_body(bandai)
    assert b.units == "cm"
    assert 1.1 < b.size < 1.6  # leg + trunk + head chain, metres
    assert to_body(moda_bvh).units == "in"
    m = to_body(moda_csv)
    assert m.units == "in"
    # stature of the position skeleton (head top above the lowest foot point) ~ 1.7-1.8 m
    y = m.positions[..., 1]
    assert 1.6 < np.median(y.max(1) - y.min(1)) < 1.9
    rm = roles_for(bandai)
    metres = bandai.positions(include_end_sites=True) * 0.01
    assert detect_units(metres, rm) == "m"
    assert detect_units(metres * 1000, rm) == "mm"

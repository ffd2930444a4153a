"""char_cfg skeletons of any shape AnimatedDrawings accepts: numbered arms, quadrupeds, no arms, tails, two heads."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

import body_plans as bp
from rig2wave.domain import CANONICAL_JOINTS
from rig2wave.drawing.body_plan import normalize_skeleton
from rig2wave.drawing.char_cfg import describe_roles, read_char_cfg_joints
from rig2wave.errors import InputError

NAMES = [n for n, _ in CANONICAL_JOINTS]


def _read(tmp_path, plan, edit=None, **kw):
    p = bp.write_character(plan, tmp_path / plan)
    if edit:
        data = yaml.safe_load(p["joints"].read_text())
        edit(data)
        p["joints"].write_text(yaml.safe_dump(data))
    img, mask = bp.drawing(plan)
    return read_char_cfg_joints(p["joints"], mask.shape, mask=mask, image=img, **kw), {
        n: np.array(loc, np.float32) for n, _, loc in bp.PLANS[plan]}


def test_six_arms_numbered_without_plain_twin(tmp_path):
    r, loc = _read(tmp_path, "six_arms")
    assert r.body_plan == "biped" and not r.virtual and not r.free_parents
    assert list(r.joints)[:len(NAMES)] == NAMES
    # the first copy is promoted to the canonical arm, the others are extra arms of their own numbers
    for side in ("right", "left"):
        assert np.array_equal(r.joints[f"{side}_arm"], loc[f"{side}_shoulder1"])
        assert np.array_equal(r.joints[f"{side}_hand"], loc[f"{side}_hand1"])
        for k in (2, 3):
            assert np.array_equal(r.joints[f"{side}_arm_{k}"], loc[f"{side}_shoulder{k}"])
            assert np.array_equal(r.joints[f"{side}_forearm_{k}"], loc[f"{side}_elbow{k}"])
            assert f"{side}_shoulder_{k}" in r.joints  # its own clavicle
    assert r.roles["right_shoulder1"] == {"joint": "right_arm", "moves": "driven by the motion"}
    assert r.roles["left_elbow3"] == {"joint": "left_forearm_3", "moves": "like left_forearm"}
    assert "right_elbow2 -> right_forearm_2: like right_forearm" in describe_roles(r.meta())


def test_ignore_keeps_the_promoted_limbs(tmp_path):
    r, loc = _read(tmp_path, "six_arms", extra_joints="ignore")
    assert list(r.joints) == NAMES and np.array_equal(r.joints["left_arm"], loc["left_shoulder1"])
    assert r.roles["right_hand3"]["moves"].startswith("ignored")


def test_quadruped_front_legs_hang_from_the_chest(tmp_path):
    r, loc = _read(tmp_path, "quadruped")
    assert r.body_plan == "quadruped" and not r.virtual
    assert list(r.joints) == NAMES
    for side in ("right", "left"):  # front legs (nearer the torso) take the arm chain, hind legs the legs
        assert np.array_equal(r.joints[f"{side}_arm"], loc[f"{side}_hip_f"])
        assert np.array_equal(r.joints[f"{side}_hand"], loc[f"{side}_foot_f"])
        assert np.array_equal(r.joints[f"{side}_up_leg"], loc[f"{side}_hip_b"])
        assert np.array_equal(r.joints[f"{side}_foot"], loc[f"{side}_foot_b"])
    assert np.array_equal(r.joints["hips"], loc["root"]) and np.array_equal(r.joints["chest"], loc["torso"])
    assert describe_roles(r.meta())[0] == "body plan: quadruped"


def test_quadruped_found_without_tags(tmp_path):
    """Numbered legs: the pair whose hips are nearer the torso are the front legs."""
    ren = {"_b": "1", "_f": "2"}

    def untag(d):
        for j in d["skeleton"]:
            for a, b in ren.items():
                j["name"] = j["name"].replace(a, b)
                if j["parent"]:
                    j["parent"] = j["parent"].replace(a, b)
    r, loc = _read(tmp_path, "quadruped", untag)
    assert r.body_plan == "quadruped"
    assert np.array_equal(r.joints["right_arm"], loc["right_hip_f"])


def test_no_arms_gets_virtual_arms(tmp_path):
    r, _ = _read(tmp_path, "no_arms")
    assert list(r.joints) == NAMES
    assert r.virtual == sorted(f"{s}_{p}" for s in ("right", "left") for p in ("shoulder", "arm", "forearm", "hand"))
    img, mask = bp.drawing("no_arms")
    for n in r.virtual:  # stubs lie on the character, near the chest
        x, y = np.round(r.joints[n]).astype(int)
        assert mask[y, x] and np.linalg.norm(r.joints[n] - r.joints["chest"]) < 30, n
    assert "(right_arm) -> right_arm: virtual: the drawing has no such limb; no vertex follows it" in \
        describe_roles(r.meta())


def test_tail_is_free_and_two_heads(tmp_path):
    r, loc = _read(tmp_path, "tail")
    assert r.free_parents == {"tail1": "hips", "tail2": "tail1", "tail3": "tail2"}
    assert np.array_equal(r.joints["tail3"], loc["tail3"])
    assert r.roles["tail2"]["moves"] == "keeps its rest pose on tail1"
    r, loc = _read(tmp_path, "two_heads")
    assert np.array_equal(r.joints["head_2"], loc["neck2"]) and r.roles["neck2"]["moves"] == "like head"


def test_free_names_that_clash_with_the_rig_are_prefixed():
    J = {n: np.array([float(x), float(y)]) for n, _, (x, y) in bp.PLANS["tail"]}
    P = {n: p for n, p, _ in bp.PLANS["tail"]}
    J["head"], P["head"] = np.array([128.0, 40.0]), "neck"  # AD has no 'head'; the rig does
    J["spine_2"], P["spine_2"] = np.array([128.0, 41.0]), "head"
    n = normalize_skeleton(J, P, "c.yaml")
    assert n.renamed["head"] == "x_head" and n.renamed["spine_2"] == "x_spine_2"
    assert n.parents["x_spine_2"] == "x_head"


@pytest.mark.parametrize("plan, edit, kw, match", [
    ("six_arms", None, {"body_plan": "quadruped"}, "declared a quadruped but has arm joints"),
    ("quadruped", lambda d: d.update(skeleton=[j for j in d["skeleton"] if not j["name"].endswith("_f")
                                               or j["name"].startswith("left")]), {"body_plan": "quadruped"},
     "needs a front and a hind right leg"),
    ("no_arms", lambda d: d.update(skeleton=[j for j in d["skeleton"] if j["name"] != "neck"]), {},
     "lacks the trunk joint\\(s\\) neck"),
])
def test_body_plan_errors(tmp_path, plan, edit, kw, match):
    with pytest.raises(InputError, match=match):
        _read(tmp_path, plan, edit, **kw)


def test_built_rig_skins_no_vertex_to_virtual_joints(tmp_path):
    from rig2wave.build import BuildConfig, build_character
    from rig2wave.drawing import DrawingConfig

    p = bp.write_character("no_arms", tmp_path / "c")
    ch = build_character(BuildConfig(drawing=DrawingConfig(image=str(p["image"]), mask=str(p["mask"]),
                                                           joints=str(p["joints"]))))
    virtual = [ch.skeleton.index(n) for n in ch.drawing.meta["virtual_joints"]]
    used = np.unique(ch.skin_joints[ch.skin_weights > 0])
    assert len(virtual) == 8 and not set(virtual) & set(used.tolist())
    assert {"hips", "chest", "head", "left_leg"} <= {ch.skeleton.names[j] for j in used}


def test_automatic_joints_of_an_animal(tmp_path):
    """A silhouette on four feet gets quadruped joints (PCK@0.1 = 1 against its char_cfg); one that cannot
    be told (five feet, declared a quadruped) gets one line offering --joints."""
    from rig2wave.drawing import DrawingConfig, prepare_drawing
    from rig2wave.drawing.body_plan import silhouette_plan
    from rig2wave.drawing.detect_quadruped import quadruped_ad_joints
    from rig2wave.drawing.joint_metrics import pck

    img, mask = bp.drawing("quadruped")
    assert silhouette_plan(mask) == ("quadruped", 4)
    assert [silhouette_plan(bp.drawing(p)[1])[0] for p in ("six_arms", "no_arms", "tail")] == ["biped"] * 3
    J, _ = quadruped_ad_joints(mask)
    truth = {n: np.array(loc, float) for n, _, loc in bp.PLANS["quadruped"]}
    assert pck(J, truth, 170.0, 0.1) == 1.0
    p = bp.write_character("quadruped", tmp_path / "q")
    d = prepare_drawing(DrawingConfig(image=str(p["image"]), mask=str(p["mask"])))
    assert d.meta["body_plan"] == "quadruped" and d.meta["joints_source"] == "auto"
    assert d.joints2d["chest"][0] > d.joints2d["hips"][0] + 60  # the spine runs horizontally to the head
    m = mask.copy()
    m[140:np.nonzero(mask)[0].max() + 1, 120:127] = True  # a fifth leg down to the ground
    from rig2wave.io.files import write_image

    write_image(tmp_path / "m5.png", m)
    with pytest.raises(InputError, match="need four separate feet on the ground, found 5; give its joints with --joints"):
        prepare_drawing(DrawingConfig(image=str(p["image"]), mask=str(tmp_path / "m5.png"), body_plan="quadruped"))

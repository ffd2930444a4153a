"""Joints: AnimatedDrawings char_cfg.yaml reading (with its errors), canonical derivation, auto joints."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from rig2wave.assets import example_paths
from rig2wave.assets import make_example as mk
from rig2wave.domain import CANONICAL_JOINTS
from rig2wave.drawing.joints import (AD_JOINTS, AD_TO_CANONICAL, auto_joints, canonical_to_ad, pck, read_char_cfg,
                                     write_char_cfg)
from rig2wave.errors import InputError
from rig2wave.io.files import read_mask

NAMES = [n for n, _ in CANONICAL_JOINTS]


@pytest.fixture(scope="module")
def example():
    return mk.render_example()


def _cfg(tmp_path, edit=None, name="char_cfg.yaml"):
    data = yaml.safe_load(example_paths()["joints"].read_text())
    if edit:
        edit(data)
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def _height(mask):
    rows = np.nonzero(mask.any(axis=1))[0]
    return float(rows.max() - rows.min())


def test_read_example_char_cfg(example):
    J = read_char_cfg(example_paths()["joints"], example.mask.shape, mask=example.mask, hair=example.hair_front)
    assert list(J) == NAMES
    for ad, can in AD_TO_CANONICAL.items():  # one-to-one joints are taken exactly
        assert np.array_equal(J[can], np.array(mk.JOINTS[ad], np.float32)), can
    assert np.array_equal(J["hips"], np.array(mk.JOINTS["root"], np.float32))
    assert np.allclose(J["spine"], (J["hips"] + J["chest"]) / 2)
    # head chain goes up: chest below neck below head below head_top; head at the drawn chin
    ys = [J[n][1] for n in ("chest", "neck", "head", "head_top")]
    assert ys == sorted(ys, reverse=True)
    chin_y = 106 + 64  # the head ellipse drawn in make_example
    assert abs(J["head"][1] - chin_y) < 12
    assert J["head_top"][1] < 45  # top of the hair
    assert J["right_eye"][0] < J["nose"][0] < J["left_eye"][0]  # the character's right is image-left
    assert J["right_ear"][0] < J["right_eye"][0] and J["left_ear"][0] > J["left_eye"][0]
    for side in ("right", "left"):  # clavicles between the spine axis and the arm joint
        assert min(J["chest"][0], J[f"{side}_arm"][0]) < J[f"{side}_shoulder"][0] < max(J["chest"][0], J[f"{side}_arm"][0])
    for n, p in J.items():
        assert example.mask[int(round(p[1])), int(round(p[0]))], n


def test_without_mask_uses_proportions(example):
    J = read_char_cfg(example_paths()["joints"], example.mask.shape)
    assert list(J) == NAMES and J["head_top"][1] < J["head"][1] < J["neck"][1] < J["chest"][1]


def test_roundtrip_through_ad(tmp_path, example):
    J = read_char_cfg(example_paths()["joints"], example.mask.shape, mask=example.mask)
    p = write_char_cfg(tmp_path / "out.yaml", J, example.mask.shape)
    J2 = read_char_cfg(p, example.mask.shape, mask=example.mask)
    for n in list(AD_TO_CANONICAL.values()) + ["hips"]:
        assert np.abs(J2[n] - J[n]).max() <= 0.5, n


def test_shared_annotations_read(shared_data):
    for char in ("char1", "char2", "char3"):
        d = shared_data / "characters" / char
        mask = read_mask(d / "mask.png")
        J = read_char_cfg(d / "char_cfg.yaml", mask.shape, mask=mask)
        assert list(J) == NAMES
        back = canonical_to_ad(J)
        truth = {j["name"]: j["loc"] for j in yaml.safe_load((d / "char_cfg.yaml").read_text())["skeleton"]}
        assert pck(back, truth, _height(mask), 0.1) == 1.0


@pytest.mark.parametrize("edit, match", [
    (lambda d: d["skeleton"][3].pop("parent"), "joint 'neck' has no 'parent' key"),
    (lambda d: d["skeleton"][4].update(parent="chest_bone"), "parent 'chest_bone', which is not a joint"),
    (lambda d: d["skeleton"].pop(3), "lacks the trunk joint\\(s\\) neck"),
    (lambda d: d["skeleton"][5].update(loc=[900, 10]), "'right_elbow' at \\(900, 10\\) lies outside the 512x512"),
    (lambda d: d["skeleton"][5].update(loc=["a", 2]), "'right_elbow' has loc"),
    (lambda d: d["skeleton"][5].update(loc=[5, 5]), "'right_elbow' at \\(5, 5\\) is .* px outside the character"),
    (lambda d: d.update(width=600), "width 600, but the drawing is 512x512"),
    (lambda d: d.pop("skeleton"), "has no 'skeleton' list"),
])
def test_char_cfg_errors(tmp_path, example, edit, match):
    p = _cfg(tmp_path, edit)
    with pytest.raises(InputError, match=match) as info:
        read_char_cfg(p, example.mask.shape, mask=example.mask)
    assert str(p) in str(info.value)


def test_bad_yaml_and_missing_file(tmp_path, example):
    p = tmp_path / "bad.yaml"
    p.write_text("skeleton: [unclosed")
    with pytest.raises(InputError, match="cannot be read as YAML at line 1"):
        read_char_cfg(p, example.mask.shape)
    with pytest.raises(InputError, match="does not exist"):
        read_char_cfg(tmp_path / "none.yaml", example.mask.shape)


def test_joint_near_silhouette_is_snapped(tmp_path, example):
    hx, hy = mk.JOINTS["right_hand"]
    # the hand's left edge, then 3 px further out (off the silhouette)
    row = np.nonzero(example.mask[hy])[0]
    x_out = int(row.min()) - 3
    p = _cfg(tmp_path, lambda d: d["skeleton"][6].update(loc=[x_out, hy]))
    J = read_char_cfg(p, example.mask.shape, mask=example.mask)
    x, y = J["right_hand"]
    assert example.mask[int(y), int(x)] and abs(x - row.min()) <= 1 and abs(y - hy) <= 1


def test_extra_limbs_error_or_ignore(tmp_path, example):
    def six_arms(d):
        for k, (n, loc) in enumerate([("right_shoulder2", [210, 230]), ("right_elbow2", [160, 280])]):
            d["skeleton"].append({"loc": loc, "name": n, "parent": "torso" if k == 0 else "right_shoulder2"})
    p = _cfg(tmp_path, six_arms)
    with pytest.raises(InputError, match="right_shoulder2, right_elbow2"):
        read_char_cfg(p, example.mask.shape, mask=example.mask, extra_joints="error")
    J = read_char_cfg(p, example.mask.shape, mask=example.mask, extra_joints="ignore")
    assert list(J) == NAMES
    J = read_char_cfg(p, example.mask.shape)  # default "extend"
    assert list(J) == NAMES + ["right_arm_2", "right_forearm_2", "right_shoulder_2"]
    assert np.array_equal(J["right_arm_2"], [210, 230]) and np.array_equal(J["right_forearm_2"], [160, 280])
    # its clavicle lies between the spine axis and the extra arm's shoulder joint, like the canonical one
    assert J["right_arm_2"][0] < J["right_shoulder_2"][0] < J["chest"][0]


def test_extra_limb_names_from_names_or_tree():
    from rig2wave.drawing.joints import extra_limb_names

    joints = {n: np.zeros(2) for n in AD_JOINTS}
    joints["torso"] = np.array([100.0, 100.0])
    parents = dict(AD_JOINTS)

    def names(extra):  # extra: name -> (parent, x)
        J, P = dict(joints), dict(parents)
        for n, (p, x) in extra.items():
            J[n], P[n] = np.array([x, 0.0]), p
        return extra_limb_names(J, P, "cfg.yaml")

    # AD-style names, with or without "_"; numbering kept when free
    assert names({"left_shoulder_3": ("torso", 150), "left_elbow_3": ("left_shoulder_3", 160)}) == \
        {"left_shoulder_3": "left_arm_3", "left_elbow_3": "left_forearm_3"}
    # names of no convention: the tree and the side decide (image left = the character's right)
    got = names({"a": ("torso", 50), "b": ("a", 40), "c": ("b", 30), "d": ("torso", 60), "e": ("root", 150)})
    assert got == {"a": "right_arm_2", "b": "right_forearm_2", "c": "right_hand_2", "d": "right_arm_3",
                   "e": "left_up_leg_2"}
    # an extra forearm on the canonical arm hangs from right_arm, so no right_arm_k may share its number
    got = names({"x": ("torso", 50), "y": ("right_shoulder", 40)})
    assert got == {"x": "right_arm_2", "y": "right_forearm_3"}
    for extra, msg in [({"ant": ("neck", 100)}, "belongs to no arm or leg"),
                       ({"finger": ("right_hand", 40)}, "belongs to no arm or leg"),
                       ({"right_elbow2": ("torso", 40)}, "is not 'right_shoulder'"),
                       ({"p": ("q", 1), "q": ("p", 1)}, "form a loop"),
                       ({"z": (None, 1)}, "has no parent")]:
        with pytest.raises(InputError, match=msg):
            names(extra)


def test_auto_joints_on_example(example):
    truth = {k: np.array(v, float) for k, v in mk.JOINTS.items()}
    h = _height(example.mask)
    for hair in (None, example.hair_front):
        J = auto_joints(example.mask, hair=hair)
        assert list(J) == NAMES
        ad = canonical_to_ad(J)
        assert pck(ad, truth, h, 0.1) == 1.0
        assert pck(ad, truth, h, 0.05) >= 0.8


def test_auto_joints_mirror_symmetric(example):
    """A left-right mirrored drawing gives mirrored joints (sides swapped)."""
    W = example.mask.shape[1]
    J = auto_joints(example.mask)
    Jm = auto_joints(example.mask[:, ::-1].copy())
    swap = {n: n.replace("right_", "@").replace("left_", "right_").replace("@", "left_") for n in J}
    h = _height(example.mask)
    for n, p in J.items():
        q = Jm[swap[n]]
        assert np.hypot(W - 1 - q[0] - p[0], q[1] - p[1]) < 0.03 * h, n


def test_auto_joints_pck_on_ad_annotations(shared_data):
    scores = {}
    for char in ("char1", "char2", "char3"):
        d = shared_data / "characters" / char
        mask = read_mask(d / "mask.png")
        truth = {j["name"]: j["loc"] for j in yaml.safe_load((d / "char_cfg.yaml").read_text())["skeleton"]}
        assert set(truth) == set(AD_JOINTS)
        scores[char] = pck(canonical_to_ad(auto_joints(mask)), truth, _height(mask), 0.1)
    print("auto joints PCK@0.1:", scores)
    assert np.mean(list(scores.values())) >= 0.85
    assert min(scores.values()) >= 0.75


def test_auto_joints_refuses_non_humanoid():
    disk = np.zeros((200, 200), bool)
    yy, xx = np.mgrid[0:200, 0:200]
    disk[(yy - 100) ** 2 + (xx - 100) ** 2 < 60 ** 2] = True
    with pytest.raises(InputError, match="--joints"):
        auto_joints(disk)
    with pytest.raises(InputError, match="empty"):
        auto_joints(np.zeros((100, 100), bool))


def test_drawn_eyes_place_face_points(example):
    J = read_char_cfg(example_paths()["joints"], example.mask.shape, mask=example.mask, hair=example.hair_front,
                      image=example.image)
    assert np.abs(J["right_eye"] - (mk.CX - 22, 112)).max() <= 1.0
    assert np.abs(J["left_eye"] - (mk.CX + 22, 112)).max() <= 1.0
    assert J["nose"][1] > 112 and abs(J["nose"][0] - mk.CX) <= 1.0
    assert abs(J["right_ear"][1] - 112) <= 1.0 and J["right_ear"][0] < mk.CX - 40


def test_face_without_eyes_falls_back_to_proportions(example):
    blank = example.image.copy()
    blank[example.labels == example.part_names.index("eyes")] = mk.COLORS["skin"]
    J = read_char_cfg(example_paths()["joints"], example.mask.shape, mask=example.mask, hair=example.hair_front,
                      image=blank)
    centre = 0.5 * (J["head"] + J["head_top"])
    assert np.allclose(0.5 * (J["right_eye"] + J["left_eye"]), centre, atol=1.0)


def test_pck_from_segmentation_to_joints(shared_data):
    """The whole automatic path (paper segmentation, then auto joints) on char1..3."""
    from rig2wave.drawing import DrawingConfig, prepare_drawing

    scores = {}
    for char in ("char1", "char2", "char3"):
        d = shared_data / "characters" / char
        drawing = prepare_drawing(DrawingConfig(image=str(d / "texture.png")))
        truth = {j["name"]: j["loc"] for j in yaml.safe_load((d / "char_cfg.yaml").read_text())["skeleton"]}
        scores[char] = pck(canonical_to_ad(drawing.joints2d), truth, _height(read_mask(d / "mask.png")), 0.1)
    print("segmentation + auto joints PCK@0.1:", scores)
    assert np.mean(list(scores.values())) >= 0.85


def _figure(S: int, arm_deg: float, limb: float):
    """A filled humanoid silhouette of side S px (round head, neck, oval body, straight limbs at
    ``arm_deg`` below horizontal, ``limb`` thickness as a fraction of S) and its AD joints."""
    import cv2

    s, c = S / 400, S / 2
    J = {"neck": (c, 55 * s), "torso": (c, 125 * s), "root": (c, 232 * s)}
    a = np.deg2rad(arm_deg)
    for side, sg in (("right", -1), ("left", 1)):
        J[f"{side}_shoulder"] = (c + sg * 45 * s, 125 * s)
        J[f"{side}_elbow"] = (c + sg * (45 * s + 60 * s * np.cos(a)), 125 * s + 60 * s * np.sin(a))
        J[f"{side}_hand"] = (c + sg * (45 * s + 120 * s * np.cos(a)), 125 * s + 120 * s * np.sin(a))
        J[f"{side}_hip"], J[f"{side}_knee"], J[f"{side}_foot"] = (
            (c + sg * 22 * s, 235 * s), (c + sg * 35 * s, 305 * s), (c + sg * 45 * s, 375 * s))
    J["hip"] = J["root"]
    m = np.zeros((S, S), np.uint8)
    ip = lambda p: (int(round(p[0])), int(round(p[1])))  # noqa: E731
    cv2.circle(m, ip((c, 55 * s)), int(38 * s), 1, -1)
    cv2.rectangle(m, ip((c - 12 * s, 80 * s)), ip((c + 12 * s, 115 * s)), 1, -1)
    cv2.ellipse(m, ip((c, 175 * s)), (int(50 * s), int(70 * s)), 0, 0, 360, 1, -1)
    w = max(2, int(limb * S))
    for side in ("right", "left"):
        for p, q in (("shoulder", "elbow"), ("elbow", "hand"), ("hip", "knee"), ("knee", "foot")):
            cv2.line(m, ip(J[f"{side}_{p}"]), ip(J[f"{side}_{q}"]), 1, w)
        cv2.circle(m, ip(J[f"{side}_hand"]), int(w * 0.9), 1, -1)
    return m.astype(bool), {k: np.array(v) for k, v in J.items()}


@pytest.mark.parametrize("S, arm_deg, limb", [(200, 0, 0.03), (400, 30, 0.06), (400, -30, 0.03), (600, 50, 0.06)])
def test_auto_joints_on_synthetic_poses(S, arm_deg, limb):
    mask, truth = _figure(S, arm_deg, limb)
    ad = canonical_to_ad(auto_joints(mask))
    assert pck(ad, truth, _height(mask), 0.1) == 1.0

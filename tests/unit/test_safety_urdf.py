"""Bad physics in a URDF is refused by tocopt's own pass over the XML, naming the link or
joint and the attribute, instead of being loaded with urdfdom's silent defaults (a
`mass="nan"` link loaded with mass 0 gave a converged solve of another arm)."""

from __future__ import annotations

import pytest

import tocopt
from tocopt.model.urdf_checks import MAX_JOINTS
from fixtures import TWO_LINK_URDF, edited_two_link_urdf

TWO_LINK = TWO_LINK_URDF.read_text()




def _refused(path, *words):
    with pytest.raises(tocopt.InputError) as info:
        tocopt.Robot.from_urdf(path)
    message = str(info.value)
    for word in words:
        assert word in message, (word, message)
    return message


@pytest.mark.parametrize("value", ["nan", "heavy", "inf", "-inf", "1 2", ""])
def test_bad_mass_is_refused_naming_the_link(tmp_path, value):
    path = edited_two_link_urdf(tmp_path, '<mass value="1.0"/>', f'<mass value="{value}"/>')
    _refused(path, "link 'link1'", "<mass value=", "finite number", "[kg]")


@pytest.mark.parametrize("attr", ["ixx", "iyy", "izz", "ixy", "ixz", "iyz"])
def test_nan_inertia_is_refused_naming_the_attribute(tmp_path, attr):
    old = 'ixx="0.0001" ixy="0" ixz="0" iyy="0.0133333333" iyz="0" izz="0.0133333333"'
    values = dict(ixx="0.0001", ixy="0", ixz="0", iyy="0.0133333333", iyz="0", izz="0.0133333333")
    values[attr] = "nan"
    new = " ".join(f'{k}="{v}"' for k, v in values.items())
    path = edited_two_link_urdf(tmp_path, old, new)
    _refused(path, "link 'link1'", f'{attr}="nan"', "kg m^2")


def test_inertial_origin_is_checked(tmp_path):
    path = edited_two_link_urdf(tmp_path, '<origin xyz="0.2 0 0" rpy="0 0 0"/>\n      <mass',
                                '<origin xyz="0.2 nan 0" rpy="0 0 0"/>\n      <mass')
    _refused(path, "link 'link1' <inertial>", 'xyz="0.2 nan 0"', "3 finite numbers")


def test_zero_axis_is_named(tmp_path):
    path = edited_two_link_urdf(tmp_path, '<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>')
    _refused(path, "joint 'shoulder'", 'axis xyz="0 0 0"', "nonzero direction")


@pytest.mark.parametrize("old, new, words", [
    ('<origin xyz="0.4 0 0" rpy="0 0 0"/>', '<origin xyz="0.4 0 0" rpy="0 inf 0"/>', ["joint 'elbow'", 'rpy="0 inf 0"']),
    ('<axis xyz="0 0 1"/>', '<axis xyz="0 1"/>', ["joint 'shoulder'", 'xyz="0 1"', "3 finite numbers"]),
    ('effort="5" lower="-3.14159265359"', 'effort="5" lower="low"', ["joint 'shoulder'", 'lower="low"', "rad"]),
    ('effort="5"', 'effort="nan"', ["joint 'shoulder'", 'effort="nan"', "finite number > 0 N m"]),
    ('velocity="100"', 'velocity="fast"', ["joint 'shoulder'", 'velocity="fast"', "rad/s"]),
    ('<dynamics damping="0.1"', '<dynamics damping="-0.1"', ["joint 'shoulder'", 'damping="-0.1"', ">= 0"]),
    ('<dynamics damping="0.1"', '<dynamics damping="nan"', ["joint 'shoulder'", 'damping="nan"']),
    ('<cylinder radius="0.02" length="0.4"/>', '<cylinder radius="nan" length="0.4"/>', ["link 'link1' <visual>", 'radius="nan"']),
])
def test_joint_and_shape_values_are_checked(tmp_path, old, new, words):
    _refused(edited_two_link_urdf(tmp_path, old, new), *words)


def test_the_checked_file_still_loads_the_same_arm(tmp_path):
    robot = tocopt.Robot.from_urdf(edited_two_link_urdf(tmp_path, "<robot", "<robot"))
    assert robot.nq == 2
    assert robot.model.inertias[1].mass == pytest.approx(1.0)


def _chain(path, joints: int):
    link = ('<link name="l{i}"><inertial><origin xyz="0 0 0.05"/><mass value="1"/>'
            '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>')
    parts = ['<robot name="chain">', link.format(i=0)]
    for i in range(1, joints + 1):
        parts.append(
            f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/><child link="l{i}"/>'
            '<origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>'
            '<limit effort="10" lower="-1" upper="1" velocity="1"/></joint>'
        )
        parts.append(link.format(i=i))
    parts.append("</robot>")
    path.write_text("\n".join(parts))
    return path


def test_a_runaway_chain_is_refused_before_it_is_built(tmp_path, monkeypatch):
    import pinocchio as pin

    def forbidden(*args, **kwargs):
        raise AssertionError("Pinocchio was asked to build the model")

    monkeypatch.setattr(pin, "buildModelsFromUrdf", forbidden)
    monkeypatch.setattr(pin, "buildModelFromUrdf", forbidden)
    path = _chain(tmp_path / "chain.urdf", 1000)
    _refused(path, f"more than {MAX_JOINTS} movable joints", "locked_joints")


def test_a_30_joint_chain_loads(tmp_path):
    robot = tocopt.Robot.from_urdf(_chain(tmp_path / "chain.urdf", 30))
    assert robot.nq == 30


def test_a_giant_token_is_fed_in_growing_chunks(tmp_path, monkeypatch):
    """expat rescans a token that spans chunks from its start at every chunk, so the work
    on one token of L bytes is the sum of what has been fed of it at each chunk: with
    chunks that double inside the token that sum stays below 4 L (linear); fixed 64 KB
    chunks made it L^2 / 128 KB (a 50 MB comment: 34 s)."""
    import xml.etree.ElementTree as ET

    size = 8 * 10**6
    path = tmp_path / "comment.urdf"
    path.write_text(TWO_LINK.replace('<robot name="two_link">', '<robot name="two_link"><!--' + "x" * size + "-->"))
    fed = []
    real_feed = ET.XMLPullParser.feed

    def feed(self, data):
        fed.append(len(data))
        return real_feed(self, data)

    monkeypatch.setattr(ET.XMLPullParser, "feed", feed)
    robot = tocopt.Robot.from_urdf(path)
    assert robot.nq == 2
    assert sum(fed) == path.stat().st_size
    # the rescanned bytes: at each chunk, all of the token fed so far
    rescanned = sum(sum(fed[: i + 1]) for i in range(len(fed)))
    assert rescanned < 4 * size

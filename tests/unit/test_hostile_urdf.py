"""URDF values beyond what the dynamics represent, URDFs too large for Pinocchio's
parser, and a link's own non-physical inertia hidden by a fixed joint: each refused by
tocopt's pass over the XML, naming the link or joint and the attribute."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import tocopt
from tocopt.model.urdf_checks import MAX_LINKS, MAX_MAGNITUDE
from fixtures import TWO_LINK_URDF, edited_two_link_urdf

TWO_LINK = TWO_LINK_URDF.read_text()




def _message(path) -> str:
    with pytest.raises(tocopt.InputError) as info:
        tocopt.Robot.from_urdf(path)
    return str(info.value)


@pytest.mark.parametrize("old, new, words", [
    ('izz="0.0133333333"', 'izz="1e308"', ["link 'link1'", 'izz="1e308"', "kg m^2"]),
    ('<mass value="1.0"/>', '<mass value="1e308"/>', ["link 'link1'", 'value="1e308"', "kg"]),
    ('<origin xyz="0.4 0 0" rpy="0 0 0"/>', '<origin xyz="1e308 0 0" rpy="0 0 0"/>',
     ["joint 'elbow'", 'xyz="1e308 0 0"', " m"]),
    ('<origin xyz="0.2 0 0" rpy="0 0 0"/>\n      <mass', '<origin xyz="0.2 0 -1e300" rpy="0 0 0"/>\n      <mass',
     ["link 'link1' <inertial>", 'xyz="0.2 0 -1e300"']),
])
def test_huge_magnitudes_are_refused_naming_link_and_attribute(tmp_path, old, new, words):
    message = _message(edited_two_link_urdf(tmp_path, old, new))
    for word in words:
        assert word in message, (word, message)
    assert "float64" in message


def test_the_magnitude_cap_is_not_below_real_arms(tmp_path):
    # a 3 m reach, 2 t link: inside the caps, loads
    path = edited_two_link_urdf(tmp_path, '<mass value="1.0"/>', '<mass value="2000"/>')
    assert tocopt.Robot.from_urdf(path).nq == 2
    assert MAX_MAGNITUDE["m"] >= 10 and MAX_MAGNITUDE["kg"] >= 1e4


def _refused_in_a_child(call: str, path) -> str:
    """stdout of ``call(path)`` run in a child process, which must exit 2 with an
    InputError: a crash (SIGSEGV) fails the test instead of the test run."""
    code = (f"import tocopt,sys\ntry:\n {call}(sys.argv[1])\n"
            "except tocopt.InputError as e:\n print(e); sys.exit(2)\n")
    proc = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    return proc.stdout


TOOL = ('<link name="tool"><inertial><origin xyz="0 0 0"/><mass value="-0.2"/>'
        '<inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        '<joint name="tool_mount" type="fixed"><parent link="link2"/><child link="tool"/></joint>')


def _fixed_chain(path, n_fixed: int):
    """two_link with ``n_fixed`` massless links hung on link2 by fixed joints."""
    parts = [f'<link name="f{i}"/><joint name="fj{i}" type="fixed"><parent link='
             f'"{"link2" if i == 0 else f"f{i - 1}"}"/><child link="f{i}"/></joint>'
             for i in range(n_fixed)]
    path.write_text(TWO_LINK.replace("</robot>", "\n".join(parts) + "\n</robot>"))
    return path


def test_a_long_chain_of_fixed_joints_is_refused_before_pinocchio(tmp_path):
    # 6000 fixed joints killed the process inside pinocchio.buildModelsFromUrdf (SIGSEGV)
    path = _fixed_chain(tmp_path / "chain.urdf", 6000)
    out = _refused_in_a_child("tocopt.Robot.from_urdf", path)
    assert f"more than {MAX_LINKS} <link> elements" in out


def test_links_up_to_the_cap_load(tmp_path):
    path = _fixed_chain(tmp_path / "chain.urdf", MAX_LINKS - 3)  # + base_link, link1, link2
    robot = tocopt.Robot.from_urdf(path)
    assert robot.nq == 2
    path = _fixed_chain(tmp_path / "chain.urdf", MAX_LINKS - 2)
    assert f"more than {MAX_LINKS} <link>" in _message(path)


def test_a_result_whose_urdf_is_too_long_is_refused_by_load(tmp_path, mk2_result):
    from tocopt.io.writing import save

    saved = save(mk2_result, tmp_path / "mk2.json")
    data = json.loads(saved.read_text())
    system = data["problem"]["system"]
    urdf = _fixed_chain(tmp_path / "chain.urdf", 6000)
    system["urdf_path"] = str(urdf)
    system["source"] = str(urdf)
    path = tmp_path / "result.json"
    path.write_text(json.dumps(data))
    out = _refused_in_a_child("tocopt.load", path)
    assert f"more than {MAX_LINKS} <link> elements" in out


def test_a_negative_mass_merged_by_a_fixed_joint_is_refused(tmp_path):
    # a tool of mass -0.2 kg fixed to link2 (0.5 kg): the merged body weighs 0.3 kg
    path = tmp_path / "arm.urdf"
    path.write_text(TWO_LINK.replace("</robot>", TOOL + "</robot>"))
    message = _message(path)
    for word in ("link 'tool'", "joint 'tool_mount'", "mass -0.2", "non-physical"):
        assert word in message, (word, message)


def test_the_merged_body_alone_would_pass(tmp_path):
    """The independent check that the defect is real: Pinocchio's merged body of link2
    and the negative-mass tool has a positive mass (0.5 - 0.2 kg), so only a per-link
    check sees it."""
    import pinocchio as pin

    path = tmp_path / "arm.urdf"
    path.write_text(TWO_LINK.replace("</robot>", TOOL + "</robot>"))
    model = pin.buildModelFromUrdf(str(path))
    assert model.inertias[2].mass == pytest.approx(0.3)

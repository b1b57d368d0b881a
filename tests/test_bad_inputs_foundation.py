"""Every kind of bad DH table, bad URDF and bad Robot argument is refused with a specific error.

In Python each raises its own :mod:`rbfcontrol.errors` class with a message naming the bad input; on
the command line (``rbfcontrol urdf BAD.toml``) each prints one line on stderr and exits with status 2,
never a traceback. Bad URDFs must be stopped before Pinocchio sees them (it segfaults on some): the
structural ones run in a child process whose Pinocchio loader is booby-trapped, so a crash or a call
into Pinocchio shows as a failure instead of killing the test run.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from rbfcontrol.app.cli import main
from rbfcontrol.errors import (
    DHTableError,
    InputError,
    RbfControlError,
    SingularityError,
    TooFewJointsError,
    UnknownNameError,
    URDFError,
)
from rbfcontrol.model.dh import DHTable, PhysicallyImplausibleInertia
from rbfcontrol.model.robot import Robot

EXIT_USAGE = 2  # the README: every user error exits with status 2
SUBPROCESS_TIMEOUT_S = 120  # [s] a child process that takes longer has hung

# --- DH tables ----------------------------------------------------------------------------------
GOOD_TABLE = """\
name = "bad_input_test"
convention = "standard"

[[link]]
a = 0.5
alpha_deg = 90.0
d = 0.1
qlim_deg = [-90.0, 90.0]
mass = 1.0
com = [-0.25, 0.0, 0.0]
inertia = [0.001, 0.02, 0.02, 0.0, 0.0, 0.0]

[[link]]
a = 0.4
alpha = 0.0
d = 0.0
mass = 0.5
"""


def _bad(old: str, new: str, text: str = GOOD_TABLE) -> str:
    """``text`` with its only ``old`` replaced by ``new`` (refusing to test a typo in the test)."""
    assert text.count(old) == 1, f"{old!r} must occur once in the template"
    return text.replace(old, new)


@pytest.fixture
def refused(write_toml: Callable[..., Path], capsys: pytest.CaptureFixture[str]
            ) -> Callable[..., DHTableError]:
    """``refused(text, match)``: the table is refused in Python (DHTableError matching ``match``) and by
    ``rbfcontrol urdf FILE`` (one line on stderr, exit 2, nothing on stdout); returns the error."""

    def _check(text: str | None, match: str, *, path: Path | None = None) -> DHTableError:
        if path is None:
            path = write_toml(text, "bad.toml")
        with pytest.raises(DHTableError, match=match) as info:
            DHTable.from_toml(path)
        assert str(path) in str(info.value)
        capsys.readouterr()
        assert main(["urdf", str(path)]) == EXIT_USAGE
        out, err = capsys.readouterr()
        assert out == ""
        lines = err.splitlines()
        assert len(lines) == 1, err
        assert lines[0].startswith("rbfcontrol: error: ") and "Traceback" not in err
        assert str(info.value) in lines[0]
        return info.value

    return _check


def test_good_dh_table_template_loads(write_toml: Callable[..., Path]) -> None:
    """The template the bad tables are made from is itself fine (so each refusal is the one change)."""
    table = DHTable.from_toml(write_toml(GOOD_TABLE))
    assert table.n == 2


def test_dh_table_with_nan_length_is_refused(refused: Callable[..., DHTableError]) -> None:
    err = refused(_bad("a = 0.5", "a = nan"), r"link\[1\]\.a: must be a finite number")
    assert err.key == "link[1].a"


def test_dh_table_with_infinite_offset_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad("d = 0.1", "d = inf"), r"link\[1\]\.d: must be a finite number")


def test_dh_table_with_nan_in_a_vector_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad("com = [-0.25, 0.0, 0.0]", "com = [-0.25, nan, 0.0]"), r"link\[1\]\.com: must hold finite")


def test_dh_table_with_negative_mass_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad("mass = 0.5", "mass = -0.5"), r"link\[2\]\.mass: must be >= 0 kg")


def test_dh_table_with_non_positive_semidefinite_inertia_is_refused(
        refused: Callable[..., DHTableError]) -> None:
    refused(_bad("[0.001, 0.02, 0.02, 0.0, 0.0, 0.0]", "[0.01, 0.02, 0.02, 0.05, 0.0, 0.0]"),
            r"link\[1\]\.inertia: must be positive semi-definite")


def test_dh_table_with_negative_principal_inertia_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad("[0.001, 0.02, 0.02, 0.0, 0.0, 0.0]", "[-0.001, 0.02, 0.02, 0.0, 0.0, 0.0]"),
            r"link\[1\]\.inertia: must be positive semi-definite")


def test_dh_table_with_unknown_link_key_is_refused_suggesting_the_nearest(
        refused: Callable[..., DHTableError]) -> None:
    refused(_bad("mass = 0.5", "mass = 0.5\nmasss = 0.5"),
            r"link\[2\]\.masss: unknown key \(did you mean 'mass'\?\)")


def test_dh_table_with_unknown_top_level_key_is_refused_suggesting_the_nearest(
        refused: Callable[..., DHTableError]) -> None:
    refused(_bad('convention = "standard"', 'convention = "standard"\ngravty = [0.0, 0.0, -9.81]'),
            r"gravty: unknown key \(did you mean 'gravity'\?\)")


def test_dh_table_with_missing_required_key_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad("d = 0.1\n", ""), r"link\[1\]\.d: required key is missing")


def test_dh_table_with_missing_mass_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad("mass = 0.5\n", ""), r"link\[2\]\.mass: required key is missing")


def test_dh_table_with_missing_twist_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad("alpha = 0.0\n", ""), r"link\[2\]\.alpha: required: 'alpha' \[rad\] or 'alpha_deg' \[deg\]")


def test_dh_table_with_both_alpha_and_alpha_deg_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad("alpha = 0.0", "alpha = 0.0\nalpha_deg = 0.0"), r"link\[2\]\.alpha: .*not both")


def test_dh_table_with_both_qlim_and_qlim_deg_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad("qlim_deg = [-90.0, 90.0]", "qlim_deg = [-90.0, 90.0]\nqlim = [-1.0, 1.0]"),
            r"link\[1\]\.qlim: .*not both")


def test_dh_table_with_unknown_convention_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad('"standard"', '"craig"'), r"convention: must be one of 'standard', 'modified', got 'craig'")


def test_dh_table_without_convention_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad('convention = "standard"\n', ""), r"convention: required key is missing")


def test_dh_table_with_lower_joint_limit_above_upper_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad("[-90.0, 90.0]", "[90.0, -90.0]"), r"link\[1\]\.qlim_deg: lower limit must be below upper")


def test_dh_table_with_equal_joint_limits_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad("[-90.0, 90.0]", "[10.0, 10.0]"), r"link\[1\]\.qlim_deg: lower limit must be below upper")


def test_dh_table_with_com_but_no_inertia_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad("inertia = [0.001, 0.02, 0.02, 0.0, 0.0, 0.0]\n", ""),
            r"link\[1\]\.inertia: give both 'com' and 'inertia', or neither")


def test_dh_table_with_inertia_but_no_com_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad("com = [-0.25, 0.0, 0.0]\n", ""),
            r"link\[1\]\.com: give both 'com' and 'inertia', or neither")


def test_dh_table_with_com_of_wrong_length_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad("[-0.25, 0.0, 0.0]", "[-0.25, 0.0]"), r"link\[1\]\.com: must be 3 numbers, got shape \(2,\)")


def test_dh_table_with_inertia_of_wrong_length_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad("[0.001, 0.02, 0.02, 0.0, 0.0, 0.0]", "[0.001, 0.02, 0.02]"),
            r"link\[1\]\.inertia: must be 6 numbers")


def test_dh_table_with_gravity_of_wrong_length_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad('convention = "standard"', 'convention = "standard"\ngravity = [0.0, -9.81]'),
            r"gravity: must be 3 numbers")


def test_dh_table_with_non_numeric_length_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad("a = 0.4", 'a = "forty centimetres"'),
            r"link\[2\]\.a: must be a number, got 'forty centimetres'")


def test_dh_table_with_boolean_mass_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad("mass = 0.5", "mass = true"), r"link\[2\]\.mass: must be a number, got True")


def test_dh_table_with_non_numeric_vector_entry_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad("[-0.25, 0.0, 0.0]", '[-0.25, "zero", 0.0]'), r"link\[1\]\.com: must be a list of numbers")


def test_dh_table_with_non_finite_base_pose_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad('convention = "standard"', 'convention = "standard"\nbase = { xyz = [0.0, 0.0, nan] }'),
            r"base\.xyz: must hold finite numbers")


def test_dh_table_without_links_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(GOOD_TABLE.split("[[link]]")[0] + "link = []\n", r"link: must be one or more \[\[link\]\] tables")


def test_dh_table_with_bad_robot_name_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad('"bad_input_test"', '"bad name/with slash"'), r"name: must be a non-empty name")


def test_dh_table_that_is_malformed_toml_is_refused(refused: Callable[..., DHTableError]) -> None:
    refused(_bad("a = 0.4", "a = "), r"not valid TOML")


def test_dh_table_file_that_does_not_exist_is_refused(refused: Callable[..., DHTableError],
                                                      tmp_path: Path) -> None:
    refused(None, r"file not found", path=tmp_path / "no_such_table.toml")


def test_dh_table_with_triangle_breaking_inertia_loads_with_a_warning_naming_the_link(
        write_toml: Callable[..., Path]) -> None:
    """Like the PUMA 560's lumped link 1: kept as published, but warned about."""
    path = write_toml(_bad("[0.001, 0.02, 0.02, 0.0, 0.0, 0.0]", "[0.0, 0.35, 0.0, 0.0, 0.0, 0.0]"))
    with pytest.warns(PhysicallyImplausibleInertia, match=r"link\[1\]\.inertia: .*triangle inequality"):
        table = DHTable.from_toml(path)
    np.testing.assert_array_equal(table.links[0].inertia_kg_m2, np.diag([0.0, 0.35, 0.0]))


def test_puma560_preset_loads_with_warnings_naming_links_1_and_3() -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        table = DHTable.from_preset("puma560")
    messages = [str(w.message) for w in caught if issubclass(w.category, PhysicallyImplausibleInertia)]
    assert table.n == 6
    assert len(messages) == 2
    assert "link[1].inertia" in messages[0] and "link[3].inertia" in messages[1]


def test_puma560_on_the_command_line_warns_in_one_line_per_link_and_succeeds() -> None:
    """In a real process (pytest's own warning capture would swallow them in-process)."""
    done = subprocess.run([sys.executable, "-m", "rbfcontrol.app.cli", "urdf", "--preset", "puma560"],
                          capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("<?xml")
    lines = done.stderr.splitlines()
    assert len(lines) == 2 and all(line.startswith("rbfcontrol: warning: ") for line in lines), done.stderr
    assert "link[1].inertia" in lines[0] and "link[3].inertia" in lines[1]


def test_cli_main_leaves_the_warning_format_of_its_caller_alone(capsys: pytest.CaptureFixture[str]) -> None:
    before = warnings.formatwarning
    try:
        assert main(["urdf", "--preset", "paper-3r"]) == 0
        assert warnings.formatwarning is before
    finally:
        warnings.formatwarning = before


def test_the_program_freezes_the_collector_as_it_ends_and_main_leaves_its_callers_alone() -> None:
    """``command`` (pyproject's script, ``python -m rbfcontrol.app.cli``) is ``main`` with the objects frozen out of
    the exit's garbage collections, its status kept; a caller of ``main`` keeps its collector."""
    import gc
    import tomllib

    with open(Path(__file__).parents[1] / "pyproject.toml", "rb") as f:
        assert tomllib.load(f)["project"]["scripts"]["rbfcontrol"] == "rbfcontrol.app.cli:command"
    frozen = gc.get_freeze_count()
    assert main(["scenarios"]) == 0 and gc.get_freeze_count() == frozen
    probe = ("import gc, sys; from rbfcontrol.app.cli import command; sys.argv[1:] = {argv!r}; "
             "code = command(); print('status', code, 'frozen', gc.get_freeze_count() > 0, file=sys.stderr)")
    for argv, status in ((["scenarios"], 0), (["urdf", "--preset", "paper3r"], EXIT_USAGE)):
        done = subprocess.run([sys.executable, "-c", probe.format(argv=argv)], capture_output=True, text=True,
                              timeout=SUBPROCESS_TIMEOUT_S, check=False)
        assert done.returncode == 0 and f"status {status} frozen True" in done.stderr, done.stderr


def test_unknown_preset_is_refused_listing_the_known_ones(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(UnknownNameError, match=r"unknown preset 'paper3r' \(did you mean 'paper-3r'") as info:
        DHTable.from_preset("paper3r")
    assert "ur5" in str(info.value) and "panda" in str(info.value)
    assert main(["urdf", "--preset", "paper3r"]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "did you mean 'paper-3r'" in err


def test_urdf_command_without_table_or_preset_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["urdf"]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith("rbfcontrol: error: ")


@pytest.mark.parametrize(("label", "text"), [
    ("nan_length", _bad("a = 0.5", "a = nan")),
    ("malformed_toml", _bad("a = 0.4", "a = ")),
    ("missing_file", None),
])
def test_bad_dh_table_in_a_real_process_prints_one_line_and_exits_2(label: str, text: str | None,
                                                                    tmp_path: Path) -> None:
    path = tmp_path / f"{label}.toml"
    if text is not None:
        path.write_text(text)
    done = subprocess.run([sys.executable, "-m", "rbfcontrol.app.cli", "urdf", str(path)], capture_output=True,
                          text=True, timeout=SUBPROCESS_TIMEOUT_S, check=False)
    assert done.returncode == EXIT_USAGE, done.stderr
    assert done.stdout == ""
    assert len(done.stderr.splitlines()) == 1 and done.stderr.startswith("rbfcontrol: error: "), done.stderr
    assert str(path) in done.stderr


# --- URDFs --------------------------------------------------------------------------------------
GOOD_URDF = textwrap.dedent("""\
    <?xml version="1.0"?>
    <robot name="two_link">
      <link name="base_link"/>
      <link name="link1">
        <inertial>
          <origin xyz="0 0 0.25" rpy="0 0 0"/>
          <mass value="1.0"/>
          <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.001"/>
        </inertial>
      </link>
      <link name="link2">
        <inertial>
          <origin xyz="0.2 0 0" rpy="0 0 0"/>
          <mass value="0.5"/>
          <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.007" iyz="0" izz="0.007"/>
        </inertial>
      </link>
      <link name="ee">
        <inertial>
          <mass value="0"/>
          <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
        </inertial>
      </link>
      <joint name="joint1" type="revolute">
        <parent link="base_link"/>
        <child link="link1"/>
        <origin xyz="0 0 0.1" rpy="0 0 0"/>
        <axis xyz="0 0 1"/>
        <limit lower="-3" upper="3" effort="100" velocity="10"/>
      </joint>
      <joint name="joint2" type="revolute">
        <parent link="link1"/>
        <child link="link2"/>
        <origin xyz="0 0 0.5" rpy="1.5707963267948966 0 0"/>
        <axis xyz="0 0 1"/>
        <limit lower="-3" upper="3" effort="100" velocity="10"/>
      </joint>
      <joint name="ee_joint" type="fixed">
        <parent link="link2"/>
        <child link="ee"/>
        <origin xyz="0.4 0 0" rpy="0 0 0"/>
      </joint>
    </robot>
    """)
_EXTRA_AT_END = "</robot>"


def _bad_urdf(old: str, new: str) -> str:
    assert GOOD_URDF.count(old) == 1, f"{old!r} must occur once in the URDF template"
    return GOOD_URDF.replace(old, new)


#: Structural faults Pinocchio may crash on: checked in a child process (see the module docstring).
STRUCTURAL_URDFS = {
    "child_of_two_joints": _bad_urdf(_EXTRA_AT_END, """\
      <joint name="joint3" type="revolute">
        <parent link="base_link"/>
        <child link="link2"/>
        <axis xyz="0 0 1"/>
        <limit lower="-3" upper="3" effort="100" velocity="10"/>
      </joint>
    </robot>"""),
    "every_link_has_a_parent": _bad_urdf(_EXTRA_AT_END, """\
      <joint name="closing" type="fixed">
        <parent link="ee"/>
        <child link="base_link"/>
      </joint>
    </robot>"""),
    "two_roots": _bad_urdf(_EXTRA_AT_END, """\
      <link name="floating">
        <inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
      </link>
    </robot>"""),
    "missing_parent_link": _bad_urdf('<parent link="link1"/>', '<parent link="link_one"/>'),
    "link_without_inertial": _bad_urdf(
        """<link name="link2">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.007" iyz="0" izz="0.007"/>
    </inertial>
  </link>""", '<link name="link2"/>'),
    "massless_moving_link": _bad_urdf(
        '<mass value="0.5"/>\n      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.007" iyz="0" izz="0.007"/>',
        '<mass value="0"/>\n      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>'),
}
#: Cases that need a model to detect (so Pinocchio is allowed to run on them).
_NEEDS_PINOCCHIO = {"massless_moving_link"}

_CHILD = textwrap.dedent("""\
    import json, os, sys
    import pinocchio as pin
    from rbfcontrol.model.robot import Robot

    cases = json.load(sys.stdin)
    real_build = pin.buildModelFromXML
    for name, (xml, allow_pinocchio) in cases.items():
        def trap(*args, _name=name, **kwargs):
            print(json.dumps({"case": _name, "pinocchio_called": True}), flush=True)
            os._exit(3)
        pin.buildModelFromXML = real_build if allow_pinocchio else trap
        try:
            Robot.from_urdf(xml)
            result = {"case": name, "refused": False}
        except Exception as err:
            result = {"case": name, "refused": True, "mro": [c.__name__ for c in type(err).__mro__],
                      "message": str(err)}
        print(json.dumps(result), flush=True)
    """)


@pytest.fixture(scope="module")
def structural_refusals() -> dict[str, dict]:
    """Run every structural case through ``Robot.from_urdf`` in one child process; collect the results."""
    cases = {name: (xml, name in _NEEDS_PINOCCHIO) for name, xml in STRUCTURAL_URDFS.items()}
    done = subprocess.run([sys.executable, "-c", _CHILD], input=json.dumps(cases), capture_output=True,
                          text=True, timeout=SUBPROCESS_TIMEOUT_S, check=False)
    results = {r["case"]: r for r in map(json.loads, done.stdout.splitlines())}
    results["_process"] = {"returncode": done.returncode, "stderr": done.stderr[-2000:]}
    return results


def _assert_structural_refusal(results: dict[str, dict], case: str, match: str) -> None:
    result = results.get(case)
    assert result is not None, f"child process died before finishing {case!r}: {results['_process']}"
    assert not result.get("pinocchio_called"), f"{case}: the bad URDF reached Pinocchio"
    assert result["refused"], f"{case}: accepted"
    assert "URDFError" in result["mro"], result
    assert match in result["message"], result["message"]


def test_good_urdf_template_loads() -> None:
    robot = Robot.from_urdf(GOOD_URDF)
    assert robot.n == 2 and robot.ee_frame == "ee"
    np.testing.assert_allclose(robot.position(np.zeros(2)), [0.4, 0.0, 0.6], rtol=0, atol=1e-12)


def test_urdf_with_a_link_child_of_two_joints_is_refused_as_a_kinematic_loop(structural_refusals) -> None:
    _assert_structural_refusal(structural_refusals, "child_of_two_joints",
                               "link 'link2' is the child of two joints (a kinematic loop)")


def test_urdf_whose_links_all_have_parents_is_refused_as_a_kinematic_loop(structural_refusals) -> None:
    _assert_structural_refusal(structural_refusals, "every_link_has_a_parent", "exactly one root link")


def test_urdf_with_two_root_links_is_refused(structural_refusals) -> None:
    _assert_structural_refusal(structural_refusals, "two_roots",
                               "exactly one root link, has base_link, floating")


def test_urdf_joint_with_a_missing_parent_link_is_refused(structural_refusals) -> None:
    _assert_structural_refusal(structural_refusals, "missing_parent_link",
                               "joint 'joint2': parent link 'link_one' does not exist")


def test_urdf_link_without_inertial_is_refused(structural_refusals) -> None:
    _assert_structural_refusal(structural_refusals, "link_without_inertial",
                               "link 'link2': has no <inertial>")


def test_urdf_with_a_massless_moving_link_is_refused_as_a_singular_mass_matrix(structural_refusals) -> None:
    _assert_structural_refusal(structural_refusals, "massless_moving_link", "mass matrix is singular")


@pytest.fixture
def pinocchio_must_not_load(monkeypatch: pytest.MonkeyPatch) -> None:
    """The URDF check must refuse the file before Pinocchio parses it."""

    def trap(*_args: object, **_kwargs: object) -> None:
        raise AssertionError("the bad URDF reached pinocchio.buildModelFromXML")

    monkeypatch.setattr(pin, "buildModelFromXML", trap)


@pytest.mark.usefixtures("pinocchio_must_not_load")
class TestValueFaultsAreCaughtBeforePinocchio:
    def test_urdf_that_is_not_well_formed_xml_is_refused(self) -> None:
        with pytest.raises(URDFError, match="not well-formed XML"):
            Robot.from_urdf(GOOD_URDF.replace("</robot>", ""))

    def test_urdf_whose_root_element_is_not_robot_is_refused(self) -> None:
        with pytest.raises(URDFError, match="root element must be <robot>"):
            Robot.from_urdf("<sdf><model name='x'/></sdf>")

    def test_urdf_link_with_negative_mass_is_refused(self) -> None:
        with pytest.raises(URDFError, match=r"link 'link2'/mass@value: mass must be >= 0 kg, got -0.5"):
            Robot.from_urdf(_bad_urdf('<mass value="0.5"/>', '<mass value="-0.5"/>'))

    def test_urdf_with_nan_in_a_joint_origin_is_refused(self) -> None:
        with pytest.raises(URDFError, match=r"joint 'joint2'/origin@xyz: must be finite"):
            Robot.from_urdf(_bad_urdf('<origin xyz="0 0 0.5"', '<origin xyz="0 nan 0.5"'))

    def test_urdf_with_nan_in_an_inertial_origin_is_refused(self) -> None:
        with pytest.raises(URDFError, match=r"link 'link1'/inertial/origin@xyz: must be finite"):
            Robot.from_urdf(_bad_urdf('<origin xyz="0 0 0.25"', '<origin xyz="0 0 NaN"'))

    def test_urdf_with_infinite_inertia_is_refused(self) -> None:
        with pytest.raises(URDFError, match=r"link 'link1'/inertia@ixx: must be finite"):
            Robot.from_urdf(_bad_urdf('ixx="0.02"', 'ixx="inf"'))

    def test_urdf_joint_with_a_zero_axis_is_refused(self) -> None:
        with pytest.raises(URDFError, match=r"joint 'joint1'/axis@xyz: axis must be a unit vector"):
            Robot.from_urdf(GOOD_URDF.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>', 1))

    def test_urdf_joint_with_a_non_unit_axis_is_refused(self) -> None:
        with pytest.raises(URDFError, match=r"joint 'joint1'/axis@xyz: axis must be a unit vector"):
            Robot.from_urdf(GOOD_URDF.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 2"/>', 1))

    def test_urdf_unlocked_prismatic_joint_is_refused(self) -> None:
        with pytest.raises(URDFError, match=r"joint 'joint2': a prismatic joint is supported only when locked"):
            Robot.from_urdf(_bad_urdf('name="joint2" type="revolute"', 'name="joint2" type="prismatic"'))

    def test_urdf_mimic_joint_that_is_not_locked_is_refused(self) -> None:
        text = _bad_urdf('<child link="link2"/>', '<child link="link2"/>\n    <mimic joint="joint1"/>')
        with pytest.raises(URDFError, match=r"joint 'joint2': mimics joint 'joint1': lock both"):
            Robot.from_urdf(text)
        with pytest.raises(URDFError, match=r"joint 'joint2': mimics joint 'joint1': lock both"):
            Robot.from_urdf(text, locked_joints={"joint2": 0.0})

    def test_urdf_locked_joint_that_does_not_exist_is_refused_naming_the_joints(self) -> None:
        with pytest.raises(UnknownNameError, match=r"unknown joint to lock 'joint9'.*known: joint1, joint2"):
            Robot.from_urdf(GOOD_URDF, locked_joints={"joint9": 0.0})

    def test_urdf_locked_value_outside_the_joint_limits_is_refused(self) -> None:
        with pytest.raises(URDFError, match=r"locked_joints.joint2: 3.5 rad is outside the joint's limits \[-3, 3\]"):
            Robot.from_urdf(GOOD_URDF, locked_joints={"joint2": 3.5})

    def test_urdf_link_with_non_positive_semidefinite_inertia_is_refused(self) -> None:
        with pytest.raises(URDFError, match=r"link 'link1'/inertia: must be positive semi-definite"):
            Robot.from_urdf(_bad_urdf('ixx="0.02" ixy="0"', 'ixx="0.02" ixy="0.5"'))

    def test_urdf_joint_with_lower_limit_above_upper_is_refused(self) -> None:
        with pytest.raises(URDFError, match=r"joint 'joint1'/limit: limit lower 3 > upper -3"):
            Robot.from_urdf(GOOD_URDF.replace('lower="-3" upper="3"', 'lower="3" upper="-3"', 1))

    def test_urdf_with_a_link_name_used_twice_is_refused(self) -> None:
        with pytest.raises(URDFError, match=r"link 'ee': link name used twice"):
            Robot.from_urdf(GOOD_URDF.replace("</robot>", '<link name="ee"/>\n</robot>'))

    def test_urdf_file_that_does_not_exist_is_refused(self, tmp_path: Path) -> None:
        missing = tmp_path / "no_such_arm.urdf"
        with pytest.raises(URDFError, match="file not found") as info:
            Robot.from_urdf(missing)
        assert str(missing) in str(info.value)


def test_urdf_floating_joint_is_locked_as_a_mobile_base_and_refused_inside_the_arm() -> None:
    base = Robot.from_urdf(_bad_urdf('name="joint1" type="revolute"', 'name="joint1" type="floating"'))
    assert base.joint_names == ["joint2"] and base.default_locked == {"joint1": 0.0}
    with pytest.raises(URDFError, match=r"joint 'joint2': a floating joint \(a mobile base\) is supported only "
                                        r"when locked.*between the arm's joints"):
        Robot.from_urdf(_bad_urdf('name="joint2" type="revolute"', 'name="joint2" type="floating"'), "ee")
    with pytest.raises(URDFError, match=r"locked_joints.joint1: a floating joint \(a mobile base\) is locked at "
                                        r"its neutral pose only: give 0, got 0.5"):
        Robot.from_urdf(_bad_urdf('name="joint1" type="revolute"', 'name="joint1" type="floating"'),
                        locked_joints={"joint1": 0.5})


def test_urdf_with_unknown_ee_frame_is_refused_listing_the_frames() -> None:
    with pytest.raises(UnknownNameError, match=r"unknown frame 'tool0'") as info:
        Robot.from_urdf(GOOD_URDF, ee_frame="tool0")
    for frame in ("base_link", "link1", "link2", "ee", "joint1", "ee_joint"):
        assert frame in info.value.known
        assert frame in str(info.value)
    assert isinstance(info.value, KeyError) and isinstance(info.value, RbfControlError)


def test_urdf_with_misspelt_ee_frame_suggests_the_nearest() -> None:
    with pytest.raises(UnknownNameError, match=r"did you mean 'link2'"):
        Robot.from_urdf(GOOD_URDF, ee_frame="linkk2")


# --- Robot arguments ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def paper_3r() -> Robot:
    return Robot.from_dh(DHTable.from_preset("paper-3r"))


GOOD_Q = np.array([0.3, 0.6, -1.1])  # [rad] a regular configuration of paper-3r


@pytest.mark.parametrize("method", ["position", "jacobian", "joint_dynamics", "jacobian_dot",
                                    "workspace_dynamics", "condition_number"])
def test_robot_refuses_nan_in_q(paper_3r: Robot, method: str) -> None:
    q = GOOD_Q.copy()
    q[1] = np.nan
    args = (q,) if method in ("position", "jacobian", "condition_number") else (q, np.zeros(3))
    with pytest.raises(InputError, match=r"q: must be finite") as info:
        getattr(paper_3r, method)(*args)
    assert info.value.key == "q"


@pytest.mark.parametrize("method", ["joint_dynamics", "jacobian_dot", "workspace_dynamics"])
def test_robot_refuses_infinite_velocity(paper_3r: Robot, method: str) -> None:
    with pytest.raises(InputError, match=r"dq: must be finite"):
        getattr(paper_3r, method)(GOOD_Q, np.array([0.0, np.inf, 0.0]))


def test_robot_refuses_nan_torque(paper_3r: Robot) -> None:
    with pytest.raises(InputError, match=r"tau: must be finite"):
        paper_3r.forward_dynamics(GOOD_Q, np.zeros(3), np.array([np.nan, 0.0, 0.0]))


@pytest.mark.parametrize("bad_q", [np.zeros(2), np.zeros(4), np.zeros((3, 1)), np.zeros((1, 3)), 0.0])
def test_robot_refuses_q_of_the_wrong_shape(paper_3r: Robot, bad_q: object) -> None:
    with pytest.raises(InputError, match=r"q: expected shape \(3,\), got"):
        paper_3r.position(bad_q)


def test_robot_refuses_non_numeric_q(paper_3r: Robot) -> None:
    with pytest.raises(InputError, match=r"q: "):
        paper_3r.position(["a", "b", "c"])


def test_robot_refuses_nan_gravity(paper_3r: Robot) -> None:
    with pytest.raises(InputError, match=r"gravity: must be finite"):
        paper_3r.set_gravity([0.0, 0.0, np.nan])


def test_urdf_end_effector_frame_that_does_not_exist_is_refused_naming_the_frames() -> None:
    with pytest.raises(UnknownNameError, match=r"unknown frame 'tool0'.*known: .*ee"):
        Robot.from_urdf(GOOD_URDF, ee_frame="tool0")


def test_workspace_dynamics_of_a_two_joint_arm_is_refused_as_too_few_joints() -> None:
    two_link = Robot.from_urdf(GOOD_URDF)
    with pytest.raises(TooFewJointsError, match=r"'two_link' has 2 moving joint\(s\).*at least 3"):
        two_link.workspace_dynamics(np.zeros(2), np.zeros(2))


@pytest.mark.parametrize("q", [[0.3, 0.6, 0.0], [1.0, -0.4, 0.0], [0.0, 0.0, 0.0]])
def test_workspace_dynamics_of_stretched_paper_3r_raises_singularity(paper_3r: Robot, q: list[float]) -> None:
    """q3 = 0: link 3 is in line with link 2, the arm cannot move along itself."""
    with pytest.raises(SingularityError, match="condition number") as info:
        paper_3r.workspace_dynamics(q, np.zeros(3))
    assert info.value.condition_number > paper_3r.max_condition


def test_workspace_dynamics_near_singularity_is_refused_beyond_max_condition(paper_3r: Robot) -> None:
    """Just off the stretched pose cond(J) is finite but above the bound: refused; a looser bound
    accepts the same configuration."""
    q = [0.3, 0.6, 1e-4]
    cond = paper_3r.condition_number(q)
    assert paper_3r.max_condition < cond < np.inf
    with pytest.raises(SingularityError):
        paper_3r.workspace_dynamics(q, np.zeros(3))
    loose = Robot.from_dh(DHTable.from_preset("paper-3r"), max_condition=10 * cond)
    dx, _, _ = loose.workspace_dynamics(q, np.zeros(3))
    assert np.all(np.isfinite(dx))

"""Importing phaselabel (or its kinematics package) never imports pinocchio; a missing extra says what to install."""

from __future__ import annotations

import subprocess
import sys

import pytest

from phaselabel.errors import MissingExtraError


def test_importing_the_package_and_matching_names_loads_no_pinocchio() -> None:
    heavy = ("pinocchio", "eigenpy", "coal", "hppfcl")
    code = (
        "import sys, phaselabel, phaselabel.kinematics as k\n"
        "k.match_robot_type('so101_follower'); k.match_joints(['kLeftElbow'], ['left_elbow_joint'])\n"
        f"print(','.join(sorted(m for m in sys.modules if m.split('.')[0] in {heavy!r})))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert done.stdout.strip() == ""


def test_loading_a_robot_without_pinocchio_says_which_extra_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    from phaselabel.kinematics import load_robot

    monkeypatch.setitem(sys.modules, "pinocchio", None)  # import pinocchio now fails
    with pytest.raises(
        MissingExtraError,
        match=r"'pinocchio' is not installed; install it with: pip install 'phaselabel\[kinematics\]'",
    ):
        load_robot("so101")

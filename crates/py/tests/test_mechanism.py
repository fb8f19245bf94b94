"""fourbar.Mechanism: models built from URDF/MJCF files by the prototype crate, checked
against the hand-derived Robot model on the thesis robot's description."""

from pathlib import Path

import numpy as np
import pytest

import fourbar

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"


@pytest.mark.parametrize("name", ["fourbar.urdf", "fourbar.xml"])
def test_thesis_description_reproduces_the_robot(name: str) -> None:
    path = EXAMPLES / name
    if not path.exists():
        pytest.skip(f"{path} not in this checkout")
    mech = fourbar.Mechanism.from_file(path)
    robot = fourbar.Robot()
    theta = np.linspace(-np.pi, np.pi, 37)
    np.testing.assert_allclose(mech.mass(theta), robot.mass(theta), rtol=1e-6)
    np.testing.assert_allclose(mech.bias(theta, 3.0), robot.bias(theta, 3.0), rtol=1e-5, atol=1e-9)
    tau = mech.inverse_dynamics(theta[:, None], [0.0, 5.0], 20.0)
    assert tau.shape == (37, 2)
    np.testing.assert_allclose(mech.forward_dynamics(theta[:, None], [0.0, 5.0], tau), 20.0, rtol=1e-9)
    assert mech.path == str(path)


def test_mechanism_errors(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"nope.urdf"):
        fourbar.Mechanism.from_file(tmp_path / "nope.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/></robot>")
    with pytest.raises(fourbar.ConfigError, match=r"bad.urdf"):
        fourbar.Mechanism.from_file(bad)

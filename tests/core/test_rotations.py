"""o2o_core.geometry.rotations: both quaternion orders, matrices, yaws; agreement with scipy."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from o2o_core.geometry import rotations as rot


@pytest.fixture(scope="module")
def samples():
    return Rotation.random(50, random_state=3)


def test_quaternions_to_matrices_match_scipy_in_both_orders(samples):
    for r in samples:
        xyzw = r.as_quat()                    # scipy: scalar last
        np.testing.assert_allclose(rot.quat_xyzw_to_matrix(xyzw), r.as_matrix(), atol=1e-12)
        np.testing.assert_allclose(rot.quat_wxyz_to_matrix(rot.xyzw_to_wxyz(xyzw)), r.as_matrix(), atol=1e-12)


def test_matrix_to_quaternion_round_trips_with_w_non_negative(samples):
    for r in samples:
        q = rot.matrix_to_quat_xyzw(r.as_matrix())
        assert q[3] >= 0 and np.linalg.norm(q) == pytest.approx(1.0)
        np.testing.assert_allclose(rot.quat_xyzw_to_matrix(q), r.as_matrix(), atol=1e-12)
        np.testing.assert_allclose(rot.matrix_to_quat_wxyz(r.as_matrix()), rot.xyzw_to_wxyz(q))
    # the trace <= 0 branches: 180-degree turns about each axis
    for axis in np.eye(3):
        m = Rotation.from_rotvec(np.pi * axis).as_matrix()
        np.testing.assert_allclose(rot.quat_xyzw_to_matrix(rot.matrix_to_quat_xyzw(m)), m, atol=1e-12)


def test_yaw_quaternions_and_heading():
    for yaw in (-3.0, -0.4, 0.0, 0.7, 2.9):
        want = Rotation.from_euler("z", yaw).as_matrix()
        np.testing.assert_allclose(rot.quat_wxyz_to_matrix(rot.yaw_to_quat_wxyz(yaw)), want, atol=1e-12)
        np.testing.assert_allclose(rot.quat_xyzw_to_matrix(rot.yaw_to_quat_xyzw(yaw)), want, atol=1e-12)
        assert rot.yaw_of_quat_wxyz(rot.yaw_to_quat_wxyz(yaw)) == pytest.approx(yaw)


def test_normalize_is_explicit():
    q = np.array([0.0, 0.0, 1.0, 1.0])                      # xyzw, 90 deg about z, not unit
    quarter = Rotation.from_euler("z", np.pi / 2).as_matrix()
    np.testing.assert_allclose(rot.quat_xyzw_to_matrix(q, normalize=True), quarter, atol=1e-12)
    assert not np.allclose(rot.quat_xyzw_to_matrix(q), quarter)     # taken as given
    with pytest.raises(ValueError, match="zero quaternion"):
        rot.quat_wxyz_to_matrix([0, 0, 0, 0], normalize=True)


def test_float32_quaternions_give_the_same_bits_as_a_per_element_float_conversion():
    """The simulator's checks feed PhysX's float32 quaternions; the matrix must equal the
    one built from float(v) of each element (what the checks computed before)."""
    q = np.array([0.9238795, 0.0, 0.0, 0.3826834], dtype=np.float32)
    w, x, y, z = (float(v) for v in q)
    want = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    np.testing.assert_array_equal(rot.quat_wxyz_to_matrix(q), want)

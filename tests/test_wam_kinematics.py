import mujoco
import numpy as np

from vrdemo.envs.lift.wam_kinematics import WAM_LIMITS, end_effector, forward_frames, solve_ccd
from vrdemo.paths import assets_dir

TOOL = np.array([0.0, 0.0, 0.12])


def test_dh_matches_the_mjcf_model():
    model = mujoco.MjModel.from_xml_path(str(assets_dir() / "wam.xml"))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(WAM_LIMITS[:, 0], WAM_LIMITS[:, 1])
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        frames = forward_frames(q)[0]
        np.testing.assert_allclose(frames[7, :3, 3], data.site_xpos[model.site("flange").id], atol=1e-9)
        np.testing.assert_allclose(
            frames[7, :3, :3].ravel(), data.site_xmat[model.site("flange").id], atol=1e-9
        )


def test_ccd_tracks_nearby_targets():
    """The env's use: each decision the target moves a little from where the arm is."""
    rng = np.random.default_rng(1)
    q_true = rng.uniform(WAM_LIMITS[:, 0] * 0.7, WAM_LIMITS[:, 1] * 0.7, size=(64, 7))
    q_true[:, 3] = np.abs(q_true[:, 3]) + 0.3  # elbow bent: away from the straight-arm singularity
    step = rng.normal(size=(64, 3))
    step *= 0.02 / np.linalg.norm(step, axis=1, keepdims=True)  # a 2 cm move of the IK target
    targets = end_effector(q_true, TOOL) + step
    result = solve_ccd(q_true, targets, TOOL, iterations=40, tolerance=0.002)
    # Plain CCD stalls on some configurations of this redundant arm (0.78 measured on
    # 2026-12-12); the lift env must do better than this floor before it relies on it.
    assert np.mean(result.converged) >= 0.7, np.sort(result.error)[-5:]
    assert np.median(result.error) < 0.002
    assert np.all(result.q >= WAM_LIMITS[:, 0] - 1e-12) and np.all(result.q <= WAM_LIMITS[:, 1] + 1e-12)


def test_ccd_reaches_distant_reachable_targets():
    rng = np.random.default_rng(1)
    q_true = rng.uniform(WAM_LIMITS[:, 0] * 0.7, WAM_LIMITS[:, 1] * 0.7, size=(64, 7))
    targets = end_effector(q_true, TOOL)
    q0 = np.zeros((64, 7))
    q0[:, 3] = 1.0
    q0[:, 5:] = q_true[:, 5:]  # the wrist joints are not solved for
    result = solve_ccd(q0, targets, TOOL, iterations=200, tolerance=0.002)
    assert np.mean(result.converged) >= 0.8, np.sort(result.error)[-5:]
    assert np.median(result.error) < 1e-4


def test_ccd_unreachable_target_fails_gracefully():
    q0 = np.zeros((1, 7))
    q0[0, 3] = 1.0
    far = np.array([[3.0, 0.0, 0.5]])
    result = solve_ccd(q0, far, TOOL, iterations=40)
    assert not result.converged[0]
    assert np.all(np.isfinite(result.q))
    assert np.all(result.q >= WAM_LIMITS[:, 0]) and np.all(result.q <= WAM_LIMITS[:, 1])
    # It ends as close as the arm gets: stretched towards the target.
    reach = 0.55 + 0.3 + 0.06 + 0.12
    assert result.error[0] < np.linalg.norm(far[0] - [0, 0, 0.346]) - reach + 0.05

"""Sim render -> masks -> estimate recovers the pose within the estimator's tolerance."""

import numpy as np
import pytest

import grasp_testbed as gt


@pytest.mark.parametrize("obj,seed", [("box", 11), ("bottle", 12)])
def test_render_to_estimate_round_trip(small_scenario, obj, seed):
    sim = gt.Sim(small_scenario, seed=seed, object=obj)
    sim.reset()
    frames = [sim.render(c) for c in range(len(sim.cameras))]
    for f in frames:
        assert f["rgb"].shape == f["depth"].shape + (3,) and f["rgb"].dtype == np.uint8
        assert f["depth"].dtype == np.float32 and f["seg"].dtype == np.uint16
        # Built on the Rust buffer, not copied.
        assert not f["seg"].flags["OWNDATA"]
    masks = [f["seg"] == sim.object_id for f in frames]
    assert all(m.any() for m in masks)
    model = sim.model
    truth = sim.object_pose()
    est = gt.estimate(masks, sim.cameras, model, method="refined")
    assert est.pose.shape == (4, 4)
    assert 0.8 < est.score <= 1.0
    assert est.timings["total_s"] > 0
    # The README's tolerance: ADD-S below 10 % of the diameter (it is ~1 % in practice).
    assert gt.adds(model, est.pose, truth) < 0.10 * model.diameter
    assert gt.mssd(model, est.pose, truth) < 0.10 * model.diameter
    assert est.cameras == [0, 1]
    # A camera whose mask is empty is left out, and the other estimates. Camera 2 looks
    # straight down, and its silhouette alone fits deeper poses too: the table decides.
    table = ((0.0, 0.0, 1.0), 0.0005)
    blind = gt.estimate([np.zeros_like(masks[0]), masks[1]], sim.cameras, model, method="refined", support=table)
    assert blind.cameras == [1]
    assert any("camera 1: empty mask" in f for f in blind.low_confidence)
    assert gt.adds(model, blind.pose, truth) < 0.10 * model.diameter
    # One camera, and masks of another dtype, work too.
    one = gt.estimate(masks[0].astype(np.uint8), sim.camera(0), model)
    assert gt.adds(model, one.pose, truth) < 0.10 * model.diameter
    # A bound estimator gives the same answer as the function.
    again = gt.Estimator(model, sim.camera(0)).estimate(masks, sim.cameras)
    np.testing.assert_allclose(again.pose, est.pose)


def test_sim_state_and_tactile(small_scenario):
    sim = gt.Sim(small_scenario, seed=1, object=0)
    sim.reset(settle=False)
    t0 = sim.time
    sim.step(5)
    assert sim.time == pytest.approx(t0 + 5 * sim.timestep)
    assert sim.tactile().shape == (6, 6, 14)
    assert sim.pad_forces().shape == (6,)
    q = sim.qpos
    sim.qpos = q
    ctrl = sim.ctrl
    sim.ctrl = ctrl
    with pytest.raises(ValueError):
        sim.ctrl = np.zeros(ctrl.size + 1)
    pose = sim.object_pose()
    pose[2, 3] += 0.01
    sim.set_object_pose(pose)
    np.testing.assert_allclose(sim.object_pose()[:3, 3], pose[:3, 3], atol=1e-9)
    mask = sim.object_mask("cam1")
    assert mask.dtype == np.bool_ and mask.shape == sim.camera("cam1").shape
    with pytest.raises(gt.RenderError, match="unknown camera 'nope'"):
        sim.render("nope")


def test_estimate_errors_are_exceptions(small_scenario):
    sim = gt.Sim(small_scenario, seed=2, object="box")
    cam = sim.camera(0)
    h, w = cam.shape
    with pytest.raises(gt.EstimateError, match="empty mask"):
        gt.estimate(np.zeros((h, w), bool), cam, sim.model)
    with pytest.raises(gt.EstimateError, match="mask is"):
        gt.estimate(np.ones((10, 10), bool), cam, sim.model)
    with pytest.raises(gt.EstimateError, match="2 masks for 1 cameras"):
        gt.estimate([np.zeros((h, w), bool)] * 2, [cam], sim.model)
    with pytest.raises(ValueError, match="method"):
        gt.estimate(np.zeros((h, w), bool), cam, sim.model, method="magic")
    assert issubclass(gt.EstimateError, gt.GraspTestbedError)


def test_up_prior_settles_the_plates_flip():
    from conftest import PAPER

    sc = gt.Scenario.load(PAPER, {"objects": ["plate"], "trials_per_object": 1})
    for seed in range(4):
        sim = gt.Sim(sc, seed=seed, object="plate")
        sim.reset()
        masks = [sim.object_mask(c) for c in range(len(sim.cameras))]
        est = gt.estimate(masks, sim.cameras, sim.model, up=(0.0, 0.0, 1.0))
        assert est.pose[2, 2] > 0.9, f"seed {seed}: model z points {est.pose[:3, 2]}"
        assert gt.mssd(sim.model, est.pose, sim.object_pose()) < 0.10 * sim.model.diameter


def test_a_support_plane_mends_what_a_biased_mask_costs():
    # The spoon at rest, camera 1's mask missing its lower boundary row (where a learned
    # segmenter loses the shadowed side): the free fit sits too high; on the table's plane
    # (its top plus the objects' 0.5 mm contact margin) the pose is settled and lower.
    from conftest import PAPER

    sc = gt.Scenario.load(PAPER, {"objects": ["spoon"], "trials_per_object": 1})
    sim = gt.Sim(sc, seed=3, object="spoon")
    sim.reset()
    masks = [sim.object_mask(c) for c in range(len(sim.cameras))]
    m = masks[0]
    masks[0] = m & np.vstack([m[1:], np.zeros((1, m.shape[1]), bool)])
    truth = sim.object_pose()
    free = gt.estimate(masks, sim.cameras, sim.model)
    settled = gt.estimate(masks, sim.cameras, sim.model, support=((0.0, 0.0, 1.0), 0.0005))
    assert not free.settled and settled.settled
    dz = lambda e: abs(e.pose[2, 3] - truth[2, 3])
    assert dz(settled) < 0.5 * dz(free), (dz(settled), dz(free))
    assert gt.adds(sim.model, settled.pose, truth) < gt.adds(sim.model, free.pose, truth)

"""fleetsync.planner.figures: Fig. 3-style paths, speed/acceleration and separation figures."""

from __future__ import annotations

import io

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.image import imread

from fleetsync.geometry.trajectory import bezier_trajectory
from fleetsync.planner import Plan, figures


@pytest.fixture(scope="module")
def plan() -> Plan:
    rng = np.random.default_rng(1)
    trajectories = []
    for k in range(4):
        pts = np.cumsum(rng.normal(size=(7, 3)), axis=0) + 3.0 * k
        trajectories.append(bezier_trajectory(pts, 4.0 + k))
    return Plan(tuple(f"uav{k + 1}" for k in range(4)), tuple(trajectories))


def _png(fig: Figure) -> np.ndarray:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=60)
    buf.seek(0)
    return imread(buf)


@pytest.mark.parametrize(
    "make",
    [
        lambda p: figures.paths_figure(p, flown=p.evaluate(np.linspace(0, 7, 40)).swapaxes(0, 1)),
        lambda p: figures.speed_accel_figure(p, v_min=0.5, v_max=[10, 10, 9, 10], a_max=5.0),
        lambda p: figures.separation_figure(p, 1.0),
    ],
    ids=["paths", "speed_accel", "separation"],
)
def test_figures_render_non_empty_images(plan, make):
    fig = make(plan)
    assert isinstance(fig, Figure)
    img = _png(fig)
    assert img.shape[0] > 100 and img.shape[1] > 100
    assert img[..., :3].std() > 0.05  # drawn content, not a blank canvas
    assert any(ax.lines for ax in fig.axes)


def test_paths_figure_labels_initial_and_final_conditions(plan):
    fig = figures.paths_figure(plan)
    texts = {t.get_text() for t in fig.axes[0].texts}
    assert {"IC1", "FC1", "IC4", "FC4"} <= texts


def test_separation_figure_draws_every_pair_and_their_minimum(plan):
    fig = figures.separation_figure(plan, 1.0)
    ax = fig.axes[0]
    labels = [line.get_label() for line in ax.lines]
    assert "minimum over pairs" in labels
    assert len(ax.lines) == 6 + 2  # 4 choose 2 pairs, the minimum, E


@pytest.mark.parametrize(
    ("call", "word"),
    [
        (lambda p: figures.separation_figure(p, -1.0), "clearance"),
        (lambda p: figures.speed_accel_figure(p, v_min=0, v_max=[1, 2], a_max=1), "v_max"),
        (lambda p: figures.paths_figure(p, flown=np.zeros((5, 2, 3))), "flown"),
        (lambda p: figures.paths_figure("plan"), "plan"),
        (lambda p: figures.separation_figure(p, 1.0, samples=1), "samples"),
    ],
)
def test_bad_input_raises_value_error(plan, call, word):
    with pytest.raises(ValueError, match=word):
        call(plan)


def test_paths_figure_shows_the_obstacles_the_geofence_and_the_height(plan):
    from matplotlib.patches import Circle, Rectangle

    from fleetsync.geometry.obstacles import Box, Cylinder, Sphere

    scene = {
        "obstacles": (
            Sphere(np.array([1.0, 1.0, 1.0]), 0.5),
            Box(np.array([4.0, 4.0, 2.0]), np.array([0.5, 0.5, 2.0])),
            Cylinder(np.array([8.0, 8.0, 1.0]), 0.4, 1.0),
        ),
        "obstacle_clearance": 0.3,
        "geofence": (np.array([-5.0, -5.0, -5.0]), np.array([20.0, 20.0, 20.0])),
    }
    fig = figures.paths_figure(plan, **scene)
    top, side = fig.axes[:2]
    x = plan.evaluate(np.linspace(0.0, 7.0, 50))
    # the side view plots the height of every path: its y data are z coordinates
    heights = np.concatenate([line.get_ydata() for line in side.lines])
    assert heights.min() == pytest.approx(x[..., 2].min(), abs=0.5)
    assert heights.max() == pytest.approx(x[..., 2].max(), abs=0.5)
    for ax in (top, side):
        kinds = [type(p) for p in ax.patches]
        # three obstacles, each with its clearance outline, and the geofence box
        assert len(kinds) == 7
    # from above the cylinder is a disc, from the side a rectangle
    assert sum(k is Circle for k in map(type, top.patches)) == 4
    assert sum(k is Circle for k in map(type, side.patches)) == 2
    assert sum(k is Rectangle for k in map(type, side.patches)) == 5
    assert _png(fig)[..., :3].std() > 0.05


def test_a_large_fleet_keeps_its_curves_visible(recwarn):
    """36 vehicles: no legend of 36 names (it squeezed the axes to nothing), and nothing that
    makes matplotlib warn on the user's terminal (layout, slow legend placement)."""
    from fleetsync.mission.figures import coordination_figure

    rng = np.random.default_rng(2)
    trajectories = [
        bezier_trajectory(np.cumsum(rng.normal(size=(7, 3)), axis=0) + 3.0 * k, 6.0)
        for k in range(36)
    ]
    big = Plan(tuple(f"d{k:02d}" for k in range(36)), tuple(trajectories))
    fig = figures.speed_accel_figure(big, v_min=0.0, v_max=10.0, a_max=5.0)
    _png(fig)
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend == ["v_d,max", "v_d,min"]
    assert fig.axes[0].bbox.height > 100  # the speed axes keep their height
    t = np.linspace(0.0, 6.0, 50)
    gamma = np.repeat(t[:, None], 36, axis=1)
    fig = coordination_figure(t, gamma, 1.0 + 1e-4 * np.sin(gamma), 1e-4 * np.cos(gamma), big.names)
    _png(fig)
    assert len(fig.axes[0].get_legend().get_texts()) == 1  # t only
    _png(figures.separation_figure(big, 1.0))  # 630 pairs: no slow "best" legend placement
    assert not [w for w in recwarn if issubclass(w.category, UserWarning)]

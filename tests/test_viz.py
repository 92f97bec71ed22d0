"""Branch and sweep figures: names and units from the model, labels inside the axes,
the stability border on the cell edges."""

import numpy as np
import pytest
from edubot_opt_problems.rimless_wheel import RIMLESS_WHEEL, fixed_point_pre, rimless_wheel_model
from matplotlib.figure import Figure

from edubot_opt.continuation.engine import continue_gait
from edubot_opt.io.persistence import load_branch, save_branch
from edubot_opt.orbit.gaits import solve_gait
from edubot_opt.orbit.transcription import TranscriptionOptions
from edubot_opt.viz.branch import plot_bifurcation, plot_max_roll, plot_spectral_radius
from edubot_opt.viz.sweep import region_border


@pytest.fixture(scope="module")
def rimless_branch(tmp_path_factory):
    """A rimless-wheel branch in gamma (rad), saved and loaded: no solution attached."""
    p = dict(RIMLESS_WHEEL.resolve(), alpha=0.3, gamma=0.15)
    sol = solve_gait(rimless_wheel_model(), p, [fixed_point_pre(p)],
                     sequence=["collision", "collision"],
                     transcription=TranscriptionOptions(closing="periodic"))
    assert sol.success, sol.message
    br = continue_gait(sol, "gamma", to=0.18)
    path = tmp_path_factory.mktemp("br") / "rw.json"
    save_branch(br, path)
    return load_branch(path)


def test_branch_axes_take_names_and_units_from_the_rebuilt_model(rimless_branch):
    assert all(getattr(p, "solution", None) is None for p in rimless_branch.points)
    fig = plot_bifurcation(rimless_branch)
    top, bottom = fig.axes[:2]
    # the rimless wheel's own states and its gamma in rad (EduBot's table had gamma unitless)
    assert top.get_ylabel() == "section th [rad]"
    assert bottom.get_ylabel() == "section thd [rad/s]"
    assert bottom.get_xlabel() == "gamma [rad]"
    assert plot_spectral_radius(rimless_branch).axes[0].get_xlabel() == "gamma [rad]"
    with pytest.raises(ValueError, match="two of the model's states"):
        plot_bifurcation(rimless_branch, states=("h", "th"))


def test_a_branch_without_any_model_record_gets_no_units(rimless_branch):
    from dataclasses import replace

    bare = replace(rimless_branch, stored={})
    fig = plot_bifurcation(bare)
    assert fig.axes[0].get_ylabel() == "section x1" and fig.axes[1].get_xlabel() == "gamma"


def _edubot_like_branch():
    from edubot_opt.continuation.engine import (
        Branch,
        BranchPoint,
        ContinuationOptions,
        SpecialPoint,
    )

    def point(k1, stable, th):
        rho = 0.8 if stable else 1.2
        return BranchPoint(param=k1, sequence=("TD1", "TD2"), z0=np.array([0.1, -0.3, th, -0.7]),
                           q0=np.array([-0.3, th, -0.7]), durations=np.full(2, 0.1), period=0.2,
                           multipliers=np.array([rho, 0.1]), stable=stable, spectral_radius=rho,
                           error_estimate=1e-12, residual=1e-14,
                           measures={"max_abs_th": 0.2 - 1e-4 * (k1 - 1000)})

    ks = np.linspace(1000, 1250, 26)
    b = Branch("edubot-damped-nonlinear", "k1", {"k1": 1000.0}, ContinuationOptions())
    b.points = [point(k, k < 1196, 0.02 + 1e-4 * (k - 1000)) for k in ks]
    b.special_points = [SpecialPoint("period_doubling", 1196.0, point(1196.0, True, 0.0396)),
                        SpecialPoint("sequence_change", 1250.0, b.points[-1])]
    return b


def test_special_point_labels_are_words_inside_the_axes():
    from edubot_opt_problems.edubot import edubot_model

    system = edubot_model("damped")
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = plot_bifurcation(_edubot_like_branch(), system=system)
    FigureCanvasAgg(fig).draw()
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes[:2]:
        texts = [t for t in ax.texts if t.get_text()]
        assert {t.get_text().split(" at ")[0] for t in texts} == {"period doubling",
                                                                 "sequence change"}
        frame = ax.get_window_extent(renderer)
        for t in texts:
            box = t.get_window_extent(renderer)
            assert frame.x0 <= box.x0 and box.x1 <= frame.x1, t.get_text()
            assert frame.y0 <= box.y0 and box.y1 <= frame.y1, t.get_text()
    assert fig.axes[1].get_xlabel() == "k1 [N/m]"  # Parameter.unit of the model
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "sequence change" in legend and not any("SC" in t for t in legend)
    roll = plot_max_roll(_edubot_like_branch(), system=system).axes[0]
    assert roll.get_ylabel() == "max |th| over the orbit [rad]"
    assert max(max(ln.get_ydata()) for ln in roll.lines if len(ln.get_ydata())) \
        == pytest.approx(0.2)  # radians, not degrees


def test_stability_border_lies_on_the_pcolormesh_cell_edges():
    xs, ys = np.array([0.0, 1.0, 3.0]), np.array([10.0, 20.0])
    mask = np.array([[True, True, False], [False, True, False]])
    segs = region_border(mask, xs, ys)
    ax = Figure().add_subplot()
    mesh = ax.pcolormesh(xs, ys, mask.astype(float), shading="nearest")
    corners = mesh.get_coordinates()  # (ny + 1, nx + 1, 2) cell corners
    ex, ey = np.unique(corners[..., 0]), np.unique(corners[..., 1])
    np.testing.assert_allclose(ex, [-0.5, 0.5, 2.0, 4.0])
    np.testing.assert_allclose(ey, [5.0, 15.0, 25.0])
    for seg in segs:
        assert np.isin(seg[:, 0], ex).all() and np.isin(seg[:, 1], ey).all()
    # the outline of the three stable cells: 8 unit edges (the 2 x 1 top row, the cell below)
    assert len(segs) == 8
    # no segment runs through a cell centre (that would be half a cell off)
    for seg in segs:
        assert not (np.isin(seg[:, 0], xs).all() and seg[0, 0] == seg[1, 0])

"""Each figure is a readable PNG of the expected size."""
from __future__ import annotations

import matplotlib.image as mpimg
import numpy as np

from mhmr_lab import plots
from mhmr_lab.stats import summarize
from mhmr_common.protocol import AgentSpec, Poi


def expected_shape(width_in, height_in):
    return (round(height_in * plots.DPI), round(width_in * plots.DPI))


def read_back(path):
    assert path.is_file() and path.stat().st_size > 1000
    image = mpimg.imread(path)
    assert image.ndim == 3 and image.shape[2] in (3, 4)
    assert np.ptp(image[..., :3]) > 0  # not a blank canvas
    return image


def test_metric_bars(tmp_path):
    rng = np.random.default_rng(1)
    rows = [{"model": model, "team": team, "terrain": "flat", "run": run, "seed": 0,
             "success_rate": float(rng.uniform())}
            for team in ("2h2r", "5h5r", "10h10r") for model in ("notrust", "monir", "ect") for run in range(4)]
    rows.append({"model": "ect", "team": "2h2r", "terrain": "flat", "run": 9, "seed": 0, "success_rate": float("nan")})
    path = plots.plot_metric_bars(summarize(rows, metrics=("success_rate",)), "success_rate", tmp_path / "bars.png")
    assert read_back(path).shape[:2] == expected_shape(*plots.BAR_FIGSIZE)


def test_trust_over_time_with_facets(tmp_path):
    steps, n = 50, 4
    trace = np.clip(np.linspace(0.5, 0.9, steps)[:, None] + np.zeros((1, n)), 0, 1)
    facets = {"competence": trace * 0.9, "reliability": trace * 0.8}
    path = plots.plot_trust_over_time(trace, ["human_1", "human_2", "uav_1", "ugv_1"], tmp_path / "trust.png",
                                      facets=facets, title="ECT")
    width, height = plots.TRUST_PANEL_SIZE
    assert read_back(path).shape[:2] == expected_shape(width, height * 3)
    single = plots.plot_trust_over_time(trace, ["a", "b", "c", "d"], tmp_path / "single.png")
    assert read_back(single).shape[:2] == expected_shape(width, height)


def test_trajectories(tmp_path):
    specs = [AgentSpec(0, "human_1", "human", 1.0, 10.0), AgentSpec(1, "uav_1", "uav", 2.0, 20.0, supervisor=0),
             AgentSpec(2, "ugv_1", "ugv", 1.5, 15.0, supervisor=0)]
    steps = 30
    t = np.linspace(0, 1, steps + 1)[:, None]
    trajectories = np.stack([np.hstack([50 + 30 * t, 50 + 10 * t]), np.hstack([50 - 40 * t, 50 + 40 * t]),
                             np.hstack([50 + 0 * t, 50 - 45 * t])], axis=1)
    pois = [Poi(0, 80, 60, 0, 1, 0.5, done=True), Poi(1, 10, 90, 1, 2, 0.6), Poi(2, 50, 5, 2, 3, 0.7)]
    obstacles = np.zeros((100, 100), dtype=bool)
    obstacles[20:30, 60:75] = True  # y 20..30 m, x 60..75 m
    path = plots.plot_trajectories(trajectories, specs, pois, obstacles, 100.0, tmp_path / "traj.png")
    assert read_back(path).shape[:2] == expected_shape(*plots.TRAJECTORY_FIGSIZE)
    no_obstacles = plots.plot_trajectories(trajectories, specs, pois, None, 100.0, tmp_path / "free.png")
    read_back(no_obstacles)


def test_trust_dynamics_one_panel_per_model(tmp_path):
    names = ["human_1", "human_2", "uav_1", "ugv_1"]
    traces = [(m, np.full((30 + 5 * k, 4), 0.5) + 0.01 * k) for k, m in enumerate(("notrust", "monir", "ect"))]
    path = plots.plot_trust_dynamics(traces, names, tmp_path / "dynamics.png")
    width, height = plots.TRUST_PANEL_SIZE
    assert read_back(path).shape[:2] == expected_shape(width * 2 * 0.75, height * 2)   # 3 models: 2 x 2 grid


def test_trust_dynamics_names_a_trace_of_the_wrong_shape(tmp_path):
    import pytest
    with pytest.raises(ValueError, match=r"trust of 'ect' must have shape \(steps, 2\) \(got \(10, 3\)\)"):
        plots.plot_trust_dynamics([("ect", np.zeros((10, 3)))], ["a", "b"], tmp_path / "x.png")

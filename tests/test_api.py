"""The package in a notebook: no global state on import, a top-level API, figures and playback
objects that Jupyter shows inline."""

from __future__ import annotations

import html
import json
import subprocess
import sys
from importlib import metadata, resources
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

import fixedtime_robot as ftr
from fixedtime_robot.cli import main
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.viz.plotting import comparison_figure, log_floor

ROOT = Path(__file__).resolve().parents[1]

# Run in a fresh interpreter: third-party libraries (scipy, pinocchio) add warning filters of
# their own when imported, so they are imported first; then every public module of this package
# is imported, and nothing may change.
GLOBAL_STATE = r"""
import importlib, json, logging, pkgutil, sys, warnings
import matplotlib, numpy, scipy, scipy.special, scipy.interpolate, scipy.optimize, pinocchio
import meshcat, yourdfpy, trimesh, tqdm
def state():
    rc = {k: repr(v) for k, v in dict.items(matplotlib.rcParams)}
    loggers = {n: (l.level, len(l.handlers), l.propagate, l.disabled)
               for n, l in logging.Logger.manager.loggerDict.items()
               if isinstance(l, logging.Logger)}
    return dict(backend=repr(matplotlib.rcParams._get_backend_or_none()), rc=rc,
                filters=[repr(f) for f in warnings.filters], showwarning=repr(warnings.showwarning),
                formatwarning=repr(warnings.formatwarning),
                root=(logging.root.level, len(logging.root.handlers)), loggers=loggers,
                disable=logging.root.manager.disable)
before = state()
import fixedtime_robot
names = []
for m in pkgutil.walk_packages(fixedtime_robot.__path__, "fixedtime_robot."):
    if not any(p.startswith("_") for p in m.name.split(".")[1:]):
        importlib.import_module(m.name)
        names.append(m.name)
after = state()
after["loggers"] = {k: v for k, v in after["loggers"].items() if k in before["loggers"]}
ours = {k: v for k, v in state()["loggers"].items() if k.startswith("fixedtime_robot")}
print(json.dumps(dict(before=before, after=after, modules=names, ours=ours,
                      pyplot="matplotlib.pyplot" in sys.modules)))
"""


def test_importing_every_public_module_changes_no_global_state():
    out = subprocess.run([sys.executable, "-c", GLOBAL_STATE], capture_output=True, text=True,
                         check=True, env={"PATH": "/usr/bin:/bin", "MPLBACKEND": ""})
    doc = json.loads(out.stdout)
    assert len(doc["modules"]) >= 25 and "fixedtime_robot.viz.plotting" in doc["modules"]
    before, after = doc["before"], doc["after"]
    assert after["backend"] == before["backend"] == "None"  # still unresolved: not forced
    assert after["rc"] == before["rc"]
    assert after["filters"] == before["filters"]
    assert after["showwarning"] == before["showwarning"]
    assert after["formatwarning"] == before["formatwarning"]
    assert after["root"] == before["root"] and after["disable"] == before["disable"]
    assert after["loggers"] == before["loggers"]
    assert all(v == [0, 0, True, False] for v in doc["ours"].values()), doc["ours"]
    assert doc["pyplot"] is False  # figures never go through pyplot


def test_import_fixedtime_robot_is_cheap_and_names_load_on_first_use():
    code = ("import sys, fixedtime_robot as f; print(sorted(m for m in ('pinocchio', "
            "'matplotlib', 'scipy') if m in sys.modules)); f.build_run; "
            "print('pinocchio' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split("\n")
    assert out[0] == "[]" and out[1] == "True"


def test_the_top_level_api_names_what_a_user_needs():
    for name in ("load_robot", "build_run", "simulate", "compare", "estimate_bounds", "Bounds",
                 "SimulationResult", "make_controller", "CONTROLLERS", "trajectories",
                 "__version__"):
        assert name in ftr.__all__ and getattr(ftr, name) is not None
    assert ftr.build_run is __import__("fixedtime_robot.sim.build").sim.build.build_run
    assert "fixed-tsmc" in ftr.CONTROLLERS
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        ftr.nope  # noqa: B018


def test_version_is_the_installed_distributions(capsys):
    assert ftr.__version__ == metadata.version("fixedtime-robot")
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"fixedtime-robot {ftr.__version__}"


def test_a_non_editable_install_ships_py_typed_and_the_version(tmp_path):
    assert resources.files("fixedtime_robot").joinpath("py.typed").is_file()
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation",
                    "--quiet", "--target", str(tmp_path / "site"), str(ROOT)], check=True)
    pkg = tmp_path / "site" / "fixedtime_robot"
    assert (pkg / "py.typed").is_file() and (pkg / "viz" / "meshes.py").is_file()
    code = "import sys; sys.path.insert(0, sys.argv[1]); import fixedtime_robot as f; " \
           "print(f.__file__, f.__version__)"
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "site")], check=True,
                         capture_output=True, text=True, cwd=tmp_path).stdout.split()
    assert out == [str(pkg / "__init__.py"), ftr.__version__]


@pytest.fixture(scope="module")
def paper_run():
    return build_run("su2020_2dof", "paper-A", duration=0.5).simulate()


def test_result_plot_returns_a_figure_with_the_urdfs_joint_names(paper_run):
    fig = paper_run.plot()
    assert isinstance(fig, Figure) and len(fig.axes) == 3
    names = paper_run.meta["robot"]["joints"]
    assert names == ["joint1", "joint2"]  # the URDF's, not e1, e2
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend == names
    torque_legend = [t.get_text() for t in fig.axes[2].get_legend().get_texts()]
    assert any(t.startswith("limit") for t in torque_legend)


def test_a_run_that_starts_at_zero_error_keeps_a_sensible_log_floor():
    run = build_run("su2020_2dof", "paper-A", duration=0.5)
    res = run.simulate(q0=run.reference(0.0).q)  # e(0) = 0 exactly
    assert res.error_norm[0] == 0.0
    bottom = res.plot().axes[1].get_ylim()[0]
    positive = res.error_norm[res.error_norm > 0]
    assert bottom > 1e-9 and bottom >= 0.5 * np.percentile(positive, 1) * 0.999
    assert log_floor([0.0, 0.0]) == 1e-12


def test_compare_torque_plots_draw_labelled_limits_and_every_run_stays_visible(paper_run):
    other = build_run("su2020_2dof", "paper-A", "tsmc", duration=0.5).simulate()
    fig = comparison_figure({"a": paper_run, "b": paper_run, "c": other}, quantity="torque")
    for i, ax in enumerate(fig.axes):
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert f"limit ±{paper_run.tau_max[i]:g} N m" in labels
        runs = [ln for ln in ax.get_lines() if ln.get_label() in ("a", "b", "c")]
        # identical runs a and b: distinct dashes, the first drawn wider and underneath
        assert runs[0].get_linestyle() != runs[1].get_linestyle()
        assert runs[0].get_linewidth() > runs[1].get_linewidth() > runs[2].get_linewidth()
        assert runs[0].get_zorder() < runs[1].get_zorder()


def test_result_play_embeds_the_same_page_as_play_html(paper_run, tmp_path):
    from fixedtime_robot.viz.playback import write_html

    shown = paper_run.play(meshes="shapes", fps=10)._repr_html_()
    assert shown.startswith("<iframe srcdoc=\"") and "<script" not in shown.split('"')[0]
    page = html.unescape(shown.split('srcdoc="', 1)[1].split('" style=', 1)[0])
    written = write_html(paper_run, tmp_path / "p.html", fps=10, meshes="shapes").read_text()
    assert len(page) > 0.5e6 and abs(len(page) - len(written)) < 0.01 * len(written)
    assert page[:2000] == written[:2000]


def test_a_campaign_plots_and_replays_its_slowest_initial_condition():
    from fixedtime_robot.analysis.campaign import run_campaign

    camp = run_campaign("su2020_2dof", controllers=["fixed-tsmc", "tsmc"], error_scales=[1.0],
                        samples=3, saturation=(False,), duration=6.0, workers=1)
    assert isinstance(camp.plot(), Figure)
    worst = camp.slowest("tsmc", 1.0)
    cell = camp.cell("tsmc", 1.0, False)
    np.testing.assert_allclose(np.linalg.norm(worst.e[0]), 1.0, atol=1e-9)
    # the single run settles when the batched one did, to a control period
    assert abs(worst.metrics.settling[camp.delta] - cell.max) <= 2e-3
    assert np.all(np.isinf(worst.tau_max))  # the cell without saturation
    assert camp.play("fixed-tsmc", fps=5)._repr_html_().startswith("<iframe srcdoc=")


def test_a_comparison_plays_one_viewer_per_controller(paper_run):
    from fixedtime_robot.analysis.comparison import Comparison
    from fixedtime_robot.exceptions import InvalidArgumentError

    cmp_ = Comparison("su2020_2dof", "paper-A", {"a": paper_run, "b": paper_run}, [])
    shown = cmp_.play(fps=5)._repr_html_()
    assert shown.count("<iframe srcdoc=") == 2 and "<b>a</b>" in shown
    assert "| a |" in cmp_._repr_markdown_()
    assert isinstance(cmp_.plot("torque"), Figure)
    with pytest.raises(InvalidArgumentError, match=r"no run of \['c'\]"):
        cmp_.play(["c"])


def test_all_lists_exactly_the_lazy_names():
    from fixedtime_robot import _LAZY, _SUBMODULES

    assert sorted(ftr.__all__) == sorted(["__version__", *_LAZY, *_SUBMODULES])

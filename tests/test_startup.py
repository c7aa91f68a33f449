"""Start-up: what a command imports (outcomes, not wall-clock times; bench/bench_startup.py times
them). Each check runs in a fresh interpreter and reads its ``sys.modules``."""

import json
import os
import subprocess
import sys
import textwrap

import pytest

from conftest import ROOT, scenario_path

# Modules a kinematic run has no use for: the plotting stack, the robot cell's Drake modules
# (pydrake.visualization loads matplotlib), Dask, the analysis, the cell's own modules.
NOT_FOR_A_KINEMATIC_RUN = (
    "matplotlib",
    "PIL",
    "pydrake.visualization",
    "pydrake.multibody",
    "pydrake.geometry",
    "dask",
    "distributed",
    "partial_servo.analysis.study",
    "partial_servo.analysis.linearization",
    "partial_servo.analysis.appendix_a",
    "partial_servo.cell",
    "partial_servo.campaign",
    "partial_servo.report.plotting",
    "partial_servo.report.meshcat",
    "tqdm",
)


def loaded_after(code):
    """The names in sys.modules after running ``code`` in a fresh interpreter (in ROOT)."""
    script = textwrap.dedent(code) + "\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))\n"
    done = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return set(json.loads(done.stdout.strip().splitlines()[-1]))


def offending(names, prefixes=NOT_FOR_A_KINEMATIC_RUN):
    return sorted(name for name in names if any(name == p or name.startswith(p + ".") for p in prefixes))


def test_importing_the_command_line_loads_neither_drake_nor_matplotlib():
    names = loaded_after("import partial_servo.cli")
    assert offending(names, NOT_FOR_A_KINEMATIC_RUN + ("pydrake", "numpy")) == []


@pytest.mark.parametrize(
    "name", ["point_2d.yaml", "rod_3d.yaml", "stereo_occluded.yaml", "ibvs_4points.yaml", "rod_3d_fewest_looks.yaml"]
)
def test_loading_a_kinematic_scenario_loads_no_cell_plotting_or_dask_module(name):
    names = loaded_after(f"""
        from partial_servo.scenario import load_scenario, scenario_as_dict
        scenario = load_scenario({scenario_path(name)!r}, ["controller.lam=0.4"])
        scenario_as_dict(scenario)
    """)
    assert offending(names) == []


def test_a_kinematic_simulate_without_figures_loads_none_of_them(tmp_path):
    out = tmp_path / "rod"
    names = loaded_after(f"""
        from partial_servo.cli import main
        assert main(["-q", "simulate", {scenario_path("rod_3d.yaml")!r}, "--out", {str(out)!r}, "--no-figures"]) == 0
    """)
    assert offending(names) == []
    assert sorted(os.listdir(out)) == ["manifest.json", "summary.json", "trajectory.csv"]


def test_a_kinematic_simulate_draws_without_pyplot_or_the_cells_modules(tmp_path):
    out = tmp_path / "rod"
    names = loaded_after(f"""
        from partial_servo.cli import main
        from partial_servo.report.figure_writer import can_fork
        if can_fork():  # noted for the test: the figures are drawn in the figure process
            import sys
            sys.modules["__figure_process__"] = sys
        assert main(["-q", "simulate", {scenario_path("rod_3d.yaml")!r}, "--out", {str(out)!r}]) == 0
    """)
    if "__figure_process__" in names:  # drawn by the figure process (figure_writer.FigureProcess)
        assert offending(names) == []
    else:  # no fork here: drawn in this process, on Agg
        assert "matplotlib.backends.backend_agg" in names
        drawing = ("matplotlib", "PIL", "partial_servo.report.plotting")
        assert offending(names, tuple(p for p in NOT_FOR_A_KINEMATIC_RUN if p not in drawing)) == []
    assert "matplotlib.pyplot" not in names
    for stem in ("image_error", "camera_angle", "path", "subtask_errors"):
        assert (out / f"{stem}.png").stat().st_size > 10_000


def test_the_cells_drake_configs_are_typed_and_checked_when_first_loaded(tmp_path):
    # In a fresh interpreter the cell's plant and visualization fields get Drake's types when a
    # cell file is first read: the key checks walk into them, and overrides reach them.
    with open(scenario_path("rod_insertion.yaml"), encoding="utf-8") as stream:
        text = stream.read()
    assert "    publish_inertia: false\n" in text
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        text.replace("    publish_inertia: false\n", "    publish_inertia: false\n    publish_inertias: true\n")
    )
    names = loaded_after(f"""
        import dataclasses
        from pydrake.multibody.plant import MultibodyPlantConfig
        from pydrake.visualization import VisualizationConfig
        from partial_servo.scenario import InsertionCell, ScenarioError, load_scenario, scenario_as_dict
        try:
            load_scenario({str(bad)!r})
        except ScenarioError as error:
            assert "unknown key 'task.visualization.publish_inertias'" in str(error), error
        else:
            raise AssertionError("the unknown key was accepted")
        types = {{f.name: f.type for f in dataclasses.fields(InsertionCell)}}
        assert types["plant"] is MultibodyPlantConfig and types["visualization"] is VisualizationConfig
        cell = load_scenario({scenario_path("rod_insertion.yaml")!r},
                             ["task.visualization.publish_contacts=false", "task.plant.time_step=0.001"])
        assert isinstance(cell.task.visualization, VisualizationConfig) and not cell.task.visualization.publish_contacts
        assert cell.task.plant.time_step == 0.001
        assert scenario_as_dict(cell)["task"]["visualization"]["publish_contacts"] is False
    """)
    assert "pydrake.visualization" in names


def test_a_fresh_cell_task_has_drakes_configs():
    names = loaded_after("""
        from partial_servo.scenario import InsertionCell
        from pydrake.multibody.plant import MultibodyPlantConfig
        from pydrake.visualization import VisualizationConfig
        task = InsertionCell()
        assert isinstance(task.visualization, VisualizationConfig) and task.visualization.publish_contacts
        assert isinstance(task.plant, MultibodyPlantConfig) and task.plant.discrete_contact_approximation == "lagged"
    """)
    assert "pydrake.multibody.plant" in names


def test_the_template_module_lookup_is_pydrakes_answer_without_the_stack_records():
    import inspect

    from pydrake.common import cpp_template
    from pydrake.systems import scalar_conversion

    from partial_servo.systems import template_lookup

    assert template_lookup.install()  # the package installs it on import; again is a no-op
    assert cpp_template._get_module_from_stack is template_lookup._module_from_stack
    assert scalar_conversion._get_module_from_stack is template_lookup._module_from_stack

    def pydrakes(frame=2):  # pydrake's own definition
        return inspect.getmodule(inspect.stack()[frame][0])

    def called_from_here(lookup):
        def made_by_a_template():
            return lookup()

        return made_by_a_template()

    assert called_from_here(pydrakes) is called_from_here(template_lookup._module_from_stack)
    assert called_from_here(template_lookup._module_from_stack) is sys.modules[__name__]
    # A system class made with it: its scalar-conversion methods scoped as pydrake scopes them.
    from partial_servo.systems import JacobianController_

    assert JacobianController_[float].ToScalarType._scope is scalar_conversion
    assert JacobianController_[float].__module__ == "partial_servo.systems.jacobian_controller"

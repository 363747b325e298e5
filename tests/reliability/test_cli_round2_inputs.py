"""Round 2, errors late or naming the wrong thing: every scenario input is checked before anything runs.

Source of truth: the specified behaviour (harness.scenario and harness.cli docstrings, DESIGN.md Errors):
a value the run cannot use (a time that is not a finite float, a step that is not a positive normal
float, too fine for its times or not dividing the run, an unusable record, a settle_time that leaves
the metrics fewer than two samples, a parameter value of the wrong type or one the FMU's own check
refuses) is refused when the scenario is read, with one error line naming the key and the file, exit
code 1, and no run folder created; a run longer than max_steps (default 1e8 steps) is refused with
its length in steps unless the user opts in (``max_steps`` in the file, ``--allow-long``).

Found before the fix: a 400-digit integer for stop_time, step or an event time, and step = 5e-324, gave
"internal error (OverflowError)"; record = [] or a record without what the figures need, and a
settle_time too close to stop_time, were refused only after the whole run (the folder INCOMPLETE);
stop_time = 1e9 ran 1e12 steps without a word; a --set value the FMU refuses left an empty INCOMPLETE
folder.
"""
from __future__ import annotations

import textwrap
import pytest

from harness.cli import main
from harness.errors import ScenarioError
from harness.results import RunFolder, read_results_csv
from harness.scenario import load_scenario
from rel_helpers import fullcar_command, run_command, write_scenario

BIG = "9" * 400
HUGE = "9" * 5000  # beyond Python's int/str conversion limit (4300 digits)
OK = """
    controllers = ["passive"]
    stop_time = 0.3
    step = 1e-3
    [road]
    profile = "bump"
    bump_position = 0.5
    speed = 10.0
    """
EVENT = "\n[[events]]\ntime = {time}\ncomponent = 'controller'\nvariable = 'active'\nvalue = {value}\n"


def _body(**top: str) -> str:
    """OK with top-level keys replaced or added (each value as TOML text)."""
    lines = [line for line in textwrap.dedent(OK).splitlines() if line.split(" =")[0] not in top]
    head = [f"{k} = {v}" for k, v in top.items()]
    return "\n".join(head + lines) + "\n"


FILE_CASES = {
    "stop-time-400-digits": (_body(stop_time=BIG), ["stop_time", "an integer of 400 digits"]),
    "stop-time-5000-digits": (_body(stop_time=HUGE), ["stop_time"]),
    "step-400-digits": (_body(step=BIG), ["step"]),
    "step-5e-324": (_body(step="5e-324"), ["step = 5e-324", "subnormal"]),
    "step-subnormal": (_body(step="1e-310"), ["step", "subnormal"]),
    "step-negative": (_body(step="-1e-3"), ["step = -0.001"]),
    "step-zero": (_body(step="0.0"), ["step = 0.0"]),
    "step-bool": (_body(step="true"), ["step = True"]),
    "step-not-dividing": (_body(step="0.007"), ["step = 0.007"]),
    "step-too-fine-for-its-times": (_body(start_time="1e12", stop_time="1000000001000.0"), ["step = 0.001",
                                                                                           "too small for times"]),
    "stop-time-inf": (_body(stop_time="inf"), ["stop_time = inf"]),
    "stop-time-minus-inf": (_body(stop_time="-inf"), ["stop_time = -inf"]),
    "stop-time-nan": (_body(stop_time="nan"), ["stop_time = nan"]),
    "length-overflows": (_body(start_time="-1e308", stop_time="1e308"), ["stop_time - start_time"]),
    "stop-before-start": (_body(start_time="1.0"), ["stop_time = 0.3", "start_time = 1.0"]),
    "start-time-400-digits": (_body(start_time=BIG), ["start_time"]),
    "output-interval-400-digits": (_body(output_interval=BIG), ["output_interval"]),
    "output-interval-5e-324": (_body(output_interval="5e-324"), ["output_interval"]),
    "output-interval-negative": (_body(output_interval="-0.01"), ["output_interval"]),
    "settle-time-400-digits": (_body(settle_time=BIG), ["settle_time"]),
    "settle-time-nan": (_body(settle_time="nan"), ["settle_time"]),
    "settle-time-negative": (_body(settle_time="-0.1"), ["settle_time = -0.1"]),
    "settle-too-close-to-stop": (_body(output_interval="0.1", settle_time="0.29"), ["settle_time = 0.29",
                                                                                    "output_interval = 0.1"]),
    "settle-at-stop": (_body(settle_time="0.3"), ["settle_time = 0.3"]),
    "max-steps-zero": (_body(max_steps="0"), ["max_steps"]),
    "max-steps-bool": (_body(max_steps="true"), ["max_steps"]),
    "max-steps-float": (_body(max_steps="1.5"), ["max_steps"]),
    "event-time-400-digits": (OK + EVENT.format(time=BIG, value="true"), ["events[0]", "time"]),
    "event-time-nan": (OK + EVENT.format(time="nan", value="true"), ["events[0]", "time"]),
    "event-time-off-grid": (OK + EVENT.format(time="0.0005", value="true"), ["events[0]", "time = 0.0005"]),
    "event-value-400-digits": (OK + EVENT.format(time="0.1", value=BIG), ["events[0]", "active"]),
    "event-value-not-boolean": (OK + EVENT.format(time="0.1", value="2"), ["events[0]", "active"]),
    "road-speed-400-digits": (OK + f"wheelbase = {BIG}\n", ["wheelbase"]),
    "road-seed-beyond-int32": (OK + "seed = 4294967301\n", ["seed = 4294967301"]),
    "road-seed-float": (OK + "seed = 1.5\n", ["seed"]),
    "road-speed-bool": (OK.replace("speed = 10.0", "speed = true"), ["speed"]),
    "road-speed-negative": (OK.replace("speed = 10.0", "speed = -10.0"), ["speed = -10.0"]),
    "road-profile-unknown": (OK.replace('"bump"', '"cobbles"'), ["profile", "cobbles"]),
    "vehicle-mass-400-digits": (OK + f"[vehicle]\nm = {BIG}\n", ["[vehicle] m"]),
    "plant-mass-inf": (OK + "[plant]\nm = 1e400\n", ["[plant] m"]),
    "plant-max-substep-negative": (OK + "[plant]\nmax_substep = -1.0\n", ["max_substep = -1.0"]),
    "plant-linear-int": (OK + "[plant]\nlinear = 3\n", ["linear = 3"]),
    # q1 belongs to the LQG controller (the passive one declares no weights)
    "controller-q1-string": (OK.replace('"passive"', '"lqg"') + "[controller]\nq1 = 'much'\n", ["q1 = 'much'"]),
    "controller-sample-period-400-digits": (OK + f"[controller]\nsample_period = {BIG}\n", ["sample_period"]),
    "record-empty": (_body(record="[]"), ["record = []"]),
    "record-unknown-variable": (_body(record="['plant.z9']"), ["plant.z9"]),
    "record-unknown-component": (_body(record="['trailer.z1']"), ["trailer"]),
    "record-twice": (_body(record="['plant.z1', 'plant.z1']"), ["plant.z1"]),
}


@pytest.mark.parametrize("body, named", list(FILE_CASES.values()), ids=list(FILE_CASES))
def test_bad_scenario_value_is_refused_at_load_naming_the_key(tmp_path, body, named):
    """load_scenario raises ScenarioError naming the file and the key (and value), for each case."""
    path = tmp_path / "bad.toml"
    path.write_text(body)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert str(path) in message
    for name in named:
        assert name in message, f"{name!r} not in: {message}"


@pytest.mark.parametrize("case", ["stop-time-400-digits", "step-5e-324", "event-time-400-digits", "record-empty",
                                  "settle-too-close-to-stop", "plant-max-substep-negative"])
def test_bad_scenario_value_is_one_error_line_and_no_folder(capsys, tmp_path, fmus, case):
    """`fullcar run` on such a file: exit code 1, one line "fullcar: error: <file>: ... <key>", never an
    internal error, and the --out folder is not created."""
    body, named = FILE_CASES[case]
    path = tmp_path / "bad.toml"
    path.write_text(body)
    out = tmp_path / "out"
    code = main(["run", str(path), "--controller", "passive", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1
    first = err.splitlines()[0]
    assert first.startswith("fullcar: error: ") and "internal error" not in err and str(path) in first, err
    assert all(name in first for name in named), first
    assert not out.exists()


SET_CASES = {
    "stop-time-400-digits": ([f"stop_time={BIG}"], ["stop_time"]),
    "stop-time-5000-digits": ([f"stop_time={HUGE}"], ["stop_time"]),
    "step-5e-324": (["step=5e-324"], ["step"]),
    "step-nan": (["step=nan"], ["step"]),
    "settle-at-stop": (["settle_time=0.3"], ["settle_time"]),
    "record-empty": (["record=[]"], ["record"]),
    "speed-negative": (["road.speed=-5"], ["speed = -5.0"]),
    "seed-beyond-int32": (["road.seed=4294967301"], ["seed = 4294967301"]),
    "profile-unknown": (["road.profile=cobbles"], ["profile", "cobbles"]),
    "max-substep-negative": (["plant.max_substep=-1"], ["'plant'", "'max_substep'", "max_substep = -1.0"]),
    # the run's only controller (passive) declares no q1: refused as unknown, naming it
    "q1-for-passive": (["controller.q1=much"], ["q1", "passive"]),
    "vehicle-mass-negative": (["vehicle.m=-5"], ["m = -5"]),
    "max-steps-zero": (["max_steps=0"], ["max_steps"]),
}


@pytest.mark.parametrize("items, named", list(SET_CASES.values()), ids=list(SET_CASES))
def test_bad_set_value_is_refused_before_any_folder(capsys, tmp_path, fmus, items, named):
    """`fullcar run FILE --set ...` with a value the run cannot use, or one the FMU would refuse: exit
    code 1, the key named on the first line, no internal error, and no --out folder created."""
    path = write_scenario(tmp_path / "ok.toml", OK)
    out = tmp_path / "out"
    argv = ["run", str(path), "--controller", "passive", "--out", str(out)]
    for item in items:
        argv += ["--set", item]
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 1, err
    first = err.splitlines()[0]
    assert first.startswith("fullcar: error: ") and "internal error" not in err, err
    assert all(name in first for name in named), first
    assert not out.exists()


def test_settle_time_that_leaves_the_psd_one_sample_is_refused_before_the_run(capsys, tmp_path, fmus):
    """stop_time 0.3, output_interval 0.1, settle_time 0.25: the metrics (half a sample of slack) keep
    t = 0.2 and 0.3, but the acceleration PSD of the report takes t >= 0.25, one sample: `fullcar run`
    refuses it naming settle_time before any folder exists."""
    path = write_scenario(tmp_path / "settle.toml", _body(output_interval="0.1", settle_time="0.25"))
    out = tmp_path / "out"
    code = main(["run", str(path), "--controller", "passive", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1 and "settle_time = 0.25" in err and "1 recorded sample" in err, err
    assert not out.exists()


def test_record_without_what_the_report_needs_is_refused_before_the_run(capsys, tmp_path, fmus):
    """record = ["plant.z5"]: `fullcar run` names every missing variable the figures and report need
    (plant.z1 ... plant.acc5, plant.Ft1 ...) at once, and creates no folder."""
    path = write_scenario(tmp_path / "rec.toml", _body(record="['plant.z5']"))
    out = tmp_path / "out"
    code = main(["run", str(path), "--controller", "passive", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1
    first = err.splitlines()[0]
    for name in ("plant.z1", "plant.z7", "plant.acc5", "plant.Ft1", "plant.Ft4"):
        assert name in first, first
    assert "plant.z5," not in first and "record lacks" in first
    assert not out.exists()


def test_record_a_variable_the_controller_lacks_is_refused_before_the_run(capsys, tmp_path, fmus):
    """controller.c_sky (a SkyhookController parameter) recorded in a passive run: refused naming the
    variable and the controller before any folder exists."""
    record = "[" + ", ".join(f"'plant.z{i}'" for i in range(1, 8)) + ", 'plant.acc5', " + \
             ", ".join(f"'plant.Ft{i}'" for i in range(1, 5)) + ", 'controller.c_sky']"
    path = write_scenario(tmp_path / "rec.toml", _body(record=record))
    out = tmp_path / "out"
    code = main(["run", str(path), "--controller", "passive", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1 and "controller.c_sky" in err and "passive" in err, err
    assert not out.exists()


def test_a_run_of_1e12_steps_is_refused_at_once_with_its_length(tmp_path, fmus):
    """stop_time = 1e9 with a sparse output_interval (the campaign's case), as a real `fullcar run`: it
    ends at once (a hang would be killed after 120 s: returncode None) with exit code 1 and one line
    giving the length in steps, max_steps and how to opt in; no folder."""
    path = write_scenario(tmp_path / "long.toml", _body(stop_time="1e9", output_interval="1e6"))
    out = tmp_path / "out"
    child = run_command(fullcar_command("run", str(path), "--controller", "passive", "--out", str(out)), timeout=120)
    assert child.returncode == 1, child.describe()
    line = child.stderr.strip().splitlines()[-1]
    assert line.startswith("fullcar: error: ")
    assert "1,000,000,000,000 steps" in line and "max_steps = 100,000,000" in line and "--allow-long" in line, line
    assert not out.exists()


def test_max_steps_bounds_a_run_and_allow_long_lifts_it(capsys, tmp_path, fmus):
    """max_steps = 100 in the file: the 300-step run is refused naming "300 steps" and max_steps; with
    --allow-long the same run completes (301 samples, COMPLETE)."""
    path = write_scenario(tmp_path / "bounded.toml", _body(max_steps="100"))
    out = tmp_path / "out"
    code = main(["run", str(path), "--controller", "passive", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1 and "300 steps" in err and "max_steps = 100" in err, err
    assert not out.exists()
    code = main(["run", str(path), "--controller", "passive", "--out", str(out), "--allow-long"])
    err = capsys.readouterr().err
    assert code == 0, err
    assert RunFolder.status_of(out) == "complete"
    assert len(read_results_csv(out / "passive.csv")) == 301


def test_set_override_of_a_shipped_scenario_past_the_bound_is_refused(tmp_path, fmus):
    """`fullcar run paper --set stop_time=1e6` (a real process; a hang is killed after 120 s): 1e9
    steps, refused at once naming the number of steps, no folder."""
    out = tmp_path / "out"
    child = run_command(fullcar_command("run", "paper", "--set", "stop_time=1e6", "--out", str(out)), timeout=120)
    assert child.returncode == 1 and "1,000,000,000 steps" in child.stderr, child.describe()
    assert not out.exists()


def test_sweep_with_a_bad_point_is_refused_when_read(tmp_path, fmus):
    """A sweep whose grid makes a point's step 5e-324, or whose base records nothing the metrics use:
    `fullcar sweep` refuses it before any row, naming the key (and, for the point, its values)."""
    base = write_scenario(tmp_path / "base.toml", OK)
    sweep = write_scenario(tmp_path / "sweep.toml", f"""
        base = "{base.name}"
        [grid]
        step = [1e-3, 5e-324]
        """)
    out = tmp_path / "rows.csv"
    child = run_command(fullcar_command("sweep", str(sweep), "--workers", "1", "--out", str(out)), timeout=120)
    assert child.returncode == 1, child.describe()
    assert "step = 5e-324" in child.stderr and "internal error" not in child.stderr
    assert not out.exists()
    write_scenario(tmp_path / "quiet.toml", _body(record="['controller.saturated_samples']"))
    sweep.write_text(textwrap.dedent("""
        base = "quiet.toml"
        [grid]
        "road.speed" = [10.0, 20.0]
        """))
    child = run_command(fullcar_command("sweep", str(sweep), "--workers", "1", "--out", str(out)), timeout=120)
    assert child.returncode == 1 and "record" in child.stderr, child.describe()
    assert not out.exists()


def test_shipped_scenarios_all_load(fmus):
    """The shipped scenarios pass every check (a check too strict for real use would refuse one)."""
    from harness.scenario import list_scenarios

    for name in list_scenarios():
        assert load_scenario(name).run_settings().n_steps >= 1

"""How the suite is spread over pytest-xdist workers (`make test`: `pytest -n auto --dist loadgroup`), and which
tests make up the quick set (`make check-quick`: `pytest -m quick`, QUICK below). See docs/testing.md.

Work units. A worker receives whole work units; the unit of a test is, from its node id:
  * by default its file, so that a module-scoped fixture (a closed loop opened once, a validation run, a rebuild)
    is set up in one worker only, as --dist loadfile would do;
  * for the files of SHARED, which share one expensive fixture or one piece of state, one unit for all of them,
    and for the tests of SHARED_TESTS (every test that runs Wine), one unit each entry names;
  * for the tests of SPLIT, each test alone: independent, expensive tests whose fixtures are cheap or come from
    the build cache (tests/build_cache.py), spread over the workers one by one.
The scheduler below (the pytest_xdist_make_scheduler hook, for --dist loadgroup) groups the node ids so. It does
not rely on xdist_group marks: pytest-xdist 3.8.0 passes their group to the controller by appending it to the
node id, which pytest 9.2 no longer lets it change (pytest-xdist issue 1386), so the marks alone would group
nothing.
Order. The units are handed out in the order of the collection, and each worker sorts its collection by the
expected cost of each unit (COST, seconds measured on the 2-core machine), longest first, so that the long ones
do not start last and the short ones fill the gaps at the end.
"""
from __future__ import annotations

import fnmatch

import pytest

#: {file: unit}: files that must run in one worker because they share something expensive or stateful.
SHARED = {
    # the session fixture claims_validation (tests/conftest.py): 26 scenario runs and 2 sweeps, once
    "test_claim_verdicts.py": "claims_validation",
    "test_acceptance.py": "claims_validation",
}
#: {pattern of a test id (file::name)}: units of single tests. Every test that runs Wine: one prefix (build/wine)
#: with one wineserver per module, which two workers would kill under each other.
SHARED_TESTS = {
    "test_win64.py::test_robustness_program_under_wine*": "wine",
    "test_win64.py::test_closed_loop_under_wine*": "wine",
    "test_fmi3_robustness.py::test_fmi3_robustness_under_wine*": "wine",
}
#: Files whose tests are distributed one by one.
SPLIT = ("test_bad_input.py", "test_c_robustness.py", "test_fmi3_robustness.py", "test_design_robustness.py",
         "test_design_files.py")
#: Expected seconds per unit (a file, a SHARED unit, or a test id pattern of a split file; the first pattern that
#: matches counts): the order in which the units start. Measured from a fresh clone (the build cache cold, so that
#: the test that first asks for a cached build carries it) by `make test` with --durations=0 on the 2-core machine
#: under another job's load (load average about 3.5): a unit's setup, call and teardown times added up. Units not
#: listed (each under 5 s) start after these, in collection order.
COST = {
    "test_report.py": 94, "test_plant_fmu_loop.py": 71, "test_files_anywhere.py": 55, "test_design_tracking.py": 53,
    "test_install.py": 52, "test_fmi3.py": 51, "test_arm_walkthrough.py": 44,
    "test_design_robustness.py::test_fuzz_design[[]fuzz_laws[]]": 43, "test_bench.py": 41, "test_docs_commands.py": 40,
    "test_accept.py": 39, "test_fmi3_designs.py": 38, "test_sensors_robustness.py": 35, "test_theorems.py": 35,
    "test_c_robustness.py::test_fuzz[[]axis_sensors[]]": 31, "test_c_robustness.py::test_fuzz[[]hydraulic_axis[]]": 29,
    "test_distributed.py": 28, "test_design_files.py::test_accept_a_design_fmu_against_its_design_file": 28,
    "test_plant_fmu.py": 27, "test_design_robustness.py::test_fuzz_design[[]fuzz_two_input[]]": 25, "wine": 25,
    "test_c_robustness.py::test_robustness_asan_ubsan[[]fsmc[]]": 24, "claims_validation": 23,
    "test_master_equivalence.py": 23, "test_reaching_laws.py": 22,
    "test_design_files.py::test_design_builds_both_fmus": 22, "test_cli.py": 21,
    "test_fmi3_robustness.py::test_fuzz_fmi3*": 20,
    "test_design_robustness.py::test_fuzz_design[[]fuzz_two_input_plant[]]": 19, "test_report_html.py": 18,
    "test_c_robustness.py::test_fuzz[[]fsmc[]]": 16, "test_design_robustness.py::test_fuzz_design[[]excavator[]]": 15,
    "test_operating_point.py": 13, "test_build.py": 13, "test_native.py": 13, "test_ssp_container.py": 13,
    "test_design_names.py": 12, "test_bad_input.py::test_missing_fmu_is_rebuilt_with_a_note": 12,
    "test_c_robustness.py::test_fuzz[[]load_frequency_area[]]": 11,
    "test_design_robustness.py::test_fuzz_design[[]excavator_plant[]]": 11, "test_design_vs_oracle.py": 10,
    "test_skip_policy.py": 10, "test_design_oracle.py": 10, "test_period_check.py": 9,
    "test_c_robustness.py::test_robustness_valgrind[[]hydraulic_axis[]]": 9, "test_figures.py": 8,
    "test_bad_input.py::test_output_that_cannot_be_written_is_one_line[[]args1[]]": 8, "test_native_sanitized.py": 7,
    "test_design_files.py::test_design_command": 7, "test_period_rule.py": 7, "test_source_rebuild.py": 6,
    "test_study.py": 6, "test_c_robustness.py::test_robustness_valgrind[[]axis_sensors[]]": 5,
    "test_c_robustness.py::test_variable_table_matches_model_description*": 5, "test_other_importer.py": 5,
    "test_win64.py": 5, "test_cli_startup.py": 1, "test_scheduling.py": 1,
    "test_study_laws.py": 6,  # (not in that run: the file came later)
}


#: The quick set (`make check-quick`, `pytest -m quick`): the unit tests of the harness and the FMUs, and one closed
#: loop of each FMU (controller and plant: the excavator loop from its SSD, test_master_system; the sensor block:
#: the experiment loop; each design's controller and plant: its scenario; FMI 3.0: the free-motion step on both
#: FMI versions). Patterns of test ids (file::name); the marker `quick` is given here, at collection.
QUICK = (
    "test_compare.py::*", "test_metrics.py::*", "test_results.py::*", "test_progress.py::*", "test_claims.py::*",
    "test_claims_render.py::*", "test_schema_docs.py::*", "test_master.py::*", "test_master_designs.py::*",
    "test_substep_floor.py::*", "test_quotes.py::*", "test_layout.py::*", "test_digitized_import.py::*",
    "test_reference_data.py::*", "test_fsmc_fmu.py::*", "test_sensors_fmu.py::*", "test_fmu_state.py::*",
    "test_valve_stage.py::*", "test_design_fmus.py::*", "test_master_system.py::*", "test_experiment_loop.py::*",
    "test_design_scenarios.py::*", "test_plant_fmu.py::test_initial_state_balances_static_load*",
    "test_plant_fmu.py::test_output_a_*", "test_plant_fmu.py::test_end_stop*", "test_plant_fmu.py::test_model_*",
    "test_fmi3.py::test_harness_paper_scenarios_bit_identical[[]fsmc-free_motion[]]", "test_robust_set.py::*",
    "test_cli_startup.py::*", "test_scheduling.py::*",
)


def short_id(nodeid: str) -> str:
    """'tests/test_x.py::test_y[p]' -> 'test_x.py::test_y[p]' (the file without its folder)."""
    path, _, rest = nodeid.partition("::")
    return f"{path.rsplit('/', 1)[-1]}::{rest}"


def _match(table: dict, test: str):
    return next((value for pattern, value in table.items() if fnmatch.fnmatchcase(test, pattern)), None)


def unit_of(nodeid: str) -> str:
    """The work unit of a test, from its node id: SHARED_TESTS, SHARED, else the file unless it is SPLIT (then the
    test's own id)."""
    test = short_id(nodeid)
    name = test.split("::", 1)[0]
    return _match(SHARED_TESTS, test) or SHARED.get(name) or (test if name in SPLIT else name)


def unit_cost(unit: str, nodeids: list[str]) -> float:
    """COST of a unit: its own entry, or the first pattern that matches the id of one of its tests."""
    if unit in COST:
        return COST[unit]
    return max((_match(COST, short_id(nodeid)) or 0 for nodeid in nodeids), default=0)


def order_by_cost(items: list[pytest.Item]) -> None:
    """Sort the items in place: units by descending COST, each unit's tests together and in collection order."""
    units: dict[str, list[pytest.Item]] = {}
    for item in items:
        units.setdefault(unit_of(item.nodeid), []).append(item)
    ranked = sorted(enumerate(units.items()),
                    key=lambda entry: (-unit_cost(entry[1][0], [i.nodeid for i in entry[1][1]]), entry[0]))
    items[:] = [item for _, (_, members) in ranked for item in members]


@pytest.hookimpl(tryfirst=True)  # before -m deselects by marker
def pytest_collection_modifyitems(session: pytest.Session, config: pytest.Config, items: list[pytest.Item]) -> None:
    """The marker `quick` on the tests of QUICK; in an xdist worker, the collection in the order of the units' cost
    (the scheduler hands units out in the order of the collection the workers report)."""
    for item in items:
        if any(fnmatch.fnmatchcase(short_id(item.nodeid), pattern) for pattern in QUICK):
            item.add_marker(pytest.mark.quick)
    if hasattr(config, "workerinput") and config.getvalue("dist") == "loadgroup":
        order_by_cost(items)


@pytest.hookimpl(optionalhook=True)  # a hook of pytest-xdist (requirements.txt); unknown without it
def pytest_xdist_make_scheduler(config: pytest.Config, log):
    """The scheduler of --dist loadgroup: xdist's LoadScopeScheduling with the work units of unit_of, handed out in
    the order of the collection (other --dist modes: xdist's own)."""
    if config.getvalue("dist") != "loadgroup":
        return None
    from xdist.scheduler import LoadScopeScheduling

    class UnitScheduling(LoadScopeScheduling):
        def _split_scope(self, nodeid: str) -> str:
            return unit_of(nodeid)

    config.option.loadscopereorder = False  # the workers' collection is already in the order wanted
    return UnitScheduling(config, log)

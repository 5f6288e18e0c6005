"""The report's derived-versus-printed parameter table."""

from teleadapt.analysis.report import parameter_table
from teleadapt.scenarios.catalog import builtin_path
from teleadapt.scenarios.schema import load_scenario


def _verdicts(name):
    rows = parameter_table(load_scenario(builtin_path(name)))[2:]
    return [(r.split("|")[2].strip(), r.split("|")[-2].strip()) for r in rows]


def test_contact_table_flags_exactly_the_misprinted_force_entries():
    v = _verdicts("contact_motion")
    assert len(v) == 18
    bad = [name for name, ok in v if ok != "yes"]
    assert bad == ["`f_h1_star*l1`", "`f_h1_star*l2`"]


def test_rehab_table_compares_with_table_3():
    v = _verdicts("rehab_experiment")
    assert [name for name, _ in v] == ["`alpha1`", "`alpha2`", "`alpha3`"] * 2
    assert all(ok == "yes" for _, ok in v)


def test_grouped_scenarios_have_no_printed_counterpart():
    assert parameter_table(load_scenario(builtin_path("contact_motion_anchored"))) == []

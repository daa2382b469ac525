"""The parameter contract: defaults are the paper's, bad input is refused with its range."""
import subprocess

import pytest

from analysis.model import parameters
from conftest import REPO


def test_defaults_are_the_papers_table_3_and_4():
    d = parameters.defaults()
    assert (d["K_STAR"], d["E_STAR"], d["T_BOND"], d["C_BOND"], d["PHI_B"]) == (2, 20, 4, 40, 35)
    assert (d["WIDTH"], d["HEIGHT"], d["V_PLATEN"], d["RMAX_RMIN"], d["G0"], d["POROSITY"], d["WD"]) == \
        (0.054, 0.108, 0.02, 1.66, 1e-4, 0.16, 45)


@pytest.mark.parametrize("name,value", [("E_STAR", 0), ("E_STAR", -5), ("K_STAR", 0), ("T_BOND", -1),
                                        ("C_BOND", 0), ("PHI_B", 90), ("POROSITY", 1.0), ("POROSITY", 0),
                                        ("WD", 2), ("DT_SAFETY", 1.5), ("SEED", 1.5), ("G0", "nan")])
def test_out_of_range_is_refused_naming_parameter_and_range(name, value):
    with pytest.raises(parameters.ParameterError) as err:
        parameters.validate({name: value})
    text = str(err.value)
    assert text.startswith(f"{name}=") and parameters.SPECS[name].range_text() in text


def test_not_a_number_is_refused():
    with pytest.raises(parameters.ParameterError, match="E_STAR='abc' is not a number"):
        parameters.validate({"E_STAR": "abc"})


def test_unknown_parameter_is_refused():
    with pytest.raises(parameters.ParameterError, match="unknown parameter"):
        parameters.validate({"YOUNG": 3})


def test_make_target_fails_at_once_and_writes_nothing(tmp_path):
    out = tmp_path / "never.json"
    proc = subprocess.run(["make", "-s", "ucs", "E_STAR=-3", f"OUT={out}"], cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    assert "E_STAR=-3 is out of range" in proc.stderr and "GPa" in proc.stderr
    assert not out.exists()


README_TESTS = {"UCS": "ucs", "confined": "biaxial", "DTT": "dtt", "Brazilian": "brazilian"}


@pytest.mark.parametrize("name", ["V_PLATEN", "DENSITY_SCALING", "INERTIA_SCALING", "STOP_FRACTION"])
def test_readme_states_each_tests_loading_default(name):
    """README's parameter table gives the loading defaults per test as `value (test, test: why), ...`:
    they must be those the scenes run (TEST_DEFAULTS), for every test."""
    import re
    row = next(line for line in open(f"{REPO}/README.md") if line.startswith(f"| `{name}` |"))
    stated = {}
    for value, labels in re.findall(r"([\d.]+) \(([^)]*)\)", row.rsplit("|", 2)[1]):
        for label in re.split(r"[,;:]", labels):
            if label.strip() in README_TESTS:
                stated[README_TESTS[label.strip()]] = float(value)
    assert stated == {t: pytest.approx(float(parameters.defaults(t)[name])) for t in README_TESTS.values()}

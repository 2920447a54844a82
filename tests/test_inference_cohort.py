"""Cohort table validation: every bad value names its line and field."""

import pandas as pd
import pytest

from jaxcilia.errors import InputError
from jaxcilia.inference import read_cohort

GOOD = pd.DataFrame({
    "cilium_id": ["a", "b", "c"], "treatment": ["taxol", "untreated", "taxol"],
    "length_um": [3.0, 4.0, 5.0], "msd_inf_um2": [5e-4, 5.1e-4, 5.2e-4],
})


def _csv(tmp_path, df):
    p = tmp_path / "cohort.csv"
    df.to_csv(p, index=False)
    return p


def test_reads_and_orders_reference_first(tmp_path):
    c = read_cohort(_csv(tmp_path, GOOD))
    assert c.groups == ("untreated", "taxol")
    assert list(c.group_index) == [1, 0, 1]
    assert c.msd_inf_se_um2 is None and c.session_index is None



def test_a_session_column_empty_in_every_row_is_one_session_and_a_partly_empty_one_is_refused(tmp_path):
    """`analyze` of traces without a session writes the column empty: that is no session, not a bad row."""
    c = read_cohort(_csv(tmp_path, GOOD.assign(session="")))
    assert c.session_index is None and c.sessions == ()
    with pytest.raises(InputError, match="line 3: session is empty"):
        read_cohort(_csv(tmp_path, GOOD.assign(session=["day1", "", "day1"])))

@pytest.mark.parametrize(
    "column, row, value, message",
    [
        ("length_um", 1, "abc", "line 3: length_um must be a positive number"),
        ("msd_inf_um2", 0, "-1e-4", "line 2: msd_inf_um2 must be a positive number"),
        ("length_um", 2, "inf", "line 4: length_um"),
        ("treatment", 2, "", "line 4: treatment is empty"),
        ("cilium_id", 2, "a", "line 4: cilium_id 'a' is repeated"),
    ],
)
def test_bad_values_name_line_and_field(tmp_path, column, row, value, message):
    df = GOOD.astype(str)
    df.loc[row, column] = value
    with pytest.raises(InputError, match=message):
        read_cohort(_csv(tmp_path, df))


def test_missing_column_reference_and_file(tmp_path):
    with pytest.raises(InputError, match="missing column"):
        read_cohort(_csv(tmp_path, GOOD.drop(columns="msd_inf_um2")))
    with pytest.raises(InputError, match="reference group 'control'"):
        read_cohort(_csv(tmp_path, GOOD), reference="control")
    with pytest.raises(InputError, match="no such cohort file"):
        read_cohort(tmp_path / "nope.csv")
    bad_se = GOOD.assign(msd_inf_se_um2=["1e-5", "0", "1e-5"])
    with pytest.raises(InputError, match="line 3: msd_inf_se_um2"):
        read_cohort(_csv(tmp_path, bad_se))

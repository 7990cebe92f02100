"""What the field-and-heading workbook's checks do beyond their declared wrong answers (``MISTAKES``
in ``magcal_lite/checks/field_heading.py``, run by test_exercises.py)."""

import datetime

import pytest

from magcal_lite.checks import ExerciseCheckError
from magcal_lite.checks import field_heading as checks


def test_the_nondipole_check_says_how_far_off_not_the_value():
    want = checks._nondipole_fraction(550.0, 85.0, datetime.datetime(2025, 1, 1))
    with pytest.raises(ExerciseCheckError) as err:
        checks.check_nondipole_fraction(lambda a, i, d: 1.1 * want)
    assert "10.00% too high" in str(err.value) and f"{want:.4g}" not in str(err.value)

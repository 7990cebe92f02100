"""What the EKF workbook's checks do beyond their declared wrong answers (``MISTAKES`` in
``magcal_lite/checks/ekf.py``, run by test_exercises.py)."""

import numpy as np
import pytest
import scipy.linalg

from magcal_lite.checks import ExerciseCheckError
from magcal_lite.checks.ekf import check_nees


def test_nees_check_puts_the_watched_inverses_back_after_a_crash():
    """The NEES check watches NumPy's and SciPy's inv and pinv while the answer runs, and restores them."""
    held = (np.linalg.inv, np.linalg.pinv, scipy.linalg.inv, scipy.linalg.pinv)
    with pytest.raises(ExerciseCheckError, match="raised ZeroDivisionError"):
        check_nees(lambda e, P: 1 / 0)
    assert (np.linalg.inv, np.linalg.pinv, scipy.linalg.inv, scipy.linalg.pinv) == held
